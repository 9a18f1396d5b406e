"""Stamp-feature subset search (paper §4.4, Fig. 6): every non-empty subset x each method.

The features are standardised once (zero mean, unit variance over the tracks given); each of
the 2**9 - 1 = 511 subsets is clustered by each method into ``n_clusters`` groups, and scored
against the true labels with clusters matched to classes one-to-one (Hungarian). The fits run
in ``n_jobs`` joblib processes in a few large batches, each with one BLAS thread
(``threadpool_limits(1)``): BLAS threads make these small fits many times slower here.

``transfer_search`` scores a subset instead by how well what one part of the design set
teaches carries over to another part (leave one log out): the class Gaussians of the other
logs anchor an ``AnchoredGaussianMixture`` fitted on the left-out log's tracks, which is how
unsupervised labels are made on a new log. In-sample accuracy rewards subsets on which one
log's three clusters happen to fall on its classes; on held-out logs that choice was unstable.
Count, speed and extent features can be taken as log(1 + x) first (``log_features``): cell
counts, speeds and extents are skewed (car stamps span 20-180 cells), and Gaussian components
fit their logs better.

``best_subset_within_se`` is the one-standard-error rule (Breiman et al. 1984, CART; Hastie et
al., ESL §7.10) for choosing among many subsets scored on few logs: the smallest subset whose
accuracy is within one binomial standard error of the best. Why: with the two motion-frame
extents there are 2047 subsets; on the design scenario (3 logs, 648 labelled tracks) the
transfer-best subset (7 features, 92.7 %) fell to 89.8 / 88.8 % on two held-out sets, the
4-feature subset the rule picks (92.0 %) gave 91.2 / 90.4 %: the best of 2047 noisy scores is
mostly luck.

``transfer_search`` also scores each subset per class (``transfer_scores``): the recall of
every class pooled over the left-out logs, their mean (``balanced_accuracy``) and minimum, and
the balanced accuracy on each left-out log. ``best_balanced_subset_within_se`` is the
one-standard-error rule on the balanced accuracy. Why: bikes are ~10 % of the design tracks,
so overall accuracy barely sees them; two near-tied subsets by overall accuracy (one with
max_speed, one with max_asp_ratio in its place) swapped between reruns, and the one without
speed labelled many bikes as pedestrians downstream. On 5 design logs (924 labelled tracks, 79
bikes) the accuracy rule picks {max_asp_ratio, across_extent, along_extent} (+ median range;
bike recall 87.3 %, balanced 93.0 %), the balanced rule {max_speed, across_extent,
along_extent} (92.4 %, 94.2 %) at 0.1 point less pooled accuracy; over 100 class-stratified
bootstrap resamples of the scored tracks the balanced rule repeats its pick in 44 %, the
accuracy rule in 14 % (the most frequent pick of either rule: 44 % and 15 %).

Viewing-condition features (``stamps.features.COVARIATE_NAMES``: the median range; or the
``covariates`` named) among the ``names`` of ``transfer_search`` are not searched: they are
appended to every subset as covariates of the anchored mixture (``AnchoredGaussianMixture``
``covariates``: the class Gaussians are conditioned on them) and recorded in the table's
``covariates`` column. ``forced`` features are in every subset searched (config
``clustering.forced_features``, default none); ``best_balanced_subset_within_se`` ``prefer``
breaks the rule's choice within the standard error towards subsets holding given features.

Session 11 (issue 7: the labelling subset {across, along} + median range has no speed, and a
5 m/s bike seen end-on, demo seed 2026 track 723, across / along 0.18 / 0.28 m, is called
pedestrian). Rebuilt on the five design logs (1044 labelled tracks, 74 bikes) with the current
front end, the balanced rule still picks {across, along} (balanced 97.49 %, its standard error
0.71); the best balanced subset is {min_asp_ratio, max_speed, across, along} (97.52), and
{max_speed, across, along} (97.37) is within the error, so max_speed forced or preferred within
the error both pick it. Measured against the rebuilt speed-free profile (labels of the CV
folds' training tracks pooled; reproduce-plan fast CV by track, combined UL / no speed / combined
bike recall and bikes called car, %): tuning 3201/3202 labels 94.9 -> 95.2, combined 98.8 ->
98.8, no speed 96.8 -> 96.8, bikes 93/2 -> 93/2; tuning 3401/3402 labels 94.4 -> 94.9, combined
97.6 -> 97.7, no speed 96.2 -> 96.1, bikes 85/1 -> 83/2 (laser SVM 72/4 -> 69/7); held-out
3101/3102 labels 97.2 -> 98.0, combined 97.5 -> 97.8, no speed 94.4 -> 94.7, bikes 90/0 ->
89/2; demo seed 2026 relabelled, persistent tracks 97.8 -> 96.3 % (two slow bikes, 1.2 m/s, to
pedestrian, two pedestrians with tracker speed spikes of 6 and 13 m/s to bike) and track 723
still pedestrian (posterior bike 0.39). The labels' bikes called pedestrian fall only 14 -> 11
% on 3201/3202: most are short far tracks whose along extent (0.04-0.4 m) lies as far outside
the design bike class (every design bike seen passing: along 0.7-1.6 m) as their speed lies
outside the pedestrian class. Speed does not win on the tuning pairs: not forced by default.
max_speed as a covariate instead (conditioning, so it never votes) lowered the design score to
96.5 and the labels on all three pairs (3101/3102 bike samples labelled bike 94.9 -> 67.1 %).
"""

