"""Sample-based joint probabilistic data association (Frank et al. 2003; Schulz et al. 2003).

Pure functions of arrays plus a thin collaborator class :class:`SampleJPDA`.

Definitions (T tracks of P weighted particles, M segment centroids z_j in odom):

- particle likelihood ``l_tj(p) = N(z_j; x_tp, sigma^2 I)`` (x_tp the particle's position);
- particle-averaged likelihood ``L_tj = sum_p w_tp l_tj(p)``: the predicted measurement
  density of track t at z_j, the sample estimate of the integral in JPDA's event likelihood;
- gate: track t may explain segment j when the centroid lies within
  ``gate_m + gate_spread_factor * s_t`` of the track's mean position, s_t = the RMS spread of
  its particles (a coasting track's gate opens as it grows uncertain);
- clusters: connected components of the bipartite track-segment gate graph; joint events of
  different clusters are independent, so each cluster is solved alone;
- joint event theta (each track takes at most one segment, each segment at most one track)
  has ``P(theta) ∝ prod_{t->j} P_D L_tj / lambda * prod_{t->0} (1 - P_D)`` with ``lambda`` the
  clutter density (per m^2) and P_D the detection probability;
- marginals ``beta_tj = sum_{theta: t->j} P(theta)``, ``beta_t0 = sum_{theta: t->0} P(theta)``;
  ``beta_t0 + sum_j beta_tj = 1`` per track;
- particle update: the posterior is the mixture ``beta_t0 p(x) + sum_j beta_tj p(x | z_j)``,
  so weights become ``w_tp (beta_t0 + sum_j beta_tj l_tj(p) / L_tj)`` (already normalised);
  this is Schulz et al.'s ``sum_j beta_tj l_tj(p)`` plus the missed-detection term, written
  with each component normalised so that the mixture weights are exactly the betas;
- systematic resampling of a track when its effective sample size 1 / sum w^2 falls below
  ``ess_fraction * P``.

Event enumeration is exact within a cluster while the number of joint events stays at or below
``max_events``; a bigger cluster (a crowd packed inside one gate) falls back to Fitzgerald's
"cheap JPDA" approximation ``beta_tj = G_tj / (S_t + S_j - G_tj + B)`` with
``G_tj = P_D L_tj / lambda``, ``S_t = sum_j G_tj``, ``S_j = sum_t G_tj``, ``B = 1 - P_D``, which
keeps the competition between tracks for a segment without enumerating. Clusters of one track
(the common case) have the closed form ``beta_tj ∝ G_tj``, ``beta_t0 ∝ B``, computed for all of
them at once; so do clusters of two tracks (``_closed_form_kernel``; its numpy reference
``two_track_marginals`` in tests/tracking/numpy_reference.py is equal to the
enumeration to ~1e-14: a different summation order).

Written by hand: Stone Soup's JPDA works on Python objects per hypothesis (tens of ms per scan
for 20 targets); a 37.5 Hz laser needs the whole association in a few ms.

Compiled (numba, ``cache=True``; session 6): ``SampleJPDA.associate`` runs its per-particle
work (means and spreads, gate, likelihoods, weight update, ESS, systematic resampling) and the
clusters with their one- and two-track closed forms as compiled loops; clusters of three or
more tracks are still enumerated by the array code above. Every sum is taken in numpy's order
(in order where numpy's loop is, pairwise as ``np.add.reduce`` over a contiguous row: see
``_pairwise_sum``), and the two dot products whose order numpy picks per CPU (SIMD
``einsum`` over contiguous rows) stay numpy calls, so the result is the numpy version's bit
for bit (``tests/tracking/test_kernels_compiled.py`` keeps that version and compares them;
the tracks of the held-out logs crowded seed 5 and campus seed 12 are identical). Measured on
the bench's crowded log (~23 tracks of 200 particles): association 1.2-1.4 -> 0.4-0.45 ms per
scan.

Session 8: the enumeration of the clusters of three or more tracks is compiled too
(``_enumerate_kernel``: the same events in the same order, the lower bound of
:func:`_surely_too_many_events` included; ``_marginals_kernel``: the sums of
:func:`_enumerate_cluster` in its order), with the logarithms and exponentials left to numpy;
``associate`` runs in five compiled calls and the two dot products (gate and likelihoods,
underflow drop and closed forms, reweighting, resampling in one each). The numpy enumeration
stays for clusters of more than 63 segments and as the reference
(``tests/tracking/test_speed3_association_exact.py``: equal bit for bit, also the front end's
tracks and observations on seeded logs); the resampling's searches walk on from the previous
draw's answer where the offset cumulative weights ascend (the binary search's answers).
Measured replaying every call of a front end run (old and new interleaved on the same inputs,
fastest of 5, two busy cores): ``associate`` 0.14-0.19 -> 0.08-0.11 ms per scan on campus seed
12 (6 tracks), 0.37-0.41 -> 0.21-0.22 ms on the bench's crowded log (25 tracks).

Session 9: ``associate`` is one compiled call up to the resampling draws (``_associate_kernel``),
the two dot products included: ``_einsum_rows`` sums as numpy's einsum loop does at the x86-64
baseline numpy is built for (two lanes, no fused multiply-add), checked against ``np.einsum`` at
import (:data:`EINSUM_DOT_EXACT`; where it differs, the session-8 calls run,
:meth:`SampleJPDA._associate_reference`, also the reference of the tests). Clusters of three or
more tracks are still enumerated between the two calls.

Session 12: ``_associate_rows_kernel`` is ``_associate_kernel`` with each track's own sigma^2
and 2 pi sigma^2 as (T,) rows (tracking/centroid_noise.py's per-track sigma in the one call;
``_associate_kernel`` calls it with equal rows: the same operations, bit for bit,
tests/tracking/test_sigfuse_exact.py).

Session 13 (helper SPEEDF; bit for bit: tests/tracking/test_speedf_exact.py): on the bench's
crowded log (25 tracks, 40 measurements a scan) half the scans have clusters of three or more
tracks (288 of three, 114 of four, ... up to eleven in 746 scans), each enumerated between two
compiled calls, the weights recomputed after them: ``_associate_solved_kernel`` solves them
inside the one call (``_solve_clusters_kernel``: the same enumeration and marginals, the
logarithms and exponentials compiled where they equal numpy's, checked at import until
session 16, :data:`NUMPY_EXP_LOG_EXACT`), then the weights, and boxes five arrays instead of eleven; a cluster for cheap
JPDA or of more than 63 segments sends the call back to the two-call path (the same values).
The recorded associations of that log (``TrackSigmaJPDA``, in place, load 5-8 on two cores):
278 -> 231 us a call (median of 6; its kernel ~100 us, of which the likelihoods' exponentials
and divisions ~55, the means and squared distances ~23). The resampling copies element by
element (no slice views per particle; ~15 % of it); with ``sums_in_order`` the spreads are summed
as the squared distances come (no (T, P) array: ~2 us a call).

Session 15 (helper SPEED; bit for bit: tests/tracking/test_speed5_clusters_exact.py): on AVX-512
CPUs (this project's machine) numpy's SIMD ``exp`` / ``log`` differ from libm's (433 of 10,004
test values for ``exp``, 1 for ``log``), so :data:`NUMPY_EXP_LOG_EXACT` is False there and the clusters
of three or more tracks went by :func:`solve_clusters_loop`, five Python-level calls a cluster.
:func:`solve_clusters` now enumerates them all in one compiled call
(``_enumerate_clusters_kernel``), takes the exponentials of all their log weights in one numpy
call (numpy's loops take each element alone: the same values as one call per cluster) and the
marginals in one more (``_marginals_clusters_kernel``).

Session 16 (helper SPEED2; design change, not bit for bit on AVX-512 CPUs): the enumeration's
references take libm's ``exp`` / ``log`` (:func:`exp_libm`, :func:`log_libm`: the compiled kernels'
``math.exp`` / ``math.log``, element by element) instead of numpy's, so the compiled solution inside
the one call is the reference's on every CPU (until then an import-time check, now
:data:`NUMPY_EXP_LOG_EXACT`, kept it off on AVX-512 CPUs) and the results no longer
depend on the CPU's SIMD loops. Where numpy's functions are libm's nothing changes; here some
clusters' marginals change in the last bits: on the tracker replays (tuning campus 12/77/31,
crowded 5/12, validation campus 53/44, crowded 41, seeds 0-3) every MOTA, IDF1, miss, false
positive, switch and persistency figure is the same to its printed digits
(``tests/tracking/test_speed6_association_exact.py``: old against new on a crowded stream, and
the one call against the two-call path and the loop, bit for bit). Measured in one process on the
bench's crowded log (old and new paths interleaved, 24 runs each, load 3-4 on two cores): tracking
0.423 -> 0.397 ms a scan (min; medians 0.435 -> 0.419).

Session 19 (helper SPEED6; design change, not bit for bit): the particle likelihoods' exponential is
:func:`exp_nonpositive` (within 1.5 ulp of libm's, 84 % of values the same double) instead of libm's
``math.exp``, and ``_likelihoods_rows_kernel`` writes a pair's exponents into its row before taking
them, so that loop runs on contiguous values and vectorises: the kernel 33 -> 14 us a call (30 pairs
of 200 particles, interleaved, load ~9). Tracker replays, tuning logs (campus 12/77/31, crowded
5/12), seeds 0-7, libm -> this: MOTA 0.725 -> 0.725, IDF1 0.727 -> 0.727, moving persistent 0.829 ->
0.828, static clutter 0.033 -> 0.032, false positives a log 351 -> 351; validation (campus 53/44,
crowded 41, seeds 0-3) 0.782 / 0.735 / 0.848 / 0.028 before and after. The differences stay in the
last bits: on the bench's crowded stream every observation (track, segment, Redetected,
persistency) is the same, speeds within 1.7e-15 relative, and the datmo overtakes RMS is the same
at tracker seeds 0-7 (a resampling draw would have to fall within an ulp of a weight boundary).
``_associate_solved_kernel`` on 248 recorded calls of that stream (HEAD's and this module loaded
side by side, interleaved, 5 runs): 103-118 -> 78-87 us a call.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

logger = logging.getLogger(__name__)


def _surely_too_many_events(gated: np.ndarray, max_events: int) -> bool:
    """True when a lower bound on the number of joint events of an (n, m) gate matrix already
    exceeds ``max_events`` (so the enumeration would give up; False says nothing).

    The events are the matchings of the gate graph, a number that does not depend on the order
    the tracks are taken in. Taken in some order, track t has at least ``deg_t - c_t`` free
    options in every event of the tracks before it, c_t = the number of those earlier tracks
    that share a segment with t (only they can have used one of t's segments, one each), so
    ``prod_t (1 + max(0, deg_t - c_t))`` bounds the count from below. Tried for a few orders,
    only when the plain upper bound ``prod_t (1 + deg_t)`` exceeds ``max_events``.
    """
    deg = gated.sum(axis=1)
    if np.prod(deg + 1.0) <= max_events:
        return False
    gf = gated.astype(np.float64)
    share = (gf @ gf.T) > 0
    for order in (np.argsort(-deg, kind="stable"), np.argsort(deg, kind="stable"), np.arange(deg.size)):
        c = np.tril(share[np.ix_(order, order)], -1).sum(axis=1)
        if np.prod(1.0 + np.maximum(0, deg[order] - c)) > max_events:
            return True
    return False


def _enumerate_cluster(g: np.ndarray, b: float, max_events: int) -> tuple[np.ndarray, np.ndarray] | None:
    """Exact marginals for one cluster. ``g`` (n, m) event factors G_tj (0 where not gated).

    Builds all joint events track by track, as arrays: a loop over the n tracks of the cluster,
    never over events. Each track's step extends every event by "no segment" (all kept, in
    order), then by each gated option j on the events where j is still free (option-major
    order). An event is kept as its parent event and option per step plus the bitmask of its
    used segments, so a step copies O(events), not the (events x tracks) assignment matrix;
    the assignments are read back at the end by following the parents. A cluster whose events
    surely exceed ``max_events`` (:func:`_surely_too_many_events`) is not enumerated. Returns
    (beta (n, m), beta0 (n,)), or None when the events would exceed ``max_events``.
    """
    n, m = g.shape
    if m > 63:  # more segments than bits in a mask: the matrix form
        return _enumerate_cluster_matrix(g, b, max_events)
    gated = g > 0
    if _surely_too_many_events(gated, max_events):
        return None
    logg = log_libm(np.where(gated, g, 1.0))
    logb = _log_b(b)
    bit = np.left_shift(np.uint64(1), np.arange(m, dtype=np.uint64))
    used = np.zeros(1, dtype=np.uint64)  # (E,) segments taken by each event
    logw = np.zeros(1)
    parents, options, sizes = [], [], []
    for t in range(n):
        opts = np.flatnonzero(gated[t])
        e = used.size
        ev = np.tile(np.arange(e), opts.size)
        op = np.repeat(opts, e)
        opbit = bit[op]
        free = (used[ev] & opbit) == 0
        ev, op, opbit = ev[free], op[free], opbit[free]
        if e + ev.size > max_events:
            return None
        sizes.append(e)
        parents.append(ev)
        options.append(op)
        used = np.concatenate([used, used[ev] | opbit])
        logw = np.concatenate([logw + logb, logw[ev] + logg[t, op]])
    w = exp_libm(logw - logw.max())
    w /= w.sum()
    beta = np.empty((n, m))
    beta0 = np.empty(n)
    idx = np.arange(w.size)  # each final event's ancestor at the current step
    for t in range(n - 1, -1, -1):
        k = idx - sizes[t]
        ext = k >= 0  # the event took an option at step t (else "no segment", parent = itself)
        col = np.zeros(idx.size, dtype=np.int64)  # option + 1, 0 = no segment
        col[ext] = options[t][k[ext]] + 1
        idx[ext] = parents[t][k[ext]]
        # sums in event order, as the matrix form's add.at / column sums
        acc = np.bincount(col, weights=w, minlength=m + 1)
        beta0[t] = acc[0]
        beta[t] = acc[1:]
    return beta, beta0


def _enumerate_cluster_matrix(g: np.ndarray, b: float, max_events: int) -> tuple[np.ndarray, np.ndarray] | None:
    """:func:`_enumerate_cluster` with the (events x tracks) assignment matrix and (events x m)
    used flags (same events, same order, same marginals); for clusters of more than 63 segments."""
    n, m = g.shape
    gated = g > 0
    assign = np.zeros((1, 0), dtype=np.int64)  # (E, t) segment index per track, -1 = none
    used = np.zeros((1, m), dtype=bool)
    logw = np.zeros(1)
    logg = log_libm(np.where(gated, g, 1.0))
    logb = _log_b(b)
    for t in range(n):
        # events extended by "no segment" (all kept), then by each gated option j on the
        # events where j is still free; option-major order, as arrays
        opts = np.flatnonzero(gated[t])
        e = assign.shape[0]
        ev = np.tile(np.arange(e), opts.size)
        op = np.repeat(opts, e)
        free = ~used[ev, op]
        ev, op = ev[free], op[free]
        src = np.concatenate([np.arange(e), ev])
        assign = np.column_stack([assign[src], np.concatenate([np.full(e, -1), op])])
        used = used[src]
        used[np.arange(e, src.size), op] = True
        logw = logw[src] + np.concatenate([np.full(e, logb), logg[t, op]])
        if len(assign) > max_events:
            return None
    w = exp_libm(logw - logw.max())
    w /= w.sum()
    beta = np.zeros((n, m))
    rows = np.broadcast_to(np.arange(n), assign.shape)
    hit = assign >= 0
    np.add.at(beta, (rows[hit], assign[hit]), np.broadcast_to(w[:, None], assign.shape)[hit])
    beta0 = (w[:, None] * (assign < 0)).sum(axis=0)
    return beta, beta0


def cheap_jpda(g: np.ndarray, b: float) -> tuple[np.ndarray, np.ndarray]:
    """Fitzgerald's approximation for (n, m) factors G: (beta (n, m), beta0 (n,)), renormalised
    per track."""
    s_t = g.sum(axis=1, keepdims=True)
    s_j = g.sum(axis=0, keepdims=True)
    beta = np.where(g > 0, g / (s_t + s_j - g + b), 0.0)
    beta0 = np.full(g.shape[0], b) / (s_t[:, 0] + b)
    total = beta.sum(axis=1) + beta0
    return beta / total[:, None], beta0 / total


def joint_association_probabilities(
    mean_likelihood: np.ndarray, gated: np.ndarray, p_detection: float, clutter_density_per_m2: float,
    max_events: int = 20000,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Marginal association probabilities over gated clusters.

    ``mean_likelihood`` (T, M) the particle-averaged L_tj (only gated entries are read),
    ``gated`` (T, M) bool. Returns beta (T, M), beta0 (T,), exact (T,) bool (False where the
    track's cluster was too big and the cheap-JPDA fallback was used).

    The clusters and the closed forms of one- and two-track clusters are compiled
    (``_closed_form_kernel``); bigger clusters are enumerated here, one call each. The same
    values bit for bit as the numpy version (``tests/tracking/test_kernels_compiled.py``).
    """
    t, m = gated.shape
    if t == 0 or m == 0:
        return np.zeros((t, m)), np.ones(t), np.ones(t, dtype=bool)
    b = 1.0 - p_detection
    gated = np.ascontiguousarray(gated, dtype=bool)
    g = np.where(gated, p_detection * mean_likelihood / clutter_density_per_m2, 0.0)
    beta, beta0, track_label, seg_label, rest = _closed_form_kernel(g, gated, b, max_events)
    exact = np.ones(t, dtype=bool)
    solve_clusters(g, track_label, seg_label, rest, b, max_events, beta, beta0, exact)
    return beta, beta0, exact


