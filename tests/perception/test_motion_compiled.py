"""The motion detector's compiled kernels against the numpy versions, bit for bit.

The free-space test and the vacated-gap search are compiled (``_forward_evidence``,
``_vacated_kernel``); they must give exactly the numpy functions' values (same roundings, the
same beam for every bearing, the same sums), on random scans with no-return holes, ego motion,
partial and full-circle fields of view, and through the whole detector.
"""

from __future__ import annotations

import numpy as np
import pytest

from trackstamp.perception import motion
from trackstamp.perception.motion import MotionDetector, vacated_gaps, valid_returns
from trackstamp.records import LaserScan, Pose2D

_LOG_ODDS = (1.0986122886681098, -0.4054651081081643, 0.4054651081081645)  # logit 0.75, 0.4, 0.6


def _scan(rng: np.random.Generator, n: int, full: bool, stamp_s: float = 0.0) -> LaserScan:
    """Ranges 0.2-40 m with runs of no-returns, beams over 180 deg or the full circle."""
    r = rng.uniform(0.2, 40.0, n)
    r[rng.random(n) < 0.2] = np.inf
    r[rng.integers(0, n, 3)] = rng.uniform(0.05, 0.15, 3)  # below range_min: unseen
    inc = 2 * np.pi / n if full else np.pi / (n - 1)
    return LaserScan(stamp_s, -np.pi if full else -np.pi / 2, inc, r, range_min_m=0.1, range_max_m=30.0)


def _poses(rng: np.random.Generator, n_ref: int) -> list[tuple[float, float, float]]:
    """prev_T_cur rows: a few cm to a metre and up to 0.4 rad (some headings near +-pi)."""
    out = []
    for _ in range(n_ref):
        yaw = rng.uniform(-0.4, 0.4) if rng.random() < 0.8 else np.pi - rng.uniform(0, 0.05)
        out.append((rng.uniform(-1, 1), rng.uniform(-1, 1), yaw))
    return out


def _tables(scans: list[LaserScan], w: int):
    return [motion._beam_table(motion.window_ranges(sc, w, 30.0), 0.03, 0.01) for sc in scans]


@pytest.mark.parametrize("full", [False, True])
@pytest.mark.parametrize("n_ref", [1, 3, 4])
def test_forward_evidence_matches_numpy(full, n_ref):
    rng = np.random.default_rng(40 + n_ref + 10 * full)
    n_seen = n_unseen = 0
    for trial in range(15):
        n = int(rng.choice([181, 361, 720]))
        cur = _scan(rng, n, full)
        pts, _ = valid_returns(cur)
        prev = [_scan(rng, n, full) for _ in range(n_ref)]
        poses = _poses(rng, n_ref)
        tables = _tables(prev, 1)
        margin = 0.3 if trial % 2 else (0.3 + 1.5 * np.abs([p[2] for p in poses]))[:, None]
        test, total = motion._forward_evidence(pts, poses, prev, margin, tables, 0.03, 0.01, _LOG_ODDS, 0.2)
        ref = motion._forward_test(pts, poses, prev, free_margin_m=margin, range_sigma_m=0.03,
                                   range_sigma_fraction=0.01, neighbour_beams=1, no_return_range_m=30.0,
                                   tables=tables)
        seen = ref[0]
        assert np.array_equal(test[0], seen) and np.array_equal(test[4], ref[4])
        for k in (1, 2, 3):  # the probabilities are meaningful where seen
            assert np.array_equal(test[k][seen], ref[k][seen])
        ref_total = np.full(pts.shape[0], 0.2)
        ref_total += motion._free_space_from_test(ref, *_LOG_ODDS).sum(axis=0)
        assert np.array_equal(total, ref_total)
        n_seen += int(seen.sum())
        n_unseen += int((~seen).sum())
    assert n_seen > 0 and n_unseen > 0  # both branches exercised


@pytest.mark.parametrize("full", [False, True])
@pytest.mark.parametrize("w", [0, 1, 2])
def test_vacated_gaps_matches_numpy(full, w):
    """The compiled path (every earlier return may count) against the numpy path, reached by
    passing an all-True ``prev_front_ok``."""
    rng = np.random.default_rng(60 + w + 10 * full)
    n_found = 0
    for _ in range(15):
        n = int(rng.choice([181, 361]))
        cur = _scan(rng, n, full)
        _, beams = valid_returns(cur)
        n_ref = int(rng.integers(1, 5))
        prev_pts = [valid_returns(_scan(rng, n, full))[0] for _ in range(n_ref)]
        poses = _poses(rng, n_ref)
        a = vacated_gaps(cur, beams, poses, prev_pts, [None] * n_ref, free_margin_m=0.3, neighbour_beams=w)
        b = vacated_gaps(cur, beams, poses, prev_pts, [np.ones(p.shape[0], bool) for p in prev_pts],
                         free_margin_m=0.3, neighbour_beams=w)
        assert np.array_equal(a, b)
        n_found += int(np.isfinite(a).sum())
    assert n_found > 0


