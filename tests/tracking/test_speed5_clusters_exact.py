"""Session-15 speed work on the association (helper SPEED) that must not change a value, bit for bit:
``solve_clusters`` (every cluster of three or more tracks enumerated in one compiled call, the
exponentials of all their log weights one numpy call, the marginals one compiled call) against
``solve_clusters_loop`` (one cluster at a time: the path it replaces, kept as the reference), on
random clusters (cheap-JPDA fallbacks and clusters of more than 63 segments included) and in the
front end over a crowded log with ``tracker.pair_span_m`` 0 and 0.55. The path runs wherever the
clusters are not solved inside the one association call (a cheap-JPDA cluster; until session 16
also every AVX-512 CPU, ``association.NUMPY_EXP_LOG_EXACT`` False); ``SampleJPDA._solve_compiled`` is
turned off here so that it runs."""

from __future__ import annotations

import numpy as np
import pytest

import trackstamp.tracking.association as asc
from tests.tracking.front_end_dump import front_end_dump
from trackstamp.tracking.association import SampleJPDA


def _bits(a, b) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


def _random_clusters(rng, t: int, m: int, p_gate: float):
    gated = rng.random((t, m)) < p_gate
    g = np.where(gated, 10.0 ** rng.uniform(-6.0, 3.0, (t, m)), 0.0)
    beta, beta0, track_label, seg_label, rest = asc._closed_form_kernel(g, gated, 0.1, 20000)
    return g, beta, beta0, track_label, seg_label, rest


def test_solve_clusters_equals_the_loop():
    rng = np.random.default_rng(1515)
    seen = {"clusters": 0, "several": 0, "cheap": 0, "wide": 0}
    for k in range(300):
        wide = k % 50 == 0  # a cluster of more than 63 segments (the numpy matrix form)
        t, m = (4, 70) if wide else (int(rng.integers(3, 16)), int(rng.integers(2, 18)))
        g, beta, beta0, track_label, seg_label, rest = _random_clusters(rng, t, m, 0.9 if wide else
                                                                        float(rng.uniform(0.1, 0.5)))
        if rest.size == 0:
            continue
        max_events = int(rng.choice([20000, 20000, 30]))
        out = []
        for solve in (asc.solve_clusters, asc.solve_clusters_loop):
            b, b0, exact = beta.copy(), beta0.copy(), np.ones(t, dtype=bool)
            solve(g, track_label, seg_label, rest, 0.1, max_events, b, b0, exact)
            out.append((b, b0, exact))
        assert all(_bits(x, y) for x, y in zip(*out, strict=True)), k
        seen["clusters"] += 1
        seen["several"] += rest.size > 1
        seen["cheap"] += int((~out[0][2]).any())
        seen["wide"] += wide
    assert seen["clusters"] > 200 and min(seen.values()) > 3, seen


def test_exp_of_pieces_side_by_side():
    """The assumption the batched exponentials rest on: the ``exp`` of arrays side by side is the
    ``exp`` of each piece, bit for bit (numpy's SIMD loops and, since session 16, ``exp_libm``, the
    one solve_clusters takes)."""
    rng = np.random.default_rng(16)
    for _ in range(500):
        pieces = [rng.uniform(-700.0, 0.0, int(rng.integers(1, 200))) for _ in range(int(rng.integers(1, 6)))]
        ends = np.cumsum([0] + [q.size for q in pieces])
        for exp in (np.exp, asc.exp_libm):
            whole = exp(np.concatenate(pieces))
            assert all(_bits(whole[a:b], exp(q)) for q, a, b in zip(pieces, ends[:-1], ends[1:], strict=True))


@pytest.fixture(scope="module")
def crowded_log(tmp_path_factory):
    from trackstamp.bench.frontend import write_crowded_log

    log = tmp_path_factory.mktemp("speed5c") / "crowded"
    write_crowded_log(log, 4.0, seed=31, n_targets=28)
    return log


@pytest.mark.parametrize("pair_span_m", [0.0, 0.55])
def test_front_end_equals_the_loop(crowded_log, monkeypatch, pair_span_m):
    monkeypatch.setattr(SampleJPDA, "_solve_compiled", False)
    batched = asc.solve_clusters
    n = {"clusters": 0}

    def counted(g, track_label, seg_label, rest, *a):
        n["clusters"] += rest.size
        return batched(g, track_label, seg_label, rest, *a)

    monkeypatch.setattr(asc, "solve_clusters", counted)
    new = front_end_dump(crowded_log, pair_span_m)
    monkeypatch.setattr(asc, "solve_clusters", asc.solve_clusters_loop)
    old = front_end_dump(crowded_log, pair_span_m)
    assert n["clusters"] > 50  # clusters of three or more tracks were solved by the new path
    assert sum(len(f) - 3 for f in new[:-1]) > 1000
    assert new == old
