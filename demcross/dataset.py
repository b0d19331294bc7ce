"""The normalised dataset: one row per output step, the same declared columns for every engine.

The columns are declared once, in SCHEMA. Every adapter builds its table with `table()` (unknown names
are refused there, so a typo cannot drop a column), `normalise` gives it the declared order and types,
and the README's table is `markdown_table()` (tests/test_dataset.py checks that the two agree).

An engine's own extra quantities (platen penetration, energies, its platen heights) are kept after the
declared columns as namespaced columns `ENGINE.QUANTITY`, e.g. `reference.max_platen_penetration_ratio`;
normalise never drops one. A declared column an engine cannot produce is null (pd.NA), never a guess.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from . import atomic
from .rundir import RunDir


@dataclass(frozen=True)
class Column:
    name: str
    dtype: str  # pandas dtype; the capitalised ones (Int64, Float64) hold nulls
    unit: str
    meaning: str
    nullable: bool = False


# Platen forces along z, compression positive on both platens; counts are cumulative.
SCHEMA: tuple[Column, ...] = (
    Column("step", "int64", "1", "output step (step 0 included)"),
    Column("time_s", "float64", "s", "step x dt"),
    Column("top_force_N", "float64", "N", "force on the top platen along z, compression positive"),
    Column("bottom_force_N", "float64", "N", "force on the bottom platen along z, compression positive"),
    Column("platen_gap_m", "float64", "m", "distance between the platens"),
    Column("bonds_intact", "Int64", "1", "intact bonds", nullable=True),
    Column("bonds_broken_tension", "Int64", "1", "bonds broken in tension, cumulative; null where an engine "
           "cannot tell", nullable=True),
    Column("bonds_broken_compression", "Int64", "1", "bonds broken in compression, cumulative; null where an "
           "engine cannot tell or the law cannot break in compression (parallel-bond)", nullable=True),
    Column("bonds_broken_shear", "Int64", "1", "bonds broken in shear, cumulative; null where an engine cannot "
           "tell or the law cannot break in shear (nowicki)", nullable=True),
    Column("kinetic_energy_J", "Float64", "J", "translational kinetic energy of the spheres; null where not "
           "available", nullable=True),
    Column("rotational_kinetic_energy_J", "Float64", "J", "rotational kinetic energy of the spheres, "
           "1/2 I omega^2; 0 under a law whose spheres do not rotate (nowicki); null where not available",
           nullable=True),
    Column("side_force_N", "Float64", "N", "`confined`, `triaxial`: mean force on the four side walls, compression "
           "positive; null otherwise", nullable=True),
    Column("side_force_x_N", "Float64", "N", "`triaxial`: mean force on the two side walls normal to x, compression "
           "positive; null otherwise", nullable=True),
    Column("side_force_y_N", "Float64", "N", "`triaxial`: mean force on the two side walls normal to y, compression "
           "positive; null otherwise", nullable=True),
    Column("side_gap_x_m", "Float64", "m", "`triaxial`: distance between the planes of the two side walls normal to x "
           "(the servo moves them); null otherwise", nullable=True),
    Column("side_gap_y_m", "Float64", "m", "`triaxial`: distance between the planes of the two side walls normal to y; "
           "null otherwise", nullable=True),
    Column("radial_strain", "Float64", "1", "least-squares radial strain of the mid-height gauge's spheres "
           "(inputs/gauge.csv; demcross/loadcases/base.py) from their x, y displacements since step 0, extension "
           "positive; null where the case has no gauge (a disc, side walls) or the engine does not report it",
           nullable=True),
    Column("fragments", "Int64", "1", "connected pieces of the intact-bond graph, single spheres included "
           "(demcross/fragments.py, from the break events); null where the engine gives no events", nullable=True),
    Column("largest_fragment_mass_fraction", "Float64", "1", "the largest fragment's mass over the specimen's; "
           "null where the engine gives no events", nullable=True),
)
COLUMNS = {c.name: c.dtype for c in SCHEMA}
NULLABLE = tuple(c.name for c in SCHEMA if c.nullable)
# ENGINE.QUANTITY: an engine's extra column, kept as the engine gave it
EXTRA_COLUMN = re.compile(r"^[a-z][a-z0-9_]*\.[A-Za-z][A-Za-z0-9_]*$")


def names() -> list[str]:
    return [c.name for c in SCHEMA]


def extra_name(engine: str, quantity: str) -> str:
    name = f"{engine}.{quantity}"
    if not EXTRA_COLUMN.match(name):
        raise ValueError(f"{name!r} is not a valid extra column name ENGINE.QUANTITY")
    return name


def extra_columns(df: pd.DataFrame, engine: str | None = None) -> list[str]:
    """The namespaced extra columns of a dataset (of one engine when given), in their order."""
    return [c for c in df.columns if EXTRA_COLUMN.match(str(c)) and (engine is None or c.startswith(engine + "."))]


def table(engine: str, extra: dict | None = None, **columns) -> pd.DataFrame:
    """THE writer every adapter returns its dataset through: declared columns by name (a nullable one
    left out is null), the engine's extra quantities as ENGINE.QUANTITY."""
    unknown = sorted(set(columns) - set(COLUMNS))
    if unknown:
        raise ValueError(f"{engine}: {unknown} are not dataset columns (demcross.dataset.SCHEMA)")
    missing = [c.name for c in SCHEMA if not c.nullable and c.name not in columns]
    if missing:
        raise ValueError(f"{engine}: dataset lacks columns {missing}")
    data = {name: columns[name] for name in COLUMNS if name in columns}
    for quantity, values in (extra or {}).items():
        data[extra_name(engine, quantity)] = values
    return normalise(pd.DataFrame(data))


