"""Dev script (not a test module): the datmo bags' red-car figures (RMS to its box, share
within 1 m, coverage) of ``test_perception_real_logs``, under config overrides.

Run: ``/work/venv/bin/python tests/perception/datmo_coverage.py [--set JSON]``
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

import trackstamp.config as config_mod

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
from tests.perception.test_perception_real_logs import _red_car_track  # noqa: E402

BAGS = ("overtake_ego", "overtake_red", "intersection", "parallel", "overtakes")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--set", default="{}")
    args = ap.parse_args()
    base = config_mod.TrackstampConfig
    overrides = json.loads(args.set)
    cfg = base().updated(overrides)
    config_mod.TrackstampConfig = lambda: cfg  # what _red_car_track builds
    try:
        for bag in BAGS:
            d_box, _, visible, seen = _red_car_track(ROOT.parent / "shared" / "data" / "real" / "datmo" / f"{bag}.bag")
            matched = d_box <= 1.0
            rms = float(np.sqrt(np.mean(d_box[matched] ** 2))) if matched.any() else float("nan")
            cov = float(np.isin(np.flatnonzero(visible), seen).mean())
            print(f"{bag}: RMS {rms:.3f} m, within 1 m {matched.mean():.0%} of {d_box.size}, coverage {cov:.0%}")
    finally:
        config_mod.TrackstampConfig = base


if __name__ == "__main__":
    main()
