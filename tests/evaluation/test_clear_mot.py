"""The hand-written CLEAR MOT events against motmetrics' own accumulator, the oracle.

``clear_mot_events`` must give motmetrics 1.4.0's events table row for row (so every figure
motmetrics computes from it is the same), and ``evaluate_tracking`` must give the figures of the
per-frame path it replaced (kept here, ``_reference_tracking``, as the oracle).
"""

from __future__ import annotations

import math

import motmetrics as mm
import numpy as np
import pandas as pd
import pytest

import trackstamp.evaluation.clear_mot as clear_mot
from trackstamp.evaluation.clear_mot import clear_mot_events
from trackstamp.evaluation.metrics import (
    MOT_METRICS,
    _clean,
    _inputs,
    _persistency,
    evaluate_tracking,
)
from trackstamp.geometry.boxes import (
    distance_points_to_boxes,
    distance_points_to_boxes_paired,
    points_in_boxes,
    points_in_boxes_paired,
)
from trackstamp.records import LABELS, Pose2D

SEED = 20261223


# ---------------------------------------------------------------------------------------------
# random sequences: (frame id, object ids, hypothesis ids, (objects, hypotheses) distances)


def _tracked_sequence(rng: np.random.Generator, n_frames: int = 160) -> list:
    """Objects that come and go (occlusions), hypotheses that follow them with identity swaps,
    losses and re-acquisitions under new ids, false hypotheses, tied and NaN / inf distances,
    empty frames and frames with only objects or only hypotheses."""
    n_obj = 7
    owner = {o: o + 100 for o in range(n_obj)}  # object -> hypothesis id following it
    next_hid = 200
    frames = []
    for f in range(n_frames):
        if rng.random() < 0.05:
            frames.append((f * 3, [], [], np.zeros((0, 0))))  # an empty frame
            continue
        present = [o for o in range(n_obj) if rng.random() < 0.8]
        if rng.random() < 0.08 and len(present) >= 2:  # two tracks swap objects
            a, b = rng.choice(present, 2, replace=False)
            owner[a], owner[b] = owner[b], owner[a]
        if rng.random() < 0.05:  # a track is lost and its object re-acquired under a new id
            o = int(rng.integers(n_obj))
            owner[o] = next_hid
            next_hid += 1
        hyps = [owner[o] for o in present if rng.random() < 0.85]
        hyps += [int(h) for h in rng.choice(np.arange(300, 306), int(rng.integers(0, 3)), replace=False)]
        if rng.random() < 0.1:
            present = []  # only hypotheses
        elif rng.random() < 0.05:
            hyps = []  # only objects
        hyps = list(rng.permutation(hyps)) if hyps else []
        d = np.full((len(present), len(hyps)), np.nan)
        for i, o in enumerate(present):
            for j, h in enumerate(hyps):
                if h == owner[o]:
                    d[i, j] = rng.choice([0.0, 0.25, 0.5, rng.random()])
                elif rng.random() < 0.25:  # a neighbour within the threshold; quantised: ties
                    d[i, j] = rng.choice([0.0, 0.5, 0.75, 1.0])
        d[rng.random(d.shape) < 0.05] = np.nan
        d[rng.random(d.shape) < 0.03] = np.inf
        frames.append((f * 3, present, [int(h) for h in hyps], d))
    return frames


def _dense_sequence(rng: np.random.Generator, n_frames: int = 120) -> list:
    """Small pools of ids drawn at random every frame, many candidate pairs with tied distances:
    the assignment is ambiguous in most frames (switches, transfers, ascends, migrations)."""
    frames = []
    for f in range(n_frames):
        oids = sorted(rng.choice(12, int(rng.integers(0, 6)), replace=False).tolist())
        hids = rng.choice(np.arange(50, 62), int(rng.integers(0, 6)), replace=False).tolist()
        d = rng.choice([0.0, 0.5, 0.5, 1.0, np.nan, np.nan, np.nan], size=(len(oids), len(hids)))
        frames.append((f, oids, hids, d))
    return frames


def _oracle(frames: list) -> pd.DataFrame:
    acc = mm.MOTAccumulator(auto_id=False)
    for f, oids, hids, d in frames:
        acc.update(oids, hids, d, frameid=f)
    return acc.events


