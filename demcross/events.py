"""Break events: one row per broken bond, the same declared columns for every engine and law.

A run directory holds `events.parquet` and `events.csv`: every bond that broke, with the step whose break
test broke it, the bond and its two spheres, the bond's midpoint at the break, how it broke (MODES) and
what the engine knows at the break (its extension, forces, stresses; null where the engine does not
tell). The columns are declared once, in SCHEMA; the README's table is `markdown_table()`.

How events reach the run directory:

* the engine writes a **break log** while it runs, one line per break, as cheap as the break itself (no
  per-step dump of the bonds): text files `raw/breaks*.txt` (one per process where the engine runs in
  several), whose first line names the columns, separated by single spaces, and each further line is one
  break. Required columns BREAK_LOG_REQUIRED: `step i j mode x y z` (`i`, `j` the engine's sphere ids,
  `mode` a word of MODES, `x y z` the midpoint of the two centres at the positions the break test saw);
  optional: `bond` (the bond's row in inputs/bonds.csv, when the engine knows it) and any nullable
  column of SCHEMA by its name; `nan` is null. Floats with 17 significant digits (%.17g).
  The reference solver, the LIGGGHTS styles (and the LAMMPS plugin), and the YADE and ESyS-Particle
  drivers all write this one format;
* the adapter reads it purely with `read_break_logs` (which maps each sphere pair to its bond row and
  refuses a log that names a pair that is not a bond, or a bond twice) and returns the table as
  `Results.events`;
* the runner checks the events against the dataset's own bond counts (`check_against_dataset`: the
  events with step <= s are exactly the bonds the engine counts as broken at dataset row s, mode by
  mode where the engine counts modes) and writes the two files (`write`).

`step` is the step whose forces the break test was part of (time step x dt): a bond broken at step s is
no longer intact in the dataset's row for step s.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from . import atomic, dataset
from .dataset import Column, markdown_table as _markdown_table
from .errors import EngineFailure
from .rundir import RunDir

#: how a bond can break: stretched apart, pushed together, sheared (the parallel bond's shear criterion)
MODES = ("tension", "compression", "shear")

SCHEMA: tuple[Column, ...] = (
    Column("step", "int64", "1", "the step whose break test broke the bond; the dataset's row for this step "
           "no longer counts it intact"),
    Column("time_s", "float64", "s", "step x dt"),
    Column("bond", "int64", "1", "the bond's row in inputs/bonds.csv"),
    Column("i", "int64", "1", "its first sphere (row of inputs/particles.csv, as bonds.csv's i)"),
    Column("j", "int64", "1", "its second sphere (bonds.csv's j)"),
    Column("x", "float64", "m", "midpoint of the two centres at the break, x"),
    Column("y", "float64", "m", "midpoint at the break, y"),
    Column("z", "float64", "m", "midpoint at the break, z"),
    Column("mode", "string", "", "how it broke: `tension`, `compression` or `shear`"),
    Column("extension_m", "Float64", "m", "l - l0 at the break (negative: compressed); null where the engine "
           "does not tell", nullable=True),
    Column("normal_force_N", "Float64", "N", "the bond's normal force at the break test, tension positive; "
           "null where the engine does not tell", nullable=True),
    Column("shear_force_N", "Float64", "N", "magnitude of the bond's shear force at the break test; null "
           "where the engine does not tell or the law has none (nowicki)", nullable=True),
    Column("normal_stress_Pa", "Float64", "Pa", "the largest normal stress the break test compared with "
           "the tensile strength (parallel bond: F_n/A + |M_b| R/I); null where the law breaks on "
           "distances (nowicki) or the engine does not tell", nullable=True),
    Column("shear_stress_Pa", "Float64", "Pa", "the largest shear stress the break test compared with the "
           "shear strength (parallel bond: |F_s|/A + |M_t| R/J); null where the law breaks on distances "
           "(nowicki) or the engine does not tell", nullable=True),
)
COLUMNS = {c.name: c.dtype for c in SCHEMA}
NULLABLE = tuple(c.name for c in SCHEMA if c.nullable)
#: the columns every break log has, in this order
BREAK_LOG_REQUIRED = ("step", "i", "j", "mode", "x", "y", "z")
#: what a break log may add: the bond's row, and what the engine knows at the break
BREAK_LOG_OPTIONAL = ("bond",) + NULLABLE
#: the break log of an engine that runs as one process (engines running as several write raw/breaks.RANK.txt)
BREAK_LOG = "breaks.txt"
BREAK_LOG_GLOB = "breaks*.txt"


def names() -> list[str]:
    return [c.name for c in SCHEMA]


def markdown_table() -> str:
    """The README's events table, generated from SCHEMA."""
    return _markdown_table(SCHEMA)


