"""``trackstamp reproduce``: the paper's tables and figures on held-out simulated logs.

Order: the evaluation set (``dataset``: simulate, stream once, cache) → Fig. 6 (``fig6``) →
the cross-validation that yields Tables 2–8 and Fig. 8 (``cv``) → the online-retraining
experiment (``online``) → ``report.md``, ``figures/*.png``, ``results.json`` (exact schema,
``RESULTS_KEYS``) and ``extras.json`` (everything else measured).

All accuracies are in **percent** (as the paper prints them), [mean, sd] over the 5 folds.
"""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from trackstamp.experiments import paper
from trackstamp.experiments.dataset import DatasetSpec
from trackstamp.records import LABELS

log = logging.getLogger(__name__)

RESULTS_KEYS: dict[str, tuple[str, ...] | None] = {
    "fig6": ("em_best_accuracy", "hierarchical_best_accuracy", "spectral_best_accuracy", "max_speed_only_accuracy",
             "best_subsets"),
    "table2": None,  # "<classifier>_<sensor>_<UL|TL>"
    "table3": ("laser_svm_ul", "vision_logitboost_ul", "combined_ul"),
    "table7": ("combined_general",),
    "table8": ("no_speed_combined_general",),
    "fig8": ("corrupted_share", "supervised", "self_supervised"),
    "timings_s": None,
}
"""The top-level keys of results.json and, where fixed, the keys inside each."""


@dataclass(frozen=True)
class ReproducePlan:
    dataset: DatasetSpec
    shares: tuple[float, ...]
    online_duration_s: float
    online_degrade_from_s: float
    online_window_s: float
    online_every_n_tracks: int
    online_every_s: float
    online_bin_s: float
    fig6_n_init: int | None = None
    """EM starts of each kind in the Fig. 6 search; None: ``config.clustering.n_init``, the
    same EM as the unsupervised labeller's."""
    fig6_max_subset_size: int | None = None
    """Fig. 6 searches only the subsets of at most this many features (None: all). Quick: 4 (561
    of our 2047 subsets, 255 of the paper's 511; they hold the labeller's subset and the paper's
    Comb1/Comb2): all of them would cost ~165 CPU s on a 120 s log's ~55 tracks (ours ~130, the
    paper's 9 ~35), most of the quick run's 3 min on 2 cores."""


DEFAULT_PLAN = ReproducePlan(DatasetSpec(seeds=(3001, 3002), duration_s=600.0), (0.0, 0.2, 0.4, 0.6, 0.8, 1.0),
                             online_duration_s=240.0, online_degrade_from_s=120.0, online_window_s=90.0,
                             online_every_n_tracks=10, online_every_s=30.0, online_bin_s=20.0)
QUICK_PLAN = ReproducePlan(DatasetSpec(seeds=(3001,), duration_s=120.0), (0.0, 0.5, 1.0),
                           online_duration_s=70.0, online_degrade_from_s=35.0, online_window_s=35.0,
                           online_every_n_tracks=4, online_every_s=15.0, online_bin_s=15.0, fig6_n_init=2,
                           fig6_max_subset_size=4)


def check_results_schema(results: dict) -> None:
    """Raise ValueError unless ``results`` has exactly the results.json schema."""
    if set(results) != set(RESULTS_KEYS):
        raise ValueError(f"results.json keys {sorted(results)} != {sorted(RESULTS_KEYS)}")
    for k, sub in RESULTS_KEYS.items():
        if sub is not None and set(results[k]) != set(sub):
            raise ValueError(f"results.json[{k!r}] keys {sorted(results[k])} != {sorted(sub)}")
    for k, v in results["table2"].items():
        c, s, lab = k.split("_")
        if c not in ("logitboost", "svm", "ld") or s not in ("laser", "vision") or lab not in ("UL", "TL"):
            raise ValueError(f"table2 key {k!r}")
        if len(v) != 2:
            raise ValueError(f"table2[{k!r}] must be [mean, sd]")
    f8 = results["fig8"]
    if not (len(f8["corrupted_share"]) == len(f8["supervised"]) == len(f8["self_supervised"])):
        raise ValueError("fig8 lists differ in length")


