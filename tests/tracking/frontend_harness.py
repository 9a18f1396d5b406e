"""Shared by the experiment scripts in this folder (not a test module): the pipeline's
laser-only stream with its front end instrumented, and their common command line."""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable
from pathlib import Path

import numpy as np

from trackstamp.config import TrackstampConfig
from trackstamp.learning.profile import load_default_profile
from trackstamp.pipeline import run as run_mod


def instrumented_stream(log: Path, config: TrackstampConfig, a: np.ndarray, instrument: Callable[[object], None]):
    """``pipeline.run.stream_log`` over ``log`` (laser only, HMM transition matrix ``a``) with
    ``instrument(front_end)`` called on the front end it builds, before the first scan (to
    wrap its collaborators)."""
    orig = run_mod.make_front_end

    def instrumented(*args, **kw):
        fe = orig(*args, **kw)
        instrument(fe)
        return fe

    run_mod.make_front_end = instrumented
    try:
        return run_mod.stream_log(log, config, a, use_camera=False)
    finally:
        run_mod.make_front_end = orig


def log_arguments(parser: argparse.ArgumentParser | None = None) -> tuple[argparse.Namespace, TrackstampConfig,
                                                                           np.ndarray]:
    """Parse ``LOG [LOG ...] [--set JSON]`` (plus the parser's own options): (args, the config
    with the JSON overrides, the shipped profile's HMM transition matrix)."""
    ap = parser if parser is not None else argparse.ArgumentParser()
    ap.add_argument("logs", nargs="+", type=Path)
    ap.add_argument("--set", default="{}", help="JSON config overrides")
    args = ap.parse_args()
    return args, TrackstampConfig().updated(json.loads(args.set)), load_default_profile().transition_array()
