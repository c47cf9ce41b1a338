"""Heat map of a landing envelope: `remora envelope` runs this as
`python -c <this file> envelope.json envelope.png` with the project's virtual environment
(matplotlib pinned in requirements.txt). One panel per wind value: Carrier speed across, turn
rate up, colour = success rate, the touchdown offset p95 (cm) written in each cell."""

import json
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def main(data_path, out):
    d = json.load(open(data_path))
    axes = d["axes"]
    speeds, turns, winds = axes["speed_m_s"], axes["turn_rate_rad_s"], axes["wind_m_s2"]
    cells = {(c["speed_m_s"], c["turn_rate_rad_s"], c["wind_m_s2"]): c for c in d["cells"]}
    fig, panels = plt.subplots(
        1, len(winds), figsize=(1.1 * len(speeds) * len(winds) + 1.5, 0.75 * len(turns) + 1.6),
        squeeze=False,
    )
    image = None
    for ax, wind in zip(panels[0], winds):
        grid = [[cells[(v, w, wind)]["success_rate"] for v in speeds] for w in turns]
        image = ax.imshow(grid, origin="lower", cmap="RdYlGn", vmin=0.0, vmax=1.0, aspect="auto")
        for i, w in enumerate(turns):
            for j, v in enumerate(speeds):
                c = cells[(v, w, wind)]
                td = c["touchdown_p95_m"]
                label = f"{c['success_rate']:.2f}" + ("" if td is None else f"\n{100 * td:.0f} cm")
                ax.text(j, i, label, ha="center", va="center", fontsize=7)
        ax.set_xticks(range(len(speeds)), [f"{v:g}" for v in speeds])
        ax.set_yticks(range(len(turns)), [f"{w:g}" for w in turns])
        ax.set_xlabel("Carrier speed [m/s]")
        ax.set_ylabel("turn rate [rad/s]")
        ax.set_title(f"wind {wind:g} m/s²", fontsize=9)
    fig.suptitle(
        f"{d['scenario']}: landed fraction ({d['runs']} runs per cell), touchdown p95", fontsize=9
    )
    fig.colorbar(image, ax=panels[0].tolist(), shrink=0.8, label="success rate")
    fig.savefig(out, dpi=110, bbox_inches="tight")
    print(out)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
