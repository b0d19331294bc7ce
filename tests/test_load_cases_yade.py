"""YADE's part of the `confined` (side walls), `tension` (grips) and `triaxial` (servo walls) load cases,
against the reference.

Side walls are fixed boxes like the platens (adapters/yade.py boundary_parts), grips are spheres with
every DOF blocked and their velocity aimed at z0 +- s(t). Both are claimed exact: a few spheres, the
simple-cubic lattice closed forms of tests/test_load_cases.py and the `*-smoke` presets must give the
reference's numbers to round-off (before the first break, where round-off cannot yet change which bond
breaks when).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest

from demcross.laws.shared import sphere_mass
from helpers import run_ok, write_scenario
from test_load_cases import NOWICKI_TRIAXIAL, K, R, check_lattice_tension, sc_scenario

pytestmark = pytest.mark.engine("yade")

FORCES = ["top_force_N", "bottom_force_N", "platen_gap_m", "kinetic_energy_J"]
ROUND_OFF = 1e-12  # relative to the column's largest value; measured 1e-14 and below


def both(path, tmp_path):
    return run_ok(path, "yade", tmp_path / "yade"), run_ok(path, "reference", tmp_path / "reference")


def response(run_dir):
    return json.loads((run_dir / "run.json").read_text())["response"]


def first_break_row(df) -> int:
    intact = df["bonds_intact"].to_numpy()
    fewer = np.flatnonzero(intact < intact[0])
    return int(fewer[0]) if len(fewer) else len(df)


def assert_round_off(y, r, columns, rows=None):
    rows = len(r) if rows is None else rows
    assert y["step"].tolist() == r["step"].tolist()
    for c in columns:
        a, b = y[c].to_numpy(float)[:rows], r[c].to_numpy(float)[:rows]
        scale = float(np.max(np.abs(b))) if rows else 0.0
        assert scale > 0, f"{c} is all zero on the reference: the comparison would prove nothing"
        np.testing.assert_allclose(a, b, rtol=0, atol=ROUND_OFF * scale, err_msg=c)


# ----------------------------------------------------------------------------- a few spheres


def test_a_sphere_pushing_an_x_and_a_y_wall_at_once_matches_the_reference_and_the_wall_law(tmp_path):
    """One sphere touching all four walls, moving at (-v, v/2): two independent linear springs of the same
    frequency, so the x_low and y_high pushes peak together and the side force (mean of four) peaks at
    (v + v/2) sqrt(m k_w pi r^2) / 4; the walls keep its energy."""
    v, density = 0.01, 1000.0
    sphere = {"x": 0.0, "y": 0.0, "z": 0.0, "r": R, "vx": -v, "vy": 0.5 * v, "vz": 0.0}
    sections = {"specimen": {"bond_tolerance": 1e-6}, "law": {"wall_stiffness": K, "density": density},
                "loading": {"case": "confined", "platen_gap": 0.01, "acceleration": 1e-6},  # platens far off
                "time": {"dt": "auto", "safety": 0.01, "steps": 800}, "output": {"every": 1}}
    y, r = both(write_scenario(tmp_path, [sphere], **sections), tmp_path)
    assert_round_off(y, r, ["side_force_N", "kinetic_energy_J"])
    stiffness = K * math.pi * R * R
    peak = 1.5 * v * math.sqrt(float(sphere_mass(R, density)) * stiffness) / 4
    assert float(y["side_force_N"].max()) == pytest.approx(peak, rel=1e-4)
    assert float(y["top_force_N"].abs().max()) == 0.0
    ke = y["kinetic_energy_J"].to_numpy(float)
    assert ke.min() < 0.5 * ke[0] and ke[len(ke) // 2:].max() == pytest.approx(ke[0], rel=1e-3)


def test_a_bonded_column_between_grips_matches_the_reference_through_its_break(tmp_path):
    """Four spheres in a column, the end ones gripped: the two free ones are pulled apart by three bonds
    until bonds break; every row (forces, gap, energy, counts) is the reference's to round-off."""
    particles = [{"x": 0.0, "y": 0.0, "z": 2 * R * k, "r": R} for k in range(4)]
    path = sc_scenario(tmp_path, particles=particles, case="tension", steps=1500, every=5, acceleration=1e-3)
    y, r = both(path, tmp_path)
    assert int(r["bonds_intact"].iloc[-1]) < 3, "the scenario must break a bond"
    assert y["bonds_intact"].tolist() == r["bonds_intact"].tolist()
    assert y["bonds_broken_tension"].tolist() == r["bonds_broken_tension"].tolist()
    assert_round_off(y, r, FORCES)
    assert y["side_force_N"].isna().all()
    assert float(y["top_force_N"].min()) < 0 and float(y["bottom_force_N"].min()) < 0  # pulled: negative


