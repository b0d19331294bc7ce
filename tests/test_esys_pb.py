"""The parallel-bond law on ESyS-Particle (RotSpheres, RotBondPrms, RotFrictionPrms), with the real ESyS.

ESyS's rotational bond is Wang et al.'s, not the parallel bond (adapters/esys_pb.py): the closed forms of
tests/test_parallel_bond.py hold where the two coincide (the axial and twisting modes of touching spheres, a
tension break at the tensile strength, friction in gross sliding); everywhere ESyS equals the reference
emulating it (`engines.reference.emulate = "esys"`), which computes ESyS's formulas in ESyS's order of
operations: a free dimer bit for bit, and a crush to the round-off that ESyS's own bond amplifies (its
angles are acos near 1). Each test also checks that the parallel bond itself differs, so that what is
emulated is ESyS's.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from demcross import events
from demcross.snapshots import read_particles_vtu
from helpers import demcross, run_ok, write_scenario
from test_parallel_bond import (AREA, INERTIA, KN, KS, MODES, M, R, SPIN, V, discrete_theta, first_step_above, law,
                                sphere)

pytestmark = pytest.mark.engine("esys")

EMULATE = ["--set", 'engines.reference.emulate="esys"']
NO_PLATENS = {"esys": {"platens": False}, "reference": {"platens": False}}


def dimer(tmp_path: Path, name: str, first: dict, second: dict, dt: float, steps: int, snapshots=(), **law_changes) -> Path:
    """Two touching spheres of radius R bonded along x (ESyS's rest length is r_i + r_j), no platens."""
    return write_scenario(tmp_path / name, [sphere(-R, **first), sphere(R, **second)], [{"i": 0, "j": 1}],
                          law=law(**law_changes), time={"dt": dt, "steps": steps},
                          output={"every": 1, "snapshots": list(snapshots)}, engines=NO_PLATENS)


def snapshots(run: Path) -> dict[int, dict[str, np.ndarray]]:
    out = {}
    for vtu in sorted((run / "snapshots").glob("step_*.vtu")):
        points, data = read_particles_vtu(vtu)
        out[int(vtu.stem.split("_")[1])] = {"x": points, "v": data["velocity"], "w": data["angular_velocity"]}
    return out


def largest(a: pd.DataFrame, b: pd.DataFrame, column: str) -> float:
    x, y = a[column].to_numpy(float), b[column].to_numpy(float)
    return float(np.max(np.abs(x - y)) / np.max(np.abs(y)))


def half_step_energy(theta: float, n: np.ndarray) -> np.ndarray:
    """Symplectic Euler's kinetic energy of an oscillator started at equilibrium with v(-1/2) = V, over
    that of V: cos^2((n - 1/2) theta) / cos^2(theta/2) (ESyS reports the half-step velocities)."""
    return np.cos((n - 0.5) * theta) ** 2 / math.cos(0.5 * theta) ** 2


# ------------------------------------------------------------------------------------------- the dimer


def test_a_tumbling_dimer_is_the_emulated_law_bit_for_bit(tmp_path):
    """All six relative motions of a touching dimer: ESyS's positions, velocities and spins equal the
    reference emulating it exactly (its formulas in its order of operations); the law itself is far off."""
    first = {"vx": -0.1, "vy": 0.02, "wx": 100.0, "wz": 300.0}
    second = {"vx": 0.1, "vz": 0.01, "wy": -200.0}
    omega = math.sqrt(2 * KN * AREA / M)
    dt = 0.02 / omega
    sc = dimer(tmp_path, "tumble", first, second, dt, 200, snapshots=(100, 200))
    run_ok(sc, "esys", tmp_path / "tumble" / "esys")
    run_ok(sc, "reference", tmp_path / "tumble" / "emulated", *EMULATE)
    law_df = run_ok(sc, "reference", tmp_path / "tumble" / "law")
    got, emulated = snapshots(tmp_path / "tumble" / "esys"), snapshots(tmp_path / "tumble" / "emulated")
    for step in (100, 200):
        for key in ("x", "v", "w"):
            np.testing.assert_array_equal(got[step][key], emulated[step][key], err_msg=f"{key} at step {step}")
    law_w = snapshots(tmp_path / "tumble" / "law")[200]["w"]
    assert np.abs(got[200]["w"] - law_w).max() > 1e-3 * np.abs(law_w).max()
    assert len(law_df) == 201


# Wang's angles are acos of numbers near 1, which rounds to 0 below 3e-8 rad: the modes of the angles run at
# 1e4 x the reference tests' amplitudes (1e-7 m, 1e-4 rad), where acos resolves them to 1e-16/angle^2
RESOLVED = 1e4
TOUCHING_SPIN = -M * R * V / INERTIA  # the shear mode's common spin for touching spheres (no angular momentum)
ESYS_MODES = {
    # name: (motion of sphere 0, of sphere 1, omega^2), touching spheres (test_parallel_bond's MODES have a
    # gap, which ESyS's rest length r_i + r_j would pre-stretch)
    "axial": MODES["axial"],
    "twist": ({"wx": -RESOLVED * SPIN}, {"wx": RESOLVED * SPIN}, MODES["twist"][2]),
    # slide and a common spin: no relative rotation, so Wang's shear k_s (r_i + r_j) gamma, with gamma the
    # angle of the centre line in sphere 0's frame, is the parallel bond's k_s A times the slide at the contact
    "shear": ({"vy": -RESOLVED * V, "wz": RESOLVED * TOUCHING_SPIN}, {"vy": RESOLVED * V, "wz": RESOLVED * TOUCHING_SPIN},
              KS * AREA * (2 / M + 2 * R * R / INERTIA)),
}
SHEAR_RATE = 2 * RESOLVED * V * (1 + M * R * R / INERTIA)  # d/dt of the slide at the contact, 2u - 2R theta


@pytest.mark.parametrize("mode", list(ESYS_MODES))
def test_axial_twisting_and_shear_modes_oscillate_at_their_closed_form(tmp_path, mode):
    """Along a fixed line of centres Wang's normal force and twisting moment are the parallel bond's, and so
    is its shear force while the spheres turn together: the modes keep the discrete frequency of their
    closed form, seen through ESyS's half-step kinetic energy (6 significant digits in its savers)."""
    first, second, omega2 = ESYS_MODES[mode]
    omega = math.sqrt(omega2)
    dt = 0.02 / omega
    steps = int(0.45 * math.pi / (omega * dt))
    df = run_ok(dimer(tmp_path, mode, first, second, dt, steps), "esys", tmp_path / mode / "esys")
    if mode == "twist":
        small = run_ok(dimer(tmp_path, "small", *MODES["twist"][:2], dt, 10), "esys", tmp_path / "small" / "esys")
        energy = small["rotational_kinetic_energy_J"].to_numpy(float)
        assert (energy == energy[0]).all()  # no twisting moment at 1e-9 rad a step: acos(1) = 0
    energy = (df["kinetic_energy_J"] + df["rotational_kinetic_energy_J"]).to_numpy(float)
    n = df["step"].to_numpy()
    np.testing.assert_allclose(energy / energy[0], half_step_energy(discrete_theta(omega, dt), n), rtol=2e-5, atol=2e-6)


def test_the_bending_mode_is_wangs_not_the_parallel_bonds(tmp_path):
    """Wang's bond turns a relative rotation into half the bending moment and a shear force: the bending
    mode of the parallel bond is not an eigenmode of ESyS's bond, whose motion the emulated law follows."""
    first, second, omega2 = MODES["bending"]
    omega = math.sqrt(omega2)
    dt = 0.02 / omega
    steps = int(0.45 * math.pi / (omega * dt))
    sc = dimer(tmp_path, "bend", first, second, dt, steps, snapshots=(steps,))
    run_ok(sc, "esys", tmp_path / "bend" / "esys")
    run_ok(sc, "reference", tmp_path / "bend" / "emulated", *EMULATE)
    law_df = run_ok(sc, "reference", tmp_path / "bend" / "law")
    got, emulated = snapshots(tmp_path / "bend" / "esys"), snapshots(tmp_path / "bend" / "emulated")
    np.testing.assert_array_equal(got[steps]["w"], emulated[steps]["w"])
    law_energy = (law_df["kinetic_energy_J"] + law_df["rotational_kinetic_energy_J"]).to_numpy(float)
    assert law_energy[-1] < 0.05 * law_energy[0]  # the law's mode is near its quarter period: energy gone
    esys_energy = 0.5 * 0.4 * M * R * R * np.sum(got[steps]["w"] ** 2)
    assert esys_energy > 0.2 * law_energy[0]  # ESyS's is not


def test_a_dimer_breaks_in_tension_at_its_tensile_strength(tmp_path):
    """F_n/N_max > 1 with N_max = sigma_c A exactly per bond: the bond breaks in the step the law says (it
    acts once more in that step, as ESyS's bonds do); ESyS does not say how a bond broke."""
    omega = math.sqrt(2 * KN * AREA / M)
    dt = 0.02 / omega
    theta = discrete_theta(omega, dt)
    strength = 0.5 * KN * 2 * V / omega
    sc = dimer(tmp_path, "pull", {"vx": -V}, {"vx": V}, dt, 100, bond_tensile_strength=strength)
    df = run_ok(sc, "esys", tmp_path / "pull" / "esys")
    emulated = run_ok(sc, "reference", tmp_path / "pull" / "emulated", *EMULATE)
    # symplectic Euler from v(-1/2) = 2V (relative) and rest is velocity Verlet's from v(0): the same extension
    step = first_step_above(strength, KN * 2 * V * dt, theta, 100)
    intact = df.set_index("step")["bonds_intact"]
    assert (intact[step - 1], intact[step]) == (1, 0)
    assert df["bonds_intact"].tolist() == emulated["bonds_intact"].tolist()
    assert df["bonds_broken_tension"].isna().all() and df["bonds_broken_shear"].isna().all()


def test_a_dimer_breaks_in_shear_at_its_cohesion(tmp_path):
    """The shear mode (no tensile strength): F_s/S_max > 1 with S_max = c A exactly per bond, in the step
    the closed form says, as the emulated law, which says it was the shear test (ESyS does not)."""
    first, second, omega2 = ESYS_MODES["shear"]
    omega = math.sqrt(omega2)
    dt = 0.02 / omega
    theta = discrete_theta(omega, dt)
    cohesion = 0.5 * KS * SHEAR_RATE / omega  # half the peak shear stress of the oscillation
    sc = dimer(tmp_path, "slide", first, second, dt, 60, bond_cohesion=cohesion)
    df = run_ok(sc, "esys", tmp_path / "slide" / "esys")
    emulated = run_ok(sc, "reference", tmp_path / "slide" / "emulated", *EMULATE)
    step = first_step_above(cohesion, KS * SHEAR_RATE * dt, theta, 60)  # tau = |F_s|/A = ks x slide
    intact = df.set_index("step")["bonds_intact"]
    assert (intact[step - 1], intact[step]) == (1, 0)
    assert df["bonds_intact"].tolist() == emulated["bonds_intact"].tolist()
    breaks = events.read(tmp_path / "slide" / "emulated")  # the reference's break events (demcross/events.py)
    assert breaks[["step", "mode"]].values.tolist() == [[step, "shear"]]
    assert df["bonds_broken_shear"].isna().all()


def test_tension_lowers_the_shear_strength_by_esys_coupled_criterion(tmp_path):
    """Shear and axial modes at once (independent in the linear range): ESyS breaks the bond when
    F_s/S_max > 1 - F_n/N_max, earlier than the parallel bond's tau > c alone (phi = 0), in the step the
    two closed-form oscillations say."""
    first, second, omega2 = ESYS_MODES["shear"]
    omega_s, omega_a = math.sqrt(omega2), math.sqrt(2 * KN * AREA / M)
    dt = 0.02 / max(omega_s, omega_a)
    pull = RESOLVED * V / 4  # each sphere away from the other: tension
    first, second = {**first, "vx": -pull}, {**second, "vx": pull}
    n = np.arange(0, 80)
    theta_s, theta_a = discrete_theta(omega_s, dt), discrete_theta(omega_a, dt)
    tau = KS * SHEAR_RATE * dt / math.sin(theta_s) * np.sin(n * theta_s)
    sigma = KN * 2 * pull * dt / math.sin(theta_a) * np.sin(n * theta_a)
    cohesion, strength = float(0.8 * tau.max()), float(2.0 * sigma.max())
    coupled = int(n[tau / cohesion > 1 - sigma / strength][0])
    alone = int(n[tau > cohesion][0])
    assert coupled < alone
    sc = dimer(tmp_path, "both", first, second, dt, 80, bond_cohesion=cohesion, bond_tensile_strength=strength,
               bond_friction_angle=0.0)
    df = run_ok(sc, "esys", tmp_path / "both" / "esys")
    intact = df.set_index("step")["bonds_intact"]
    assert (intact[coupled - 1], intact[coupled]) == (1, 0)
    law_run = tmp_path / "both" / "law"
    run_ok(sc, "reference", law_run)
    assert events.read(law_run)[["step", "mode"]].values.tolist() == [[alone, "shear"]]


def test_local_damping_is_the_laws(tmp_path):
    """LocalDamping and RotLocalDamping act after every other interaction with the half-step velocity: a
    damped axial dimer takes about the closed-form share per half cycle and equals the emulated law."""
    alpha = 0.3
    omega = math.sqrt(2 * KN * AREA / M)
    dt = 0.02 / omega
    steps = int(3.2 * math.pi / (omega * dt))
    sc = dimer(tmp_path, "damped", {"vx": -V}, {"vx": V}, dt, steps, snapshots=(steps,), local_damping=alpha)
    df = run_ok(sc, "esys", tmp_path / "damped" / "esys")
    run_ok(sc, "reference", tmp_path / "damped" / "emulated", *EMULATE)
    got, emulated = snapshots(tmp_path / "damped" / "esys"), snapshots(tmp_path / "damped" / "emulated")
    np.testing.assert_array_equal(got[steps]["v"], emulated[steps]["v"])
    e = df["kinetic_energy_J"].to_numpy()
    peaks = [k for k in range(1, len(e) - 1) if e[k] >= e[k - 1] and e[k] > e[k + 1]]
    np.testing.assert_allclose(e[peaks[1:]] / e[peaks[:-1]], (1 - alpha) / (1 + alpha), rtol=0.1)


# ------------------------------------------------------------------------------------------- friction


def test_an_oblique_impact_in_gross_sliding_spins_by_mu_and_the_normal_impulse(tmp_path):
    """RotFriction at the middle of two equal spheres' overlap, slipping at mu x the normal force."""
    mu, vn, vt = 0.2, 0.02, 0.06
    omega = math.sqrt(2 * KN * AREA / M)
    # 188 steps: the spin and the energy are 7e-5 and 1.2e-5 from the closed form, as at 3769 (dt = 0.001/omega:
    # 8e-5, 1e-5; ESyS, 2026-12-21 22:23 UTC, load 14), in a sixth of the time
    dt = 0.02 / omega
    steps = int(1.2 * math.pi / omega / dt)
    sc = write_scenario(tmp_path / "impact", [sphere(-R, vx=vn / 2, vy=-vt / 2), sphere(R, vx=-vn / 2, vy=vt / 2)], [],
                        law=law(friction=mu), time={"dt": dt, "steps": steps}, engines=NO_PLATENS)
    df = run_ok(sc, "esys", tmp_path / "impact" / "esys")
    impulse = M * vn
    spin = mu * impulse * R / INERTIA
    assert df["rotational_kinetic_energy_J"].iloc[-1] == pytest.approx(2 * 0.5 * INERTIA * spin**2, rel=1e-3)
    vt_after = vt - 2 * mu * impulse / M
    assert df["kinetic_energy_J"].iloc[-1] == pytest.approx(2 * 0.5 * M * ((vn / 2) ** 2 + (vt_after / 2) ** 2), rel=1e-3)


def test_a_sphere_sliding_on_another_under_a_growing_load_decelerates_at_the_friction_limit(tmp_path):
    """ESyS's walls are frictionless (below), so the reference's sphere sliding between frictional platens
    becomes a sphere sliding on another, the pair squeezed by the platens at U each. Started at U/3 towards
    each other, the two spheres meet the three equal springs (wall, contact, wall) on their exact linear
    ramp, F_n = k A (2U/3) t, no acceleration along z; the contact slips throughout, so the slip velocity
    at the contact (each sphere turned as well as pushed, 1/m + R^2/I each) falls as
    v0 - 7 mu F_n t / (2m) = v0 - (7/3) mu k A U t^2 / m."""
    mu, U, v0 = 0.1, 0.1, 0.3  # the slide (v0 t)^2/4R thins the contact by 3e-4 of its overlap by the end
    omega = math.sqrt(2 * KN * AREA / M)
    dt = 0.01 / omega
    steps = 300
    bottom, top = {**sphere(0.0, vz=U / 3), "z": -R}, {**sphere(0.0, vx=v0, vz=-U / 3), "z": R}
    sc = write_scenario(tmp_path / "slide", [bottom, top], [], law=law(wall_stiffness=KN, friction=mu),
                        loading={"motion": "velocity", "velocity": U}, time={"dt": dt, "steps": steps},
                        output={"every": 10, "snapshots": list(range(50, steps + 1, 50))})
    df = run_ok(sc, "esys", tmp_path / "slide" / "esys")
    t = df["time_s"].to_numpy()
    ramp = KN * AREA * 2 * U / 3 * t
    np.testing.assert_allclose(df["top_force_N"].abs(), ramp, rtol=0, atol=1e-3 * ramp[-1])
    # a snapshot's velocities are ESyS's half-step ones, v(n - 1/2): the friction of steps 0..n-1, whose
    # times sum to n (n - 1) dt / 2 (t^2/2 would put ESyS half a step late: 4e-3 of the change)
    def falls_to(n: int) -> float:
        return v0 - 7 / 3 * mu * KN * AREA * U * n * (n - 1) * dt**2 / M

    change = v0 - falls_to(steps)
    for step, s in snapshots(tmp_path / "slide" / "esys").items():
        v, w = s["v"], s["w"]
        slip = (v[1, 0] - v[0, 0]) - R * (w[1, 1] + w[0, 1])  # top minus bottom at the contact, along x
        assert slip == pytest.approx(falls_to(step), abs=1e-3 * change), step
    assert change > 0.3 * v0  # the friction did act, and the slip never stopped


def test_wall_friction_is_refused(tmp_path):
    """ESyS has no frictional wall for rotating spheres."""
    sc = write_scenario(tmp_path / "wall", [sphere(0.0, vx=1.0, vz=-0.05)], None, law=law(wall_friction=0.1),
                        time={"dt": 1e-8, "steps": 3})
    proc = demcross("run", sc, "--engine", "esys", "--out", tmp_path / "wall" / "esys", "--quiet")
    assert proc.returncode == 2 and "wall_friction" in proc.stderr and "frictional wall" in proc.stderr


# ------------------------------------------------------------------------------------------- a crush


def nudged_pbm_smoke(folder: Path) -> Path:
    """pbm-smoke with one sphere moved by one ulp along x: what round-off does to ESyS's own run."""
    import tomllib

    from demcross.scenario import load_scenario
    from demcross.specimen import build_specimen

    preset = Path(__file__).resolve().parent.parent / "demcross" / "presets" / "pbm-smoke.toml"
    sections = tomllib.loads(preset.read_text())
    sp = build_specimen(load_scenario("pbm-smoke"))
    x = sp.positions.copy()
    x[0, 0] = np.nextafter(x[0, 0], np.inf)
    particles = [{"x": a, "y": b, "z": c, "r": r} for (a, b, c), r in zip(x, sp.radii)]
    bonds = [{"i": int(i), "j": int(j)} for i, j in sp.bonds]
    return write_scenario(folder, particles, bonds, name="pbm-smoke-nudged",
                          **{k: v for k, v in sections.items() if k in ("law", "loading", "time", "output")})


def test_pbm_smoke_equals_the_reference_emulating_esys_to_round_off(tmp_path):
    """pbm-smoke (its first 250 steps, no break but the pre-stretched ones of bonds whose spheres do not
    touch): ESyS and the reference emulating it start one ulp apart (the order in which each sphere's forces
    are added), which this fast crush amplifies as it amplifies any round-off: they stay within 10 x the
    largest distance so far between ESyS and ESyS with one sphere moved by one ulp, at every row; the law
    is 1 % away."""
    short = ["--set", "time.steps=250", "--set", "output.snapshots=[0, 250]"]
    got = run_ok("pbm-smoke", "esys", tmp_path / "esys", *short)
    emulated = run_ok("pbm-smoke", "reference", tmp_path / "emulated", *EMULATE, *short)
    nudged = run_ok(nudged_pbm_smoke(tmp_path / "nudged"), "esys", tmp_path / "nudged" / "esys", *short)
    the_law = run_ok("pbm-smoke", "reference", tmp_path / "law", *short)
    for column in ("top_force_N", "bottom_force_N"):
        scale = np.abs(emulated[column]).max()
        # the largest difference so far, row by row
        apart = np.maximum.accumulate(np.abs(got[column] - emulated[column]).to_numpy(float)) / scale
        round_off = np.maximum.accumulate(np.abs(got[column] - nudged[column]).to_numpy(float)) / scale
        assert (apart <= 10 * round_off + 1e-14).all(), column
        assert largest(got, the_law, column) > 1e-2, column
    assert got["bonds_intact"].tolist() == emulated["bonds_intact"].tolist()


# ------------------------------------------------------------------------------------------- servo walls


def test_pbm_triaxial_smoke_holds_its_confinement_on_esys_as_its_emulation(tmp_path):
    """pbm-triaxial-smoke with 200 consolidation steps and 200 of axial loading (the preset's 1000 steps take
    minutes on ESyS): the servo holds 10 MPa within 1 % (measured 0.061 %; the whole preset 0.196 %), after
    a hydrostatic consolidation, and ESyS equals the reference emulating it within 1e-3 of each wall force's
    largest value (measured 2.3e-4: the local damping's sign rule amplifies round-off, as on pbm-smoke; with
    local_damping = 0 they stay within 1.7e-9), the same bonds."""
    import json

    short = ["--set", "loading.consolidation_steps=200", "--set", "time.steps=400", "--set", "output.snapshots=[0, 400]"]
    got = run_ok("pbm-triaxial-smoke", "esys", tmp_path / "esys", *short)
    emulated = run_ok("pbm-triaxial-smoke", "reference", tmp_path / "emulated", *EMULATE, *short)
    props = json.loads((tmp_path / "esys" / "run.json").read_text())["response"]
    assert props["confining_stress_deviation"] < 0.01
    assert props["consolidated_axial_stress_Pa"] == pytest.approx(1e7, rel=0.01)
    for column in ("top_force_N", "bottom_force_N", "side_force_x_N", "side_force_y_N"):
        assert largest(got, emulated, column) < 1e-3, column
    for column in ("platen_gap_m", "side_gap_x_m", "side_gap_y_m"):
        assert largest(got, emulated, column) < 1e-6, column
    assert got["bonds_intact"].tolist() == emulated["bonds_intact"].tolist()
    axial = got["step"] >= props["consolidation_steps"]
    assert float(got["top_force_N"][axial].iloc[-1]) > 1.03 * float(got["top_force_N"][axial].iloc[0])
