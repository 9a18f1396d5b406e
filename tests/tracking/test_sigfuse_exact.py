"""Session 12 (helper SIGFUSE): the per-track sigma of tracking/centroid_noise.py runs in the one
fused association kernel (``association._associate_rows_kernel``) and :class:`CentroidJitter`'s
per-scan calls are compiled; both give the values of the code they replace, bit for bit.

The previous per-track path (helper DATMO: its own gate-and-likelihoods kernel, then the factor
and reweight kernel, then clusters and resampling) is kept here as the reference, as is the
previous :class:`CentroidJitter` bookkeeping (``np.isin`` / ``np.union1d`` / fancy indexing)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numba import njit

from tests.tracking.test_speed2_exact import _bits
from tests.tracking.test_speedt_exact import _particles
from trackstamp.tracking import association as asc
from trackstamp.tracking.association import AssociationResult, SampleJPDA
from trackstamp.tracking.centroid_noise import CentroidJitter, TrackSigmaJPDA, _union_kernel

_FIELDS = ("beta", "beta0", "exact", "gated", "particles", "weights")


@njit(cache=True, error_model="numpy")
def _gate_likelihoods_per_track_reference(particles, weights, centroids, gate_m, factor, sig2):  # pragma: no cover
    """The previous path's front (centroid_noise.py before session 12's fusion): gate, pairs,
    likelihoods and mean likelihoods with track t's own sigma^2, sums in particle order (the
    exponential the kernel's since session 19, ``association.exp_nonpositive``)."""
    t, p = weights.shape
    m = centroids.shape[0]
    pos, d2 = asc._mean_and_sq_dist_kernel(particles, weights)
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
                    v = asc.exp_nonpositive((dx * dx + dy * dy) * -0.5 / s2) / norm  # libm's until s19
                    lik[q, r] = v
                    acc += weights[i, r] * v
                lbar[q] = acc
                q += 1
    return gated, ti, sj, lik, lbar


def _two_call_associate(jpda: SampleJPDA, particles, weights, centroids_m, sig, rng, overwrite=False):
    """The previous ``TrackSigmaJPDA.associate`` where some track is tighter than the base sigma."""
    t, p = weights.shape
    m = centroids_m.shape[0]
    gated, ti, sj, lik, lbar = _gate_likelihoods_per_track_reference(
        particles, weights, centroids_m, jpda.gate_m, jpda.gate_spread_factor, np.ascontiguousarray(sig) ** 2)
    exact = np.ones(t, dtype=bool)
    if not m:
        beta, beta0 = np.zeros((t, 0)), np.ones(t)
        new_w, mask = asc._reweight_kernel(weights, beta, beta0, ti, sj, lik, lbar, jpda.ess_fraction * p)
    else:
        miss = 1.0 - jpda.p_detection
        out = asc._factors_reweight_kernel(gated, ti, sj, lik, lbar, jpda.p_detection, jpda.clutter_density_per_m2,
                                           miss, jpda.max_events, weights, jpda.ess_fraction * p)
        ti, sj, lik, lbar, g, beta, beta0, track_label, seg_label, rest, new_w, mask = out[:12]
        if rest.size:
            asc.solve_clusters(g, track_label, seg_label, rest, miss, jpda.max_events, beta, beta0, exact)
            new_w, mask = asc._reweight_kernel(weights, beta, beta0, ti, sj, lik, lbar, jpda.ess_fraction * p)
    n = int(np.count_nonzero(mask))
    if n:
        particles = (asc._resample_inplace_kernel if overwrite else asc._resample_kernel)(
            particles, new_w, mask, rng.random((n, 1)))
    return AssociationResult(beta, beta0, exact, gated, particles, new_w)


def _scene(rng):
    """1-13 tracks of 50, 199 or 200 particles (tight or loose, weighted or uniform) and 0-15
    segments near them: crowds that share segments make clusters of three and more."""
    n_tracks, n_segs = int(rng.integers(1, 14)), int(rng.choice([0, 1, 3, 8, 15]))
    parts, w = _particles(rng, n_tracks, int(rng.choice([50, 199, 200])))
    parts[..., :2] *= float(rng.choice([0.05, 0.3, 1.0]))
    if rng.random() < 0.5:
        w[:] = 1.0 / w.shape[1]
    near = parts[rng.integers(n_tracks, size=n_segs), 0, :2]
    return parts, w, near + 0.4 * rng.normal(size=(n_segs, 2))


