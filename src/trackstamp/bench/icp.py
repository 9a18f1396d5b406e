"""ICP benchmark: our 2D point-to-point ICP against small_gicp's point-to-point ICP (z = 0).

Pairs come from synthetic tracks (``trackstamp.stamps.synthetic``) of cars, pedestrians and
bikes: segment k+gap is aligned onto segment k, starting from the centroid-to-centroid
translation, and compared with the true object motion between the two scans. Both methods get
the same pairs, start, correspondence gate (0.5 m), iteration budget (50) and convergence bound
(1e-6 m and rad on the last increment; ours per translation component, small_gicp on the norm
of its increment's translation and rotation parts).

What the times include, per pair: ours, the whole ``icp_2d`` call on the two (N, 2) arrays
(the checks, building the target's search grid, the iterations, the result; compiled code
already loaded: ``icp.first_call`` times loading or compiling it in a fresh process);
small_gicp, building both ``PointCloud`` s and the target's ``KdTree`` and ``align``.
Not included: making small_gicp's (N, 3) z = 0 copies (ours takes the (N, 2) arrays as they
are). A second figure, ours only, times the calls with the target prepared beforehand
(``IcpTarget``), as the stamp builder's growing reference is. Times are process CPU time (both
run single-threaded), best of interleaved repeats: on the shared 2-core machine wall time is up
to twice that while other jobs run, for both. Pairs need 10 points a side (small_gicp's
minimum), so pedestrians' leg segments are mostly left out.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time

import numpy as np

from trackstamp.bench.core import BenchResult, register
from trackstamp.geometry.icp import IcpTarget, icp_2d
from trackstamp.records import Pose2D, wrap_angle
from trackstamp.stamps.synthetic import synthetic_track

MAX_CORRESPONDENCE_M = 0.5
MAX_ITERATIONS = 50
#: the same convergence bound for both (ours: per translation component and rotation)
TOLERANCE = 1e-6
#: small_gicp refuses (and writes to stderr about) clouds below 10 points, so pairs need 10.
MIN_POINTS = 10


def make_pairs(n_tracks: int, seed: int = 0, gap: int = 1, min_points: int = MIN_POINTS
               ) -> list[tuple[np.ndarray, np.ndarray, Pose2D, Pose2D]]:
    """(source (N, 2), target (M, 2), initial, true target_T_source) from synthetic tracks."""
    rng = np.random.default_rng(seed)
    pairs = []
    kinds = ("car", "pedestrian", "bike")
    for i in range(n_tracks):
        tr = synthetic_track(kinds[i % 3], rng, n_scans=20, dt_s=0.05)
        for k in range(len(tr.segments_odom) - gap):
            src, tgt = tr.segments_odom[k + gap], tr.segments_odom[k]
            if src.shape[0] < min_points or tgt.shape[0] < min_points:
                continue
            true = tr.odom_T_object[k].compose(tr.odom_T_object[k + gap].inverse())
            d = tgt.mean(axis=0) - src.mean(axis=0)
            pairs.append((src, tgt, Pose2D(float(d[0]), float(d[1]), 0.0), true))
    return pairs


def _errors(est: Pose2D, true: Pose2D, src: np.ndarray) -> tuple[float, float]:
    """(mean displacement (m) of the source points between estimate and truth, |yaw error|).

    Displacement at the points, not of the transform's origin: segments sit metres from the
    odom origin, where a small rotation error would read as a large translation error."""
    d = est.apply(src) - true.apply(src)
    return (float(np.mean(np.hypot(d[:, 0], d[:, 1]))),
            float(abs(wrap_angle(est.yaw_rad - true.yaw_rad))))


def run_ours(pairs, prepared: bool = False) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """(CPU seconds per pair, (P, 2) [translation, rotation] errors, (P,) converged,
    (P,) iterations). ``prepared``: the targets are made ``IcpTarget`` s before the clock."""
    out = []
    targets = [IcpTarget(p[1]) if prepared else p[1] for p in pairs]
    t0 = time.process_time()
    for (src, _, init, _), tgt in zip(pairs, targets, strict=True):
        out.append(icp_2d(src, tgt, init, max_iterations=MAX_ITERATIONS,
                          max_correspondence_m=MAX_CORRESPONDENCE_M, tolerance=TOLERANCE))
    dt = (time.process_time() - t0) / len(pairs)
    err = np.array([_errors(r.target_T_source, p[3], p[0]) for r, p in zip(out, pairs, strict=True)])
    return (dt, err, np.array([r.converged for r in out]),
            np.array([r.n_iterations for r in out]))


def run_small_gicp(pairs) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    import small_gicp

    def z(p: np.ndarray) -> np.ndarray:
        return np.column_stack([p, np.zeros(p.shape[0])])

    inits = []
    for _, _, init, _ in pairs:
        m = np.eye(4)
        m[:2, :2] = init.as_matrix()[:2, :2]
        m[:2, 3] = [init.x_m, init.y_m]
        inits.append(m)
    srcs = [z(p[0]) for p in pairs]
    tgts = [z(p[1]) for p in pairs]
    out = []
    t0 = time.process_time()
    for s3, t3, m in zip(srcs, tgts, inits, strict=True):
        tc = small_gicp.PointCloud(t3)
        sc = small_gicp.PointCloud(s3)
        tree = small_gicp.KdTree(tc)
        out.append(small_gicp.align(tc, sc, tree, init_T_target_source=m, registration_type="ICP",
                                    max_correspondence_distance=MAX_CORRESPONDENCE_M,
                                    max_iterations=MAX_ITERATIONS, num_threads=1,
                                    rotation_epsilon=TOLERANCE, translation_epsilon=TOLERANCE))
    dt = (time.process_time() - t0) / len(pairs)
    err = []
    for r, p in zip(out, pairs, strict=True):
        t = r.T_target_source
        est = Pose2D(float(t[0, 3]), float(t[1, 3]), float(np.arctan2(t[1, 0], t[0, 0])))
        err.append(_errors(est, p[3], p[0]))
    return (dt, np.array(err), np.array([r.converged for r in out]),
            np.array([r.iterations for r in out]))


@register("icp.pairs")
def bench_icp(quick: bool) -> list[BenchResult]:
    pairs = make_pairs(6 if quick else 30, seed=0, gap=2)
    run_ours(pairs[:5])  # warm up
    run_small_gicp(pairs[:5])
    ours, theirs, prepared = [], [], []
    for _ in range(3 if quick else 5):  # interleaved, so both see the same machine load
        ours.append(run_ours(pairs))
        theirs.append(run_small_gicp(pairs))
        prepared.append(run_ours(pairs, prepared=True)[0])
    t_ours, e_ours, c_ours, i_ours = min(ours, key=lambda x: x[0])
    t_peer, e_peer, c_peer, i_peer = min(theirs, key=lambda x: x[0])
    peer = "small_gicp ICP (z=0)"
    return [
        BenchResult("icp.pairs", "CPU time per segment pair", "us", t_ours * 1e6, peer,
                    t_peer * 1e6, target=t_peer * 1e6, lower_is_better=True),
        BenchResult("icp.pairs", "CPU time per pair, ours with the target prepared beforehand",
                    "us", min(prepared) * 1e6, lower_is_better=True),
        BenchResult("icp.pairs", "mean iterations per pair", "1", float(i_ours.mean()), peer,
                    float(i_peer.mean()), lower_is_better=True),
        BenchResult("icp.pairs", "median point displacement error", "m", float(np.median(e_ours[:, 0])),
                    peer, float(np.median(e_peer[:, 0])), lower_is_better=True),
        BenchResult("icp.pairs", "median rotation error", "deg",
                    float(np.degrees(np.median(e_ours[:, 1]))), peer,
                    float(np.degrees(np.median(e_peer[:, 1]))), lower_is_better=True),
        BenchResult("icp.pairs", "90th pct point displacement error", "m",
                    float(np.percentile(e_ours[:, 0], 90)), peer,
                    float(np.percentile(e_peer[:, 0], 90)), lower_is_better=True),
        BenchResult("icp.pairs", "converged fraction", "1", float(c_ours.mean()), peer,
                    float(c_peer.mean())),
        BenchResult("icp.pairs", "number of pairs", "1", float(len(pairs))),
    ]


_FIRST_CALL = """
import time
c0 = time.process_time()
import numpy as np
from trackstamp.geometry.icp import icp_2d
c1 = time.process_time()
pts = np.random.default_rng(0).normal(size=(30, 2))
assert icp_2d(pts + 0.01, pts).converged
print(c1 - c0, time.process_time() - c1)
"""


def first_call_cpu_s(cache_dir: str | None = None) -> tuple[float, float]:
    """(CPU s to import the ICP module (numba included), CPU s of the first ``icp_2d`` call)
    in a fresh process; with ``cache_dir`` numba's cache is there (an empty folder: compile)."""
    env = dict(os.environ)
    if cache_dir is not None:
        env["NUMBA_CACHE_DIR"] = cache_dir
    out = subprocess.run([sys.executable, "-c", _FIRST_CALL], capture_output=True, text=True,
                         check=True, env=env, timeout=300)
    imp, first = out.stdout.split()
    return float(imp), float(first)


@register("icp.first_call")
def bench_first_call(quick: bool) -> list[BenchResult]:
    first_call_cpu_s()  # the package's own cache is filled (compiled once if it was not)
    imp, cached = first_call_cpu_s()
    out = [BenchResult("icp.first_call", "import of geometry.icp (numba too), fresh process, "
                       "CPU", "s", imp, lower_is_better=True),
           BenchResult("icp.first_call", "first icp_2d call, compiled code from the disk cache, "
                       "CPU", "s", cached, lower_is_better=True)]
    if not quick:
        with tempfile.TemporaryDirectory() as empty:
            out.append(BenchResult("icp.first_call", "first icp_2d call, empty cache (compiles), "
                                   "CPU", "s", first_call_cpu_s(empty)[1], lower_is_better=True))
    return out
