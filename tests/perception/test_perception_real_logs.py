"""Motion detection + segmentation on real logs (../shared/data/real), against what is known."""

from __future__ import annotations

import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from trackstamp.config import ReaderConfig, TopicsConfig
from trackstamp.io.rosbag import open_log, stamp_to_s, yaw_from_quaternion
from trackstamp.perception.motion import MotionDetector, valid_returns
from trackstamp.perception.segmentation import segment_scan
from trackstamp.records import Pose2D

pytestmark = pytest.mark.shared_data


def _pose_track(path, topic: str) -> np.ndarray:
    """(K, 4) stamp_s, x, y, yaw of a PoseStamped topic."""
    rows = []
    with AnyReader([path]) as r:
        conns = [c for c in r.connections if c.topic == topic]
        for c, _, raw in r.messages(connections=conns):
            m = r.deserialize(raw, c.msgtype)
            q = m.pose.orientation
            rows.append((stamp_to_s(m.header.stamp), m.pose.position.x, m.pose.position.y,
                         yaw_from_quaternion(q.x, q.y, q.z, q.w)))
    return np.array(rows)


def test_still_robot_people_walking(shared_data):
    """leg_tracker demo: background returns (cells occupied in >= 30 % of the scans) are almost
    never dynamic; returns in rarely occupied cells (people walking) mostly are."""
    path = shared_data / "real" / "leg_tracker" / "demo_stationary_simple_environment.bag"
    if not path.is_file():
        pytest.skip(f"{path} missing")
    det = MotionDetector()
    probs, points, seg_sizes = [], [], []
    with open_log(path) as log:
        for frame in log.frames():
            p = det.update(frame.scan, Pose2D.identity())
            pts, beams = valid_returns(frame.scan)
            probs.append(p)
            points.append(pts)
            for s in segment_scan(pts, beams, p, frame.stamp_s):
                n_dyn = int((s.p_dynamic > 0.6).sum())
                if n_dyn:
                    ext = float(np.ptp(s.points_base_m, axis=0).max()) if s.n_points > 1 else 0.0
                    seg_sizes.append((ext, n_dyn))
    n_scans = len(probs)
    assert n_scans > 1000
    cells = [np.floor(p / 0.1).astype(np.int64) for p in points]
    uniq = [np.unique(c, axis=0) for c in cells]
    u, counts = np.unique(np.concatenate(uniq), axis=0, return_counts=True)
    freq_of = dict(zip(map(tuple, u), counts / n_scans, strict=True))
    freq = np.array([freq_of[tuple(k)] for c in cells for k in c])
    p_all = np.concatenate(probs)
    dyn = p_all > 0.6
    background = freq >= 0.3
    transient = freq < 0.02
    assert dyn.mean() < 0.15
    assert dyn[background].mean() < 0.005
    assert dyn[transient].mean() > 0.45
    sizes = np.array(seg_sizes)
    leg_sized = sizes[:, 0] <= 0.5
    assert sizes[leg_sized, 1].sum() / sizes[:, 1].sum() > 0.95


@pytest.mark.parametrize("bag, min_near, max_far", [("intersection", 0.9, 0.06), ("overtake_red", 0.5, 0.06)])
def test_datmo_red_car_is_dynamic(shared_data, bag, min_near, max_far):
    """The other car's returns (its motion-capture pose put into the scanner frame with
    /ego_pose) are flagged dynamic; the static lab mostly is not."""
    path = shared_data / "real" / "datmo" / f"{bag}.bag"
    if not path.is_file():
        pytest.skip(f"{path} missing")
    red = _pose_track(path, "/red_pose")
    det = MotionDetector()
    near, far = [], []
    with open_log(path, ReaderConfig(topics=TopicsConfig(pose="/ego_pose"))) as log:
        for frame in log.frames():
            p = det.update(frame.scan, frame.odom_T_base)
            if det.last_n_references == 0:
                continue
            pts, _ = valid_returns(frame.scan)
            j = int(np.argmin(np.abs(red[:, 0] - frame.stamp_s)))
            red_base = frame.odom_T_base.inverse().apply(red[j:j + 1, 1:3])[0]
            d = np.hypot(*(pts - red_base).T)
            near.append(p[d < 0.35])
            far.append(p[d > 0.8])
    near, far = np.concatenate(near), np.concatenate(far)
    assert near.size > 200
    assert np.mean(near > 0.6) > min_near
    assert np.mean(far > 0.6) < max_far
