"""The stamp pictures (Fig. 3-5, Table 1) are written as PNG files."""

from __future__ import annotations

import numpy as np
import pytest

from trackstamp.experiments.fig_stamps import plot_stamp_comparison, plot_track_stamp
from trackstamp.stamps.build import build_stamp
from trackstamp.stamps.features import stamp_features
from trackstamp.stamps.synthetic import synthetic_track


def _stamp(kind: str, seed: int):
    tr = synthetic_track(kind, np.random.default_rng(seed), n_scans=30)
    return build_stamp(tr.segments_odom, tr.sensor_origins_odom, tr.speed_mps, seed,
                       stamps_s=tr.stamps_s)


def test_plot_track_stamp_writes_png(tmp_path) -> None:
    res = _stamp("car", 0)
    out = plot_track_stamp(res, stamp_features(res.stamp), tmp_path / "car.png")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    out2 = plot_track_stamp(res, None, tmp_path / "car2.png")
    assert out2.stat().st_size > 10_000


def test_plot_comparison_writes_png(tmp_path) -> None:
    out = plot_stamp_comparison({"car": _stamp("car", 1), "pedestrian": _stamp("pedestrian", 2)},
                                tmp_path / "fig5.png")
    assert out.read_bytes()[:4] == b"\x89PNG"


def test_no_stamp_is_an_error(tmp_path) -> None:
    res = build_stamp([np.zeros((1, 2))], np.zeros((1, 2)), 0.0)
    with pytest.raises(ValueError, match="no stamp"):
        plot_track_stamp(res, None, tmp_path / "x.png")
