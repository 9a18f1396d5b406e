"""Figures 3-5 and Table 1 of the paper for our stamps: raw and ICP-aligned segments of a track,
its three stamp levels, and the stamp features per level."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from trackstamp.io.atomic import atomic_path  # noqa: E402
from trackstamp.stamps.build import StampResult  # noqa: E402
from trackstamp.stamps.features import (  # noqa: E402
    FEATURE_NAMES,
    LEVEL_FEATURE_NAMES,
    level_feature_table,
    stamp_features,
)


def _feature_dict(stamp_result: StampResult, features) -> dict[str, float]:
    if features is None:
        return dict(zip(FEATURE_NAMES, stamp_features(stamp_result.stamp).tolist(), strict=True))
    if isinstance(features, Mapping):
        return {k: float(features[k]) for k in FEATURE_NAMES if k in features}
    return dict(zip(FEATURE_NAMES, np.asarray(features, dtype=float).tolist(), strict=True))


def _draw_segments(ax, segments: Sequence[np.ndarray], title: str) -> None:
    # one scatter coloured by scan index: a plot call per segment took seconds for long tracks
    kept = [np.asarray(seg, dtype=np.float64).reshape(-1, 2) for seg in segments]
    if any(len(seg) for seg in kept):
        xy = np.concatenate(kept)
        order = np.concatenate([np.full(len(seg), i, dtype=np.float64) for i, seg in enumerate(kept)])
        ax.scatter(xy[:, 0], xy[:, 1], c=order, cmap="viridis", vmin=0, vmax=max(len(kept) - 1, 1),
                   s=2.5, marker=".", linewidths=0)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)


def _draw_level(ax, grid: np.ndarray, res_m: float, title: str) -> None:
    # grid[i, j]: i along the stamp's principal axis; shown with that axis horizontal
    ax.imshow(grid.T, origin="lower", cmap="Greys", interpolation="nearest")
    ax.set_title(f"{title}: {grid.shape[0]}x{grid.shape[1]} cells of {res_m:.2f} m", fontsize=9)
    ax.set_xlabel("cell (principal axis)")
    ax.set_ylabel("cell")


def plot_track_stamp(stamp_result: StampResult, features=None, path_png: Path | str = "stamp.png",
                     title: str | None = None) -> Path:
    """One track: (a) raw segments, (b) ICP-aligned segments in the stamp frame (Fig. 3), (c)
    the stamp levels (Fig. 4), and its per-level features with the 9-vector (Table 1).

    ``features`` is the 9-vector (array in ``FEATURE_NAMES`` order or mapping), or None to
    compute it from the stamp. Writes a PNG atomically and returns its path.
    """
    if not stamp_result.ok:
        raise ValueError(f"track {stamp_result.track_id} has no stamp: {stamp_result.reason}")
    st = stamp_result.stamp
    n_lv = len(st.levels)
    fig = plt.figure(figsize=(4.2 * max(n_lv, 3), 8.4))
    gs = fig.add_gridspec(2, max(n_lv, 3))
    _draw_segments(fig.add_subplot(gs[0, 0]), list(stamp_result.segments_odom),
                   f"raw segments (odom), {len(stamp_result.segments_odom)} scans")
    _draw_segments(fig.add_subplot(gs[0, 1]), stamp_result.aligned_stamp_frame(),
                   f"ICP-aligned (stamp frame), {stamp_result.n_used} used, "
                   f"{stamp_result.n_failed} left out")
    ax_t = fig.add_subplot(gs[0, 2:])
    ax_t.axis("off")
    table = level_feature_table(st)
    cells = [[f"l = {i + 1}"] + [f"{v:.2f}" if k < 3 else f"{v:.0f}" for k, v in enumerate(row)]
             for i, row in enumerate(table)]
    t = ax_t.table(cellText=cells, colLabels=["level", *LEVEL_FEATURE_NAMES], loc="upper center")
    t.scale(1, 1.4)
    fd = _feature_dict(stamp_result, features)
    txt = "\n".join(f"{k:>14s} = {v:8.3f}" for k, v in fd.items())
    ax_t.text(0.5, 0.0, txt, ha="center", va="bottom", family="monospace", fontsize=8,
              transform=ax_t.transAxes)
    for lvl, grid in enumerate(st.levels):
        _draw_level(fig.add_subplot(gs[1, lvl]), grid, st.res0_m * 2**lvl, f"level {lvl + 1}")
    fig.suptitle(title or f"track {stamp_result.track_id}: stamp (max speed "
                 f"{st.max_speed_mps:.1f} m/s)")
    fig.tight_layout()
    path = Path(path_png)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=90, format="png")
    plt.close(fig)
    return path


def plot_stamp_comparison(results: Mapping[str, StampResult], path_png: Path | str) -> Path:
    """Fig. 5 and Table 1: for each named track (e.g. ``{"car": ..., "pedestrian": ...}``)
    its aligned segments and stamp levels in one row, and the per-level feature table below."""
    names = list(results)
    n_lv = max(len(r.stamp.levels) for r in results.values())
    fig = plt.figure(figsize=(3.6 * (n_lv + 1), 3.4 * len(names) + 2.2))
    gs = fig.add_gridspec(len(names) + 1, n_lv + 1, height_ratios=[3] * len(names) + [2])
    rows = []
    for r_i, name in enumerate(names):
        res = results[name]
        _draw_segments(fig.add_subplot(gs[r_i, 0]), res.aligned_stamp_frame(),
                       f"{name}: aligned segments")
        for lvl, grid in enumerate(res.stamp.levels):
            _draw_level(fig.add_subplot(gs[r_i, lvl + 1]), grid, res.stamp.res0_m * 2**lvl,
                        f"{name} level {lvl + 1}")
        for lvl, row in enumerate(level_feature_table(res.stamp)):
            rows.append([name, f"l = {lvl + 1}"] + [f"{v:.2f}" for v in row])
    ax_t = fig.add_subplot(gs[-1, :])
    ax_t.axis("off")
    tb = ax_t.table(cellText=rows, colLabels=["track", "level", *LEVEL_FEATURE_NAMES],
                    loc="center")
    tb.scale(1, 1.2)
    fig.tight_layout()
    path = Path(path_png)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=80, format="png")
    plt.close(fig)
    return path
