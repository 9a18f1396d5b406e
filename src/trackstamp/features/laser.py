"""The 11 instantaneous laser features of a segment (paper §5.1, f_lsr1 … f_lsr11).

All are computed from one segment's returns in base_link, in beam order, plus the track's
speed. The paper names the features; the exact definitions below are ours where it gives
none (marked "ours"). With c the centroid, d_i = p_i − c the centred returns, N their number:

 0 ``n_points``      N.
 1 ``norm_cov_x``    (1/N) Σ d_ix²   (m²): the point covariance in base_link X normalised by N
                     (the population variance; "normalised": per point, not summed; ours).
 2 ``norm_cov_y``    (1/N) Σ d_iy²   (m²), likewise in Y.
 3 ``range``         ‖c − s‖ (m), s the laser's position in base_link.
 4 ``cross_section`` ‖p_last − p_first‖ (m), first and last return in beam order (ours).
 5 ``linear_error``  mean orthogonal distance (m) of the returns to their total-least-squares
                     line (through c along the principal axis of the scatter).
 6 ``quad_error``    mean |v_i − (a u_i² + b u_i + e)| (m), with (u, v) the returns in the
                     principal-axis frame (u along the major axis, v along the minor axis,
                     v pointing away from the laser) and (a, b, e) the least-squares fit.
 7 ``curvature``     a (1/m), the 2nd-order coefficient of that fit: positive when the segment
                     bulges towards the laser (the arc of a circle of radius R seen from
                     outside gives a ≈ 1/(2R)). 0 for N < 3.
 8 ``l_shape_error`` mean orthogonal distance (m) to the best L: two perpendicular lines, the
                     first fitted to returns 1..k and the second to k+1..N (beam order). The
                     split k and the orientation minimise the summed squared distances,
                     solved in closed form for every k at once (for a unit normal n of the
                     first line the cost is nᵀ(S_A − S_B)n + tr(S_B), S the part's scatter
                     matrix); k = N (one straight line) is a candidate, so the L never fits
                     worse than the line in the squared sense.
 9 ``speed``         ‖v‖ (m/s), the track's speed at this scan (given).
10 ``max_speed``     the track's running maximum of ``speed`` up to this scan (given).

A single return has all shape features 0 (no NaN). Segments of the batch are processed
together: concatenated returns, per-segment sums by ``np.add.reduceat``, no Python loop.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

FEATURE_NAMES: tuple[str, ...] = (
    "n_points",
    "norm_cov_x",
    "norm_cov_y",
    "range",
    "cross_section",
    "linear_error",
    "quad_error",
    "curvature",
    "l_shape_error",
    "speed",
    "max_speed",
)
N_FEATURES = len(FEATURE_NAMES)
SPEED_FEATURES: tuple[str, ...] = ("speed", "max_speed")
"""The two track-speed features, dropped for the paper's "no speed" variant (Table 8)."""


