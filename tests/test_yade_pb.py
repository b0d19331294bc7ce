"""The parallel-bond law on YADE (CohFrictMat, Law2_ScGeom6D_CohFrictPhys_CohesionMoment), with the real YADE.

The dimer closed forms of tests/test_parallel_bond.py hold on YADE for the parts it runs exactly (axial,
twisting and bending modes, breaking in tension and in shear at the predicted step, the friction limit,
oblique impacts); where its law differs (adapters/yade_pb.py VARIANTS) YADE equals the reference emulating
it (`engines.reference.emulate = "yade"`) to round-off and differs from the law itself by more, which each
test checks too, so that an emulated part is really YADE's. Every YADE detail the driver relies on (the
contact point and shear increment, the first-order rotation, the total normal force, the force-only break
criteria, NewtonIntegrator's damping sign) is pinned by one of these runs.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from helpers import run_ok, write_scenario
from test_parallel_bond import (AREA, GAP, INERTIA, KN, MODES, M, R, SPIN, V, C, discrete_theta, first_step_above,
                                law, measured_theta, sphere)

pytestmark = pytest.mark.engine("yade")

EMULATE = ["--set", 'engines.reference.emulate="yade"']
NO_PLATENS = {"yade": {"platens": False}, "reference": {"platens": False}}


def dimer(tmp_path: Path, name: str, first: dict, second: dict, gap: float, dt: float, steps: int,
          **law_changes) -> Path:
    """Two spheres of radius R bonded at centre distance 2R + gap along x, no platens, every step a row."""
    c = R + gap / 2
    return write_scenario(tmp_path / name, [sphere(-c, **first), sphere(c, **second)], [{"i": 0, "j": 1}],
                          law=law(**law_changes), time={"dt": dt, "steps": steps}, engines=NO_PLATENS)


def runs(tmp_path: Path, scenario: Path, law_too: bool = True) -> dict[str, pd.DataFrame]:
    """The scenario on YADE, on the reference emulating YADE and (law_too) on the reference itself."""
    out = {"yade": run_ok(scenario, "yade", scenario.parent / "yade"),
           "emulated": run_ok(scenario, "reference", scenario.parent / "emulated", *EMULATE)}
    if law_too:
        out["law"] = run_ok(scenario, "reference", scenario.parent / "law")
    return out


def largest(a: pd.DataFrame, b: pd.DataFrame, column: str) -> float:
    """Largest |a - b| of a column over the run, relative to b's largest |value|."""
    x, y = a[column].to_numpy(float), b[column].to_numpy(float)
    return float(np.max(np.abs(x - y)) / np.max(np.abs(y)))


def energy(df: pd.DataFrame) -> np.ndarray:
    return (df["kinetic_energy_J"] + df["rotational_kinetic_energy_J"]).to_numpy(float)


def breaks(run: Path) -> list:
    """(step, bond, mode) of every break: YADE's raw/breaks.txt or the reference's raw/bond_breaks.csv."""
    yade = run / "raw" / "breaks.txt"
    df = pd.read_csv(yade, sep=" ") if yade.is_file() else pd.read_csv(run / "raw" / "bond_breaks.csv")
    return sorted(zip(df["step"].tolist(), df["bond"].tolist(), df["mode"].tolist()))


# ------------------------------------------------------------------------------------------- the dimer


@pytest.mark.parametrize("mode", ["axial", "twist", "bending"])
def test_dimer_modes_oscillate_at_their_closed_form(tmp_path, mode):
    """Along a fixed line of centres YADE's total normal force, its vector twist and its first-order
    rotation are the law's: the three modes keep velocity Verlet's discrete frequency to round-off.

    The axial mode at 1e3 x the reference test's amplitude (1e-8 m): YADE's total normal force is a
    difference of two 2 mm lengths, whose last bit (4e-19 m) is 4e-8 of an extension of 1e-11 m."""
    first, second, omega2 = MODES[mode]
    if mode == "axial":
        first, second = {"vx": -1e3 * V}, {"vx": 1e3 * V}
    omega = math.sqrt(omega2)
    dt = 0.02 / omega
    sc = dimer(tmp_path, mode, first, second, GAP, dt, int(0.45 * math.pi / (omega * dt)))
    df = run_ok(sc, "yade", tmp_path / mode / "yade")
    np.testing.assert_allclose(measured_theta(df), discrete_theta(omega, dt), rtol=1e-9)