def build_results(fig6: dict, cv, timings_s: dict) -> dict:
    """results.json from the Fig. 6 search, the CV result and the timings."""
    from trackstamp.experiments import tables

    res = {
        "fig6": {k: fig6[k] for k in RESULTS_KEYS["fig6"]},
        "table2": tables.table2(cv),
        "table3": tables.table3(cv),
        "table7": {"combined_general": cv.mean_sd("combined_general")},
        "table8": {"no_speed_combined_general": cv.mean_sd("no_speed_combined_general")},
        "fig8": tables.fig8(cv),
        "timings_s": timings_s,
    }
    check_results_schema(res)
    return res


def _pct(v) -> str:
    if v is None:
        return "–"
    if isinstance(v, (list, tuple)):
        return "–" if v[0] is None or not np.isfinite(v[0]) else f"{v[0]:.2f} ± {v[1]:.2f} %"
    return "–" if not np.isfinite(v) else f"{v:.2f} %"


def summary_rows(results: dict, fig6_feature_set: str = "ours") -> list[tuple[str, str, str]]:
    """(figure, ours, paper) rows for the command line's summary table; ``fig6_feature_set``
    (config ``clustering.fig6_feature_set``) names the features Fig. 6 searched."""
    f6, t3 = results["fig6"], results["table3"]
    on = "the paper's 9 features" if fig6_feature_set == "paper" else "trackstamp's 11 features"
    rows = [(f"Fig. 6: EM best subset accuracy ({on})", _pct(f6["em_best_accuracy"]), "92.81 %"),
            ("Fig. 6: EM on max speed only", _pct(f6["max_speed_only_accuracy"]), "63.69 %"),
            ("Fig. 6: hierarchical / spectral best", f"{_pct(f6['hierarchical_best_accuracy'])} / "
             f"{_pct(f6['spectral_best_accuracy'])}", "below EM (plot)")]
    for k, name in (("svm_laser_UL", "Table 2: SVM laser UL"), ("logitboost_vision_UL", "Table 2: LogitBoost vision UL"),
                    ("svm_laser_TL", "Table 2: SVM laser TL"), ("logitboost_vision_TL", "Table 2: LogitBoost vision TL")):
        if k in results["table2"]:
            p = paper.TABLE2[k]
            rows.append((name, _pct(results["table2"][k]), f"{p[0]:.2f} ± {p[1]:.2f} %"))
    rows.append(("Table 3: combined UL", _pct(t3["combined_ul"]), "96.49 ± 0.50 %"))
    rows.append(("Table 7: combined, general samples", _pct(results["table7"]["combined_general"]), "95.78 ± 0.09 %"))
    rows.append(("Table 8: general, no speed features", _pct(results["table8"]["no_speed_combined_general"]),
                 "94.46 ± 0.84 %"))
    f8 = results["fig8"]
    if f8["self_supervised"]:
        ss = np.array([m for m, _ in f8["self_supervised"]], dtype=np.float64)
        su = [m for m, _ in f8["supervised"]]
        worst = float(np.min(ss[np.isfinite(ss)])) if np.isfinite(ss).any() else float("nan")
        rows.append(("Fig. 8: self-supervised vision, worst level", _pct(worst), "> 90 %"))
        rows.append(("Fig. 8: supervised vision at 100 % corrupted", _pct(su[-1]), "~30-40 % (plot)"))
    t = results["timings_s"]
    if "total_s" in t:
        rows.append(("reproduce wall time", f"{t['total_s']:.0f} s", "–"))
    return rows


def _load_profile():
    from trackstamp.learning.profile import load_default_profile

    return load_default_profile()


