"""Laser motion detection after Katz et al. (2008): a return is dynamic when earlier scans,
compensated for ego-motion, saw free space where it now lies.

For each of a few earlier scans, the current returns are put into that scan's laser frame
(``prev_T_cur = odom_T_prev^-1 ∘ odom_T_cur``). A return at distance ``r_q`` and bearing
``θ_q`` from the earlier sensor position falls on the earlier beam nearest ``θ_q``; the
earlier scan's range there, ``r_prev``, is the minimum over that beam and its
``neighbour_beams`` neighbours on each side (so that an earlier beam grazing the edge of an
object never counts as having passed through it: conservative at occlusion boundaries).
With ``d = r_prev - r_q`` and the range noise ``σ = sqrt(σ(r_prev)² + σ(r_q)²)``,
``σ(r) = range_sigma_m + range_sigma_fraction * r``, the earlier beam

- passed through the spot (free then, now occupied: evidence of motion) with probability
  ``p_pass = Φ((d - free_margin_m) / σ)``;
- ended well before it (the spot was occluded, nothing is known) with probability
  ``p_occl = Φ((-d - free_margin_m) / σ)``;
- ended at it (occupied then and now: evidence of a static return) with the rest,
  ``p_same = 1 - p_pass - p_occl``.

This is a soft inverse sensor model: the earlier scan contributes the expected log-odds
``p_pass * logit(p_hit) + p_same * logit(p_static)``, and the evidence of the earlier scans is
summed with the prior's log-odds; ``P(dynamic) = expit(sum)``. Returns that an earlier scan
could not see (outside its field of view, nearer than its minimum range) get nothing from it,
so with no usable earlier scan P stays at the prior. ``free_margin_m`` keeps vegetation and
range jitter below it from counting as motion.

No-return beams (+inf): the beam went on to ``range_max_m`` (or ``no_return_range_m`` when the
scan has no finite maximum) without hitting anything, so the spot was free if it is nearer than
that. But a no-return is weaker evidence than a far return: dark, wet or glancing surfaces
absorb the beam, and the maximum range is nominal. So it counts with ``logit(p_no_return)``
(< ``logit(p_hit)``), and it never counts as "occupied then".

Objects moving straight away from the sensor are invisible to this test: the earlier return
on the object lies in front of the current one, so the current spot was occluded then (the
lead car driving ahead in the ego's lane, a pedestrian walking away). A second test
(``receding_log_odds``, on when ``max_object_speed_mps > 0``) looks for the trail such an
object leaves: on the current return's beam, each earlier scan r has a *vacated* return (the
current beams around its bearing now reach beyond it) ``gap_r`` in front of it, with
``gap_r = v * lag_r`` for one speed ``v`` over all the earlier scans (evidence kept over a few
scans, not one pair). A first version judged each earlier scan alone (any vacated return up to
``max_object_speed_mps * lag`` in front); on the simulated campus it flagged 1.7 % of the
returns on buildings, walls and parked cars (0.02 % without it) and took the confirmed false
positives from 409 to 1876.
Measured with ``tests/tracking/diagnose_false_tracks.py``, which replays the simulator for
what each beam hit, the vacated earlier returns on static things were mostly mixed pixels
(a lone point between an edge and the wall behind, gone in the next scan) and the background
revealed behind objects crossing the beams (the occluder's gap does not grow with the lag),
then vegetation; grazing walls were few. So mixed pixels never count as vacated, the gaps
must fit one speed within ``recede_tolerance_m + recede_tolerance_fraction * gap`` over at
least ``min_receding_scans`` earlier scans, and an earlier scan that saw the spot occupied
(when the fitted motion says it should have been clear) vetoes it. Measured on simulated
120 s logs (returns within 30 m with P > 0.6, without the test / one-scan version / this one):
buildings, walls and parked cars 0.02 / 1.7 / 0.02 % (campus seed 12), 0.31 / 3.3 / 0.33 %
(crowded seed 5); vegetation 19.6 / 31.0 / 20.2 %; moving agents 22 / 44 / 41 %, 52 / 64 / 60 %.
Confirmed moving MOTA of the front end without / with it: campus seeds 12, 77, 31: 0.351 /
0.557, 0.440 / 0.652, 0.386 / 0.613; crowded seeds 12, 5: 0.505 / 0.547, 0.422 / 0.501
(``tests/tracking/eval_frontend.py``), so it is on by default. Most of the false positives it
still adds are second tracks on moving objects (a walker's two legs apart along the beam, both
now dynamic), a matter for track initiation.

For a whole segment, the mean P is dragged down on cars, whose long sides move along
themselves and get static evidence; ``segment_dynamic_score`` (the k-th largest P of its
returns) is better there, the mean better on 3-6-return pedestrians. Measured on a simulated
campus log (30 s, seed 123; segments of >= 3 returns within 30 m, truth by the Contract 2
rule), share of segments flagged: "mean P > 0.6": moving cars 68 %, pedestrians 52 %, bikes
95 %; "3rd largest P > 0.7": 79 %, 34 %, 95 %; either rule: 79 %, 53 %, 97 %; background
(no object) 0.0 % with every rule (2.4 % / 0.8 % / 2.4 % on an earlier simulator version).

Mixed pixels: a beam whose footprint straddles a depth edge returns a range between the near
and the far surface (a SICK trait, and the simulator's), a lone point in space that earlier
beams saw free, so the free-space test calls it dynamic, at random scans, on the same edge: on
the simulated campus these made most static tracks that became persistent (1-2 return
segments, "redetected" at 30-60 % of scans). A return lying more than ``mixed_pixel_jump_m``
beyond one neighbour beam and more than that before the other (a no-return counts as far) is
taken for a mixed pixel and gets no evidence: P(dynamic) = prior (``mixed_pixel_jump_m`` 0:
off). A true object seen by one beam between a nearer and a farther surface loses that scan's
evidence only. The same rule also catches returns on a surface seen at a grazing angle, whose
range jumps by more than ``mixed_pixel_jump_m`` from beam to beam: there a small error in
bearing (beam quantisation, ego-pose noise) moves the expected range by more than the margin,
so the free-space test is unreliable, and giving them no evidence is intended.

Earlier scans are chosen by age, not by count: with a 37.5 Hz laser the previous scan is 27 ms
old and a pedestrian has moved 4 cm, well inside the margin. The detector keeps a short
buffer and uses, for k = 1..n_previous_scans, the buffered scan whose age is nearest
``k * scan_interval_s`` (among those at least half an interval old and younger than
``max_age_s``).
"""

