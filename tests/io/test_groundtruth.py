"""Contract 2: ground truth read, written and validated."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from trackstamp.errors import InputError
from trackstamp.io.groundtruth import COLUMNS, read_groundtruth, write_groundtruth


def _table(n: int = 6) -> pd.DataFrame:
    return pd.DataFrame({
        "t_s": np.repeat([0.1, 0.2], n // 2), "object_id": np.tile(np.arange(n // 2), 2),
        "label": ["car", "pedestrian", "bike"] * 2, "x_m": np.linspace(1, 6, n), "y_m": 0.5,
        "yaw_rad": 0.1, "length_m": 4.0, "width_m": 1.8, "speed_mps": 3.0,
    })


@pytest.mark.parametrize("suffix", [".parquet", ".csv"])
def test_round_trip(tmp_path, suffix):
    df = _table()
    path = write_groundtruth(df, tmp_path / f"groundtruth{suffix}")
    back = read_groundtruth(path)
    assert list(back.columns) == list(COLUMNS)
    np.testing.assert_allclose(back["x_m"], np.sort(df["x_m"].to_numpy()))
    assert back["object_id"].dtype == np.int64
    assert set(back["label"]) == {"car", "pedestrian", "bike"}
    assert read_groundtruth(tmp_path).shape == back.shape  # a folder holding it


def test_other_labels_are_ignored_and_speed_is_optional(tmp_path):
    df = _table().drop(columns="speed_mps")
    df.loc[0, "label"] = "tree"
    back = read_groundtruth(write_groundtruth(df, tmp_path / "gt.csv"))
    assert len(back) == 5 and back["speed_mps"].isna().all()


@pytest.mark.parametrize("breakage, message", [
    (lambda d: d.drop(columns="yaw_rad"), "missing column"),
    (lambda d: d.assign(x_m=[1.0, np.nan, 2, 3, 4, 5]), "non-finite value at row 1"),
    (lambda d: d.assign(width_m=[1.0, 1, 1, -1, 1, 1]), "box size must be positive"),
    (lambda d: d.assign(t_s=["0.1", "abc", "0.2", "0.2", "0.2", "0.2"]), "not a number at row 1"),
])
def test_bad_tables_name_the_problem(tmp_path, breakage, message):
    path = tmp_path / "gt.csv"
    breakage(_table()).to_csv(path, index=False)
    with pytest.raises(InputError, match=message) as e:
        read_groundtruth(path)
    assert str(path) in str(e.value)


def test_unreadable_and_missing(tmp_path):
    bad = tmp_path / "gt.parquet"
    bad.write_bytes(b"not parquet at all")
    with pytest.raises(InputError, match="unreadable"):
        read_groundtruth(bad)
    with pytest.raises(InputError, match="not found"):
        read_groundtruth(tmp_path / "none.csv")
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(InputError, match="no groundtruth"):
        read_groundtruth(empty)


def test_failed_write_leaves_nothing(tmp_path):
    df = _table().assign(length_m=0.0)
    with pytest.raises(InputError):
        write_groundtruth(df, tmp_path / "gt.parquet")
    assert list(tmp_path.iterdir()) == []
