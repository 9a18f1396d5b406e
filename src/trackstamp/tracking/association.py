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
them at once; so do clusters of two tracks (:func:`two_track_marginals`, equal to the
enumeration to ~1e-14: a different summation order).

Written by hand: Stone Soup's JPDA works on Python objects per hypothesis (tens of ms per scan
for 20 targets); a 37.5 Hz laser needs the whole association in a few ms.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

logger = logging.getLogger(__name__)


def gate_segments(track_pos_m: np.ndarray, track_spread_m: np.ndarray, centroids_m: np.ndarray,
                  gate_m: float, gate_spread_factor: float = 2.0) -> np.ndarray:
    """(T, M) bool: segment j's centroid within ``gate_m + factor * spread_t`` of track t's
    mean position. ``track_pos_m`` (T, 2), ``track_spread_m`` (T,), ``centroids_m`` (M, 2)."""
    if track_pos_m.shape[0] == 0 or centroids_m.shape[0] == 0:
        return np.zeros((track_pos_m.shape[0], centroids_m.shape[0]), dtype=bool)
    d2 = ((track_pos_m[:, None, :] - centroids_m[None, :, :]) ** 2).sum(-1)
    radius = gate_m + gate_spread_factor * np.asarray(track_spread_m)
    return d2 <= (radius ** 2)[:, None]


def particle_likelihoods(particles_xy_m: np.ndarray, centroids_m: np.ndarray, track_idx: np.ndarray,
                         seg_idx: np.ndarray, sigma_m: float) -> np.ndarray:
    """(K, P) ``l_tj(p)`` for the K gated pairs (track_idx[k], seg_idx[k]).
    ``particles_xy_m`` (T, P, 2)."""
    c = centroids_m[seg_idx]
    dx = particles_xy_m[track_idx, :, 0] - c[:, 0:1]
    dy = particles_xy_m[track_idx, :, 1] - c[:, 1:2]
    d2 = dx * dx  # dx^2 + dy^2, in place
    d2 += dy * dy
    d2 *= -0.5
    d2 /= sigma_m ** 2
    out = np.exp(d2, out=d2)
    out /= 2.0 * np.pi * sigma_m ** 2
    return out


def gate_clusters(gated: np.ndarray) -> tuple[int, np.ndarray, np.ndarray]:
    """Connected components of the bipartite gate graph: (n, track_label (T,), seg_label (M,)),
    labels 0..n-1. Segments gated by no track get their own singleton labels.

    Two tracks are neighbours when they share a gated segment; components of that small (T, T)
    graph come from min-label propagation (a few vectorised passes, as many as the widest
    cluster's diameter), cheaper here than building a scipy sparse graph every scan.
    """
    t, m = gated.shape
    g = gated.astype(np.float64)
    shared = (g @ g.T) > 0
    np.fill_diagonal(shared, True)
    label = np.arange(t)
    while True:
        new = np.where(shared, label[None, :], t).min(axis=1)
        if np.array_equal(new, label):
            break
        label = new
    has = gated.any(axis=0)
    first = np.argmax(gated, axis=0)
    raw_seg = np.where(has, label[first] if t else 0, t + np.arange(m))
    # rank of each label among the distinct labels (all in 0..t+m-1): np.unique's inverse
    vals = np.concatenate([label, raw_seg])
    present = np.zeros(t + m, dtype=bool)
    present[vals] = True
    rank = np.cumsum(present) - 1
    inv = rank[vals]
    return int(inv.max() + 1) if inv.size else 0, inv[:t], inv[t:]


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
    logg = np.log(np.where(gated, g, 1.0))
    logb = np.log(b) if b > 0 else -np.inf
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
    w = np.exp(logw - logw.max())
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
    logg = np.log(np.where(gated, g, 1.0))
    logb = np.log(b) if b > 0 else -np.inf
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
    w = np.exp(logw - logw.max())
    w /= w.sum()
    beta = np.zeros((n, m))
    rows = np.broadcast_to(np.arange(n), assign.shape)
    hit = assign >= 0
    np.add.at(beta, (rows[hit], assign[hit]), np.broadcast_to(w[:, None], assign.shape)[hit])
    beta0 = (w[:, None] * (assign < 0)).sum(axis=0)
    return beta, beta0


