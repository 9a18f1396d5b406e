"""Session 8's compiled tracker paths (helper SPEED4) give the values of the numpy versions they
replace, bit for bit: MotionChains' look-up, append and motion test, the deleter's rules (b)/(c),
the k-th largest P(dynamic) rule, the step's bookkeeping after the HMM update and the initiator's
return tests on lazily mapped blocks. The numpy versions are kept here (or as the class's
``_append_numpy`` / ``_unpersistent_numpy``), and the whole tracker with them swapped in gives
every observation and track of the compiled one."""

import numpy as np
import pytest

from tests.tracking.test_speed2_exact import _bits
from trackstamp.config import PersistencyConfig, TrackerConfig
from trackstamp.records import Pose2D
from trackstamp.tracking import chains as ch
from trackstamp.tracking import tracker as trk
from trackstamp.tracking.chains import MotionChains
from trackstamp.tracking.deleter import PersistencyDeleter
from trackstamp.tracking.initiator import DynamicSegmentInitiator
from trackstamp.tracking.synthetic import make_scene
from trackstamp.tracking.tracker import Tracker


# --- the numpy versions (HEAD 382b0fc) ---------------------------------------------------------
def rows_numpy(owner, track_ids, row):
    """``_chain_rows_kernel``'s numpy version (a sorted search)."""
    order = np.argsort(owner, kind="stable")
    at = np.minimum(np.searchsorted(owner[order], track_ids), order.size - 1)
    hit = owner[order[at]] == track_ids
    row[hit] = order[at[hit]]


def follow_numpy(self, *args):
    """:meth:`MotionChains.follow` step by step, its look-up and append as numpy."""
    kernel, append = ch._chain_rows_kernel, MotionChains._append
    ch._chain_rows_kernel, MotionChains._append = rows_numpy, MotionChains._append_numpy
    try:
        return MotionChains._follow_general(self, *args)
    finally:
        ch._chain_rows_kernel, MotionChains._append = kernel, append



def moving_numpy(self, stamp_s, rows, points_base_m, base_T_odom):
    r = rows.size
    if r == 0:
        return np.zeros(0, dtype=bool)
    t = self.t[rows]
    valid = ~np.isnan(t)
    old = valid & (t <= stamp_s - self.window_s)
    has = old.any(axis=1) & (self.last_t[rows] == stamp_s)
    ref = np.argmax(np.where(old, t, -np.inf), axis=1)
    newest = np.argmax(np.where(valid, t, -np.inf), axis=1)
    ar = np.arange(r)
    p0, p1 = self.xy[rows, ref], self.xy[rows, newest]
    d = p1 - p0
    disp = np.hypot(d[:, 0], d[:, 1])
    ok = has & (disp >= self.min_displacement_m)
    if not ok.any():
        return ok
    u = d / np.maximum(disp, 1e-9)[:, None]
    rel = self.xy[rows] - p0[:, None]
    along = rel[..., 0] * u[:, None, 0] + rel[..., 1] * u[:, None, 1]
    perp = np.abs(rel[..., 0] * u[:, None, 1] - rel[..., 1] * u[:, None, 0])
    inside = valid & (t >= t[ar, ref][:, None])
    tol = self.line_tol_m
    bad = inside & ((perp > tol) | (along < -tol) | (along > disp[:, None] + tol))
    ok &= ~bad.any(axis=1)
    links = self.n_links[rows, newest] - self.n_links[rows, ref]
    scans = self.n_scans[rows, newest] - self.n_scans[rows, ref]
    ok &= links >= self.min_fill * np.maximum(scans, 1)
    ok &= self.radius[rows] <= self.max_radius_m
    k = np.flatnonzero(ok)
    if k.size:
        ok[k] = ch.vacated(base_T_odom.apply(p0[k]), points_base_m, self.vacated_m)
    return ok


def kth_numpy(values, bounds, k, threshold):
    counts = np.diff(bounds)
    starts = bounds[:-1]
    q = np.minimum(k, counts)
    nan = np.isnan(values)
    high = (values >= threshold) | nan
    ok = np.add.reduceat(high.astype(np.int64), starts) >= q
    if nan.any():
        ok &= np.add.reduceat(nan.astype(np.int64), starts) < q
    return ok


