"""Stamp-stage benchmarks: building a stamp, the 511 x 3 subset search, EM labelling.

Inputs are synthetic tracks (``trackstamp.stamps.synthetic``) with known classes. Times are
wall-clock on this machine (shared CPU: treat as upper bounds), except the stamp build, which
is the best process CPU time over repeats (single-threaded; on the shared 2-core machine wall
time is up to 2x that while other jobs run); the paper's Matlab figures (Table 4: EM labelling
25.18 s) are for a different machine and data size.
"""

from __future__ import annotations

import time

import numpy as np

from trackstamp.bench.core import BenchResult, register, timed
from trackstamp.config import StampConfig
from trackstamp.stamps.build import build_stamp
from trackstamp.stamps.synthetic import synthetic_feature_table, synthetic_track


def _cpu_timed(fn, repeat: int) -> float:
    """Best process CPU time (s) of ``repeat`` calls."""
    best = float("inf")
    for _ in range(repeat):
        c0 = time.process_time()
        fn()
        best = min(best, time.process_time() - c0)
    return best


@register("stamps.build")
def bench_stamp_build(quick: bool) -> list[BenchResult]:
    out = []
    kw = StampConfig().build_kwargs()  # what the pipeline runs (alignment etc.)
    for kind in ("car", "bike", "pedestrian"):
        tr = synthetic_track(kind, np.random.default_rng(1), n_scans=100, dt_s=1 / 37.5)
        t = _cpu_timed(lambda tr=tr: build_stamp(tr.segments_odom, tr.sensor_origins_odom,
                                                 tr.speed_mps, stamps_s=tr.stamps_s, **kw),
                       repeat=5 if quick else 15)
        out.append(BenchResult("stamps.build", f"stamp of a 100-segment {kind} track "
                               f"({sum(len(s) for s in tr.segments_odom)} returns), CPU", "ms",
                               t * 1e3, target=20.0, lower_is_better=True))
    return out


@register("stamps.selection")
def bench_subset_search(quick: bool) -> list[BenchResult]:
    from trackstamp.learning.selection import best_subset, subset_search, summary

    n = {"bike": 6, "pedestrian": 10, "car": 10} if quick else \
        {"bike": 30, "pedestrian": 170, "car": 200}
    feats, labels = synthetic_feature_table(n, seed=3, n_scans=20 if quick else 30)
    names = ("max_asp_ratio", "min_num_cells", "max_speed") if quick else None
    t0 = time.perf_counter()
    c0 = time.process_time()
    kw = {"names": names} if names else {}
    table = subset_search(feats, labels, n_jobs=1 if quick else 2, **kw)
    wall = time.perf_counter() - t0
    n_fits = len(table)
    s = summary(table).set_index("method")
    out = [BenchResult("stamps.selection", f"subset search, {n_fits} fits on {len(labels)} tracks",
                       "s", wall, target=60.0 if not quick else None, lower_is_better=True),
           BenchResult("stamps.selection", "main-process CPU during the search", "s",
                       time.process_time() - c0, lower_is_better=True)]
    for m in s.index:
        out.append(BenchResult("stamps.selection", f"best {m} accuracy (synthetic tracks)", "1",
                               float(s.loc[m, "best_accuracy"])))
    out.append(BenchResult("stamps.selection", "EM max-speed-only accuracy (synthetic)", "1",
                           float(s.loc["em", "max_speed_only"])))
    _, acc = best_subset(table, "em")
    out.append(BenchResult("stamps.selection", "EM best >= other methods' best", "1",
                           float(acc >= s["best_accuracy"].max() - 1e-12), target=1.0))
    return out


@register("stamps.labels")
def bench_unsupervised_labels(quick: bool) -> list[BenchResult]:
    from trackstamp.learning.profile import learn_profile
    from trackstamp.learning.selection import subset_search
    from trackstamp.learning.unsupervised import label_tracks

    names = ("max_asp_ratio", "max_compact", "min_num_cells", "max_num_cells", "max_speed")
    dn = {"bike": 8, "pedestrian": 15, "car": 15}
    design, dy = synthetic_feature_table(dn, seed=40, n_scans=20 if quick else 30)
    table = subset_search(design, dy, names=names, methods=("em",), n_jobs=1)
    prof = learn_profile(design, dy, np.eye(2), search_table=table, methods=("em",))
    hn = {"bike": 6, "pedestrian": 20, "car": 20} if quick else \
        {"bike": 20, "pedestrian": 150, "car": 150}
    held, hy = synthetic_feature_table(hn, seed=41, n_scans=20 if quick else 30)
    t, (labels, _) = timed(lambda: label_tracks(held, prof), repeat=1 if quick else 3)
    return [BenchResult("stamps.labels", f"EM label accuracy, {len(hy)} held-out synthetic tracks",
                        "1", float(np.mean(labels == hy)), target=0.96),
            BenchResult("stamps.labels", f"EM labelling time, {len(hy)} tracks", "s", t,
                        peer="paper (Matlab, 171 tracks)", peer_value=25.18,
                        lower_is_better=True)]