# ----------------------------------------------------------------------------- the lattice in closed form


def test_simple_cubic_lattice_confined_has_the_platen_modulus_and_silent_side_walls(tmp_path):
    n = 4
    path = sc_scenario(tmp_path, n=n, case="confined", steps=4400, every=20)
    df = run_ok(path, "yade", tmp_path / "run")
    props = response(tmp_path / "run")
    assert props["constrained_modulus_Pa"] == pytest.approx(n / (n + 1) * K * math.pi * R / 2, rel=1e-4)
    assert props["strain_at_peak"] == pytest.approx((n + 1) * 1e-4 / (2 * n * R), rel=0.01)
    # no Poisson coupling in this lattice: the walls touch the outer spheres and feel nothing
    assert df["side_force_N"].notna().all() and float(df["side_force_N"].abs().max()) == 0.0
    table = pd.read_parquet(tmp_path / "run" / "response.parquet")
    assert (table["lateral_stress_Pa"] == 0).all()


def test_simple_cubic_lattice_in_tension_breaks_a_whole_layer_in_one_step(tmp_path):
    n, d_t = 4, 1e-4
    # the break comes in step 2707 at the accuracy rule's dt (2.86 ms): 3600 steps run past it
    path = sc_scenario(tmp_path, n=n, case="tension", steps=3600, every=1)
    df = run_ok(path, "yade", tmp_path / "run")
    table = pd.read_parquet(tmp_path / "run" / "response.parquet")
    check_lattice_tension(df, table, response(tmp_path / "run"), n, d_t)


# ----------------------------------------------------------------------------- the presets


@pytest.mark.parametrize("preset, modulus", [("confined-smoke", "constrained_modulus_Pa"),
                                             ("tension-smoke", "youngs_modulus_Pa")])
def test_smoke_presets_match_the_reference_to_round_off_before_the_first_break(tmp_path, preset, modulus):
    y, r = both(preset, tmp_path)
    rows = first_break_row(r)
    assert 10 < rows < len(r), "the preset must break bonds, after some rows"
    assert first_break_row(y) == rows
    assert_round_off(y, r, FORCES + (["side_force_N"] if preset == "confined-smoke" else []), rows)
    props_y, props_r = response(tmp_path / "yade"), response(tmp_path / "reference")
    assert props_y[modulus] == pytest.approx(props_r[modulus], rel=1e-9)
    if preset == "confined-smoke":
        assert r["side_force_N"].iloc[:rows].max() > 0  # the walls do push before the first break


SERVO = ["side_force_x_N", "side_force_y_N", "side_gap_x_m", "side_gap_y_m", "side_force_N"]


def test_servo_walls_under_the_paper_law_match_the_reference_to_round_off_through_the_breaks(tmp_path):
    """The servo's boxes (shared.ServoWalls in the driver) hold, move and load as the reference's planes:
    every row's wall forces and gaps to round-off (measured 6e-14 of each column's largest value, 2026-12-21),
    the same bonds intact in every row, breaks included, and the same response."""
    scenario, *sets = NOWICKI_TRIAXIAL
    y = run_ok(scenario, "yade", tmp_path / "yade", *sets)
    r = run_ok(scenario, "reference", tmp_path / "reference", *sets)
    assert_round_off(y, r, FORCES + SERVO)
    assert y["bonds_intact"].tolist() == r["bonds_intact"].tolist()
    assert 0 < first_break_row(r) < len(r)
    props_y, props_r = response(tmp_path / "yade"), response(tmp_path / "reference")
    for name in ("confining_stress_held_Pa", "consolidated_axial_stress_Pa", "deviatoric_peak_Pa", "youngs_modulus_Pa"):
        assert props_y[name] == pytest.approx(props_r[name], rel=1e-9), name