@pytest.mark.parametrize("overwrite", [False, True])
def test_per_track_sigma_equals_the_two_call_path(overwrite):
    """Random scenes (:func:`_scene`; clusters enumerated in some):
    every field of the association and the resampled particles, bit for bit, tracks' sigmas
    drawn from [0.1, 0.25] with at least one below 0.25; in place and into a copy."""
    rng = np.random.default_rng(2412)
    jpda = TrackSigmaJPDA(p_detection=0.9, clutter_density_per_m2=0.01, measurement_sigma_m=0.25)
    n_rest = n_resampled = 0
    for _ in range(200):
        parts, w, cent = _scene(rng)
        sig = np.where(rng.random(w.shape[0]) < 0.5, 0.25, rng.uniform(0.1, 0.25, w.shape[0]))
        sig[rng.integers(sig.size)] = rng.uniform(0.1, 0.249)
        jpda.sigma_rows = sig
        seed = int(rng.integers(1 << 30))
        want = _two_call_associate(jpda, parts.copy(), w.copy(), cent, sig, np.random.default_rng(seed), overwrite)
        mine_parts = parts.copy()
        got = jpda.associate(mine_parts, w.copy(), cent, np.random.default_rng(seed), overwrite_particles=overwrite)
        for name in _FIELDS:
            assert _bits(getattr(got, name), getattr(want, name)), name
        n_resampled += not np.array_equal(got.particles, parts)
        if overwrite:
            assert got.particles is mine_parts  # resampled in place, no copy
        if cent.shape[0]:
            n_rest += asc._associate_rows_kernel(
                parts, w, cent, 1.5, 2.0, sig ** 2, 2.0 * np.pi * sig ** 2, 0.9, 0.01, 0.1, 20000, 100.0,
                True)[10].size > 0
    assert n_rest > 10 and n_resampled > 20


def test_equal_sigmas_give_the_scalar_path():
    """The rows kernel with every track at the base sigma and numpy's sums is the scalar
    ``_associate_kernel`` (all 14 values); TrackSigmaJPDA at the base sigma is SampleJPDA."""
    rng = np.random.default_rng(77)
    base = 0.25
    jpda = SampleJPDA(p_detection=0.9, clutter_density_per_m2=0.01, measurement_sigma_m=base)
    mine = TrackSigmaJPDA(p_detection=0.9, clutter_density_per_m2=0.01, measurement_sigma_m=base)
    for _ in range(120):
        parts, w, cent = _scene(rng)
        t, p = w.shape
        sig2 = base ** 2
        args = (parts, w, cent, 1.5, 2.0)
        tail = (0.9, 0.01, 0.1, 20000, 0.5 * p)
        want = asc._associate_kernel(*args, sig2, 2.0 * np.pi * sig2, *tail)
        got = asc._associate_rows_kernel(*args, np.full(t, sig2), np.full(t, 2.0 * np.pi * sig2), *tail, False)
        assert len(got) == len(want) == 14
        for a, b in zip(got, want, strict=True):
            assert _bits(np.asarray(a), np.asarray(b))
        mine.sigma_rows = np.full(t, base)
        seed = int(rng.integers(1 << 30))
        ra = jpda.associate(parts.copy(), w.copy(), cent, np.random.default_rng(seed))
        rb = mine.associate(parts.copy(), w.copy(), cent, np.random.default_rng(seed))
        for name in _FIELDS:
            assert _bits(getattr(ra, name), getattr(rb, name)), name


def test_scalar_kernels_equal_the_reference():
    """The scalar kernels, now the rows kernels with equal rows, against the session-8 calls."""
    rng = np.random.default_rng(5)
    jpda = SampleJPDA(p_detection=0.9, clutter_density_per_m2=0.01, measurement_sigma_m=0.25)
    for _ in range(60):
        parts, w, cent = _scene(rng)
        seed = int(rng.integers(1 << 30))
        a = jpda.associate(parts.copy(), w.copy(), cent, np.random.default_rng(seed))
        b = jpda._associate_reference(parts.copy(), w.copy(), cent, np.random.default_rng(seed))
        for name in _FIELDS:
            assert _bits(getattr(a, name), getattr(b, name)), name


