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

Speed (session 12, helper SIGFUSE; the outputs unchanged bit for bit: tests/tracking/
test_sigfuse_exact.py, and tracker replays of campus 12 and crowded 5 on the WALK recordings,
tracker seeds 0/1, give the same observations with their speeds and persistencies, tracks and
every scan's particles and weights as 48383e0). A scan with a track tighter than
``measurement_sigma_m`` ran the association as two compiled calls and Python between them; it
is now the one fused call of the scalar path (``association._associate_rows_kernel``: each
track's sigma^2 and 2 pi sigma^2 as rows, in-place resampling kept). ``CentroidJitter``'s
``sigma`` / ``observe`` are one compiled call each (an id's row found by a merge walk), and the
rows are rebuilt by a compiled kernel when tracks come or go (``np.isin`` / ``np.union1d`` and
fancy indexing took 140-170 us, 0.09-0.13 times a scan).
Measured (two busy cores, load 4-6): the same recorded association inputs (every 4th call of a
replay, tracker seed 1, best of 7): campus 12 0.093-0.097 -> 0.092-0.094 ms a call, crowded 5
0.129-0.137 -> 0.127-0.135, the scalar path (no per-track sigma) 0.076-0.078 / 0.112-0.118:
of the remaining ~0.015 ms, 0.010 are the particle-order sums (a serial chain: numpy's einsum
adds two lanes) kept for the unchanged outputs, the rest the dispatch and rows in Python.
``TrackSigmaJPDA.sums_in_order = False`` sums as the scalar path does (0.081 / 0.117 ms a
call): the replays above then give the same observations and tracks, their speeds within
7e-15 m/s (not bit for bit); left on. ``sigma`` 8.3 -> 3.8 us, ``observe`` 12.0 -> 2.3 us a
call (10 tracks), a track coming and going 303 -> 55 us. Tracker replays (tracker CPU per
scan, seeds 0/1, best of 3, the two trees one after the other, load 6.5-7.3): campus 12 0.336
-> 0.281-0.295, crowded 5 0.431-0.434 -> 0.374-0.376, campus 44 0.335-0.363 -> 0.297-0.305 ms
(centroid_noise off, other tracks: 0.26 / 0.37-0.40 / 0.27). ``trackstamp bench --only frontend
--only tracking``, best of 3 (base load 2.0-4.8, new 1.2-4.4): front end 1.248 -> 1.160 ms a
scan, its tracking stage 0.749 -> 0.673, JPDA bench 0.871 -> 0.800 ms (MOTA unchanged).
Session 13 (helper SPEEDF): with a track tighter than ``measurement_sigma_m`` the clusters of
three or more tracks are solved inside that one call too (``association._associate_solved_kernel``;
the same values bit for bit: tests/tracking/test_speedf_exact.py).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from trackstamp.tracking.association import (
    AssociationResult,
    SampleJPDA,
    _associate_rows_kernel,
    _associate_solved_kernel,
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
        dropped, new ones empty (compiled: ``np.isin`` and the fancy indexing cost ~150 us)."""
        self._t, self._xy, self._head = _synced_kernel(self._ids, self._t, self._xy, self._head, ids)
        self._ids = ids.copy()

    def sigma(self, stamp_s: float, ids: np.ndarray, extent_m: np.ndarray) -> np.ndarray:
        """(T,) association sigma at ``stamp_s`` of the tracks ``ids`` (ascending, as the
        tracker keeps them) of extents ``extent_m`` (T,), from their last ``window_s`` of
        centroids. One compiled call (each id's row found by a merge walk: ids without one get
        ``ceiling_m``); the rows are synced to ``ids`` (ended tracks' dropped) only when they differ."""
        ids = np.asarray(ids, dtype=np.int64)
        out, same = _sigma_kernel(self._ids, self._t, self._xy, ids, self.window_s, self.min_samples,
                                  self.min_speed_mps, self.gain, np.asarray(extent_m, dtype=np.float64),
                                  self.extent_gain, self.floor_m, self.ceiling_m)
        if not same:
            self._sync(ids)
        return out

    def observe_state(self, stamp_s: float) -> tuple:
        """:meth:`observe`'s arrays for a compiled caller (the tracker's HMM step, session 22): (known
        ids, stamps, centroids, ring heads, ``stamp_s`` relative to the first stamp, taken as
        :meth:`observe` takes it); the caller runs ``_observe_kernel`` on them and, where it returns
        False (nothing written), :meth:`observe`."""
        if self._t0 is None:
            self._t0 = float(stamp_s)
        return self._ids, self._t, self._xy, self._head, float(stamp_s) - self._t0

    def observe(self, stamp_s: float, ids: np.ndarray, updated: np.ndarray, centroids_m: np.ndarray) -> None:
        """Record the measured centroids ``centroids_m`` (T, 2) odom of the ``updated`` (T,)
        tracks ``ids`` (ascending; new ones get rows) at ``stamp_s``. One compiled call while
        every id has a row."""
        ids = np.asarray(ids, dtype=np.int64)
        if self._t0 is None:
            self._t0 = float(stamp_s)
        upd = np.asarray(updated, dtype=np.bool_)
        cents = np.asarray(centroids_m, dtype=np.float64)
        if _observe_kernel(self._ids, self._t, self._xy, self._head, ids, upd, float(stamp_s) - self._t0, cents):
            return
        self._sync(_union_kernel(self._ids, ids))  # ids not yet seen (new tracks): rows added
        _observe_kernel(self._ids, self._t, self._xy, self._head, ids, upd, float(stamp_s) - self._t0, cents)


@njit(cache=True, error_model="numpy")
def _rows_of(known, ids, rows):  # pragma: no cover - compiled
    """``rows[i]`` = the index of ``ids[i]`` in ``known`` (both ascending), -1 where it has none
    (a merge walk); returns whether ``ids`` and ``known`` are the same ids."""
    k = 0
    n = known.shape[0]
    for i in range(ids.shape[0]):
        v = ids[i]
        while k < n and known[k] < v:
            k += 1
        rows[i] = k if k < n and known[k] == v else -1
    same = ids.shape[0] == n
    if same:
        for i in range(n):
            if rows[i] != i:
                return False
    return same


@njit(cache=True, error_model="numpy")
def _synced_kernel(known, t, xy, head, ids):  # pragma: no cover - compiled
    """(t, xy, head) with the rows of exactly ``ids``: those of ``known`` copied, new ones empty."""
    n, slots = ids.shape[0], t.shape[1]
    rows = np.empty(n, dtype=np.int64)
    _rows_of(known, ids, rows)
    t2 = np.full((n, slots), np.nan)
    xy2 = np.zeros((n, slots, 2))
    head2 = np.zeros(n, dtype=np.int64)
    for i in range(n):
        r = rows[i]
        if r >= 0:
            t2[i, :] = t[r, :]
            xy2[i, :, :] = xy[r, :, :]
            head2[i] = head[r]
    return t2, xy2, head2


@njit(cache=True, error_model="numpy")
def _union_kernel(a, b):  # pragma: no cover - compiled
    """``np.union1d(a, b)`` of two ascending arrays of distinct ids (a merge)."""
    out = np.empty(a.shape[0] + b.shape[0], dtype=np.int64)
    i = k = n = 0
    while i < a.shape[0] or k < b.shape[0]:
        if k == b.shape[0] or (i < a.shape[0] and a[i] < b[k]):
            v = a[i]
            i += 1
        elif i == a.shape[0] or b[k] < a[i]:
            v = b[k]
            k += 1
        else:
            v = a[i]
            i += 1
            k += 1
        out[n] = v
        n += 1
    return out[:n].copy()


@njit(cache=True, error_model="numpy")
def _observe_kernel(known, t, xy, head, ids, updated, stamp, cents):  # pragma: no cover - compiled
    """Write the ``updated`` rows of ``cents`` (T, 2) at ``stamp`` into the ring slot ``head`` of
    the rows of their ``ids`` in ``known``; False (nothing written) when some id of ``ids`` has
    no row (:meth:`CentroidJitter.observe` then adds rows and calls again)."""
    rows = np.empty(ids.shape[0], dtype=np.int64)
    _rows_of(known, ids, rows)
    for q in range(ids.shape[0]):
        if rows[q] < 0:
            return False
    slots = t.shape[1]
    for q in range(ids.shape[0]):
        if not updated[q]:
            continue
        i = rows[q]
        k = head[i] % slots
        t[i, k] = stamp
        xy[i, k, 0] = cents[q, 0]
        xy[i, k, 1] = cents[q, 1]
        head[i] += 1
    return True


@njit(cache=True, error_model="numpy")
def _sigma_kernel(known, t, xy, ids, window, min_samples, min_speed, gain, extent, extent_gain, floor,
                  ceiling):  # pragma: no cover - compiled
    """:meth:`CentroidJitter.sigma` of ``ids`` (rows found in ``known``): clip(max(gain x jitter,
    extent_gain x extent), floor, ceiling), ``ceiling`` where the jitter is NaN (too few samples,
    too slow) or the id has no row; and whether ``ids`` are ``known``."""
    rows = np.empty(ids.shape[0], dtype=np.int64)
    same = _rows_of(known, ids, rows)
    jit = _line_jitter(t, xy, window, min_samples, min_speed)
    out = np.empty(ids.shape[0])
    for i in range(ids.shape[0]):
        j = jit[rows[i]] if rows[i] >= 0 else np.nan
        if j != j:
            out[i] = ceiling
            continue
        v = gain * j
        e = extent_gain * extent[i]
        v = v if v >= e else e
        out[i] = ceiling if v > ceiling else (floor if v < floor else v)
    return out, same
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


class TrackSigmaJPDA(SampleJPDA):
    """:class:`SampleJPDA` whose likelihoods use each track's own sigma, ``sigma_rows`` (T,)
    set by the tracker before :meth:`associate` (None, or all at ``measurement_sigma_m`` or
    above: the parent's association unchanged). Otherwise one compiled call as the parent's
    (``association._associate_rows_kernel`` with each track's sigma^2 and 2 pi sigma^2; the
    spreads and mean likelihoods summed in particle order, as since this class came)."""

    sigma_rows: np.ndarray | None = None
    sums_in_order: bool = True
    """The spreads and mean likelihoods summed in particle order (the outputs since DATMO); False:
    in numpy einsum's order, as the scalar path (~0.01 ms a scan faster, other outputs: docstring)."""

    def associate(self, particles: np.ndarray, weights: np.ndarray, centroids_m: np.ndarray,
                  rng: np.random.Generator, overwrite_particles: bool = False) -> AssociationResult:
        sig = self.sigma_rows
        t = np.shape(weights)[0]
        if sig is None or sig.shape[0] != t or not np.count_nonzero(sig < self.measurement_sigma_m):
            if overwrite_particles and SampleJPDA.associate is _SAMPLE_ASSOCIATE:  # (not a test's stand-in)
                return super().associate(particles, weights, centroids_m, rng, overwrite_particles=True)
            return super().associate(particles, weights, centroids_m, rng)
        particles = np.ascontiguousarray(particles, dtype=np.float64)
        weights = np.ascontiguousarray(weights, dtype=np.float64)
        centroids_m = np.ascontiguousarray(centroids_m, dtype=np.float64).reshape(-1, 2)
        sig2 = np.ascontiguousarray(sig, dtype=np.float64) ** 2
        if self._solve_compiled:  # the clusters solved in the one call (session 13)
            res = self._finish_solved(_associate_solved_kernel(
                particles, weights, centroids_m, self.gate_m, self.gate_spread_factor, sig2, 2.0 * np.pi * sig2,
                self.p_detection, self.clutter_density_per_m2, 1.0 - self.p_detection, self.max_events,
                self.ess_fraction * weights.shape[1], self.sums_in_order), particles, rng, overwrite_particles)
            if res is not None:
                return res
        return self._finish(_associate_rows_kernel(
            particles, weights, centroids_m, self.gate_m, self.gate_spread_factor, sig2, 2.0 * np.pi * sig2,
            self.p_detection, self.clutter_density_per_m2, 1.0 - self.p_detection, self.max_events,
            self.ess_fraction * weights.shape[1], self.sums_in_order), particles, weights, rng,
            overwrite_particles)
