"""The stability limit: analytic on two spheres, bounds on the paper specimen, and where it really fails."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from demcross.scenario import LawSpec, load_scenario
from demcross.specimen import build_specimen
from demcross.stability import stability_limit
from helpers import demcross, write_scenario


def test_two_sphere_limit_is_the_analytic_one():
    law = LawSpec(bond_stiffness=1000.0, repulsion_stiffness=10.0, wall_stiffness=1e-12)
    r = np.array([0.002, 0.001])
    x = np.array([[0.0, 0.0, 0.0], [0.003, 0.0, 0.0]])
    m = law.density * 4 / 3 * math.pi * r**3
    kA = 1000.0 * math.pi * 0.001**2
    limit = stability_limit(x, r, np.array([[0, 1]]), law)
    assert limit.dt_limit == pytest.approx(2 / math.sqrt(kA * (1 / m[0] + 1 / m[1])), rel=1e-6)
    assert limit.dt_gershgorin <= limit.dt_limit * (1 + 1e-12)


def test_paper_specimen_bounds_are_ordered():
    sc = load_scenario("paper-literal")
    sp = build_specimen(sc)
    limit = stability_limit(sp.positions, sp.radii, sp.bonds, sc.law)
    assert limit.dt_gershgorin <= limit.dt_limit
    assert 0.02 < limit.dt_limit < 0.05  # paper dt 0.001 s is 3 % of it


@pytest.mark.parametrize("factor,stable", [(0.9, True), (1.1, False)])
def test_reference_fails_just_above_the_limit(tmp_path, factor, stable):
    """Two bonded spheres, pre-stretched: bounded below 2/omega, exponential growth above it."""
    r1, r2, l0 = 0.002, 0.001, 0.003
    sc = write_scenario(tmp_path, [{"x": 0.0, "y": 0.0, "z": 0.0, "r": r1}, {"x": l0 + 1e-6, "y": 0.0, "z": 0.0, "r": r2}],
                        bonds=[{"i": 0, "j": 1, "l0": l0}],
                        law={"break_tension": "none", "break_compression": "none", "wall_stiffness": 1e-12},
                        time={"dt": 0.001, "steps": 200}, output={"every": 1},
                        engines={"reference": {"platens": False}})
    m = 1000 * 4 / 3 * math.pi * np.array([r1, r2]) ** 3
    dt_limit = 2 / math.sqrt(1000 * math.pi * r2**2 * (1 / m[0] + 1 / m[1]))
    proc = demcross("run", sc, "--out", tmp_path / "run", "--quiet", "--allow-unstable",
                    "--set", f"time.dt={factor * dt_limit!r}")
    if stable:
        assert proc.returncode == 0, proc.stderr
        series = pd.read_csv(tmp_path / "run" / "raw" / "series.csv")
        assert series["potential_energy_J"].max() < 10 * series["potential_energy_J"].iloc[0]
    else:
        series = pd.read_csv(tmp_path / "run" / "raw" / "series.csv")
        energy = series["kinetic_energy_J"] + series["potential_energy_J"]
        assert proc.returncode == 3 or energy.iloc[-1] > 1e6 * energy.iloc[0]


def test_limit_is_cached_by_specimen_and_law():
    from demcross.specimen import cache_dir
    from demcross.stability import specimen_stability_limit

    sc = load_scenario("smoke")
    sp = build_specimen(sc)
    fresh = stability_limit(sp.positions, sp.radii, sp.bonds, sc.law)
    assert specimen_stability_limit(sp, sc.law) == fresh
    files = list((cache_dir() / "stability").glob("*.json"))
    assert files
    assert specimen_stability_limit(sp, sc.law) == fresh  # read back
    stiffer = load_scenario("smoke", ["law.bond_stiffness=4000.0"]).law
    assert specimen_stability_limit(sp, stiffer) == stability_limit(sp.positions, sp.radii, sp.bonds, stiffer)
    assert specimen_stability_limit(sp, stiffer).dt_limit < fresh.dt_limit