def reproduce(out_dir: Path, *, quick: bool = False, config=None, progress: Callable[[float], None] | None = None,
              work_dir: Path | None = None, plan: ReproducePlan | None = None, profile=None,
              online: bool = True) -> dict:
    """Run every experiment; write ``out_dir/report.md``, ``figures/``, ``results.json``.

    ``work_dir`` (default ``out_dir/work``) keeps the simulated logs and the cached evaluation
    set, so a second run reuses them. Returns the results.json dict.
    """
    from trackstamp.config import TrackstampConfig
    from trackstamp.experiments.cv import CVSettings, run_cv
    from trackstamp.experiments.dataset import build_dataset
    from trackstamp.experiments.fig6 import fig6_options, run_fig6
    from trackstamp.io.atomic import ensure_dir
    from trackstamp.io.outputs import write_json

    t_start = time.perf_counter()
    out_dir = Path(out_dir)
    ensure_dir(out_dir / "figures")
    work_dir = Path(work_dir) if work_dir is not None else out_dir / "work"
    config = config or TrackstampConfig()
    plan = plan or (QUICK_PLAN if quick else DEFAULT_PLAN)
    profile = profile or _load_profile()
    step = _Progress(progress, {"dataset": 0.45, "fig6": 0.08, "cv": 0.3, "online": 0.15, "report": 0.02})
    timings: dict = {}
    notes: list[str] = []

    t = time.perf_counter()
    ds, examples = build_dataset(work_dir, plan.dataset, config=config, profile=profile)
    timings["dataset_s"] = time.perf_counter() - t
    step("dataset")
    logs = ds.info.get("logs", [])
    timings["simulate_s"] = float(sum(p.get("simulate_s", 0.0) for p in logs))
    timings["stream_s"] = float(sum(p.get("stream_s", 0.0) for p in logs))
    for k, v in ds.info.get("timings_s", {}).items():
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            timings[k] = v

    t = time.perf_counter()
    n_init = plan.fig6_n_init if plan.fig6_n_init is not None else config.clustering.n_init
    fig6_kw = {"n_jobs": 2, "n_init": n_init, "random_state": config.clustering.random_state,
               "spectral_k": config.clustering.spectral_k, "max_subset_size": plan.fig6_max_subset_size}
    feature_set = config.clustering.fig6_feature_set
    fig6 = run_fig6(ds.tracks, **fig6_kw, **fig6_options(config.clustering, profile, feature_set))
    timings["fig6_s"] = time.perf_counter() - t
    fig6["feature_set"] = feature_set
    fig6["shipped_labeller_accuracy"] = _shipped_labeller_accuracy(ds, config, profile)
    fig6_paper = None
    if feature_set != "paper":  # the paper's own search beside ours (extras, report)
        t = time.perf_counter()
        fig6_paper = run_fig6(ds.tracks, **fig6_kw, **fig6_options(config.clustering, profile, "paper"))
        fig6_paper["feature_set"] = "paper"
        timings["fig6_paper_features_s"] = time.perf_counter() - t
    step("fig6")

    t = time.perf_counter()
    settings = CVSettings(n_folds=config.evaluation.n_folds, random_state=config.evaluation.random_state,
                          shares=plan.shares, n_jobs=2)
    cv = run_cv(ds, config=config, profile=profile, settings=settings)
    timings["cv_s"] = time.perf_counter() - t
    step("cv")

    from trackstamp.experiments import tables

    for k, v in tables.timings(cv).items():
        timings[f"table4_{k}"] = v
    timings["table4_vision_features_per_roi_s"] = ds.info.get("timings_s", {}).get("vision_per_roi_s")

    online_res = None
    if online:
        t = time.perf_counter()
        try:
            from trackstamp.experiments.online import run_online_experiment

            online_res = run_online_experiment(
                work_dir, config=config, profile=profile, duration_s=plan.online_duration_s,
                degrade_from_s=plan.online_degrade_from_s, window_s=plan.online_window_s,
                every_n_tracks=plan.online_every_n_tracks, every_s=plan.online_every_s, bin_s=plan.online_bin_s)
        except Exception as e:  # noqa: BLE001 - the other experiments' results must still be written
            log.warning("online experiment failed: %s: %s", type(e).__name__, e)
            notes.append(f"online experiment failed: {type(e).__name__}: {e}")
        timings["online_s"] = time.perf_counter() - t
    step("online")

    timings["total_s"] = time.perf_counter() - t_start
    results = build_results(fig6, cv, timings)
    extras = _extras(ds, fig6, cv, online_res, plan, quick, fig6_paper)
    write_report(out_dir, results, extras, ds, fig6, cv, online_res, examples, plan, quick, notes, fig6_paper)
    timings["total_s"] = time.perf_counter() - t_start
    write_json(results, out_dir / "results.json")
    write_json(extras, out_dir / "extras.json")
    step("report")
    return results


class _Progress:
    def __init__(self, cb, weights: dict[str, float]) -> None:
        self.cb, self.weights, self.done = cb, weights, 0.0

    def __call__(self, name: str) -> None:
        self.done += self.weights.get(name, 0.0)
        if self.cb is not None:
            self.cb(min(1.0, self.done))


