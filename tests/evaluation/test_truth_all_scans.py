"""``observation_truth`` associates all scans at once: the same owners as the per-scan rule."""

from __future__ import annotations

import numpy as np
import pandas as pd

from trackstamp.evaluation.association import associate_point_sets
from trackstamp.evaluation.truth import observation_truth

SEED = 20261223


def _scene(seed: int, n_scans: int = 40):
    """Boxes that overlap and touch, segments on them, beside them, between two of them (tied
    counts), empty segments, NaN returns, and scans without ground truth."""
    rng = np.random.default_rng(seed)
    gt_rows, obs_rows = [], []
    for k in range(n_scans):
        t = 10.0 + 0.1 * k
        n_box = int(rng.integers(1, 7))
        centres = rng.uniform(-6, 6, (n_box, 2))
        if n_box >= 2:
            centres[1] = centres[0] + rng.normal(0, 0.8, 2)  # overlapping grown boxes
        boxes = []
        for b in range(n_box):
            yaw, ln, wd = rng.uniform(-np.pi, np.pi), rng.uniform(0.4, 4.5), rng.uniform(0.4, 1.8)
            boxes.append((centres[b], yaw, ln, wd))
            if k % 9 != 4:  # some scans have no ground truth
                gt_rows.append(dict(t_s=t, object_id=f"o{b}", label=str(rng.choice(["car", "pedestrian", "bike"])),
                                    x_m=centres[b][0], y_m=centres[b][1], yaw_rad=yaw, length_m=ln, width_m=wd,
                                    speed_mps=float(rng.uniform(0, 3))))
        for s in range(int(rng.integers(0, 9))):
            kind = rng.random()
            c, yaw, ln, wd = boxes[int(rng.integers(n_box))]
            if kind < 0.05:
                px = np.zeros(0)
                py = np.zeros(0)
            else:
                n = int(rng.integers(1, 30))
                spread = rng.choice([0.3, 1.0, 3.0])
                px = c[0] + rng.normal(0, spread, n) * np.cos(yaw) * ln / 2
                py = c[1] + rng.normal(0, spread, n) * wd / 2
                if kind > 0.95:
                    px[0] = np.nan
            obs_rows.append(dict(t_s=t + rng.choice([0.0, 0.0, 2e-4, 0.05]), track_id=s, points_x_m=px,
                                 points_y_m=py))
    return pd.DataFrame(obs_rows), pd.DataFrame(gt_rows)


def _per_scan_owners(obs: pd.DataFrame, gt: pd.DataFrame, tolerance_s: float = 1e-3) -> list:
    stamps = np.unique(gt["t_s"].to_numpy())
    out = []
    for r in obs.itertuples():
        j = np.argmin(np.abs(stamps - r.t_s))
        if abs(stamps[j] - r.t_s) > tolerance_s:
            out.append(None)
            continue
        rows = gt[gt["t_s"] == stamps[j]]
        pts = np.column_stack([np.asarray(r.points_x_m, float), np.asarray(r.points_y_m, float)])
        out.append(associate_point_sets([pts], rows)[0])
    return out


def test_owners_equal_the_per_scan_rule():
    n_owned = n_none = 0
    for seed in (SEED, SEED + 1):
        obs, gt = _scene(seed)
        got = observation_truth(obs, gt)
        expected = _per_scan_owners(obs, gt)
        assert got["gt_object_id"].tolist() == expected
        n_owned += sum(e is not None for e in expected)
        n_none += sum(e is None for e in expected)
        have = got["gt_object_id"].notna().to_numpy()
        key = gt.set_index(["t_s", "object_id"])
        stamps = np.unique(gt["t_s"].to_numpy())
        near = stamps[np.abs(stamps[None, :] - obs["t_s"].to_numpy()[:, None]).argmin(axis=1)]
        want = key.loc[pd.MultiIndex.from_arrays([near[have], got["gt_object_id"][have]]), "label"].to_numpy()
        assert (got["gt_label"][have].to_numpy() == want).all()
    assert n_owned > 50 and n_none > 20  # both outcomes exercised


def test_owners_do_not_depend_on_the_index():
    """A filtered table (observations without their backfilled rows) keeps gaps in its index:
    each row keeps the owner it has in a fresh index (session 22: the owners were aligned on
    the index, so a filtered table got other rows' owners)."""
    obs, gt = _scene(SEED)
    plain = observation_truth(obs, gt)
    rng = np.random.default_rng(SEED)
    gapped = obs.set_axis(np.sort(rng.choice(10 * len(obs), len(obs), replace=False)))
    got = observation_truth(gapped, gt)
    assert got.index.equals(gapped.index)
    assert got["gt_object_id"].tolist() == plain["gt_object_id"].tolist()
    assert got["gt_label"].tolist() == plain["gt_label"].tolist()
