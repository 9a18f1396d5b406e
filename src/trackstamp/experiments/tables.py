"""Tables 2–8 of the paper from a ``CVResult``: the results.json figures and the report's markdown."""

from __future__ import annotations

import numpy as np

from trackstamp.experiments import paper
from trackstamp.experiments.cv import CLASSIFIERS, SENSORS, CVResult
from trackstamp.records import LABELS


def fmt(ms, digits: int = 2) -> str:
    if ms is None:
        return "–"
    m, s = ms
    if m is None or not np.isfinite(m):
        return "–"
    return f"{m:.{digits}f} / {s:.{digits}f}"


def table2(cv: CVResult) -> dict[str, list[float]]:
    return {f"{c}_{s}_{lab}": cv.mean_sd(f"{c}_{s}_{lab}") for c in cv.settings.classifiers for s in SENSORS
            for lab in ("UL", "TL")}


def table3(cv: CVResult) -> dict[str, list[float]]:
    return {"laser_svm_ul": cv.mean_sd("svm_laser_UL"), "vision_logitboost_ul": cv.mean_sd("logitboost_vision_UL"),
            "combined_ul": cv.mean_sd("combined_UL")}


def fig8(cv: CVResult) -> dict:
    return {"corrupted_share": [100.0 * s for s in cv.settings.shares], "supervised": cv.fig8("supervised"),
            "self_supervised": cv.fig8("self_supervised")}


def timings(cv: CVResult) -> dict[str, list[float]]:
    """Table 4: training per whole training set (s), inference per sample (s), mean / sd over folds."""
    return {"em_labelling_s": cv.timing("em_labelling_s"),
            "svm_laser_train_s": cv.timing("svm_laser_UL_train_s"),
            "svm_laser_infer_per_sample_s": cv.timing("svm_laser_UL_infer_per_sample_s"),
            "logitboost_vision_train_s": cv.timing("logitboost_vision_UL_train_s"),
            "logitboost_vision_infer_per_sample_s": cv.timing("logitboost_vision_UL_infer_per_sample_s")}


def _confusion_md(cm: np.ndarray, paper_rows=None) -> list[str]:
    cm = np.asarray(cm, dtype=np.float64)
    rows = cm.sum(axis=1, keepdims=True)
    share = 100.0 * np.divide(cm, rows, out=np.zeros_like(cm), where=rows > 0)
    head = "| true \\ predicted | " + " | ".join(LABELS) + " | samples |"
    out = [head, "|---|" + "---|" * (len(LABELS) + 1)]
    for i, c in enumerate(LABELS):
        cells = []
        for j in range(len(LABELS)):
            p = f" (paper {paper_rows[i][j]:.2f})" if paper_rows is not None else ""
            cells.append(f"{share[i, j]:.2f}{p}")
        out.append(f"| {c} | " + " | ".join(cells) + f" | {int(cm[i].sum())} |")
    return out


def _pr_md(pr: dict, paper_pr: dict | None, label: str = "") -> list[str]:
    out = []
    for kind in ("precision", "recall"):
        cells = []
        for c in LABELS:
            ours = fmt(pr[c][kind])
            theirs = paper_pr[kind][c] if paper_pr is not None else None
            cells.append(ours + (f" (paper {theirs[0]:.2f} / {theirs[1]:.2f})" if theirs else ""))
        out.append(f"| {kind}{label} | " + " | ".join(cells) + " |")
    return out


