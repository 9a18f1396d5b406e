"""Ground truth (Contract 2): one row per object per laser scan, Parquet or CSV, validated."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from trackstamp.errors import InputError
from trackstamp.io.atomic import atomic_path
from trackstamp.records import LABELS

REQUIRED_FLOAT = ("t_s", "x_m", "y_m", "yaw_rad", "length_m", "width_m")
OPTIONAL_FLOAT = ("speed_mps",)
COLUMNS = ("t_s", "object_id", "label", "x_m", "y_m", "yaw_rad", "length_m", "width_m", "speed_mps")
OPTIONAL_INT = ("n_returns",)
"""``n_returns``: laser returns on the object in that scan (the simulator writes it); rows with
0 are objects the laser could not see (occluded, behind it, out of range): evaluation can
leave them out, as KITTI's don't-care regions."""


def validate_groundtruth(df: pd.DataFrame, source: object = "<groundtruth>") -> pd.DataFrame:
    """Check columns, types and values; return a normalised copy.

    Rows whose label is not one of ``LABELS`` are dropped (Contract 2: others are ignored).
    Raises InputError naming the file, the column and the first bad row.
    """
    missing = [c for c in ("t_s", "object_id", "label", *REQUIRED_FLOAT[1:]) if c not in df.columns]
    if missing:
        raise InputError(f"missing column(s) {', '.join(missing)}", path=source)
    out = pd.DataFrame(index=df.index)
    for col in (*REQUIRED_FLOAT, *OPTIONAL_FLOAT):
        if col not in df.columns:
            continue
        try:
            values = pd.to_numeric(df[col], errors="raise").astype(np.float64)
        except (ValueError, TypeError):
            bad = pd.to_numeric(df[col], errors="coerce").isna() & df[col].notna()
            row = int(np.flatnonzero(bad.to_numpy())[0]) if bad.any() else 0
            raise InputError(f"column {col}: not a number at row {row} ({df[col].iloc[row]!r})",
                             path=source) from None
        v = values.to_numpy()
        finite = np.isfinite(v) | (np.isnan(v) if col in OPTIONAL_FLOAT else False)
        if not finite.all():
            row = int(np.flatnonzero(~finite)[0])
            raise InputError(f"column {col}: non-finite value at row {row}", path=source)
        out[col] = values
    if (out["length_m"] <= 0).any() or (out["width_m"] <= 0).any():
        row = int(np.flatnonzero(((out["length_m"] <= 0) | (out["width_m"] <= 0)).to_numpy())[0])
        raise InputError(f"box size must be positive (row {row})", path=source)
    ids = df["object_id"]
    if ids.isna().any():
        raise InputError(f"column object_id: missing at row {int(np.flatnonzero(ids.isna())[0])}", path=source)
    if pd.api.types.is_integer_dtype(ids) or pd.api.types.is_float_dtype(ids):
        if pd.api.types.is_float_dtype(ids) and not np.all(np.mod(ids.to_numpy(), 1) == 0):
            raise InputError("column object_id: must be integers or strings", path=source)
        out["object_id"] = ids.astype(np.int64)
    else:
        out["object_id"] = ids.astype(str)
    labels = df["label"].astype(str).str.strip().str.lower()
    out["label"] = labels
    out = out[labels.isin(LABELS)]
    if "speed_mps" not in out.columns:
        out["speed_mps"] = np.nan
    extra = []
    for col in OPTIONAL_INT:
        if col in df.columns:
            v = pd.to_numeric(df.loc[out.index, col], errors="coerce")
            if v.isna().any() or (v < 0).any():
                raise InputError(f"column {col}: must be non-negative integers", path=source)
            out[col] = v.astype(np.int64)
            extra.append(col)
    out = out[[*COLUMNS, *extra]].sort_values(["t_s", "object_id"], kind="stable").reset_index(drop=True)
    return out


def read_groundtruth(path: Path | str) -> pd.DataFrame:
    """Read ``groundtruth.parquet`` / ``.csv`` (or a bag directory holding one) and validate it."""
    p = Path(path)
    if p.is_dir():
        for name in ("groundtruth.parquet", "groundtruth.csv"):
            if (p / name).is_file():
                p = p / name
                break
        else:
            raise InputError("no groundtruth.parquet or groundtruth.csv in this folder", path=p)
    if not p.exists():
        raise InputError("ground truth file not found", path=p)
    try:
        if p.suffix.lower() == ".parquet":
            df = pd.read_parquet(p)
        elif p.suffix.lower() == ".csv":
            df = pd.read_csv(p)
        else:
            raise InputError("ground truth must be .parquet or .csv", path=p)
    except InputError:
        raise
    except Exception as e:  # pyarrow / pandas raise many kinds for a corrupt file
        raise InputError(f"unreadable ground truth ({type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''})",
                         path=p) from None
    return validate_groundtruth(df, source=p)


def write_groundtruth(df: pd.DataFrame, path: Path | str) -> Path:
    """Validate and write atomically; the format follows the suffix (.parquet or .csv)."""
    p = Path(path)
    clean = validate_groundtruth(df, source=p)
    with atomic_path(p) as tmp:
        if p.suffix.lower() == ".csv":
            clean.to_csv(tmp, index=False)
        else:
            clean.to_parquet(tmp, index=False)
    return p


__all__ = ["COLUMNS", "read_groundtruth", "validate_groundtruth", "write_groundtruth"]
