"""Session 16 (helper SPEED2): the cluster enumeration's references take libm's ``exp`` / ``log``
(``association.exp_libm``, ``log_libm``) instead of numpy's, whose SIMD loops differ in the last bit
on AVX-512 CPUs; so the compiled cluster solution inside the one association call is the
reference's on every CPU and runs everywhere.

- bit for bit: ``exp_libm`` / ``log_libm`` are the compiled kernels' ``math.exp`` / ``math.log``;
  the front end over a crowded log with the clusters solved inside the call equals the two-call
  path (``SampleJPDA._solve_compiled`` False) and the one-cluster-at-a-time loop;
- old (numpy's ``exp`` / ``log``, the path until session 16) against new on that log: the same
  tracks and observations (which returns, which track, Redetected), the continuous outputs to
  1e-9 (here they differ only in the last bits of some clusters' marginals), and identical
  wherever numpy's functions are libm's.
"""

from __future__ import annotations

import numpy as np
import pytest

import trackstamp.tracking.association as asc
import trackstamp.tracking.centroid_noise as cn
from tests.tracking.front_end_dump import front_end_dump
from trackstamp.tracking.association import SampleJPDA


def _bits(a, b) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


def test_libm_helpers_are_the_compiled_functions():
    rng = np.random.default_rng(160)
    x = np.concatenate([rng.uniform(-745.0, 0.0, 20000), -rng.exponential(3.0, 5000), [0.0, -0.0, -np.inf, np.nan]])
    y = np.concatenate([10.0 ** rng.uniform(-300.0, 300.0, 20000), rng.uniform(0.0, 10.0, 5000), [1.0, 0.1]])
    ex, lg = np.empty_like(x), np.empty_like(y)
    asc._exp_log_rows(x, y, ex, lg)  # math.exp / math.log compiled, as in every kernel
    assert _bits(asc.exp_libm(x), ex) and _bits(asc.log_libm(y), lg)
    m = x[:24000].reshape(40, 600)[:, ::3]  # any shape and layout: element by element
    assert _bits(asc.exp_libm(m), ex[:24000].reshape(40, 600)[:, ::3].copy())
    assert asc._log_b(0.1) == float(lg[-1]) and asc._log_b(0.0) == -np.inf
    if not asc.NUMPY_EXP_LOG_EXACT:  # this CPU: numpy's exponentials are other values
        assert not _bits(np.exp(x), ex)


@pytest.fixture(scope="module")
def crowded_log(crowded_log_at):
    return crowded_log_at(47, 28)


def _solved_in_call(monkeypatch) -> dict:
    """Counts of the association calls that solved their clusters of three or more tracks inside."""
    n = {"solved": 0}
    kernel = asc._associate_solved_kernel

    def counted(*a):
        out = kernel(*a)
        n["solved"] += bool(out[0])
        return out

    monkeypatch.setattr(asc, "_associate_solved_kernel", counted)
    monkeypatch.setattr(cn, "_associate_solved_kernel", counted)
    return n


@pytest.mark.parametrize("pair_span_m", [0.0, 0.55])
def test_clusters_solved_in_the_call_equal_the_two_calls_on_a_stream(crowded_log, monkeypatch, pair_span_m):
    with monkeypatch.context() as mp:
        n = _solved_in_call(mp)
        fused = front_end_dump(crowded_log, pair_span_m)
    assert n["solved"] > 50
    assert sum(len(f) - 3 for f in fused[:-1]) > 1000
    with monkeypatch.context() as mp:
        mp.setattr(SampleJPDA, "_solve_compiled", False)
        two = front_end_dump(crowded_log, pair_span_m)
        mp.setattr(asc, "solve_clusters", asc.solve_clusters_loop)
        loop = front_end_dump(crowded_log, pair_span_m)
    assert fused == two == loop


def _numpy_exp_log(mp) -> None:
    """The path until session 16: numpy's ``exp`` / ``log`` in the enumeration, the clusters between
    two compiled calls (on AVX-512 CPUs, where ``NUMPY_EXP_LOG_EXACT`` is False)."""
    mp.setattr(asc, "exp_libm", np.exp)
    mp.setattr(asc, "log_libm", np.log)
    mp.setattr(asc, "_log_b", lambda b: float(np.log(b)) if b > 0 else -np.inf)
    mp.setattr(SampleJPDA, "_solve_compiled", False)


def test_old_numpy_functions_against_new_on_a_stream(crowded_log, monkeypatch):
    new = front_end_dump(crowded_log, 0.0)
    with monkeypatch.context() as mp:
        _numpy_exp_log(mp)
        old = front_end_dump(crowded_log, 0.0)
    assert len(new) == len(old) and new[-1] == old[-1]  # the finished tracks' summaries
    n_obs = 0
    for a, b in zip(new[:-1], old[:-1], strict=True):
        assert len(a) == len(b)
        for x, y in zip(a[:-3], b[:-3], strict=True):  # (track, returns, speed, Redetected, P)
            assert x[0] == y[0] and x[1] == y[1] and x[3] == y[3]
            assert abs(x[2] - y[2]) <= 1e-9 * max(1.0, abs(y[2])) and abs(x[4] - y[4]) <= 1e-9
            n_obs += 1
        for u, v in zip(a[-3:], b[-3:], strict=True):  # velocities, particles, weights
            fu, fv = np.frombuffer(u), np.frombuffer(v)
            assert fu.shape == fv.shape and np.allclose(fu, fv, rtol=1e-9, atol=1e-12, equal_nan=True)
    assert n_obs > 1000
    if asc.NUMPY_EXP_LOG_EXACT:
        assert new == old
