"""`loading.case = "triaxial"`: the servo walls (demcross/loadcases/triaxial.py, demcross.laws.shared's
servo_target and servo_move) and the triaxial response, on the reference, under both laws.

- the servo's rule itself: a share `gain` of the rigid-specimen correction, capped; stable by construction;
- an FCC block (tests/fcc_lattice.py) held at a small confining stress: the servo's error shrinks every step
  and never changes sign; under the axial loading Young's modulus and Poisson's ratio are those of the block's
  static solution with force-free rigid side plates, whose own limit is the closed form exactly at every
  size (E = 4 k_b / (3a) x the nominal box's factor, nu = 1/3: the side plates keep every face flat);
- `pbm-triaxial-smoke` (parallel bond): consolidated hydrostatically, the confining stress held within 1 %
  through the axial loading.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest

from demcross.registry import engine_names, get_adapter
from demcross.scenario import load_scenario
from demcross.laws.shared import servo_move, servo_target
from fcc_lattice import closed_forms, lattice_constant, static_response, write_fcc_scenario
from helpers import demcross, run_ok

R = 0.002
K = 1000.0
K_B = K * math.pi * R * R
A = lattice_constant(R)
CLOSED = closed_forms(K_B, A)


# ----------------------------------------------------------------------------- the rule


def test_the_servo_moves_a_share_of_the_rigid_correction_and_no_more_than_its_cap():
    # 10 N short of the target on 100 N/m of contacts: half of the 0.1 m that would close it
    assert servo_move(force=90.0, stiffness=100.0, target_force=100.0, gain=0.5, max_move=1.0) == pytest.approx(0.05)
    assert servo_move(force=110.0, stiffness=100.0, target_force=100.0, gain=0.5, max_move=1.0) == pytest.approx(-0.05)
    assert servo_move(force=0.0, stiffness=100.0, target_force=100.0, gain=1.0, max_move=0.3) == 0.3  # capped
    assert servo_move(force=200.0, stiffness=1.0, target_force=0.0, gain=1.0, max_move=0.3) == -0.3
    # nothing near the wall: it closes in at the cap while its target is positive, and stays put at 0
    assert servo_move(force=0.0, stiffness=0.0, target_force=5.0, gain=0.5, max_move=0.01) == 0.01
    assert servo_move(force=0.0, stiffness=0.0, target_force=0.0, gain=0.5, max_move=0.01) == 0.0


def test_the_target_ramps_from_zero():
    assert [servo_target(8.0, n, 4) for n in (0, 1, 2, 4, 9)] == [0.0, 2.0, 4.0, 8.0, 8.0]


@pytest.mark.parametrize("gain", [0.5, 1.0])
def test_on_a_stiff_contact_the_error_falls_by_one_minus_the_gain_per_step(gain):
    """A wall on a rigid specimen (its contacts' stiffness only): the error is multiplied by 1 - gain each
    step; behind a compliant specimen (two springs in series) by less, never changing sign."""
    for specimen_stiffness in (math.inf, 300.0):
        wall, k, target = 0.0, 100.0, 10.0  # the wall's position, the contacts' stiffness, the target force
        effective = k if math.isinf(specimen_stiffness) else k * specimen_stiffness / (k + specimen_stiffness)
        errors = []
        for _ in range(8):
            force = effective * wall
            errors.append(target - force)
            wall += servo_move(force, k, target, gain, max_move=1.0)
        expected = 1 - gain * effective / k  # gain 1 on a rigid specimen: 0, the error gone in one step
        np.testing.assert_allclose(errors[1:], expected * np.array(errors[:-1]), rtol=1e-9, atol=1e-12)
        assert (np.array(errors) >= 0).all()


# ----------------------------------------------------------------------------- refusals


@pytest.mark.parametrize("changes, words", [
    ({"loading": {"confining_stress": None}}, ["loading.confining_stress is missing"]),
    ({"specimen": {"shape": "cylinder"}}, ["specimen.shape = 'cylinder'", "box"]),
    ({"loading": {"platen_gap": 1e-4}}, ["loading.platen_gap", "servo walls"]),
    ({"loading": {"consolidation_steps": 105}}, ["consolidation_steps = 105", "multiple of output.every = 10"]),
    ({"loading": {"consolidation_steps": 300}}, ["consolidation_steps = 300", "not below time.steps = 300"]),
    ({"loading": {"case": "platens"}}, ["loading.confining_stress = 1000", "only with case = 'triaxial'"]),
    ({"loading": {"servo_gain": 1.5}}, ["servo_gain", "1"]),
])
def test_bad_triaxial_scenarios_are_refused(tmp_path, changes, words):
    loading = {"confining_stress": 1e3, "consolidation_steps": 100, **changes.get("loading", {})}
    loading = {k: v for k, v in loading.items() if v is not None}
    cells = 2 if changes.get("specimen", {}).get("shape") != "cylinder" else 2
    path = write_fcc_scenario(tmp_path, cells, loading.pop("case", "triaxial"), steps=300, every=10, loading=loading)
    if "specimen" in changes:
        text = path.read_text().replace("[specimen]", "[specimen]\nshape = " + json.dumps(changes["specimen"]["shape"]))
        path.write_text(text)
    proc = demcross("run", path, "--engine", "reference", "--out", tmp_path / "run", "--quiet")
    assert proc.returncode == 2, proc.stderr
    assert all(w in proc.stderr for w in words), proc.stderr
    assert "Traceback" not in proc.stderr and not (tmp_path / "run").exists()


# ----------------------------------------------------------------------------- the FCC block


@pytest.mark.parametrize("cells", [2, 3, 4])
def test_rigid_force_free_side_plates_give_the_closed_forms_at_every_size(cells):
    """The static solution with rigid side plates that carry no force increment (what servo walls holding a
    small stress do): Poisson's ratio 1/3 and E = 4 k_b/(3a) times the nominal box's factor (bonds crossing a
    layer x a^2/8 over the section, H0 over the lattice's height), exactly: the plates keep every face flat,
    so the homogeneous strain is the block's equilibrium, edges included (compare test_elastic_closed_forms:
    free faces are not)."""
    solution = static_response(cells, R, K_B, 1e6 * K_B, case="triaxial")
    m = 2 * cells + 1
    height = cells * A + 2 * R
    geometry = (m * (m - 1) * A * A / 4) / height**2 * height / (cells * A)
    assert solution["poisson"] == pytest.approx(1 / 3, rel=1e-5)
    assert solution["modulus"] == pytest.approx(CLOSED["E"] * geometry, rel=1e-5)


@pytest.fixture(scope="module")
def fcc_triaxial(tmp_path_factory):
    """The 2-cell block (63 spheres, k_w = k) held at 3e-4 Pa (a sixth of the axial stress it reaches),
    consolidated over 1100 steps (the target ramped over 550), then loaded by platens accelerated from rest
    for 2200 steps (strain 5e-4), every row written."""
    folder = tmp_path_factory.mktemp("fcc_triaxial")
    path = write_fcc_scenario(folder, 2, "triaxial", steps=3300, every=11,
                              loading={"confining_stress": 3e-4, "consolidation_steps": 1100})
    df = run_ok(path, "reference", folder / "run")
    return df, pd.read_parquet(folder / "run" / "response.parquet"), json.loads(
        (folder / "run" / "run.json").read_text())["response"]


def test_the_servo_holds_the_fcc_block_without_overshoot(fcc_triaxial):
    df, table, props = fcc_triaxial
    axial = table["stage"] == "axial"
    assert table["step"][axial].iloc[0] == 1100 and props["consolidation_steps"] == 1100
    # consolidated hydrostatically: the platens are servo walls too
    assert props["consolidated_axial_stress_Pa"] == pytest.approx(3e-4, rel=0.01)
    # through the axial loading (3 x its confining stress) the side walls hold it within 1 %
    assert props["confining_stress_deviation"] < 0.01
    assert props["confining_stress_held_Pa"] == pytest.approx(3e-4, rel=0.01)
    # during the ramp the side walls approach their target from below: no overshoot before it is reached
    ramp = (table["step"] > 0) & (table["step"] <= 550)
    assert (table["lateral_stress_Pa"][ramp] <= 3e-4 * table["step"][ramp] / 550 * 1.001).all()
    assert (df["bonds_intact"] == df["bonds_intact"].iloc[0]).all()


def test_the_fcc_block_under_triaxial_loading_gives_its_static_solution(fcc_triaxial):
    """E (deviatoric stress against axial strain) and Poisson's ratio (the side walls' spacing against the
    platens') of an elastic test fitted over the loading so far: the static solution with k_w = k and
    force-free side plates, within 5e-3 (measured 2026-12-21, load ~10: E -1.8e-3, nu -2.1e-3; the servo's
    lag and the prestress of the confinement). The closed forms themselves are the rigid-plate limit above."""
    _, _, props = fcc_triaxial
    solution = static_response(2, R, K_B, K_B, case="triaxial")
    assert props["fit_window"]["basis"] == "loading" and props["fit_rows"] > 50
    assert props["youngs_modulus_Pa"] == pytest.approx(solution["modulus"], rel=5e-3)
    assert props["poissons_ratio"] == pytest.approx(solution["poisson"], rel=5e-3)


# ----------------------------------------------------------------------------- the smoke preset


def test_pbm_triaxial_smoke_holds_its_confinement_on_the_reference(tmp_path):
    df = run_ok("pbm-triaxial-smoke", "reference", tmp_path / "run")
    props = json.loads((tmp_path / "run" / "run.json").read_text())["response"]
    assert props["case"] == "triaxial" and props["confining_stress_Pa"] == 1e7
    assert props["consolidated_axial_stress_Pa"] == pytest.approx(1e7, rel=0.01)
    assert props["confining_stress_deviation"] < 0.01
    axial = df["step"] >= props["consolidation_steps"]
    # the platens load it: the deviatoric stress rises to a few MPa, no bond breaks yet
    assert props["youngs_modulus_Pa"] > 0 and 0 < props["poissons_ratio"] < 0.5
    assert float(df["top_force_N"][axial].iloc[-1]) > 1.5 * float(df["top_force_N"][axial].iloc[0])
    shown = demcross("show", tmp_path / "run")
    assert shown.returncode == 0 and "confining_stress_deviation" in shown.stdout


# the engines with servo walls today (docs/load-cases.md, "What each engine runs")
RUN_TRIAXIAL = {"reference", "yade", "esys", "liggghts", "lammps"}


@pytest.mark.parametrize("engine", sorted(set(engine_names()) - RUN_TRIAXIAL))
def test_an_engine_without_servo_walls_refuses_triaxial_and_its_fidelity_says_unsupported(engine):
    from demcross import loadcases
    from demcross.errors import InputError

    adapter = get_adapter(engine)
    sc = load_scenario("pbm-triaxial-smoke")
    with pytest.raises(InputError, match=f"the {engine} engine cannot run it yet: its part for the servo walls"):
        loadcases.check(adapter, sc, specimen=None)
    assert [(r["part"], r["level"]) for r in loadcases.fidelity_rows(adapter, sc)] == [("servo_walls", "unsupported")]


@pytest.mark.parametrize("engine", sorted(RUN_TRIAXIAL))
def test_the_engines_with_servo_walls_declare_them(engine):
    from demcross import loadcases

    adapter = get_adapter(engine)
    rows = loadcases.fidelity_rows(adapter, load_scenario("pbm-triaxial-smoke"))
    level = adapter.boundary_parts["servo_walls"][0]
    assert [(r["part"], r["level"]) for r in rows] == [("servo_walls", level)]
    assert level in ("exact", "approximated")  # approximated: the engine's wall law binned (ESyS)


def test_liggghts_and_lammps_move_their_walls_with_the_same_servo_file():
    """styles/liggghts/servo_walls.h is the servo of both engines (no engine API in it): the LAMMPS plugin
    includes it, it is part of the plugin's build key, and no copy of it could part from it."""
    from pathlib import Path

    from demcross.adapters import lammps_build

    styles = Path(__file__).resolve().parent.parent / "styles"
    servo = styles / "liggghts" / "servo_walls.h"
    assert '#include "../liggghts/servo_walls.h"' in (styles / "lammps" / "fix_platens.cpp").read_text()
    assert servo in lammps_build.style_files()
    assert not (styles / "lammps" / "servo_walls.h").exists()


@pytest.mark.parametrize("engine", ["yade", "esys"])
def test_switching_off_the_platens_of_a_triaxial_run_is_refused_naming_the_field(tmp_path, engine):
    from helpers import demcross

    proc = demcross("run", "pbm-triaxial-smoke", "--engine", engine, "--out", tmp_path / "run", "--quiet",
                    "--set", f"engines.{engine}.platens=false")
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
    assert f"engines.{engine}.platens = false" in proc.stderr and "servo" in proc.stderr
    assert not (tmp_path / "run").exists()