from __future__ import annotations

import logging
import math
from collections import deque
from dataclasses import dataclass

import numpy as np
from scipy.special import expit, logit, ndtr

from trackstamp.records import LaserScan, Pose2D, wrap_angle

__all__ = ["MotionDetector", "free_space_log_odds", "receding_log_odds", "vacated_gaps", "beam_lookup",
           "valid_returns", "segment_dynamic_score", "window_ranges", "mixed_pixels"]

log = logging.getLogger(__name__)


def valid_returns(scan: LaserScan) -> tuple[np.ndarray, np.ndarray]:
    """(points (M, 2) in the laser frame, beam indices (M,)) of the beams that returned.

    Non-finite and non-positive ranges count as no return (the reader already maps them to
    +inf; this keeps the detector safe on hand-made scans).
    """
    r = scan.ranges_m
    ok = np.isfinite(r) & (r > 0)
    idx = np.flatnonzero(ok)
    a = scan.angle_min_rad + scan.angle_increment_rad * idx
    return np.column_stack([r[idx] * np.cos(a), r[idx] * np.sin(a)]), idx


def beam_lookup(bearing_rad: np.ndarray, angle_min_rad: float, angle_increment_rad: float,
                n_beams: int, neighbour_beams: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Beams around each bearing: (centre in field (K,), window beams (K, W), window valid (K, W)).

    A scan covering the full circle wraps around; otherwise bearings outside the field are
    flagged and window beams off the field are invalid.
    """
    inc = angle_increment_rad
    full = n_beams * abs(inc) >= 2.0 * math.pi - 0.5 * abs(inc)
    centre_angle = angle_min_rad + inc * 0.5 * (n_beams - 1)
    u = (0.5 * (n_beams - 1) + wrap_angle(bearing_rad - centre_angle) / inc)
    b = np.rint(u).astype(np.int64)
    offsets = np.arange(-neighbour_beams, neighbour_beams + 1)
    win = b[:, None] + offsets[None, :]
    if full:
        return np.ones(b.shape, bool), np.mod(win, n_beams), np.ones(win.shape, bool)
    in_field = (b >= 0) & (b < n_beams)
    win_ok = (win >= 0) & (win < n_beams)
    return in_field, np.clip(win, 0, n_beams - 1), win_ok


def window_ranges(scan: LaserScan, neighbour_beams: int, no_return_range_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Per beam of ``scan``: (the minimum range over it and its ``neighbour_beams`` neighbours
    on each side (n,), whether all of those are no-returns (n,)).

    No-returns count as the scan's ``range_max_m`` (``no_return_range_m`` if it is not
    finite). A full-circle scan wraps around; elsewhere neighbours off the field are left out.
    Computed once per scan and reused for every later scan it is compared with.
    """
    r = scan.ranges_m
    n = r.shape[0]
    if n == 0:
        return np.zeros(0), np.zeros(0, dtype=bool)
    no_ret = ~(np.isfinite(r) & (r > 0))
    r_nr = scan.range_max_m if math.isfinite(scan.range_max_m) else no_return_range_m
    rr = np.where(no_ret, r_nr, r)
    w = neighbour_beams
    if w == 0:
        return rr, no_ret
    inc = abs(scan.angle_increment_rad)
    if n * inc >= 2.0 * math.pi - 0.5 * inc:
        idx = np.arange(-w, n + w) % n
        rp, nrp = rr[idx], no_ret[idx]
    else:
        rp = np.concatenate([np.full(w, np.inf), rr, np.full(w, np.inf)])
        nrp = np.concatenate([np.ones(w, bool), no_ret, np.ones(w, bool)])
    win = np.lib.stride_tricks.sliding_window_view
    return win(rp, 2 * w + 1).min(axis=1), win(nrp, 2 * w + 1).all(axis=1)


def _forward_test(points_cur_laser_m: np.ndarray, prev_T_curs: list[Pose2D], prev_scans: list[LaserScan], *,
                  free_margin_m: float, range_sigma_m: float, range_sigma_fraction: float,
                  neighbour_beams: int, no_return_range_m: float,
                  windows: list[tuple[np.ndarray, np.ndarray]] | None = None):
    """For R earlier scans at once: (seen, p_pass, p_same, p_occl, all_no_return), each (R, N).

    All earlier scans are handled in one vectorised pass (their per-beam window ranges, see
    ``window_ranges``, concatenated), so the cost per scan is a few numpy calls on R*N
    elements. ``windows``: the earlier scans' ``window_ranges``, if already computed.
    """
    if windows is None:
        windows = [window_ranges(sc, neighbour_beams, no_return_range_m) for sc in prev_scans]
    px, py = points_cur_laser_m[:, 0][None, :], points_cur_laser_m[:, 1][None, :]
    pose = np.array([[t.x_m, t.y_m, t.yaw_rad] for t in prev_T_curs])  # (R, 3)
    c, sn = np.cos(pose[:, 2])[:, None], np.sin(pose[:, 2])[:, None]
    qx = c * px - sn * py + pose[:, 0][:, None]
    qy = sn * px + c * py + pose[:, 1][:, None]
    rq = np.hypot(qx, qy)  # (R, N)
    bearing = np.arctan2(qy, qx)

    n_b = np.array([sc.n_beams for sc in prev_scans])
    a0 = np.array([sc.angle_min_rad for sc in prev_scans])
    inc = np.array([sc.angle_increment_rad for sc in prev_scans])
    r_min = np.array([sc.range_min_m for sc in prev_scans])
    offset = np.concatenate([[0], np.cumsum(n_b)[:-1]])
    r_win = np.concatenate([w[0] for w in windows])
    nr_win = np.concatenate([w[1] for w in windows])

    full = n_b * np.abs(inc) >= 2.0 * math.pi - 0.5 * np.abs(inc)
    centre = a0 + inc * 0.5 * (n_b - 1)
    u = 0.5 * (n_b - 1)[:, None] + wrap_angle(bearing - centre[:, None]) / inc[:, None]
    b = np.rint(u).astype(np.int64)
    nn = n_b[:, None]
    fl = full[:, None]
    in_field = fl | ((b >= 0) & (b < nn))
    b = offset[:, None] + np.where(fl, np.mod(b, nn), np.clip(b, 0, nn - 1))
    r_prev = r_win[b]
    all_no_return = nr_win[b]
    seen = in_field & (rq >= r_min[:, None]) & np.isfinite(r_prev)

    d = r_prev - rq
    sig_q = range_sigma_m + range_sigma_fraction * rq
    sig_p = np.where(all_no_return, 0.0, range_sigma_m + range_sigma_fraction * np.where(seen, r_prev, 0.0))
    sigma = np.sqrt(sig_q * sig_q + sig_p * sig_p)
    p_pass = ndtr((d - free_margin_m) / sigma)
    p_occl = ndtr((-d - free_margin_m) / sigma)
    p_same = np.clip(1.0 - p_pass - p_occl, 0.0, 1.0)
    return seen, p_pass, p_same, p_occl, all_no_return


def _free_space_from_test(test, log_odds_hit: float, log_odds_static: float,
                          log_odds_no_return: float) -> np.ndarray:
    seen, p_pass, p_same, _, all_no_return = test
    lo = np.where(all_no_return, p_pass * log_odds_no_return,
                  p_pass * log_odds_hit + p_same * log_odds_static)
    return np.where(seen, lo, 0.0)


def free_space_log_odds(points_cur_laser_m: np.ndarray, prev_T_cur: Pose2D, prev_scan: LaserScan, *,
                        log_odds_hit: float, log_odds_static: float, log_odds_no_return: float,
                        free_margin_m: float, range_sigma_m: float, range_sigma_fraction: float,
                        neighbour_beams: int = 1, no_return_range_m: float = 30.0) -> np.ndarray:
    """(N,) log-odds of "dynamic" that one earlier scan gives each current return (0: no evidence).

    ``points_cur_laser_m`` (N, 2) in the current laser frame; ``prev_T_cur`` maps them into the
    earlier laser frame. See the module docstring for the model.
    """
    n = points_cur_laser_m.shape[0]
    if n == 0 or prev_scan.n_beams == 0:
        return np.zeros(n)
    test = _forward_test(points_cur_laser_m, [prev_T_cur], [prev_scan], free_margin_m=free_margin_m,
                         range_sigma_m=range_sigma_m, range_sigma_fraction=range_sigma_fraction,
                         neighbour_beams=neighbour_beams, no_return_range_m=no_return_range_m)
    return _free_space_from_test(test, log_odds_hit, log_odds_static, log_odds_no_return)[0]


def vacated_gaps(cur_scan: LaserScan, cur_beams: np.ndarray, prev_T_curs: list[Pose2D],
                 prev_points_laser_m: list[np.ndarray], prev_front_ok: list[np.ndarray], *,
                 free_margin_m: float, neighbour_beams: int = 1,
                 no_return_range_m: float = 30.0) -> np.ndarray:
    """(R, N) distance from each current return back to the nearest *vacated* return of each
    of R earlier scans in front of it on its beam (+inf when there is none).

    An earlier return is vacated when it lies inside the current field and every current beam
    around its bearing (``neighbour_beams`` on each side) now reaches more than
    ``free_margin_m`` beyond it: something stood there and has gone. ``cur_beams`` (N,) are the
    beam indices of the current returns; ``prev_points_laser_m[r]`` (M_r, 2) the valid returns
    of earlier scan r in its own laser frame, ``prev_front_ok[r]`` (M_r,) which of them may
    count as vacated (mixed pixels may not: a lone point between two surfaces that the next
    beam passes looks vacated and would make the surface behind it recede). All R scans in
    one vectorised pass.
    """
    n_ref = len(prev_T_curs)
    n = cur_beams.shape[0]
    gap = np.full((n_ref, n), np.inf)
    if n == 0 or n_ref == 0 or cur_scan.n_beams == 0:
        return gap
    sizes = np.array([p.shape[0] for p in prev_points_laser_m])
    if sizes.sum() == 0:
        return gap
    ref_id = np.repeat(np.arange(n_ref), sizes)
    pts = np.concatenate(prev_points_laser_m)
    ok = np.concatenate(prev_front_ok)
    cur_T_prev = np.array([[t.x_m, t.y_m, t.yaw_rad] for t in (p.inverse() for p in prev_T_curs)])[ref_id]
    c, sn = np.cos(cur_T_prev[:, 2]), np.sin(cur_T_prev[:, 2])
    ex = c * pts[:, 0] - sn * pts[:, 1] + cur_T_prev[:, 0]
    ey = sn * pts[:, 0] + c * pts[:, 1] + cur_T_prev[:, 1]
    r_e = np.hypot(ex, ey)
    in_field, win, win_ok = beam_lookup(np.arctan2(ey, ex), cur_scan.angle_min_rad,
                                        cur_scan.angle_increment_rad, cur_scan.n_beams, neighbour_beams)
    no_ret_range = cur_scan.range_max_m if math.isfinite(cur_scan.range_max_m) else no_return_range_m
    rc = cur_scan.ranges_m[win]
    rc = np.where(np.isfinite(rc) & (rc > 0), rc, no_ret_range)
    rc = np.where(win_ok, rc, 0.0)  # off the current field: cannot say the spot is free now
    vac = ok & in_field & (rc.min(axis=1) > r_e + free_margin_m)
    if not vac.any():
        return gap
    nb = cur_scan.n_beams
    front = np.full(n_ref * nb, -np.inf)
    np.maximum.at(front, (ref_id[vac][:, None] * nb + win[vac]).ravel(), np.repeat(r_e[vac], win.shape[1]))
    f = front.reshape(n_ref, nb)[:, cur_beams]
    r_cur = cur_scan.ranges_m[cur_beams][None, :]
    hit = np.isfinite(f) & (f < r_cur)
    gap[hit] = np.broadcast_to(r_cur, f.shape)[hit] - f[hit]
    return gap


def receding_log_odds(gaps_m: np.ndarray, lags_s: np.ndarray, seen: np.ndarray, p_occl: np.ndarray,
                      p_same: np.ndarray, *, log_odds_recede: float, max_object_speed_mps: float,
                      free_margin_m: float, recede_tolerance_m: float, recede_tolerance_fraction: float,
                      min_receding_scans: int = 2) -> np.ndarray:
    """(N,) log-odds of "dynamic" for returns of objects moving away from the sensor.

    ``gaps_m`` (R, N) from ``vacated_gaps``; ``lags_s`` (R,) the earlier scans' ages; ``seen``,
    ``p_occl``, ``p_same`` (R, N) from the free-space test. Earlier scan r *supports* a current
    return when the return is behind a vacated earlier return by more than the margin and at
    most ``max_object_speed_mps * lag_r`` (how far an object can have gone). A receding object
    leaves a trail: its earlier returns on the beam lie at ``r - v * lag_r``, one speed ``v``
    for every earlier scan. So the return is receding only when

    - at least ``min_receding_scans`` earlier scans support it;
    - their gaps fit ``gap_r = v * lag_r`` (``v`` the least-squares fit through the origin)
      within ``recede_tolerance_m + recede_tolerance_fraction * gap_r`` each: background
      revealed behind an object crossing the beams fails (the occluder's gap does not grow
      with the lag), as do vegetation and one-scan coincidences;
    - no earlier scan saw the spot occupied (``p_same > 0.5``) when the fitted motion says it
      should have been clear then (``v * lag_r > free_margin_m + recede_tolerance_m``; a slow
      walker may be seen at the same range by the most recent scan).

    Each supporting scan then gives ``p_occl * log_odds_recede``.
    """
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


def mixed_pixels(scan: LaserScan, jump_m: float) -> np.ndarray:
    """(M,) bool over the scan's valid returns (``valid_returns`` order): mixed-pixel candidates,
    i.e. returns more than ``jump_m`` beyond one neighbour beam's range and more than ``jump_m``
    before the other's (no-returns count as infinitely far; the first and last beams have
    one neighbour and are never flagged)."""
    r = scan.ranges_m
    ok = np.isfinite(r) & (r > 0)
    idx = np.flatnonzero(ok)
    if jump_m <= 0 or r.size < 3:
        return np.zeros(idx.size, dtype=bool)
    rr = np.where(ok, r, np.inf)
    lo = np.minimum(rr[:-2], rr[2:])
    hi = np.maximum(rr[:-2], rr[2:])
    mid = rr[1:-1]
    flag = np.zeros(r.size, dtype=bool)
    flag[1:-1] = (mid > lo + jump_m) & (mid < hi - jump_m)
    return flag[idx]


def segment_dynamic_score(p_dynamic: np.ndarray, k: int = 3) -> float:
    """The k-th largest P(dynamic) of a segment's returns (its smallest when it has fewer)."""
    p = np.asarray(p_dynamic, dtype=np.float64).reshape(-1)
    if p.size == 0:
        return 0.0
    kk = min(k, p.size)
    return float(np.partition(p, p.size - kk)[p.size - kk])


@dataclass(frozen=True)
class _Past:
    scan: LaserScan
    odom_T_laser: Pose2D
    windows: tuple[np.ndarray, np.ndarray]
    points_laser_m: np.ndarray | None = None  # valid returns (receding test only)
    front_ok: np.ndarray | None = None  # which of them may count as vacated (not mixed pixels)


class MotionDetector:
    """Stateful motion detector: feed scans in time order, get P(dynamic) per valid return.

    ``update(scan, odom_T_laser)`` returns (N,) P(dynamic) for the scan's valid returns in beam
    order (``valid_returns``). Parameters as in the module docstring; probabilities are the
    inverse sensor model: ``p_hit`` = P(dynamic | an earlier beam passed through the spot),
    ``p_static`` = P(dynamic | an earlier beam ended at it), ``p_no_return`` = P(dynamic | an
    earlier no-return beam went past it), ``prior`` = P(dynamic) without evidence.
    """

    def __init__(self, n_previous_scans: int = 3, p_hit: float = 0.75, p_static: float = 0.4,
                 p_no_return: float = 0.6, prior: float = 0.5, free_margin_m: float = 0.3,
                 range_sigma_m: float = 0.03, range_sigma_fraction: float = 0.01,
                 scan_interval_s: float = 0.15, max_age_s: float = 1.0, neighbour_beams: int = 1,
                 no_return_range_m: float = 30.0, p_recede: float = 0.7,
                 max_object_speed_mps: float = 15.0, recede_tolerance_m: float = 0.1,
                 recede_tolerance_fraction: float = 0.05, min_receding_scans: int = 2,
                 mixed_pixel_jump_m: float = 0.3) -> None:
        if n_previous_scans < 1 or min_receding_scans < 1:
            raise ValueError("n_previous_scans and min_receding_scans must be >= 1")
        for name, p in (("p_hit", p_hit), ("p_static", p_static), ("p_no_return", p_no_return),
                        ("prior", prior), ("p_recede", p_recede)):
            if not 0.0 < p < 1.0:
                raise ValueError(f"{name} must be in (0, 1), got {p}")
        if free_margin_m < 0 or range_sigma_m <= 0 or range_sigma_fraction < 0 or scan_interval_s < 0:
            raise ValueError("free_margin_m, range_sigma_fraction, scan_interval_s >= 0 and range_sigma_m > 0")
        self.n_previous_scans = n_previous_scans
        self.p_hit = p_hit
        self.p_static = p_static
        self.p_no_return = p_no_return
        self.prior = prior
        self.free_margin_m = free_margin_m
        self.range_sigma_m = range_sigma_m
        self.range_sigma_fraction = range_sigma_fraction
        self.scan_interval_s = scan_interval_s
        self.max_age_s = max_age_s
        self.neighbour_beams = neighbour_beams
        self.no_return_range_m = no_return_range_m
        self.p_recede = p_recede
        self.max_object_speed_mps = max_object_speed_mps
        self.recede_tolerance_m = recede_tolerance_m
        self.recede_tolerance_fraction = recede_tolerance_fraction
        self.min_receding_scans = min_receding_scans
        self.mixed_pixel_jump_m = mixed_pixel_jump_m
        self._buffer: deque[_Past] = deque()
        self.last_n_references = 0

    @classmethod
    def from_config(cls, cfg) -> MotionDetector:
        """From a ``MotionConfig`` section."""
        skip = {"dynamic_threshold", "segment_score_k", "segment_dynamic_threshold"}
        return cls(**{k: v for k, v in cfg.model_dump().items() if k not in skip})

    def reset(self) -> None:
        self._buffer.clear()

    def _references(self, stamp_s: float) -> list[_Past]:
        """Buffered scans nearest the target ages k * scan_interval_s, k = 1..n."""
        if not self._buffer:
            return []
        stamps = np.array([p.scan.stamp_s for p in self._buffer])
        age = stamp_s - stamps
        ok = (age >= 0.5 * self.scan_interval_s) & (age > 0) & (age <= self.max_age_s)
        if not ok.any():
            return []
        cand = np.flatnonzero(ok)
        chosen: list[int] = []
        for k in range(1, self.n_previous_scans + 1):
            j = int(cand[np.argmin(np.abs(age[cand] - k * self.scan_interval_s))])
            if j not in chosen:
                chosen.append(j)
        return [self._buffer[j] for j in chosen]

    def update(self, scan: LaserScan, odom_T_laser: Pose2D) -> np.ndarray:
        """(N,) P(dynamic) of the scan's valid returns, in beam order; then remember the scan."""
        if self._buffer and scan.stamp_s < self._buffer[-1].scan.stamp_s:
            log.warning("scan stamp %.6f s before the previous one: motion history reset", scan.stamp_s)
            self.reset()
        points, beams = valid_returns(scan)
        total = np.full(points.shape[0], float(logit(self.prior)))
        refs = self._references(scan.stamp_s)
        self.last_n_references = len(refs)
        common = dict(free_margin_m=self.free_margin_m, range_sigma_m=self.range_sigma_m,
                      range_sigma_fraction=self.range_sigma_fraction,
                      neighbour_beams=self.neighbour_beams, no_return_range_m=self.no_return_range_m)
        refs = [r for r in refs if r.scan.n_beams > 0]
        if refs and points.shape[0]:
            prev_T_curs = [ref.odom_T_laser.inverse().compose(odom_T_laser) for ref in refs]
            test = _forward_test(points, prev_T_curs, [r.scan for r in refs],
                                 windows=[r.windows for r in refs], **common)
            total += _free_space_from_test(test, float(logit(self.p_hit)), float(logit(self.p_static)),
                                           float(logit(self.p_no_return))).sum(axis=0)
            if self.max_object_speed_mps > 0:
                gaps = vacated_gaps(scan, beams, prev_T_curs, [r.points_laser_m for r in refs],
                                    [r.front_ok for r in refs], free_margin_m=self.free_margin_m,
                                    neighbour_beams=self.neighbour_beams,
                                    no_return_range_m=self.no_return_range_m)
                seen, _, p_same, p_occl, _ = test
                total += receding_log_odds(
                    gaps, np.array([scan.stamp_s - r.scan.stamp_s for r in refs]), seen, p_occl, p_same,
                    log_odds_recede=float(logit(self.p_recede)), max_object_speed_mps=self.max_object_speed_mps,
                    free_margin_m=self.free_margin_m, recede_tolerance_m=self.recede_tolerance_m,
                    recede_tolerance_fraction=self.recede_tolerance_fraction,
                    min_receding_scans=self.min_receding_scans)
        mixed = mixed_pixels(scan, self.mixed_pixel_jump_m)
        if points.shape[0]:
            total[mixed] = float(logit(self.prior))
        self._remember(scan, odom_T_laser, points, ~mixed)
        return expit(total)

    def set_last_pose(self, odom_T_laser: Pose2D) -> None:
        """Replace the pose of the last scan (when ego-motion refines its predicted pose)."""
        if self._buffer:
            last = self._buffer[-1]
            self._buffer[-1] = _Past(last.scan, odom_T_laser, last.windows, last.points_laser_m, last.front_ok)

    def _remember(self, scan: LaserScan, odom_T_laser: Pose2D, points_laser_m: np.ndarray,
                  front_ok: np.ndarray) -> None:
        self._buffer.append(_Past(scan, odom_T_laser,
                                  window_ranges(scan, self.neighbour_beams, self.no_return_range_m),
                                  points_laser_m, front_ok))
        horizon = min(self.max_age_s, (self.n_previous_scans + 0.5) * self.scan_interval_s)
        while (len(self._buffer) > self.n_previous_scans + 1
               and scan.stamp_s - self._buffer[0].scan.stamp_s > horizon):
            self._buffer.popleft()