def test_the_shear_mode_keeps_its_frequency_and_equals_the_emulated_law(tmp_path):
    """The shear mode turns the line of centres: YADE's first-order rotation and total normal force are
    then not the law's, by far less than the closed form's tolerance at this amplitude (1e-8 rad)."""
    first, second, omega2 = MODES["shear"]
    omega = math.sqrt(omega2)
    dt = 0.02 / omega
    sc = dimer(tmp_path, "shear", first, second, GAP, dt, int(0.45 * math.pi / (omega * dt)))
    got = runs(tmp_path, sc, law_too=False)
    np.testing.assert_allclose(measured_theta(got["yade"]), discrete_theta(omega, dt), rtol=1e-9)
    assert largest(got["yade"], got["emulated"], "kinetic_energy_J") < 1e-13


def test_a_tumbling_dimer_equals_the_emulated_law_and_not_the_law(tmp_path):
    """All six relative motions at once, large enough to turn the pair: YADE's first-order rotation, vector
    twist and total normal force (adapters/yade_pb.py) are what the emulating reference runs, to round-off;
    the law itself differs by orders of magnitude more."""
    first = {"vx": -0.1, "vy": 0.02, "wx": 100.0, "wz": 300.0}
    second = {"vx": 0.1, "vz": 0.01, "wy": -200.0}
    omega = math.sqrt(2 * KN * AREA / M)
    dt = 0.02 / omega
    got = runs(tmp_path, dimer(tmp_path, "tumble", first, second, GAP, dt, 300))
    for column in ("kinetic_energy_J", "rotational_kinetic_energy_J"):
        assert largest(got["yade"], got["emulated"], column) < 1e-12, column
    assert largest(got["yade"], got["law"], "kinetic_energy_J") > 1e-9  # the variants matter here


def test_a_dimer_breaks_in_tension_at_its_tensile_strength(tmp_path):
    """CohFrict breaks when F_n > sigma_c A, in the step the law does; the pair then flies apart."""
    omega = math.sqrt(2 * KN * AREA / M)
    dt = 0.02 / omega
    theta = discrete_theta(omega, dt)
    strength = 0.5 * KN * 2 * V / omega
    sc = dimer(tmp_path, "pull", {"vx": -V}, {"vx": V}, GAP, dt, 100, bond_tensile_strength=strength)
    df = run_ok(sc, "yade", tmp_path / "pull" / "yade")
    step = first_step_above(strength, KN * 2 * V * dt, theta, 100)
    assert breaks(tmp_path / "pull" / "yade") == [(step, 0, "tension")]
    row = df.loc[df["step"] == step]
    assert (row["bonds_intact"].item(), row["bonds_broken_tension"].item(), row["bonds_broken_shear"].item()) == (0, 1, 0)
    assert df["bonds_broken_compression"].isna().all()
    after = df.loc[df["step"] >= step, "kinetic_energy_J"].to_numpy()
    np.testing.assert_allclose(after, after[0], rtol=1e-12)


def test_a_dimer_breaks_in_shear_at_its_cohesion(tmp_path):
    first, second, omega2 = MODES["shear"]
    omega = math.sqrt(omega2)
    dt = 0.02 / omega
    theta = discrete_theta(omega, dt)
    rate = 2 * V * (1 + M * C * C / INERTIA)
    cohesion = 0.5 * 8e12 * rate / omega
    sc = dimer(tmp_path, "slide", first, second, GAP, dt, 100, bond_cohesion=cohesion)
    df = run_ok(sc, "yade", tmp_path / "slide" / "yade")
    step = first_step_above(cohesion, 8e12 * rate * dt, theta, 100)
    assert breaks(tmp_path / "slide" / "yade") == [(step, 0, "shear")]
    row = df.loc[df["step"] == step]
    assert (row["bonds_broken_tension"].item(), row["bonds_broken_shear"].item()) == (0, 1)