def empty() -> pd.DataFrame:
    """The events of a run in which no bond broke: every column, no row."""
    return normalise(pd.DataFrame({c: [] for c in COLUMNS}))


def table(engine: str, dt: float, **columns) -> pd.DataFrame:
    """THE writer every adapter returns its events through: declared columns by name (time_s is step x dt,
    a nullable column left out is null), normalised and sorted by step, then bond."""
    unknown = sorted(set(columns) - set(COLUMNS))
    if unknown:
        raise ValueError(f"{engine}: {unknown} are not event columns (demcross.events.SCHEMA)")
    if "time_s" in columns:
        raise ValueError(f"{engine}: time_s is step x dt, not given")
    missing = [c.name for c in SCHEMA if not c.nullable and c.name not in columns and c.name != "time_s"]
    if missing:
        raise ValueError(f"{engine}: events lack columns {missing}")
    data = {name: columns[name] for name in COLUMNS if name in columns}
    data["time_s"] = np.asarray(columns["step"], dtype=np.int64) * float(dt)
    return normalise(pd.DataFrame(data))


def normalise(df: pd.DataFrame) -> pd.DataFrame:
    """The declared column order and types, rows sorted by (step, bond); refuses unknown modes, stray
    columns and a bond that breaks twice."""
    missing = [c for c in COLUMNS if c not in df.columns and c not in NULLABLE]
    if missing:
        raise ValueError(f"events lack columns {missing}")
    stray = [c for c in df.columns if c not in COLUMNS]
    if stray:
        raise ValueError(f"events have columns {stray} that are not declared (demcross.events.SCHEMA)")
    out = pd.DataFrame()
    for col, dtype in COLUMNS.items():
        values = df[col] if col in df.columns else pd.Series([pd.NA] * len(df), dtype="Float64")
        values = values.reset_index(drop=True)
        if col in NULLABLE:
            values = pd.to_numeric(values, errors="raise").astype(dtype)
        out[col] = values.astype(dtype)
    bad = sorted(set(out["mode"].dropna()) - set(MODES))
    if bad or out["mode"].isna().any():
        raise ValueError(f"events have modes {bad or ['null']}; a mode is one of {list(MODES)}")
    if out["bond"].duplicated().any():
        twice = out.loc[out["bond"].duplicated(), "bond"].tolist()[:5]
        raise ValueError(f"events break bonds {twice} more than once")
    return out.sort_values(["step", "bond"], kind="stable").reset_index(drop=True)


def bond_rows(bonds: np.ndarray, i, j) -> np.ndarray:
    """The row in `bonds` (M, 2) of each sphere pair (i, j), in either order; -1 for a pair that is not a
    bond. Sorted keys and a binary search: O((M + K) log M)."""
    bonds = np.asarray(bonds, dtype=np.int64).reshape(-1, 2)
    i, j = np.asarray(i, dtype=np.int64), np.asarray(j, dtype=np.int64)
    n = int(max(bonds.max(initial=-1), i.max(initial=-1), j.max(initial=-1))) + 1
    keys = np.minimum(bonds[:, 0], bonds[:, 1]) * n + np.maximum(bonds[:, 0], bonds[:, 1])
    order = np.argsort(keys, kind="stable")
    sorted_keys = keys[order]
    wanted = np.minimum(i, j) * n + np.maximum(i, j)
    at = np.searchsorted(sorted_keys, wanted)
    found = (at < len(sorted_keys)) & (sorted_keys[np.minimum(at, len(sorted_keys) - 1)] == wanted)
    return np.where(found, order[np.minimum(at, len(sorted_keys) - 1)], -1)


