"""Closed forms for break events and fragments, shared by the reference's and every engine's tests.

* `lattice_stretch`: an n-layer simple-cubic lattice of touching equal spheres (2 x 2 columns, bonds to
  face neighbours), at rest in its bonds, layer k given the velocity v*k along z (or -v*k: pushed
  together). Every force is zero at step 0, so step 1 moves each sphere by dt times its velocity: every
  vertical bond then has the extension +-dt*v and the horizontal ones none. With break distances dt*v/2
  every vertical bond breaks at step 1, in tension (or compression), at the midpoint of its two centres
  moved by dt*v*k and dt*v*(k+1); each layer is left one fragment of 4 spheres.
* `chain_split`: a bonded chain of spheres of different radii along x, its right part given the velocity
  v along x: only the junction bond stretches (by dt*v at step 1) and breaks; the two parts are the two
  fragments, with the masses of their spheres.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from demcross import fragments
from demcross.laws.shared import sphere_mass
from demcross.snapshots import read_particles_vtu
from helpers import write_scenario

R = 0.002  # m
K = 1000.0  # N/m^3
DENSITY = 1000.0
DT = 1e-3  # s: far below these specimens' stability limits (about 0.03 s)
V = 0.01  # m/s: dt*v = 1e-5 m per step
BREAK = 0.5 * DT * V  # m: the vertical bonds' step-1 extension is twice this
COLUMNS = ((0.0, 0.0), (2 * R, 0.0), (0.0, 2 * R), (2 * R, 2 * R))
CHAIN_RADII = (R, 1.5 * R, R, 2 * R, 1.25 * R, R)
CHAIN_SPLIT = 3  # spheres 0..2 at rest, 3..5 moving: the bond 2-3 breaks


def _scenario(folder: Path, particles: list[dict], engine: str, steps: int, **law) -> Path:
    return write_scenario(
        folder, particles, specimen={"bond_tolerance": 1e-6},
        law={"bond_stiffness": K, "repulsion_stiffness": K, "wall_stiffness": K, "density": DENSITY,
             "break_tension": BREAK, "break_compression": BREAK, **law},
        loading={"motion": "velocity", "velocity": 0.0},
        time={"dt": DT, "steps": steps}, output={"every": 1, "snapshots": [0, steps]},
        engines={engine: {"platens": False}})


def lattice_particles(n: int, sign: float = 1.0) -> list[dict]:
    return [{"x": x, "y": y, "z": 2 * R * k, "r": R, "vx": 0.0, "vy": 0.0, "vz": sign * V * k}
            for k in range(n) for x, y in COLUMNS]


def lattice_stretch(folder: Path, engine: str, n: int = 4, mode: str = "tension", steps: int = 3) -> Path:
    """The lattice's scenario for `engine` (its platens switched off), pulled apart or pushed together."""
    return _scenario(folder, lattice_particles(n, 1.0 if mode == "tension" else -1.0), engine, steps)


def check_lattice_events(events: pd.DataFrame, n: int, mode: str = "tension", position_atol: float = 1e-15,
                         step_delay: int = 0, extension_rtol: float = 1e-9) -> None:
    """(n - 1) x 4 events of `mode`, all at step 1, one per vertical bond, at the closed-form midpoints.
    `step_delay`: for an engine that sees positions later than the break (ESyS: 2 steps), the midpoints
    are those that many steps on (exact for n = 2 only, where each layer pair's centre of mass moves
    freely whatever the bond does)."""
    sign = 1.0 if mode == "tension" else -1.0
    assert len(events) == (n - 1) * 4, events
    assert (events["step"] == 1).all() and (events["mode"] == mode).all(), events[["step", "mode"]]
    np.testing.assert_allclose(events["time_s"], DT, rtol=1e-15)
    layer_i, layer_j = events["i"] // 4, events["j"] // 4
    assert (abs(layer_i - layer_j) == 1).all() and (events["i"] % 4 == events["j"] % 4).all()  # vertical bonds only
    lower = np.minimum(layer_i, layer_j).to_numpy()
    column = (events["i"] % 4).to_numpy()
    moved = (1 + step_delay) * DT * sign * V
    expected = np.column_stack([[COLUMNS[c][0] for c in column], [COLUMNS[c][1] for c in column],
                                2 * R * (lower + 0.5) + moved * (lower + 0.5)])
    np.testing.assert_allclose(events[["x", "y", "z"]].to_numpy(), expected, rtol=0, atol=position_atol)
    if events["extension_m"].notna().all():
        np.testing.assert_allclose(events["extension_m"].astype(float), sign * DT * V, rtol=extension_rtol)