def solve_clusters(g: np.ndarray, track_label: np.ndarray, seg_label: np.ndarray, rest: np.ndarray, b: float,
                   max_events: int, beta: np.ndarray, beta0: np.ndarray, exact: np.ndarray) -> None:
    """The marginals of the clusters labelled ``rest`` written into ``beta``, ``beta0`` (and
    ``exact`` False where cheap JPDA was used): :func:`solve_clusters_loop`'s values bit for bit,
    every cluster enumerated in one compiled call (``_enumerate_clusters_kernel``), their
    weights' exponentials one :func:`exp_libm` call on the clusters' log weights side by side
    (element by element: the same values as one call per cluster), the marginals
    one compiled call (``_marginals_clusters_kernel``); the clusters for cheap JPDA or of more
    than 63 segments after them, as the loop does them (session 15: no Python per cluster)."""
    if rest.size == 0:
        return
    logg = log_libm(np.where(g > 0, g, 1.0))
    logb = _log_b(b)
    status, shifted, w_end, parents, options, sizes, ti, sj, t_end, s_end = _enumerate_clusters_kernel(
        g, logg, float(logb), track_label, seg_label, np.ascontiguousarray(rest, dtype=np.int64), max_events)
    _marginals_clusters_kernel(exp_libm(shifted), w_end, parents, options, sizes, ti, sj, t_end, s_end, status,
                               beta, beta0)
    if status.any():
        for q in status.nonzero()[0].tolist():  # (rare) as solve_clusters_loop
            c = rest[q]
            if status[q] == 1:
                _cheap_fallback(g, ti[t_end[q]:t_end[q + 1]], sj[s_end[q]:s_end[q + 1]], b, beta, beta0, exact)
            else:  # more segments than bits in a mask
                solve_cluster(g, track_label == c, seg_label == c, b, max_events, beta, beta0, exact)


