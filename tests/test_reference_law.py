"""The oracle's own tests: analytic and strict, on the force routine itself and through the CLI."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest

from demcross.adapters.reference_solver import BROKEN_COMPRESSION, BROKEN_TENSION, INTACT, BondedSpheres
from helpers import run_ok, write_scenario

K, KR, KW, RHO = 1000.0, 700.0, 1300.0, 1000.0
R1, R2 = 0.002, 0.0015
A = math.pi * min(R1, R2) ** 2
BREAK_T, BREAK_C = 1e-4, 2e-4


def pair(tmp_path, separation, l0=None, platens=None):
    """Two spheres on the x axis, bonded with rest length l0 (the separation by default)."""
    pd.DataFrame({"x": [0.0, separation], "y": [0.0, 0.0], "z": [0.0, 0.0], "r": [R1, R2]}).to_csv(
        tmp_path / "p.csv", index=False)
    pd.DataFrame({"i": [0], "j": [1]}).to_csv(tmp_path / "b.csv", index=False)
    l0 = separation if l0 is None else l0
    pd.DataFrame({"kA": [K * A], "break_tension": [BREAK_T], "break_compression": [BREAK_C]}).to_csv(
        tmp_path / "law.csv", index=False)
    pd.DataFrame({"i": [0], "j": [1], "l0": [l0]}).to_csv(tmp_path / "b.csv", index=False)
    cfg = {
        "particles": "p.csv", "bonds": "b.csv", "bond_law": "law.csv",
        "law": {"density": RHO, "repulsion_stiffness": KR, "wall_stiffness": KW},
        "platens": platens or {"enabled": False, "bottom_z0": -1.0, "top_z0": 1.0, "motion": "velocity",
                               "acceleration": 0.0, "velocity": 0.0},
        "skin": 1e-4,
    }
    return BondedSpheres(cfg, tmp_path)


@pytest.mark.parametrize("strain", [+0.7, -0.3, +1e-6, -1e-6])
def test_bond_force_is_kA_times_extension(tmp_path, strain):
    l0 = R1 + R2
    ext = strain * BREAK_T
    sim = pair(tmp_path, l0 + ext, l0=l0)
    f = sim.forces(0.0)
    expected = K * A * ext  # on sphere 0, along +x when stretched
    assert f[0, 0] == pytest.approx(expected, rel=1e-12)
    assert f[1, 0] == pytest.approx(-expected, rel=1e-12)
    assert np.all(f[:, 1:] == 0.0)
    assert sim.state[0] == INTACT


def first_separation_reaching(l0, distance, sign):
    """The separation, to the last bit, at which the computed |l - l0| first reaches `distance`."""
    sep = l0 + sign * distance
    toward = -sign * np.inf
    while sign * (sep - l0) >= distance:
        sep = np.nextafter(sep, toward)
    while sign * (sep - l0) < distance:
        sep = np.nextafter(sep, -toward)
    return sep, np.nextafter(sep, toward)


def test_bond_breaks_exactly_at_tension_distance(tmp_path):
    l0 = R1 + R2 + 1e-4  # a gap: no repulsion once it breaks
    at_sep, below_sep = first_separation_reaching(l0, BREAK_T, +1)
    just_below = pair(tmp_path, below_sep, l0=l0)
    just_below.forces(0.0)
    assert just_below.state[0] == INTACT
    at = pair(tmp_path, at_sep, l0=l0)
    f = at.forces(0.0)
    assert at.state[0] == BROKEN_TENSION
    assert np.all(f == 0.0), "a broken bond must not act, and separated spheres do not repel"


def test_compression_break_turns_into_repulsion(tmp_path):
    l0 = R1 + R2
    at_sep, below_sep = first_separation_reaching(l0, BREAK_C, -1)
    holds = pair(tmp_path, below_sep, l0=l0)
    holds.forces(0.0)
    assert holds.state[0] == INTACT
    sim = pair(tmp_path, at_sep, l0=l0)
    f = sim.forces(0.0)
    assert sim.state[0] == BROKEN_COMPRESSION
    overlap = R1 + R2 - at_sep
    assert f[0, 0] == pytest.approx(-KR * A * overlap, rel=1e-12)  # sphere 0 pushed toward -x
    # and for good: pulled apart again, the pair feels nothing
    sim.x[1, 0] = l0 + 1e-5
    assert np.all(sim.forces(0.0) == 0.0)
    assert sim.state[0] == BROKEN_COMPRESSION


def test_intact_bond_is_the_only_force_between_overlapping_spheres(tmp_path):
    l0 = R1 + R2 - 5e-5  # bonded while overlapping
    sim = pair(tmp_path, l0 - 1e-5, l0=l0)
    f = sim.forces(0.0)
    assert f[0, 0] == pytest.approx(K * A * -1e-5, rel=1e-12)


def test_wall_pushes_only_and_keeps_pushing_past_the_centre(tmp_path):
    platens = {"enabled": True, "bottom_z0": 0.0, "top_z0": 1.0, "motion": "velocity", "acceleration": 0.0,
               "velocity": 0.0}
    sim = pair(tmp_path, 1.0, platens=platens)
    sim.state[:] = BROKEN_TENSION
    sim.x[1, 2] = 0.5  # the second sphere far from both platens
    for z, pen in ((R1 * 0.5, R1 * 0.5), (-R1 * 0.5, R1 * 1.5), (R1 * 1.01, 0.0)):
        sim.x[0, 2] = z
        f = sim.forces(0.0)
        assert f[0, 2] == pytest.approx(KW * math.pi * R1**2 * pen, rel=1e-12, abs=0.0)
        assert sim.bottom_force == pytest.approx(KW * math.pi * R1**2 * pen, rel=1e-12, abs=0.0)


def test_platen_lands_exactly_on_its_schedule(tmp_path):
    sc = write_scenario(
        tmp_path, [{"x": 0.0, "y": 0.0, "z": 0.0, "r": 0.001}],
        loading={"platen_gap": 0.01, "motion": "accelerate", "acceleration": 0.5},
        time={"dt": 0.001, "steps": 40}, output={"every": 5},
    )
    df = run_ok(sc, "reference", tmp_path / "run")
    t = df["time_s"].to_numpy()
    assert df["platen_gap_m"].to_numpy() == pytest.approx(0.002 + 0.02 - 2 * 0.5 * 0.5 * t**2, rel=0, abs=1e-15)


def test_two_particle_pull_through_the_cli_matches_the_analytic_oscillation(tmp_path):
    """A pre-stretched bond oscillates at omega = sqrt(kA/mu); the run reproduces it to integrator error."""
    l0, stretch = R1 + R2 + 1e-4, 2e-5
    sc = write_scenario(
        tmp_path,
        [{"x": 0.0, "y": 0.0, "z": 0.0, "r": R1}, {"x": l0 + stretch, "y": 0.0, "z": 0.0, "r": R2}],
        bonds=[{"i": 0, "j": 1, "l0": l0}],
        law={"bond_stiffness": K, "break_tension": 1e-3, "break_compression": 1e-3},
        time={"dt": 1e-4, "steps": 2000}, output={"every": 2000, "snapshots": list(range(0, 2001, 100))},
        engines={"reference": {"platens": False}},
    )
    run_ok(sc, "reference", tmp_path / "run")
    from demcross.snapshots import read_particles_vtu

    m1, m2 = (RHO * 4 / 3 * math.pi * r**3 for r in (R1, R2))
    omega = math.sqrt(K * A * (1 / m1 + 1 / m2))
    for step in range(0, 2001, 100):
        pts, _ = read_particles_vtu(tmp_path / "run" / "snapshots" / f"step_{step:06d}.vtu")
        ext = pts[1, 0] - pts[0, 0] - l0
        assert ext == pytest.approx(stretch * math.cos(omega * step * 1e-4), abs=stretch * 2e-3)


def test_energy_is_conserved_without_damping(tmp_path):
    """Undamped bonded specimen, random velocities, no platens, 1e4 steps at the auto dt."""
    out = tmp_path / "run"
    run_ok("smoke", "reference", out,
           "--set", 'law.break_tension="none"', "--set", 'law.break_compression="none"',
           "--set", 'time.dt="auto"', "--set", "time.safety=0.05", "--set", "time.steps=10000", "--set", "output.every=100",
           "--set", "output.snapshots=[]",
           "--set", "engines.reference.platens=false", "--set", "engines.reference.initial_velocity_std=3e-4")
    series = pd.read_csv(out / "raw" / "series.csv")
    energy = series["kinetic_energy_J"] + series["potential_energy_J"]
    drift = float(np.max(np.abs(energy - energy.iloc[0])) / energy.iloc[0])
    (tmp_path.parent / "energy_drift.json").write_text(json.dumps({"max_relative_energy_error": drift}))
    assert drift < 1e-3
    assert series["potential_energy_J"].max() > 0.1 * energy.iloc[0], "the bonds must have taken part"