def tables_markdown(cv: CVResult) -> list[str]:
    """Tables 2, 3, 5, 6, 7, 8 with ours beside the paper's (all percent, mean / sd over folds)."""
    L: list[str] = []
    L += ["## Table 2: supervised classifiers, persistent tracks' samples (mean / σ, %)", "",
          "| classifier | laser UL | laser TL | vision UL | vision TL |", "|---|---|---|---|---|"]
    for c in CLASSIFIERS:
        if c not in cv.settings.classifiers:
            continue
        cells = []
        for s in SENSORS:
            for lab in ("UL", "TL"):
                k = f"{c}_{s}_{lab}"
                cells.append(f"**{fmt(cv.mean_sd(k))}** ({fmt(paper.TABLE2[k])})")
        L.append(f"| {c} | " + " | ".join(cells) + " |")
    L += ["", f"Clustering (unsupervised label) accuracy inside the CV, training-fold persistent tracks: "
          f"**{fmt(cv.mean_sd('clustering'))}** (paper {fmt(paper.CLUSTERING_IN_CV)}); "
          f"per training sample: {fmt(cv.mean_sd('clustering_samples'))}; the same clusters matched to the "
          f"true labels one-to-one (Hungarian) instead of named by the profile's prototypes: "
          f"{fmt(cv.mean_sd('clustering_matched'))}. Only tracks on a labelled object count; EM itself runs on "
          f"every persistent track of the training fold, as the system must.", "",
          "Bold: ours; in brackets: the paper's.", ""]
    L += ["## Table 3: combined classifier, persistent samples (%)", "", "| | ours | paper |", "|---|---|---|"]
    for k, name in (("svm_laser_UL", "SVM for laser (UL)"), ("logitboost_vision_UL", "LogitBoost for vision (UL)"),
                    ("combined_UL", "Combined (UL)")):
        pk = {"svm_laser_UL": "laser_svm_ul", "logitboost_vision_UL": "vision_logitboost_ul",
              "combined_UL": "combined_ul"}[k]
        L.append(f"| {name} | {fmt(cv.mean_sd(k))} | {fmt(paper.TABLE3[pk])} |")
    fv = getattr(cv, "fusion_vision_model", "logitboost")
    if fv != "logitboost":
        L += ["", f"The combined classifier fuses the laser SVM with the vision **{fv}** "
              f"(`classifier.vision_model`; {fv} for vision UL: {fmt(cv.mean_sd(f'{fv}_vision_UL'))}), not the "
              "paper's LogitBoost, whose figure stays in the row above."]
    others = cv.other_fusion_models()
    if others:
        L += ["", "The same fusion with another vision classifier of Table 2 (same folds, laser SVM and "
              "weights; `classifier.vision_model` chooses): " + "; ".join(
                  f"{o}: persistent {fmt(cv.mean_sd(f'combined_UL_with_{o}_vision'))}, general "
                  f"{fmt(cv.mean_sd(f'combined_general_with_{o}_vision'))}" for o in others) + "."]
    L += ["", "## Table 5: confusion matrix of the combined classifier, persistent samples (% of the true class, "
          "summed over the folds)", ""]
    L += _confusion_md(cv.confusion("combined_UL"), paper.TABLE5)
    L += ["", "## Table 6: precision and recall of the combined classifier, persistent samples (mean / σ over folds, %)",
          "", "| | " + " | ".join(LABELS) + " |", "|---|---|---|---|"]
    L += _pr_md(cv.precision_recall("combined_UL"), paper.TABLE6)
    L += ["", "## Table 7: combined classifier on general samples (all tracks, persistent or not)", "",
          f"Accuracy **{fmt(cv.mean_sd('combined_general'))}** (paper {fmt(paper.TABLE7['combined_general'])}); "
          f"laser SVM alone {fmt(cv.mean_sd('svm_laser_UL_general'))}, vision LogitBoost alone "
          f"{fmt(cv.mean_sd('logitboost_vision_UL_general'))}, the fused vision model "
          f"({getattr(cv, 'fusion_vision_model', 'logitboost')}) alone "
          f"{fmt(cv.mean_sd('fused_vision_UL_general'))}; including the samples outside the camera's view "
          f"(laser only there): {fmt(cv.mean_sd('combined_general_all'))}.", ""]
    L += _confusion_md(cv.confusion("combined_general"), paper.TABLE7["confusion"])
    L += ["", "## Table 8: general samples, with and without the two speed laser features", "",
          f"Without `speed` and `max_speed`: **{fmt(cv.mean_sd('no_speed_combined_general'))}** "
          f"(paper {fmt(paper.TABLE8['no_speed_combined_general'])}).", "",
          "| | " + " | ".join(LABELS) + " |", "|---|---|---|---|"]
    pr_all = cv.precision_recall("combined_general")
    pr_ns = cv.precision_recall("no_speed_combined_general")
    p8 = paper.TABLE8
    L += _pr_md({c: {"precision": pr_all[c]["precision"], "recall": pr_all[c]["recall"]} for c in LABELS},
                {"precision": p8["precision_all"], "recall": p8["recall_all"]}, " (all features)")
    L += _pr_md({c: {"precision": pr_ns[c]["precision"], "recall": pr_ns[c]["recall"]} for c in LABELS},
                {"precision": p8["precision_no_speed"], "recall": p8["recall_no_speed"]}, " (no speed)")
    L += ["", "Confusion without the speed features:", ""]
    L += _confusion_md(cv.confusion("no_speed_combined_general"))
    return L
