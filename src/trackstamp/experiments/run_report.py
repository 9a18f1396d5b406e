"""``report.md`` and ``figures/*.png`` of one run: what a person reads first."""

from __future__ import annotations

import logging
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402

from trackstamp.records import LABELS  # noqa: E402

log = logging.getLogger(__name__)
COLOURS = {"bike": "tab:green", "pedestrian": "tab:orange", "car": "tab:blue"}


def plot_confusion(cm: np.ndarray, title: str, path: Path) -> Path:
    cm = np.asarray(cm, dtype=np.float64)
    rows = cm.sum(axis=1, keepdims=True)
    share = np.divide(cm, rows, out=np.zeros_like(cm), where=rows > 0)
    fig, ax = plt.subplots(figsize=(4.2, 3.6))
    ax.imshow(share, cmap="Blues", vmin=0, vmax=1)
    for i in range(len(LABELS)):
        for j in range(len(LABELS)):
            ax.text(j, i, f"{100 * share[i, j]:.1f}%\n({int(cm[i, j])})", ha="center", va="center",
                    color="white" if share[i, j] > 0.6 else "black", fontsize=8)
    ax.set_xticks(range(len(LABELS)), LABELS)
    ax.set_yticks(range(len(LABELS)), LABELS)
    ax.set_xlabel("predicted")
    ax.set_ylabel("true")
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_tracks(observations: pd.DataFrame, tracks: pd.DataFrame, path: Path) -> Path:
    """Where the tracks went (segment centroids in odom), coloured by their label.

    One line collection for all tracks (in track-id order, each its own colour, width and
    alpha), not one ``plot`` call per track: the demo's ~1,500 tracks took ~3.5 s that way.
    """
    fig, ax = plt.subplots(figsize=(6, 4.5))
    lab = tracks.set_index("track_id")["label"]
    pers = tracks.set_index("track_id")["persistent"]
    tid = observations["track_id"].to_numpy()
    order = np.argsort(tid, kind="stable")  # each track's rows in table order, as groupby
    ids, first = np.unique(tid[order], return_index=True)
    xy = observations[["x_odom_m", "y_odom_m"]].to_numpy(dtype=np.float64)[order]
    lines = np.split(xy, first[1:]) if ids.size else []
    strong = np.array([bool(pers.get(t, False)) for t in ids], dtype=bool)
    rgba = np.array([matplotlib.colors.to_rgba(COLOURS.get(lab.get(t), "grey")) for t in ids]).reshape(-1, 4)
    rgba[:, 3] = np.where(strong, 0.8, 0.3)
    ax.add_collection(LineCollection(lines, colors=rgba, linewidths=np.where(strong, 1.2, 0.4),
                                     capstyle="projecting", joinstyle="round"))
    ax.autoscale_view()
    for k, c in COLOURS.items():
        ax.plot([], [], color=c, label=k)
    ax.set_xlabel("x (odom) [m]")
    ax.set_ylabel("y (odom) [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(fontsize=8)
    ax.set_title("tracks in odom (thick: persistent)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _pct(v: float | None) -> str:
    return "–" if v is None else f"{100 * v:.2f} %"


def write_run_report(run_dir: Path, summary) -> Path:
    """Write report.md and its figures into ``run_dir`` (a run folder being assembled)."""
    run_dir = Path(run_dir)
    fig_dir = run_dir / "figures"
    fig_dir.mkdir(exist_ok=True)
    tracks = pd.read_parquet(run_dir / "tracks.parquet")
    obs = pd.read_parquet(run_dir / "observations.parquet", columns=["t_s", "track_id", "x_odom_m", "y_odom_m"])
    lines = ["# trackstamp run", "",
             f"{summary.n_frames} scans, {summary.n_tracks} tracks ({summary.n_persistent} persistent), "
             f"{summary.n_samples} samples ({summary.n_samples_with_roi} with a camera ROI).", "",
             "| label | tracks |", "|---|---|"]
    lines += [f"| {k} | {v} |" for k, v in summary.label_counts.items()]
    lines += ["", "![tracks](figures/tracks.png)", ""]
    plot_tracks(obs, tracks, fig_dir / "tracks.png")
    m = summary.metrics
    if m:
        lines += ["## Against ground truth", "", "| figure | value |", "|---|---|"]
        for key, hyp in (("tracking", "all tracks"), ("tracking_confirmed", "persistent tracks")):
            for name in ("all", "moving"):
                b = (m.get(key) or {}).get(name)
                if b:
                    lines.append(f"| MOTA / MOTP / IDF1 ({name} objects, {hyp}) | {b['mota']:.3f} / "
                                 f"{b['motp']:.3f} / {b['idf1']:.3f} |")
        lines.append(f"| unsupervised labels, moving persistent tracks | "
                     f"{_pct(m['labels']['moving_persistent']['accuracy'])} |")
        for name in ("persistent", "general"):
            blk = m["samples"][name]
            for sensor in ("laser", "vision", "fused"):
                if sensor in blk:
                    lines.append(f"| samples ({name}), {sensor} | {_pct(blk[sensor]['accuracy'])} |")
        fused = m["samples"]["general"]["fused"]
        if fused["n"]:
            plot_confusion(fused["confusion"], "samples, fused (general)", fig_dir / "confusion_samples.png")
            lines += ["", "![confusion](figures/confusion_samples.png)", ""]
    for i, (ts, res) in enumerate(getattr(summary, "stamp_examples", [])[:2]):
        try:
            from trackstamp.experiments.fig_stamps import plot_track_stamp
            from trackstamp.stamps.features import stamp_features

            p = fig_dir / f"stamp_{i}.png"
            plot_track_stamp(res, stamp_features(res.stamp), p)
            lines += [f"![stamp of track {ts.track_id}](figures/{p.name})", ""]
        except Exception as e:  # a picture must never sink a run
            log.warning("stamp picture %d skipped: %s", i, e)
    lines += ["## Timings", "", "| stage | s |", "|---|---|"]
    lines += [f"| {k} | {v:.2f} |" for k, v in summary.timings_s.items()]
    if summary.notes:
        lines += ["", "## Notes", ""] + [f"- {n}" for n in summary.notes]
    path = run_dir / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path
