"""Fragments: the connected components of the intact-bond graph, single spheres included.

Computed engine-neutrally from a run's own outputs: the specimen (its spheres, masses and bonds), the
break events (a bond is intact at step s when it has no event with step <= s) and, for where each
fragment is, the snapshots' positions. Nothing here asks an engine anything.

* At every dataset row: `fragments` (how many) and `largest_fragment_mass_fraction` (the largest one's
  mass over the specimen's), by `series`: the components of the last row's graph (scipy's
  connected_components), then the broken bonds put back in the reverse order of their breaking with a
  union-find, so the whole series costs one pass over the bonds, however many rows.
* At every snapshot: `fragments.parquet` (and .csv), one row per fragment (SCHEMA), ranked by mass
  (fragment 0 the largest), and each sphere's fragment as the point array `fragment` of the VTU snapshot.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from . import atomic, dataset
from .dataset import Column, markdown_table as _markdown_table
from .rundir import RunDir

SCHEMA: tuple[Column, ...] = (
    Column("step", "int64", "1", "the snapshot's step"),
    Column("fragment", "int64", "1", "rank by mass at that step: 0 is the largest (ties: the one holding the "
           "lowest sphere row first)"),
    Column("spheres", "int64", "1", "spheres in the fragment"),
    Column("mass_kg", "float64", "kg", "its mass (the law's sphere masses)"),
    Column("mass_fraction", "float64", "1", "its mass over the specimen's"),
    Column("x", "float64", "m", "its centre of mass at the snapshot, x"),
    Column("y", "float64", "m", "centre of mass, y"),
    Column("z", "float64", "m", "centre of mass, z"),
)
COLUMNS = {c.name: c.dtype for c in SCHEMA}
#: a bond that never broke within the run
NEVER = np.iinfo(np.int64).max


def markdown_table() -> str:
    """The README's fragments table, generated from SCHEMA."""
    return _markdown_table(SCHEMA)


def break_steps(n_bonds: int, events: pd.DataFrame) -> np.ndarray:
    """Per bond (row of bonds.csv), the step it broke at; NEVER for one that held."""
    out = np.full(n_bonds, NEVER, dtype=np.int64)
    out[events["bond"].to_numpy(dtype=np.int64)] = events["step"].to_numpy(dtype=np.int64)
    return out


def components(n: int, bonds: np.ndarray) -> tuple[int, np.ndarray]:
    """(count, label per sphere) of the graph of n spheres joined by `bonds` (K, 2); linear in n + K."""
    bonds = np.asarray(bonds, dtype=np.int64).reshape(-1, 2)
    graph = coo_matrix((np.ones(len(bonds), dtype=np.int8), (bonds[:, 0], bonds[:, 1])), shape=(n, n)).tocsr()
    count, labels = connected_components(graph, directed=False)
    return int(count), labels.astype(np.int64)


def series(bonds: np.ndarray, masses: np.ndarray, broke_at: np.ndarray, steps) -> pd.DataFrame:
    """`fragments` and `largest_fragment_mass_fraction` at each of `steps` (ascending): the last step's
    components, then the bonds broken during the run put back from the last break to the first."""
    steps = np.asarray(steps, dtype=np.int64)
    bonds = np.asarray(bonds, dtype=np.int64).reshape(-1, 2)
    masses = np.asarray(masses, dtype=float)
    n, total = len(masses), float(masses.sum())
    last = int(steps.max()) if len(steps) else 0
    count, labels = components(n, bonds[broke_at > last])
    mass = np.bincount(labels, weights=masses, minlength=count).tolist()
    parent = list(range(count))
    largest = max(mass) if mass else 0.0
    back = np.flatnonzero(broke_at <= last)
    back = back[np.argsort(-broke_at[back], kind="stable")]
    a, b, when = labels[bonds[back, 0]].tolist(), labels[bonds[back, 1]].tolist(), broke_at[back].tolist()

    def root(x):
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    counts = np.empty(len(steps), dtype=np.int64)
    fractions = np.empty(len(steps), dtype=float)
    k = 0
    for row in range(len(steps) - 1, -1, -1):
        while k < len(when) and when[k] > steps[row]:  # intact at this row: it broke after it
            ra, rb = root(a[k]), root(b[k])
            if ra != rb:
                if mass[ra] < mass[rb]:
                    ra, rb = rb, ra
                parent[rb] = ra
                mass[ra] += mass[rb]
                largest = max(largest, mass[ra])
                count -= 1
            k += 1
        counts[row], fractions[row] = count, largest / total if total > 0 else np.nan
    return pd.DataFrame({"fragments": counts, "largest_fragment_mass_fraction": fractions})


