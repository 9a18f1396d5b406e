"""Returns on the vehicle itself: beams that see its own body (a bumper, a mount, a cable).

A real robot's laser often sees parts of the robot at the edges of its field of view. Those
returns sit at one range on the same beams while the vehicle drives, so in the odom frame they
move with it: the motion detector calls them dynamic, the tracker follows them and its HMM
makes them persistent "objects" travelling with the ego. On the leg_tracker bag
``negative_2.bag`` (a robot driving among no people, three 270 deg lasers at 7.5 Hz) the edge
beams return 0.12-0.88 m in 97-100 % of the scans, and 8-12 % of all tracks ended persistent,
15 of them within 1 m of the laser. With this mask (session 23): persistent tracks 27 / 25 / 36 ->
23 / 25 / 21 (left / rear / right laser), within 1 m 6 / 2 / 7 -> 1 / 0 / 2; it never fires on
the simulator's logs nor on the datmo bags (``tests/perception/test_self_returns.py``).

Each beam keeps, per ``bin_m`` of range up to ``max_range_m``, the share of its returns that
fell there, remembered over the last ``memory_m`` of the laser's motion (metres travelled plus
radians turned times 1 m; exponential weights per metre, so a still vehicle learns nothing and
a thing standing still beside it is never taken for it). A return is the vehicle's when its
bin and the two beside it hold at least ``min_share`` of its beam's returns: the body returns
to the same few centimetres scan after scan, while a static surface slides along the beam as
the vehicle moves, and a car pacing the vehicle drifts through the bins (the datmo scale car
overtaking 0.3-0.7 m beside the laser). And only bins hit in the log's first ``startup_s`` can be
the vehicle's: the body is there from the start, a car pacing the vehicle comes later (without
this rule, or with 1-2 m of memory, the datmo car beside the laser was taken for the ego: overtakes'
RMS 0.13 -> 0.19 m, parallel's coverage 97 -> 89 %). Bins, not one mean range, because real bodies are not
rigid points: on negative_2 one part swings between 0.61 and 0.88 m and one beam alternates
between two parts 0.31 and 0.44 m away; its thin edge parts let a beam past to 3-10 m in ~10 %
of the scans. A nearer return than the body's (something stepping into the beam) falls in
another bin and is kept. The vehicle's returns stay in the scan (the beam did end there, so the
motion detector's free-space test stays right) and are left out of segmentation and scan
odometry (``FrontEnd``). A wall alongside a straight drive stays in its bins too and is left
out while it does: static, so no loss to the tracker.

ROS users filter these with ``laser_filters`` (box or angular-bounds filters configured by
hand per robot); this finds them from the scans, as no library here does, and is written by
hand: one compiled pass over the beams a scan (2.6 us a scan on the bench's crowded log, where it
finds nothing).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from trackstamp.records import LaserScan, Pose2D


@njit(cache=True, error_model="numpy")
def _own_kernel(r, share, total, alpha, bin_m, min_share, candidate, starting, own):  # pragma: no cover - compiled
    """One scan's update of every beam's range-bin shares ``share`` (n, n_bins) and their sum
    ``total`` (the beam's near share) by weight ``alpha``; ``own`` set for the returns whose bin
    and its neighbours hold ``min_share`` and are a ``candidate`` (n, n_bins): bins hit while
    ``starting``. Returns how many there are."""
    n_bins = share.shape[1]
    max_range = n_bins * bin_m
    n_own = 0
    keep = 1.0 - alpha
    for b in range(r.shape[0]):
        v = r[b]
        own[b] = False
        if not (math.isfinite(v) and v > 0.0):
            continue  # no return: nothing learned
        near = v <= max_range
        if not near and total[b] < 1e-6:
            continue  # nothing near on this beam, nor remembered
        for j in range(n_bins):
            share[b, j] *= keep
        total[b] *= keep
        if not near:
            continue
        j = min(int(v / bin_m), n_bins - 1)
        if starting:
            candidate[b, j] = True
        share[b, j] += alpha
        total[b] += alpha
        s = share[b, j]
        known = candidate[b, j]
        if j > 0:
            s += share[b, j - 1]
            known = known or candidate[b, j - 1]
        if j + 1 < n_bins:
            s += share[b, j + 1]
            known = known or candidate[b, j + 1]
        if s >= min_share and known:
            own[b] = True
            n_own += 1
    return n_own


class SelfReturnMask:
    """Per scan, which beams' returns are on the vehicle itself (module docstring): ``update``
    returns an (N,) bool array, or None when there are none (the common case)."""

    def __init__(self, max_range_m: float = 1.0, bin_m: float = 0.05, min_share: float = 0.4,
                 memory_m: float = 4.0, startup_s: float = 1.0) -> None:
        for name, v in (("max_range_m", max_range_m), ("bin_m", bin_m), ("memory_m", memory_m),
                        ("startup_s", startup_s)):
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be finite and > 0, got {v}")
        if not 0 < min_share <= 1:
            raise ValueError(f"min_share must be in (0, 1], got {min_share}")
        self.bin_m = float(bin_m)
        self.n_bins = max(1, int(math.ceil(max_range_m / bin_m)))
        self.max_range_m = self.n_bins * self.bin_m
        self.min_share = float(min_share)
        self.memory_m = float(memory_m)
        self.startup_s = float(startup_s)
        self._t0 = math.nan
        self._candidate = np.zeros((0, self.n_bins), dtype=np.bool_)
        self._share = np.zeros((0, self.n_bins))
        self._total = np.zeros(0)
        self._own = np.empty(0, dtype=np.bool_)
        self._last_pose: Pose2D | None = None
        self.n_own_last = 0
        """Returns of the last scan found on the vehicle."""

    @classmethod
    def from_config(cls, cfg) -> SelfReturnMask | None:
        """The mask of a ``SelfReturnsConfig``; None when it is off."""
        if not cfg.enabled:
            return None
        return cls(cfg.max_range_m, cfg.bin_m, cfg.min_share, cfg.memory_m, cfg.startup_s)

    def update(self, scan: LaserScan, odom_T_laser: Pose2D) -> np.ndarray | None:
        """Learn from ``scan`` (seen from ``odom_T_laser``) as far as the laser moved since the
        last scan; the returns on the vehicle, or None. A scan of another length starts anew."""
        r = scan.ranges_m
        n = r.shape[0]
        if self._total.shape[0] != n:
            self._share, self._total = np.zeros((n, self.n_bins)), np.zeros(n)
            self._candidate = np.zeros((n, self.n_bins), dtype=np.bool_)
            self._t0 = float(scan.stamp_s)
            self._own = np.zeros(n, dtype=np.bool_)
            self._last_pose = None
        last, self._last_pose = self._last_pose, odom_T_laser
        moved = 0.0
        if last is not None:
            turn = abs((odom_T_laser.yaw_rad - last.yaw_rad + math.pi) % (2.0 * math.pi) - math.pi)
            moved = math.hypot(odom_T_laser.x_m - last.x_m, odom_T_laser.y_m - last.y_m) + turn * 1.0
            if not math.isfinite(moved):
                moved = 0.0
        alpha = 1.0 - math.exp(-moved / self.memory_m)
        starting = bool(scan.stamp_s - self._t0 <= self.startup_s)
        self.n_own_last = _own_kernel(np.ascontiguousarray(r, dtype=np.float64), self._share, self._total, alpha,
                                      self.bin_m, self.min_share, self._candidate, starting, self._own)
        return self._own if self.n_own_last else None