def test_the_driver_writes_the_side_force_and_gauge_columns_the_adapter_reads():
    """One declaration (templates/contracts.py, copied beside the driver): the driver names the columns
    through it and restates neither."""
    from demcross.adapters.base import TEMPLATES
    from demcross.adapters.yade import RADIAL_STRAIN_COLUMN, SERVO_COLUMNS, SERVO_PATH, SIDE_FORCE_COLUMN
    from demcross.templates import contracts

    ours = (SIDE_FORCE_COLUMN, RADIAL_STRAIN_COLUMN, SERVO_COLUMNS, SERVO_PATH)
    assert ours == (contracts.SIDE_FORCE_COLUMN, contracts.RADIAL_STRAIN_COLUMN, contracts.YADE_SERVO_COLUMNS,
                    contracts.SERVO_PATH)
    driver = (TEMPLATES / "yade" / "crush.py").read_text()
    for line in ("SIDE_FORCE_HEADER = contracts.SIDE_FORCE_COLUMN", "RADIAL_STRAIN_HEADER = contracts.RADIAL_STRAIN_COLUMN",
                 "SERVO_HEADER = contracts.YADE_SERVO_COLUMNS", "SERVO_PATH = contracts.SERVO_PATH"):
        assert line in driver
    for name in (SIDE_FORCE_COLUMN, RADIAL_STRAIN_COLUMN, *SERVO_COLUMNS, SERVO_PATH):
        assert f'"{name}"' not in driver, f"the driver restates {name}"


def test_the_mid_height_gauge_gives_the_references_radial_strain(tmp_path):
    """The FCC block under platens (tests/fcc_lattice.py): its gauge's radial strain at every row, and so
    Poisson's ratio, are the reference's to round-off (the block's 240 bonds sum symmetric motions: its
    platen forces differ by up to 3.2e-12 of their largest value, so 1e-10 here)."""
    from fcc_lattice import write_fcc_scenario

    y, r = both(write_fcc_scenario(tmp_path, steps=440, acceleration=2.5e-5), tmp_path)
    assert y["step"].tolist() == r["step"].tolist()
    for c in FORCES + ["radial_strain"]:
        scale = float(r[c].abs().max())
        assert scale > 0, c
        np.testing.assert_allclose(y[c].to_numpy(float), r[c].to_numpy(float), rtol=0, atol=1e-10 * scale, err_msg=c)
    assert float(r["radial_strain"].iloc[-1]) > 0  # the block bulges
    assert response(tmp_path / "yade")["poissons_ratio"] == pytest.approx(response(tmp_path / "reference")[
        "poissons_ratio"], rel=1e-9)


def test_tension_without_platens_option_is_refused_naming_the_field(tmp_path):
    from helpers import demcross

    path = sc_scenario(tmp_path, case="tension", engines={"yade": {"platens": False}})
    proc = demcross("run", path, "--engine", "yade", "--out", tmp_path / "run", "--quiet")
    assert proc.returncode == 2, proc.stderr
    assert "engines.yade.platens = false" in proc.stderr and "tension" in proc.stderr
    assert "Traceback" not in proc.stderr and not (tmp_path / "run").exists()