def test_detector_matches_numpy_path(monkeypatch):
    """A whole sequence through ``MotionDetector.update``: the compiled and the numpy paths
    give the same P(dynamic) at every scan."""
    rng = np.random.default_rng(70)
    n = 361
    base = rng.uniform(3, 25, n)
    base[rng.random(n) < 0.1] = np.inf
    scans, poses = [], []
    for k in range(40):
        r = base.copy()
        lo = 100 + 2 * k  # an object crossing the beams
        r[lo:lo + 8] = 6.0 - 0.02 * k
        r[rng.random(n) < 0.03] = np.inf
        scans.append(LaserScan(k / 37.5, -np.pi / 2, np.pi / (n - 1), r, range_min_m=0.05, range_max_m=30.0))
        poses.append(Pose2D(0.02 * k, 0.01 * k, 0.005 * k))

    def run() -> list[np.ndarray]:
        det = MotionDetector()
        return [det.update(sc, p) for sc, p in zip(scans, poses, strict=True)]

    compiled = run()
    numpy_vacated = motion.vacated_gaps

    def vacated_numpy(cur, beams, prev_T_curs, prev_pts, front_ok, **kw):
        ok = [np.ones(p.shape[0], bool) if f is None else f for p, f in zip(prev_pts, front_ok, strict=True)]
        return numpy_vacated(cur, beams, prev_T_curs, prev_pts, ok, **kw)

    monkeypatch.setattr(motion, "_one_geometry", lambda scans: False)
    monkeypatch.setattr(motion, "vacated_gaps", vacated_numpy)
    reference = run()
    assert all(np.array_equal(a, b) for a, b in zip(compiled, reference, strict=True))
    assert max(float(p.max()) for p in compiled) > 0.9  # the crossing object was found


@pytest.mark.parametrize("k", [1, 3, 5])
def test_pool_chains_matches_numpy(k):
    """Chains of returns along a random walk with gaps, log-odds around the threshold."""
    rng = np.random.default_rng(80 + k)
    n_lifted = 0
    for _ in range(30):
        n = int(rng.integers(0, 300))
        steps = rng.normal(0, 0.12, (n, 2)) + (rng.random((n, 1)) < 0.1) * rng.normal(0, 2, (n, 2))
        pts = np.cumsum(steps, axis=0)
        lo = rng.normal(0.5, 1.5, n)
        a = motion.pool_chains(pts, lo, k=k, gap_m=0.3, min_log_odds=0.85)
        b = _pool_chains_numpy(pts, lo, k=k, gap_m=0.3, min_log_odds=0.85)
        assert np.array_equal(a, b)
        n_lifted += int(np.sum(a > lo))
    assert n_lifted > 0


def test_receding_log_odds_matches_numpy():
    """Gaps along one speed (accepted), off it (rejected), vetoed by a static sighting."""
    rng = np.random.default_rng(90)
    kw = dict(log_odds_recede=0.847, max_object_speed_mps=15.0, free_margin_m=0.3, recede_tolerance_m=0.1,
              recede_tolerance_fraction=0.05)
    n_accepted = 0
    for _ in range(40):
        n_ref, n = int(rng.integers(1, 5)), int(rng.integers(0, 200))
        lags = np.sort(rng.uniform(0.1, 0.9, n_ref))
        speed = rng.uniform(0.5, 6.0, n)
        gaps = speed[None, :] * lags[:, None] + rng.normal(0, 0.05, (n_ref, n)) * (rng.random((n_ref, n)) < 0.5)
        gaps[rng.random((n_ref, n)) < 0.2] = np.inf
        seen = rng.random((n_ref, n)) < 0.9
        p_occl, p_same = rng.random((n_ref, n)), rng.random((n_ref, n)) * 0.6
        for m in (1, 2):
            a = motion.receding_log_odds(gaps, lags, seen, p_occl, p_same, min_receding_scans=m, **kw)
            b = _receding_log_odds_numpy(gaps, lags, seen, p_occl, p_same, min_receding_scans=m, **kw)
            assert np.array_equal(a, b)
            n_accepted += int(np.count_nonzero(a))
    assert n_accepted > 0

