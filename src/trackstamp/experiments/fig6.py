"""Fig. 6 (paper §4.4): clustering error of every stamp-feature subset, three methods, sorted.

The tracks are the evaluation set's persistent tracks that have a stamp and follow a moving,
labelled object (true label by the Contract 2 rule); the search itself is
``learning.selection.subset_search`` (511 subsets × EM / hierarchical / locally scaled
spectral, clusters matched to labels by the Hungarian method).

The paper's figure is the default (the 9 features of eq. 9, standardised). ``names`` and
``log_features`` run the same search on other features, e.g. the paper's 9 plus the two
motion-frame extents of ``stamps.features.motion_extents`` (2047 subsets), with count, speed
and extent features taken as log(1 + x) first (``learning.selection.LOG_FEATURES``).

Three EM curves. The paper does not say how its EM was started. "EM (free)" reads it literally:
``n_init`` k-means and ``n_init`` random starts per subset, the fit of highest likelihood kept.
On our tracks the highest-likelihood mixture of three is rarely the class partition (it splits
the cars and lumps the bikes, under a tenth of the tracks), so with a ``profile`` that holds
``design_class_stats`` there is "EM (design start)": the same maximum-likelihood EM from one
start, the design set's class Gaussians restricted to the subset (means, covariances, shares of
the ``design`` scenario's tracks, never the evaluation set's); the evaluation tracks alone then
re-estimate every parameter. The paper uses its annotated design set to choose the subset; here it
also gives the start.

The third, "EM (design prior)" (``prior_strength``, config ``clustering.fig6_prior_strength``, default
100 tracks per component): the EM the unsupervised labeller runs (``label_tracks``
``init="anchored"``), i.e. maximum a posteriori EM (``clustering.AnchoredGaussianMixture``) whose
component c has a Normal-inverse-Wishart prior at design class c's Gaussian restricted to the
subset (the same restricted Gaussians as the design start, the same start), worth
``prior_strength`` tracks; the mixing weights are free. Why: from the design start, ML EM lets a
component drift off its class: on campus 3101+3102 the bike component grew to 14 % of the tracks
(8.5 % bikes), taking 19 cars and 17 pedestrians. The prior keeps each component near its design
class while the evaluation tracks still move it. Best subset, ML design start -> prior 25 / 50 /
100 / 200 on 3101+3102 (555 tracks; true-class Gaussians 92.6 %): 89.0 -> 88.3 / 89.9 / 91.5 /
91.5 %; 100 (the labeller's strength) on 44+53 (472 tracks): 90.7 -> 91.3 % (true-class
Gaussians 91.3 %); on the session-7 reproduce tracks (campus 3001+3002, 500 tracks, shipped
profile) 85.2 -> 87.8 % (true-class Gaussians 90.8 %). On 3101+3102, ML EM's best subset, the
bike component 14.1 -> 11.5 % of the tracks, cars in it 19 -> 11, pedestrians 17 -> 12.
``em_best_accuracy`` (results.json) is the design-prior EM when it ran, else
the design-start EM, else the free EM; all EM curves are in the figure and the extras.

A supervised reference goes with them (``selection.class_gaussian_accuracy``): the Bayes rule
of the class Gaussians fitted to the evaluation tracks' TRUE labels, in sample, best subset:
what a 3-Gaussian mixture gives when it lands exactly on the classes. ``fig6_markdown``
writes the report's section (what each curve is, every figure beside the paper's).
"""

from __future__ import annotations

import logging
import time
from pathlib import Path

import numpy as np
import pandas as pd

from trackstamp.experiments.plotting import finish_figure

log = logging.getLogger(__name__)

METHOD_TITLES = {"em": "EM (free)", "em_design": "EM (design start)", "em_design_prior": "EM (design prior)",
                 "hierarchical": "Hierarchical Clust.", "spectral": "Spectral Clust. (LS)"}