def test_the_bending_moment_does_not_break_a_yade_bond(tmp_path):
    """CohFrict's tensile test reads the normal force only: the bending mode that breaks the law's bond in
    tension (sigma = |M_b| R/I) leaves YADE's intact, as the reference emulating it."""
    first, second, omega2 = MODES["bending"]
    omega = math.sqrt(omega2)
    dt = 0.02 / omega
    per_step = KN * 2 * SPIN * dt * R
    strength = 0.5 * per_step / (omega * dt)
    got = runs(tmp_path, dimer(tmp_path, "bend", first, second, GAP, dt, 100, bond_tensile_strength=strength))
    assert got["law"]["bonds_broken_tension"].iloc[-1] == 1
    assert got["yade"]["bonds_intact"].tolist() == got["emulated"]["bonds_intact"].tolist() == [1] * 101


def test_local_damping_is_newtonintegrators_and_the_emulated_laws(tmp_path):
    """YADE damps with the sign of a (v + dt/2 a), the law with the sign of v: a damped dimer on YADE equals
    the emulating reference to round-off, not the law; both take about the closed-form share per half cycle."""
    alpha = 0.3
    omega = math.sqrt(2 * KN * AREA / M)
    dt = 0.02 / omega
    steps = int(3.2 * math.pi / (omega * dt))
    got = runs(tmp_path, dimer(tmp_path, "damped", {"vx": -V}, {"vx": V}, GAP, dt, steps, local_damping=alpha))
    assert largest(got["yade"], got["emulated"], "kinetic_energy_J") < 1e-12
    assert largest(got["yade"], got["law"], "kinetic_energy_J") > 1e-3
    e = got["yade"]["kinetic_energy_J"].to_numpy()
    peaks = [k for k in range(1, len(e) - 1) if e[k] >= e[k - 1] and e[k] > e[k + 1]]
    np.testing.assert_allclose(e[peaks[1:]] / e[peaks[:-1]], (1 - alpha) / (1 + alpha), rtol=0.1)


# ------------------------------------------------------------------------------------------- friction


def test_a_sphere_sliding_between_platens_decelerates_at_the_friction_limit(tmp_path):
    """Both platen contacts slip (wall_friction set on every new wall contact by the fix pass):
    v = v0 - mu k_w pi r^2 U t^2 / m, as on the reference."""
    k_w, mu, U, v0 = 2e13, 0.4, 1e-3, 0.5
    omega = math.sqrt(2 * k_w * AREA / M)
    dt = 0.01 / omega
    sc = write_scenario(tmp_path / "slide", [sphere(0.0, vx=v0)], None, law=law(wall_stiffness=k_w, wall_friction=mu),
                        loading={"motion": "velocity", "velocity": U}, time={"dt": dt, "steps": 400})
    df = run_ok(sc, "yade", tmp_path / "slide" / "yade")
    t = df["time_s"].to_numpy()
    v = np.sqrt(2 * df["kinetic_energy_J"].to_numpy() / M)
    expected = v0 - mu * k_w * AREA * U * t**2 / M
    late = t > 20 * dt
    np.testing.assert_allclose(v[late], expected[late], rtol=0, atol=1e-3 * (v0 - expected[-1]))
    assert v[-1] < v0 - 0.5 * (v0 - expected[-1])


