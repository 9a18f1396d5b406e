"""CLEAR MOT with box distance: generate a known tracker output, recover the known figures."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from trackstamp.evaluation.metrics import evaluate_tracking
from trackstamp.geometry.boxes import distance_points_to_boxes, points_in_boxes

SEED = 20261213


def _scene(n_scans: int = 60, dt: float = 0.1, seed: int = SEED) -> pd.DataFrame:
    """Two cars and a pedestrian moving, one parked car, in base_link."""
    rng = np.random.default_rng(seed)
    rows = []
    objs = [  # id, label, x0, y0, vx, vy, length, width
        (1, "car", 8.0, 3.0, 2.0, 0.0, 4.5, 1.8),
        (2, "car", 20.0, -4.0, -3.0, 0.0, 4.2, 1.7),
        (3, "pedestrian", 5.0, -2.0, 0.0, 1.2, 0.5, 0.5),
        (4, "car", 12.0, 8.0, 0.0, 0.0, 4.0, 1.8),
    ]
    for k in range(n_scans):
        t = 100.0 + k * dt
        for oid, lab, x0, y0, vx, vy, ln, wd in objs:
            rows.append(dict(t_s=t, object_id=oid, label=lab, x_m=x0 + vx * k * dt + rng.normal(0, 0.01),
                             y_m=y0 + vy * k * dt, yaw_rad=float(np.arctan2(vy, vx)) if (vx or vy) else 0.3,
                             length_m=ln, width_m=wd, speed_mps=float(np.hypot(vx, vy))))
    return pd.DataFrame(rows)


def _near_side_observations(gt: pd.DataFrame, id_map: dict | None = None) -> pd.DataFrame:
    """A perfect tracker: the centroid of the visible near-side returns of each box."""
    rows = []
    for r in gt.itertuples():
        c, s = np.cos(r.yaw_rad), np.sin(r.yaw_rad)
        corners = np.array([[r.x_m + c * a * r.length_m / 2 - s * b * r.width_m / 2,
                             r.y_m + s * a * r.length_m / 2 + c * b * r.width_m / 2]
                            for a in (-1, 1) for b in (-1, 1)])
        near = corners[np.argsort(np.hypot(corners[:, 0], corners[:, 1]))[:2]].mean(axis=0)
        tid = r.object_id if id_map is None else id_map(r)
        rows.append(dict(t_s=r.t_s, track_id=tid, x_m=near[0], y_m=near[1], persistent=r.speed_mps > 0.3))
    return pd.DataFrame(rows)


def test_boxes_geometry():
    pts = np.array([[0.0, 0.0], [2.5, 0.0], [0.0, 1.5], [3.0, 2.0]])
    inside = points_in_boxes(pts, [[0.0, 0.0]], [0.0], [4.0], [2.0])
    assert inside[:, 0].tolist() == [True, False, False, False]
    d = distance_points_to_boxes(pts, [[0.0, 0.0]], [0.0], [4.0], [2.0])[:, 0]
    np.testing.assert_allclose(d, [0.0, 0.5, 0.5, np.hypot(1.0, 1.0)])
    # rotated by 90 degrees: length along y
    d90 = distance_points_to_boxes(pts, [[0.0, 0.0]], [np.pi / 2], [4.0], [2.0])[:, 0]
    np.testing.assert_allclose(d90, [0.0, 1.5, 0.0, np.hypot(2.0, 0.0)], atol=1e-12)
    assert points_in_boxes(np.array([[2.2, 0.0]]), [[0.0, 0.0]], [0.0], [4.0], [2.0], margin_m=0.3)[0, 0]


def test_perfect_tracker_scores_one_though_centroids_are_far_from_centres():
    gt = _scene()
    obs = _near_side_observations(gt)
    # the observations are ~1 m or more from the car centres: centre distance would fail
    car = gt.label.to_numpy() == "car"
    assert np.median(np.hypot(obs.x_m - gt.x_m, obs.y_m - gt.y_m)[car]) > 0.9
    m = evaluate_tracking(obs, gt)
    json.dumps(m)  # ready for metrics.json
    assert m["all"]["mota"] == pytest.approx(1.0)
    assert m["all"]["idf1"] == pytest.approx(1.0)
    assert m["all"]["motp"] == pytest.approx(0.0, abs=1e-9)
    assert m["all"]["num_switches"] == 0
    assert m["moving"]["mota"] == pytest.approx(1.0)
    # the parked car's track is don't-care in the moving subset: no false positive
    assert m["moving"]["num_false_positives"] == 0
    assert m["moving"]["num_unique_objects"] == 3
    assert m["per_class"]["pedestrian"]["mota"] == pytest.approx(1.0)
    assert m["per_class"]["bike"] is None
    assert m["persistency"]["precision"] == 1.0 and m["persistency"]["recall"] == 1.0
    # Contract 2 allows string ids (motmetrics itself only takes numbers)
    m_str = evaluate_tracking(obs.assign(track_id=obs.track_id.map(lambda i: f"t{i}")),
                              gt.assign(object_id=gt.object_id.map(lambda i: f"obj{i}")))
    assert m_str["all"]["mota"] == pytest.approx(1.0) and m_str["all"]["num_unique_objects"] == 4


def test_id_swap_and_false_positives_are_counted():
    gt = _scene(n_scans=60)
    t_swap = gt.t_s.unique()[30]

    def ids(r):  # tracks of objects 1 and 2 swap identities half-way
        if r.t_s >= t_swap and r.object_id in (1, 2):
            return 3 - r.object_id
        return r.object_id

    obs = _near_side_observations(gt, ids)
    ghost = pd.DataFrame(dict(t_s=gt.t_s.unique()[:10], track_id=99, x_m=-10.0, y_m=-10.0, persistent=True))
    obs = pd.concat([obs, ghost], ignore_index=True)
    m = evaluate_tracking(obs, gt)
    assert m["all"]["num_switches"] == 2
    assert m["all"]["num_false_positives"] == 10
    assert m["all"]["num_misses"] == 0
    n_obj = len(gt)
    assert m["all"]["mota"] == pytest.approx(1.0 - (2 + 10) / n_obj)
    assert m["all"]["idf1"] < 0.9
    # the ghost is a persistent track of nothing: persistency precision < 1
    assert m["persistency"]["precision"] == pytest.approx(3 / 4)


def test_misses_threshold_and_field_of_view():
    gt = _scene(n_scans=20)
    obs = _near_side_observations(gt)
    # pedestrian track displaced 1.5 m from its box: a miss and a false positive per scan
    ped = gt.label.to_numpy() == "pedestrian"
    obs.loc[ped, "x_m"] += 1.75
    m = evaluate_tracking(obs, gt)
    assert m["per_class"]["pedestrian"]["num_misses"] == 20
    assert m["per_class"]["pedestrian"]["num_matches"] == 0
    assert m["all"]["num_false_positives"] == 20
    m2 = evaluate_tracking(obs, gt, match_threshold_m=2.0)
    assert m2["per_class"]["pedestrian"]["num_matches"] == 20
    # a 30-degree field of view around x keeps only objects near the x axis
    m3 = evaluate_tracking(_near_side_observations(gt), gt, fov_deg=30.0, max_range_m=15.0)
    assert m3["all"]["mota"] == pytest.approx(1.0)
    assert m3["all"]["num_objects"] < m["all"]["num_objects"]
    assert m3["fov_deg"] == 30.0


def test_without_speed_moving_is_none():
    gt = _scene(n_scans=5).drop(columns="speed_mps")
    m = evaluate_tracking(_near_side_observations(_scene(n_scans=5)), gt)
    assert m["moving"] is None and m["all"]["mota"] == pytest.approx(1.0)
    with pytest.raises(ValueError):
        evaluate_tracking(pd.DataFrame({"t_s": [0.0]}), gt)


def test_per_class_false_positives_follow_hypothesis_labels():
    gt = _scene(n_scans=20)
    obs = _near_side_observations(gt)
    ghost = pd.DataFrame(dict(t_s=gt.t_s.unique()[:10], track_id=99, x_m=-10.0, y_m=-10.0, persistent=False))
    unlabelled = pd.concat([obs, ghost], ignore_index=True)
    m = evaluate_tracking(unlabelled, gt)
    assert m["all"]["num_false_positives"] == 10
    assert m["per_class"]["pedestrian"]["num_false_positives"] == 0  # a track of no class
    labels = dict(zip(gt.object_id, gt.label, strict=False))
    obs = obs.assign(label=[labels[t] for t in obs.track_id])
    labelled = pd.concat([obs, ghost.assign(label="pedestrian")], ignore_index=True)
    m = evaluate_tracking(labelled, gt)
    assert m["per_class"]["pedestrian"]["num_false_positives"] == 10
    assert m["per_class"]["car"]["num_false_positives"] == 0
    assert m["per_class"]["car"]["mota"] == pytest.approx(1.0)
    # a car track labelled pedestrian is a miss for cars; for pedestrians it lies on a
    # don't-care object (a car), so it is dropped, not counted twice
    wrong = labelled.copy()
    wrong.loc[wrong.track_id == 1, "label"] = "pedestrian"
    m = evaluate_tracking(wrong, gt)
    assert m["per_class"]["car"]["num_misses"] == 20
    assert m["per_class"]["pedestrian"]["num_false_positives"] == 10


def test_sensor_origin_and_occluded_objects_are_dont_care():
    gt = _scene(n_scans=20)
    obs = _near_side_observations(gt)
    # a sensor 5 m ahead of base_link looking forward: the pedestrian at x=5, y<0 is beside it
    from trackstamp.records import Pose2D

    m = evaluate_tracking(obs, gt, fov_deg=60.0, base_T_sensor=Pose2D(5.0, 0.0, 0.0))
    assert m["per_class"]["pedestrian"] is None or m["per_class"]["pedestrian"]["num_objects"] == 0
    assert m["all"]["mota"] == pytest.approx(1.0)
    # occluded: no returns on object 2; without its track it is no miss when n_returns says so
    gt2 = gt.assign(n_returns=np.where(gt.object_id == 2, 0, 10))
    obs2 = obs[obs.track_id != 2]
    assert evaluate_tracking(obs2, gt)["all"]["num_misses"] == 20
    m2 = evaluate_tracking(obs2, gt2)
    assert m2["all"]["num_misses"] == 0 and m2["all"]["mota"] == pytest.approx(1.0)


def test_persistent_only_drops_unpersistent_tracks():
    gt = _scene(n_scans=20)
    obs = _near_side_observations(gt)
    ghost = pd.DataFrame(dict(t_s=gt.t_s.unique()[:10], track_id=99, x_m=-10.0, y_m=-10.0, persistent=False))
    obs = pd.concat([obs, ghost], ignore_index=True)
    assert evaluate_tracking(obs, gt)["all"]["num_false_positives"] == 10
    m = evaluate_tracking(obs, gt, persistent_only=True)
    assert m["all"]["num_false_positives"] == 0
    # the parked car's track is not persistent either: its object becomes a miss
    assert m["all"]["num_misses"] == 20
    assert m["persistency"]["n_tracks"] == 5 and m["persistency"]["fraction_static_persistent"] == 0.0