from __future__ import annotations

import itertools
import logging
from collections.abc import Sequence

import numpy as np
import pandas as pd
from joblib import Parallel, delayed
from threadpoolctl import threadpool_limits

from trackstamp.learning.clustering import (
    AnchoredGaussianMixture,
    class_gaussians,
    cluster_accuracy,
    cluster_unlimited,
    fit_em_from,
)
from trackstamp.records import LABELS
from trackstamp.stamps.features import COVARIATE_NAMES, FEATURE_NAMES

log = logging.getLogger(__name__)

SEARCH_METHODS: tuple[str, ...] = ("em", "hierarchical", "spectral")
#: EM started from the design set's class Gaussians (``subset_search`` ``design_gaussians``)
DESIGN_EM = "em_design"
#: MAP EM anchored to the design set's class Gaussians (``AnchoredGaussianMixture``, as the labeller)
DESIGN_PRIOR_EM = "em_design_prior"
#: Features taken as log(1 + x) before scaling when a profile uses log features.
LOG_FEATURES: tuple[str, ...] = ("min_num_cells", "max_num_cells", "max_speed", "across_extent", "along_extent",
                                 "median_range")


def log_columns(x: np.ndarray, names: Sequence[str], log_features: Sequence[str]) -> np.ndarray:
    """A copy of ``x`` (n, len(names)) with the columns named in ``log_features`` replaced by
    log(1 + x) (those features are counts and speeds, >= 0)."""
    out = np.array(x, dtype=np.float64, copy=True)
    for j, n in enumerate(names):
        if n in log_features:
            out[:, j] = np.log1p(np.maximum(out[:, j], 0.0))
    return out


def all_subsets(names: Sequence[str] = FEATURE_NAMES) -> list[tuple[str, ...]]:
    """Every non-empty subset of ``names``, by size then in ``names`` order (511 for 9)."""
    names = tuple(names)
    return [c for r in range(1, len(names) + 1) for c in itertools.combinations(names, r)]