def fig6_tracks(tracks: pd.DataFrame, names: tuple[str, ...] | None = None) -> tuple[pd.DataFrame, np.ndarray]:
    """(stamp features ``names``, default the paper's 9, true labels) of the persistent moving
    labelled tracks with a stamp."""
    from trackstamp.stamps.features import FEATURE_NAMES

    names = FEATURE_NAMES if names is None else tuple(names)
    keep = tracks["has_stamp"].to_numpy(dtype=bool) & tracks["gt_moving"].to_numpy(dtype=bool) \
        & tracks["gt_label"].notna().to_numpy()
    t = tracks[keep]
    feats = t.set_index("track_uid")[list(names)]
    finite = np.isfinite(feats.to_numpy(dtype=np.float64)).all(axis=1)
    return feats[finite], t["gt_label"].to_numpy(dtype=object)[finite]


CURVE_DESCRIPTIONS = {
    "em": "EM (free): full-covariance Gaussian mixture of 3, {n_init} k-means and {n_init} random starts per subset, "
          "the fit of highest likelihood kept (the paper's EM, whose starts it does not state)",
    "em_design": "EM (design start): the same maximum-likelihood EM from one start per subset, the design set's three "
                 "class Gaussians (means, covariances, shares of the design scenario's tracks) restricted to the "
                 "subset; every parameter then re-estimated from these tracks alone",
    "em_design_prior": "EM (design prior): the unsupervised labeller's EM, maximum a posteriori EM from the same start "
                       "whose component c keeps a Normal-inverse-Wishart prior at design class c's Gaussian restricted "
                       "to the subset, worth {tau:g} tracks (mixing weights free)",
    "hierarchical": "Hierarchical: agglomerative clustering into 3, Ward linkage",
    "spectral": "Spectral (LS): locally scaled affinity (sigma_i = distance to the K = {k}th neighbour), "
                "scikit-learn spectral clustering into 3",
}


def fig6_options(clustering, profile) -> dict:
    """``run_fig6`` keyword arguments from a ``ClusteringConfig`` and the run's profile:
    ``profile`` when ``fig6_design_start`` (else None: free EM only), the config's
    ``log_features`` among the paper's 9 when ``fig6_log_features``, and ``fig6_prior_strength``."""
    from trackstamp.stamps.features import FEATURE_NAMES

    logf = tuple(n for n in clustering.log_features if n in FEATURE_NAMES) if clustering.fig6_log_features else ()
    return {"profile": profile if clustering.fig6_design_start else None, "log_features": logf,
            "prior_strength": clustering.fig6_prior_strength}