PURE_PARTS = r'''
import math, sys
sys.path.insert(0, sys.argv[1])
import crush
assert "yade" not in sys.modules
walls = [{"axis": 0, "position_m": -0.1, "inward": 1}, {"axis": 1, "position_m": 0.2, "inward": -1}]
(c, e) = crush.side_wall_box(walls[0], 5.0, 0.5, (0.0, 1.0, 2.0))
assert c == (-0.6, 1.0, 2.0) and e == (0.5, 5.0, 5.0), (c, e)
(c, e) = crush.side_wall_box(walls[1], 5.0, 0.5, (0.0, 1.0, 2.0))
assert c == (0.0, 0.7, 2.0) and e == (5.0, 0.5, 5.0), (c, e)
# spheres push the low wall toward -x and the high wall toward +y: both compression, positive
assert crush.side_force([(-3.0, 9.0, 9.0), (9.0, 1.0, 9.0)], walls) == 2.0
assert math.isnan(crush.side_force([], []))
named = [dict(w, name=n) for w, n in zip(walls, ("x_low", "y_high"))]
pushes = crush.servo_pushes([(-3.0, 9.0, 9.0), (9.0, 1.0, 9.0)], named, [(0.0, 0.0, -4.0), (0.0, 0.0, 5.0)])
assert pushes == {"x_low": 3.0, "y_high": 1.0, "bottom": 4.0, "top": 5.0}, pushes
boundary, grip, path = crush.read_boundary(sys.argv[1])
assert grip == [1, 0, -1] and path == [(0.0, 0.0), (0.25, 0.5)], (grip, path)
assert crush.grip_faces(boundary, 0.25) == (-0.25, 1.25)
boundary, grip, path = crush.read_boundary(sys.argv[2])  # no boundary.json: a crush between platens
assert boundary["platens"] and boundary["side_walls"] == [] and grip is None and path is None
print("ok")
'''


def test_the_drivers_pure_load_case_parts_under_debians_python(tmp_path):
    import subprocess
    from pathlib import Path

    from demcross.adapters.drivers import copy_driver
    from demcross.loadcases.base import Boundary

    python = Path("/usr/bin/python3")
    if not python.is_file():
        pytest.skip("Debian's /usr/bin/python3 (the engines' interpreter) is not on this machine")
    inputs, bare = tmp_path / "inputs", tmp_path / "bare"
    inputs.mkdir(), bare.mkdir()
    copy_driver(inputs, "yade/crush.py", "crush.py")
    Boundary("tension", platens=False, grip=np.array([1, 0, -1]), grip_faces_z0=(0.0, 1.0)).write(inputs)
    (inputs / "grip_path.csv").write_text("step,travel_m,speed_m_s\n0,0,0\n1,0.25,0.5\n")
    proc = subprocess.run([str(python), "-c", PURE_PARTS, str(inputs), str(bare)], capture_output=True, text=True,
                          timeout=60, cwd=tmp_path)
    assert proc.returncode == 0 and proc.stdout.strip() == "ok", proc.stdout + proc.stderr


def test_an_envelope_runs_on_yade(tmp_path):
    """`demcross envelope --engine yade` on pbm-envelope-smoke at 5 and 40 MPa (the parallel bond on YADE's
    servo walls), 2600 steps: YADE's CohFrict bond (breaks on its normal force alone, no bending term) has not
    peaked by the preset's 1300 (measured: no run of the example peaked, 2026-12-21). Both runs give a point,
    the servo holds each confinement within 15 % at its 1 m/s, sigma_1 rises with the confinement by more than
    half of it, the fit and the report are written."""
    from helpers import demcross
    from test_envelope import write_campaign

    out = tmp_path / "envelope"
    campaign = write_campaign(tmp_path / "campaign.toml", set=["time.steps=2600"])
    proc = demcross("envelope", campaign, "--engine", "yade", "--cores", "1",
                    "--out", out)
    assert proc.returncode == 0, proc.stderr[-3000:]
    envelope = json.loads((out / "envelope.json").read_text())
    assert envelope["engine"] == "yade"
    runs = sorted(envelope["runs"], key=lambda r: r["confining_stress_Pa"])
    assert [r["status"] for r in runs] == ["ok", "ok"]
    for run in runs:  # the servo's lag at 1 m/s: measured a largest departure of 10.3 % at 5 MPa, 1.3 % at 40
        assert run["confining_stress_held_Pa"] == pytest.approx(run["confining_stress_Pa"], rel=0.1)
        assert run["confining_stress_deviation"] < 0.15
    # measured sigma_1 157.5 and 202.6 MPa, the deviatoric peak rising too (152.2, 162.2 MPa)
    assert runs[1]["peak_stress_Pa"] > runs[0]["peak_stress_Pa"] + 0.5 * (4e7 - 5e6)
    assert runs[1]["deviatoric_peak_Pa"] > runs[0]["deviatoric_peak_Pa"]
    assert envelope["mohr_coulomb"]["points"] == 2 and (out / "report.html").is_file()