def after_update_numpy(stamp, min_age, p_delete, has_m, updated, radius_best, speed, p, t_start, n_steps,
                       t_last_step, p_max, low_since, t_last_update, n_scans, extent, max_speed):
    n_steps += 1
    t_last_step[:] = stamp
    enough = (stamp - t_start) >= min_age
    p_max[:] = np.where(enough, np.maximum(p_max, p), p_max)
    low = p < p_delete
    low_since[:] = np.where(low, np.where(np.isnan(low_since), stamp, low_since), np.nan)
    t_last_update[updated] = stamp
    n_scans[updated] += 1
    if has_m:
        extent[:] = np.where(updated, np.maximum(0.95 * extent, radius_best), extent)
    est = updated & enough
    max_speed[est] = np.maximum(max_speed[est], speed[est])


def select_numpy(self, centroids, mean_pdyn, counts, beta_sum, pos, ext, points_m, *rest):
    """The initiator on a list of the blocks, each mapped as the whole scan was (the numpy path)."""
    if isinstance(points_m, trk._Blocks) and points_m.pose is not None:
        whole = points_m.pose.apply(points_m.array)
        points_m = [whole[points_m.bounds[j]:points_m.bounds[j + 1]] for j in range(len(points_m))]
    return _SELECT(self, centroids, mean_pdyn, counts, beta_sum, pos, ext, points_m, *rest)


_SELECT = DynamicSegmentInitiator.select


# --- MotionChains' kernels ---------------------------------------------------------------------
def _chain_pair(rng):
    """Two equal MotionChains (compiled, numpy) with random live chains."""
    kw = dict(window_s=float(rng.choice([0.3, 1.0])), min_displacement_m=float(rng.choice([0.0, 0.2, 0.5])),
              line_tol_m=float(rng.choice([0.1, 0.3, 5.0])), min_fill=float(rng.choice([0.0, 0.6])),
              vacated_m=0.3, max_radius_m=float(rng.choice([0.5, np.inf])), slots=int(rng.choice([3, 6, 12])))
    return MotionChains(**kw), MotionChains(**kw)


def _same_chains(a: MotionChains, b: MotionChains) -> None:
    for name in ("owner", "t", "xy", "n_links", "n_scans", "last_t", "radius", "links", "scans"):
        assert _bits(getattr(a, name), getattr(b, name)), name


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_chains_follow_and_moving_equal_numpy(seed):
    """Tracks walking (steady or jittering), appearing and ending; scans at 37.5 Hz with repeated
    stamps (the append's tie path), skipped updates: every chain array after every follow, and
    every motion verdict, equal the numpy version's."""
    rng = np.random.default_rng(seed)
    n_moving = n_tie = 0
    for _ in range(25):
        a, b = _chain_pair(rng)
        ids = np.arange(int(rng.integers(1, 12)))
        next_id = ids.size
        pos = rng.uniform(-10, 10, size=(ids.size, 2))
        vel = rng.normal(scale=1.0, size=(ids.size, 2)) * (rng.random((ids.size, 1)) < 0.7)
        stamp = 0.0
        pts = rng.uniform(-15, 15, size=(200, 2))
        for _ in range(90):
            if rng.random() > 0.05:
                stamp += 1 / 37.5
            else:
                n_tie += 1
            dt = 1 / 37.5
            a.tick(dt)
            b.tick(dt)
            pos = pos + vel * dt + rng.normal(scale=rng.choice([0.005, 0.1]), size=pos.shape)
            updated = rng.random(ids.size) < 0.8
            radius = rng.uniform(0.05, 0.8, size=ids.size)
            ra = a.follow(stamp, ids, updated, pos, radius)
            rb = follow_numpy(b, stamp, ids, updated, pos, radius)
            assert _bits(ra, rb)
            _same_chains(a, b)
            rows = ra[updated & (ra >= 0)]
            pose = Pose2D(*rng.normal(size=3))
            ma = a.moving(stamp, rows, pts, pose)
            mb = moving_numpy(b, stamp, rows, pts, pose)
            assert _bits(ma, mb)
            n_moving += int(ma.sum())
            if rng.random() < 0.1:  # tracks end, new ones start
                keep = rng.random(ids.size) < 0.7
                ids, pos, vel = ids[keep], pos[keep], vel[keep]
                n_new = int(rng.integers(0, 3))
                ids = np.concatenate([ids, np.arange(next_id, next_id + n_new)])
                next_id += n_new
                pos = np.concatenate([pos, rng.uniform(-10, 10, size=(n_new, 2))])
                vel = np.concatenate([vel, rng.normal(size=(n_new, 2))])
                a.release(ids)
                b.release(ids)
                _same_chains(a, b)
    assert n_moving > 20 and n_tie > 20  # both verdicts and the tie path are exercised


