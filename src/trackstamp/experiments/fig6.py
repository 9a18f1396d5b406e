"""Fig. 6 (paper §4.4): clustering error of every stamp-feature subset, three methods, sorted.

The tracks are the evaluation set's persistent tracks that have a stamp and follow a moving,
labelled object (true label by the Contract 2 rule); the search itself is
``learning.selection.subset_search`` (511 subsets × EM / hierarchical / locally scaled
spectral, clusters matched to labels by the Hungarian method).

The paper's figure is the default (the 9 features of eq. 9, standardised). ``names`` and
``log_features`` run the same search on other features, e.g. the paper's 9 plus the two
motion-frame extents of ``stamps.features.motion_extents`` (2047 subsets), with count, speed
and extent features taken as log(1 + x) first (``learning.selection.LOG_FEATURES``).
"""

from __future__ import annotations

import logging
import time
from pathlib import Path

import numpy as np
import pandas as pd

from trackstamp.experiments.plotting import finish_figure

log = logging.getLogger(__name__)

METHOD_TITLES = {"em": "EM", "hierarchical": "Hierarchical Clust.", "spectral": "Spectral Clust. (LS)"}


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


def run_fig6(tracks: pd.DataFrame, *, n_jobs: int = 2, n_init: int = 5, spectral_k: int = 5,
             random_state: int = 0, max_subset_size: int | None = None,
             names: tuple[str, ...] | None = None, log_features: tuple[str, ...] = ()) -> dict:
    """The search and its figures: best accuracy per method (percent), max-speed-only (EM),
    the best EM subsets, the sorted error curves, the full table and the time taken.

    ``max_subset_size`` limits the subsets searched (only for very quick runs; None = all 511).
    ``names`` (default the paper's 9) and ``log_features`` (taken as log(1 + x) before the
    search's standardisation; default none, as the paper): see the module doc.
    """
    from trackstamp.learning.selection import (
        best_subsets,
        log_columns,
        sorted_error_curves,
        subset_accuracy,
        subset_search,
    )
    from trackstamp.learning.selection import summary as sel_summary
    from trackstamp.stamps.features import FEATURE_NAMES

    names = FEATURE_NAMES if names is None else tuple(names)
    feats, y = fig6_tracks(tracks, names)
    if log_features:
        feats = pd.DataFrame(log_columns(feats.to_numpy(dtype=np.float64), names, tuple(log_features)),
                             index=feats.index, columns=feats.columns)
    t = time.perf_counter()
    table = subset_search(feats, y, n_jobs=n_jobs, n_init=n_init, spectral_k=spectral_k, random_state=random_state,
                          names=names)
    if max_subset_size is not None:
        table = table[table["n_features"] <= max_subset_size].reset_index(drop=True)
    elapsed = time.perf_counter() - t
    summ = sel_summary(table).set_index("method")
    best = best_subsets(table, "em", top=5)
    try:
        speed = 100.0 * subset_accuracy(table, ("max_speed",), "em")
    except KeyError:
        speed = float("nan")
    return {
        "em_best_accuracy": 100.0 * float(summ.loc["em", "best_accuracy"]),
        "hierarchical_best_accuracy": 100.0 * float(summ.loc["hierarchical", "best_accuracy"]),
        "spectral_best_accuracy": 100.0 * float(summ.loc["spectral", "best_accuracy"]),
        "max_speed_only_accuracy": speed,
        "best_subsets": [list(s) for s in best["subset"]],
        "best_subset_accuracies": [100.0 * float(a) for a in best["accuracy"]],
        "curves": sorted_error_curves(table),
        "n_tracks": int(len(y)),
        "class_counts": {c: int((y == c).sum()) for c in np.unique(y)},
        "n_subsets": int(table["subset"].map(tuple).nunique()),
        "search_s": elapsed,
        "table": table,
    }


def plot_fig6(curves: dict[str, np.ndarray], path: Path, title: str = "") -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    for m in ("hierarchical", "spectral", "em"):
        if m in curves:
            ax.plot(np.arange(1, len(curves[m]) + 1), curves[m], label=METHOD_TITLES.get(m, m))
    ax.set_xlabel("Possible combination of features (sorted)")
    ax.set_ylabel("Error")
    ax.set_ylim(0, max(0.5, max((float(np.max(c)) for c in curves.values()), default=0.5)))
    ax.legend()
    return finish_figure(fig, ax, path, title)
