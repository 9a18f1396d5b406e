"""Fig. 6 (paper §4.4): clustering error of every stamp-feature subset, three methods, sorted.

The tracks are the evaluation set's persistent tracks that have a stamp and follow a moving,
labelled object (true label by the Contract 2 rule); the search itself is
``learning.selection.subset_search`` (every subset × EM / hierarchical / locally scaled
spectral, clusters matched to labels by the Hungarian method).

Two feature sets (``fig6_options``, config ``clustering.fig6_feature_set``). "paper": the 9
features of eq. 9 (511 subsets), ``names`` left at its default. "ours" (reproduce's default, the
figure of results.json): the features trackstamp's labeller searches (config
``clustering.search_features``: the paper's 9 and the two motion-frame extents of
``stamps.features.motion_extents``, 2047 subsets), with its covariate, the median range,
appended to every subset of the two design EMs (``covariates``: each class Gaussian is
conditioned on the range, as the labeller's ``AnchoredGaussianMixture``; the design-start EM
is then that mixture with no prior, as cheap as the prior one). Hierarchical, spectral and free
EM cluster the subset alone: they cannot condition on a variable, and the range appended as a
plain feature would be clustered on (it says nothing about the class). With
``clustering.fig6_log_features`` the count, speed, extent and range features are taken as
log(1 + x) first, as the labeller does. reproduce runs the paper's 9 beside ours (extras.json
``fig6_paper_features``, a second panel and column in the report).

Measured (cached reproduce sets, config defaults, n_init 3; paper's 9 -> ours; ceiling: the
true-class Gaussians' rule in sample, conditioned on the range for ours):

==========================  =====================  =====================
best subset, percent        campus 3001/3002, 507  campus 3101/3102, 570
==========================  =====================  =====================
EM (design prior)           90.5 -> 96.6           91.9 -> 98.2
EM (design start)           86.8 -> 96.3           89.6 -> 98.1
EM (free)                   84.6 -> 93.5           88.1 -> 88.1
hierarchical                85.8 -> 91.1           87.9 -> 93.2
spectral (LS)               85.0 -> 92.9           85.3 -> 87.7
EM, max speed alone         73.8 -> 72.8           79.5 -> 79.6
ceiling                     90.5 -> 96.8           92.5 -> 98.6
EM on the design subset     95.7                   97.4
shipped labeller            95.9                   97.9
==========================  =====================  =====================

"design subset": the labeller's {across_extent, along_extent} + range, chosen on the design
scenario only; "shipped labeller": the same subset with the labeller's own prior
(``prior_share``) and scaling. Every best-subset figure is the best of 511 or 2047 in-sample
scores, optimistic as the paper's (scored on its design set); the design subset's is not.
Cost: ~450 CPU s for the 2047 subsets on 3001/3002 (free EM half of it; the paper's 9: ~120),
i.e. ~3-4 min of reproduce on 2 idle cores (20 min wall measured on this shared, loaded machine).
The alternative for hierarchical and spectral, the range appended to every subset as a plain
feature, was measured and not kept: best subset 3001/3002 hierarchical 91.1 -> 92.9, spectral
92.9 -> 86.8; 3101/3102 93.2 -> 94.0, 87.7 -> 84.4 %.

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

#: Fig. 6's feature sets (``fig6_options``): trackstamp's search features, the paper's 9
FEATURE_SETS: tuple[str, ...] = ("ours", "paper")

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
                       "to the subset, worth {tau:g} tracks; {weights}",
    "hierarchical": "Hierarchical: agglomerative clustering into 3, Ward linkage",
    "spectral": "Spectral (LS): locally scaled affinity (sigma_i = distance to the K = {k}th neighbour), "
                "scikit-learn spectral clustering into 3",
}


def fig6_options(clustering, profile, feature_set: str = "paper") -> dict:
    """``run_fig6`` keyword arguments from a ``ClusteringConfig`` and the run's profile:
    ``profile`` when ``fig6_design_start`` (else None: free EM only), the config's
    ``log_features`` among the searched features when ``fig6_log_features``,
    ``fig6_prior_strength`` and ``fig6_weight_prior_strength``. ``feature_set`` "paper": the paper's 9 (``names`` left at its
    default); "ours": the config's ``search_features`` (the labeller's), its covariates
    (``COVARIATE_NAMES``) as ``covariates``, not searched (reproduce passes the config's
    ``fig6_feature_set``)."""
    from trackstamp.stamps.features import COVARIATE_NAMES, FEATURE_NAMES

    if feature_set not in FEATURE_SETS:
        raise ValueError(f"fig6_options: feature_set must be one of {FEATURE_SETS}, got {feature_set!r}")
    if feature_set == "paper":
        names, covs, extra = FEATURE_NAMES, (), {}
    else:
        names = tuple(n for n in clustering.search_features if n not in COVARIATE_NAMES)
        covs = tuple(n for n in clustering.search_features if n in COVARIATE_NAMES)
        extra = {"names": names, "covariates": covs}
    logf = tuple(n for n in clustering.log_features if n in names + covs) if clustering.fig6_log_features else ()
    return {"profile": profile if clustering.fig6_design_start else None, "log_features": logf,
            "prior_strength": clustering.fig6_prior_strength,
            "weight_prior_strength": clustering.fig6_weight_prior_strength} | extra


def run_fig6(tracks: pd.DataFrame, *, n_jobs: int = 2, n_init: int = 5, spectral_k: int = 5,
             random_state: int = 0, max_subset_size: int | None = None,
             names: tuple[str, ...] | None = None, log_features: tuple[str, ...] = (),
             profile=None, prior_strength: float | None = None, covariates: tuple[str, ...] = (),
             weight_prior_strength: float = 0.0) -> dict:
    """The search and its figures: best accuracy per method (percent), max-speed-only (EM),
    the best EM subsets, the sorted error curves, the full table and the time taken.

    ``max_subset_size`` limits the subsets searched (only for very quick runs; None = all).
    ``names`` (default the paper's 9) and ``log_features`` (taken as log(1 + x) before the
    search's standardisation; default none, as the paper): see the module doc. ``covariates``
    (e.g. ("median_range",)): appended to every subset of the design EMs as covariates
    (``subset_search``), and the class-Gaussian reference conditioned on them.
    ``profile``: a ``DesignProfile``; when it holds ``design_class_stats`` the design-start EM
    runs too, and with ``prior_strength`` (tracks per component; None: not run) the design-prior
    EM, its mixing weights with a Dirichlet prior on the design shares worth ``weight_prior_strength``
    tracks (0: none); the last of these that ran is the "EM" of ``em_best_accuracy`` / ``max_speed_only_accuracy`` /
    ``best_subsets`` (``em_method`` says which EM they are; ``em_free_*``, ``em_design_*`` and
    ``em_design_prior_*`` give each). ``design_subset`` / ``design_subset_accuracy``: the
    profile's own subset (chosen on the design scenario) and that EM's accuracy on it, when
    it is among the searched subsets with the same covariates.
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
    covariates = tuple(covariates)
    cols = names + covariates
    feats, y = fig6_tracks(tracks, cols)
    design = None
    if profile is not None:
        try:
            design = profile.design_class_gaussians(cols, log_features)
        except KeyError as e:
            log.warning("Fig. 6: no design-start EM (%s); free EM only", e)
    if log_features:
        feats = pd.DataFrame(log_columns(feats.to_numpy(dtype=np.float64), cols, tuple(log_features)),
                             index=feats.index, columns=feats.columns)
    prior = design is not None and prior_strength is not None
    methods = SEARCH_METHODS + ((DESIGN_EM,) if design is not None else ()) + ((DESIGN_PRIOR_EM,) if prior else ())
    t = time.perf_counter()
    table = subset_search(feats, y, methods=methods, n_jobs=n_jobs, n_init=n_init, spectral_k=spectral_k,
                          random_state=random_state, names=names, design_gaussians=design, covariates=covariates,
                          max_subset_size=max_subset_size,
                          **({"design_prior_strength": float(prior_strength),
                              "design_weight_prior_strength": float(weight_prior_strength)} if prior else {}))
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

    weights = (f"mixing weights with a Dirichlet prior at the design shares worth {weight_prior_strength:g} tracks "
               "(the labeller's are free)" if weight_prior_strength > 0 else "mixing weights free")
    desc = {m: CURVE_DESCRIPTIONS[m].format(n_init=n_init, k=spectral_k, tau=prior_strength or 0.0, weights=weights)
            for m in methods}
    if covariates:
        cv = ", ".join(covariates)
        desc = {m: d + (f"; {cv} appended to every subset as a covariate (each class's features conditioned on it)"
                        if m in (DESIGN_EM, DESIGN_PRIOR_EM) else f"; the subset alone ({cv} not used)")
                for m, d in desc.items()}
    ceiling = class_gaussian_accuracy(feats, y, names=names, covariates=covariates, max_subset_size=max_subset_size)
    top = ceiling.sort_values(["accuracy", "n_features"], ascending=[False, True]).iloc[0]
    dsub, dacc = _design_subset(profile, names, covariates), None
    if dsub is not None:
        try:
            dacc = 100.0 * subset_accuracy(table, dsub, em)
        except KeyError:  # beyond max_subset_size
            dsub = None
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
        "em_design_prior_weight_strength": float(weight_prior_strength) if prior else None,
        "em_design_prior_best_accuracy": best_of(DESIGN_PRIOR_EM),
        "em_design_prior_best_subset": list(summ.loc[DESIGN_PRIOR_EM, "best_subset"]) if prior else None,
        "em_design_prior_max_speed_only_accuracy": speed_only(DESIGN_PRIOR_EM) if prior else None,
        "class_gaussian_accuracy": 100.0 * float(top["accuracy"]),
        "class_gaussian_subset": list(top["subset"]),
        "design_subset": list(dsub) if dsub is not None else None,
        "design_subset_accuracy": dacc,
        "median_accuracy": {m: 100.0 * float(summ.loc[m, "median_accuracy"]) for m in summ.index},
        "curve_descriptions": desc,
        "features": list(names),
        "covariates": list(covariates),
        "log_features": [n for n in cols if n in tuple(log_features)],
        "curves": sorted_error_curves(table),
        "n_tracks": int(len(y)),
        "class_counts": {c: int((y == c).sum()) for c in np.unique(y)},
        "n_subsets": int(table["subset"].map(tuple).nunique()),
        "search_s": elapsed,
        "table": table,
    }