def test_chain_append_kernel_refuses_a_tie():
    """A repeated stamp ties a chain's newest slot: the kernel changes nothing and says so."""
    c = MotionChains(window_s=0.1, slots=3)
    c._new(1.0, np.zeros((1, 2)), np.zeros(1), np.array([7]))
    c.t[0, 1] = 1.0
    before = c.t.copy()
    assert not ch._chain_append_kernel(np.array([0]), np.ones((1, 2)), np.ones(1), 2.0, 0.05, c.t, c.xy,
                                        c.n_links, c.n_scans, c.last_t, c.radius, c.links, c.scans)
    assert _bits(c.t, before)


# --- the other kernels -------------------------------------------------------------------------
def test_kth_largest_at_least_equals_numpy():
    rng = np.random.default_rng(5)
    for _ in range(500):
        counts = rng.integers(1, 12, size=int(rng.integers(1, 20)))
        bounds = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        v = rng.random(bounds[-1])
        if rng.random() < 0.3:
            v[rng.random(v.size) < 0.2] = np.nan
        k, thr = int(rng.integers(1, 5)), float(rng.choice([0.3, 0.7, 0.95]))
        assert _bits(trk.kth_largest_at_least(v, bounds, k, thr), kth_numpy(v, bounds, k, thr))


def test_unpersistent_equals_numpy():
    """Rules (b)/(c) with every option combination, NaN low-since stamps, ties at the limits."""
    rng = np.random.default_rng(9)
    for _ in range(400):
        d = PersistencyDeleter(p_delete=0.05, min_age_s=float(rng.choice([1.0, 1.56])),
                               max_unpersistent_s=1.0, static_speed_mps=float(rng.choice([0.0, 0.5])),
                               max_unpersistent_moving_s=5.0, min_age_static_s=float(rng.choice([1.0, 3.0])),
                               min_age_max_extent_m=float(rng.choice([0.7, np.inf])))
        t = int(rng.integers(0, 20))
        stamp = 10.0
        t_start = stamp - rng.choice([0.5, 1.0, 1.56, 3.0, 6.0], size=t)
        p = rng.choice([0.01, 0.05, 0.5], size=t)
        ever = rng.random(t) < 0.5
        low_since = np.where(rng.random(t) < 0.3, np.nan, stamp - rng.choice([0.5, 1.0, 5.0, 7.0], size=t))
        speed = rng.choice([0.0, 0.5, 2.0], size=t)
        ext = rng.choice([0.3, 0.7, 2.0], size=t)
        for args in ((speed, ext), (speed, None), (None, None)):
            got = d.unpersistent(stamp, t_start, p, ever, low_since, *args)
            assert _bits(got, d._unpersistent_numpy(stamp, t_start, p, ever, low_since, *args))