def normalise(df: pd.DataFrame) -> pd.DataFrame:
    """Check an adapter's table and give it the common column order and types; extra columns follow."""
    missing = [c for c in COLUMNS if c not in df.columns and c not in NULLABLE]
    if missing:
        raise ValueError(f"dataset lacks columns {missing}")
    stray = [c for c in df.columns if c not in COLUMNS and not EXTRA_COLUMN.match(str(c))]
    if stray:
        raise ValueError(f"dataset has columns {stray} that are neither declared (demcross.dataset.SCHEMA) "
                         "nor an engine's extra ENGINE.QUANTITY")
    out = pd.DataFrame()
    for col, dtype in COLUMNS.items():
        values = df[col] if col in df.columns else pd.Series([pd.NA] * len(df))
        out[col] = pd.Series(values.to_numpy(), dtype=dtype) if col not in NULLABLE else values.reset_index(drop=True).astype(dtype)
    for col in extra_columns(df):
        out[col] = df[col].reset_index(drop=True)
    if out["step"].duplicated().any() or not out["step"].is_monotonic_increasing:
        raise ValueError("dataset steps must be strictly increasing")
    return out


def markdown_table(schema: tuple[Column, ...] = SCHEMA) -> str:
    """The README's table of a schema's columns: the dataset's (SCHEMA) unless another is given."""
    rows = ["| column | unit | nullable | meaning |", "| --- | --- | --- | --- |"]
    rows += [f"| `{c.name}` | {c.unit} | {'yes' if c.nullable else 'no'} | {c.meaning} |" for c in schema]
    return "\n".join(rows)


def write_csv(df: pd.DataFrame, f) -> None:
    """`df` as CSV on the binary file `f` through pyarrow's writer: a header of the column names, every float
    in its shortest form that reads back to the same bits, null as an empty field. 12x less CPU than
    pandas' to_csv(float_format="%.17g") on 84107 break events, 0.084 s against 1.04 s (docs/benchmarks.md,
    "Break events and fragments"). Strings are written unquoted (pyarrow refuses one that would need
    quotes): for declared words only (events' modes)."""
    import pyarrow as pa
    import pyarrow.csv as pacsv

    f.write((",".join(map(str, df.columns)) + "\n").encode())
    if len(df):
        pacsv.write_csv(pa.Table.from_pandas(df, preserve_index=False), f,
                        pacsv.WriteOptions(include_header=False, quoting_style="none"))


def write(df: pd.DataFrame, run_dir: Path) -> None:
    """dataset.parquet and dataset.csv, each whole or not at all (demcross.atomic)."""
    run = RunDir(Path(run_dir))
    with atomic.replacing(run.dataset_parquet) as f:
        df.to_parquet(f, index=False)
    with atomic.replacing(run.dataset_csv, text=True) as f:
        df.to_csv(f, index=False)


def read(run_dir: Path) -> pd.DataFrame:
    return pd.read_parquet(RunDir(Path(run_dir)).dataset_parquet)


def finite_or_blowup(df: pd.DataFrame) -> str | None:
    """A reason when the numbers show the engine blew up, else None."""
    for col in ("top_force_N", "bottom_force_N", "platen_gap_m"):
        v = df[col].to_numpy(dtype=float)
        if not np.isfinite(v).all():
            step = int(df["step"].iloc[int(np.flatnonzero(~np.isfinite(v))[0])])
            return f"{col} is not finite from step {step}"
    return None