@pytest.mark.parametrize("full", [False, True])
@pytest.mark.parametrize("w", [0, 1, 3])
def test_scan_kernel_matches_numpy(full, w):
    """Per-scan tables (window minima, all-no-return windows, beam table, mixed pixels) on
    random scans, also shorter than the window and empty."""
    rng = np.random.default_rng(100 + w + 10 * full)
    for n in [0, 1, 2, 3, 5, 7, 181, 361]:
        src = _scan(rng, max(n, 2), full)
        inc = 2 * np.pi / n if full and n else src.angle_increment_rad
        sc = LaserScan(0.0, src.angle_min_rad, inc, src.ranges_m[:n], range_max_m=30.0)
        r = sc.ranges_m
        is_full = bool(motion._is_full(n, inc)) if n else False
        ok, cur_min, r_win, nr_win, values, mixed = motion._scan_kernel(r, 30.0, w, is_full, 0.3, 0.03, 0.01)
        ref_ok = motion._returned(r)
        rr = np.where(ref_ok, r, 30.0)
        assert np.array_equal(ok, ref_ok)
        assert np.array_equal(cur_min, motion._sliding(rr, w, is_full, 0.0, np.minimum))
        ref_win = motion.window_ranges(sc, w, 30.0)
        assert np.array_equal(r_win, ref_win[0]) and np.array_equal(nr_win, ref_win[1])
        if n:
            assert np.array_equal(values, motion._beam_table(ref_win, 0.03, 0.01).values)
        assert np.array_equal(mixed, motion._mixed_beams(r, ref_ok, 0.3))


# --- the numpy versions the kernels replaced (the straightforward array code, kept as references) ---


def _pool_chains_numpy(points_m: np.ndarray, log_odds: np.ndarray, *, k: int, gap_m: float,
                       min_log_odds: float) -> np.ndarray:
    """:func:`pool_chains` in numpy array operations (the version before ``_pool_kernel``;
    the same values, the tests compare them)."""
    n = log_odds.shape[0]
    if k <= 0 or n < k:
        return log_odds
    d = points_m[1:] - points_m[:-1]
    d *= d
    new = np.empty(n, dtype=bool)
    new[0] = True
    np.greater_equal(d[:, 0] + d[:, 1], gap_m * gap_m, out=new[1:])
    chain = np.cumsum(new)
    chain -= 1
    n_conf = np.bincount(chain[log_odds > min_log_odds], minlength=int(chain[-1]) + 1)
    good = n_conf >= k  # the k-th largest exceeds min_log_odds
    if not good.any():
        return log_odds
    rows = np.flatnonzero(good[chain])
    sub_c, sub_l = chain[rows], log_odds[rows]
    order = np.lexsort((-sub_l, sub_c))  # by chain, then by decreasing log-odds
    first = np.searchsorted(sub_c, np.flatnonzero(good))
    kth = np.full(good.shape[0], -np.inf)
    kth[good] = sub_l[order[first + k - 1]]
    out = log_odds.copy()
    out[rows] = np.maximum(sub_l, kth[sub_c])
    return out


def _receding_log_odds_numpy(gaps_m: np.ndarray, lags_s: np.ndarray, seen: np.ndarray, p_occl: np.ndarray,
                             p_same: np.ndarray, *, log_odds_recede: float, max_object_speed_mps: float,
                             free_margin_m: float, recede_tolerance_m: float, recede_tolerance_fraction: float,
                             min_receding_scans: int = 2) -> np.ndarray:
    """:func:`receding_log_odds` in numpy array operations (the version before
    ``_receding_kernel``; the same values bit for bit, the tests compare them)."""
    lags = np.asarray(lags_s, dtype=np.float64)[:, None]
    g = np.where(np.isfinite(gaps_m), gaps_m, 0.0)
    sup = seen & np.isfinite(gaps_m) & (gaps_m > free_margin_m) & (gaps_m <= max_object_speed_mps * lags)
    n_sup = sup.sum(axis=0)
    w = np.where(sup, lags, 0.0)
    den = (w * w).sum(axis=0)
    v = np.where(den > 0, (w * g).sum(axis=0) / np.where(den > 0, den, 1.0), 0.0)
    resid = np.abs(g - v[None, :] * lags)
    fits = np.where(sup, resid <= recede_tolerance_m + recede_tolerance_fraction * g, True).all(axis=0)
    static_seen = (seen & (p_same > 0.5) & (v[None, :] * lags > free_margin_m + recede_tolerance_m)).any(axis=0)
    accept = (n_sup >= min_receding_scans) & fits & ~static_seen
    return np.where(accept, (np.where(sup, p_occl, 0.0)).sum(axis=0) * log_odds_recede, 0.0)