def standardise(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(z, mean, scale): z = (x - mean) / scale per column; a constant column gets scale 1."""
    x = np.asarray(x, dtype=np.float64)
    mean = x.mean(axis=0)
    scale = x.std(axis=0)
    scale = np.where(scale > 1e-12, scale, 1.0)
    return (x - mean) / scale, mean, scale


def _run_batch(z: np.ndarray, y: np.ndarray, tasks: list[tuple[tuple[int, ...], str]],
               n_clusters: int, random_state: int, n_init: int, spectral_k: int, design=None,
               prior_strength: float = 100.0, cov_cols: tuple[int, ...] = (),
               weight_prior_strength: float = 0.0) -> list[float]:
    """Accuracy of each (subset columns, method) task; the design EMs also get the columns
    ``cov_cols`` of ``z`` appended as covariates (``subset_search``)."""
    out = []
    with threadpool_limits(1):
        for cols, method in tasks:
            c = list(cols)
            if method in (DESIGN_EM, DESIGN_PRIOR_EM):
                mu, cov, w = design
                a = c + list(cov_cols)
                zz = z[:, a]
                mc, cc = mu[:, a], cov[np.ix_(range(mu.shape[0]), a, a)]
                if method == DESIGN_EM and not cov_cols:
                    gm = fit_em_from(zz, mc, cc, w)
                else:  # ML EM with covariates is the anchored mixture with no prior
                    gm = AnchoredGaussianMixture(mc, cc, np.clip(w, 1e-3, None),
                                                 prior_strength=prior_strength if method == DESIGN_PRIOR_EM else 0.0,
                                                 weight_prior_strength=(weight_prior_strength
                                                                        if method == DESIGN_PRIOR_EM else 0.0),
                                                 covariates=tuple(range(len(c), len(a)))).fit(zz)
                labels = gm.predict(zz)
            else:
                labels = cluster_unlimited(z[:, c], method, n_clusters, random_state,
                                           n_init=n_init, spectral_k=spectral_k)
            out.append(cluster_accuracy(y, labels))
    return out


def subset_search(features: pd.DataFrame, true_labels, *,
                  methods: Sequence[str] = SEARCH_METHODS, n_clusters: int = 3,
                  random_state: int = 0, n_init: int = 3, spectral_k: int = 5, n_jobs: int = 2,
                  names: Sequence[str] = FEATURE_NAMES, design_gaussians=None,
                  design_prior_strength: float = 100.0, covariates: Sequence[str] = (),
                  max_subset_size: int | None = None, design_weight_prior_strength: float = 0.0) -> pd.DataFrame:
    """Accuracy of every (subset, method): a DataFrame with columns ``subset`` (tuple of
    feature names), ``n_features``, ``method``, ``accuracy``, ``error`` (= 1 - accuracy),
    one row per pair, subsets in ``all_subsets`` order (only those of at most
    ``max_subset_size`` features when it is given: quick runs).

    ``features`` holds the ``names`` columns (one row per track, finite values);
    ``true_labels`` (n,) the class of each track. Raises ValueError when there are fewer
    tracks than clusters, non-finite features, or a single class.

    ``design_gaussians`` = (means (C, k), covariances (C, k, k), weights (C,)): class Gaussians
    of a design set over the ``names`` columns, in the units of ``features`` (e.g.
    ``DesignProfile.design_class_gaussians``). With them, method "em_design" (``DESIGN_EM``)
    may be among ``methods``: on each subset, plain ML EM from ONE start, the design classes'
    Gaussians restricted to the subset and mapped through the same standardisation
    (``clustering.fit_em_from``); its clusters are matched to labels by Hungarian like the others.
    Method "em_design_prior" (``DESIGN_PRIOR_EM``) takes the same restricted Gaussians as the
    prior of MAP EM (``clustering.AnchoredGaussianMixture``, as the labeller's ``init="anchored"``),
    worth ``design_prior_strength`` tracks per component: 0 is "em_design" with the
    labeller's EM; large values keep the design classes. ``design_weight_prior_strength``
    (tracks; 0: none) adds a Dirichlet prior on its mixing weights centred on the design
    classes' shares (``weight_prior_strength`` of the mixture).

    ``covariates`` (columns of ``features`` not among ``names``, e.g. the median range) are
    not searched: the two design EMs get them appended to every subset as covariates of an
    ``AnchoredGaussianMixture`` (each class's features conditioned on them; "em_design" then
    is that mixture with no prior, ML EM from the design start), and ``design_gaussians`` then
    run over ``names`` + ``covariates``. The other methods have no way to condition on a
    variable and cluster the subset alone (appending the range as a feature would make it
    class evidence). With covariates the table has a ``covariates`` column (the tuple each
    row's fit was conditioned on; empty for the other methods).
    """
    names, covariates = tuple(names), tuple(covariates)
    missing = [c for c in names + covariates if c not in features.columns]
    if missing:
        raise ValueError(f"subset_search: missing feature columns {missing}")
    if set(names) & set(covariates):
        raise ValueError(f"subset_search: {sorted(set(names) & set(covariates))} both searched and covariates")
    x = features.loc[:, list(names + covariates)].to_numpy(dtype=np.float64)
    y = np.asarray(true_labels)
    if y.shape != (x.shape[0],):
        raise ValueError(f"subset_search: {x.shape[0]} tracks but {y.shape} labels")
    if not np.all(np.isfinite(x)):
        raise ValueError("subset_search: non-finite feature values (tracks without a stamp?)")
    if x.shape[0] < n_clusters:
        raise ValueError(f"subset_search: {x.shape[0]} tracks, fewer than {n_clusters} clusters")
    if np.unique(y).size < 2:
        raise ValueError("subset_search: the annotated tracks hold a single class")
    if max_subset_size is not None and max_subset_size < 1:
        raise ValueError(f"subset_search: max_subset_size must be >= 1, got {max_subset_size}")
    z, zm, zs = standardise(x)
    design = None
    if not design_prior_strength >= 0:
        raise ValueError(f"subset_search: design_prior_strength must be >= 0, got {design_prior_strength}")
    if not design_weight_prior_strength >= 0:
        raise ValueError("subset_search: design_weight_prior_strength must be >= 0, got "
                         f"{design_weight_prior_strength}")
    uses = [m for m in (DESIGN_EM, DESIGN_PRIOR_EM) if m in methods]
    if uses:
        if design_gaussians is None:
            raise ValueError(f"subset_search: method {uses[0]!r} needs design_gaussians")
        mu, cov, w = (np.asarray(a, dtype=np.float64) for a in design_gaussians)
        k = x.shape[1]
        if mu.ndim != 2 or mu.shape[1] != k or cov.shape != (mu.shape[0], k, k) or w.shape != (mu.shape[0],):
            raise ValueError(f"subset_search: design_gaussians must be ((C, {k}), (C, {k}, {k}), (C,)) arrays "
                             "over the names and covariates")
        if mu.shape[0] != n_clusters:
            raise ValueError(f"subset_search: {mu.shape[0]} design classes for {n_clusters} clusters")
        design = ((mu - zm) / zs, cov / np.outer(zs, zs)[None], w)
    subsets = [s for s in all_subsets(names) if max_subset_size is None or len(s) <= max_subset_size]
    index = {n: i for i, n in enumerate(names)}
    cov_cols = tuple(range(len(names), len(names) + len(covariates)))
    tasks = [(tuple(index[n] for n in s), m) for s in subsets for m in methods]
    # interleave so every batch gets its share of the slow (spectral) fits
    n_batches = max(1, int(n_jobs)) * 4
    batches = [tasks[i::n_batches] for i in range(n_batches)]
    results = Parallel(n_jobs=n_jobs)(
        delayed(_run_batch)(z, y, b, n_clusters, random_state, n_init, spectral_k, design, design_prior_strength,
                            cov_cols, design_weight_prior_strength)
        for b in batches)
    acc = np.empty(len(tasks))
    for i, r in enumerate(results):
        acc[i::n_batches] = r
    rows = [(s, len(s), m) for s in subsets for m in methods]
    table = pd.DataFrame(rows, columns=["subset", "n_features", "method"])
    if covariates:
        table["covariates"] = [covariates if m in (DESIGN_EM, DESIGN_PRIOR_EM) else () for _, _, m in rows]
    table["accuracy"] = acc
    table["error"] = 1.0 - acc
    return table


def class_gaussian_accuracy(features: pd.DataFrame, true_labels, *, names: Sequence[str] = FEATURE_NAMES,
                            reg: float = 1e-3, covariates: Sequence[str] = (),
                            max_subset_size: int | None = None) -> pd.DataFrame:
    """In-sample accuracy, on every subset of ``names`` (of at most ``max_subset_size``
    features when given), of the Bayes rule of the class Gaussians fitted to the TRUE labels
    (quadratic discriminant: per class mean, full covariance + ``reg`` I and share, on the
    standardised features). Columns ``subset``, ``n_features``, ``accuracy``.

    It is what a mixture of one Gaussian per class gives when its EM converges on the true
    classes, so it tells how far a Gaussian mixture can go on these features; it is a
    supervised reference for Fig. 6, not a clustering (and not strictly an upper bound: it
    maximises likelihood, not accuracy). With ``covariates`` (columns not among ``names``) the
    class Gaussians run over subset + covariates and the rule uses the class densities
    conditioned on the covariates, as ``AnchoredGaussianMixture`` ``covariates`` does: the
    reference of the covariate-conditioned EM of ``subset_search``."""
    from trackstamp.learning.clustering import _log_normal

    names, covariates = tuple(names), tuple(covariates)
    x = features.loc[:, list(names + covariates)].to_numpy(dtype=np.float64)
    y = np.asarray(true_labels)
    if y.shape != (x.shape[0],) or not np.all(np.isfinite(x)):
        raise ValueError("class_gaussian_accuracy: one finite row per label needed")
    z, _, _ = standardise(x)
    classes = np.unique(y)
    idx = {n: i for i, n in enumerate(names)}
    cv = list(range(len(names), len(names) + len(covariates)))
    rows = []
    for s in all_subsets(names):
        if max_subset_size is not None and len(s) > max_subset_size:
            continue
        c = [idx[n] for n in s] + cv
        zz = z[:, c]
        mu, cov, w = class_gaussians(zz, y, classes, reg=reg)
        v = list(range(len(s), len(c)))
        lj = np.column_stack([np.log(w[k]) + _log_normal(zz, mu[k], cov[k])
                              - (_log_normal(zz[:, v], mu[k][v], cov[k][np.ix_(v, v)]) if v else 0.0)
                              for k in range(len(classes))])
        rows.append((s, len(s), float(np.mean(classes[np.argmax(lj, axis=1)] == y))))
    return pd.DataFrame(rows, columns=["subset", "n_features", "accuracy"])


def sorted_error_curves(table: pd.DataFrame) -> dict[str, np.ndarray]:
    """Fig. 6: per method, the errors of all subsets sorted in increasing order."""
    return {m: np.sort(g["error"].to_numpy()) for m, g in table.groupby("method", sort=False)}


def best_subsets(table: pd.DataFrame, method: str = "em", top: int = 5) -> pd.DataFrame:
    """The ``top`` subsets of ``method`` by accuracy (ties: fewer features, then search order)."""
    g = table[table["method"] == method].copy()
    g["order"] = np.arange(len(g))
    g = g.sort_values(["accuracy", "n_features", "order"], ascending=[False, True, True])
    return g.drop(columns="order").head(top).reset_index(drop=True)


def best_subset(table: pd.DataFrame, method: str = "em") -> tuple[tuple[str, ...], float]:
    """(subset, accuracy) of the best subset for ``method``."""
    row = best_subsets(table, method, 1).iloc[0]
    return tuple(row["subset"]), float(row["accuracy"])


def best_subset_within_se(table: pd.DataFrame, method: str, n_scored: int) -> tuple[tuple[str, ...], float]:
    """(subset, accuracy) by the one-standard-error rule (module doc): among the subsets of
    ``method`` whose accuracy is at least best - sqrt(best (1 - best) / ``n_scored``), the one
    with the fewest features (ties: higher accuracy, then search order). ``n_scored`` is the
    number of tracks each accuracy was measured on."""
    if n_scored < 1:
        raise ValueError("best_subset_within_se: n_scored must be >= 1")
    g = table[table["method"] == method].copy()
    if g.empty:
        raise KeyError(f"no row for method {method}")
    g["order"] = np.arange(len(g))
    best = float(g["accuracy"].max())
    se = float(np.sqrt(best * (1.0 - best) / n_scored))
    g = g[g["accuracy"] >= best - se - 1e-12]
    row = g.sort_values(["n_features", "accuracy", "order"], ascending=[True, False, True]).iloc[0]
    return tuple(row["subset"]), float(row["accuracy"])


def balanced_standard_error(row: pd.Series, classes: Sequence[str] = LABELS) -> float:
    """Binomial standard error of a ``balanced_accuracy`` (the mean of the class recalls, each a
    binomial proportion on its class's ``n_<class>`` tracks): sqrt(sum r (1 - r) / n) / C. The
    smallest class dominates it, as it dominates the score's noise."""
    r = np.array([float(row[f"recall_{c}"]) for c in classes])
    n = np.array([float(row[f"n_{c}"]) for c in classes])
    if np.any(n < 1) or not np.all(np.isfinite(r)):
        raise ValueError("balanced_standard_error: every class needs scored tracks and a finite recall")
    return float(np.sqrt(np.sum(r * (1.0 - r) / n)) / len(classes))


def best_balanced_subset_within_se(table: pd.DataFrame, method: str = "anchored_em",
                                   classes: Sequence[str] = LABELS, prefer: Sequence[str] = ()
                                   ) -> tuple[tuple[str, ...], float]:
    """(subset, balanced accuracy) by the one-standard-error rule on the ``balanced_accuracy`` of
    a ``transfer_search`` table (module doc): among the subsets whose balanced accuracy is at
    least the best's minus its ``balanced_standard_error``, the one with the fewest features
    (ties: higher balanced accuracy, then search order). ``prefer``: when some of those subsets
    hold all these features, the choice is made among them only (a tie-break within the
    standard error, not a forced feature)."""
    need = ["balanced_accuracy"] + [f"{k}_{c}" for c in classes for k in ("recall", "n")]
    missing = [c for c in need if c not in table.columns]
    if missing:
        raise ValueError(f"best_balanced_subset_within_se: the table lacks {missing} (a transfer_search table has them)")
    g = table[table["method"] == method].copy()
    if g.empty:
        raise KeyError(f"no row for method {method}")
    g["order"] = np.arange(len(g))
    top = g.sort_values(["balanced_accuracy", "n_features", "order"], ascending=[False, True, True]).iloc[0]
    floor = float(top["balanced_accuracy"]) - balanced_standard_error(top, classes)
    g = g[g["balanced_accuracy"] >= floor - 1e-12]
    if prefer:
        has = g["subset"].map(lambda sub: set(prefer) <= set(sub))
        g = g[has] if has.any() else g
    row = g.sort_values(["n_features", "balanced_accuracy", "order"], ascending=[True, False, True]).iloc[0]
    return tuple(row["subset"]), float(row["balanced_accuracy"])


def subset_accuracy(table: pd.DataFrame, subset: Sequence[str], method: str = "em") -> float:
    """Accuracy of one subset (any order of names) for ``method``; e.g. ("max_speed",) gives
    the paper's max-speed-only figure (63.69 % with EM)."""
    want = set(subset)
    g = table[(table["method"] == method) & (table["subset"].map(set) == want)]
    if g.empty:
        raise KeyError(f"no row for subset {sorted(want)} and method {method}")
    return float(g["accuracy"].iloc[0])


def summary(table: pd.DataFrame) -> pd.DataFrame:
    """Per method: best accuracy, its subset, median accuracy, max-speed-only accuracy."""
    rows = []
    for m in table["method"].unique():
        s, a = best_subset(table, m)
        try:
            speed = subset_accuracy(table, ("max_speed",), m)
        except KeyError:
            speed = float("nan")
        med = float(table.loc[table["method"] == m, "accuracy"].median())
        rows.append({"method": m, "best_accuracy": a, "best_subset": s,
                     "median_accuracy": med, "max_speed_only": speed})
    return pd.DataFrame(rows)


def _transfer_batch(x: np.ndarray, y: np.ndarray, groups: np.ndarray, cols_list: list[tuple[int, ...]],
                    prior_strength: float, classes: tuple[str, ...], cov_cols: tuple[int, ...] = ()
                    ) -> np.ndarray:
    """(len(cols_list), n) int8: per subset, the class index (in ``classes``) each labelled
    track gets when its log is left out; -1 for tracks not scored (no class, or a fold skipped)."""
    out = np.full((len(cols_list), x.shape[0]), -1, dtype=np.int8)
    uniq = np.unique(groups)
    labelled = np.isin(y, classes)
    with threadpool_limits(1):
        for i, cols in enumerate(cols_list):
            cov_idx = tuple(range(len(cols), len(cols) + len(cov_cols)))  # the covariates' columns in xs
            for g in uniq:
                tr, te = groups != g, groups == g
                xs = x[:, list(cols) + list(cov_cols)]
                mean = xs[tr & labelled].mean(axis=0)
                scale = xs[tr & labelled].std(axis=0)
                scale = np.where(scale > 1e-12, scale, 1.0)
                z = (xs - mean) / scale
                trl = tr & labelled
                if any(not np.any(y[trl] == c) for c in classes) or not np.any(te & labelled):
                    continue
                mu, cov, w = class_gaussians(z[trl], y[trl], classes)
                gm = AnchoredGaussianMixture(mu, cov, w, prior_strength=prior_strength,
                                             covariates=cov_idx).fit(z[te])
                pred = gm.predict(z[te])
                scored = np.flatnonzero(te & labelled)
                out[i, scored] = pred[labelled[te]]
    return out


def transfer_scores(predictions: np.ndarray, y: np.ndarray, groups: np.ndarray,
                    classes: Sequence[str] = LABELS) -> dict[str, np.ndarray]:
    """Scores of leave-one-log-out predictions (``_transfer_batch``'s (m, n) class indices, -1:
    not scored) against ``y`` (n,): per subset ``accuracy`` (pooled over the left-out logs),
    ``recall_<class>`` (pooled), ``balanced_accuracy`` (their mean: every class counts the
    same, however few its tracks), ``worst_recall`` (their minimum), and per left-out log
    ``log_balanced`` ((m, n_logs): the balanced accuracy on that log alone; NaN when the log
    lacks a class)."""
    p = np.asarray(predictions)
    y = np.asarray(y, dtype=object)
    g = np.asarray(groups)
    scored = p >= 0
    truth = np.full(y.shape, -1, dtype=np.int64)
    for k, c in enumerate(classes):
        truth[y == c] = k
    hit = scored & (p == truth[None, :])
    n_scored = scored.sum(axis=1)
    out: dict[str, np.ndarray] = {"accuracy": hit.sum(axis=1) / np.maximum(n_scored, 1)}
    recalls = []
    for k, c in enumerate(classes):
        m = scored & (truth[None, :] == k)
        r = hit.sum(axis=1, where=m) / np.maximum(m.sum(axis=1), 1)
        out[f"recall_{c}"] = np.where(m.sum(axis=1) > 0, r, np.nan)
        recalls.append(out[f"recall_{c}"])
    rec = np.column_stack(recalls)
    out["balanced_accuracy"] = rec.mean(axis=1)
    out["worst_recall"] = rec.min(axis=1)
    per_log = []
    for lg in np.unique(g):
        rl = []
        for k in range(len(classes)):
            m = scored & (truth[None, :] == k) & (g == lg)[None, :]
            cnt = m.sum(axis=1)
            rl.append(np.where(cnt > 0, (hit & m).sum(axis=1) / np.maximum(cnt, 1), np.nan))
        per_log.append(np.column_stack(rl).mean(axis=1))
    out["log_balanced"] = np.column_stack(per_log)
    out["accuracy"] = np.where(n_scored > 0, out["accuracy"], np.nan)
    return out


def transfer_search(features: pd.DataFrame, true_labels, groups, *, prior_strength: float = 100.0,
                    log_features: Sequence[str] = LOG_FEATURES, n_jobs: int = 2,
                    names: Sequence[str] = FEATURE_NAMES, classes: Sequence[str] = LABELS,
                    return_predictions: bool = False, forced: Sequence[str] = (),
                    covariates: Sequence[str] | None = None):
    """Leave-one-group-out accuracy of every subset (module doc): same columns as
    ``subset_search`` with method "anchored_em", and ``covariates`` (the tuple of the
    ``COVARIATE_NAMES`` among ``names``, appended to every subset as covariates, not searched);
    ``accuracy`` pools the left-out tracks of all folds. Also the per-class scores of
    ``transfer_scores`` (``balanced_accuracy``, ``worst_recall``, ``recall_<class>``,
    ``log_balanced``: a tuple per row) and ``n_<class>``, the class's scored tracks. With
    ``return_predictions``: (table, predictions), the (n_subsets, n) int8 class indices of
    ``_transfer_batch`` in table row order.

    ``features`` (n, names) one row per persistent track; ``true_labels`` (n,) a class of
    ``classes`` or anything else (None, "") for a track on no moving object: such tracks take
    part in the mixture fits, as on a new log, but are neither class statistics nor scored.
    ``groups`` (n,) the log of each track (at least two logs). ``forced``: features of ``names``
    in every searched subset (the others are searched around them: 2**m subsets for m others,
    the forced ones alone included; module doc). ``covariates``: the names treated as covariates
    (None: ``COVARIATE_NAMES``). Raises ValueError when there are fewer than two groups, a class
    has no track, features are not finite, or a forced feature is not searched.
    """
    missing = [c for c in names if c not in features.columns]
    if missing:
        raise ValueError(f"transfer_search: missing feature columns {missing}")
    x = log_columns(features.loc[:, list(names)].to_numpy(dtype=np.float64), names, log_features)
    y = np.asarray(true_labels, dtype=object)
    g = np.asarray(groups)
    if y.shape != (x.shape[0],) or g.shape != (x.shape[0],):
        raise ValueError(f"transfer_search: {x.shape[0]} tracks but labels {y.shape}, groups {g.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError("transfer_search: non-finite feature values (tracks without a stamp?)")
    if np.unique(g).size < 2:
        raise ValueError("transfer_search: needs tracks from at least two logs (groups)")
    absent = [c for c in classes if not np.any(y == c)]
    if absent:
        raise ValueError(f"transfer_search: no track of class {absent}")
    cov_names = COVARIATE_NAMES if covariates is None else tuple(covariates)
    covs = tuple(n for n in names if n in cov_names)
    forced = tuple(dict.fromkeys(forced))
    bad = [n for n in forced if n not in names or n in covs]
    if bad:
        raise ValueError(f"transfer_search: forced features {bad} are not searched features of {tuple(names)}")
    searched = tuple(n for n in names if n not in covs)
    if not searched:
        raise ValueError("transfer_search: no feature to search besides the covariates")
    free = tuple(n for n in searched if n not in forced)
    rest = ([()] if forced else []) + all_subsets(free)
    subsets = [tuple(n for n in searched if n in forced or n in r) for r in rest]
    index = {n: i for i, n in enumerate(names)}
    cols = [tuple(index[n] for n in s) for s in subsets]
    cov_cols = tuple(index[n] for n in covs)
    n_batches = max(1, int(n_jobs)) * 4
    batches = [cols[i::n_batches] for i in range(n_batches)]
    results = Parallel(n_jobs=n_jobs)(
        delayed(_transfer_batch)(x, y, g, b, prior_strength, tuple(classes), cov_cols) for b in batches)
    pred = np.empty((len(cols), x.shape[0]), dtype=np.int8)
    for i, r in enumerate(results):
        pred[i::n_batches] = r
    sc = transfer_scores(pred, y, g, classes)
    table = pd.DataFrame([(s, len(s), "anchored_em", covs) for s in subsets],
                         columns=["subset", "n_features", "method", "covariates"])
    table["accuracy"] = sc["accuracy"]
    table["error"] = 1.0 - sc["accuracy"]
    table["balanced_accuracy"] = sc["balanced_accuracy"]
    table["worst_recall"] = sc["worst_recall"]
    for c in classes:
        table[f"recall_{c}"] = sc[f"recall_{c}"]
    table["log_balanced"] = [tuple(r) for r in sc["log_balanced"].tolist()]
    for c in classes:
        table[f"n_{c}"] = ((pred >= 0) & (y == c)[None, :]).sum(axis=1)
    return (table, pred) if return_predictions else table