def _cheap_fallback(g: np.ndarray, ti: np.ndarray, sj: np.ndarray, b: float, beta: np.ndarray, beta0: np.ndarray,
                    exact: np.ndarray) -> None:
    """A cluster (tracks ``ti``, segments ``sj``) past the enumeration's event limit: cheap JPDA's
    marginals into ``beta``, ``beta0``, its tracks marked not ``exact``."""
    logger.debug("cluster of %d tracks, %d segments: cheap-JPDA fallback", ti.size, sj.size)
    res = cheap_jpda(g[np.ix_(ti, sj)], b)
    exact[ti] = False
    beta[np.ix_(ti, sj)] = res[0]
    beta0[ti] = res[1]


def solve_clusters_loop(g: np.ndarray, track_label: np.ndarray, seg_label: np.ndarray, rest: np.ndarray, b: float,
                        max_events: int, beta: np.ndarray, beta0: np.ndarray, exact: np.ndarray) -> None:
    """The marginals of the clusters labelled ``rest`` written into ``beta``, ``beta0`` (and
    ``exact`` False where cheap JPDA was used): :func:`solve_cluster`'s values bit for bit, the
    enumeration compiled (``_enumerate_kernel``, ``_marginals_kernel``); the logarithms and
    exponentials by :func:`log_libm` / :func:`exp_libm` (numpy's until session 16; its SIMD
    versions differ from libm's in the last bit on AVX-512 CPUs). Clusters of more than 63
    segments go to :func:`solve_cluster`.
    One cluster at a time (until session 15 :func:`solve_clusters` itself; its reference now)."""
    if rest.size == 0:
        return
    logg = log_libm(np.where(g > 0, g, 1.0))
    logb = _log_b(b)
    for c in rest:  # the other multi-track clusters, by label (1-D: ``nonzero`` is ``flatnonzero`` without its wrappers)
        ti, sj = (track_label == c).nonzero()[0], (seg_label == c).nonzero()[0]
        status, shifted, parents, options, sizes = _enumerate_kernel(g, logg, float(logb), ti, sj, max_events)
        if status == 0:
            _marginals_kernel(exp_libm(shifted), parents, options, sizes, ti, sj, beta, beta0)
        elif status == 1:
            _cheap_fallback(g, ti, sj, b, beta, beta0, exact)
        else:  # more segments than bits in a mask
            solve_cluster(g, track_label == c, seg_label == c, b, max_events, beta, beta0, exact)


def solve_cluster(g: np.ndarray, tracks: np.ndarray, segments: np.ndarray, b: float, max_events: int,
                  beta: np.ndarray, beta0: np.ndarray, exact: np.ndarray) -> None:
    """The marginals of one cluster (``tracks`` (T,), ``segments`` (M,) bool) written into
    ``beta``, ``beta0``: by enumeration, or cheap JPDA (``exact`` False) when its events are
    too many. ``g`` (T, M) the event factors."""
    ti, sj = np.flatnonzero(tracks), np.flatnonzero(segments)
    gc = g[np.ix_(ti, sj)]
    res = _enumerate_cluster(gc, b, max_events)
    if res is None:
        logger.debug("cluster of %d tracks, %d segments: cheap-JPDA fallback", ti.size, sj.size)
        res = cheap_jpda(gc, b)
        exact[ti] = False
    beta[np.ix_(ti, sj)] = res[0]
    beta0[ti] = res[1]


def drop_underflow(gated: np.ndarray, ti: np.ndarray, sj: np.ndarray, lik: np.ndarray, lbar: np.ndarray):
    """The gated pairs (ti, sj) with their likelihoods (K, P) and means (K,), without those
    whose mean likelihood underflows (not a possible association; ungated in ``gated``)."""
    ok = lbar > 1e-300
    if ok.all():
        return ti, sj, lik, lbar
    gated[ti[~ok], sj[~ok]] = False
    return ti[ok], sj[ok], lik[ok], lbar[ok]


@dataclass(frozen=True)
class AssociationResult:
    """The association of one scan: beta (T, M), beta0 (T,), exact (T,) bool, gated (T, M) and
    the updated, possibly resampled particles (T, P, 5) and weights (T, P)."""

    beta: np.ndarray
    beta0: np.ndarray
    exact: np.ndarray
    gated: np.ndarray
    particles: np.ndarray
    weights: np.ndarray


def _result(beta: np.ndarray, beta0: np.ndarray, exact: np.ndarray, gated: np.ndarray, particles: np.ndarray,
            weights: np.ndarray) -> AssociationResult:
    """``AssociationResult(beta, beta0, exact, gated, particles, weights)`` with its fields set at
    once, not one ``object.__setattr__`` each (the frozen dataclass's ``__init__``; every scan)."""
    res = object.__new__(AssociationResult)
    res.__dict__.update(beta=beta, beta0=beta0, exact=exact, gated=gated, particles=particles, weights=weights)
    return res


class SampleJPDA:
    """The tracker's associator collaborator: gate, cluster, JPDA marginals, particle update."""

    _compiled = True
    """:meth:`associate` as one compiled call (False: the session-8 calls, the reference)."""
    _solve_compiled = True
    """The clusters of three or more tracks enumerated inside that call (``_associate_solved_kernel``,
    session 13; False: between two calls, :func:`solve_clusters`, the reference: the same values)."""

    def __init__(self, p_detection: float = 0.9, clutter_density_per_m2: float = 0.01,
                 measurement_sigma_m: float = 0.2, gate_m: float = 1.5,
                 gate_spread_factor: float = 2.0, max_events: int = 20000,
                 ess_fraction: float = 0.5) -> None:
        self.p_detection = p_detection
        self.clutter_density_per_m2 = clutter_density_per_m2
        self.measurement_sigma_m = measurement_sigma_m
        self.gate_m = gate_m
        self.gate_spread_factor = gate_spread_factor
        self.max_events = max_events
        self.ess_fraction = ess_fraction

    def associate(self, particles: np.ndarray, weights: np.ndarray, centroids_m: np.ndarray,
                  rng: np.random.Generator, overwrite_particles: bool = False) -> AssociationResult:
        """``particles`` (T, P, 5) predicted, ``weights`` (T, P), ``centroids_m`` (M, 2) odom.
        With ``overwrite_particles`` (the tracker's own predicted array) the resampled rows are
        written into ``particles`` itself, not into a copy of the whole array (the same values).

        The per-particle work (means and spreads, gate, likelihoods, weight update, resampling)
        is compiled (``_kernels``); the two SIMD dot products (``np.einsum`` over contiguous
        rows, whose summation order numpy picks per CPU) stay numpy calls, so the result is
        that of the numpy version (``tests/tracking/test_kernels_compiled.py``) bit for bit.
        """
        particles = np.ascontiguousarray(particles, dtype=np.float64)
        weights = np.ascontiguousarray(weights, dtype=np.float64)
        centroids_m = np.ascontiguousarray(centroids_m, dtype=np.float64).reshape(-1, 2)
        p = weights.shape[1]
        if self._compiled and EINSUM_DOT_EXACT:  # session 9: one compiled call up to the resampling draws
            sig2 = self.measurement_sigma_m ** 2
            if self._solve_compiled:  # session 13: the clusters solved in that call too
                t = weights.shape[0]
                res = self._finish_solved(_associate_solved_kernel(
                    particles, weights, centroids_m, self.gate_m, self.gate_spread_factor, _row(t, sig2),
                    _row(t, 2.0 * np.pi * sig2), self.p_detection, self.clutter_density_per_m2,
                    1.0 - self.p_detection, self.max_events, self.ess_fraction * p, False), particles, rng,
                    overwrite_particles)
                if res is not None:
                    return res
            return self._finish(_associate_kernel(
                particles, weights, centroids_m, self.gate_m, self.gate_spread_factor, sig2, 2.0 * np.pi * sig2,
                self.p_detection, self.clutter_density_per_m2, 1.0 - self.p_detection, self.max_events,
                self.ess_fraction * p), particles, weights, rng, overwrite_particles)
        return self._associate_reference(particles, weights, centroids_m, rng)

    def _finish_solved(self, out: tuple, particles: np.ndarray, rng: np.random.Generator,
                       overwrite_particles: bool) -> AssociationResult | None:
        """The association from ``_associate_solved_kernel``'s values ``out`` (the resampling draws,
        into ``particles`` themselves with ``overwrite_particles``); None when a cluster needs cheap
        JPDA or holds more than 63 segments (rare: the caller runs :meth:`_finish`'s path instead)."""
        ok, gated, beta, beta0, new_w, mask, r = out
        if not ok:
            return None
        exact = np.empty(beta0.shape[0], dtype=bool)
        exact.fill(True)
        if r:
            if overwrite_particles and particles.flags.writeable:  # _resample_inplace_kernel's work, its
                _resample_into(particles, new_w, mask, rng.random((r, 1)), particles)  # return not boxed
            else:
                particles = _resample_kernel(particles, new_w, mask, rng.random((r, 1)))
        return _result(beta, beta0, exact, gated, particles, new_w)

    def _finish(self, out: tuple, particles: np.ndarray, weights: np.ndarray, rng: np.random.Generator,
                overwrite_particles: bool) -> AssociationResult:
        """The association from ``_associate_kernel``'s (or ``_associate_rows_kernel``'s) values
        ``out``: clusters of three or more tracks enumerated (then the weights), the resampling
        draws (into ``particles`` themselves with ``overwrite_particles``)."""
        gated, ti, sj, lik, lbar, g, beta, beta0, track_label, seg_label, rest, new_w, mask, r = out
        t, p = weights.shape
        exact = np.empty(t, dtype=bool)
        exact.fill(True)  # np.ones without its Python-level wrapper
        if rest.size:  # clusters of three or more tracks: enumerated, then the weights
            solve_clusters(g, track_label, seg_label, rest, 1.0 - self.p_detection, self.max_events, beta, beta0,
                           exact)
            new_w, mask = _reweight_kernel(weights, beta, beta0, ti, sj, lik, lbar, self.ess_fraction * p)
            r = int(np.count_nonzero(mask))
        if r:
            kernel = (_resample_inplace_kernel if overwrite_particles and particles.flags.writeable
                      else _resample_kernel)
            particles = kernel(particles, new_w, mask, rng.random((r, 1)))
        return _result(beta, beta0, exact, gated, particles, new_w)

    def _associate_reference(self, particles: np.ndarray, weights: np.ndarray, centroids_m: np.ndarray,
                             rng: np.random.Generator) -> AssociationResult:
        """:meth:`associate` as five compiled calls and the two dot products as ``np.einsum`` (the
        session-8 code; the reference of ``_associate_kernel``)."""
        t, p = weights.shape
        m = centroids_m.shape[0]
        pos, d2 = _mean_and_sq_dist_kernel(particles, weights)
        sig2 = self.measurement_sigma_m ** 2
        gated, ti, sj, lik, w_pairs = _gate_likelihoods_kernel(
            particles, weights, pos, np.einsum("tp,tp->t", weights, d2), centroids_m, self.gate_m,
            self.gate_spread_factor, sig2, 2.0 * np.pi * sig2)
        lbar = np.einsum("kp,kp->k", w_pairs, lik)
        if t and m:
            b = 1.0 - self.p_detection
            (ti, sj, lik, lbar, g, beta, beta0, track_label, seg_label, rest, new_w, mask,
             r) = _factors_reweight_kernel(gated, ti, sj, lik, lbar, self.p_detection, self.clutter_density_per_m2, b,
                                           self.max_events, weights, self.ess_fraction * p)
            exact = np.ones(t, dtype=bool)
            if rest.size:  # clusters of three or more tracks: enumerated, then the weights
                solve_clusters(g, track_label, seg_label, rest, b, self.max_events, beta, beta0, exact)
                new_w, mask = _reweight_kernel(weights, beta, beta0, ti, sj, lik, lbar, self.ess_fraction * p)
                r = int(np.count_nonzero(mask))
        else:
            beta, beta0, exact = np.zeros((t, m)), np.ones(t), np.ones(t, dtype=bool)
            new_w, mask = _reweight_kernel(weights, beta, beta0, ti, sj, lik, lbar, self.ess_fraction * p)
            r = int(np.count_nonzero(mask))
        if r:
            particles = _resample_kernel(particles, new_w, mask, rng.random((r, 1)))
        return AssociationResult(beta, beta0, exact, gated, particles, new_w)


