"""Stamp-feature subset search (paper §4.4, Fig. 6): every non-empty subset x each method.

The features are standardised once (zero mean, unit variance over the tracks given); each of
the 2**9 - 1 = 511 subsets is clustered by each method into ``n_clusters`` groups, and scored
against the true labels with clusters matched to classes one-to-one (Hungarian). The fits run
in ``n_jobs`` joblib processes in a few large batches, each with one BLAS thread
(``threadpool_limits(1)``): BLAS threads make these small fits many times slower here.
"""

from __future__ import annotations

import itertools
import logging
from collections.abc import Sequence

import numpy as np
import pandas as pd
from joblib import Parallel, delayed
from threadpoolctl import threadpool_limits

from trackstamp.learning.clustering import cluster_accuracy, cluster_unlimited
from trackstamp.stamps.features import FEATURE_NAMES

log = logging.getLogger(__name__)

SEARCH_METHODS: tuple[str, ...] = ("em", "hierarchical", "spectral")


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
               n_clusters: int, random_state: int, n_init: int, spectral_k: int
               ) -> list[float]:
    out = []
    with threadpool_limits(1):
        for cols, method in tasks:
            labels = cluster_unlimited(z[:, list(cols)], method, n_clusters, random_state,
                                       n_init=n_init, spectral_k=spectral_k)
            out.append(cluster_accuracy(y, labels))
    return out


def subset_search(features: pd.DataFrame, true_labels, *,
                  methods: Sequence[str] = SEARCH_METHODS, n_clusters: int = 3,
                  random_state: int = 0, n_init: int = 3, spectral_k: int = 5, n_jobs: int = 2,
                  names: Sequence[str] = FEATURE_NAMES) -> pd.DataFrame:
    """Accuracy of every (subset, method): a DataFrame with columns ``subset`` (tuple of
    feature names), ``n_features``, ``method``, ``accuracy``, ``error`` (= 1 - accuracy),
    one row per pair, subsets in ``all_subsets`` order.

    ``features`` holds the ``names`` columns (one row per track, finite values);
    ``true_labels`` (n,) the class of each track. Raises ValueError when there are fewer
    tracks than clusters, non-finite features, or a single class.
    """
    missing = [c for c in names if c not in features.columns]
    if missing:
        raise ValueError(f"subset_search: missing feature columns {missing}")
    x = features.loc[:, list(names)].to_numpy(dtype=np.float64)
    y = np.asarray(true_labels)
    if y.shape != (x.shape[0],):
        raise ValueError(f"subset_search: {x.shape[0]} tracks but {y.shape} labels")
    if not np.all(np.isfinite(x)):
        raise ValueError("subset_search: non-finite feature values (tracks without a stamp?)")
    if x.shape[0] < n_clusters:
        raise ValueError(f"subset_search: {x.shape[0]} tracks, fewer than {n_clusters} clusters")
    if np.unique(y).size < 2:
        raise ValueError("subset_search: the annotated tracks hold a single class")
    z, _, _ = standardise(x)
    subsets = all_subsets(names)
    index = {n: i for i, n in enumerate(names)}
    tasks = [(tuple(index[n] for n in s), m) for s in subsets for m in methods]
    # interleave so every batch gets its share of the slow (spectral) fits
    n_batches = max(1, int(n_jobs)) * 4
    batches = [tasks[i::n_batches] for i in range(n_batches)]
    results = Parallel(n_jobs=n_jobs)(
        delayed(_run_batch)(z, y, b, n_clusters, random_state, n_init, spectral_k)
        for b in batches)
    acc = np.empty(len(tasks))
    for i, r in enumerate(results):
        acc[i::n_batches] = r
    rows = [(s, len(s), m) for s in subsets for m in methods]
    table = pd.DataFrame(rows, columns=["subset", "n_features", "method"])
    table["accuracy"] = acc
    table["error"] = 1.0 - acc
    return table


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
