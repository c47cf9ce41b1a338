"""Plots of one remora flight, drawn from the series `remora report LOG --plots DIR` exports.

Run by `remora report` as `python -c <this file> DATA.json OUTDIR` with the project's virtual
environment (matplotlib pinned in requirements.txt). Prints the path of every PNG it writes.

Figures (numbered as in the paper): trajectory.png (Fig. 7, in-plane trajectories of the
Follower, the true and the estimated Carrier, mode switches marked), inplane-error.png (Fig. 8,
‖e⊥‖ and the mode over time), vertical.png (Fig. 9, vertical relative position),
carrier-velocity.png (Fig. 5, true vs estimated Carrier velocity), latency.png (histograms).
"""

import json
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

MODE_COLORS = {0: "tab:blue", 1: "tab:orange", 2: "tab:red"}


def mode_switches(g):
    """(t, from, to) at every mode change of the guidance series."""
    out = []
    for k in range(1, len(g["t"])):
        if g["mode"][k] != g["mode"][k - 1]:
            out.append((g["t"][k], g["mode"][k - 1], g["mode"][k]))
    return out


def at(ts, xs, t):
    """xs at the first sample time >= t (series sorted by time)."""
    for k, tk in enumerate(ts):
        if tk >= t:
            return xs[k]
    return xs[-1] if xs else float("nan")


def main(data_path, out):
    d = json.load(open(data_path))
    tr, es, g = d["truth"], d["estimate"], d["guidance"]
    names = g["modes"]
    written = []

    def save(fig, name):
        p = os.path.join(out, name)
        fig.tight_layout()
        fig.savefig(p, dpi=110)
        plt.close(fig)
        written.append(p)

    # Fig. 7: in-plane trajectories with the mode switches.
    fig, ax = plt.subplots(figsize=(6.4, 6.0))
    ax.plot(tr["carrier"][0], tr["carrier"][1], "k-", lw=1.2, label="Carrier (true)")
    ex = [x for x, k in zip(es["position"][0], es["tracking"]) if k]
    ey = [y for y, k in zip(es["position"][1], es["tracking"]) if k]
    ax.plot(ex, ey, "g--", lw=1.0, label="Carrier (estimated)")
    ax.plot(tr["follower"][0], tr["follower"][1], "b-", lw=1.0, label="Follower")
    first = True
    for t, _a, b in mode_switches(g):
        x, y = at(tr["t"], tr["follower"][0], t), at(tr["t"], tr["follower"][1], t)
        ax.plot(x, y, "o", ms=5, color=MODE_COLORS.get(b, "k"),
                label="mode switch" if first else None)
        first = False
    if tr["t"]:
        ax.plot(tr["follower"][0][0], tr["follower"][1][0], "b^", ms=7, label="start")
    ax.set_xlabel("x (east), m")
    ax.set_ylabel("y (north), m")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    ax.set_title("In-plane trajectories (Fig. 7)")
    save(fig, "trajectory.png")

    # Fig. 8: ||e_perp|| and the mode.
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7.0, 4.8), sharex=True,
                                 gridspec_kw={"height_ratios": [3, 1]})
    a1.semilogy(g["t"], [max(e, 1e-4) for e in g["inplane_error_m"]], "b-", lw=1.0)
    a1.set_ylabel("‖e⊥‖, m")
    a1.grid(alpha=0.3, which="both")
    a1.set_title("In-plane error and mode (Fig. 8)")
    a2.step(g["t"], g["mode"], where="post", color="k", lw=1.0)
    a2.set_yticks(range(len(names)))
    a2.set_yticklabels(names, fontsize=8)
    a2.set_xlabel("time since landing start, s")
    a2.grid(alpha=0.3)
    save(fig, "inplane-error.png")

    # Fig. 9: vertical relative position.
    fig, ax = plt.subplots(figsize=(7.0, 3.6))
    dz = [f - c for f, c in zip(tr["follower"][2], tr["carrier"][2])]
    ax.plot(tr["t"], dz, "b-", lw=1.0, label="e_p3 = z_f − z_t (true)")
    for t, _a, b in mode_switches(g):
        ax.axvline(t, color=MODE_COLORS.get(b, "k"), lw=0.6, alpha=0.6)
    ax.set_xlabel("time since landing start, s")
    ax.set_ylabel("height above the deck, m")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("Vertical relative position (Fig. 9); lines: mode switches")
    save(fig, "vertical.png")

    # Fig. 5: true vs estimated Carrier velocity.
    fig, axes = plt.subplots(2, 1, figsize=(7.0, 4.8), sharex=True)
    for k, (ax, lab) in enumerate(zip(axes, ["v_x (east)", "v_y (north)"])):
        ax.plot(tr["t"], tr["carrier_velocity"][k], "k-", lw=1.2, label="true")
        et = [t for t, tk in zip(es["t"], es["tracking"]) if tk]
        ev = [v for v, tk in zip(es["velocity"][k], es["tracking"]) if tk]
        ax.plot(et, ev, "g-", lw=0.9, label="estimated (tracking)")
        ax.set_ylabel(lab + ", m/s")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[0].set_title("Carrier velocity, true and estimated (Fig. 5)")
    axes[1].set_xlabel("time since landing start, s")
    save(fig, "carrier-velocity.png")

    # Latency histograms.
    lat = d["latency_us"]
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10.0, 4.0))
    for name, color in [("state_to_wire", "tab:blue")]:
        v = lat[name]
        if v:
            a1.hist(v, bins=60, color=color, alpha=0.8, label=f"{name} (n={len(v)})")
    a1.set_xlabel("µs")
    a1.set_ylabel("count")
    a1.set_yscale("log")
    a1.grid(alpha=0.3)
    a1.legend(fontsize=8)
    a1.set_title("FollowerState received → setpoint on the wire")
    v = lat["capture_to_wire"]
    if v:
        a2.hist([x / 1000.0 for x in v], bins=40, color="tab:green", alpha=0.8,
                label=f"capture_to_wire (n={len(v)})")
    a2.set_xlabel("ms")
    a2.grid(alpha=0.3)
    a2.legend(fontsize=8)
    a2.set_title("camera capture → setpoint on the wire")
    save(fig, "latency.png")

    fig, ax = plt.subplots(figsize=(8.0, 4.0))
    stages = sorted((k, v) for k, v in lat["stages"].items() if v)
    ax.boxplot([v for _, v in stages], whis=(1, 99), showfliers=False)
    ax.set_xticks(range(1, len(stages) + 1))
    ax.set_xticklabels([k for k, _ in stages], rotation=30, ha="right", fontsize=8)
    ax.set_yscale("log")
    ax.set_ylabel("input published → output published, µs")
    ax.grid(alpha=0.3, which="both")
    ax.set_title("Per-stage latency (box: p25–p75, whiskers: p1–p99)")
    save(fig, "latency-stages.png")

    for p in written:
        print(p)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