# --- compiled kernels of SampleJPDA.associate --------------------------------------------------
# Each one does the operations of the numpy version in its order (the same roundings; sums as
# numpy does them: in order where numpy's loop runs in order, pairwise where it sums a
# contiguous row), so that ``associate`` equals the numpy version bit for bit.


@njit(cache=True, error_model="numpy")
def _pairwise_block(a, lo, n):  # pragma: no cover - compiled
    """numpy's pairwise sum of ``a[lo:lo + n]`` for ``n <= 128``: in order below 8, else eight
    interleaved accumulators, combined as a tree, then the rest in order."""
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[lo + i]
        return res
    r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
    r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
    i = 8
    end = n - n % 8
    while i < end:
        r0 += a[lo + i]
        r1 += a[lo + i + 1]
        r2 += a[lo + i + 2]
        r3 += a[lo + i + 3]
        r4 += a[lo + i + 4]
        r5 += a[lo + i + 5]
        r6 += a[lo + i + 6]
        r7 += a[lo + i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


@njit(cache=True, error_model="numpy")
def _pairwise_sum(a, n):  # pragma: no cover - compiled
    """``a[:n].sum()`` in numpy's order (``np.add.reduce`` over a contiguous row: 0 plus the
    pairwise sum, halves cut at multiples of 8 down to blocks of at most 128). The halves are
    walked with an explicit stack: numba's on-disk cache does not hold recursive functions."""
    if n <= 128:
        return 0.0 + _pairwise_block(a, 0, n)
    task_lo = np.empty(256, dtype=np.int64)
    task_n = np.empty(256, dtype=np.int64)
    task_join = np.zeros(256, dtype=np.bool_)
    res = np.empty(256)
    n_task, n_res = 1, 0
    task_lo[0], task_n[0], task_join[0] = 0, n, False
    while n_task:
        n_task -= 1
        lo, m, join = task_lo[n_task], task_n[n_task], task_join[n_task]
        if join:  # both halves done: left + right
            n_res -= 1
            res[n_res - 1] = res[n_res - 1] + res[n_res]
        elif m <= 128:
            res[n_res] = _pairwise_block(a, lo, m)
            n_res += 1
        else:
            m2 = m // 2
            m2 -= m2 % 8
            task_lo[n_task], task_n[n_task], task_join[n_task] = lo, m, True
            task_lo[n_task + 1], task_n[n_task + 1], task_join[n_task + 1] = lo + m2, m - m2, False
            task_lo[n_task + 2], task_n[n_task + 2], task_join[n_task + 2] = lo, m2, False
            n_task += 3
    return 0.0 + res[0]


@njit(inline="always", error_model="numpy")
def _weighted_position(particles, weights, i):  # pragma: no cover - compiled
    """Track ``i``'s weighted mean position (x, y), summed in particle order."""
    ax = 0.0
    ay = 0.0
    for j in range(weights.shape[1]):
        ax += weights[i, j] * particles[i, j, 0]
        ay += weights[i, j] * particles[i, j, 1]
    return ax, ay


@njit(cache=True, error_model="numpy")
def _mean_and_sq_dist_kernel(particles, weights):  # pragma: no cover - compiled
    """(T, 2) weighted mean positions, (T, P) squared distance of each particle to its mean."""
    t, p = weights.shape
    pos = np.empty((t, 2))
    d2 = np.empty((t, p))
    for i in range(t):
        ax, ay = _weighted_position(particles, weights, i)
        pos[i, 0] = ax
        pos[i, 1] = ay
        for j in range(p):
            dx = particles[i, j, 0] - ax
            dy = particles[i, j, 1] - ay
            d2[i, j] = dx * dx + dy * dy
    return pos, d2


@njit(cache=True, error_model="numpy")
def _mean_and_spread_in_order_kernel(particles, weights):  # pragma: no cover - compiled
    """(T, 2) weighted mean positions (as :func:`_mean_and_sq_dist_kernel`) and (T,) the weighted
    squared distances to them summed in particle order (each distance as that kernel's ``d2``)."""
    t, p = weights.shape
    pos = np.empty((t, 2))
    spread2 = np.empty(t)
    for i in range(t):
        ax, ay = _weighted_position(particles, weights, i)
        pos[i, 0] = ax
        pos[i, 1] = ay
        acc = 0.0
        for j in range(p):
            dx = particles[i, j, 0] - ax
            dy = particles[i, j, 1] - ay
            acc += weights[i, j] * (dx * dx + dy * dy)
        spread2[i] = acc
    return pos, spread2


@njit(cache=True, error_model="numpy")
def _gate_kernel(pos, spread, centroids, gate_m, factor):  # pragma: no cover - compiled
    """The gate: segment j within ``gate_m + factor * spread_t`` of track t's mean (numpy
    reference: ``gate_segments``, tests/tracking/numpy_reference.py)."""
    t, m = pos.shape[0], centroids.shape[0]
    out = np.zeros((t, m), dtype=np.bool_)
    for i in range(t):
        radius = gate_m + factor * spread[i]
        r2 = radius * radius
        for j in range(m):
            dx = pos[i, 0] - centroids[j, 0]
            dy = pos[i, 1] - centroids[j, 1]
            out[i, j] = dx * dx + dy * dy <= r2
    return out


@njit(cache=True, error_model="numpy")
def _likelihoods_kernel(particles, centroids, ti, sj, sig2, norm):  # pragma: no cover - compiled
    """(K, P) l_tj(p) of the gated pairs (numpy reference: ``particle_likelihoods``; ``sig2`` = sigma^2, ``norm`` = 2 pi sigma^2)."""
    return _likelihoods_rows_kernel(particles, centroids, ti, sj, _row(particles.shape[0], sig2),
                                    _row(particles.shape[0], norm))


@njit(cache=True, error_model="numpy")
def _row(n, value):  # pragma: no cover - compiled
    """(n,) filled with ``value``: a scalar sigma as every track's."""
    out = np.empty(n)
    out[:] = value
    return out


@intrinsic
def _f64_from_bits(typingctx, bits):  # pragma: no cover - compiled
    """The float64 whose IEEE-754 bits are the int64 ``bits`` (a bit cast: no conversion)."""
    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.DoubleType())
    return types.float64(types.int64), codegen


_LOG2E = 1.4426950408889634  # 1 / ln 2
_LN2_HI = 6.93147180369123816490e-01  # ln 2 split in two: kf * _LN2_HI is exact for |kf| < 2^21
_LN2_LO = 1.90821492927058770002e-10
_ROUND = 6755399441055744.0  # 1.5 * 2^52: (v + _ROUND) - _ROUND rounds v to an integer (|v| < 2^51)