def _design_subset(profile, names: tuple[str, ...], covariates: tuple[str, ...]) -> tuple[str, ...] | None:
    """The profile's searched subset (its ``feature_subset`` less its covariates) when Fig. 6
    searched it under the same covariates, else None."""
    sub = tuple(getattr(profile, "feature_subset", ()) or ())
    pcov = tuple(getattr(profile, "covariate_features", ()) or ())
    s = tuple(n for n in sub if n not in pcov)
    if not s or not set(s) <= set(names) or set(pcov) != set(covariates):
        return None
    return s


def _pct(v) -> str:
    return "–" if v is None or not np.isfinite(v) else f"{v:.2f} %"


def feature_set_title(f6: dict) -> str:
    """"the paper's 9 features" or "trackstamp's N features (+ covariates)" of a ``run_fig6`` result."""
    from trackstamp.stamps.features import FEATURE_NAMES

    feats, covs = f6.get("features", []), f6.get("covariates") or []
    if tuple(feats) == FEATURE_NAMES and not covs:
        return "the paper's 9 features"
    return f"trackstamp's {len(feats)} features" + (f" (+ {', '.join(covs)} as covariate)" if covs else "")


def fig6_markdown(f6: dict, paper_em: float = 92.81, paper_speed: float = 63.69) -> list[str]:
    """Report lines (markdown) for a ``run_fig6`` result: what each curve is, every EM figure
    beside the paper's, the class-Gaussian reference, and why EM falls short when it does."""
    from trackstamp.stamps.features import FEATURE_NAMES

    pct = _pct
    desc = f6.get("curve_descriptions", {})
    feats = ", ".join(f6.get("features", []))
    logf = f6.get("log_features") or []
    covs = f6.get("covariates") or []
    L = [f"Features ({f6.get('n_subsets', '?')} subsets): {feats}"
         + (f"; covariate (not searched): {', '.join(covs)}" if covs else "")
         + (f"; {', '.join(logf)} taken as log(1 + x)" if logf else "")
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
          f"| reference: class Gaussians of the TRUE labels (QDA, in sample{', conditioned on ' + ', '.join(covs) if covs else ''}), "
          f"best subset | {pct(f6['class_gaussian_accuracy'])} {{{', '.join(f6['class_gaussian_subset'])}}} | – |"]
    if f6.get("design_subset_accuracy") is not None:
        L += [f"| {METHOD_TITLES.get(f6['em_method'], f6['em_method'])} on the labeller's subset chosen on the design "
              f"scenario {{{', '.join(f6['design_subset'])}}} | {pct(f6['design_subset_accuracy'])} | – |"]
    L += ["", f"`em_best_accuracy`, `max_speed_only_accuracy` and `best_subsets` of this search are those of "
          f"**{METHOD_TITLES.get(f6['em_method'], f6['em_method'])}**.", ""]
    em = f6["em_best_accuracy"]
    others = max(f6["hierarchical_best_accuracy"], f6["spectral_best_accuracy"])
    paper9 = tuple(f6.get("features", FEATURE_NAMES)) == FEATURE_NAMES
    if em < paper_em and paper9:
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
    elif em < paper_em:
        L += [f"EM stays below the paper's {paper_em:.2f} % on these features; the class Gaussians of the true labels "
              f"reach {pct(f6['class_gaussian_accuracy'])}.", ""]
    elif em < others:
        L += [f"EM ({pct(em)}) is below the best other method ({pct(others)}).", ""]
    return L