def two_track_marginals(g1: np.ndarray, g2: np.ndarray, b: float
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Exact marginals of K clusters of two tracks, in closed form: (K, m) factors ``g1``, ``g2``
    of the first and second track (0 where not gated). The events are both missed (b^2), one
    track on j (g_1j b or b g_2j), both on different segments (g_1j g_2k, j != k), so with
    s = the row sums the total is W = b^2 + b (s1 + s2) + s1 s2 - sum_j g_1j g_2j and
    beta_1j = g_1j (b + s2 - g_2j) / W, beta_10 = b (b + s2) / W (and symmetrically).
    Returns (beta1 (K, m), beta2 (K, m), beta10 (K,), beta20 (K,))."""
    s1, s2 = g1.sum(axis=1), g2.sum(axis=1)
    w = b * b + b * (s1 + s2) + s1 * s2 - (g1 * g2).sum(axis=1)
    beta1 = g1 * (b + s2[:, None] - g2) / w[:, None]
    beta2 = g2 * (b + s1[:, None] - g1) / w[:, None]
    return beta1, beta2, b * (b + s2) / w, b * (b + s1) / w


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
    """
    t, m = gated.shape
    beta = np.zeros((t, m))
    beta0 = np.ones(t)
    exact = np.ones(t, dtype=bool)
    if t == 0 or m == 0:
        return beta, beta0, exact
    b = 1.0 - p_detection
    g = np.where(gated, p_detection * mean_likelihood / clutter_density_per_m2, 0.0)
    n, track_label, seg_label = gate_clusters(gated)
    tracks_per_cluster = np.bincount(track_label, minlength=n)
    # single-track clusters: closed form, all at once
    single = tracks_per_cluster[track_label] == 1
    if single.any():
        gs = g[single]
        denom = gs.sum(axis=1) + b
        beta[single] = gs / denom[:, None]
        beta0[single] = b / denom
    multi = tracks_per_cluster > 1
    if b > 0 and (tracks_per_cluster == 2).any():
        # two-track clusters: closed form, all at once (their events are few, never over max_events
        # unless the gates hold hundreds of segments: those stay with the enumeration)
        ta = np.flatnonzero(tracks_per_cluster[track_label] == 2)
        ta = ta[np.argsort(track_label[ta], kind="stable")].reshape(-1, 2)  # the two tracks of each
        g1, g2 = g[ta[:, 0]], g[ta[:, 1]]
        d1, d2 = gated[ta[:, 0]].sum(axis=1), gated[ta[:, 1]].sum(axis=1)
        n_events = (1 + d1) * (1 + d2) - (gated[ta[:, 0]] & gated[ta[:, 1]]).sum(axis=1)
        ok = n_events <= max_events
        ta, g1, g2 = ta[ok], g1[ok], g2[ok]
        b1, b2, b10, b20 = two_track_marginals(g1, g2, b)
        beta[ta[:, 0]], beta[ta[:, 1]] = b1, b2
        beta0[ta[:, 0]], beta0[ta[:, 1]] = b10, b20
        multi[track_label[ta[:, 0]]] = False
    for c in np.flatnonzero(multi):  # loop over the other multi-track clusters
        ti = np.flatnonzero(track_label == c)
        sj = np.flatnonzero(seg_label == c)
        gc = g[np.ix_(ti, sj)]
        res = _enumerate_cluster(gc, b, max_events)
        if res is None:
            logger.debug("cluster of %d tracks, %d segments: cheap-JPDA fallback", ti.size, sj.size)
            res = cheap_jpda(gc, b)
            exact[ti] = False
        beta[np.ix_(ti, sj)] = res[0]
        beta0[ti] = res[1]
    return beta, beta0, exact


def systematic_resample(particles: np.ndarray, weights: np.ndarray, rng: np.random.Generator,
                        ess_fraction: float = 0.5) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Resample (systematically) the tracks whose ESS < ``ess_fraction * P``.

    ``particles`` (T, P, D), ``weights`` (T, P) normalised. Returns new particles, weights and
    the (T,) bool mask of resampled tracks. One ``searchsorted`` over all tracks: row r's
    cumulative weights are offset by r so that the rows do not mix.
    """
    t, p = weights.shape
    ess = 1.0 / np.maximum((weights ** 2).sum(axis=1), 1e-300)
    mask = ess < ess_fraction * p
    if not mask.any():
        return particles, weights, mask
    w = weights[mask]
    r = w.shape[0]
    cum = np.cumsum(w, axis=1)
    cum[:, -1] = 1.0
    offsets = np.arange(r)[:, None]
    u = (rng.random((r, 1)) + np.arange(p)[None, :]) / p
    idx = np.searchsorted((cum + offsets).ravel(), (u + offsets).ravel(), side="right")
    idx = np.clip(idx - np.repeat(np.arange(r) * p, p), 0, p - 1).reshape(r, p)
    particles = particles.copy()
    weights = weights.copy()
    rows = np.flatnonzero(mask)
    particles[rows] = particles[rows[:, None], idx]
    weights[rows] = 1.0 / p
    return particles, weights, mask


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


class SampleJPDA:
    """The tracker's associator collaborator: gate, cluster, JPDA marginals, particle update."""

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
                  rng: np.random.Generator) -> AssociationResult:
        """``particles`` (T, P, 5) predicted, ``weights`` (T, P), ``centroids_m`` (M, 2) odom."""
        t, p = weights.shape
        m = centroids_m.shape[0]
        pos = np.einsum("tp,tpk->tk", weights, particles[..., :2])
        dx = particles[..., 0] - pos[:, 0:1]
        dy = particles[..., 1] - pos[:, 1:2]
        d2 = dx * dx  # squared distance to the mean, dx^2 + dy^2
        d2 += dy * dy
        spread = np.sqrt(np.einsum("tp,tp->t", weights, d2))
        gated = gate_segments(pos, spread, centroids_m, self.gate_m, self.gate_spread_factor)
        ti, sj = np.nonzero(gated)
        mean_l = np.zeros((t, m))
        if ti.size:
            lik = particle_likelihoods(particles[..., :2], centroids_m, ti, sj, self.measurement_sigma_m)
            lbar = np.einsum("kp,kp->k", weights[ti], lik)
            # a gated pair whose likelihood underflows is not a possible association
            ok = lbar > 1e-300
            if not ok.all():
                gated[ti[~ok], sj[~ok]] = False
                ti, sj, lik, lbar = ti[ok], sj[ok], lik[ok], lbar[ok]
            mean_l[ti, sj] = lbar
        beta, beta0, exact = joint_association_probabilities(
            mean_l, gated, self.p_detection, self.clutter_density_per_m2, self.max_events)
        factor = np.repeat(beta0[:, None], p, axis=1)
        if ti.size:
            np.add.at(factor, ti, beta[ti, sj][:, None] * lik / lbar[:, None])
        new_w = weights * factor
        new_w /= new_w.sum(axis=1, keepdims=True)
        parts, new_w, _ = systematic_resample(particles, new_w, rng, self.ess_fraction)
        return AssociationResult(beta, beta0, exact, gated, parts, new_w)