def _shipped_labeller_accuracy(ds, config, profile) -> float:
    """Percent of Fig. 6's tracks the pipeline's labeller gets right: EM anchored on the design
    classes, on the profile's subset (chosen on the design scenario) of the 11 stamp features,
    conditioned on the median range, with the labeller's prior (``label_kwargs``)."""
    from trackstamp.experiments.cv import profile_labeller
    from trackstamp.experiments.fig6 import fig6_tracks
    from trackstamp.stamps.features import ALL_FEATURE_NAMES

    feats, y = fig6_tracks(ds.tracks, ALL_FEATURE_NAMES)
    if len(feats) < len(LABELS):
        return float("nan")
    ul = profile_labeller(feats, profile=profile, **config.clustering.label_kwargs())
    return float(100.0 * np.mean(ul == y))


def _extras(ds, fig6: dict, cv, online_res, plan: ReproducePlan, quick: bool, fig6_paper: dict | None = None
            ) -> dict:
    from trackstamp.experiments import tables

    ex = {
        "units": "accuracies in percent, [mean, sd] over folds",
        "quick": quick,
        "dataset": {k: v for k, v in ds.info.items() if k != "logs"} | {"logs": ds.info.get("logs", [])},
        "fig6": {k: v for k, v in fig6.items() if k not in ("table", "curves")},
        "fig6_paper_features": ({k: v for k, v in fig6_paper.items() if k not in ("table", "curves")}
                                if fig6_paper is not None else None),
        "clustering_in_cv": cv.mean_sd("clustering"),
        "clustering_in_cv_samples": cv.mean_sd("clustering_samples"),
        "clustering_in_cv_hungarian": cv.mean_sd("clustering_matched"),
        "table5_confusion_counts": cv.confusion("combined_UL").tolist(),
        "table6_precision_recall": cv.precision_recall("combined_UL"),
        "table7_confusion_counts": cv.confusion("combined_general").tolist(),
        "table8_precision_recall_all": cv.precision_recall("combined_general"),
        "table8_precision_recall_no_speed": cv.precision_recall("no_speed_combined_general"),
        "table8_confusion_no_speed_counts": cv.confusion("no_speed_combined_general").tolist(),
        "general_including_out_of_view": cv.mean_sd("combined_general_all"),
        "fusion_vision_model": cv.fusion_vision_model,
        "combined_with_other_vision_models": {f"{k}_with_{o}_vision": cv.mean_sd(f"{k}_with_{o}_vision")
                                              for o in cv.other_fusion_models()
                                              for k in ("combined_UL", "combined_general")},
        "laser_svm_ul_general": cv.mean_sd("svm_laser_UL_general"),
        "vision_logitboost_ul_general": cv.mean_sd("logitboost_vision_UL_general"),
        "fig8_combined_supervised": cv.fig8("combined_supervised"),
        "fig8_combined_self_supervised": cv.fig8("combined_self_supervised"),
        "fig8_diagnostic_retrained_true_labels": cv.fig8("retrained_true_labels_diagnostic"),
        "fig8_vision_model": cv.fusion_vision_model,
        "fig8_supervised_vision_model": cv.fig8("supervised_vision_model"),
        "fig8_self_supervised_vision_model": cv.fig8("self_supervised_vision_model"),
        "fig8_ul_label_accuracy_train_roi": cv.mean_sd("clustering_samples_roi"),
        "table4": tables.timings(cv),
        "fold_counts": [f.counts for f in cv.folds],
        "labels": list(LABELS),
    }
    if online_res is not None:
        ex["online"] = {k: v for k, v in online_res.items() if k != "curves"}
    return ex