def read_break_logs(engine: str, paths, bonds: np.ndarray, dt: float, first_id: int = 0) -> pd.DataFrame:
    """The events of the break logs `paths` (see the module's docstring), as events.table gives them.

    `bonds`: the specimen's bonds (M, 2), rows of inputs/bonds.csv; `first_id`: the id the engine gives the
    specimen's first sphere (LIGGGHTS' tags start at 1). Refused (EngineFailure, naming the file) when a
    log is missing, malformed, has other columns, or names a pair that is not a bond."""
    paths = [Path(p) for p in paths]
    if not paths:
        raise EngineFailure(f"{engine} wrote no break log (raw/{BREAK_LOG_GLOB})")
    frames = []
    for path in paths:
        name = f"raw/{path.name}"
        if not path.is_file():
            raise EngineFailure(f"{engine} wrote no {name}")
        try:
            df = pd.read_csv(path, sep=" ", dtype={"mode": str}, na_values=["nan", "-nan"], keep_default_na=False)
        except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError, ValueError) as exc:
            raise EngineFailure(f"{engine}: {name} is malformed: {exc}") from None
        columns = list(df.columns)
        if tuple(columns[:len(BREAK_LOG_REQUIRED)]) != BREAK_LOG_REQUIRED or \
                not set(columns[len(BREAK_LOG_REQUIRED):]) <= set(BREAK_LOG_OPTIONAL) or len(set(columns)) != len(columns):
            raise EngineFailure(f"{engine}: {name} has columns {columns}: a break log starts with "
                                f"{' '.join(BREAK_LOG_REQUIRED)} and may add {' '.join(BREAK_LOG_OPTIONAL)}")
        frames.append((name, df))
    names_ = sorted({name for name, _ in frames})
    merged = pd.concat([df for _, df in frames], ignore_index=True) if frames else pd.DataFrame()
    if merged.empty:
        return empty()
    whole = {}
    for col in ("step", "i", "j"):
        values = pd.to_numeric(merged[col], errors="coerce").to_numpy(dtype=float)
        if not np.isfinite(values).all() or (values != np.round(values)).any():
            raise EngineFailure(f"{engine}: {', '.join(names_)}: a {col} is not a whole number")
        whole[col] = values.astype(np.int64)
    step, i, j = whole["step"], whole["i"] - first_id, whole["j"] - first_id
    rows = bond_rows(bonds, i, j)
    if (rows < 0).any():
        k = int(np.flatnonzero(rows < 0)[0])
        raise EngineFailure(f"{engine}: {', '.join(names_)}: spheres {i[k] + first_id} and {j[k] + first_id} "
                            f"(step {step[k]}) are not a bond of the specimen")
    if "bond" in merged and not np.array_equal(merged["bond"].to_numpy(dtype=np.int64), rows):
        raise EngineFailure(f"{engine}: {', '.join(names_)}: its bond rows do not match its sphere pairs")
    bonds = np.asarray(bonds, dtype=np.int64).reshape(-1, 2)
    extra = {c: merged[c] for c in NULLABLE if c in merged}
    try:
        return table(engine, dt, step=step, bond=rows, i=bonds[rows, 0], j=bonds[rows, 1],
                     x=merged["x"].to_numpy(dtype=float), y=merged["y"].to_numpy(dtype=float),
                     z=merged["z"].to_numpy(dtype=float), mode=merged["mode"].astype(str), **extra)
    except (ValueError, TypeError) as exc:
        raise EngineFailure(f"{engine}: {', '.join(names_)}: {exc}") from None


class BreakLog:
    """The writer's side of the break log, for an engine written in Python (the reference solvers): the
    bonds broken so far, one row per break, written as raw/breaks.txt at the end of the run."""

    REQUIRED = ("step", "i", "j", "mode", "x", "y", "z", "bond")

    def __init__(self):
        self.parts: list[pd.DataFrame] = []

    def record(self, step: int, rows, bi, bj, x, modes, **at_break):
        """Bond rows `rows` broke at `step` in `modes` (a word of events.MODES per row), with the spheres
        at positions x; `at_break`: what they carried (events' nullable columns by name, one value per row)."""
        i, j = bi[rows], bj[rows]
        mid = 0.5 * (x[i] + x[j])
        self.parts.append(pd.DataFrame({"step": step, "i": i, "j": j, "mode": modes, "x": mid[:, 0], "y": mid[:, 1],
                                        "z": mid[:, 2], "bond": rows, **at_break}))

    def write(self, path: Path) -> None:
        table = pd.concat(self.parts, ignore_index=True) if self.parts else pd.DataFrame(columns=self.REQUIRED)
        table.to_csv(path, sep=" ", index=False, float_format="%.17g", na_rep="nan")


def cumulative(events: pd.DataFrame, steps, mode: str | None = None) -> np.ndarray:
    """How many bonds (of one mode, or all) had broken at each of `steps` (step <= s)."""
    ev = events if mode is None else events[events["mode"] == mode]
    return np.searchsorted(np.sort(ev["step"].to_numpy(dtype=np.int64)), np.asarray(steps, dtype=np.int64),
                           side="right")