def test_an_oblique_impact_in_gross_sliding_spins_by_mu_and_the_normal_impulse(tmp_path):
    """A new sphere-sphere contact gets the law's stiffness and friction in its first step (fix pass)."""
    mu, vn, vt = 0.2, 0.02, 0.06
    omega = math.sqrt(2 * KN * AREA / M)
    dt = 0.001 / omega
    steps = int(1.2 * math.pi / omega / dt)
    sc = write_scenario(tmp_path / "impact", [sphere(-R, vx=vn / 2, vy=-vt / 2), sphere(R, vx=-vn / 2, vy=vt / 2)], [],
                        law=law(friction=mu), time={"dt": dt, "steps": steps}, engines=NO_PLATENS)
    got = runs(tmp_path, sc, law_too=False)
    df = got["yade"]
    impulse = M * vn
    spin = mu * impulse * R / INERTIA
    assert df["rotational_kinetic_energy_J"].iloc[-1] == pytest.approx(2 * 0.5 * INERTIA * spin**2, rel=1e-3)
    vt_after = vt - 2 * mu * impulse / M
    assert df["kinetic_energy_J"].iloc[-1] == pytest.approx(2 * 0.5 * M * ((vn / 2) ** 2 + (vt_after / 2) ** 2), rel=1e-3)
    assert largest(df, got["emulated"], "rotational_kinetic_energy_J") < 1e-12


def test_an_oblique_impact_on_a_frictional_platen_spins_by_mu_and_the_normal_impulse(tmp_path):
    mu, vn, vt = 0.1, 0.05, 1.0
    k_w = 2e13
    omega = math.sqrt(k_w * AREA / M)
    dt = 0.005 / omega
    gap = 1e-8
    steps = int((gap / vn + math.pi / omega) / dt * 1.2)
    sc = write_scenario(tmp_path / "platen", [sphere(0.0, vx=vt, vz=-vn)], None, law=law(wall_stiffness=k_w, wall_friction=mu),
                        loading={"motion": "velocity", "velocity": 0.0, "platen_gap": gap}, time={"dt": dt, "steps": steps})
    df = run_ok(sc, "yade", tmp_path / "platen" / "yade")
    spin = mu * 2 * M * vn * R / INERTIA
    assert df["rotational_kinetic_energy_J"].iloc[-1] == pytest.approx(0.5 * INERTIA * spin**2, rel=1e-3)
    assert df["kinetic_energy_J"].iloc[-1] == pytest.approx(0.5 * M * (vn**2 + (vt - 2 * mu * vn) ** 2), rel=1e-3)


def test_a_spinning_sphere_on_a_frictional_platen_equals_the_emulated_law(tmp_path):
    """A sphere pressed on the bottom platen, spinning about the platen's normal while it slides: YADE twirls
    the wall contact's shear force by half the sphere's spin (first order), as the emulated law does."""
    k_w = 2e13
    omega = math.sqrt(k_w * AREA / M)
    dt = 0.01 / omega
    sc = write_scenario(tmp_path / "spin", [sphere(0.0, vx=2e-3, vz=-2e-2, wz=2e4)], None,
                        law=law(wall_stiffness=k_w, wall_friction=0.3),
                        loading={"motion": "velocity", "velocity": 0.0, "platen_gap": 0.0}, time={"dt": dt, "steps": 300})
    got = runs(tmp_path, sc)
    for column in ("kinetic_energy_J", "rotational_kinetic_energy_J", "bottom_force_N"):
        assert largest(got["yade"], got["emulated"], column) < 1e-10, column
    assert largest(got["yade"], got["law"], "kinetic_energy_J") > 1e-9  # the law does not turn it


# ------------------------------------------------------------------------------------------- a crush


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    """pbm-smoke with bonds weak enough to break in both modes within its 400 steps."""
    tmp = tmp_path_factory.mktemp("pbm-smoke")
    weak = ["--set", "law.bond_tensile_strength=1e6", "--set", "law.bond_cohesion=1e6",
            # the loading pbm-smoke had when this was measured (its preset now runs 500 steps of 1e-7 s at 1 m/s,
            # whose crush splits YADE from its oracle at 1e-7 after the breaks)
            "--set", "loading.velocity=0.5", "--set", "time.dt=1e-8", "--set", "time.steps=400",
            "--set", "output.snapshots=[0, 200, 400]"]
    return {"yade": run_ok("pbm-smoke", "yade", tmp / "yade", *weak),
            "emulated": run_ok("pbm-smoke", "reference", tmp / "emulated", *EMULATE, *weak), "tmp": tmp}


