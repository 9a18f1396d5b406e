"""Track persistency: the 2-state HMM forward filter of the paper's eq. (1).

States (index order everywhere): 0 = Persistent, 1 = Unpersistent. Observations: ``True`` =
Redetected (the track was associated, at this scan, with a segment the motion detector flags
dynamic), ``False`` = NonRedetected. The observation model is eq. (4),
``B = [[C1, 1 - C1], [1 - C2, C2]]`` (rows: state, columns: Redetected, NonRedetected), and

    P(X_k = j | Y_1..k) ∝ B[j, Y_k] * sum_i A[i, j] P(X_{k-1} = i | Y_1..k-1),

with ``P(X_1) ∝ B[:, Y_1] * pi`` at the first step. ``A`` is learned by counting transitions of
the annotated truth ("is the tracked thing a moving object at step k") with add-one smoothing,
as the paper does after Torralba et al. (2003).

Written by hand: a two-state forward filter is a few lines of arithmetic, and the tracker needs
it incremental and vectorised over all tracks at once, which HMM libraries (hmmlearn) do not do.

Session 20 (helper TRK10, issue 4), measured and not kept: a third observation, *unknown*, at an
update by a measurement whose every return sits at the motion detector's prior (P(dynamic) = 0.5:
no earlier beam saw the spot free or occupied, or a mixed pixel), for a track fast enough for Y's
speed part: the step is A's prediction alone, or B's NonRedetected column to a power w. Why: the
far walkers' tracks that never end persistent (41 of the 80 moving ones at tracker seed 0 on the
tuning logs, 1-2 returns, median 28 m) sit at the prior in ~40-75 % of their scans, and NonRedetected
there counts "no evidence" as evidence against them. Tracker replays, tuning logs (campus 12/77/31,
crowded 5/12), seeds 0-1 (HEAD MOTA 0.729, IDF1 0.733, false positives 335 a log, moving persistent
0.840, static clutter 0.032): w = 0: 0.712 / 0.719 / 512 / 0.865 / **0.064** (campus 77's static
persistent tracks 3 -> 12, with Redetected shares 0.01-0.06: a new track's first observation is
Redetected, P = 0.67, and the unknown steps carry it past ``min_age_s``); w = 0.5: 0.727 / 0.725 /
347 / 0.838 / 0.031; w = 0.75: 0.731 / 0.731 / 348 / 0.840 / 0.032; w = 0 only while P < 0.5 / 0.3:
0.725 / 0.726 / 396 / 0.843 / 0.044, 0.723 / 0.718 / 387 / 0.837 / 0.039. Among their informative
observations the far walkers are Redetected in ~half, still under the 61 % B needs: the gain of
w = 0 was the carried birth P, which static clutter gets as much. With w = 0 and, after the replay,
a final verdict that also needs k Redetected observations (k = 4 / 6 / 10): MOTA 0.719 / 0.721 /
0.722, false positives 455 / 443 / 434, moving persistent 0.863 / 0.860 / 0.854, clutter 0.053 /
0.050 / 0.046 (the clutter it lifts is Redetected at 25-50 % of its updates, far mixed pixels at
30-40 m); unknown only at a track speed of 0.8 m/s: 0.715, 432, 0.849, 0.041 (k = 6: 0.723, 378,
0.843, 0.032); only within 25 m: 0.725, 349, 0.833, 0.033 (both effects are beyond 25 m); only
where the track's chain passes the motion test without its line test / with a 0.5 m line: 0.726,
344, 0.828, 0.027 / 0.730, 336, 0.834, 0.031 (the chain is too young or too short at most of those
updates). MOTA stays at or under HEAD's 0.729 in every variant.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
from numba import njit

PERSISTENT, UNPERSISTENT = 0, 1

DEFAULT_TRANSITION_MATRIX: np.ndarray = np.array([[0.9926, 0.0074], [0.0026, 0.9974]])
"""Default ``A`` (rows: from state, columns: to state; Persistent first).

