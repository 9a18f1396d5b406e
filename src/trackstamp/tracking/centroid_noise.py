"""Per-track centroid noise for the association: a track whose measured centroids follow a line
closely is associated with a tighter likelihood than the one ``measurement_sigma_m`` gives.

Why: ``measurement_sigma_m`` (0.25 m) is the centroid noise of the simulator's objects (step to
step, about their box centre: cars 0.5 m as their segments break up, walkers 0.08-0.16 m as
their legs swing, bikes 0.13 m). A small rigid car seen up close with dense returns (the datmo
bags: 20-40 returns on a 0.5 m x 0.22 m car at 0.4-2 m) gives centroids within 0.02 m step to
step; with 0.25 m the filter's velocity is then as poor as a walker's (datmo overtakes: velocity
error 1.1 m/s RMS, the predicted mean 0.14 m behind the car's centroid, particle spread 0.48 m),
and static fragments 0.5 m beside the car take half the association weight. Covariance
matching: the noise of a track's own centroids (the residual of a straight-line fit over the
last ``window_s``) says how tight its likelihood may be.

:class:`CentroidJitter` keeps the recent centroids per track id and gives each track's sigma;
:class:`TrackSigmaJPDA` is :class:`SampleJPDA` with per-track sigmas (the tracker sets
``sigma_rows`` before each association; where every sigma is the configured one it is
``SampleJPDA.associate`` itself, bit for bit).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from trackstamp.tracking.association import (
    AssociationResult,
    SampleJPDA,
    _factors_reweight_kernel,
    _mean_and_sq_dist_kernel,
    _resample_inplace_kernel,
    _resample_kernel,
    _reweight_kernel,
    solve_clusters,
)

_SAMPLE_ASSOCIATE = SampleJPDA.associate


class CentroidJitter:
    """The last ``slots`` measured centroids (odom) of each track, by track id, and from them
    each track's association sigma: ``clip(max(gain * jitter, extent_gain * extent), floor_m,
    ceiling_m)``, where jitter is the per-axis RMS residual of a straight-line (constant
    velocity) fit to its centroids of the last ``window_s`` (at least ``min_samples`` of them,
    moving along the line at ``min_speed_mps`` or more; else ``ceiling_m``: a bush's centroid
    flickering in place is no precise moving object). ``extent_gain``: a larger object's centroid may jump by a share of its
    extent when its visible part changes (a bike's segments), however steady it was."""

    def __init__(self, window_s: float = 0.6, min_samples: int = 5, gain: float = 3.0, floor_m: float = 0.1,
                 ceiling_m: float = 0.25, extent_gain: float = 0.25, min_speed_mps: float = 0.3,
                 slots: int = 32) -> None:
        if not (window_s > 0 and min_samples >= 3 and gain > 0 and 0 < floor_m <= ceiling_m and extent_gain >= 0
                and min_speed_mps >= 0 and slots >= min_samples):
            raise ValueError(f"CentroidJitter: bad settings window_s={window_s} min_samples={min_samples} "
                             f"gain={gain} floor_m={floor_m} ceiling_m={ceiling_m} extent_gain={extent_gain} "
                             f"min_speed_mps={min_speed_mps} slots={slots}")
        self.window_s, self.min_samples, self.gain = float(window_s), int(min_samples), float(gain)
        self.floor_m, self.ceiling_m, self.extent_gain = float(floor_m), float(ceiling_m), float(extent_gain)
        self.min_speed_mps = float(min_speed_mps)
        self._ids = np.zeros(0, dtype=np.int64)
        self._t = np.zeros((0, slots))  # stamps relative to _t0 (NaN: empty slot)
        self._xy = np.zeros((0, slots, 2))
        self._head = np.zeros(0, dtype=np.int64)
        self._t0: float | None = None

    def _sync(self, ids: np.ndarray) -> None:
        """Rows for exactly ``ids`` (the tracker's live ids, ascending): ended tracks' rows
        dropped, new ones empty."""
        ids = np.asarray(ids, dtype=np.int64)
        if ids.shape == self._ids.shape and np.array_equal(ids, self._ids):
            return
        keep = np.isin(self._ids, ids)
        old_ids = self._ids[keep]
        pos = np.searchsorted(old_ids, ids)
        have = (pos < old_ids.size) & (old_ids[np.minimum(pos, max(old_ids.size - 1, 0))] == ids) if old_ids.size \
            else np.zeros(ids.size, dtype=bool)
        slots = self._t.shape[1]
        t = np.full((ids.size, slots), np.nan)
        xy = np.zeros((ids.size, slots, 2))
        head = np.zeros(ids.size, dtype=np.int64)
        t[have], xy[have], head[have] = self._t[keep][pos[have]], self._xy[keep][pos[have]], self._head[keep][pos[have]]
        self._ids, self._t, self._xy, self._head = ids.copy(), t, xy, head

    def sigma(self, stamp_s: float, ids: np.ndarray, extent_m: np.ndarray) -> np.ndarray:
        """(T,) association sigma at ``stamp_s`` of the tracks ``ids`` (ascending, as the
        tracker keeps them) of extents ``extent_m`` (T,), from their last ``window_s`` of
        centroids."""
        self._sync(ids)
        if self._t0 is None or not self._ids.size:
            return np.full(self._ids.size, self.ceiling_m)
        return _sigma_kernel(self._t, self._xy, self.window_s, self.min_samples, self.min_speed_mps, self.gain,
                             np.ascontiguousarray(extent_m, dtype=np.float64), self.extent_gain, self.floor_m,
                             self.ceiling_m)

    def observe(self, stamp_s: float, ids: np.ndarray, updated: np.ndarray, centroids_m: np.ndarray) -> None:
        """Record the measured centroids ``centroids_m`` (T, 2) odom of the ``updated`` (T,)
        tracks ``ids`` (ascending; new ones get rows) at ``stamp_s``."""
        ids = np.asarray(ids, dtype=np.int64)
        if ids.shape != self._ids.shape or not np.array_equal(ids, self._ids):
            if not (self._ids.size and ids.size and ids[0] > self._ids[-1]):
                self._sync(np.union1d(self._ids, ids))  # ids not yet seen, among known ones
            else:  # new tracks (ids above every known one): rows appended
                self._sync(np.concatenate([self._ids, ids]))
        if self._t0 is None:
            self._t0 = float(stamp_s)
        upd = np.asarray(updated, dtype=bool)
        rows = np.searchsorted(self._ids, ids[upd]) if ids.shape != self._ids.shape else np.flatnonzero(upd)
        if rows.size:
            _observe_kernel(self._t, self._xy, self._head, rows, float(stamp_s) - self._t0,
                            np.ascontiguousarray(np.asarray(centroids_m, dtype=np.float64)[upd]))


@njit(cache=True, error_model="numpy")
def _observe_kernel(t, xy, head, rows, stamp, cents):  # pragma: no cover - compiled
    """Write ``cents`` (K, 2) at ``stamp`` into the ring slot ``head`` of each of ``rows``."""
    slots = t.shape[1]
    for q in range(rows.shape[0]):
        i = rows[q]
        k = head[i] % slots
        t[i, k] = stamp
        xy[i, k, 0] = cents[q, 0]
        xy[i, k, 1] = cents[q, 1]
        head[i] += 1


@njit(cache=True, error_model="numpy")
def _sigma_kernel(t, xy, window, min_samples, min_speed, gain, extent, extent_gain, floor,
                  ceiling):  # pragma: no cover - compiled
    """:meth:`CentroidJitter.sigma` per row: clip(max(gain x jitter, extent_gain x extent),
    floor, ceiling), ``ceiling`` where the jitter is NaN (too few samples, too slow)."""
    jit = _line_jitter(t, xy, window, min_samples, min_speed)
    out = np.empty(jit.shape[0])
    for i in range(jit.shape[0]):
        j = jit[i]
        if j != j:
            out[i] = ceiling
            continue
        v = gain * j
        e = extent_gain * extent[i]
        v = v if v >= e else e
        out[i] = ceiling if v > ceiling else (floor if v < floor else v)
    return out


@njit(cache=True, error_model="numpy")
def _line_jitter(t, xy, window, min_samples, min_speed):  # pragma: no cover - compiled
    """(T,) per-axis RMS residual of a least-squares line x(t), y(t) through each row's samples
    of the ``window`` before its newest: sqrt((RSS_x + RSS_y) / (2 (n - 2))); NaN when fewer
    than ``min_samples`` or when the line's speed is below ``min_speed``."""
    n_rows, slots = t.shape
    out = np.empty(n_rows)
    for i in range(n_rows):
        t_new = -np.inf
        for k in range(slots):
            if t[i, k] > t_new:
                t_new = t[i, k]
        t_min = t_new - window
        n = 0
        st = sx = sy = 0.0
        for k in range(slots):
            tk = t[i, k]
            if tk == tk and tk >= t_min:
                n += 1
                st += tk
                sx += xy[i, k, 0]
                sy += xy[i, k, 1]
        if n < min_samples:
            out[i] = np.nan
            continue
        tm, xm, ym = st / n, sx / n, sy / n
        stt = stx = sty = sxx = syy = 0.0
        for k in range(slots):
            tk = t[i, k]
            if tk == tk and tk >= t_min:
                dt, dx, dy = tk - tm, xy[i, k, 0] - xm, xy[i, k, 1] - ym
                stt += dt * dt
                stx += dt * dx
                sty += dt * dy
                sxx += dx * dx
                syy += dy * dy
        if not stt > 0 or stx * stx + sty * sty < min_speed * min_speed * stt * stt:
            out[i] = np.nan  # no motion along a line: clutter flickering in place keeps the ceiling
            continue
        rss = sxx + syy - (stx * stx + sty * sty) / stt
        out[i] = math.sqrt(max(rss, 0.0) / (2.0 * (n - 2)))
    return out


@njit(cache=True, error_model="numpy")
def _gate_likelihoods_per_track_kernel(particles, weights, centroids, gate_m, factor, sig2):  # pragma: no cover
    """The association's front in one pass, with track t's own sigma^2 ``sig2[t]``: the gate
    (segment j within ``gate_m + factor x`` the particles' RMS spread of track t's mean), its
    pairs in row order, their (K, P) likelihoods and (K,) weighted means: (gated, ti, sj, lik, lbar)."""
    t, p = weights.shape
    m = centroids.shape[0]
    pos, d2 = _mean_and_sq_dist_kernel(particles, weights)
    gated = np.zeros((t, m), dtype=np.bool_)
    k = 0
    for i in range(t):
        s2 = 0.0
        for q in range(p):
            s2 += weights[i, q] * d2[i, q]
        radius = gate_m + factor * math.sqrt(s2)
        r2 = radius * radius
        for j in range(m):
            dx = pos[i, 0] - centroids[j, 0]
            dy = pos[i, 1] - centroids[j, 1]
            if dx * dx + dy * dy <= r2:
                gated[i, j] = True
                k += 1
    ti = np.empty(k, dtype=np.int64)
    sj = np.empty(k, dtype=np.int64)
    lik = np.empty((k, p))
    lbar = np.empty(k)
    q = 0
    for i in range(t):
        s2 = sig2[i]
        norm = 2.0 * np.pi * s2
        for j in range(m):
            if gated[i, j]:
                ti[q], sj[q] = i, j
                cx, cy = centroids[j, 0], centroids[j, 1]
                acc = 0.0
                for r in range(p):
                    dx = particles[i, r, 0] - cx
                    dy = particles[i, r, 1] - cy
                    v = math.exp((dx * dx + dy * dy) * -0.5 / s2) / norm
                    lik[q, r] = v
                    acc += weights[i, r] * v
                lbar[q] = acc
                q += 1
    return gated, ti, sj, lik, lbar


class TrackSigmaJPDA(SampleJPDA):
    """:class:`SampleJPDA` whose likelihoods use each track's own sigma, ``sigma_rows`` (T,)
    set by the tracker before :meth:`associate` (None, or all at ``measurement_sigma_m`` or
    above: the parent's association unchanged)."""

    sigma_rows: np.ndarray | None = None

    def associate(self, particles: np.ndarray, weights: np.ndarray, centroids_m: np.ndarray,
                  rng: np.random.Generator, overwrite_particles: bool = False) -> AssociationResult:
        sig = self.sigma_rows
        t = np.shape(weights)[0]
        if sig is None or sig.shape[0] != t or not np.any(sig < self.measurement_sigma_m):
            if overwrite_particles and SampleJPDA.associate is _SAMPLE_ASSOCIATE:  # (not a test's stand-in)
                return super().associate(particles, weights, centroids_m, rng, overwrite_particles=True)
            return super().associate(particles, weights, centroids_m, rng)
        particles = np.ascontiguousarray(particles, dtype=np.float64)
        weights = np.ascontiguousarray(weights, dtype=np.float64)
        centroids_m = np.ascontiguousarray(centroids_m, dtype=np.float64).reshape(-1, 2)
        p, m = weights.shape[1], centroids_m.shape[0]
        gated, ti, sj, lik, lbar = _gate_likelihoods_per_track_kernel(
            particles, weights, centroids_m, self.gate_m, self.gate_spread_factor,
            np.ascontiguousarray(sig, dtype=np.float64) ** 2)
        # the JPDA marginals and the particle update as SampleJPDA's (its compiled pieces)
        exact = np.ones(t, dtype=bool)
        if not m:
            beta, beta0 = np.zeros((t, 0)), np.ones(t)
            new_w, mask = _reweight_kernel(weights, beta, beta0, ti, sj, lik, lbar, self.ess_fraction * p)
        else:
            miss = 1.0 - self.p_detection
            out = _factors_reweight_kernel(gated, ti, sj, lik, lbar, self.p_detection, self.clutter_density_per_m2,
                                           miss, self.max_events, weights, self.ess_fraction * p)
            ti, sj, lik, lbar, g, beta, beta0, track_label, seg_label, rest, new_w, mask = out[:12]
            if rest.size:  # clusters of three or more tracks
                solve_clusters(g, track_label, seg_label, rest, miss, self.max_events, beta, beta0, exact)
                new_w, mask = _reweight_kernel(weights, beta, beta0, ti, sj, lik, lbar, self.ess_fraction * p)
        n_resample = int(np.count_nonzero(mask))
        if n_resample:
            in_place = overwrite_particles and particles.flags.writeable
            particles = (_resample_inplace_kernel if in_place else _resample_kernel)(
                particles, new_w, mask, rng.random((n_resample, 1)))
        return AssociationResult(beta, beta0, exact, gated, particles, new_w)