def chain_particles() -> list[dict]:
    x, out = 0.0, []
    for k, r in enumerate(CHAIN_RADII):
        if k:
            x += CHAIN_RADII[k - 1] + r
        out.append({"x": x, "y": 0.0, "z": 0.0, "r": r, "vx": V if k >= CHAIN_SPLIT else 0.0, "vy": 0.0, "vz": 0.0})
    return out


def chain_split(folder: Path, engine: str, steps: int = 3) -> Path:
    return _scenario(folder, chain_particles(), engine, steps)


def chain_masses() -> tuple[float, float]:
    """The masses of the two parts, kg: spheres 0..CHAIN_SPLIT-1, then the rest."""
    m = sphere_mass(np.array(CHAIN_RADII), DENSITY)
    return float(m[:CHAIN_SPLIT].sum()), float(m[CHAIN_SPLIT:].sum())


def check_chain_events(events: pd.DataFrame) -> None:
    assert len(events) == 1, events
    e = events.iloc[0]
    assert (int(e["step"]), e["mode"], {int(e["i"]), int(e["j"])}) == (1, "tension", {CHAIN_SPLIT - 1, CHAIN_SPLIT})


def check_lattice_fragments(run, n: int) -> None:
    """One fragment per layer from step 1 on: 4 spheres, a quarter of the mass each, centred on its layer."""
    df = pd.read_parquet(run / "dataset.parquet")
    assert df["fragments"].tolist() == [1] + [n] * (len(df) - 1)
    assert df["largest_fragment_mass_fraction"].tolist() == [1.0] + [1.0 / n] * (len(df) - 1)
    table = fragments.read(run)
    last = table[table["step"] == table["step"].max()]
    assert len(last) == n and (last["spheres"] == 4).all()
    np.testing.assert_allclose(last["mass_fraction"], 1.0 / n, rtol=1e-15)
    np.testing.assert_allclose(last[["x", "y"]].to_numpy(), R, rtol=1e-12)  # the 2 x 2 layer's centre
    points, data = read_particles_vtu(run / "snapshots" / f"step_{int(table['step'].max()):06d}.vtu")
    layer = np.rint(points[:, 2] / (2 * R)).astype(int)  # spheres of a layer share their fragment
    assert all(len(set(data["fragment"][layer == k])) == 1 for k in range(n))
    assert len(set(data["fragment"])) == n


def check_chain_fragments(run) -> None:
    """Two fragments after the junction breaks, with the masses of their spheres."""
    df = pd.read_parquet(run / "dataset.parquet")
    left, right = chain_masses()
    assert df["fragments"].tolist() == [1] + [2] * (len(df) - 1)
    assert df["largest_fragment_mass_fraction"].iloc[-1] == pytest.approx(max(left, right) / (left + right), rel=1e-15)
    last = fragments.read(run).query(f"step == {int(df['step'].iloc[-1])}")
    assert last["mass_kg"].tolist() == pytest.approx(sorted([left, right], reverse=True), rel=1e-15)
    assert last["spheres"].tolist() == [len(CHAIN_RADII) - CHAIN_SPLIT, CHAIN_SPLIT] if right > left \
        else [CHAIN_SPLIT, len(CHAIN_RADII) - CHAIN_SPLIT]


def run_events(run: Path) -> pd.DataFrame:
    return pd.read_parquet(run / "events.parquet")


def run_meta(run: Path) -> dict:
    return json.loads((run / "run.json").read_text())
