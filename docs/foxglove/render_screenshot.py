"""Draws what docs/foxglove/remora-layout.json shows, from a flight log, with matplotlib: the
3D scene (/tf, /scene), the camera image with its annotations (/camera/image,
/camera/annotations), ‖e⊥‖ true and estimated with the phase, the Carrier velocity estimate
against the truth, state_to_wire (/metrics) and the events (/events). Foxglove itself cannot
run on the build machine; this is a rendering of the same channels, not a Foxglove capture.

    .venv/bin/python docs/foxglove/render_screenshot.py LOG.mcap OUT.png [--at SECONDS]

--at: the moment shown in the 3D and image panels, s after the first /tf message (default:
the middle of the approach phase).
"""

import argparse
import base64
import json
import sys
from collections import defaultdict

import cv2
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from mcap.reader import make_reader

PHASE_COLOURS = {0: "#dde6f5", 1: "#fde8c8", 2: "#f7c9c9"}
PHASE_NAMES = {0: "synchronize", 1: "approach", 2: "land"}


def load(path):
    out = defaultdict(list)
    with open(path, "rb") as f:
        for _, channel, m in make_reader(f).iter_messages():
            if channel.topic.startswith("/"):
                out[channel.topic].append((m.log_time, json.loads(m.data)))
    return out


def at_or_before(series, t):
    best = None
    for lt, v in series:
        if lt > t:
            break
        best = v
    return best