def fig6_section(f6: dict, beside: dict | None = None, labeller_accuracy: float | None = None,
                 figure: str = "figures/fig6.png", paper_em: float = 92.81, paper_speed: float = 63.69) -> list[str]:
    """The report's Fig. 6 section: the search of results.json (``f6``) and, when given, the
    search ``beside`` it on another feature set (the paper's 9), side by side, with the
    in-sample caveat, the labeller's design-chosen subset and ``labeller_accuracy`` (percent of
    the same tracks the shipped labeller gets right), then each search's own details."""
    L = ["## Fig. 6: stamp-feature subset selection", "",
         f"Every subset × EM / hierarchical / locally scaled spectral clustering into 3, on the evaluation set's "
         f"{f6['n_tracks']} persistent tracks of moving labelled objects ({f6['class_counts']}); clusters matched to "
         "labels (Hungarian). results.json `fig6` is the search on **" + feature_set_title(f6) + f"** "
         f"({f6['n_subsets']} subsets, search {f6['search_s']:.1f} s)"
         + (f"; beside it, in extras.json `fig6_paper_features`, the same search on **{feature_set_title(beside)}** "
            f"({beside['n_subsets']} subsets, {beside['search_s']:.1f} s)." if beside is not None else "."), "",
         f"![Fig. 6]({figure})", ""]
    runs = [f6] + ([beside] if beside is not None else [])
    head = "| figure | " + " | ".join(feature_set_title(r) for r in runs) + " | paper (its 9, its design set) |"
    L += [head, "|---" * (len(runs) + 2) + "|"]

    def row(title, key, paper="–"):
        return f"| {title} | " + " | ".join(_pct(r.get(key)) for r in runs) + f" | {paper} |"

    L += [row(f"{METHOD_TITLES.get(f6['em_method'], f6['em_method'])}, best subset",
              "em_best_accuracy", f"{paper_em:.2f} %"),
          row("EM, max speed alone", "max_speed_only_accuracy", f"{paper_speed:.2f} %"),
          row("EM (design start), best subset", "em_design_best_accuracy"),
          row("EM (free), best subset", "em_free_best_accuracy"),
          row("hierarchical, best subset", "hierarchical_best_accuracy", "below EM"),
          row("spectral (LS), best subset", "spectral_best_accuracy", "slightly below EM"),
          row("ceiling: class Gaussians of the TRUE labels, best subset", "class_gaussian_accuracy"),
          row("EM on the labeller's subset chosen on the design scenario", "design_subset_accuracy")]
    if labeller_accuracy is not None:
        L += ["| the shipped labeller (its profile's subset, EM anchored on the design classes) | "
              + " | ".join([_pct(labeller_accuracy)] + ["–"] * (len(runs) - 1)) + " | – |"]
    dsub = f6.get("design_subset")
    L += ["", "Every best-subset figure is **in sample**: the best of " f"{f6['n_subsets']} subsets, each scored against "
          "the true labels of the very tracks it is chosen on, so it is optimistic (more so the more subsets are "
          "searched). The paper's 92.81 % is in sample too: its Fig. 6 is scored on the annotated design set it chose "
          "the subset on (its footnote 2). The figure that is not chosen on these tracks is the labeller's: its subset"
          + (f" {{{', '.join(dsub)}}}" if dsub else "") + " was chosen on the `design` scenario only (leave-one-log-out "
          "transfer, balanced one-standard-error rule). The ceiling row is what a mixture of three Gaussians gives when "
          "it lands exactly on the true classes (supervised, in sample)" + (
              "; on trackstamp's features it is conditioned on the median range, as the design EMs are." if f6.get(
                  "covariates") else "."), ""]
    for r in runs:
        L += [f"### Fig. 6 on {feature_set_title(r)}", ""]
        L += fig6_markdown(r, paper_em, paper_speed)
        L += ["Best EM subsets: " + "; ".join(
            f"{{{', '.join(s)}}} {a:.2f} %" for s, a in zip(r["best_subsets"], r["best_subset_accuracies"],
                                                           strict=False)), ""]
    L += ["Paper: Comb1 = {max AspRatio, max Compact, min NumCells, MaxSpeed}, Comb2 = {max AspRatio, min Connect, "
          "min NumCells, MaxSpeed}.", ""]
    return L


def plot_fig6(curves: dict[str, np.ndarray], path: Path, title: str = "") -> Path:
    """Fig. 6: one panel, each method's sorted subset errors."""
    return plot_fig6_panels([(curves, title)], path)


def plot_fig6_panels(panels: list[tuple[dict[str, np.ndarray], str]], path: Path) -> Path:
    """Fig. 6 with one panel per (curves, title), side by side on a shared error axis."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(panels), figsize=(6 * len(panels), 4), squeeze=False, sharey=True)
    top = max([0.5] + [float(np.max(c)) for curves, _ in panels for c in curves.values()])
    for ax, (curves, title) in zip(axes[0], panels, strict=True):
        for m in ("hierarchical", "spectral", "em", "em_design", "em_design_prior"):
            if m in curves:
                ax.plot(np.arange(1, len(curves[m]) + 1), curves[m], label=METHOD_TITLES.get(m, m))
        ax.set_xlabel("Possible combination of features (sorted)")
        ax.set_ylim(0, top)
        ax.legend()
        if ax is not axes[0][-1]:
            ax.grid(alpha=0.3)
            ax.set_title(title, fontsize=10)
    axes[0][0].set_ylabel("Error")
    return finish_figure(fig, axes[0][-1], path, panels[-1][1])