def snapshot_table(step: int, labels: np.ndarray, masses: np.ndarray, positions: np.ndarray
                   ) -> tuple[pd.DataFrame, np.ndarray]:
    """The fragments of one snapshot (SCHEMA rows, largest first) and each sphere's fragment rank."""
    labels = np.asarray(labels, dtype=np.int64)
    count = int(labels.max()) + 1 if len(labels) else 0
    mass = np.bincount(labels, weights=masses, minlength=count)
    spheres = np.bincount(labels, minlength=count)
    centre = np.column_stack([np.bincount(labels, weights=masses * positions[:, k], minlength=count)
                              for k in range(3)]) / np.where(mass > 0, mass, 1.0)[:, None]
    first = np.full(count, len(labels), dtype=np.int64)
    np.minimum.at(first, labels, np.arange(len(labels)))
    order = np.lexsort((first, -mass))  # heaviest first, then the one with the lowest sphere row
    rank = np.empty(count, dtype=np.int64)
    rank[order] = np.arange(count)
    total = float(np.sum(masses))
    table = pd.DataFrame({"step": np.full(count, step, dtype=np.int64), "fragment": np.arange(count),
                          "spheres": spheres[order], "mass_kg": mass[order],
                          "mass_fraction": mass[order] / total if total > 0 else np.nan,
                          "x": centre[order, 0], "y": centre[order, 1], "z": centre[order, 2]})
    return table.astype(COLUMNS), rank[labels]


def publish(df: pd.DataFrame, frames, bonds: np.ndarray, masses: np.ndarray, events: pd.DataFrame | None,
            run_dir: Path):
    """The runner's part: the dataset with its two fragment columns, the snapshot frames with each
    sphere's `fragment`, fragments.parquet/csv written, and run.json["fragments"]. Without events (an
    engine that reads no break log) the columns stay null and nothing is written."""
    if events is None:
        return df, tuple(frames), {"available": False}
    broke_at = break_steps(len(bonds), events)
    df = df.copy()
    s = series(bonds, masses, broke_at, df["step"].to_numpy())
    df["fragments"] = pd.array(s["fragments"], dtype="Int64")
    df["largest_fragment_mass_fraction"] = pd.array(s["largest_fragment_mass_fraction"], dtype="Float64")
    tables, out = [], []
    for frame in frames:
        _, labels = components(len(masses), bonds[broke_at > frame.step])
        table, rank = snapshot_table(frame.step, labels, masses, np.asarray(frame.positions, dtype=float))
        tables.append(table)
        out.append(replace(frame, extra={**frame.extra, "fragment": rank}))
    table = pd.concat(tables, ignore_index=True) if tables else pd.DataFrame({c: [] for c in COLUMNS}).astype(COLUMNS)
    write(table, run_dir)
    below = np.flatnonzero(s["largest_fragment_mass_fraction"].to_numpy() < 0.5)
    summary = {"available": True, "last_step": int(df["step"].iloc[-1]),
               "fragments_at_end": int(s["fragments"].iloc[-1]),
               "largest_fragment_mass_fraction_at_end": float(s["largest_fragment_mass_fraction"].iloc[-1]),
               "step_largest_below_half": int(df["step"].iloc[below[0]]) if len(below) else None}
    return df, tuple(out), summary


def masses_at(bonds: np.ndarray, masses: np.ndarray, broke_at: np.ndarray, step: int) -> np.ndarray:
    """The fragments' masses at `step`, largest first."""
    count, labels = components(len(masses), np.asarray(bonds)[broke_at > step])
    return np.sort(np.bincount(labels, weights=masses, minlength=count))[::-1]


def run_masses_at_end(run_dir: Path, meta: dict, events: pd.DataFrame) -> np.ndarray:
    """A finished run's fragment masses at its last step, from its own inputs/ (spheres, bonds), its
    run.json (density, steps) and its events."""
    from .laws.shared import sphere_mass
    from .specimen import read_specimen_folder

    spec = read_specimen_folder(RunDir(Path(run_dir)).inputs)
    masses = sphere_mass(spec.radii, float(meta["scenario"]["law"]["density"]))
    return masses_at(spec.bonds, masses, break_steps(len(spec.bonds), events), int(meta["scenario"]["time"]["steps"]))


def write(table: pd.DataFrame, run_dir: Path) -> None:
    """fragments.parquet and fragments.csv, each whole or not at all (demcross.atomic)."""
    run = RunDir(Path(run_dir))
    with atomic.replacing(run.fragments_parquet) as f:
        table.to_parquet(f, index=False)
    with atomic.replacing(run.fragments_csv) as f:
        dataset.write_csv(table, f)


def read(run_dir: Path) -> pd.DataFrame:
    return pd.read_parquet(RunDir(Path(run_dir)).fragments_parquet)
