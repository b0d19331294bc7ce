"""The normalised dataset: one row per output step, the same columns for every engine."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pandas as pd

# Platen forces along z, compression positive on both platens; counts are cumulative.
COLUMNS = {
    "step": "int64",
    "time_s": "float64",
    "top_force_N": "float64",
    "bottom_force_N": "float64",
    "platen_gap_m": "float64",
    "bonds_intact": "Int64",
    "bonds_broken_tension": "Int64",
    "bonds_broken_compression": "Int64",
    "kinetic_energy_J": "Float64",
    "side_force_N": "Float64",  # confined: mean force on the four side walls, compression positive; else null
}
NULLABLE = ("bonds_broken_tension", "bonds_broken_compression", "kinetic_energy_J", "bonds_intact", "side_force_N")


def normalise(df: pd.DataFrame) -> pd.DataFrame:
    """Check an adapter's table and give it the common column order and types."""
    missing = [c for c in COLUMNS if c not in df.columns and c not in NULLABLE]
    if missing:
        raise ValueError(f"dataset lacks columns {missing}")
    out = pd.DataFrame()
    for col, dtype in COLUMNS.items():
        values = df[col] if col in df.columns else pd.Series([pd.NA] * len(df))
        out[col] = pd.Series(values.to_numpy(), dtype=dtype) if col not in NULLABLE else values.reset_index(drop=True).astype(dtype)
    if out["step"].duplicated().any() or not out["step"].is_monotonic_increasing:
        raise ValueError("dataset steps must be strictly increasing")
    return out


def write(df: pd.DataFrame, run_dir: Path) -> None:
    """dataset.parquet and dataset.csv, each written to a temporary name and renamed into place."""
    for name, writer in (
        ("dataset.parquet", lambda p: df.to_parquet(p, index=False)),
        ("dataset.csv", lambda p: df.to_csv(p, index=False)),
    ):
        final = Path(run_dir) / name
        tmp = final.with_name(name + ".tmp")
        writer(tmp)
        os.replace(tmp, final)


def read(run_dir: Path) -> pd.DataFrame:
    return pd.read_parquet(Path(run_dir) / "dataset.parquet")


def finite_or_blowup(df: pd.DataFrame) -> str | None:
    """A reason when the numbers show the engine blew up, else None."""
    for col in ("top_force_N", "bottom_force_N", "platen_gap_m"):
        v = df[col].to_numpy(dtype=float)
        if not np.isfinite(v).all():
            step = int(df["step"].iloc[int(np.flatnonzero(~np.isfinite(v))[0])])
            return f"{col} is not finite from step {step}"
    return None