@njit(inline="always", error_model="numpy")
def exp_nonpositive(x):  # pragma: no cover - compiled
    """``exp(x)`` for ``x <= 0`` within ~1.5 ulp of libm's (0 below -708, where libm's is under
    3.3e-308), in straight-line arithmetic that LLVM vectorises: x = k ln 2 + r, |r| <= ln 2 / 2,
    exp(r) by its Taylor series to degree 12 (truncation < 2e-16 relative), times 2^k built from its
    exponent bits. Why: the particle likelihoods' ``math.exp`` is a libm call per particle (~23 us
    of the ~80 us association call a scan, session 18's profile); this runs 8 to a vector. A NaN
    gives 0 (libm's: NaN); the likelihoods' exponents are finite wherever the particles are."""
    kf = (x * _LOG2E + _ROUND) - _ROUND
    r = (x - kf * _LN2_HI) - kf * _LN2_LO
    e = 1.0 / 479001600.0
    e = e * r + 1.0 / 39916800.0
    e = e * r + 1.0 / 3628800.0
    e = e * r + 1.0 / 362880.0
    e = e * r + 1.0 / 40320.0
    e = e * r + 1.0 / 5040.0
    e = e * r + 1.0 / 720.0
    e = e * r + 1.0 / 120.0
    e = e * r + 1.0 / 24.0
    e = e * r + 1.0 / 6.0
    e = e * r + 0.5
    e = e * r + 1.0
    e = e * r + 1.0
    k = max(kf, -1022.0)  # below -708 the bits would wrap: the result is 0 there
    v = e * _f64_from_bits((np.int64(k) + 1023) << 52)
    return v if x >= -708.0 else 0.0


@njit(cache=True, error_model="numpy")
def _likelihoods_rows_kernel(particles, centroids, ti, sj, sig2, norm):  # pragma: no cover - compiled
    """:func:`_likelihoods_kernel` with track t's own ``sig2[t]`` and ``norm[t]`` (the same operations
    in the same order: equal rows give the scalar's values bit for bit; session 12). The
    exponential is :func:`exp_nonpositive` (libm's ``math.exp`` until session 19)."""
    k, p = ti.shape[0], particles.shape[1]
    out = np.empty((k, p))
    for q in range(k):
        t, j = ti[q], sj[q]
        cx, cy = centroids[j, 0], centroids[j, 1]
        s2, nm = sig2[t], norm[t]
        row = out[q]
        for i in range(p):  # the exponents first, then the exponentials over the contiguous row: strided
            dx = particles[t, i, 0] - cx  # reads in the vectorised loop cost more than its exp saves
            dy = particles[t, i, 1] - cy
            d2 = (dx * dx + dy * dy) * -0.5
            row[i] = d2 / s2
        for i in range(p):
            row[i] = exp_nonpositive(row[i]) / nm
    return out


@njit(cache=True, error_model="numpy")
def _reweight_kernel(weights, beta, beta0, ti, sj, lik, lbar, ess_min):  # pragma: no cover - compiled
    """Weights ``w (beta0 + sum_j beta_j l_j / L_j)``, normalised per track, and the (T,) bool
    mask of the tracks whose effective sample size is below ``ess_min``."""
    t, p = weights.shape
    factor = np.empty((t, p))
    for i in range(t):
        factor[i, :] = beta0[i]
    for q in range(ti.shape[0]):  # in pair order, as np.add.at
        i = ti[q]
        b = beta[i, sj[q]]
        for j in range(p):
            factor[i, j] += b * lik[q, j] / lbar[q]
    new_w = np.empty((t, p))
    sq = np.empty(p)
    mask = np.zeros(t, dtype=np.bool_)
    for i in range(t):
        for j in range(p):
            new_w[i, j] = weights[i, j] * factor[i, j]
        s = _pairwise_sum(new_w[i], p)
        for j in range(p):
            new_w[i, j] /= s
            sq[j] = new_w[i, j] * new_w[i, j]
        ess = 1.0 / max(_pairwise_sum(sq, p), 1e-300)
        mask[i] = ess < ess_min
    return new_w, mask


@njit(cache=True, error_model="numpy")
def _resample_kernel(particles, weights, mask, u0):  # pragma: no cover - compiled
    """:func:`_resample_into` a copy of ``particles`` (returned)."""
    out = particles.copy()
    _resample_into(particles, weights, mask, u0, out)
    return out


@njit(cache=True, error_model="numpy")
def _resample_inplace_kernel(particles, weights, mask, u0):  # pragma: no cover - compiled
    """:func:`_resample_into` ``particles`` themselves (each resampled row read from its own copy:
    the same rows as ``_resample_kernel``'s, without copying the unresampled ones; session 11)."""
    _resample_into(particles, weights, mask, u0, particles)
    return particles


@njit(cache=True, error_model="numpy")
def _resample_into(particles, weights, mask, u0, out):  # pragma: no cover - compiled
    """Systematic resampling (numpy reference: ``systematic_resample``), copy for the tracks in ``mask`` (``u0`` (R, 1) their
    uniform draws): the rows' cumulative weights offset by the row number, searched as one
    sorted array (side "right"), as the numpy version does; their ``weights`` rows are then
    set to 1 / P (in place). When the offset cumulative weights ascend (always but for a
    rounding above 1 or NaN), each search walks on from the previous particle's answer (the
    draws ascend within a row): the same answers as the binary search, in O(P) a row. Session 21
    (helper SPEED8), measured, not kept: the rows' answers first, then the copies unrolled for 7
    columns: 20.3 -> 23.4 us a call (300 calls of the bench's crowded log, ~5 of ~27 rows each; the
    search alone takes ~21 us: the cumulative sums and the walk, not the copies)."""
    t, p = weights.shape
    rows = np.flatnonzero(mask)
    r = rows.shape[0]
    cum = np.empty(r * p)
    for k in range(r):
        acc = 0.0
        off = float(k)
        for j in range(p):
            acc += weights[rows[k], j]
            cum[k * p + j] = (1.0 if j == p - 1 else acc) + off
    n = r * p
    ascending = True  # then the search's answer is the number of entries <= v, found by any method
    for i in range(1, n):
        if not cum[i] >= cum[i - 1]:  # a rounding above 1 before a row's last entry, or NaN
            ascending = False
            break
    d = particles.shape[2]
    src = np.empty((p, d))
    for k in range(r):
        off = float(k)
        prev_v, prev_lo = 0.0, -1
        row = rows[k]
        for j in range(p):  # the row as it was (``out`` may be ``particles``)
            for c in range(d):
                src[j, c] = particles[row, j, c]
        for j in range(p):
            v = (u0[k, 0] + float(j)) / p + off
            if ascending and prev_lo >= 0 and v >= prev_v:  # walk on from the previous answer
                lo = prev_lo
                while lo < n and cum[lo] <= v:
                    lo += 1
            else:
                lo, hi = 0, n
                while lo < hi:
                    mid = (lo + hi) >> 1
                    if cum[mid] <= v:
                        lo = mid + 1
                    else:
                        hi = mid
            prev_v, prev_lo = v, lo
            idx = min(max(lo - k * p, 0), p - 1)
            for c in range(d):  # element by element: no slice views per particle (session 13)
                out[row, j, c] = src[idx, c]
    for k in range(r):  # the resampled tracks' weights become uniform
        weights[rows[k], :] = 1.0 / p


@njit(cache=True, error_model="numpy")
def _closed_form_kernel(g, gated, b, max_events):  # pragma: no cover - compiled
    """Clusters (the numpy reference ``gate_clusters``' labels: tracks joined through shared segments, labelled
    by the rank of their smallest track index among all labels, ungated segment j by t + j)
    and the closed-form marginals of one-track clusters and of two-track ones (when ``b > 0``
    and their events are at most ``max_events``): (beta (T, M), beta0 (T,), track_label (T,),
    seg_label (M,), the labels of the clusters left to enumerate, ascending)."""
    t, m = g.shape
    parent = np.arange(t)
    first = np.full(m, -1)
    for i in range(t):  # union-find: tracks sharing a segment
        for j in range(m):
            if gated[i, j]:
                if first[j] < 0:
                    first[j] = i
                else:
                    a, c = i, first[j]
                    while parent[a] != a:
                        a = parent[a]
                    while parent[c] != c:
                        c = parent[c]
                    if a != c:
                        lo, hi = min(a, c), max(a, c)
                        parent[hi] = lo
    raw = np.empty(t + m, dtype=np.int64)
    for i in range(t):  # the root is the component's smallest track index
        a = i
        while parent[a] != a:
            a = parent[a]
        raw[i] = a
    for j in range(m):
        raw[t + j] = raw[first[j]] if first[j] >= 0 else t + j
    present = np.zeros(t + m, dtype=np.bool_)
    for k in range(t + m):
        present[raw[k]] = True
    rank = np.cumsum(present) - 1
    n = 0
    for k in range(t + m):
        raw[k] = rank[raw[k]]
        n = max(n, raw[k] + 1)
    track_label, seg_label = raw[:t], raw[t:]
    size = np.zeros(n, dtype=np.int64)
    other = np.full(n, -1)  # a two-track cluster: its first track
    for i in range(t):
        c = track_label[i]
        if size[c] == 0:
            other[c] = i
        size[c] += 1
    beta = np.zeros((t, m))
    beta0 = np.ones(t)
    done = size <= 1
    for i in range(t):
        if size[track_label[i]] == 1:
            denom = _pairwise_sum(g[i], m) + b
            for j in range(m):
                beta[i, j] = g[i, j] / denom
            beta0[i] = b / denom
    if b > 0:
        prod = np.empty(m)
        for i1 in range(t):
            c = track_label[i1]
            if size[c] != 2 or other[c] != i1:
                continue
            i2 = i1 + 1
            while track_label[i2] != c:
                i2 += 1
            d1 = 0
            d2 = 0
            both = 0
            for j in range(m):
                d1 += gated[i1, j]
                d2 += gated[i2, j]
                both += gated[i1, j] and gated[i2, j]
            if (1 + d1) * (1 + d2) - both > max_events:
                continue
            s1 = _pairwise_sum(g[i1], m)
            s2 = _pairwise_sum(g[i2], m)
            for j in range(m):
                prod[j] = g[i1, j] * g[i2, j]
            w = b * b + b * (s1 + s2) + s1 * s2 - _pairwise_sum(prod, m)
            for j in range(m):
                beta[i1, j] = g[i1, j] * (b + s2 - g[i2, j]) / w
                beta[i2, j] = g[i2, j] * (b + s1 - g[i1, j]) / w
            beta0[i1] = b * (b + s2) / w
            beta0[i2] = b * (b + s1) / w
            done[c] = True
    return beta, beta0, track_label.copy(), seg_label.copy(), np.flatnonzero(~done)


