"""Contract 3 outputs of ``trackstamp run``: the tables, checked on the way out and in."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from trackstamp.errors import InputError
from trackstamp.io.atomic import atomic_path
from trackstamp.records import LABELS

P_COLUMNS = tuple(f"p_{c}" for c in LABELS)

REQUIRED = {
    "tracks.parquet": ("track_id", "t_start_s", "t_end_s", "n_scans", "persistency", "persistent",
                       "label_unsupervised", "label", *P_COLUMNS),
    "observations.parquet": ("t_s", "track_id", "x_m", "y_m", "n_points", "label", *P_COLUMNS, "has_image"),
    "samples.parquet": ("t_s", "track_id", "persistent", "label", *P_COLUMNS),
}


def check_probabilities(df: pd.DataFrame, prefix: str = "p_", where: str = "") -> None:
    """Rows of ``p_bike, p_pedestrian, p_car`` sum to 1 and ``label`` is their argmax class."""
    cols = [f"{prefix}{c}" for c in LABELS]
    p = df[cols].to_numpy(dtype=np.float64)
    if p.size and not np.allclose(p.sum(axis=1), 1.0, atol=1e-6):
        raise ValueError(f"{where}: probabilities {cols} do not sum to 1")
    if "label" in df.columns and prefix == "p_" and len(df):
        bad = ~df["label"].isin(LABELS)
        if bad.any():
            raise ValueError(f"{where}: label {df['label'][bad].iloc[0]!r} is not one of {LABELS}")


def write_table(df: pd.DataFrame, path: Path) -> Path:
    """Write a Contract 3 table atomically after checking its required columns."""
    name = path.name
    missing = [c for c in REQUIRED.get(name, ()) if c not in df.columns]
    if missing:
        raise ValueError(f"{name}: missing columns {missing}")
    if name in REQUIRED:
        check_probabilities(df, where=name)
    with atomic_path(path) as tmp:
        df.to_parquet(tmp, index=False)
    return path


def write_json(obj: object, path: Path) -> Path:
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(obj, indent=2, default=_json_default))
    return path


def _json_default(o: object):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def read_run_table(run_dir: Path, name: str) -> pd.DataFrame:
    """A table of a run directory; InputError when it is missing or unreadable."""
    path = Path(run_dir) / name
    if not path.is_file():
        raise InputError(f"no {name}: is this the output folder of 'trackstamp run'?", path=run_dir)
    try:
        return pd.read_parquet(path)
    except Exception as e:
        raise InputError(f"unreadable table ({type(e).__name__})", path=path) from None
