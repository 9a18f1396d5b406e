"""Session 19 (helper SPEED6): the particle likelihoods' exponential is ``association.exp_nonpositive``
(straight-line arithmetic LLVM vectorises) instead of libm's ``math.exp``: not bit for bit, so
these tests bound its error against libm's and check the likelihood kernel against numpy's formula."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from trackstamp.tracking import association as asc


@njit(cache=False)
def _fast_rows(x, out):  # pragma: no cover - compiled
    for i in range(x.shape[0]):
        out[i] = asc.exp_nonpositive(x[i])


@njit(cache=False)
def _libm_rows(x, out):  # pragma: no cover - compiled
    for i in range(x.shape[0]):
        out[i] = math.exp(x[i])


def _both(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    a, b = np.empty_like(x), np.empty_like(x)
    _libm_rows(x, a)
    _fast_rows(x, b)
    return a, b


def test_exp_nonpositive_within_two_ulp_of_libm():
    rng = np.random.default_rng(19)
    x = np.concatenate([-rng.exponential(4.0, 100_000), -rng.uniform(0.0, 708.0, 100_000),
                        -np.linspace(0.0, 1.0, 10_001), [0.0, -0.0, -1e-300, -5e-324, -708.0]])
    a, b = _both(x)
    ulp = np.spacing(a)
    assert np.all(np.abs(b - a) <= 2.0 * ulp)
    assert b[-5] == 1.0 and b[-4] == 1.0 and b[-3] == 1.0  # exp(0), exp(-0), exp(-1e-300)
    assert (a == b).mean() > 0.5  # mostly the same double, not merely close


def test_exp_nonpositive_is_zero_below_its_range_and_monotone():
    x = np.array([-708.0000001, -709.0, -745.2, -1e4, -np.inf])
    _, b = _both(x)
    assert np.all(b == 0.0)
    x = -np.linspace(0.0, 708.0, 200_001)  # decreasing x: non-increasing exp
    _, b = _both(x)
    assert np.all(np.diff(b) <= 0.0) and b[-1] > 0.0


def test_likelihoods_kernel_is_numpys_gaussian():
    """The (K, P) likelihoods (per-track sigma) equal numpy's Gaussian density to ~3e-15 relative (a few
    roundings each side; numpy's SIMD exp is not libm's either) where it is above 1e-300."""
    rng = np.random.default_rng(7)
    t, p, m = 9, 200, 13
    particles = rng.normal(0.0, 1.5, (t, p, 5))
    centroids = rng.normal(0.0, 1.5, (m, 2))
    ti, sj = np.nonzero(rng.random((t, m)) < 0.5)
    sig2 = rng.uniform(0.01, 0.0625, t)
    got = asc._likelihoods_rows_kernel(particles, centroids, ti, sj, sig2, 2.0 * np.pi * sig2)
    d = particles[ti, :, :2] - centroids[sj][:, None, :]
    want = np.exp(-0.5 * (d ** 2).sum(axis=2) / sig2[ti][:, None]) / (2.0 * np.pi * sig2[ti][:, None])
    ok = want > 1e-300
    assert ok.mean() > 0.5
    assert np.allclose(got[ok], want[ok], rtol=3.2e-15, atol=0.0)
    assert np.all(got[~ok] <= 1e-300)