def check_against_dataset(events: pd.DataFrame, df: pd.DataFrame, n_bonds: int, engine: str) -> None:
    """EngineFailure when the events disagree with the engine's own counts in its dataset: at every row,
    the events with step <= step are the bonds no longer intact, and, for each mode the engine counts
    (bonds_broken_MODE not null), the events of that mode."""
    steps = df["step"].to_numpy(dtype=np.int64)
    total = cumulative(events, steps)
    checks = []
    if "bonds_intact" in df and df["bonds_intact"].notna().all():
        checks.append(("bonds no longer intact", n_bonds - df["bonds_intact"].to_numpy(dtype=np.int64), total))
    for mode in MODES:
        col = f"bonds_broken_{mode}"
        if col in df and df[col].notna().all():
            checks.append((col, df[col].to_numpy(dtype=np.int64), cumulative(events, steps, mode)))
    for what, counted, logged in checks:
        wrong = np.flatnonzero(counted != logged)
        if len(wrong):
            k = int(wrong[0])
            raise EngineFailure(f"{engine}: its break log disagrees with its own counts: at step {steps[k]} "
                                f"{counted[k]} {what}, {logged[k]} in the log")


def divergence(a: pd.DataFrame, b: pd.DataFrame) -> dict:
    """Where two runs' events part: `split_step`, the first step at which they broke different bonds (or
    in different modes; None when every event agrees), `identical_events` before it, and over those the
    largest difference of the midpoints (m) and of the extensions (relative)."""
    keys = ["step", "bond", "mode"]
    ka, kb = a[keys].reset_index(drop=True), b[keys].reset_index(drop=True)
    n = min(len(ka), len(kb))
    same = (ka.iloc[:n] == kb.iloc[:n]).all(axis=1).to_numpy()
    first = n if same.all() else int(np.flatnonzero(~same)[0])
    if first < n:
        split = int(min(ka["step"].iloc[first], kb["step"].iloc[first]))
    elif len(ka) != len(kb):
        split = int((ka if len(ka) > n else kb)["step"].iloc[n])
    else:
        split = None
    agree = first if split is None else int(np.searchsorted(ka["step"].to_numpy()[:first], split, side="left"))
    pa = a[["x", "y", "z"]].to_numpy(dtype=float)[:agree]
    pb = b[["x", "y", "z"]].to_numpy(dtype=float)[:agree]
    ea, eb = (a["extension_m"].astype("Float64").to_numpy(dtype=float, na_value=np.nan)[:agree],
              b["extension_m"].astype("Float64").to_numpy(dtype=float, na_value=np.nan)[:agree])
    with np.errstate(divide="ignore", invalid="ignore"):
        rel = np.abs(ea - eb) / np.abs(ea)
    return {"split_step": split, "identical_events": agree,
            "max_position_difference_m": float(np.abs(pa - pb).max()) if agree else None,
            "max_extension_difference_rel": float(np.nanmax(rel)) if agree and np.isfinite(rel).any() else None}


def summary(events: pd.DataFrame) -> dict:
    """run.json["events"]: how many bonds broke, by mode, and the first break."""
    by_mode = {m: int((events["mode"] == m).sum()) for m in MODES}
    return {"count": int(len(events)), "by_mode": by_mode,
            "first_break_step": int(events["step"].min()) if len(events) else None}


def publish(events: pd.DataFrame | None, df: pd.DataFrame, n_bonds: int, run_dir: Path, engine: str
            ) -> tuple[pd.DataFrame | None, dict]:
    """The runner's part: check an adapter's events against its dataset, write them; returns them and
    run.json["events"]. An adapter that returned None (it reads no break log) writes no events files."""
    if events is None:
        return None, {"available": False}
    events = normalise(events)
    check_against_dataset(events, df, n_bonds, engine)
    write(events, run_dir)
    return events, {"available": True, **summary(events)}


def write(events: pd.DataFrame, run_dir: Path) -> None:
    """events.parquet and events.csv, each whole or not at all (demcross.atomic)."""
    run = RunDir(Path(run_dir))
    with atomic.replacing(run.events_parquet) as f:
        events.to_parquet(f, index=False)
    with atomic.replacing(run.events_csv) as f:
        dataset.write_csv(events, f)


def read(run_dir: Path) -> pd.DataFrame:
    return pd.read_parquet(RunDir(Path(run_dir)).events_parquet)