class _JitterReference(CentroidJitter):
    """:class:`CentroidJitter` with its previous bookkeeping (before session 12)."""

    def _sync(self, ids):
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

    def sigma(self, stamp_s, ids, extent_m):
        from trackstamp.tracking.centroid_noise import _line_jitter
        self._sync(ids)
        if self._t0 is None or not self._ids.size:
            return np.full(self._ids.size, self.ceiling_m)
        jit = _line_jitter(self._t, self._xy, self.window_s, self.min_samples, self.min_speed_mps)
        v = np.maximum(self.gain * jit, self.extent_gain * np.asarray(extent_m, dtype=np.float64))
        return np.where(np.isnan(jit), self.ceiling_m, np.clip(v, self.floor_m, self.ceiling_m))

    def observe(self, stamp_s, ids, updated, centroids_m):
        ids = np.asarray(ids, dtype=np.int64)
        if ids.shape != self._ids.shape or not np.array_equal(ids, self._ids):
            if not (self._ids.size and ids.size and ids[0] > self._ids[-1]):
                self._sync(np.union1d(self._ids, ids))
            else:
                self._sync(np.concatenate([self._ids, ids]))
        if self._t0 is None:
            self._t0 = float(stamp_s)
        upd = np.asarray(updated, dtype=bool)
        for i, c in zip(np.searchsorted(self._ids, ids[upd]), np.asarray(centroids_m, dtype=np.float64)[upd], strict=True):
            k = self._head[i] % self._t.shape[1]
            self._t[i, k], self._xy[i, k] = float(stamp_s) - self._t0, c
            self._head[i] += 1


def test_jitter_bookkeeping_equals_the_previous():
    """Tracks born (several per scan, also below known ids), ending and partly updated over 400
    scans, some with ten times the others' noise: the same sigmas, rows and ring
    slots as the previous bookkeeping, every scan."""
    rng = np.random.default_rng(31)
    new, old = CentroidJitter(slots=16), _JitterReference(slots=16)
    live = np.array([3, 8], dtype=np.int64)
    next_id = 9
    n_tight = 0
    for k in range(400):
        stamp = 50.0 + k / 37.5
        ext = rng.uniform(0.0, 1.5, live.size)
        a, b = new.sigma(stamp, live, ext), old.sigma(stamp, live, ext)
        assert _bits(a, b)
        n_tight += int(np.count_nonzero(a < 0.25))
        upd = rng.random(live.size) < 0.8
        cents = np.column_stack([0.9 * (stamp - 50.0) + live, 0.3 * (stamp - 50.0) - live]) \
            + rng.normal(0.0, 0.02, (live.size, 2)) * (1 + (live % 3 == 0) * 10)[:, None]
        new.observe(stamp, live, upd, cents)
        old.observe(stamp, live, upd, cents)
        if rng.random() < 0.15:  # tracks end
            live = live[rng.random(live.size) < 0.8]
        if rng.random() < 0.2:  # new ones (ascending ids, as the tracker's), recorded on their own
            born = np.arange(next_id, next_id + int(rng.integers(1, 4)), dtype=np.int64)
            next_id += born.size
            c = rng.uniform(-5, 5, (born.size, 2))
            new.observe(stamp, born, np.ones(born.size, bool), c)
            old.observe(stamp, born, np.ones(born.size, bool), c)
            live = np.concatenate([live, born])
        for name in ("_ids", "_t", "_xy", "_head"):
            assert _bits(getattr(new, name), getattr(old, name)), name
    assert n_tight > 100


def test_union_is_numpys():
    rng = np.random.default_rng(3)
    for _ in range(200):
        a = np.unique(rng.integers(0, 40, int(rng.integers(0, 12))))
        b = np.unique(rng.integers(0, 40, int(rng.integers(0, 12))))
        assert np.array_equal(_union_kernel(a.astype(np.int64), b.astype(np.int64)), np.union1d(a, b))