def _flat(frames: list) -> dict:
    """The sequence as ``clear_mot_events`` takes it (every matrix entry a pair, NaN included)."""
    of, oi, hf, hi, po, ph, pdist = [], [], [], [], [], [], []
    for f, oids, hids, d in frames:
        o0, h0 = len(oi), len(hi)
        of += [f] * len(oids)
        oi += list(oids)
        hf += [f] * len(hids)
        hi += list(hids)
        for i in range(len(oids)):
            for j in range(len(hids)):
                po.append(o0 + i)
                ph.append(h0 + j)
                pdist.append(d[i, j])
    rev = np.arange(len(po))[::-1]  # pairs in any order
    return dict(obj_frame=of, obj_id=oi, hyp_frame=hf, hyp_id=hi, pair_obj=np.array(po, int)[rev],
                pair_hyp=np.array(ph, int)[rev], pair_dist=np.array(pdist, float)[rev],
                frames=[f for f, *_ in frames])


def _figures(events: pd.DataFrame) -> dict:
    row = mm.metrics.create().compute(events, metrics=list(MOT_METRICS), return_dataframe=False)
    return {m: _clean(row[m]) for m in MOT_METRICS}


@pytest.mark.parametrize("kind", ["tracked", "dense"])
@pytest.mark.parametrize("seed", [SEED, SEED + 1, SEED + 2])
def test_events_and_figures_equal_motmetrics_accumulator(kind, seed, monkeypatch):
    rng = np.random.default_rng(seed)
    frames = _tracked_sequence(rng) if kind == "tracked" else _dense_sequence(rng)
    solved = []
    solver = clear_mot.linear_sum_assignment
    monkeypatch.setattr(clear_mot, "linear_sum_assignment", lambda c: solved.append(c.shape) or solver(c))
    ours = clear_mot_events(**_flat(frames))
    expected = _oracle(frames)
    pd.testing.assert_frame_equal(ours, expected, check_exact=True)
    assert _figures(ours) == _figures(expected)
    assert solved, "no frame needed the assignment solver: ties and ambiguity were not exercised"
    types = set(expected["Type"].astype(str))
    assert {"MATCH", "SWITCH", "MISS", "FP", "TRANSFER"} <= types
    if kind == "dense":
        assert {"ASCEND", "MIGRATE"} <= types


def test_every_event_type_occurs_across_the_random_sequences():
    types = set()
    for seed in range(SEED, SEED + 3):
        for make in (_tracked_sequence, _dense_sequence):
            types |= set(_oracle(make(np.random.default_rng(seed)))["Type"].astype(str))
    assert types == {"RAW", "MATCH", "SWITCH", "MISS", "FP", "TRANSFER", "ASCEND", "MIGRATE"}


def test_default_frames_are_the_non_empty_ones_and_string_free_ids():
    frames = [f for f in _tracked_sequence(np.random.default_rng(SEED), 60) if len(f[1]) or len(f[2])]
    flat = _flat(frames)
    del flat["frames"]
    pd.testing.assert_frame_equal(clear_mot_events(**flat), _oracle(frames), check_exact=True)


def test_bad_input_is_named():
    with pytest.raises(ValueError, match="hypothesis 5 twice in frame 0"):
        clear_mot_events([0], [1], [0, 0], [5, 5], [0], [0], [0.1])
    with pytest.raises(ValueError, match="different frames"):
        clear_mot_events([0], [1], [1], [5], [0], [0], [0.1])
    with pytest.raises(ValueError, match="not sorted"):
        clear_mot_events([1, 0], [1, 2], [], [], [], [], [])
    with pytest.raises(ValueError, match="not in frames"):
        clear_mot_events([0, 2], [1, 2], [], [], [], [], [], frames=[0, 1])


def test_paired_box_figures_equal_the_matrix_ones_bit_for_bit():
    rng = np.random.default_rng(SEED)
    pts = rng.normal(0, 10, (37, 2))
    c, yaw = rng.normal(0, 10, (23, 2)), rng.uniform(-4, 4, 23)
    ln, wd = rng.uniform(0.3, 5, 23), rng.uniform(0.3, 2, 23)
    full = distance_points_to_boxes(pts, c, yaw, ln, wd, margin_m=0.2)
    i, j = np.meshgrid(np.arange(37), np.arange(23), indexing="ij")
    i, j = i.ravel(), j.ravel()
    paired = distance_points_to_boxes_paired(pts[i], c[j], yaw[j], ln[j], wd[j], margin_m=0.2)
    assert np.array_equal(paired, full.ravel())
    inside = points_in_boxes(pts, c, yaw, ln, wd, margin_m=0.2)
    assert inside.any() and not inside.all()
    assert np.array_equal(points_in_boxes_paired(pts[i], c[j], yaw[j], ln[j], wd[j], margin_m=0.2), inside.ravel())
    with pytest.raises(ValueError, match="3 points for 2 boxes"):
        distance_points_to_boxes_paired(pts[:3], c[:2], yaw[:2], ln[:2], wd[:2])


