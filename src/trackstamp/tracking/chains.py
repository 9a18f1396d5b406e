"""A track's chain of the measurements that update it, and the chain's motion test
(``Tracker``'s ``chain_redetect_all``: a walker the motion detector rarely flags still moves
steadily along a line); :func:`vacated`, whether a place is seen empty now, serves it and the
tracker's own Redetected rule.

Compiled (numba, ``cache=True``): the chains' follow and motion test, the numpy versions' operations
in their order (``tests/tracking/test_speed4_exact.py`` keeps those and compares bit for bit).
Session 15 (helper SPEED): the motion test of small measurements is one compiled call
(``_moving_vacated_kernel``: per-chain tests, the reference points into base_link, ``vacated``;
``MotionChains._moving_small`` the step-by-step reference) and ``release``'s membership test
compiled (``_isin_kernel``): together ~3 % of the front end's samples on the bench's crowded log
(py-spy) before; bit for bit, ``tests/tracking/test_speed5_chains_exact.py``.
Session 22 (helper SPEED9): the tracker's follow, speed gate and motion test in one compiled call
(``follow_gate_moving``, ``speed_gate_moving`` after the follow's general path), and
``_vacated_kernel``'s cheap sure bounds (its docstring); bit for bit,
``tests/tracking/test_speed9_exact.py``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from trackstamp.records import Pose2D


def vacated(spots_base_m: np.ndarray, points_base_m: np.ndarray, radius_m: float) -> np.ndarray:
    """(K,) bool: no return of the scan lies within ``radius_m`` of spot k, and none lies in
    front of it on its bearing (seen from base_link's origin: within
    ``max(0.5 deg, radius_m / range)`` and nearer than its range minus ``radius_m``), i.e. the
    place a track was is seen empty, not hidden. Why: a static thing's segment centroid can
    slide (a wall's visible stretch as the ego moves, a bush seen from a new side), but its old
    place still returns the laser; a walking pedestrian's old place is empty. No-return beams are
    no returns, so they count as empty. ``spots_base_m`` (K, 2), ``points_base_m`` (N, 2)."""
    k = spots_base_m.shape[0]
    if k == 0 or points_base_m.shape[0] == 0:
        return np.ones(k, dtype=bool)
    if (isinstance(spots_base_m, np.ndarray) and isinstance(points_base_m, np.ndarray)
            and spots_base_m.dtype == np.float64 and points_base_m.dtype == np.float64
            and spots_base_m.ndim == 2 and points_base_m.ndim == 2):  # session 11: one compiled pass
        out = np.empty(k, dtype=bool)
        _vacated_kernel(spots_base_m, points_base_m, float(radius_m), out)
        return out
    return vacated_reference(spots_base_m, points_base_m, radius_m)


def vacated_reference(spots_base_m: np.ndarray, points_base_m: np.ndarray, radius_m: float) -> np.ndarray:
    """:func:`vacated` as array work ((K, N) distances and bearings): the reference of
    ``_vacated_kernel`` (``tests/tracking/test_trkfast_exact.py``)."""
    k = spots_base_m.shape[0]
    if k == 0 or points_base_m.shape[0] == 0:
        return np.ones(k, dtype=bool)
    diff = points_base_m[None] - spots_base_m[:, None]  # (K, N, 2)
    near = ((diff ** 2).sum(-1) < radius_m ** 2).any(axis=1)
    r_s = np.hypot(*spots_base_m.T)
    a_s = np.arctan2(spots_base_m[:, 1], spots_base_m[:, 0])
    r_p = np.hypot(*points_base_m.T)
    a_p = np.arctan2(points_base_m[:, 1], points_base_m[:, 0])
    da = np.abs((a_p[None] - a_s[:, None] + np.pi) % (2 * np.pi) - np.pi)
    half = np.maximum(np.radians(0.5), radius_m / np.maximum(r_s, radius_m))
    hidden = ((da < half[:, None]) & (r_p[None] < (r_s - radius_m)[:, None])).any(axis=1)
    return ~near & ~hidden


_HALF_DEG_RAD = float(np.radians(0.5))
_SURE_REL = 1e-12
"""``_vacated_kernel``'s relative margin on squared ranges: beyond it a return is surely not nearer (session 22)."""
_SURE_RAD = 1e-6
"""``_vacated_kernel``'s margin on bearings (rad): beyond it a return is surely off the spot's cone (session 22)."""


_CHAIN_ARRAYS = ("owner", "t", "xy", "n_links", "n_scans", "last_t", "radius", "links", "scans", "outline")
"""The per-chain arrays of :class:`MotionChains` (one row per chain)."""


@njit(cache=True)
def _compact_kernel(a, keep):  # pragma: no cover - compiled
    """Move the rows of ``a`` (n, r) that ``keep`` (n,) marks to its first rows, in order, in place
    (``a[keep]`` written into ``a``'s own first rows); returns how many were kept."""
    w = 0
    for i in range(a.shape[0]):
        if keep[i]:
            if w != i:
                for k in range(a.shape[1]):
                    a[w, k] = a[i, k]
            w += 1
    return w


@njit(cache=True, error_model="numpy")
def _vacated_kernel(spots, pts, radius, out):  # pragma: no cover - compiled
    """:func:`_vacated_core` with its cheap sure bounds (session 22)."""
    _vacated_core(spots, pts, radius, out, True)


@njit(cache=True, error_model="numpy")
def _vacated_kernel_reference(spots, pts, radius, out):  # pragma: no cover - compiled
    """:func:`_vacated_core` without the sure bounds: the kernel until session 22, its reference."""
    _vacated_core(spots, pts, radius, out, False)


@njit(cache=True, error_model="numpy")
def _vacated_core(spots, pts, radius, out, sure):  # pragma: no cover - compiled
    """:func:`vacated_reference`'s tests per spot, stopping at the first return near it or in
    front of it; a return's range and bearing computed when the tests need them (``np.hypot``,
    ``np.arctan2``, the wrap as ``np.remainder``: the reference's values, so its booleans).

    Session 22 (``sure``): where cheap bounds decide a return's two "in front" tests for sure, neither its
    ``hypot`` nor its ``arctan2`` nor the wrap runs: its squared range beyond ``front^2 (1 +
    _SURE_REL)`` (then its range is not below ``front``: the rounding of either side is ~1e-16
    relative), or, nearer, its angle to the spot's bearing (from their dot and cross products)
    wider than ``half + _SURE_RAD`` (then the wrapped bearing difference is not below ``half``:
    its rounding is ~1e-15 rad). Elsewhere (and for NaN, a return or spot at the origin, a
    half-width of 1.5 rad or more, and without ``sure``) the exact expressions run, so the booleans
    are the same either way (``tests/tracking/test_speed9_exact.py``). Most returns lie
    far off a spot's bearing and each took an ``arctan2`` and a float modulo: on the 688 recorded
    ``_moving_vacated_kernel`` calls of the bench's crowded log, against HEAD's in one process,
    warm, two runs: 5.1 -> 3.1 and 7.6 -> 4.0 us a call (~0.9 calls a scan)."""
    n = pts.shape[0]
    r2 = radius * radius
    two_pi = 2 * np.pi
    r_p = np.empty(n)
    a_p = np.empty(n)
    q2 = np.empty(n)
    have_r = np.zeros(n, dtype=np.bool_)
    have_a = np.zeros(n, dtype=np.bool_)
    for i in range(n):
        q2[i] = pts[i, 0] * pts[i, 0] + pts[i, 1] * pts[i, 1]
    for k in range(spots.shape[0]):
        sx, sy = spots[k, 0], spots[k, 1]
        r_s = np.hypot(sx, sy)
        a_s = np.arctan2(sy, sx)
        m = r_s if r_s >= radius or r_s != r_s else radius  # np.maximum (NaN wins)
        h = radius / m
        half = _HALF_DEG_RAD if _HALF_DEG_RAD >= h else h  # np.maximum (h NaN: NaN)
        front = r_s - radius
        far2 = front * front * (1.0 + _SURE_REL) if front > 0.0 else -1.0  # front <= 0 or NaN: never in front
        if not sure:
            far2 = np.inf  # no return is skipped by its range
        cone = sure and half + _SURE_RAD < 1.5 and r_s > 0.0  # (NaN: False)
        tan_h = math.tan(half + _SURE_RAD) if cone else 0.0
        free = True
        for i in range(n):
            dx = pts[i, 0] - sx
            dy = pts[i, 1] - sy
            if dx * dx + dy * dy < r2:
                free = False
                break
            if q2[i] > far2:  # surely not nearer than front
                continue
            if not have_r[i]:
                r_p[i] = np.hypot(pts[i, 0], pts[i, 1])
                have_r[i] = True
            if r_p[i] < front:
                if cone and q2[i] > 0.0:
                    dot = pts[i, 0] * sx + pts[i, 1] * sy
                    cross = abs(pts[i, 0] * sy - pts[i, 1] * sx)
                    if dot <= 0.0 or cross > dot * tan_h:  # surely wider than half off the spot's bearing
                        continue
                if not have_a[i]:
                    a_p[i] = np.arctan2(pts[i, 1], pts[i, 0])
                    have_a[i] = True
                if abs((a_p[i] - a_s + np.pi) % two_pi - np.pi) < half:
                    free = False
                    break
        out[k] = free


@njit(cache=True, error_model="numpy")
def _chain_rows_kernel(owner, track_ids, row):  # pragma: no cover - compiled
    """:meth:`MotionChains.follow`'s look-up: ``row[i]`` = the chain whose owner is
    ``track_ids[i]`` (owners are unique: one chain per track), left -1 when none."""
    for i in range(track_ids.shape[0]):
        for c in range(owner.shape[0]):
            if owner[c] == track_ids[i]:
                row[i] = c
                break


@njit(cache=True, error_model="numpy")
def _chain_append_kernel(rows, xy_in, radius_in, stamp, spacing, t, xy, n_links, n_scans, last_t, radius,
                         links, scans):  # pragma: no cover - compiled
    """:meth:`MotionChains._append_numpy` in place, without its (R, slots) sort: the newest slot
    is the largest key (NaN slots -inf), the one before it the next largest value, the oldest
    the first smallest (``np.argmin``). Returns False, changing nothing, when a chain's largest
    key is tied (a repeated stamp): which slot numpy's argsort puts last then decides, and the
    caller takes the numpy path."""
    s = t.shape[1]
    ninf = -np.inf
    for q in range(rows.shape[0]):
        r = rows[q]
        top = ninf
        n_top = 0
        for k in range(s):
            v = t[r, k]
            key = v if v == v else ninf
            if key > top:
                top = key
                n_top = 1
            elif key == top:
                n_top += 1
        if n_top != 1:
            return False
    for q in range(rows.shape[0]):
        r = rows[q]
        top = ninf
        newest = 0
        low = np.inf
        oldest = 0
        for k in range(s):
            v = t[r, k]
            key = v if v == v else ninf
            if key > top or k == 0:
                top = key
                newest = k
            if key < low or k == 0:
                low = key
                oldest = k
        second = ninf
        for k in range(s):
            if k != newest:
                v = t[r, k]
                key = v if v == v else ninf
                if key > second:
                    second = key
        fresh = (t[r, newest] - second) >= spacing
        k = oldest if fresh else newest
        links[r] += 1
        t[r, k] = stamp
        xy[r, k, 0] = xy_in[q, 0]
        xy[r, k, 1] = xy_in[q, 1]
        n_links[r, k] = links[r]
        n_scans[r, k] = scans[r]
        last_t[r] = stamp
        radius[r] = radius_in[q]
    return True


@njit(cache=True, error_model="numpy")
def _chain_follow_kernel(owner, track_ids, updated, xy_in, radius_in, stamp, spacing, t, xy, n_links, n_scans,
                         last_t, radius, links, scans, row):  # pragma: no cover - compiled
    """:meth:`MotionChains.follow` in one call when every updated track has a chain: the look-up
    into ``row``, then ``_chain_append_kernel`` on the updated tracks' chains. Returns 0 when
    done, 1 when an updated track has no chain and 2 on a tie (``row`` written, the chains
    unchanged: the caller takes the general path)."""
    _chain_rows_kernel(owner, track_ids, row)
    n = 0
    for i in range(track_ids.shape[0]):
        if updated[i]:
            if row[i] < 0:
                return 1
            n += 1
    rows = np.empty(n, dtype=np.int64)
    sel_xy = np.empty((n, 2))
    sel_r = np.empty(n)
    q = 0
    for i in range(track_ids.shape[0]):
        if updated[i]:
            rows[q] = row[i]
            sel_xy[q, 0] = xy_in[i, 0]
            sel_xy[q, 1] = xy_in[i, 1]
            sel_r[q] = radius_in[i]
            q += 1
    if _chain_append_kernel(rows, sel_xy, sel_r, stamp, spacing, t, xy, n_links, n_scans, last_t, radius,
                            links, scans):
        return 0
    return 2


@njit(cache=True, error_model="numpy")
def _chain_moving_kernel(rows, stamp, old_before, min_disp, tol, min_fill, max_radius, t, xy, n_links, n_scans,
                         last_t, radius, ok, p0):  # pragma: no cover - compiled
    """:meth:`MotionChains.moving` before the vacated test, per chain in numpy's order of
    operations (first index of a maximum, as ``np.argmax``; ``np.hypot``; no fused
    multiply-adds), so the same verdicts and reference points ``p0`` (R, 2) bit for bit
    (``tests/tracking/test_speed4_exact.py``)."""
    s = t.shape[1]
    ninf = -np.inf
    for q in range(rows.shape[0]):
        r = rows[q]
        ref = 0
        best_old = ninf
        has_old = False
        newest = 0
        best = ninf
        for k in range(s):
            v = t[r, k]
            if v == v:
                if v > best:
                    best = v
                    newest = k
                if v <= old_before:
                    has_old = True
                    if v > best_old:
                        best_old = v
                        ref = k
        x0, y0 = xy[r, ref, 0], xy[r, ref, 1]
        p0[q, 0] = x0
        p0[q, 1] = y0
        ok[q] = False
        if not (has_old and last_t[r] == stamp):
            continue
        dx = xy[r, newest, 0] - x0
        dy = xy[r, newest, 1] - y0
        disp = np.hypot(dx, dy)
        if not disp >= min_disp:
            continue
        den = disp if disp >= 1e-9 else 1e-9
        ux, uy = dx / den, dy / den
        t_ref = t[r, ref]
        bad = False
        for k in range(s):
            v = t[r, k]
            if not (v == v and v >= t_ref):
                continue
            rx = xy[r, k, 0] - x0
            ry = xy[r, k, 1] - y0
            along = rx * ux + ry * uy
            perp = np.abs(rx * uy - ry * ux)
            if perp > tol or along < -tol or along > disp + tol:
                bad = True
                break
        if bad:
            continue
        n_l = n_links[r, newest] - n_links[r, ref]
        n_s = n_scans[r, newest] - n_scans[r, ref]
        if not n_l >= min_fill * (n_s if n_s > 1 else 1):
            continue
        ok[q] = radius[r] <= max_radius


@njit(cache=True, error_model="numpy")
def _moving_vacated_kernel(rows, stamp, old_before, min_disp, tol, min_fill, max_radius, t, xy, n_links, n_scans,
                           last_t, radius, c, s, tx, ty, pts, vacated_m):  # pragma: no cover - compiled
    """:meth:`MotionChains.moving`'s small-measurement test in one call (session 15): the per-chain
    tests (``_chain_moving_kernel``), the passing chains' reference points mapped into base_link
    as ``Pose2D.apply`` does (its cos ``c`` and sin ``s`` given, numpy's; ``c x - s y + tx``,
    ``s x + c y + ty``), then ``_vacated_kernel`` on them (every one vacated when the scan has no
    return, as :func:`vacated`): the step-by-step calls' values, so the same verdicts. Why: three
    calls, ``np.flatnonzero`` and ``Pose2D.apply``'s array work took ~2 % of the front end."""
    n = rows.shape[0]
    ok = np.empty(n, dtype=np.bool_)
    p0 = np.empty((n, 2))
    _chain_moving_kernel(rows, stamp, old_before, min_disp, tol, min_fill, max_radius, t, xy, n_links, n_scans,
                         last_t, radius, ok, p0)
    k = 0
    for q in range(n):
        k += ok[q]
    if k == 0 or pts.shape[0] == 0:
        return ok
    spots = np.empty((k, 2))
    idx = np.empty(k, dtype=np.int64)
    j = 0
    for q in range(n):
        if ok[q]:
            x, y = p0[q, 0], p0[q, 1]
            spots[j, 0] = c * x - s * y + tx
            spots[j, 1] = s * x + c * y + ty
            idx[j] = q
            j += 1
    free = np.empty(k, dtype=np.bool_)
    _vacated_kernel(spots, pts, vacated_m, free)
    for j in range(k):
        ok[idx[j]] = free[j]
    return ok


@njit(cache=True, error_model="numpy")
def _line_speed_kernel(rows, min_span, t, xy, out):  # pragma: no cover - compiled
    """Per track (``rows`` its chain row, -1: none) the speed of a least-squares line x(t), y(t)
    through its chain's samples, into ``out``: 0 where it has no chain, fewer than 3 samples or
    samples spanning less than ``min_span`` s (``MotionChains.line_speed``)."""
    s = t.shape[1]
    for q in range(rows.shape[0]):
        out[q] = 0.0
        r = rows[q]
        if r < 0:
            continue
        n = 0
        lo = np.inf
        hi = -np.inf
        st = sx = sy = 0.0
        for k in range(s):
            v = t[r, k]
            if v == v:
                n += 1
                lo = v if v < lo else lo
                hi = v if v > hi else hi
                st += v
                sx += xy[r, k, 0]
                sy += xy[r, k, 1]
        if n < 3 or not hi - lo >= min_span:
            continue
        tm, xm, ym = st / n, sx / n, sy / n
        stt = stx = sty = 0.0
        for k in range(s):
            v = t[r, k]
            if v == v:
                dt = v - tm
                stt += dt * dt
                stx += dt * (xy[r, k, 0] - xm)
                sty += dt * (xy[r, k, 1] - ym)
        if stt > 0:
            out[q] = np.sqrt(stx * stx + sty * sty) / stt


@njit(cache=True, error_model="numpy")
def _speed_gate_kernel(rows, min_span, t, xy, speed, radius_best, max_radius, updated, redetected, mean_pdyn, best,
                       min_speed, min_p_dynamic, chain_test):  # pragma: no cover - compiled
    """:meth:`MotionChains.speed_gate` in one call: (T,) ``max(speed, line speed)`` and, in place,
    ``chain_test`` also True for the updated, not Redetected small measurements (radius at most
    ``max_radius``) fast enough by it whose mean P(dynamic) reaches ``min_p_dynamic``."""
    n = rows.shape[0]
    line = np.empty(n)
    _line_speed_kernel(rows, min_span, t, xy, line)
    gate = np.empty(n)
    for i in range(n):
        v = speed[i]
        gate[i] = v if v != v or v >= line[i] else line[i]  # np.maximum (line speeds are never NaN)
        if (mean_pdyn.shape[0] and radius_best[i] <= max_radius and updated[i] and not redetected[i]
                and gate[i] >= min_speed and mean_pdyn[best[i]] >= min_p_dynamic):
            chain_test[i] = True
    return gate


@njit(cache=True, error_model="numpy")
def _speed_gate_moving_kernel(rows, min_span, t, xy, speed, radius_best, max_radius, updated, redetected, mean_pdyn,
                              best, min_speed, min_p_dynamic, chain_test, stamp, old_before, min_disp, tol, min_fill,
                              n_links, n_scans, last_t, radius, c, s, tx, ty, pts, vacated_m):  # pragma: no cover
    """:meth:`MotionChains.speed_gate_moving`: ``_speed_gate_kernel`` (the gate speeds returned,
    ``chain_test`` widened in place), then the motion test (``_moving_vacated_kernel``) of the
    tracks ``chain_test`` marks that have a chain (``rows`` >= 0), in track order, their
    ``redetected`` set True in place where their chain moves: the tracker's calls and indexing
    between them (``chain_test.nonzero()``, ``rows[k] >= 0``, ``redetected[k[ok]] = True``) on the
    same values."""
    gate = _speed_gate_kernel(rows, min_span, t, xy, speed, radius_best, max_radius, updated, redetected,
                              mean_pdyn, best, min_speed, min_p_dynamic, chain_test)
    n = rows.shape[0]
    k = 0
    for i in range(n):
        k += chain_test[i] and rows[i] >= 0
    if k:
        sel = np.empty(k, dtype=np.int64)
        rk = np.empty(k, dtype=np.int64)
        j = 0
        for i in range(n):
            if chain_test[i] and rows[i] >= 0:
                sel[j] = i
                rk[j] = rows[i]
                j += 1
        ok = _moving_vacated_kernel(rk, stamp, old_before, min_disp, tol, min_fill, max_radius, t, xy, n_links,
                                    n_scans, last_t, radius, c, s, tx, ty, pts, vacated_m)
        for j in range(k):
            if ok[j]:
                redetected[sel[j]] = True
    return gate


@njit(cache=True, error_model="numpy")
def _follow_gate_moving_kernel(owner, track_ids, updated, xy_in, radius_in, stamp, spacing, t, xy, n_links, n_scans,
                               last_t, radius, links, scans, row, min_span, speed, max_radius, redetected, mean_pdyn,
                               best, min_speed, min_p_dynamic, chain_test, old_before, min_disp, tol, min_fill, c, s,
                               tx, ty, pts, vacated_m, gate):  # pragma: no cover - compiled
    """:meth:`MotionChains.follow_gate_moving`: ``_chain_follow_kernel`` (``row`` written), and when it
    is done (0: every updated track has its chain, no tie) ``_speed_gate_moving_kernel`` (the gate
    speeds into ``gate``); returns the follow kernel's status (1, 2: the chains unchanged, nothing
    else done, as :meth:`MotionChains.follow` then takes its general path)."""
    status = _chain_follow_kernel(owner, track_ids, updated, xy_in, radius_in, stamp, spacing, t, xy, n_links,
                                  n_scans, last_t, radius, links, scans, row)
    if status != 0:
        return status
    g = _speed_gate_moving_kernel(row, min_span, t, xy, speed, radius_in, max_radius, updated, redetected, mean_pdyn,
                                  best, min_speed, min_p_dynamic, chain_test, stamp, old_before, min_disp, tol,
                                  min_fill, n_links, n_scans, last_t, radius, c, s, tx, ty, pts, vacated_m)
    gate[:] = g
    return 0


@njit(cache=True, error_model="numpy")
def _isin_kernel(a, b):  # pragma: no cover - compiled
    """``np.isin(a, b)`` of two 1-D int64 arrays (a few dozen chains and tracks: a loop, no sort)."""
    out = np.zeros(a.shape[0], dtype=np.bool_)
    for i in range(a.shape[0]):
        for j in range(b.shape[0]):
            if a[i] == b[j]:
                out[i] = True
                break
    return out


class MotionChains:
    """Each track's chain of the measurements that update it, and the chain's motion test: the
    evidence of a moving object that the motion detector rarely flags.

    Why: a walker heading away from the laser is flagged in about a third of the scans (its
    returns fall where it stood a moment ago), fewer than the paper's B needs, but its centroid
    moves steadily across many scans, which a static thing's does not: clutter jitters in place;
    a wall's or a half-occluded car's visible part slides as the ego moves, but then its old
    place still returns the laser.

    A chain holds up to ``slots`` samples (stamp, centroid) at least ``window_s / (slots - 2)``
    apart, the newest sample always overwritten by the latest update. A chain *moves*
    (:meth:`moving`) when its sample at least ``window_s`` old (the newest such) lies at least
    ``min_displacement_m`` from its newest, every sample between lies within ``line_tol_m`` of
    the line joining them and between them along it, it was updated in at least ``min_fill``
    of the scans of that span, its measurement's radius is at most ``max_radius_m`` and the old
    place is seen empty now (:func:`vacated`, radius ``vacated_m``). With ``large_max_radius_m >
    max_radius_m`` a larger measurement (a car) may move too: the same line test on its centroid,
    then, instead of the old centroid's place (inside the car, hidden behind its near side), at
    least ``outline_min_vacated`` (and ``outline_min_count``) of ``outline_points`` returns of the
    old measurement, kept by :meth:`keep_outlines`, seen empty now.

    Session 9 measurements. datmo overtakes, red car's box RMS over tracker seeds 0-3: chains on
    (shipped) 0.288 / 0.240 / 0.262 / 0.287 m (mean 0.269, coverage 71 %), off 0.218 / 0.260 /
    0.140 / 0.207 (0.206, 65 %). The chains do not give Redetected in the bad stretches: the RMS is
    the tracks' tails, the last 12-16 observations of a red-car track after its measurement has
    shrunk to 1-6 returns that drift 0.4 -> 1 m off the car (P falls in ~3 scans, then rule (c)
    waits max_unpersistent_s, 1 s = 13 scans at 12.8 Hz); with the chains the car's tracks are more
    and longer (more observations, more tails). max_unpersistent_s 0.5: overtakes 0.216 m mean
    (coverage 64 %), tuning MOTA 0.704 -> 0.699 (false positives -28 %, misses +6 %). Ending an
    established track of extent >= 0.8 m once P has been low 0.25 / 0.4 / 0.5 s and its
    measurement's radius is under 0.4 / 0.25 / 0.4 of its extent (the tail's shrink): overtakes
    0.212 / 0.266 / 0.254 m, tuning MOTA (campus 12 + crowded 12) 0.705 -> 0.694 / (all five)
    0.704 -> 0.704 / 0.697: not landed. Slow cars
    (< 1 m/s) on the tuning logs are missed mostly within 2 s after standing (no track: the stopped
    car's track ended, a new one waits for the detector), not while creeping with a track; keeping
    standing car-sized established tracks (deleter rule (c) held 4 / 10 s for extent >= 1 m)
    measured 0.704 -> 0.697 / 0.692, static clutter persistent 3.9 -> 5.1 %: not landed.

    Session 12 (helper WALK), not landed: a *walking* test of a chain, for the far walkers whose
    1-2 returns sit at the prior (``perception/motion.py``: most of the moving tracks that did not
    end persistent) and whose line test fails (the centroid of one leg swings by more than
    ``line_tol_m``: it passed in 17 % of such tracks' tries on crowded 5, 15 % for clutter). Over
    at least 0.8 s of samples, running means of three moving at 0.5-2.5 m/s net, net displacement
    >= 0.4 of the means' path, >= 20 % of the span's updates dynamic. Over the first 1.56 s of the
    tracks lasting that long (tracker seed 0, campus 12, crowded 5/12) it held for 14 of 34 moving
    tracks that did not end persistent and 7 of 290 static ones. Tracker replay, seeds 0/1, tuning
    logs, against 0.718 for the same seeds: as a reason for rule (b)'s long age (a walker-like track
    kept 8 s whatever its speed estimate and extent) 0.711, static clutter persistent 0.040 (campus
    12 0.759 -> 0.719, false positives 168 -> 259: slow cars kept); only for measurements of radius
    <= 0.5 m 0.716, clutter 0.032, moving persistent 0.811 (kept tracks do not get Redetected); as
    Y = Redetected (radius <= 0.5 m) 0.681, false positives 291 -> 666, clutter 0.066 (crowded 12
    0.115), moving persistent 0.837. Removed (and its tracker hooks).
    """

    def __init__(self, window_s: float = 1.0, min_displacement_m: float = 0.4, line_tol_m: float = 0.25,
                 min_fill: float = 0.6, vacated_m: float = 0.3, max_radius_m: float = 0.5,
                 slots: int = 12, large_max_radius_m: float = 0.0, outline_points: int = 8,
                 outline_min_vacated: float = 0.25, outline_min_count: int = 2) -> None:
        if slots < 3:
            raise ValueError(f"MotionChains: slots must be >= 3, got {slots}")
        if outline_points < 1:
            raise ValueError(f"MotionChains: outline_points must be >= 1, got {outline_points}")
        self.large_max_radius_m = large_max_radius_m
        self.outline_points = outline_points
        self.outline_min_vacated = outline_min_vacated
        self.outline_min_count = outline_min_count
        self.outline = np.zeros((0, slots, outline_points, 2))  # odom; NaN: none kept (a small measurement)
        self.window_s = window_s
        self.min_displacement_m = min_displacement_m
        self.line_tol_m = line_tol_m
        self.min_fill = min_fill
        self.vacated_m = vacated_m
        self.max_radius_m = max_radius_m
        self.slots = slots
        s = slots
        self.owner = np.zeros(0, dtype=np.int64)  # track id
        self.t = np.zeros((0, s))  # NaN: empty slot
        self.xy = np.zeros((0, s, 2))
        self.n_links = np.zeros((0, s), dtype=np.int64)  # links up to each sample (cumulative)
        self.n_scans = np.zeros((0, s), dtype=np.int64)  # scans seen up to each sample
        self.last_t = np.zeros(0)
        self.radius = np.zeros(0)
        self.links = np.zeros(0, dtype=np.int64)
        self.scans = np.zeros(0, dtype=np.int64)
        self._bases: dict[str, np.ndarray] = {}
        """Per array of ``_CHAIN_ARRAYS`` the buffer with spare rows whose first rows it is a view of
        (``_new``, ``_keep``)."""

    def __len__(self) -> int:
        return int(self.owner.size)

    def _keep(self, keep: np.ndarray) -> None:
        """Keep the chains ``keep`` (bool, one per chain), in order: the kept rows moved up in place
        in each array's buffer (``_compact_kernel``; the arrays stay views of their buffers' first
        rows), or indexed (``a[keep]``) for an array that is not such a view. The same values."""
        bases = self._bases
        for name in _CHAIN_ARRAYS:
            cur = getattr(self, name)
            base = bases.get(name)
            if base is not None and cur.base is base and cur.shape[0] <= base.shape[0]:
                n = cur.shape[0]
                m = _compact_kernel(base.reshape(base.shape[0], -1)[:n], keep)
                setattr(self, name, base[:m])
            else:
                setattr(self, name, cur[keep])

    def _new(self, stamp_s: float, xy: np.ndarray, radius: np.ndarray, owner: np.ndarray) -> None:
        """New chains, one per measurement (``xy`` (n, 2), ``radius`` (n,)) of tracks ``owner``
        (n,), their first sample at ``stamp_s``: written in the spare rows of each array's buffer
        (a buffer of twice the rows when too few are left), the arrays views of its first rows;
        the same values as the arrays concatenated with the new rows (session 21: ten
        concatenations copied every chain's rows, ~30 us a new track's first link)."""
        n0, n = len(self), xy.shape[0]
        n1 = n0 + n
        rows = {}
        for name in _CHAIN_ARRAYS:
            cur = getattr(self, name)
            base = self._bases.get(name)
            if base is None or cur.base is not base or base.shape[0] < n1 or cur.shape[0] != n0:
                base = np.empty((max(2 * n1, 16), *cur.shape[1:]), dtype=cur.dtype)
                base[:n0] = cur
                self._bases[name] = base
            setattr(self, name, base[:n1])
            rows[name] = base[n0:n1]
        rows["owner"][:] = owner
        r = rows["t"]
        r.fill(np.nan)
        r[:, 0] = stamp_s
        r = rows["xy"]
        r.fill(0.0)
        r[:, 0] = xy
        for name in ("n_links", "n_scans"):
            r = rows[name]
            r.fill(0)
            r[:, 0] = 1
        rows["last_t"].fill(stamp_s)
        rows["radius"][:] = radius
        rows["links"].fill(1)
        rows["scans"].fill(1)
        rows["outline"].fill(np.nan)

    def _new_reference(self, stamp_s: float, xy: np.ndarray, radius: np.ndarray, owner: np.ndarray) -> None:
        """:meth:`_new` as the arrays concatenated with the new rows (the reference, before session 21)."""
        n, s = xy.shape[0], self.slots
        t = np.full((n, s), np.nan)
        t[:, 0] = stamp_s
        hxy = np.zeros((n, s, 2))
        hxy[:, 0] = xy
        ones = np.zeros((n, s), dtype=np.int64)
        ones[:, 0] = 1
        self.owner = np.concatenate([self.owner, owner.astype(np.int64)])
        self.t = np.concatenate([self.t, t])
        self.xy = np.concatenate([self.xy, hxy])
        self.n_links = np.concatenate([self.n_links, ones])
        self.n_scans = np.concatenate([self.n_scans, ones.copy()])
        self.last_t = np.concatenate([self.last_t, np.full(n, stamp_s)])
        self.radius = np.concatenate([self.radius, radius])
        self.links = np.concatenate([self.links, np.ones(n, dtype=np.int64)])
        self.scans = np.concatenate([self.scans, np.ones(n, dtype=np.int64)])
        self.outline = np.concatenate([self.outline, np.full((n, s, self.outline_points, 2), np.nan)])

    def _append(self, stamp_s: float, rows: np.ndarray, xy: np.ndarray, radius: np.ndarray) -> None:
        """Chains ``rows`` updated by measurements (xy, radius) at ``stamp_s`` (compiled; the numpy
        path when a repeated stamp ties a chain's newest slot)."""
        if rows.size == 0:
            return
        if not _chain_append_kernel(np.asarray(rows, dtype=np.int64), np.ascontiguousarray(xy, dtype=np.float64),
                                    np.ascontiguousarray(radius, dtype=np.float64), float(stamp_s),
                                    self.window_s / (self.slots - 2), self.t, self.xy, self.n_links, self.n_scans,
                                    self.last_t, self.radius, self.links, self.scans):
            self._append_numpy(stamp_s, rows, xy, radius)

    def _append_numpy(self, stamp_s: float, rows: np.ndarray, xy: np.ndarray, radius: np.ndarray) -> None:
        """:meth:`_append` as array work (the reference of ``_chain_append_kernel``)."""
        if rows.size == 0:
            return
        t = self.t[rows]
        key = np.where(~np.isnan(t), t, -np.inf)
        order = np.argsort(key, axis=1)
        ar = np.arange(rows.size)
        newest, second = order[:, -1], order[:, -2]
        # the newest slot follows the chain; it is kept (the next link takes a fresh slot: an empty
        # one or the oldest) once it lies a spacing after the one before it
        fresh = (t[ar, newest] - key[ar, second]) >= self.window_s / (self.slots - 2)
        oldest = np.argmin(key, axis=1)
        k = np.where(fresh, oldest, newest)
        self.links[rows] += 1
        self.t[rows, k] = stamp_s
        self.xy[rows, k] = xy
        self.n_links[rows, k] = self.links[rows]
        self.n_scans[rows, k] = self.scans[rows]
        self.last_t[rows] = stamp_s
        self.radius[rows] = radius

    def tick(self, dt_s: float) -> None:
        """A new scan (``dt_s`` after the last one): count it."""
        if dt_s > 0:
            self.scans += 1

    def release(self, live_ids: np.ndarray) -> None:
        """End the chains whose track is gone (membership by ``_isin_kernel``: ``np.isin`` took
        ~10 us a call, the tracker calls this at every deletion)."""
        live = np.asarray(live_ids)
        if self.owner.dtype == np.int64 and live.dtype == np.int64 and live.ndim == 1:
            gone = ~_isin_kernel(self.owner, live)
        else:
            gone = ~np.isin(self.owner, live_ids)
        if gone.any():
            self._keep(~gone)

    def follow(self, stamp_s: float, track_ids: np.ndarray, updated: np.ndarray, xy: np.ndarray,
               radius: np.ndarray) -> np.ndarray:
        """Append each updated track's measurement (xy (T, 2), radius (T,)) to its chain (a new
        chain for a track without one); returns the chain row of each track (T,), -1 for none."""
        row = np.full(track_ids.size, -1, dtype=np.int64)
        if track_ids.size and _chain_follow_kernel(
                self.owner, np.asarray(track_ids, dtype=np.int64), np.asarray(updated, dtype=bool),
                np.ascontiguousarray(xy, dtype=np.float64), np.ascontiguousarray(radius, dtype=np.float64),
                float(stamp_s), self.window_s / (self.slots - 2), self.t, self.xy, self.n_links, self.n_scans,
                self.last_t, self.radius, self.links, self.scans, row) == 0:
            return row  # the common case: every updated track has its chain, no tie
        return self._follow_general(stamp_s, track_ids, updated, xy, radius)

    def _follow_general(self, stamp_s: float, track_ids: np.ndarray, updated: np.ndarray, xy: np.ndarray,
                        radius: np.ndarray) -> np.ndarray:
        """:meth:`follow` step by step: look-up, new chains, append (a track's first update, a
        repeated stamp; the reference of ``_chain_follow_kernel``)."""
        row = np.full(track_ids.size, -1, dtype=np.int64)
        if len(self) and track_ids.size:
            _chain_rows_kernel(self.owner, np.asarray(track_ids, dtype=np.int64), row)
        need = updated & (row < 0)
        if need.any():
            k = np.flatnonzero(need)
            start = len(self)
            self._new(stamp_s, xy[k], radius[k], track_ids[k])
            row[k] = start + np.arange(k.size)
            updated = updated & ~need
        k = np.flatnonzero(updated & (row >= 0))
        self._append(stamp_s, row[k], xy[k], radius[k])
        return row

    @property
    def large(self) -> bool:
        """Whether measurements larger than ``max_radius_m`` (up to ``large_max_radius_m``) may move,
        by their outline (:meth:`keep_outlines`, :meth:`moving`)."""
        return self.large_max_radius_m > self.max_radius_m

    def keep_outlines(self, stamp_s: float, rows: np.ndarray, points_odom_m: np.ndarray, bounds: np.ndarray,
                      segments: np.ndarray, odom_T_base: Pose2D | None = None) -> None:
        """After :meth:`follow`: chains ``rows`` (-1: none) whose newest sample (``stamp_s``) is a
        large measurement keep ``outline_points`` of its returns (evenly spaced along the segment,
        ``points_odom_m`` (N, 2) with ``bounds``; ``segments`` the measurement of each row) in
        that sample's slot; a small one's slot is cleared. With ``odom_T_base`` the points are in
        base_link and only the kept ones are mapped into odom (row by row: the same values)."""
        ok = rows >= 0
        if not ok.any():
            return
        r, seg = rows[ok], segments[ok]
        k = np.argmax(np.where(self.t[r] == stamp_s, 1, 0), axis=1)  # the slot written at stamp_s
        fresh = self.t[r, k] == stamp_s
        r, seg, k = r[fresh], seg[fresh], k[fresh]
        self.outline[r, k] = np.nan
        big = (self.radius[r] > self.max_radius_m) & (self.radius[r] <= self.large_max_radius_m)
        if not big.any():
            return
        lo, hi = bounds[seg[big]], bounds[seg[big] + 1]
        q = np.linspace(0.0, 1.0, self.outline_points)
        idx = lo[:, None] + np.round(q[None] * (hi - lo - 1)[:, None]).astype(np.int64)
        if odom_T_base is None:
            self.outline[r[big], k[big]] = points_odom_m[idx]
        else:
            self.outline[r[big], k[big]] = odom_T_base.apply(points_odom_m[idx.ravel()]).reshape(*idx.shape, 2)

    def _large_moving(self, stamp_s: float, rows: np.ndarray, points_base_m: np.ndarray,
                      base_T_odom: Pose2D) -> np.ndarray:
        """(R,) bool for large measurements: the chain's line test (as for small ones, the
        centroid) and, instead of the old centroid's place, the old outline: at least
        ``outline_min_vacated`` of its kept returns (and ``outline_min_count``) seen empty now.
        Why: a car's centroid lies inside it (hidden behind its near side), but the part of its
        outline it has driven off is empty; a wall's or a parked car's old outline still returns
        the laser (or is hidden) however its visible part slides."""
        ok = np.empty(rows.size, dtype=bool)
        p0 = np.empty((rows.size, 2))
        _chain_moving_kernel(np.asarray(rows, dtype=np.int64), float(stamp_s), stamp_s - self.window_s,
                             float(self.min_displacement_m), float(self.line_tol_m), float(self.min_fill),
                             float(self.large_max_radius_m), self.t, self.xy, self.n_links, self.n_scans,
                             self.last_t, self.radius, ok, p0)
        for q in np.flatnonzero(ok):
            r = rows[q]
            t = self.t[r]
            ref = int(np.argmax(np.where(t <= stamp_s - self.window_s, t, -np.inf)))
            old = self.outline[r, ref]
            old = old[~np.isnan(old[:, 0])]
            if old.shape[0] == 0:
                ok[q] = False
                continue
            n = int(vacated(base_T_odom.apply(old), points_base_m, self.vacated_m).sum())
            ok[q] = n >= self.outline_min_count and n >= self.outline_min_vacated * old.shape[0]
        return ok

    def moving(self, stamp_s: float, rows: np.ndarray, points_base_m: np.ndarray,
               base_T_odom: Pose2D) -> np.ndarray:
        """(R,) bool: chains ``rows`` pass the motion test (class docstring) at ``stamp_s``, their
        newest sample being this scan's. ``points_base_m`` the scan's returns (base_link),
        ``base_T_odom`` maps odom into it. The per-chain tests compiled
        (``_chain_moving_kernel``), then :func:`vacated` for the chains that pass them."""
        r = rows.size
        if r == 0:
            return np.zeros(0, dtype=bool)
        if (self.fused_moving and isinstance(points_base_m, np.ndarray) and points_base_m.dtype == np.float64
                and points_base_m.ndim == 2):  # one compiled call (the same values as below)
            c, s = np.cos(base_T_odom.yaw_rad), np.sin(base_T_odom.yaw_rad)  # as Pose2D.apply
            ok = _moving_vacated_kernel(
                np.asarray(rows, dtype=np.int64), float(stamp_s), stamp_s - self.window_s,
                float(self.min_displacement_m), float(self.line_tol_m), float(self.min_fill),
                float(self.max_radius_m), self.t, self.xy, self.n_links, self.n_scans, self.last_t, self.radius,
                float(c), float(s), float(base_T_odom.x_m), float(base_T_odom.y_m), points_base_m,
                float(self.vacated_m))
        else:
            ok = self._moving_small(stamp_s, rows, points_base_m, base_T_odom)
        if self.large:
            big = np.flatnonzero((self.radius[rows] > self.max_radius_m)
                                 & (self.radius[rows] <= self.large_max_radius_m))
            if big.size:
                ok[big] = self._large_moving(stamp_s, rows[big], points_base_m, base_T_odom)
        return ok

    def line_speed(self, rows: np.ndarray, min_span_s: float) -> np.ndarray:
        """(T,) speed of a least-squares line through each chain's samples (the track's measured
        centroids of its last ~``window_s`` of updates, a coasting track's too; ``rows`` from
        :meth:`follow`): 0 for a track without a chain, with fewer than 3 samples or whose samples
        span under ``min_span_s``.
        Why: the particle filter's speed of a far walker seen by 1-2 returns dips under the
        deleter's ``static_speed_mps`` for a scan or two while it walks 1.0-1.5 m/s, and rule (b)
        ends it at once; the line through its centroids keeps its pace. The tracker's
        ``chain_speed_min_span_s`` (config) gates Y and the deleter's rules (b)/(c) with the
        larger of the two speeds."""
        out = np.empty(rows.size)
        if rows.size:
            _line_speed_kernel(np.asarray(rows, dtype=np.int64), float(min_span_s), self.t, self.xy, out)
        return out

    def speed_gate(self, rows: np.ndarray, min_span_s: float, speed: np.ndarray, radius_best: np.ndarray,
                   updated: np.ndarray, redetected: np.ndarray, mean_pdyn: np.ndarray, best: np.ndarray,
                   min_speed: float, min_p_dynamic: float, chain_test: np.ndarray) -> np.ndarray:
        """The tracker's step with ``chain_speed_min_span_s``: (T,) ``np.maximum(speed,``
        :meth:`line_speed` ``)`` and ``chain_test`` (T,) widened in place to the tracks that speed
        makes fast enough (updated, not Redetected, measurement radius at most ``max_radius_m``,
        its mean P(dynamic) at least ``min_p_dynamic``). One compiled call (``_speed_gate_kernel``):
        as array work it cost ~0.02 ms a scan (campus 31)."""
        return _speed_gate_kernel(np.asarray(rows, dtype=np.int64), float(min_span_s), self.t, self.xy, speed,
                                  radius_best, float(self.max_radius_m), updated, redetected, mean_pdyn,
                                  np.asarray(best, dtype=np.int64), float(min_speed), float(min_p_dynamic),
                                  chain_test)

    def follow_gate_moving(self, stamp_s: float, track_ids: np.ndarray, updated: np.ndarray, xy: np.ndarray,
                           radius: np.ndarray, min_span_s: float, speed: np.ndarray, redetected: np.ndarray,
                           mean_pdyn: np.ndarray, best: np.ndarray, min_speed: float, min_p_dynamic: float,
                           chain_test: np.ndarray, points_base_m: np.ndarray,
                           base_T_odom: Pose2D) -> tuple[np.ndarray, np.ndarray] | None:
        """:meth:`follow` (``radius`` the tracks' measurement radii, also the gate's ``radius_best``),
        then :meth:`speed_gate_moving`, in one compiled call (``_follow_gate_moving_kernel``; session
        22): (chain rows (T,), gate speeds (T,)); None, the chains unchanged, where :meth:`follow`
        needs its general path (a track's first update, a repeated stamp) or
        :meth:`speed_gate_moving` would decline."""
        n = track_ids.size
        if (not n or self.large or not self.fused_moving or not isinstance(points_base_m, np.ndarray)
                or points_base_m.dtype != np.float64 or points_base_m.ndim != 2):
            return None
        row = np.empty(n, dtype=np.int64)
        row.fill(-1)  # np.full, as follow's
        gate = np.empty(n)
        c, s = np.cos(base_T_odom.yaw_rad), np.sin(base_T_odom.yaw_rad)  # as Pose2D.apply (and moving)
        if _follow_gate_moving_kernel(
                self.owner, np.asarray(track_ids, dtype=np.int64), np.asarray(updated, dtype=bool),
                np.ascontiguousarray(xy, dtype=np.float64), np.ascontiguousarray(radius, dtype=np.float64),
                float(stamp_s), self.window_s / (self.slots - 2), self.t, self.xy, self.n_links, self.n_scans,
                self.last_t, self.radius, self.links, self.scans, row, float(min_span_s), speed,
                float(self.max_radius_m), redetected, mean_pdyn, np.asarray(best, dtype=np.int64), float(min_speed),
                float(min_p_dynamic), chain_test, stamp_s - self.window_s, float(self.min_displacement_m),
                float(self.line_tol_m), float(self.min_fill), float(c), float(s), float(base_T_odom.x_m),
                float(base_T_odom.y_m), points_base_m, float(self.vacated_m), gate) != 0:
            return None
        return row, gate

    def speed_gate_moving(self, rows: np.ndarray, min_span_s: float, speed: np.ndarray, radius_best: np.ndarray,
                          updated: np.ndarray, redetected: np.ndarray, mean_pdyn: np.ndarray, best: np.ndarray,
                          min_speed: float, min_p_dynamic: float, chain_test: np.ndarray, stamp_s: float,
                          points_base_m: np.ndarray, base_T_odom: Pose2D) -> np.ndarray | None:
        """:meth:`speed_gate`, then :meth:`moving` of the tracks ``chain_test`` marks that have a chain,
        whose ``redetected`` (T,) it sets True in place where the chain moves: the tracker's step
        with ``chain_speed_min_span_s`` in one compiled call (``_speed_gate_moving_kernel``; session
        22: one dispatch and the indexing between the two calls fewer). Returns the gate speeds, or
        None (nothing done) where the calls must run one by one: car-sized chains (``large``), the
        step-by-step motion test (``fused_moving`` False), points not a float64 (N, 2) array."""
        if (self.large or not self.fused_moving or not isinstance(points_base_m, np.ndarray)
                or points_base_m.dtype != np.float64 or points_base_m.ndim != 2):
            return None
        c, s = np.cos(base_T_odom.yaw_rad), np.sin(base_T_odom.yaw_rad)  # as Pose2D.apply (and moving)
        return _speed_gate_moving_kernel(
            np.asarray(rows, dtype=np.int64), float(min_span_s), self.t, self.xy, speed, radius_best,
            float(self.max_radius_m), updated, redetected, mean_pdyn, np.asarray(best, dtype=np.int64),
            float(min_speed), float(min_p_dynamic), chain_test, float(stamp_s), stamp_s - self.window_s,
            float(self.min_displacement_m), float(self.line_tol_m), float(self.min_fill), self.n_links, self.n_scans,
            self.last_t, self.radius, float(c), float(s), float(base_T_odom.x_m), float(base_T_odom.y_m),
            points_base_m, float(self.vacated_m))

    fused_moving = True
    """:meth:`moving`'s small-measurement test as one compiled call (``_moving_vacated_kernel``;
    False: the step-by-step calls, :meth:`_moving_small`, the reference: the same verdicts)."""

    def _moving_small(self, stamp_s: float, rows: np.ndarray, points_base_m: np.ndarray,
                      base_T_odom: Pose2D) -> np.ndarray:
        """:meth:`moving`'s test before the large measurements' (until session 15 inline there):
        ``_chain_moving_kernel``, then :func:`vacated` of the passing chains' reference points."""
        r = rows.size
        ok = np.empty(r, dtype=bool)
        p0 = np.empty((r, 2))
        _chain_moving_kernel(np.asarray(rows, dtype=np.int64), float(stamp_s), stamp_s - self.window_s,
                             float(self.min_displacement_m), float(self.line_tol_m), float(self.min_fill),
                             float(self.max_radius_m), self.t, self.xy, self.n_links, self.n_scans, self.last_t,
                             self.radius, ok, p0)
        k = np.flatnonzero(ok)
        if k.size:
            ok[k] = vacated(base_T_odom.apply(p0[k]), points_base_m, self.vacated_m)
        return ok
