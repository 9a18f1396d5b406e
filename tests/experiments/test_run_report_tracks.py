"""The run report's track picture: one line per track, in track-id order, coloured by label."""

from __future__ import annotations

import matplotlib
import numpy as np
import pandas as pd

from trackstamp.experiments import run_report
from trackstamp.experiments.run_report import COLOURS, plot_tracks


def test_plot_tracks_draws_each_track_in_its_style(tmp_path, monkeypatch):
    rng = np.random.default_rng(20261223)
    ids = [7, 3, 11, 5]
    obs = pd.DataFrame({"track_id": np.repeat(ids, 6), "t_s": np.tile(np.arange(6.0), 4),
                        "x_odom_m": rng.normal(size=24), "y_odom_m": rng.normal(size=24)})
    obs = obs.sample(frac=1.0, random_state=1)  # rows of tracks interleaved
    tracks = pd.DataFrame({"track_id": [3, 5, 7, 11], "label": ["car", None, "bike", "pedestrian"],
                           "persistent": [True, False, True, False]})
    drawn = {}
    close = run_report.plt.close

    def keep(fig):
        drawn["fig"] = fig
        close(fig)

    monkeypatch.setattr(run_report.plt, "close", keep)
    out = plot_tracks(obs, tracks, tmp_path / "tracks.png")
    assert out.read_bytes()[:4] == b"\x89PNG"
    (coll,) = drawn["fig"].axes[0].collections
    lines = coll.get_segments()
    assert len(lines) == 4
    for line, tid in zip(lines, sorted(ids), strict=True):  # track-id order, rows in table order
        g = obs[obs.track_id == tid]
        np.testing.assert_array_equal(line, g[["x_odom_m", "y_odom_m"]].to_numpy())
    colours = coll.get_colors()
    expected = [COLOURS["car"], "grey", COLOURS["bike"], COLOURS["pedestrian"]]
    for c, name, alpha in zip(colours, expected, [0.8, 0.3, 0.8, 0.3], strict=True):
        np.testing.assert_allclose(c, matplotlib.colors.to_rgba(name, alpha))
    np.testing.assert_allclose(coll.get_linewidths(), [1.2, 0.4, 1.2, 0.4])