def run_fig6(tracks: pd.DataFrame, *, n_jobs: int = 2, n_init: int = 5, spectral_k: int = 5,
             random_state: int = 0, max_subset_size: int | None = None,
             names: tuple[str, ...] | None = None, log_features: tuple[str, ...] = (),
             profile=None, prior_strength: float | None = None) -> dict:
    """The search and its figures: best accuracy per method (percent), max-speed-only (EM),
    the best EM subsets, the sorted error curves, the full table and the time taken.

    ``max_subset_size`` limits the subsets searched (only for very quick runs; None = all 511).
    ``names`` (default the paper's 9) and ``log_features`` (taken as log(1 + x) before the
    search's standardisation; default none, as the paper): see the module doc.
    ``profile``: a ``DesignProfile``; when it holds ``design_class_stats`` the design-start EM
    runs too, and with ``prior_strength`` (tracks per component; None: not run) the design-prior
    EM; the last of these that ran is the "EM" of ``em_best_accuracy`` / ``max_speed_only_accuracy`` /
    ``best_subsets`` (``em_method`` says which EM they are; ``em_free_*``, ``em_design_*`` and
    ``em_design_prior_*`` give each).
    """
    from trackstamp.learning.selection import (
        DESIGN_EM,
        DESIGN_PRIOR_EM,
        SEARCH_METHODS,
        best_subsets,
        class_gaussian_accuracy,
        log_columns,
        sorted_error_curves,
        subset_accuracy,
        subset_search,
    )
    from trackstamp.learning.selection import summary as sel_summary
    from trackstamp.stamps.features import FEATURE_NAMES

    names = FEATURE_NAMES if names is None else tuple(names)
    feats, y = fig6_tracks(tracks, names)
    design = None
    if profile is not None:
        try:
            design = profile.design_class_gaussians(names, log_features)
        except KeyError as e:
            log.warning("Fig. 6: no design-start EM (%s); free EM only", e)
    if log_features:
        feats = pd.DataFrame(log_columns(feats.to_numpy(dtype=np.float64), names, tuple(log_features)),
                             index=feats.index, columns=feats.columns)
    prior = design is not None and prior_strength is not None
    methods = SEARCH_METHODS + ((DESIGN_EM,) if design is not None else ()) + ((DESIGN_PRIOR_EM,) if prior else ())
    t = time.perf_counter()
    table = subset_search(feats, y, methods=methods, n_jobs=n_jobs, n_init=n_init, spectral_k=spectral_k,
                          random_state=random_state, names=names, design_gaussians=design,
                          **({"design_prior_strength": float(prior_strength)} if prior else {}))
    if max_subset_size is not None:
        table = table[table["n_features"] <= max_subset_size].reset_index(drop=True)
    elapsed = time.perf_counter() - t
    summ = sel_summary(table).set_index("method")
    em = DESIGN_PRIOR_EM if prior else DESIGN_EM if design is not None else "em"
    best = best_subsets(table, em, top=5)

    def speed_only(m: str) -> float:
        try:
            return 100.0 * subset_accuracy(table, ("max_speed",), m)
        except KeyError:
            return float("nan")

    def best_of(m: str) -> float | None:
        return 100.0 * float(summ.loc[m, "best_accuracy"]) if m in summ.index else None

    desc = {m: CURVE_DESCRIPTIONS[m].format(n_init=n_init, k=spectral_k, tau=prior_strength or 0.0) for m in methods}
    ceiling = class_gaussian_accuracy(feats, y, names=names)
    if max_subset_size is not None:
        ceiling = ceiling[ceiling["n_features"] <= max_subset_size]
    top = ceiling.sort_values(["accuracy", "n_features"], ascending=[False, True]).iloc[0]
    return {
        "em_best_accuracy": best_of(em),
        "hierarchical_best_accuracy": best_of("hierarchical"),
        "spectral_best_accuracy": best_of("spectral"),
        "max_speed_only_accuracy": speed_only(em),
        "best_subsets": [list(s) for s in best["subset"]],
        "best_subset_accuracies": [100.0 * float(a) for a in best["accuracy"]],
        "em_method": em,
        "em_free_best_accuracy": best_of("em"),
        "em_free_best_subset": list(summ.loc["em", "best_subset"]),
        "em_free_max_speed_only_accuracy": speed_only("em"),
        "em_design_best_accuracy": best_of(DESIGN_EM),
        "em_design_best_subset": list(summ.loc[DESIGN_EM, "best_subset"]) if design is not None else None,
        "em_design_max_speed_only_accuracy": speed_only(DESIGN_EM) if design is not None else None,
        "em_design_prior_strength": float(prior_strength) if prior else None,
        "em_design_prior_best_accuracy": best_of(DESIGN_PRIOR_EM),
        "em_design_prior_best_subset": list(summ.loc[DESIGN_PRIOR_EM, "best_subset"]) if prior else None,
        "em_design_prior_max_speed_only_accuracy": speed_only(DESIGN_PRIOR_EM) if prior else None,
        "class_gaussian_accuracy": 100.0 * float(top["accuracy"]),
        "class_gaussian_subset": list(top["subset"]),
        "median_accuracy": {m: 100.0 * float(summ.loc[m, "median_accuracy"]) for m in summ.index},
        "curve_descriptions": desc,
        "features": list(names),
        "log_features": [n for n in names if n in tuple(log_features)],
        "curves": sorted_error_curves(table),
        "n_tracks": int(len(y)),
        "class_counts": {c: int((y == c).sum()) for c in np.unique(y)},
        "n_subsets": int(table["subset"].map(tuple).nunique()),
        "search_s": elapsed,
        "table": table,
    }