# ---------------------------------------------------------------------------------------------
# evaluate_tracking against the per-frame motmetrics path it replaced


def _reference_tracking(obs, gt, *, match_threshold_m=1.0, tracks=None, **settings) -> dict:
    """The previous ``evaluate_tracking``: one box-distance matrix and one motmetrics
    ``MOTAccumulator.update`` per scan and subset. Returns the figure blocks and persistency."""
    kw = dict(max_range_m=None, fov_deg=None, moving_speed_mps=0.3, base_T_sensor=None, min_returns=1,
              persistent_only=False) | settings
    inp = _inputs(obs, gt, tracks=tracks, **kw)
    thr = match_threshold_m
    g_ids = inp.g_ids.tolist()
    accs = {name: mm.MOTAccumulator(auto_id=False) for name in inp.masks}
    used = dict.fromkeys(inp.masks, 0)
    obs_order, gt_order = np.argsort(inp.obs_key, kind="stable"), np.argsort(inp.gt_key, kind="stable")
    o_sorted, g_sorted = inp.obs_key[obs_order], inp.gt_key[gt_order]
    near_moving = np.zeros(len(obs), dtype=bool)
    for f, k in enumerate(inp.keys):
        oi = obs_order[np.searchsorted(o_sorted, k):np.searchsorted(o_sorted, k, "right")]
        gi = gt_order[np.searchsorted(g_sorted, k):np.searchsorted(g_sorted, k, "right")]
        if gi.size and oi.size:
            dist = distance_points_to_boxes(np.column_stack([inp.o_x[oi], inp.o_y[oi]]), inp.g_xy[gi],
                                            inp.g_yaw[gi], inp.g_len[gi], inp.g_wid[gi])
            nearest = np.argmin(dist, axis=1)
            near_d = dist[np.arange(oi.size), nearest]
            near_moving[oi] = (near_d <= thr) & inp.g_moving[gi[nearest]] & inp.g_known[gi[nearest]]
        else:
            dist = np.zeros((oi.size, gi.size))
        for name, mask in inp.masks.items():
            sel = mask[gi]
            h = inp.hyp_ok[name][oi]
            hyp_ids, hyp_view, d_s, d_dc = inp.o_tid[oi][h], inp.o_view[oi][h], dist[h][:, sel], dist[h][:, ~sel]
            if hyp_ids.size:
                inf = np.full(hyp_ids.size, np.inf)
                near_s = d_s.min(axis=1) if d_s.shape[1] else inf
                near_dc = d_dc.min(axis=1) if d_dc.shape[1] else inf
                keep = (hyp_view | (near_s <= thr)) & ~((near_dc <= thr) & (near_dc < near_s))
                if not inp.keep_unmatched[name]:
                    keep &= near_s <= thr
                hyp_ids, d_s = hyp_ids[keep], d_s[keep]
            obj_ids = [g_ids[j] for j in gi[sel]]
            if hyp_ids.size == 0 and len(obj_ids) == 0:
                continue
            accs[name].update(obj_ids, hyp_ids.tolist(), np.where(d_s <= thr, d_s, np.nan).T, frameid=f)
            used[name] += 1
    blocks = {name: (_figures(acc.events) if used[name] else None) for name, acc in accs.items()}
    return {"blocks": blocks, "persistency": _persistency(obs, inp.o_view, near_moving, tracks)}