def test_after_update_kernel_equals_numpy():
    rng = np.random.default_rng(4)
    for _ in range(300):
        t = int(rng.integers(0, 15))
        stamp = 5.0
        arrays = dict(
            updated=rng.random(t) < 0.6, radius_best=rng.uniform(0, 1, t), speed=rng.uniform(0, 3, t),
            p=rng.choice([0.01, 0.05, 0.5, 0.9], t), t_start=stamp - rng.choice([0.5, 1.56, 3.0], t),
            n_steps=rng.integers(0, 50, t), t_last_step=rng.uniform(0, 5, t), p_max=rng.uniform(0, 1, t),
            low_since=np.where(rng.random(t) < 0.5, np.nan, 4.0), t_last_update=rng.uniform(0, 5, t),
            n_scans=rng.integers(0, 50, t), extent=rng.uniform(0, 1, t), max_speed=rng.uniform(0, 3, t))
        if t:
            arrays["radius_best"][0] = np.nan
        has_m = bool(rng.random() < 0.8)
        a = {k: v.copy() for k, v in arrays.items()}
        b = {k: v.copy() for k, v in arrays.items()}
        names = ("updated", "radius_best", "speed", "p", "t_start", "n_steps", "t_last_step", "p_max",
                 "low_since", "t_last_update", "n_scans", "extent", "max_speed")
        trk._after_update_kernel(stamp, 1.56, 0.05, has_m, *(a[n] for n in names))
        after_update_numpy(stamp, 1.56, 0.05, has_m, *(b[n] for n in names))
        for n in names:
            assert _bits(a[n], b[n]), n


def test_initiator_blocks_equal_the_mapped_lists():
    """The compiled return tests on lazily mapped blocks select what the list path selects."""
    rng = np.random.default_rng(13)
    n_new = 0
    for _ in range(300):
        init = DynamicSegmentInitiator(exclusion_m=float(rng.choice([0.3, 0.8])), min_points=int(rng.integers(1, 4)))
        counts = rng.integers(1, 6, size=int(rng.integers(1, 25)))
        bounds = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        pts = rng.uniform(0, 8, size=(bounds[-1], 2))
        pose = Pose2D(*rng.normal(size=3))
        blocks = trk._Blocks(pts, bounds, pose)
        m = counts.size
        cent = pose.apply(np.array([pts[a:b].mean(axis=0) for a, b in zip(bounds[:-1], bounds[1:], strict=True)]))
        args = (cent, rng.uniform(0.4, 1, m), counts, rng.uniform(0, 0.2, m), pose.apply(rng.uniform(0, 8, (3, 2))),
                rng.uniform(0, 1, 3))
        got = init.select(*args, blocks)
        want = select_numpy(init, *args, blocks)
        assert _bits(got, want)
        n_new += got.size
    assert n_new > 100


# --- the whole tracker -------------------------------------------------------------------------
def _run(scene, cfg):
    tr = Tracker.from_config(cfg, PersistencyConfig())
    out = []
    for s in scene.scans:
        obs = tr.step(s.stamp_s, s.segments, s.odom_T_base)
        out.append([(o.track_id, o.segment.points_base_m.tobytes(), o.speed_mps, o.redetected, o.persistency)
                    for o in obs] + [tr._particles.tobytes(), tr._weights.tobytes(), tr._p.tobytes()])
    return out, tr.finish()


@pytest.mark.parametrize("over", [{}, {"revive_s": 2.0}])
def test_tracker_equals_the_numpy_paths(monkeypatch, over):
    """A crowd on a moving ego (default config; with revivals): every observation, particle,
    weight, P(Persistent) and track summary equal those with the numpy versions swapped in."""
    scene = make_scene(n_targets=14, duration_s=4.0, seed=808, ego_speed_mps=1.0)
    cfg = TrackerConfig(**over)
    assert cfg.chain_redetect_all
    new = _run(scene, cfg)
    monkeypatch.setattr(MotionChains, "follow", follow_numpy)
    monkeypatch.setattr(MotionChains, "moving", moving_numpy)
    monkeypatch.setattr(trk, "kth_largest_at_least", kth_numpy)
    monkeypatch.setattr(trk, "_after_update_kernel", after_update_numpy)
    monkeypatch.setattr(PersistencyDeleter, "unpersistent", PersistencyDeleter._unpersistent_numpy)
    monkeypatch.setattr(DynamicSegmentInitiator, "select", select_numpy)
    old = _run(scene, cfg)
    assert sum(len(o) - 3 for o in new[0]) > 100
    assert new == old