def quat_matrix(q):
    x, y, z, w = q["x"], q["y"], q["z"], q["w"]
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("log")
    ap.add_argument("out")
    ap.add_argument("--at", type=float)
    a = ap.parse_args()
    ch = load(a.log)
    for topic in ["/tf", "/metrics", "/camera/image", "/events"]:
        if not ch[topic]:
            sys.exit(f"{a.log}: no message on {topic}")
    t0 = ch["/tf"][0][0]
    metrics = ch["/metrics"]
    mt = np.array([(lt - t0) * 1e-9 for lt, _ in metrics])

    def series(key, sub=None):
        v = [m.get(key) for _, m in metrics]
        if sub:
            v = [x[sub] if x else None for x in v]
        return np.array([np.nan if x is None else x for x in v], dtype=float)

    phase = series("phase")
    if a.at is None:
        approach = mt[phase == 1]
        a.at = float(np.median(approach)) if len(approach) else float(mt[len(mt) // 2])
    t_ns = t0 + int(a.at * 1e9)

    fig = plt.figure(figsize=(16, 9), dpi=100)
    gs = fig.add_gridspec(4, 2, width_ratios=[1.25, 1], height_ratios=[1.3, 0.5, 1, 1])
    fig.suptitle(f"remora flight log in the layout docs/foxglove/remora-layout.json "
                 f"(matplotlib rendering of the Foxglove channels, t = {a.at:.1f} s)", fontsize=11)

    # 3D panel: frames from /tf, the Follower's trail, the scene entities
    ax3 = fig.add_subplot(gs[0:2, 0], projection="3d")
    frames = {}
    for lt, m in ch["/tf"]:
        if lt > t_ns:
            break
        for t in m["transforms"]:
            frames[t["child_frame_id"]] = (t["parent_frame_id"], t)

    def world(frame):
        if frame == "world":
            return np.eye(3), np.zeros(3)
        parent, t = frames[frame]
        r_p, p_p = world(parent)
        tr = t["translation"]
        return r_p @ quat_matrix(t["rotation"]), p_p + r_p @ np.array([tr["x"], tr["y"], tr["z"]])

    trail = []
    for lt, m in ch["/tf"]:
        if lt > t_ns:
            break
        for t in m["transforms"]:
            if t["child_frame_id"] == "follower":
                trail.append([t["translation"][k] for k in "xyz"])
    trail = np.array(trail)
    ax3.plot(trail[:, 0], trail[:, 1], trail[:, 2], color="#888", lw=0.8, label="Follower path")
    for name, colour in [("follower", "k"), ("camera", "m"), ("deck_truth", "#555"), ("deck_estimate", "#1f77b4")]:
        if name not in frames:
            continue
        r, p = world(name)
        for i, c in enumerate(["r", "g", "b"]):
            e = p + 0.15 * r[:, i]
            ax3.plot([p[0], e[0]], [p[1], e[1]], [p[2], e[2]], color=c, lw=1.5)
        ax3.text(p[0], p[1], p[2] + 0.05, name, fontsize=7, color=colour)
    scene = at_or_before(ch["/scene"], t_ns) or {"entities": []}
    theta = np.linspace(0, 2 * np.pi, 60)
    for e in scene["entities"]:
        if e["frame_id"] not in frames:
            continue
        r, p = world(e["frame_id"])
        for cyl in e["cylinders"]:
            c = cyl["pose"]["position"]
            rad, h = cyl["size"]["x"] / 2, cyl["size"]["z"]
            col = (cyl["color"]["r"], cyl["color"]["g"], cyl["color"]["b"])
            for z in ([c["z"] - h / 2, c["z"] + h / 2] if h > 0.01 else [c["z"]]):
                pts = np.array([[c["x"] + rad * np.cos(t), c["y"] + rad * np.sin(t), z] for t in theta])
                w = (r @ pts.T).T + p
                ax3.plot(w[:, 0], w[:, 1], w[:, 2], color=col, lw=1.0 if h > 0.01 else 2.0)
        for s in e["spheres"]:
            c = s["pose"]["position"]
            w = r @ np.array([c["x"], c["y"], c["z"]]) + p
            ax3.scatter(*w, color=(s["color"]["r"], s["color"]["g"], s["color"]["b"]), s=30,
                        label="predicted touchdown")
    centre = trail[-1] if len(trail) else np.zeros(3)
    for setter, c in zip([ax3.set_xlim, ax3.set_ylim], centre[:2]):
        setter(c - 1.2, c + 1.2)
    ax3.set_zlim(centre[2] - 2.0, centre[2] + 0.4)
    ax3.set_xlabel("east [m]")
    ax3.set_ylabel("north [m]")
    ax3.set_zlabel("up [m]")
    ax3.legend(loc="upper left", fontsize=7)
    ax3.set_title("3D: /tf, /scene", fontsize=9)

    # image panel
    axi = fig.add_subplot(gs[2:4, 0])
    img = at_or_before(ch["/camera/image"], t_ns)
    pix = cv2.imdecode(np.frombuffer(base64.b64decode(img["data"]), np.uint8), cv2.IMREAD_COLOR)
    axi.imshow(cv2.cvtColor(pix, cv2.COLOR_BGR2RGB))
    ann = at_or_before(ch["/camera/annotations"], t_ns) or {"circles": [], "points": [], "texts": []}
    for c in ann["circles"]:
        axi.add_patch(plt.Circle((c["position"]["x"], c["position"]["y"]), c["diameter"] / 2,
                                 fill=False, color="lime", lw=1.5))
    for p in ann["points"]:
        xy = np.array([[q["x"], q["y"]] for q in p["points"]])
        for k in range(0, len(xy) - 1, 2):
            axi.plot(xy[k:k + 2, 0], xy[k:k + 2, 1], color="lime", lw=1.5)
    for t in ann["texts"]:
        axi.text(t["position"]["x"], t["position"]["y"], t["text"], color="lime", fontsize=8,
                 bbox={"facecolor": "black", "alpha": 0.5, "pad": 1})
    axi.set_axis_off()
    axi.set_title("Image: /camera/image + /camera/annotations", fontsize=9)

    def shade(ax):
        start = 0
        for k in range(1, len(phase) + 1):
            if k == len(phase) or phase[k] != phase[start]:
                if not np.isnan(phase[start]):
                    ax.axvspan(mt[start], mt[k - 1], color=PHASE_COLOURS[int(phase[start])], lw=0)
                start = k
        ax.axvline(a.at, color="k", lw=0.6, ls=":")

    ax = fig.add_subplot(gs[0, 1])
    shade(ax)
    ax.plot(mt, series("inplane_error_true_m"), label="‖e⊥‖ true")
    ax.plot(mt, series("inplane_error_estimated_m"), label="‖e⊥‖ estimated")
    ax.set_ylim(bottom=0)
    ax.set_ylabel("m")
    handles = [plt.Rectangle((0, 0), 1, 1, color=c) for c in PHASE_COLOURS.values()]
    leg = ax.legend(fontsize=7, loc="upper right")
    ax.add_artist(leg)
    ax.legend(handles, PHASE_NAMES.values(), fontsize=7, loc="upper center", ncol=3)
    ax.set_title("/metrics: ‖e⊥‖ with the phase", fontsize=9)

    ax = fig.add_subplot(gs[2, 1])
    shade(ax)
    for sub, c in [("x", "C0"), ("y", "C1")]:
        ax.plot(mt, series("carrier_velocity_estimate_m_s", sub), color=c, label=f"v̂ {sub}")
        ax.plot(mt, series("carrier_velocity_true_m_s", sub), color=c, ls="--", label=f"v {sub} (truth)")
    ax.set_ylabel("m/s")
    ax.legend(fontsize=7, ncol=4, loc="upper right")
    ax.set_title("/metrics: Carrier velocity, estimate vs truth", fontsize=9)

    ax = fig.add_subplot(gs[3, 1])
    lat = series("state_to_wire_ms")
    ok = ~np.isnan(lat)
    ax.plot(mt[ok], lat[ok], lw=0.8)
    ax.set_ylim(bottom=0)
    ax.set_ylabel("ms")
    ax.set_xlabel("s since the first /tf message")
    ax.set_title("/metrics: state_to_wire (max per 20 ms)", fontsize=9)

    ax = fig.add_subplot(gs[1, 1])
    ax.set_axis_off()
    lines = [f"{(lt - t0) * 1e-9:6.2f} s  {m['message']}" for lt, m in ch["/events"] if m["level"] >= 2]
    ax.text(0, 1, "\n".join(lines[-7:]), va="top", family="monospace", fontsize=6.5)
    ax.set_title("Log: /events (last lines)", fontsize=9, loc="left")

    fig.tight_layout()
    fig.savefig(a.out)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