@njit(cache=True, error_model="numpy")
def _surely_too_many_kernel(gated, max_events):  # pragma: no cover - compiled
    """:func:`_surely_too_many_events` (the same orders, the same bound; products of small
    integers compared with ``max_events``, exact in any order)."""
    n, m = gated.shape
    deg = np.zeros(n, dtype=np.int64)
    for i in range(n):
        for j in range(m):
            deg[i] += gated[i, j]
    ub = 1.0
    for i in range(n):
        ub *= deg[i] + 1.0
    if ub <= max_events:
        return False
    share = np.zeros((n, n), dtype=np.bool_)
    for i in range(n):
        for k in range(n):
            for j in range(m):
                if gated[i, j] and gated[k, j]:
                    share[i, k] = True
                    break
    order = np.empty(n, dtype=np.int64)
    for kind in range(3):  # stable argsorts of -deg and of deg, then the identity
        sign = -1 if kind == 0 else 1
        for i in range(n):
            order[i] = i
        if kind < 2:
            for i in range(1, n):  # insertion sort (stable)
                v = order[i]
                k = i - 1
                while k >= 0 and sign * deg[order[k]] > sign * deg[v]:
                    order[k + 1] = order[k]
                    k -= 1
                order[k + 1] = v
        lb = 1.0
        for i in range(n):
            c = 0
            for k in range(i):
                c += share[order[i], order[k]]
            lb *= 1.0 + max(0, deg[order[i]] - c)
        if lb > max_events:
            return True
    return False


@njit(cache=True, error_model="numpy")
def _enumerate_kernel(g, logg, logb, ti, sj, max_events):  # pragma: no cover - compiled
    """:func:`_enumerate_cluster`'s joint events of the cluster (tracks ``ti``, segments ``sj``
    of the (T, M) factors ``g``, ``logg`` = log(g) where g > 0), the same events in the same
    order: (status, log weights minus their maximum (E,), parents, options (E - 1,), sizes
    (n,)); status 0 enumerated, 1 too many events (cheap JPDA), 2 more than 63 segments."""
    n, m = ti.shape[0], sj.shape[0]
    empty_f, empty_i = np.zeros(0), np.zeros(0, dtype=np.int64)
    if m > 63:
        return 2, empty_f, empty_i, empty_i, empty_i
    gated = np.empty((n, m), dtype=np.bool_)
    lg = np.empty((n, m))
    for i in range(n):
        for j in range(m):
            gated[i, j] = g[ti[i], sj[j]] > 0
            lg[i, j] = logg[ti[i], sj[j]]
    if _surely_too_many_kernel(gated, max_events):
        return 1, empty_f, empty_i, empty_i, empty_i
    ub = 1.0  # at most prod (1 + deg) events: the buffers
    for i in range(n):
        d = 0
        for j in range(m):
            d += gated[i, j]
        ub *= d + 1.0
    cap = int(min(ub, float(max_events))) + 1
    used = np.zeros(cap, dtype=np.uint64)
    logw = np.zeros(cap)
    parents = np.empty(cap, dtype=np.int64)
    options = np.empty(cap, dtype=np.int64)
    sizes = np.empty(n, dtype=np.int64)
    e = 1
    one = np.uint64(1)
    for t in range(n):
        cnt = 0
        for j in range(m):
            if gated[t, j]:
                bit = one << np.uint64(j)
                for k in range(e):
                    if used[k] & bit == 0:
                        cnt += 1
        if e + cnt > max_events:
            return 1, empty_f, empty_i, empty_i, empty_i
        sizes[t] = e
        q = e  # the new events, option-major, from the old ones (before they take "no segment")
        for j in range(m):
            if gated[t, j]:
                bit = one << np.uint64(j)
                for k in range(e):
                    if used[k] & bit == 0:
                        used[q] = used[k] | bit
                        logw[q] = logw[k] + lg[t, j]
                        parents[q - 1] = k
                        options[q - 1] = j
                        q += 1
        for k in range(e):
            logw[k] = logw[k] + logb
        e = q
    top = logw[0]  # np.max: NaN propagates
    for k in range(1, e):
        if np.isnan(logw[k]):
            top = logw[k]
            break
        if logw[k] > top:
            top = logw[k]
    shifted = np.empty(e)
    for k in range(e):
        shifted[k] = logw[k] - top
    return 0, shifted, parents[:e - 1].copy(), options[:e - 1].copy(), sizes


@njit(cache=True, error_model="numpy")
def _enumerate_clusters_kernel(g, logg, logb, track_label, seg_label, rest, max_events):  # pragma: no cover
    """``_enumerate_kernel`` of every cluster labelled in ``rest`` (its tracks and segments in
    label order, as ``np.nonzero``), the results side by side: (status (C,), shifted log weights,
    their ends (C + 1,), parents, options (ends: the weights' less one per cluster), sizes
    (ends: the tracks'), tracks, segments, the tracks' and segments' ends (C + 1,)); a cluster of
    status 1 or 2 has no events here (the caller solves it)."""
    n_c = rest.shape[0]
    t, m = track_label.shape[0], seg_label.shape[0]
    status = np.zeros(n_c, dtype=np.int64)
    t_end = np.zeros(n_c + 1, dtype=np.int64)
    s_end = np.zeros(n_c + 1, dtype=np.int64)
    ti_all = np.empty(t, dtype=np.int64)
    sj_all = np.empty(m, dtype=np.int64)
    for q in range(n_c):
        c = rest[q]
        k = t_end[q]
        for i in range(t):
            if track_label[i] == c:
                ti_all[k] = i
                k += 1
        t_end[q + 1] = k
        k = s_end[q]
        for j in range(m):
            if seg_label[j] == c:
                sj_all[k] = j
                k += 1
        s_end[q + 1] = k
    results = []
    n_w = n_p = 0
    for q in range(n_c):
        res = _enumerate_kernel(g, logg, logb, ti_all[t_end[q]:t_end[q + 1]], sj_all[s_end[q]:s_end[q + 1]],
                                max_events)
        status[q] = res[0]
        n_w += res[1].shape[0]
        n_p += res[2].shape[0]
        results.append(res)
    w_end = np.zeros(n_c + 1, dtype=np.int64)
    shifted = np.empty(n_w)
    parents = np.empty(n_p, dtype=np.int64)
    options = np.empty(n_p, dtype=np.int64)
    sizes = np.empty(t_end[n_c], dtype=np.int64)
    po = 0
    for q in range(n_c):
        _, sh, par, opt, sz = results[q]
        a = w_end[q]
        for k in range(sh.shape[0]):
            shifted[a + k] = sh[k]
        w_end[q + 1] = a + sh.shape[0]
        for k in range(par.shape[0]):
            parents[po + k] = par[k]
            options[po + k] = opt[k]
        po += par.shape[0]
        for k in range(sz.shape[0]):
            sizes[t_end[q] + k] = sz[k]
    return status, shifted, w_end, parents, options, sizes, ti_all[:t_end[n_c]], sj_all[:s_end[n_c]], t_end, s_end


@njit(cache=True, error_model="numpy")
def _marginals_clusters_kernel(w, w_end, parents, options, sizes, ti, sj, t_end, s_end, status, beta,
                               beta0):  # pragma: no cover - compiled
    """``_marginals_kernel`` of each cluster of ``_enumerate_clusters_kernel``'s of status 0
    (``w`` the exponentials of its shifted log weights, side by side as they are)."""
    po = 0
    for q in range(status.shape[0]):
        a, e = w_end[q], w_end[q + 1]
        if status[q] == 0:
            _marginals_kernel(w[a:e], parents[po:po + e - a - 1], options[po:po + e - a - 1],
                              sizes[t_end[q]:t_end[q + 1]], ti[t_end[q]:t_end[q + 1]], sj[s_end[q]:s_end[q + 1]],
                              beta, beta0)
            po += e - a - 1


@njit(cache=True, error_model="numpy")
def _marginals_kernel(w, parents, options, sizes, ti, sj, beta, beta0):  # pragma: no cover - compiled
    """The marginals of :func:`_enumerate_kernel`'s events (``w`` their unnormalised weights,
    normalised here in place) into ``beta``, ``beta0`` rows ``ti`` and columns ``sj``: per track
    the events' weights summed in event order (as ``np.bincount``), each event's option at
    track t read by following its parents back from the last track."""
    n, m, e = ti.shape[0], sj.shape[0], w.shape[0]
    s = _pairwise_sum(w, e)
    for k in range(e):
        w[k] /= s
    acc = np.zeros((n, m + 1))
    for k in range(e):
        a = k
        for t in range(n - 1, -1, -1):
            d = a - sizes[t]
            col = 0
            if d >= 0:  # the event was made at step t: event a's option and parent sit at a - 1
                col = options[a - 1] + 1
                a = parents[a - 1]
            acc[t, col] += w[k]
    for t in range(n):
        beta0[ti[t]] = acc[t, 0]
        for j in range(m):
            beta[ti[t], sj[j]] = acc[t, j + 1]