def _major_angle(a: np.ndarray, b: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Angle of the eigenvector of the larger eigenvalue of the symmetric [[a, b], [b, d]]."""
    return 0.5 * np.arctan2(2.0 * b, a - d)


def laser_features_batch(segments_points: Sequence[np.ndarray], sensor_xy_m: np.ndarray,
                         speeds: np.ndarray, max_speeds: np.ndarray) -> np.ndarray:
    """(n, 11) features (order ``FEATURE_NAMES``) of n segments.

    ``segments_points``: n arrays (N_i, 2), N_i ≥ 1, returns in base_link in beam order;
    ``sensor_xy_m`` (2,) the laser's position in base_link; ``speeds``, ``max_speeds`` (n,).
    """
    n = len(segments_points)
    speeds = np.asarray(speeds, dtype=np.float64).reshape(-1)
    max_speeds = np.asarray(max_speeds, dtype=np.float64).reshape(-1)
    if speeds.shape != (n,) or max_speeds.shape != (n,):
        raise ValueError(f"speeds and max_speeds need shape ({n},), got {speeds.shape}, {max_speeds.shape}")
    out = np.zeros((n, N_FEATURES))
    if n == 0:
        return out
    arrays = [np.asarray(p, dtype=np.float64).reshape(-1, 2) for p in segments_points]
    counts = np.array([a.shape[0] for a in arrays], dtype=np.int64)
    if np.any(counts == 0):
        raise ValueError("laser features need segments with at least one return")
    pts = np.concatenate(arrays, axis=0)
    if not np.all(np.isfinite(pts)):
        raise ValueError("laser features need finite returns")
    sensor = np.asarray(sensor_xy_m, dtype=np.float64).reshape(2)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    ends = starts + counts - 1
    seg = np.repeat(np.arange(n), counts)
    cf = counts.astype(np.float64)

    centroid = np.add.reduceat(pts, starts, axis=0) / cf[:, None]
    d = pts - centroid[seg]
    dx, dy = d[:, 0], d[:, 1]
    sxx = np.add.reduceat(dx * dx, starts)
    syy = np.add.reduceat(dy * dy, starts)
    sxy = np.add.reduceat(dx * dy, starts)

    out[:, 0] = cf
    out[:, 1] = sxx / cf
    out[:, 2] = syy / cf
    to_seg = centroid - sensor
    out[:, 3] = np.hypot(to_seg[:, 0], to_seg[:, 1])
    chord = pts[ends] - pts[starts]
    out[:, 4] = np.hypot(chord[:, 0], chord[:, 1])

    # Principal-axis frame: e major axis, nrm minor axis pointing away from the laser.
    theta = _major_angle(sxx, sxy, syy)
    e = np.column_stack([np.cos(theta), np.sin(theta)])
    nrm = np.column_stack([-e[:, 1], e[:, 0]])
    flip = np.einsum("ij,ij->i", nrm, to_seg) < 0
    nrm[flip] *= -1.0
    u = np.einsum("ij,ij->i", d, e[seg])
    v = np.einsum("ij,ij->i", d, nrm[seg])
    out[:, 5] = np.add.reduceat(np.abs(v), starts) / cf

    # Quadratic v = a u² + b u + e0 by normal equations, solved for every segment at once.
    u2 = u * u
    mom = np.add.reduceat(np.column_stack([np.ones_like(u), u, u2, u2 * u, u2 * u2, v, u * v, u2 * v]), starts)
    s0, s1, s2, s3, s4, tv, tuv, tu2v = mom.T
    ata = np.stack([np.stack([s4, s3, s2], -1), np.stack([s3, s2, s1], -1), np.stack([s2, s1, s0], -1)], -2)
    atb = np.stack([tu2v, tuv, tv], -1)
    fit3 = counts >= 3
    coef = np.zeros((n, 3))
    if np.any(fit3):
        coef[fit3] = np.einsum("nij,nj->ni", np.linalg.pinv(ata[fit3], rcond=1e-10), atb[fit3])
    resid = v - (coef[seg, 0] * u2 + coef[seg, 1] * u + coef[seg, 2])
    qerr = np.add.reduceat(np.abs(resid), starts) / cf
    out[:, 6] = np.where(fit3, qerr, 0.0)
    out[:, 7] = coef[:, 0]

    out[:, 8] = _l_shape_error(d, seg, starts, counts, np.column_stack([sxx, sxy, syy]))
    out[:, 9] = speeds
    out[:, 10] = max_speeds
    return out


def _l_shape_error(d: np.ndarray, seg: np.ndarray, starts: np.ndarray, counts: np.ndarray,
                   total_scatter: np.ndarray) -> np.ndarray:
    """Mean orthogonal distance to the best perpendicular two-line fit (see module docstring)."""
    n = counts.shape[0]
    cf = counts.astype(np.float64)
    dx, dy = d[:, 0], d[:, 1]
    cols = np.column_stack([dx, dy, dx * dx, dx * dy, dy * dy])
    cum = np.cumsum(cols, axis=0)
    before = np.zeros((n, 5))
    before[1:] = cum[starts[1:] - 1]
    a_sum = cum - before[seg]  # sums over returns start..j (part A), for every j
    tot = np.add.reduceat(cols, starts)
    b_sum = tot[seg] - a_sum
    k_a = (np.arange(d.shape[0]) - starts[seg] + 1).astype(np.float64)
    k_b = cf[seg] - k_a

    def scatter(sums: np.ndarray, k: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        safe = np.maximum(k, 1.0)
        mx, my = sums[:, 0] / safe, sums[:, 1] / safe
        sxx = sums[:, 2] - sums[:, 0] * mx
        sxy = sums[:, 3] - sums[:, 0] * my
        syy = sums[:, 4] - sums[:, 1] * my
        empty = k < 0.5
        for s in (sxx, sxy, syy):
            s[empty] = 0.0
        return sxx, sxy, syy, mx, my

    axx, axy, ayy, amx, amy = scatter(a_sum, k_a)
    bxx, bxy, byy, bmx, bmy = scatter(b_sum, k_b)
    mxx, mxy, myy = axx - bxx, axy - bxy, ayy - byy
    lam_min = 0.5 * (mxx + myy) - np.sqrt((0.5 * (mxx - myy)) ** 2 + mxy**2)
    cost = lam_min + bxx + byy
    order = np.lexsort((cost, seg))
    best = order[starts]  # first index of each segment in (segment, cost) order = argmin
    theta = _major_angle(mxx[best], mxy[best], myy[best])
    n_a = np.column_stack([-np.sin(theta), np.cos(theta)])  # normal of line A (smallest eigvec)
    n_b = np.column_stack([-n_a[:, 1], n_a[:, 0]])
    in_a = np.arange(d.shape[0]) <= best[seg]
    centre = np.where(in_a[:, None], np.column_stack([amx[best], amy[best]])[seg],
                      np.column_stack([bmx[best], bmy[best]])[seg])
    normal = np.where(in_a[:, None], n_a[seg], n_b[seg])
    dist = np.abs(np.einsum("ij,ij->i", d - centre, normal))
    return np.add.reduceat(dist, starts) / cf


def laser_features(points_base_m: np.ndarray, sensor_xy_m: np.ndarray, speed_mps: float,
                   max_speed_mps: float) -> np.ndarray:
    """(11,) features of one segment (see ``laser_features_batch``)."""
    return laser_features_batch([points_base_m], sensor_xy_m, np.array([speed_mps]), np.array([max_speed_mps]))[0]


def running_max_speed(track_ids: np.ndarray, speeds_mps: np.ndarray) -> np.ndarray:
    """(n,) running maximum of ``speeds_mps`` per track, rows given in time order."""
    ids = np.asarray(track_ids)
    sp = np.asarray(speeds_mps, dtype=np.float64)
    out = np.empty_like(sp)
    if sp.size == 0:
        return out
    _, inv = np.unique(ids, return_inverse=True)
    order = np.lexsort((np.arange(sp.size), inv))  # stable: by track, then time
    grouped = sp[order]
    g = inv[order]
    starts = np.flatnonzero(np.r_[True, g[1:] != g[:-1]])
    # Offset each group by a large multiple so one global cumulative max stays within groups.
    span = float(np.nanmax(np.abs(grouped))) * 2.0 + 1.0 if np.all(np.isfinite(grouped)) else None
    if span is None:
        raise ValueError("running_max_speed needs finite speeds")
    offset = np.repeat(np.arange(starts.size) * span, np.diff(np.r_[starts, sp.size]))
    out[order] = np.maximum.accumulate(grouped + offset) - offset
    return out