def _simulated_run(seed: int, n_scans: int = 150):
    """Ground truth of walkers, bikes and cars crossing in front of a sensor (some parked, some
    of an unknown label, some occluded) and a tracker's output on it: noisy near-side
    centroids, identity swaps, broken tracks, ghosts, tracks on parked cars, a few NaN rows."""
    rng = np.random.default_rng(seed)
    n_obj = 14
    lab = rng.choice(["car", "pedestrian", "bike", "tree"], n_obj, p=[0.4, 0.35, 0.2, 0.05])
    size = {"car": (4.5, 1.8), "pedestrian": (0.5, 0.5), "bike": (1.8, 0.6), "tree": (1.0, 1.0)}
    speed = {"car": 6.0, "pedestrian": 1.3, "bike": 4.0, "tree": 0.0}
    p0 = np.column_stack([rng.uniform(-5, 35, n_obj), rng.uniform(-25, 25, n_obj)])
    heading = rng.uniform(-np.pi, np.pi, n_obj)
    v = np.array([speed[x] for x in lab]) * (rng.random(n_obj) > 0.2)  # some stand still
    gt_rows, obs_rows = [], []
    track_of = {o: o for o in range(n_obj)}
    next_tid = 100
    for k in range(n_scans):
        t = 50.0 + k / 37.5
        if rng.random() < 0.03:  # two tracks swap objects
            a, b = rng.choice(n_obj, 2, replace=False)
            track_of[a], track_of[b] = track_of[b], track_of[a]
        if rng.random() < 0.03:  # a broken track: the object gets a new one
            track_of[int(rng.integers(n_obj))] = next_tid
            next_tid += 1
        for o in range(n_obj):
            if rng.random() < 0.05:
                continue  # object absent from this scan's ground truth
            ln, wd = size[lab[o]]
            x, y = p0[o] + v[o] * (k / 37.5) * np.array([np.cos(heading[o]), np.sin(heading[o])])
            gt_rows.append(dict(t_s=t, object_id=f"o{o}", label=lab[o], x_m=x, y_m=y, yaw_rad=heading[o],
                                length_m=ln, width_m=wd, speed_mps=v[o] * (rng.random() > 0.05),
                                n_returns=int(rng.random() > 0.1) * 5))
            if rng.random() < 0.85:  # tracked: a point near the box's near side
                r = np.hypot(x, y)
                off = 0.5 * min(ln, wd) * np.array([x, y]) / max(r, 1e-6)
                ox, oy = np.array([x, y]) - off + rng.normal(0, 0.3, 2)
                if rng.random() < 0.01:
                    ox = np.nan
                obs_rows.append(dict(t_s=t, track_id=track_of[o], x_m=ox, y_m=oy, label=lab[o] if lab[o] != "tree"
                                     else "car"))
        for g in range(int(rng.integers(0, 3))):  # ghosts
            obs_rows.append(dict(t_s=t, track_id=900 + g, x_m=rng.uniform(0, 30), y_m=rng.uniform(-20, 20),
                                 label=str(rng.choice(LABELS))))
    gt = pd.DataFrame(gt_rows)
    obs = pd.DataFrame(obs_rows)
    ids = obs["track_id"].unique()
    tracks = pd.DataFrame({"track_id": ids, "persistent": rng.random(ids.size) < 0.7})
    return obs, gt, tracks


def _same(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        return a == b or (math.isnan(a) and math.isnan(b))
    return a == b


@pytest.mark.parametrize("seed", [SEED, pytest.param(SEED + 7, marks=pytest.mark.slow)])
def test_evaluate_tracking_equals_the_per_frame_motmetrics_path(seed):
    obs, gt, tracks = _simulated_run(seed)
    settings = [
        dict(max_range_m=30.0, fov_deg=180.5, base_T_sensor=Pose2D(3.55, 0.0, 0.0), tracks=tracks),
        dict(max_range_m=30.0, fov_deg=180.5, base_T_sensor=Pose2D(3.55, 0.0, 0.0), tracks=tracks,
             persistent_only=True),
        dict(match_threshold_m=0.5, tracks=tracks),
    ]
    for kw in settings:
        for hyp in (obs.drop(columns="label"), obs):  # per-class figures without / with labels
            got = evaluate_tracking(hyp, gt, **kw)
            ref = _reference_tracking(hyp, gt, **kw)
            blocks = {"all": got["all"], "moving": got["moving"]}
            blocks.update({f"class:{c}": got["per_class"][c] for c in LABELS})
            blocks.update({f"moving:{c}": got["moving_per_class"][c] for c in LABELS})
            assert blocks.keys() == ref["blocks"].keys()
            for name, block in blocks.items():
                assert (block is None) == (ref["blocks"][name] is None), name
                if block is not None:
                    assert all(_same(block[m], ref["blocks"][name][m]) for m in MOT_METRICS), (name, block)
            assert got["persistency"] == ref["persistency"]
    # the figures are not trivial: switches, misses and false positives all occur
    assert got["all"]["num_switches"] > 0 and got["all"]["num_misses"] > 0
    assert got["all"]["num_false_positives"] > 0


def test_two_rows_of_one_track_at_one_stamp_are_refused():
    obs, gt, _ = _simulated_run(SEED, n_scans=5)
    twice = pd.concat([obs, obs.iloc[[3]]], ignore_index=True)
    with pytest.raises(ValueError, match=r"observations: track .* has two rows at t_s="):
        evaluate_tracking(twice, gt)