@njit(cache=True, error_model="numpy")
def _gate_likelihoods_kernel(particles, weights, pos, spread2, centroids, gate_m, factor, sig2,
                             norm):  # pragma: no cover - compiled
    """The gate (spread_t = sqrt(``spread2``), :func:`_gate_kernel`), its pairs in ``np.nonzero``
    order, their (K, P) likelihoods (:func:`_likelihoods_kernel`) and the (K, P) weight rows of
    their tracks (``weights[ti]``, for the numpy dot product): (gated, ti, sj, lik, w_pairs)."""
    t, p = weights.shape
    gated, ti, sj, lik = _gate_likelihoods_rows_kernel(particles, pos, spread2, centroids, gate_m, factor,
                                                       _row(t, sig2), _row(t, norm))
    k = ti.shape[0]
    w_pairs = np.empty((k, p))
    for q in range(k):
        w_pairs[q, :] = weights[ti[q], :]
    return gated, ti, sj, lik, w_pairs


@njit(cache=True, error_model="numpy")
def _gate_likelihoods_rows_kernel(particles, pos, spread2, centroids, gate_m, factor, sig2,
                                  norm):  # pragma: no cover - compiled
    """The gate (spread_t = sqrt(``spread2``), :func:`_gate_kernel`), its pairs in ``np.nonzero``
    order and their (K, P) likelihoods with track t's own ``sig2[t]``, ``norm[t]``
    (:func:`_likelihoods_rows_kernel`): (gated, ti, sj, lik)."""
    t = pos.shape[0]
    spread = np.empty(t)
    for i in range(t):
        spread[i] = math.sqrt(spread2[i])
    gated = _gate_kernel(pos, spread, centroids, gate_m, factor)
    k = 0
    for i in range(t):
        for j in range(centroids.shape[0]):
            k += gated[i, j]
    ti = np.empty(k, dtype=np.int64)
    sj = np.empty(k, dtype=np.int64)
    q = 0
    for i in range(t):
        for j in range(centroids.shape[0]):
            if gated[i, j]:
                ti[q] = i
                sj[q] = j
                q += 1
    return gated, ti, sj, _likelihoods_rows_kernel(particles, centroids, ti, sj, sig2, norm)


@njit(cache=True, error_model="numpy")
def _factors_closed_form_kernel(gated, ti, sj, lik, lbar, p_detection, clutter, b,
                                max_events):  # pragma: no cover - compiled
    """:func:`drop_underflow` (``gated`` changed in place), the event factors
    ``G = P_D L / lambda`` on the kept pairs (0 elsewhere) and :func:`_closed_form_kernel`:
    (ti, sj, lik, lbar of the kept pairs, g, beta, beta0, track_label, seg_label, rest)."""
    t, m = gated.shape
    n_ok = 0
    for q in range(ti.shape[0]):
        n_ok += lbar[q] > 1e-300
    if n_ok < ti.shape[0]:
        keep = np.empty(n_ok, dtype=np.int64)
        c = 0
        for q in range(ti.shape[0]):
            if lbar[q] > 1e-300:
                keep[c] = q
                c += 1
            else:
                gated[ti[q], sj[q]] = False
        ti, sj, lbar = ti[keep], sj[keep], lbar[keep]
        lik = lik[keep]
    g = np.zeros((t, m))
    for q in range(ti.shape[0]):
        g[ti[q], sj[q]] = p_detection * lbar[q] / clutter
    beta, beta0, track_label, seg_label, rest = _closed_form_kernel(g, gated, b, max_events)
    return ti, sj, lik, lbar, g, beta, beta0, track_label, seg_label, rest


@njit(cache=True, error_model="numpy")
def _factors_reweight_kernel(gated, ti, sj, lik, lbar, p_detection, clutter, b, max_events, weights,
                             ess_min):  # pragma: no cover - compiled
    """``_factors_closed_form_kernel`` and, when it leaves no cluster to enumerate (most scans),
    ``_reweight_kernel`` with the number of tracks to resample, in one call (session 9): (its ten
    values, new weights, resample mask, count); with clusters left the last three are empty / 0."""
    ti, sj, lik, lbar, g, beta, beta0, track_label, seg_label, rest = _factors_closed_form_kernel(
        gated, ti, sj, lik, lbar, p_detection, clutter, b, max_events)
    if rest.shape[0]:
        return (ti, sj, lik, lbar, g, beta, beta0, track_label, seg_label, rest, np.empty((0, 0)),
                np.zeros(0, dtype=np.bool_), 0)
    new_w, mask = _reweight_kernel(weights, beta, beta0, ti, sj, lik, lbar, ess_min)
    r = 0
    for i in range(mask.shape[0]):
        r += mask[i]
    return ti, sj, lik, lbar, g, beta, beta0, track_label, seg_label, rest, new_w, mask, r


@njit(cache=True, error_model="numpy")
def _einsum_rows(x, y, out):  # pragma: no cover - compiled
    """``out[r] = np.einsum("kp,kp->k", x, y)[r]`` in numpy's order (its loop for two contiguous
    operands and a stride-0 output, ``sum_of_products_contig_contig_outstride0_two``, at the
    x86-64 baseline numpy is built for: two lanes; blocks of eight taken as four pairs, the last
    pair first, each product rounded then added to its lane (no fused multiply-add); the rest
    pair by pair, a missing second element as 0; the lanes added, then added to 0).
    :data:`EINSUM_DOT_EXACT` checks it against numpy at import."""
    n = x.shape[1]
    for r in range(x.shape[0]):
        l0 = 0.0
        l1 = 0.0
        i = 0
        c = n
        while c >= 8:
            l0 = x[r, i + 6] * y[r, i + 6] + l0
            l1 = x[r, i + 7] * y[r, i + 7] + l1
            l0 = x[r, i + 4] * y[r, i + 4] + l0
            l1 = x[r, i + 5] * y[r, i + 5] + l1
            l0 = x[r, i + 2] * y[r, i + 2] + l0
            l1 = x[r, i + 3] * y[r, i + 3] + l1
            l0 = x[r, i] * y[r, i] + l0
            l1 = x[r, i + 1] * y[r, i + 1] + l1
            i += 8
            c -= 8
        while c > 0:
            l0 = x[r, i] * y[r, i] + l0
            l1 = (x[r, i + 1] * y[r, i + 1] if c > 1 else 0.0) + l1
            i += 2
            c -= 2
        out[r] = 0.0 + (l0 + l1)


def _einsum_rows_exact() -> bool:
    """Whether ``_einsum_rows`` gives ``np.einsum``'s values on this build and CPU (rows of 1 to
    203 entries, magnitudes over ten decades, both signs): else :meth:`SampleJPDA.associate`
    keeps the numpy calls."""
    rng = np.random.default_rng(12345)
    for n in (1, 2, 3, 7, 8, 9, 15, 16, 17, 63, 64, 65, 199, 200, 201, 203):
        x = (rng.random((5, n)) - 0.3) * 10.0 ** rng.integers(-5, 6, size=(5, n))
        y = rng.random((5, n)) ** 3
        out = np.empty(5)
        _einsum_rows(x, y, out)
        if out.tobytes() != np.einsum("kp,kp->k", x, y).tobytes():
            return False
    return True


EINSUM_DOT_EXACT = _einsum_rows_exact()
"""``_einsum_rows`` equals ``np.einsum`` here (checked at import; the fused association needs it)."""


@njit(cache=True, error_model="numpy")
def _associate_kernel(particles, weights, centroids, gate_m, factor, sig2, norm, p_detection, clutter, b,
                      max_events, ess_min):  # pragma: no cover - compiled
    """:meth:`SampleJPDA._associate_reference` up to the resampling draws in one call (session 9):
    means and spreads, gate and likelihoods, the two dot products (``_einsum_rows``), factors,
    closed forms and, when no cluster is left to enumerate, the weights (``_factors_reweight_kernel``):
    (gated, ti, sj, lik, lbar, g, beta, beta0, track_label, seg_label, rest, new_w, mask, r).
    :func:`_associate_rows_kernel` with every track at ``sig2``, ``norm``."""
    t = weights.shape[0]
    return _associate_rows_kernel(particles, weights, centroids, gate_m, factor, _row(t, sig2), _row(t, norm),
                                  p_detection, clutter, b, max_events, ess_min, False)


@njit(cache=True, error_model="numpy")
def _associate_rows_kernel(particles, weights, centroids, gate_m, factor, sig2, norm, p_detection, clutter, b,
                           max_events, ess_min, sums_in_order):  # pragma: no cover - compiled
    """:func:`_associate_kernel` with track t's own sigma^2 ``sig2[t]`` and 2 pi sigma^2 ``norm[t]``
    (session 12: the per-track sigma of tracking/centroid_noise.py in the one call). The spreads
    and the mean likelihoods are summed as ``np.einsum`` does (``_einsum_rows``) or, with
    ``sums_in_order``, in particle order (the order :class:`~trackstamp.tracking.centroid_noise.
    TrackSigmaJPDA` has summed them in since it came: its outputs unchanged)."""
    t, p = weights.shape
    m = centroids.shape[0]
    if sums_in_order:  # the squared distances summed as they come: no (T, P) array (session 13)
        pos, spread2 = _mean_and_spread_in_order_kernel(particles, weights)
    else:
        pos, d2 = _mean_and_sq_dist_kernel(particles, weights)
        spread2 = np.empty(t)
        _einsum_rows(weights, d2, spread2)
    gated, ti, sj, lik = _gate_likelihoods_rows_kernel(particles, pos, spread2, centroids, gate_m, factor, sig2,
                                                       norm)
    k = ti.shape[0]
    lbar = np.empty(k)
    if sums_in_order:
        _lbar_in_order(weights, ti, lik, lbar)
    else:
        w_pairs = np.empty((k, p))
        for q in range(k):
            w_pairs[q, :] = weights[ti[q], :]
        _einsum_rows(w_pairs, lik, lbar)
    if t and m:
        (ti, sj, lik, lbar, g, beta, beta0, track_label, seg_label, rest, new_w, mask,
         r) = _factors_reweight_kernel(gated, ti, sj, lik, lbar, p_detection, clutter, b, max_events, weights, ess_min)
        return gated, ti, sj, lik, lbar, g, beta, beta0, track_label, seg_label, rest, new_w, mask, r
    beta = np.zeros((t, m))
    beta0 = np.ones(t)
    new_w, mask = _reweight_kernel(weights, beta, beta0, ti, sj, lik, lbar, ess_min)
    r = 0
    for i in range(t):
        r += mask[i]
    empty = np.zeros(0, dtype=np.int64)
    return gated, ti, sj, lik, lbar, np.zeros((t, m)), beta, beta0, empty, empty, empty, new_w, mask, r


