"""Contract 2 segment-to-object rule: the box grown by 0.3 m holding most of the returns."""

from __future__ import annotations

import numpy as np
import pandas as pd

from trackstamp.evaluation.association import associate_segments
from trackstamp.records import Segment

SEED = 4


def _seg(points):
    p = np.asarray(points, float)
    return Segment(0.0, p, np.arange(len(p)), np.full(len(p), 0.5))


def test_segments_get_the_box_holding_most_returns():
    rng = np.random.default_rng(SEED)
    gt = pd.DataFrame(dict(t_s=0.0, object_id=["car7", "ped3"], label=["car", "pedestrian"],
                           x_m=[10.0, 4.0], y_m=[0.0, 2.0], yaw_rad=[np.pi / 2, 0.0],
                           length_m=[4.0, 0.5], width_m=[2.0, 0.5]))
    # near side of the rotated car (length along y): x = 9.0, returns 0.2 m outside the box
    car_side = np.column_stack([np.full(20, 8.8), np.linspace(-1.9, 1.9, 20)])
    ped = np.array([4.0, 2.0]) + rng.normal(0, 0.1, (8, 2))
    wall = np.column_stack([np.linspace(-5, 5, 30), np.full(30, -6.0)])
    # a segment with 3 of 7 returns on the pedestrian's grown box: no strict majority
    mixed = np.vstack([ped[:3], np.array([[6.0, 4.0]] * 4)])
    # a segment 0.4 m off the car's side: outside the 0.3 m margin
    far = np.column_stack([np.full(5, 8.6), np.linspace(-1, 1, 5)])
    ids = associate_segments([_seg(car_side), _seg(ped), _seg(wall), _seg(mixed), _seg(far)], gt)
    assert ids == ["car7", "ped3", None, None, None]
    assert associate_segments([], gt) == []
    assert associate_segments([_seg(ped)], gt.iloc[:0]) == [None]