def fig6_markdown(f6: dict, paper_em: float = 92.81, paper_speed: float = 63.69) -> list[str]:
    """Report lines (markdown) for a ``run_fig6`` result: what each curve is, every EM figure
    beside the paper's, the class-Gaussian reference, and why EM falls short when it does."""
    def pct(v):
        return "–" if v is None or not np.isfinite(v) else f"{v:.2f} %"

    desc = f6.get("curve_descriptions", {})
    feats = ", ".join(f6.get("features", []))
    logf = f6.get("log_features") or []
    L = [f"Features: {feats}" + (f"; {', '.join(logf)} taken as log(1 + x)" if logf else "")
         + "; then standardised over these tracks. The curves:", ""]
    L += [f"- {d}." for d in desc.values()]
    L += ["", "| figure | ours | paper |", "|---|---|---|"]
    if f6.get("em_design_prior_best_accuracy") is not None:
        L += [f"| EM (design prior, {f6['em_design_prior_strength']:g} tracks), best subset | "
              f"{pct(f6['em_design_prior_best_accuracy'])} {{{', '.join(f6['em_design_prior_best_subset'])}}} | "
              f"{paper_em:.2f} % |",
              f"| EM (design prior), max speed alone | {pct(f6['em_design_prior_max_speed_only_accuracy'])} | "
              f"{paper_speed:.2f} % |"]
    if f6.get("em_design_best_accuracy") is not None:
        L += [f"| EM (design start), best subset | {pct(f6['em_design_best_accuracy'])} "
              f"{{{', '.join(f6['em_design_best_subset'])}}} | {paper_em:.2f} % |",
              f"| EM (design start), max speed alone | {pct(f6['em_design_max_speed_only_accuracy'])} | "
              f"{paper_speed:.2f} % |"]
    L += [f"| EM (free), best subset | {pct(f6['em_free_best_accuracy'])} {{{', '.join(f6['em_free_best_subset'])}}} | "
          f"{paper_em:.2f} % |",
          f"| EM (free), max speed alone | {pct(f6['em_free_max_speed_only_accuracy'])} | {paper_speed:.2f} % |",
          f"| hierarchical, best subset | {pct(f6['hierarchical_best_accuracy'])} | below EM (plot) |",
          f"| spectral (LS), best subset | {pct(f6['spectral_best_accuracy'])} | slightly below EM |",
          f"| reference: class Gaussians of the TRUE labels (QDA, in sample), best subset | "
          f"{pct(f6['class_gaussian_accuracy'])} {{{', '.join(f6['class_gaussian_subset'])}}} | – |", "",
          f"results.json's `em_best_accuracy`, `max_speed_only_accuracy` and `best_subsets` are those of "
          f"**{METHOD_TITLES.get(f6['em_method'], f6['em_method'])}**.", ""]
    em = f6["em_best_accuracy"]
    others = max(f6["hierarchical_best_accuracy"], f6["spectral_best_accuracy"])
    if em < paper_em:
        L += [f"EM stays below the paper's {paper_em:.2f} %. The three Gaussians fitted to these tracks' TRUE classes "
              f"themselves classify at best {pct(f6['class_gaussian_accuracy'])} of them (row above): that is where a "
              "mixture of three Gaussians lands when its EM finds the classes exactly, so on these features EM cannot "
              "be expected to reach the paper's figure. Compactness and 8-connectivity add up to 8 on every level "
              "(as in the paper's Table 1), so the 9 features hold 7 independent ones, and bikes and cars share "
              "speeds in the simulated campus, so bikes overlap cars and pedestrians in every subset of the 9. "
              "The paper scores its Fig. 6 on the annotated design set it chose the subset on (its footnote 2); "
              "these are held-out tracks. Free EM is lower still: it keeps the mixture of highest "
              "likelihood, which splits the cars and lumps the bikes. The design start makes EM find the class "
              "partition, but ML EM from it lets a component drift off its class (the bike component takes cars "
              "and pedestrians); the design prior, the labeller's MAP EM, keeps each component near its design "
              "class; the features bound it." + ("" if em >= others else
              f" EM is below the best other method ({pct(others)})."), ""]
    elif em < others:
        L += [f"EM ({pct(em)}) is below the best other method ({pct(others)}).", ""]
    return L


def plot_fig6(curves: dict[str, np.ndarray], path: Path, title: str = "") -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    for m in ("hierarchical", "spectral", "em", "em_design", "em_design_prior"):
        if m in curves:
            ax.plot(np.arange(1, len(curves[m]) + 1), curves[m], label=METHOD_TITLES.get(m, m))
    ax.set_xlabel("Possible combination of features (sorted)")
    ax.set_ylabel("Error")
    ax.set_ylim(0, max(0.5, max((float(np.max(c)) for c in curves.values()), default=0.5)))
    ax.legend()
    return finish_figure(fig, ax, path, title)