@njit(cache=True, error_model="numpy")
def _lbar_in_order(weights, ti, lik, lbar):  # pragma: no cover - compiled
    """``lbar[q]`` = sum over particles r of ``weights[ti[q], r] * lik[q, r]``, added in particle
    order, four pairs at a time (session 22): each pair's sum is still one chain of additions in
    particle order (:func:`_lbar_in_order_reference`'s values bit for bit,
    ``tests/tracking/test_speed9_exact.py``), but four chains interleave, so the CPU overlaps their
    ~4-cycle additions. 100 recorded calls of the bench's crowded log (~30 pairs of 200 particles),
    warm, two runs: 3.06 -> 2.41 and 2.63 -> 2.07 us a call. Measured, not kept: the same for the
    means and spreads (``_mean_and_spread_in_order_kernel``, 7.4 -> 7.2 us) and the tracker's weighted
    means (``motion_model._weighted_mean_kernel``, 7.7 -> 7.7-8.2 us): those passes are bound by
    reading the (T, P, 7) particles, not by their additions."""
    k, p = ti.shape[0], weights.shape[1]
    q = 0
    while q + 4 <= k:
        i0, i1, i2, i3 = ti[q], ti[q + 1], ti[q + 2], ti[q + 3]
        a0 = a1 = a2 = a3 = 0.0
        for r in range(p):
            a0 += weights[i0, r] * lik[q, r]
            a1 += weights[i1, r] * lik[q + 1, r]
            a2 += weights[i2, r] * lik[q + 2, r]
            a3 += weights[i3, r] * lik[q + 3, r]
        lbar[q], lbar[q + 1], lbar[q + 2], lbar[q + 3] = a0, a1, a2, a3
        q += 4
    for q2 in range(q, k):
        i = ti[q2]
        acc = 0.0
        for r in range(p):
            acc += weights[i, r] * lik[q2, r]
        lbar[q2] = acc


@njit(cache=True, error_model="numpy")
def _lbar_in_order_reference(weights, ti, lik, lbar):  # pragma: no cover - compiled
    """:func:`_lbar_in_order` one pair after the other (until session 22)."""
    for q in range(ti.shape[0]):
        i = ti[q]
        acc = 0.0
        for r in range(weights.shape[1]):
            acc += weights[i, r] * lik[q, r]
        lbar[q] = acc


@njit(cache=True, error_model="numpy")
def _exp_rows(x, out):  # pragma: no cover - compiled
    """``out[i] = exp(x[i])`` (libm's, as every compiled kernel takes it)."""
    for i in range(x.shape[0]):
        out[i] = math.exp(x[i])


@njit(cache=True, error_model="numpy")
def _log_rows(x, out):  # pragma: no cover - compiled
    """``out[i] = log(x[i])`` (libm's, as every compiled kernel takes it)."""
    for i in range(x.shape[0]):
        out[i] = math.log(x[i])


def exp_libm(x: np.ndarray) -> np.ndarray:
    """``np.exp(x)`` (float64, any shape) as the compiled kernels take it, element by element with
    libm's ``exp``: the one exponential of the cluster enumeration on every CPU (session 16).
    Why not ``np.exp``: on AVX-512 CPUs its SIMD loops differ from libm's in the last bit (433 of
    10,004 test values), so the enumeration solved inside the one compiled association call
    (``_solve_clusters_kernel``) could not be the reference's there and never ran."""
    a = np.ascontiguousarray(x, dtype=np.float64)
    out = np.empty_like(a)
    _exp_rows(a.reshape(-1), out.reshape(-1))
    return out


def log_libm(x: np.ndarray) -> np.ndarray:
    """``np.log(x)`` (float64, any shape) as the compiled kernels take it (libm's ``log``, element by
    element): the cluster enumeration's logarithms on every CPU (:func:`exp_libm`'s reason)."""
    a = np.ascontiguousarray(x, dtype=np.float64)
    out = np.empty_like(a)
    _log_rows(a.reshape(-1), out.reshape(-1))
    return out


def _log_b(b: float) -> float:
    """log(b) of the missed-detection factor b = 1 - P_D by :func:`log_libm` (-inf for b = 0)."""
    return float(log_libm(np.array([b]))[0]) if b > 0 else -np.inf


def _exp_log_exact() -> bool:
    """Whether numpy's ``np.exp`` / ``np.log`` give the compiled (libm) values here (False on AVX-512
    CPUs: numpy's SIMD loops differ in the last bit). Checked at import on 20,000 values each;
    until session 16 the enumeration took numpy's, and the clusters were solved inside the one
    compiled call only where this held."""
    rng = np.random.default_rng(4321)
    x = np.concatenate([rng.uniform(-745.0, 0.0, 5000), -rng.exponential(3.0, 5000), [0.0, -0.0, -np.inf, np.nan]])
    y = np.concatenate([10.0 ** rng.uniform(-300.0, 300.0, 5000), rng.uniform(0.0, 10.0, 5000), [1.0, 0.1]])
    ex, lg = np.empty_like(x), np.empty_like(y)
    _exp_log_rows(x, y, ex, lg)
    return ex.tobytes() == np.exp(x).tobytes() and lg.tobytes() == np.log(y).tobytes()


@njit(cache=True, error_model="numpy")
def _exp_log_rows(x, y, ex, lg):  # pragma: no cover - compiled
    """``ex = exp(x)``, ``lg = log(y)`` element by element (for :func:`_exp_log_exact`)."""
    for i in range(x.shape[0]):
        ex[i] = math.exp(x[i])
    for i in range(y.shape[0]):
        lg[i] = math.log(y[i])


@njit(cache=True, error_model="numpy")
def _solve_clusters_kernel(g, track_label, seg_label, rest, b, max_events, beta, beta0):  # pragma: no cover
    """:func:`solve_clusters` for clusters that enumerate (status 0 of ``_enumerate_kernel``), its
    logarithms and exponentials compiled (libm's, as its references take them: :func:`log_libm`): the
    marginals written into ``beta``, ``beta0``; False as soon as a cluster would need cheap JPDA
    or holds more than 63 segments (the caller then runs :func:`solve_clusters` for all of them:
    the same writes, so the clusters solved here are overwritten with the same values)."""
    t, m = g.shape
    logb = math.log(b) if b > 0 else -np.inf
    logg = np.zeros((t, m))  # log g where g > 0 (np.log(np.where(g > 0, g, 1.0))); only the clusters' rows
    n_rest = rest.shape[0]
    for i in range(t):
        c = track_label[i]
        inrest = False
        for q in range(n_rest):
            if rest[q] == c:
                inrest = True
                break
        if inrest:
            for j in range(m):
                if g[i, j] > 0:
                    logg[i, j] = math.log(g[i, j])
    for q in range(n_rest):
        c = rest[q]
        nt = 0
        for i in range(t):
            nt += track_label[i] == c
        ns = 0
        for j in range(m):
            ns += seg_label[j] == c
        ti = np.empty(nt, dtype=np.int64)
        sj = np.empty(ns, dtype=np.int64)
        k = 0
        for i in range(t):
            if track_label[i] == c:
                ti[k] = i
                k += 1
        k = 0
        for j in range(m):
            if seg_label[j] == c:
                sj[k] = j
                k += 1
        status, shifted, parents, options, sizes = _enumerate_kernel(g, logg, logb, ti, sj, max_events)
        if status != 0:
            return False
        w = np.empty(shifted.shape[0])
        for k in range(shifted.shape[0]):
            w[k] = math.exp(shifted[k])
        _marginals_kernel(w, parents, options, sizes, ti, sj, beta, beta0)
    return True


@njit(cache=True, error_model="numpy")
def _associate_solved_kernel(particles, weights, centroids, gate_m, factor, sig2, norm, p_detection, clutter, b,
                             max_events, ess_min, sums_in_order):  # pragma: no cover - compiled
    """:func:`_associate_rows_kernel` with the clusters of three or more tracks solved in the same
    call (``_solve_clusters_kernel``) and then the weights (``_reweight_kernel``), as
    :meth:`SampleJPDA._finish` does between calls (session 13): (ok, gated, beta, beta0, new_w,
    mask, r); ok False (a cluster for cheap JPDA or of more than 63 segments): run the two-call
    path instead. Five arrays boxed instead of eleven, no Python per cluster."""
    (gated, ti, sj, lik, lbar, g, beta, beta0, track_label, seg_label, rest, new_w, mask,
     r) = _associate_rows_kernel(particles, weights, centroids, gate_m, factor, sig2, norm, p_detection, clutter,
                                 b, max_events, ess_min, sums_in_order)
    if rest.shape[0]:
        if not _solve_clusters_kernel(g, track_label, seg_label, rest, b, max_events, beta, beta0):
            return False, gated, beta, beta0, new_w, mask, r
        new_w, mask = _reweight_kernel(weights, beta, beta0, ti, sj, lik, lbar, ess_min)
        r = 0
        for i in range(mask.shape[0]):
            r += mask[i]
    return True, gated, beta, beta0, new_w, mask, r


NUMPY_EXP_LOG_EXACT = _exp_log_exact()
"""numpy's ``exp`` / ``log`` equal libm's here (checked at import; False on AVX-512 CPUs). Nothing in
the package depends on it since session 16; the tests comparing against numpy-only references do."""