def test_pbm_smoke_equals_the_reference_emulating_yade(smoke):
    """Every output row: platen forces to 1e-11 of their peak (the boxes' faces are rounded to the ulp of
    their centre, 1e-12 of the platens' penetrations), energies to 1e-11, the same bonds broken in the
    same steps and modes."""
    yade, emulated = smoke["yade"], smoke["emulated"]
    for column in ("top_force_N", "bottom_force_N", "kinetic_energy_J", "rotational_kinetic_energy_J"):
        assert largest(yade, emulated, column) < 1e-11, column
    for column in ("bonds_intact", "bonds_broken_tension", "bonds_broken_shear"):
        assert yade[column].tolist() == emulated[column].tolist(), column
    assert yade["bonds_broken_tension"].iloc[-1] > 0 and yade["bonds_broken_shear"].iloc[-1] > 0
    assert breaks(smoke["tmp"] / "yade") == breaks(smoke["tmp"] / "emulated")


# ----------------------------------------------------------------------------- servo walls (triaxial)

# column -> tolerance relative to its largest value (measured 2026-12-21: forces 2.8e-12, gaps 7e-16, kinetic
# energy 1.0e-11, rotational 8e-11, which sums tiny spins)
SERVO_COLUMNS = {"top_force_N": 1e-11, "bottom_force_N": 1e-11, "platen_gap_m": 1e-14, "side_force_x_N": 1e-11,
                 "side_force_y_N": 1e-11, "side_gap_x_m": 1e-14, "side_gap_y_m": 1e-14, "kinetic_energy_J": 1e-9,
                 "rotational_kinetic_energy_J": 1e-9}


def test_pbm_triaxial_smoke_holds_its_confining_stress_within_1_percent_on_yade(tmp_path):
    """The issue's done-when on YADE: through the axial loading the side walls stay within 1 % of 10 MPa
    (measured 0.18 %, the reference emulating YADE 0.18 %, the law itself 0.16 %), after a hydrostatic
    consolidation (the platens were servo walls too)."""
    df = run_ok("pbm-triaxial-smoke", "yade", tmp_path / "yade")
    import json

    props = json.loads((tmp_path / "yade" / "run.json").read_text())["response"]
    assert props["confining_stress_deviation"] < 0.01
    assert props["consolidated_axial_stress_Pa"] == pytest.approx(1e7, rel=0.01)
    axial = df["step"] >= props["consolidation_steps"]
    assert float(df["top_force_N"][axial].iloc[-1]) > 1.5 * float(df["top_force_N"][axial].iloc[0])
    assert props["youngs_modulus_Pa"] > 0 and 0 < props["poissons_ratio"] < 0.5


def test_servo_walls_equal_the_reference_emulating_yade_without_damping(tmp_path):
    """pbm-triaxial-smoke without local damping, 200 steps of axial loading: every wall force, gap and
    energy to round-off of the emulated law (SERVO_COLUMNS), the same bonds.
    With the preset's damping (0.7) the runs part by up to 1e-5 over its 1000 steps (measured): YADE's damping
    sign rule sign(a (v + dt/2 a)) jumps by 2 x 0.7 |a| when round-off flips a near-zero product, and the
    specimen's dynamics amplify it."""
    sets = ["--set", "law.local_damping=0.0", "--set", "time.steps=600", "--set", "output.snapshots=[0, 600]"]
    yade = run_ok("pbm-triaxial-smoke", "yade", tmp_path / "yade", *sets)
    emulated = run_ok("pbm-triaxial-smoke", "reference", tmp_path / "emulated", *EMULATE, *sets)
    assert yade["step"].tolist() == emulated["step"].tolist()
    for column, tolerance in SERVO_COLUMNS.items():
        assert largest(yade, emulated, column) < tolerance, column
    assert yade["bonds_intact"].tolist() == emulated["bonds_intact"].tolist()
    assert float(emulated["side_force_x_N"].iloc[-1]) > 0
