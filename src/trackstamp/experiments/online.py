"""Online retraining when the camera degrades (paper §6.2, issue 7 item 3).

One held-out ``campus`` log whose camera degrades from ``degrade_from_s`` on (the simulator's
``SimConfig.degrade_*``: additive noise or darkness), run twice with ``pipeline.online.run_online``:

- *online retraining*: the models are retrained in the background every few new persistent
  tracks or seconds, on the last ``window_s`` seconds of self-labelled samples;
- *trained once*: the same, but retraining stops at ``degrade_from_s`` (``freeze_after_s``),
  so the models are those learned on the clean camera.

Accuracy over log time (bins of ``bin_s``) of each sample's prediction, made with the models
current when it arrived, against its true label (Contract 2 rule): vision alone and fused.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path

import numpy as np
import pandas as pd

from trackstamp.records import LABELS

log = logging.getLogger(__name__)


def sample_truth(run_dir: Path, groundtruth: pd.DataFrame) -> pd.DataFrame:
    """samples.parquet of a run with ``gt_label`` (the observation truth at its scan and track)."""
    from trackstamp.evaluation.truth import observation_truth

    obs = pd.read_parquet(run_dir / "observations.parquet")
    s = pd.read_parquet(run_dir / "samples.parquet")
    ot = observation_truth(obs, groundtruth)
    key = pd.DataFrame({"t_s": obs["t_s"], "track_id": obs["track_id"], "gt_label": ot["gt_label"]})
    return s.merge(key.drop_duplicates(["t_s", "track_id"]), on=["t_s", "track_id"], how="left")


def accuracy_over_time(s: pd.DataFrame, bin_s: float, t0_s: float) -> pd.DataFrame:
    """Per bin of log time: n and accuracy of the fused label and of the vision argmax."""
    ok = s["gt_label"].notna().to_numpy()
    s = s[ok]
    t = s["t_s"].to_numpy() - t0_s
    b = np.floor(t / bin_s).astype(int)
    pv = s[[f"p_vision_{c}" for c in LABELS]].to_numpy(dtype=np.float64)
    hv = np.isfinite(pv).all(axis=1)
    vis = np.where(hv, np.array(LABELS, dtype=object)[np.argmax(np.nan_to_num(pv, nan=-1.0), axis=1)], None)
    gt = s["gt_label"].to_numpy(dtype=object)
    fused_ok = s["label"].to_numpy(dtype=object) == gt
    rows = []
    for k in np.unique(b):
        m = b == k
        mv = m & hv
        rows.append({"t_mid_s": (k + 0.5) * bin_s, "n": int(m.sum()), "fused": float(fused_ok[m].mean()),
                     "n_vision": int(mv.sum()),
                     "vision": float(np.mean(vis[mv] == gt[mv])) if mv.any() else float("nan")})
    return pd.DataFrame(rows)


def run_online_experiment(work_dir: Path, *, config, profile, duration_s: float = 300.0, degrade_from_s: float = 150.0,
                          seed: int = 4001, degrade_kind: str = "noise", window_s: float = 90.0,
                          every_n_tracks: int = 8, every_s: float = 30.0, bin_s: float = 30.0,
                          camera_width_px: int = 640, camera_height_px: int = 512, n_jobs: int = 2) -> dict:
    from trackstamp.experiments.dataset import simulated_log
    from trackstamp.io.groundtruth import read_groundtruth

    work_dir = Path(work_dir)
    t = time.perf_counter()
    sim_fields = type(config.sim).model_fields
    if "degrade_from_s" not in sim_fields:
        raise RuntimeError("the simulator has no camera degradation option (SimConfig.degrade_from_s)")
    sim_cfg = config.sim.model_copy(update={"degrade_from_s": float(degrade_from_s), "degrade_kind": degrade_kind,
                                            "camera_width_px": camera_width_px, "camera_height_px": camera_height_px})
    log_dir = simulated_log(work_dir, scenario="campus", seed=seed, duration_s=duration_s, sim_cfg=sim_cfg,
                            name=f"online_{seed}_{int(duration_s)}s_{degrade_kind}_{int(degrade_from_s)}")
    t_sim = time.perf_counter() - t
    gt = read_groundtruth(log_dir / "groundtruth.parquet")
    online_cfg = config.online.model_copy(update={"every_n_tracks": every_n_tracks, "every_s": every_s})
    cfg = config.model_copy(update={"online": online_cfg})
    out = {"seed": seed, "duration_s": duration_s, "degrade_from_s": degrade_from_s, "degrade_kind": degrade_kind,
           "window_s": window_s, "bin_s": bin_s, "every_n_tracks": every_n_tracks, "every_s": every_s,
           "simulate_s": t_sim, "runs": {}}
    from joblib import Parallel, delayed

    variants = {"online": {"window_s": window_s},
                "trained_once": {"window_s": window_s, "freeze_after_s": _log_start(log_dir) + degrade_from_s}}
    done = Parallel(n_jobs=n_jobs)(delayed(_one_run)(log_dir, work_dir / f"online_{name}", cfg, profile, kw)
                                   for name, kw in variants.items())
    t0_log = _log_start(log_dir)
    curves = {}
    for name, (summary, wall) in zip(variants, done, strict=True):
        st = sample_truth(work_dir / f"online_{name}", gt)
        curve = accuracy_over_time(st, bin_s, t0_log)
        curves[name] = curve
        after = st[(st["t_s"] - t0_log >= degrade_from_s) & st["gt_label"].notna()]
        before = st[(st["t_s"] - t0_log < degrade_from_s) & st["gt_label"].notna()]
        out["runs"][name] = {
            "wall_s": wall, "final_version": summary["final_version"], "n_retrains": len(summary["retrains"]),
            "retrain_fit_s": [r["fit_wall_s"] for r in summary["retrains"]],
            "frame_time_fit_running": summary["frame_time_fit_running"],
            "frame_time_no_fit": summary["frame_time_no_fit"],
            "n_before": int(len(before)), "n_after": int(len(after)),
            "fused_before": float((before["label"] == before["gt_label"]).mean()) if len(before) else None,
            "fused_after": float((after["label"] == after["gt_label"]).mean()) if len(after) else None,
            "vision_after": _vision_acc(after), "vision_before": _vision_acc(before),
            "curve": curve.to_dict(orient="list"),
        }
    out["curves"] = curves
    return out


def _one_run(log_dir: Path, run_dir: Path, cfg, profile, kw: dict) -> tuple[dict, float]:
    """Worker: one online run (its own process; the retraining thread lives inside it)."""
    from trackstamp.pipeline.online import run_online

    t = time.perf_counter()
    summary = run_online(log_dir, run_dir, config=cfg, profile=profile, overwrite=True, **kw)
    return summary, time.perf_counter() - t


def _vision_acc(s: pd.DataFrame) -> float | None:
    pv = s[[f"p_vision_{c}" for c in LABELS]].to_numpy(dtype=np.float64)
    hv = np.isfinite(pv).all(axis=1)
    if not hv.any():
        return None
    pred = np.array(LABELS, dtype=object)[np.argmax(pv[hv], axis=1)]
    return float(np.mean(pred == s["gt_label"].to_numpy(dtype=object)[hv]))


def _log_start(log_dir: Path) -> float:
    """Stamp of the log's first ground-truth row (the simulator starts truth and scans together)."""
    gt = pd.read_parquet(log_dir / "groundtruth.parquet", columns=["t_s"])
    return float(gt["t_s"].min())


def plot_online(result: dict, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.5, 4))
    styles = {"online": ("online retraining", "tab:blue"), "trained_once": ("trained once (clean camera)", "tab:red")}
    for name, curve in result["curves"].items():
        label, colour = styles.get(name, (name, None))
        ax.plot(curve["t_mid_s"], curve["vision"], "-o", color=colour, ms=3, label=f"{label}: vision")
        ax.plot(curve["t_mid_s"], curve["fused"], ":", color=colour, label=f"{label}: fused")
    ax.axvline(result["degrade_from_s"], color="grey", ls="--", lw=1)
    ax.text(result["degrade_from_s"], 0.02, f" camera {result['degrade_kind']}", fontsize=8, color="grey")
    ax.set_ylim(0.0, 1.0)
    ax.set_xlabel("log time [s]")
    ax.set_ylabel("sample accuracy")
    ax.legend(fontsize=7, loc="lower left")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
