"""The simulator's preview picture: one moment, seen from above (scan + ground-truth boxes
coloured by class) beside the camera image with the scan projected into it, so that a
person can check the simulated world by eye."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from trackstamp.sim import ego as ego_mod

CLASS_RGB = {"car": (0.12, 0.47, 0.95), "bike": (1.0, 0.55, 0.0), "pedestrian": (0.9, 0.1, 0.15)}
LABELS_BY_KIND = {1: "car", 2: "bike", 3: "pedestrian"}


def scan_points_base(ranges_m: np.ndarray, angles_rad: np.ndarray) -> np.ndarray:
    v = np.isfinite(ranges_m)
    r, a = ranges_m[v], angles_rad[v]
    return np.column_stack([r * np.cos(a) + ego_mod.LASER_X_M, r * np.sin(a)])


def write_preview(path: Path, world, snap, base, scans, k_scan: int, rows: dict, renderer) -> Path:
    """Draw the preview PNG at ``path`` (matplotlib, no global pyplot state)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.patches import Polygon

    spec = world.spec
    ranges = scans.ranges_m[k_scan]
    hits = scans.hit_id[k_scan]
    pts = scan_points_base(ranges, spec.angles_rad)
    hit_valid = hits[np.isfinite(ranges)]
    has_cam = renderer is not None
    fig = Figure(figsize=(16 if has_cam else 8, 7.5), dpi=110)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 2 if has_cam else 1, 1)
    ax.set_facecolor("#111111")
    agent = (hit_valid >= 0) & (hit_valid < 1_000_000)
    ax.scatter(pts[~agent, 0], pts[~agent, 1], s=2.0, c="#cfcfcf", linewidths=0)
    ax.scatter(pts[agent, 0], pts[agent, 1], s=4.0, c="#ffff66", linewidths=0)
    for i in range(len(rows["object_id"])):
        lab = LABELS_BY_KIND[int(rows["kind"][i])]
        x, y, yaw = rows["x_m"][i], rows["y_m"][i], rows["yaw_rad"][i]
        hl, hw = rows["length_m"][i] / 2, rows["width_m"][i] / 2
        c, s = np.cos(yaw), np.sin(yaw)
        loc = np.array([[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw]])
        corners = loc @ np.array([[c, s], [-s, c]]) + [x, y]
        ax.add_patch(Polygon(corners, closed=True, fill=False, ec=CLASS_RGB[lab], lw=1.2))
        ax.plot([x, x + c * (hl + 0.4)], [y, y + s * (hl + 0.4)], color=CLASS_RGB[lab], lw=0.8)
    ego = np.array([[3.7, 0.9], [-0.9, 0.9], [-0.9, -0.9], [3.7, -0.9]])
    ax.add_patch(Polygon(ego, closed=True, fill=True, fc="#44aa44", ec="white", lw=0.8))
    ax.set_xlim(-12, 52)
    ax.set_ylim(-30, 30)
    ax.set_aspect("equal")
    ax.set_title(f"bird's-eye, base_link, t = {snap.t_s:.2f} s (car blue, pedestrian red, bike orange)",
                 fontsize=9)
    ax.set_xlabel("x forward (m)")
    ax.set_ylabel("y left (m)")
    if has_cam:
        img = renderer.render(snap, base, snap.t_s)
        ax2 = fig.add_subplot(1, 2, 2)
        ax2.imshow(img)
        p3 = np.column_stack([pts, np.full(len(pts), world.cfg.laser_height_m)])
        uv, depth = renderer.project_base(p3)
        ok = (depth > 0.5) & (uv[:, 0] >= 0) & (uv[:, 0] < img.shape[1]) & (uv[:, 1] >= 0) & (uv[:, 1] < img.shape[0])
        ax2.scatter(uv[ok, 0], uv[ok, 1], s=3, c=np.minimum(depth[ok], 40), cmap="jet", linewidths=0)
        for i in range(len(rows["object_id"])):
            q = np.array([[rows["x_m"][i], rows["y_m"][i], 1.0]])
            quv, qd = renderer.project_base(q)
            if qd[0] > 1 and 0 <= quv[0, 0] < img.shape[1] and 0 <= quv[0, 1] < img.shape[0]:
                lab = LABELS_BY_KIND[int(rows["kind"][i])]
                ax2.plot(quv[0, 0], quv[0, 1], "+", color=CLASS_RGB[lab], ms=8, mew=1.5)
        ax2.set_xlim(0, img.shape[1])
        ax2.set_ylim(img.shape[0], 0)
        ax2.set_title("camera with projected scan (colour = range) and GT centres (+)", fontsize=9)
        ax2.axis("off")
    fig.tight_layout(pad=1.5)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, metadata={"Software": None})
    return path