PLACEHOLDER pending the design profile (issue 5, item 6, builds it and chooses the design
seed): the value here was learned with :func:`truth_sequences` + :func:`learn_transition_matrix`
on the front end's tracks (MotionDetector, segment_scan, Tracker defaults) over 120 s of the
simulator's ``design`` scenario, seed 0 (1064 tracks; transition counts
[[8978, 66], [44, 16975]]). A is close to the identity because a track's truth changes state
(an object stops or starts, a track slides off its object) a few times per thousand scans at
37.5 Hz. The profile's learned matrix should be passed to ``Tracker.from_config``.
"""


def observation_matrix(c1: float = 0.8, c2: float = 0.6) -> np.ndarray:
    """Eq. (4): ``B[i, l] = P(Y = l | X = i)``, rows Persistent/Unpersistent, columns
    Redetected/NonRedetected."""
    if not (0.0 < c1 < 1.0 and 0.0 < c2 < 1.0):
        raise ValueError(f"C1, C2 must lie in (0, 1), got {c1}, {c2}")
    return np.array([[c1, 1.0 - c1], [1.0 - c2, c2]])


def _check_stochastic(m: np.ndarray, name: str, shape: tuple[int, ...]) -> np.ndarray:
    m = np.asarray(m, dtype=np.float64)
    if m.shape != shape or not np.all(np.isfinite(m)) or np.any(m < 0):
        raise ValueError(f"{name}: expected a non-negative finite array of shape {shape}, got {m.shape}")
    if not np.allclose(m.sum(axis=-1), 1.0, atol=1e-9):
        raise ValueError(f"{name}: rows must sum to 1")
    return m


def transition_counts_from_tracks(state_sequences: Iterable[np.ndarray]) -> np.ndarray:
    """(2, 2) int counts ``n[i, j]`` of transitions i -> j between consecutive steps.

    ``state_sequences``: one (K,) bool array per annotated track, ``True`` where the tracked
    thing is a moving object at step k (state Persistent), ``False`` otherwise. A track of a
    static clutter blob is all ``False``; a pedestrian who stops for a while is ``True`` then
    ``False`` then ``True``. Sequences shorter than 2 contribute nothing.
    """
    counts = np.zeros((2, 2), dtype=np.int64)
    for seq in state_sequences:
        s = np.asarray(seq, dtype=bool).ravel()
        if s.size < 2:
            continue
        # state index: 0 = Persistent (True), 1 = Unpersistent (False)
        idx = np.where(s, PERSISTENT, UNPERSISTENT)
        np.add.at(counts, (idx[:-1], idx[1:]), 1)
    return counts


def truth_sequences(observations, groundtruth, match_threshold_m: float = 1.0,
                    moving_speed_mps: float = 0.3, n_steps: dict | None = None) -> dict[int, np.ndarray]:
    """Per track, the annotated truth "is the tracked thing a moving object at step k".

    ``observations``: a table with ``t_s, track_id, x_m, y_m`` (base_link, one row per scan a
    segment updated the track: the tracker's TrackObservations); ``groundtruth``: Contract 2
    (box centre, yaw, size and ``speed_mps`` in base_link at ``t_s``). At each observation the
    truth is True when the observed centroid lies within ``match_threshold_m`` of a box (0 inside)
    whose object moves faster than ``moving_speed_mps``. Returns {track_id: (K,) bool} in time
    order, ready for :func:`learn_transition_matrix`. Scans where a track coasted carry no
    observation; counting on updated scans only drops those steps (the truth rarely changes
    while a track coasts).
    """
    import pandas as pd

    obs = observations.sort_values(["track_id", "t_s"], kind="stable")
    gt = groundtruth
    gkey = np.round(gt["t_s"].to_numpy(np.float64) * 1e6).astype(np.int64)
    okey = np.round(obs["t_s"].to_numpy(np.float64) * 1e6).astype(np.int64)
    truth = np.zeros(len(obs), dtype=bool)
    gidx = pd.Series(np.arange(len(gt))).groupby(gkey).indices
    ox, oy = obs["x_m"].to_numpy(np.float64), obs["y_m"].to_numpy(np.float64)
    gx, gy = gt["x_m"].to_numpy(np.float64), gt["y_m"].to_numpy(np.float64)
    gyaw, gl, gw = (gt[c].to_numpy(np.float64) for c in ("yaw_rad", "length_m", "width_m"))
    moving = gt["speed_mps"].to_numpy(np.float64) > moving_speed_mps
    for key, oi in pd.Series(np.arange(len(obs))).groupby(okey).indices.items():  # per scan
        gi = gidx.get(key)
        if gi is None:
            continue
        c, s = np.cos(gyaw[gi]), np.sin(gyaw[gi])
        dx = ox[oi][:, None] - gx[gi][None]
        dy = oy[oi][:, None] - gy[gi][None]
        lx = np.maximum(np.abs(c * dx + s * dy) - gl[gi] / 2, 0)
        ly = np.maximum(np.abs(-s * dx + c * dy) - gw[gi] / 2, 0)
        d = np.hypot(lx, ly)
        j = np.argmin(d, axis=1)
        truth[oi] = (d[np.arange(len(oi)), j] <= match_threshold_m) & moving[gi][j]
    tid = obs["track_id"].to_numpy()
    return {int(t): truth[tid == t] for t in np.unique(tid)}


def learn_transition_matrix(state_sequences: Iterable[np.ndarray], pseudo_count: float = 1.0) -> np.ndarray:
    """(2, 2) row-stochastic ``A[i, j] = P(X_k = j | X_{k-1} = i)`` by counting transitions in
    annotated truth sequences (see :func:`transition_counts_from_tracks`), with add-one
    (``pseudo_count``) smoothing so that unseen transitions keep a small probability."""
    counts = transition_counts_from_tracks(state_sequences).astype(np.float64) + pseudo_count
    return counts / counts.sum(axis=1, keepdims=True)


def forward_filter(
    observations: np.ndarray,
    transition_matrix: np.ndarray = DEFAULT_TRANSITION_MATRIX,
    observation_model: np.ndarray | None = None,
    prior: np.ndarray | tuple[float, float] = (0.5, 0.5),
) -> np.ndarray:
    """(K,) ``P(X_k = Persistent | Y_1..k)`` for one track's (K,) bool observation sequence
    (``True`` = Redetected), by eq. (1)."""
    a = _check_stochastic(transition_matrix, "transition_matrix", (2, 2))
    b = _check_stochastic(observation_matrix() if observation_model is None else observation_model,
                          "observation_model", (2, 2))
    pi = _check_stochastic(np.asarray(prior, dtype=np.float64), "prior", (2,))
    y = np.asarray(observations, dtype=bool).ravel()
    out = np.empty(y.size)
    p = None
    for k in range(y.size):  # a recursion over time: inherently sequential, 2 states
        p = initial_update(y[k:k + 1], b, pi)[0] if p is None else forward_update(
            np.array([p]), y[k:k + 1], a, b)[0]
        out[k] = p
    return out


def initial_update(observations: np.ndarray, observation_model: np.ndarray,
                   prior: np.ndarray | tuple[float, float] = (0.5, 0.5)) -> np.ndarray:
    """(T,) P(Persistent) after the first observation of T new tracks: ∝ B[:, Y_1] * pi."""
    b = np.asarray(observation_model, dtype=np.float64)
    pi = np.asarray(prior, dtype=np.float64)
    col = np.where(np.asarray(observations, dtype=bool), 0, 1)
    num = b[PERSISTENT, col] * pi[PERSISTENT]
    return num / (num + b[UNPERSISTENT, col] * pi[UNPERSISTENT])


def forward_update(p_persistent: np.ndarray, observations: np.ndarray,
                   transition_matrix: np.ndarray, observation_model: np.ndarray) -> np.ndarray:
    """One step of eq. (1) for T tracks at once: (T,) P(Persistent | Y_1..k-1) and (T,) bool
    Y_k -> (T,) P(Persistent | Y_1..k)."""
    a = np.asarray(transition_matrix, dtype=np.float64)
    b = np.asarray(observation_model, dtype=np.float64)
    p = np.asarray(p_persistent, dtype=np.float64)
    pred_p = p * a[PERSISTENT, PERSISTENT] + (1.0 - p) * a[UNPERSISTENT, PERSISTENT]
    col = np.where(np.asarray(observations, dtype=bool), 0, 1)
    num = b[PERSISTENT, col] * pred_p
    return num / (num + b[UNPERSISTENT, col] * (1.0 - pred_p))


@njit(cache=True, error_model="numpy")
def forward_update_kernel(p_persistent, observations, transition_matrix, observation_model,
                          out):  # pragma: no cover - compiled
    """:func:`forward_update` per track into ``out`` (compiled, for the tracker's fused step): the
    same operations in the same order, so the same values bit for bit
    (``tests/tracking/test_speedt_exact.py``)."""
    a, b = transition_matrix, observation_model
    for i in range(p_persistent.shape[0]):
        p = p_persistent[i]
        pred_p = p * a[PERSISTENT, PERSISTENT] + (1.0 - p) * a[UNPERSISTENT, PERSISTENT]
        col = 0 if observations[i] else 1
        num = b[PERSISTENT, col] * pred_p
        out[i] = num / (num + b[UNPERSISTENT, col] * (1.0 - pred_p))


class HMMPersistency:
    """The tracker's persistency collaborator: holds A, B and pi, updates all tracks at once.

    ``min_age_s`` and ``threshold`` define a finished track's verdict: its ``persistency`` is
    the maximum of P(Persistent) over the steps at which the track is at least ``min_age_s``
    old (stamp minus its first step's stamp; the final value is useless: a track ends after
    ``max_missed_s`` of NonRedetected scans, which drives it down however persistent the track
    was), and it is ``persistent`` when that reaches ``threshold``. An age rather than a step
    count: the same duration whatever the laser's rate (37.5 Hz simulated, 12.8 Hz datmo bags).

    A track *observed* for less than ``min_age_s`` (its last update came younger) has only coasting
    steps in that window: rule (a) ends it after ``max_missed_s`` of NonRedetected steps, so its
    maximum there is the decayed value and it never ended persistent. With ``young_min_scans > 0``
    such a track with at least that many updates is persistent when P(Persistent) after its last
    update (eq. (1) given every observation it had, :meth:`verdict`'s ``p_seen``) reached
    ``threshold``: its state when last seen, before the deletion timer, as the paper's X_k "given
    observations until time k". Session 11 (helper PERS, ``tests/tracking/pers_breakdown.py``):
    of the tracks of moving objects not ending persistent (tuning logs campus 12/77/31 + crowded
    5/12, tracker seeds 0/1: 172), 44 were such young fragments (Redetected share 0.67, median 0.41 s
    observed), 113 had too few Redetected observations (median share 0.20; deleted by rule (b)
    at 1.56 s), 15 were second tracks of an object with a persistent one. Offline verdicts
    (``pers_verdicts.py``, seeds 0/1), tuning / validation (campus 53/44 + crowded 41): moving
    tracks ending persistent 0.782 -> 0.797 / 0.829 -> 0.834, static clutter 0.037 / 0.025
    unchanged, MOTA 0.712 -> 0.714 / 0.771 -> 0.772 at 8 updates; at 1 update 0.805 / 0.834 but
    clutter 0.025 -> 0.029 on validation (a one-scan track keeps its start's P = 0.67); P at the
    last observation for every track (not only young ones): moving 0.339 / 0.311, MOTA 0.339 /
    0.282 (most walkers are Redetected in a minority of scans, and their P sinks between runs).
    """

    def __init__(self, transition_matrix: np.ndarray = DEFAULT_TRANSITION_MATRIX, c1: float = 0.8,
                 c2: float = 0.6, prior_persistent: float = 0.5, threshold: float = 0.5,
                 min_age_s: float = 0.76, young_min_scans: int = 0) -> None:
        self.transition_matrix = _check_stochastic(transition_matrix, "transition_matrix", (2, 2))
        self.observation_model = observation_matrix(c1, c2)
        self.prior = np.array([prior_persistent, 1.0 - prior_persistent])
        self.threshold = float(threshold)
        self.min_age_s = float(min_age_s)
        if young_min_scans < 0:
            raise ValueError(f"young_min_scans must be >= 0, got {young_min_scans}")
        self.young_min_scans = int(young_min_scans)

    def verdict(self, age_s: float, observed_s: float, n_scans: int, p_max: float, p_now: float,
                p_seen: float) -> tuple[float, bool]:
        """A finished track's (persistency, persistent): ``age_s`` its last HMM step's stamp minus
        its first, ``observed_s`` its last update's, ``n_scans`` its updates, ``p_max`` the maximum
        of P from ``min_age_s`` on, ``p_now`` P at its last step, ``p_seen`` P after its last update."""
        enough = age_s >= self.min_age_s
        pers = float(p_max) if enough else float(p_now)
        persistent = enough and pers >= self.threshold
        if (self.young_min_scans and not persistent and observed_s < self.min_age_s
                and n_scans >= self.young_min_scans and p_seen >= self.threshold):
            return float(p_seen), True
        return pers, bool(persistent)

    @classmethod
    def from_config(cls, cfg, transition_matrix: np.ndarray | None = None) -> HMMPersistency:
        """From a ``PersistencyConfig``; ``transition_matrix`` from the design profile."""
        a = DEFAULT_TRANSITION_MATRIX if transition_matrix is None else np.asarray(transition_matrix)
        return cls(a, c1=cfg.c1, c2=cfg.c2, prior_persistent=cfg.prior_persistent,
                   threshold=cfg.threshold, min_age_s=cfg.min_age_s, young_min_scans=cfg.young_min_scans)

    def initial(self, observations: np.ndarray) -> np.ndarray:
        return initial_update(observations, self.observation_model, self.prior)

    def update(self, p_persistent: np.ndarray, observations: np.ndarray) -> np.ndarray:
        return forward_update(p_persistent, observations, self.transition_matrix, self.observation_model)