def write_report(out_dir: Path, results: dict, extras: dict, ds, fig6: dict, cv, online_res, examples,
                 plan: ReproducePlan, quick: bool, notes: list[str], fig6_paper: dict | None = None) -> Path:
    from trackstamp.experiments import tables
    from trackstamp.experiments.fig6 import feature_set_title, fig6_section, plot_fig6_panels
    from trackstamp.experiments.fig8 import plot_fig8
    from trackstamp.experiments.run_report import plot_confusion

    fig_dir = out_dir / "figures"
    info = ds.info
    spec = plan.dataset
    L = ["# trackstamp reproduce: the paper's tables and figures, ours beside theirs", "",
         f"{'Quick' if quick else 'Default'} run. Accuracies are in **percent**, mean / σ over the 5 folds of a "
         "cross-validation split **by track** (no track on both sides), always against the **true** labels "
         "(the Contract 2 rule: a segment belongs to the object whose box, grown by 0.3 m, holds most of its "
         "returns).", "",
         "## The data", "",
         f"Held-out simulated logs: scenario `{spec.scenario}`, seeds {list(spec.seeds)} (not design seeds; the design "
         f"profile comes from the `design` preset only), {spec.duration_s:.0f} s each, camera "
         f"{spec.camera_width_px}×{spec.camera_height_px} at 5 Hz. The paper: {paper.DATA['log']}.", "",
         "| | ours | paper |", "|---|---|---|",
         f"| tracks | {info.get('n_tracks')} | 364 |",
         f"| persistent tracks (with a stamp) | {info.get('n_persistent')} ({info.get('n_stamps')}) | 171 |",
         f"| samples (with a camera ROI) | {info.get('n_samples')} ({info.get('n_samples_roi')}) | 2822 |",
         "| samples by true class (bike / pedestrian / car) | "
         + " / ".join(str(info.get("class_counts_samples", {}).get(c, 0)) for c in LABELS) + " | bikes ≈ 6 % |", ""]
    if quick:
        L += ["Quick run: one shorter log (fewer tracks and samples than the default run, so wider σ); Fig. 6 with "
              "fewer EM initialisations" + (f", only subsets of at most {plan.fig6_max_subset_size} features"
                                             if plan.fig6_max_subset_size else ", every subset")
              + "; fewer corruption levels in Fig. 8.", ""]
    # Fig. 6
    runs = [fig6] + ([fig6_paper] if fig6_paper is not None else [])
    plot_fig6_panels([(r["curves"], f"{feature_set_title(r)}: {r['n_subsets']} subsets, {r['n_tracks']} tracks")
                      for r in runs], fig_dir / "fig6.png")
    L += fig6_section(fig6, fig6_paper, fig6.get("shipped_labeller_accuracy"))
    L += _table1_and_pictures(ds, examples, fig_dir)
    # Tables 2-8
    L += tables.tables_markdown(cv)
    for key, title in (("combined_UL", "combined, persistent samples"), ("combined_general", "combined, general samples"),
                       ("no_speed_combined_general", "combined, general, no speed features")):
        p = fig_dir / f"confusion_{key}.png"
        plot_confusion(cv.confusion(key), title, p)
        L += ["", f"![{title}](figures/{p.name})"]
    L += ["", "## Table 4: computation times (ours, this 2-core machine, one BLAS thread per fold worker)", "",
          "| | training, per training set (s) | inference, per sample | paper training (s) | paper inference (s) |",
          "|---|---|---|---|---|"]
    t4 = extras["table4"]
    L += [f"| Unsupervised labelling (EM) | {_s(t4['em_labelling_s'])} | – | 25.18 / 9.87 | – |",
          f"| SVM for laser (UL) | {_s(t4['svm_laser_train_s'])} | {_ms(t4['svm_laser_infer_per_sample_s'])} | "
          "0.44 / 0.03 | 0.02 / 0.01 |",
          f"| LogitBoost for vision (UL) | {_s(t4['logitboost_vision_train_s'])} | "
          f"{_ms(t4['logitboost_vision_infer_per_sample_s'])} | 21.65 / 0.62 | 0.41 / 0.02 |",
          f"| vision features ({ds.X_vision.shape[1]}), per ROI | – | "
          f"{_ms([results['timings_s'].get('table4_vision_features_per_roi_s') or float('nan'), 0.0])} | – | – |",
          "", "The paper's times are Matlab's; its vision inference time includes the feature extraction.", ""]
    # Fig. 8
    f8 = results["fig8"]
    curves = {"supervised": f8["supervised"], "self_supervised": f8["self_supervised"],
              "combined_supervised": extras["fig8_combined_supervised"],
              "combined_self_supervised": extras["fig8_combined_self_supervised"],
              "retrained_true_labels_diagnostic": extras["fig8_diagnostic_retrained_true_labels"]}
    vm = extras.get("fig8_vision_model", "logitboost")
    if vm != "logitboost":  # the fusion's vision classifier beside the paper's LogitBoost
        curves["supervised_vision_model"] = extras["fig8_supervised_vision_model"]
        curves["self_supervised_vision_model"] = extras["fig8_self_supervised_vision_model"]
    plot_fig8(f8["corrupted_share"], curves, fig_dir / "fig8.png", "general samples, 5-fold CV")
    L += ["## Fig. 8: corrupted camera", "",
          "A share of the ROIs (the same nested sets in training and test folds) gets i.i.d. N(0, 1) noise on each "
          "RGB channel scaled to [0, 1], clipped, before the vision features: added to the ROI at camera resolution, "
          "then resized to the pipeline's 64 × 64 crop and stored as its JPEG, as if the camera had delivered the "
          "noisy ROI" + ("" if extras.get("dataset", {}).get("fig8_corruption", "camera_resolution") == "camera_resolution"
                         else " (this set: added to the 64 × 64 crops, the harsher case)")
          + ". (i) *Supervised*: vision LogitBoost trained once on clean data with "
          "true labels, tested on corrupted data; (ii) *self-supervised*: retrained on the corrupted training fold "
          "with the fold's own unsupervised (stamp) labels. As in the paper's Fig. 8, the figure in results.json is "
          "the **vision** classifier on general samples; the dotted curves add the laser SVM by Bayesian averaging "
          "(combined). The green dashed curve is a **diagnostic, not the paper's**: the same retraining on the "
          "corrupted training fold but with the **true** labels, i.e. the self-supervised curve with perfect labels. "
          "The self-supervised curve cannot exceed the accuracy of the labels it learns from: "
          f"{_pct(extras['fig8_ul_label_accuracy_train_roi'])} of the training ROIs' unsupervised labels are right "
          "(samples on a labelled object).", "", "![Fig. 8](figures/fig8.png)", "",
          "| corrupted | supervised (vision) | self-supervised (vision) | supervised, combined | self-supervised, combined "
          "| diagnostic: retrained on true labels (vision) |"
          + (f" supervised, {vm} | self-supervised, {vm} |" if vm != "logitboost" else ""),
          "|---|---|---|---|---|---|" + ("---|---|" if vm != "logitboost" else "")]
    for i, s in enumerate(f8["corrupted_share"]):
        def cell(v, i=i):
            return _pct(v[i]) if i < len(v) else "–"
        L.append(f"| {s:.0f} % | {cell(f8['supervised'])} | {cell(f8['self_supervised'])} | "
                 f"{cell(extras['fig8_combined_supervised'])} | {cell(extras['fig8_combined_self_supervised'])} | "
                 f"{cell(extras['fig8_diagnostic_retrained_true_labels'])} |"
                 + (f" {cell(extras['fig8_supervised_vision_model'])} | {cell(extras['fig8_self_supervised_vision_model'])} |"
                    if vm != "logitboost" else ""))
    L += ["", f"Paper: {paper.FIG8}."
          + (f" The last two columns (dash-dotted) are the same two curves with the fusion's vision classifier "
             f"(`classifier.vision_model` = {vm}); results.json keeps the paper's LogitBoost." if vm != "logitboost"
             else ""), ""]
    # online
    L += _online_section(online_res, fig_dir)
    # timings
    t = results["timings_s"]
    L += ["## Wall times of this run (s)", "", "| step | s |", "|---|---|"]
    for k, v in t.items():
        if isinstance(v, (int, float)) and v is not None:
            L.append(f"| {k} | {v:.3g} |")
    if notes:
        L += ["", "## Notes", ""] + [f"- {n}" for n in notes]
    path = out_dir / "report.md"
    path.write_text("\n".join(L) + "\n")
    return path


