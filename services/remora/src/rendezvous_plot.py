"""Plot of one rendezvous and landing from `remora sim --scenario F --trace TRACE.json`.

Usage: .venv/bin/python services/remora/src/rendezvous_plot.py TRACE.json OUT.png

Left: the top view (ENU x, y) of the Follower, the Carrier's truth, the telemetry fixes as
reported (bias and noise included) and the marker fixes. Right: over time, the Follower's
height above the deck and its horizontal distance to it, the background shaded by phase
(rendezvous on telemetry, landing on the marker). Prints the path of the PNG it writes.
"""

import json
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

PHASE_COLORS = {
    "rendezvous": "tab:purple",
    "acquiring": "tab:gray",
    "in_control": "tab:green",
    "holding": "tab:orange",
    "landing": "tab:red",
}


def phase_of(trace, k):
    """The phase label at sample k: rendezvous while acquiring on a telemetry estimate."""
    p = trace["phase"][k]
    if p == "acquiring" and trace["estimate_status"][k] == "telemetry":
        return "rendezvous"
    return p


def spans(trace):
    """(t0, t1, label) of each run of the same phase label."""
    out = []
    t = trace["t"]
    start = 0
    for k in range(1, len(t) + 1):
        if k == len(t) or phase_of(trace, k) != phase_of(trace, start):
            out.append((t[start], t[min(k, len(t) - 1)], phase_of(trace, start)))
            start = k
    return out


def main(path, out):
    with open(path) as f:
        tr = json.load(f)
    fol = tr["follower_m"]
    car = tr["carrier_m"]
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(13, 5.5))
    ax.plot([p[0] for p in car], [p[1] for p in car], "k-", lw=2, label="Carrier (truth)")
    ax.plot([p[0] for p in fol], [p[1] for p in fol], "tab:blue", lw=1.5, label="Follower")
    tf = tr["telemetry_fixes"]
    ax.scatter([p[1] for p in tf], [p[2] for p in tf], s=10, c="tab:purple", alpha=0.6,
               label="telemetry fixes (5 Hz, 1 m σ, offset)")
    mf = tr["marker_fixes"]
    ax.scatter([p[1] for p in mf], [p[2] for p in mf], s=4, c="tab:green", alpha=0.5,
               label="marker fixes")
    ax.plot(fol[0][0], fol[0][1], "bo", label="Follower start")
    ax.set_xlabel("x east [m]")
    ax.set_ylabel("y north [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    ax.set_title(f"{tr['scenario']} (seed {tr['seed']}): top view")

    t = tr["t"]
    height = [f[2] - c[2] for f, c in zip(fol, car)]
    dist = [((f[0] - c[0]) ** 2 + (f[1] - c[1]) ** 2) ** 0.5 for f, c in zip(fol, car)]
    seen = set()
    for t0, t1, label in spans(tr):
        if label not in PHASE_COLORS:
            continue  # idle, engaging: the first tenth of a second
        color = PHASE_COLORS[label]
        bx.axvspan(t0, t1, color=color, alpha=0.15, lw=0,
                   label=None if label in seen else f"phase: {label}")
        seen.add(label)
    bx.plot(t, height, "tab:blue", label="height above the deck [m]")
    bx.plot(t, dist, "k--", label="horizontal distance to the deck [m]")
    bx.set_xlabel("t [s]")
    bx.set_ylabel("m")
    bx.grid(True, alpha=0.3)
    bx.legend(loc="upper right", fontsize=8)
    bx.set_title("rendezvous on telemetry, then the landing on the marker")
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    print(out)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