def _s(ms) -> str:
    if ms is None or ms[0] is None or not np.isfinite(ms[0]):
        return "–"
    return f"{ms[0]:.3f} / {ms[1]:.3f}"


def _ms(ms) -> str:
    """Seconds as milliseconds (per-sample inference)."""
    if ms is None or ms[0] is None or not np.isfinite(ms[0]):
        return "–"
    return f"{1e3 * ms[0]:.3f} / {1e3 * ms[1]:.3f} ms"


def _table1_and_pictures(ds, examples, fig_dir: Path) -> list[str]:
    """Table 1 (stamp features of a car and a pedestrian) and Fig. 3–5 pictures when available."""
    from trackstamp.stamps.features import FEATURE_NAMES

    L = ["## Table 1 and Fig. 3–5: stamps", ""]
    tr = ds.tracks[ds.tracks["has_stamp"] & ds.tracks["gt_moving"]]
    picked = []
    for c in ("car", "pedestrian", "bike"):
        g = tr[tr["gt_label"] == c]
        if len(g):
            picked.append((c, g.sort_values("n_scans").iloc[len(g) // 2]))
    if picked:
        L += ["Stamp features of the median-length persistent track of each class (ours; the paper's Table 1 shows a "
              "car and a pedestrian):", "", "| feature | " + " | ".join(c for c, _ in picked) + " |",
              "|---|" + "---|" * len(picked)]
        for f in FEATURE_NAMES:
            L.append(f"| {f} | " + " | ".join(f"{row[f]:.3g}" for _, row in picked) + " |")
        L.append("")
    try:
        from trackstamp.experiments.fig_stamps import plot_stamp_comparison, plot_track_stamp
        from trackstamp.stamps.features import (
            LEVEL_FEATURE_NAMES,
            level_feature_table,
            stamp_features,
        )
    except ImportError:
        return L + ["(stamp pictures: `experiments/fig_stamps.py` not available)", ""]
    label_of = ds.tracks.set_index("track_uid")["gt_label"]
    chosen: dict[str, tuple] = {}
    for uid, summary, res in examples:  # the longest stamps of each log, in that order
        c = label_of.get(uid)
        if c in LABELS and c not in chosen:
            chosen[c] = (uid, summary, res)
    drawn = []
    try:
        if chosen:
            names = [c for c in ("car", "pedestrian", "bike") if c in chosen]
            plot_stamp_comparison({c: chosen[c][2] for c in names}, fig_dir / "fig5_table1.png")
            drawn.append(("Fig. 5 / Table 1: aligned segments and stamp levels", "fig5_table1.png"))
            L += ["Table 1 (ours): per-level stamp features of the longest "
                  + " and ".join(names) + " tracks among the kept examples:", "",
                  "| track | level | " + " | ".join(LEVEL_FEATURE_NAMES) + " |", "|---|---|" + "---|" * 4]
            for c in names:
                for lvl, row in enumerate(level_feature_table(chosen[c][2].stamp)):
                    L.append(f"| {c} | {lvl + 1} | " + " | ".join(f"{v:.2f}" for v in row) + " |")
            L.append("")
        for c, (uid, _summary, res) in chosen.items():
            p = fig_dir / f"fig3_4_{c}.png"
            plot_track_stamp(res, stamp_features(res.stamp), p)
            drawn.append((f"Fig. 3-4: {c} track {uid}: raw and aligned segments, stamp levels", p.name))
    except Exception as e:  # noqa: BLE001 - a picture must never sink the report
        log.warning("stamp pictures skipped: %s", e)
    if not drawn and not examples:  # dataset from cache: the pictures of the first run
        drawn = [(p.stem, p.name) for p in sorted(fig_dir.glob("fig*_*.png")) if not p.name.startswith(("fig6", "fig8"))]
    for title, name in drawn:
        L += [f"![{title}](figures/{name})", ""]
    return L


def _online_section(res, fig_dir: Path) -> list[str]:
    L = ["## Online retraining with a degrading camera", ""]
    if res is None:
        return L + ["Not run (see the notes).", ""]
    from trackstamp.experiments.online import plot_online

    plot_online(res, fig_dir / "online.png")
    L += [f"One held-out `campus` log (seed {res['seed']}, {res['duration_s']:.0f} s); the camera gets "
          f"`{res['degrade_kind']}` from {res['degrade_from_s']:.0f} s on. *Online*: retrained in the background "
          f"(every {res['every_n_tracks']} new persistent tracks or {res['every_s']:.0f} s of log time) on the last "
          f"{res['window_s']:.0f} s of self-labelled samples; *trained once*: no retraining after the degradation. "
          "Each sample is classified on arrival with the models current then.", "", "![online](figures/online.png)", "",
          "| run | retrains | vision before / after | fused before / after | front-end frame time p99, fit running / idle (ms) |",
          "|---|---|---|---|---|"]
    for name, r in res["runs"].items():
        def p(v):
            return "–" if v is None else f"{100 * v:.1f} %"

        fb, fi = r["frame_time_fit_running"], r["frame_time_no_fit"]
        ms = (f"{1e3 * fb['p99_s']:.1f} / {1e3 * fi['p99_s']:.1f}" if fb["p99_s"] is not None and fi["p99_s"]
              is not None else "–")
        L.append(f"| {name} | {r['n_retrains']} | {p(r['vision_before'])} / {p(r['vision_after'])} | "
                 f"{p(r['fused_before'])} / {p(r['fused_after'])} | {ms} |")
    return L + [""]


def load_results(path: Path) -> dict:
    return json.loads(Path(path).read_text())
