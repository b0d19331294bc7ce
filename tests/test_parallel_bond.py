"""The parallel-bond law on the reference against closed forms (docs/laws.md).

A bonded dimer's four modes oscillate at velocity Verlet's discrete frequency of their closed-form omega
(x_n = X sin(n theta), cos theta = 1 - (omega dt)^2/2, so the full-step kinetic energy is E0 cos^2(n theta)),
to round-off; it breaks in tension and in shear at the step the strengths predict; a sphere sliding
between two platens decelerates at the friction limit; an oblique impact in gross sliding rebounds with
the spin mu and the normal impulse give. Each run is a few hundred steps of two spheres."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy.spatial.transform import Rotation

from demcross.laws import parallel_bond as pb
from helpers import run_ok, write_scenario

R = 1e-3
RHO = 2630.0
M = RHO * 4.0 / 3.0 * math.pi * R**3
INERTIA = 0.4 * M * R * R
AREA, SECOND, POLAR = math.pi * R**2, math.pi * R**4 / 4, math.pi * R**4 / 2
KN, KS = 2e13, 8e12


def law(**changes) -> dict:
    base = {"model": "parallel-bond", "density": RHO, "bond_normal_stiffness": KN, "bond_shear_stiffness": KS,
            "bond_tensile_strength": "none", "bond_cohesion": "none", "contact_normal_stiffness": KN,
            "contact_shear_stiffness": KS}
    return {**base, **changes}


def sphere(x, **motion) -> dict:
    row = {"x": x, "y": 0.0, "z": 0.0, "r": R, "vx": 0.0, "vy": 0.0, "vz": 0.0, "wx": 0.0, "wy": 0.0, "wz": 0.0}
    return {**row, **motion}


def run_dimer(tmp_path: Path, name: str, first: dict, second: dict, gap: float, dt: float, steps: int,
              **law_changes) -> tuple[pd.DataFrame, Path]:
    """Two spheres of radius R bonded at centre distance 2R + gap along x, no platens, every step a row."""
    c = R + gap / 2
    folder = tmp_path / name
    path = write_scenario(folder, [sphere(-c, **first), sphere(c, **second)], [{"i": 0, "j": 1}],
                          law=law(**law_changes), time={"dt": dt, "steps": steps},
                          engines={"reference": {"platens": False}})
    return run_ok(path, "reference", folder / "run"), folder / "run"


def discrete_theta(omega: float, dt: float) -> float:
    """Velocity Verlet's phase advance per step of an oscillator of angular frequency omega."""
    return math.acos(1.0 - 0.5 * (omega * dt) ** 2)


def measured_theta(df: pd.DataFrame) -> np.ndarray:
    """Per step n >= 1 over the first quarter period: arccos(2 E_n/E_0 - 1) / (2n), E the kinetic energy."""
    energy = (df["kinetic_energy_J"] + df["rotational_kinetic_energy_J"]).to_numpy(float)
    n = df["step"].to_numpy()[1:]
    return np.arccos(np.clip(2.0 * energy[1:] / energy[0] - 1.0, -1.0, 1.0)) / (2 * n)


V, SPIN = 1e-4, 0.1  # m/s and rad/s: amplitudes of 1e-11 m and 1e-8 rad, deep in the linear range
GAP = 1e-5
C = R + GAP / 2
MODES = {
    # name: (motion of sphere 0, of sphere 1, omega^2)
    "axial": ({"vx": -V}, {"vx": V}, 2 * KN * AREA / M),
    # u and a common spin with no angular momentum: the mode that couples sliding and rolling alone
    "shear": ({"vy": -V, "wz": -M * C * V / INERTIA}, {"vy": V, "wz": -M * C * V / INERTIA},
              KS * AREA * (2 / M + 2 * C * C / INERTIA)),
    "twist": ({"wx": -SPIN}, {"wx": SPIN}, 2 * KS * POLAR / INERTIA),
    "bending": ({"wz": -SPIN}, {"wz": SPIN}, 2 * KN * SECOND / INERTIA),
}


@pytest.mark.parametrize("mode", list(MODES))
def test_a_bonded_dimers_modes_oscillate_at_their_closed_form(tmp_path, mode):
    first, second, omega2 = MODES[mode]
    omega = math.sqrt(omega2)
    dt = 0.02 / omega
    df, _ = run_dimer(tmp_path, mode, first, second, GAP, dt, int(0.45 * math.pi / (omega * dt)))
    np.testing.assert_allclose(measured_theta(df), discrete_theta(omega, dt), rtol=1e-9)


def test_with_equal_stiffnesses_the_shear_mode_is_seven_over_two_of_the_axial(tmp_path):
    """kn = ks, touching spheres: omega^2 = 7 k A/m in shear (sliding with rolling), 2 k A/m axially."""
    k = KN
    c = R
    shear = ({"vy": -V, "wz": -M * c * V / INERTIA}, {"vy": V, "wz": -M * c * V / INERTIA})
    for name, (first, second), omega2 in (("shear", shear, 7 * k * AREA / M),
                                          ("axial", ({"vx": -V}, {"vx": V}), 2 * k * AREA / M)):
        omega = math.sqrt(omega2)
        dt = 0.02 / omega
        df, _ = run_dimer(tmp_path, name, first, second, 0.0, dt, int(0.45 * math.pi / (omega * dt)),
                          bond_shear_stiffness=k, contact_shear_stiffness=k)
        np.testing.assert_allclose(measured_theta(df), discrete_theta(omega, dt), rtol=1e-9)


def test_a_compressed_bonded_pair_also_carries_its_contact(tmp_path):
    """Touching spheres pushed together: bond and contact springs in parallel, omega^2 = 2 (kn A + k_cn A)/m."""
    omega = math.sqrt(2 * (KN * AREA + 0.5 * KN * AREA) / M)
    dt = 0.02 / omega
    # 1e3 x the other modes' amplitude: the contact's overlap r_i + r_j - d is a difference of lengths of
    # 2e-3 m, whose last bit (4e-19 m) would be 4e-8 of an overlap of 1e-11 m
    push = 1e3 * V
    df, _ = run_dimer(tmp_path, "pushed", {"vx": push}, {"vx": -push}, 0.0, dt, int(0.45 * math.pi / (omega * dt)),
                      contact_normal_stiffness=0.5 * KN)
    np.testing.assert_allclose(measured_theta(df), discrete_theta(omega, dt), rtol=1e-9)


def first_step_above(limit: float, amplitude_per_step: float, theta: float, n_max: int) -> int:
    """The first n >= 1 with amplitude_per_step / sin(theta) * sin(n theta) > limit (velocity Verlet's
    x_n = (v_rel dt / sin theta) sin(n theta) from rest at equilibrium)."""
    n = np.arange(1, n_max)
    return int(n[amplitude_per_step / math.sin(theta) * np.sin(n * theta) > limit][0])


def break_record(run: Path) -> pd.DataFrame:
    """The run's break events (demcross/events.py), the stresses the break test compared as sigma_Pa, tau_Pa."""
    from demcross import events

    return events.read(run).rename(columns={"normal_stress_Pa": "sigma_Pa", "shear_stress_Pa": "tau_Pa"})


def test_a_dimer_breaks_in_tension_at_its_tensile_strength(tmp_path):
    omega = math.sqrt(2 * KN * AREA / M)
    dt = 0.02 / omega
    theta = discrete_theta(omega, dt)
    strength = 0.5 * KN * 2 * V / omega  # half the peak normal stress of the oscillation
    df, run = run_dimer(tmp_path, "pull", {"vx": -V}, {"vx": V}, GAP, dt, 100, bond_tensile_strength=strength)
    step = first_step_above(strength, KN * 2 * V * dt, theta, 100)  # sigma = F_n/A = kn x extension
    assert df.loc[df["step"] == step - 1, "bonds_intact"].item() == 1
    row = df.loc[df["step"] == step]
    assert (row["bonds_intact"].item(), row["bonds_broken_tension"].item(), row["bonds_broken_shear"].item()) == (1 - 1, 1, 0)
    assert df["bonds_broken_compression"].isna().all()
    breaks = break_record(run)
    assert breaks[["step", "mode", "i", "j"]].values.tolist() == [[step, "tension", 0, 1]]
    assert strength < breaks["sigma_Pa"].item() <= strength + KN * 2 * V * dt
    # the bond carries nothing from the step it breaks: the spheres fly apart at constant speed
    after = df.loc[df["step"] >= step, "kinetic_energy_J"].to_numpy()
    np.testing.assert_allclose(after, after[0], rtol=1e-12)


def test_a_dimer_breaks_in_shear_at_its_cohesion(tmp_path):
    first, second, omega2 = MODES["shear"]
    omega = math.sqrt(omega2)
    dt = 0.02 / omega
    theta = discrete_theta(omega, dt)
    rate = 2 * V * (1 + M * C * C / INERTIA)  # d/dt of the shear displacement at the contact, 2u - 2c theta
    cohesion = 0.5 * KS * rate / omega
    df, run = run_dimer(tmp_path, "slide", first, second, GAP, dt, 100, bond_cohesion=cohesion)
    step = first_step_above(cohesion, KS * rate * dt, theta, 100)  # tau = |F_s|/A = ks x shear displacement
    breaks = break_record(run)
    assert breaks[["step", "mode"]].values.tolist() == [[step, "shear"]]
    assert cohesion < breaks["tau_Pa"].item() <= cohesion + KS * rate * dt
    row = df.loc[df["step"] == step]
    assert (row["bonds_broken_tension"].item(), row["bonds_broken_shear"].item()) == (0, 1)


def test_compression_raises_the_shear_strength_by_the_friction_angle(tmp_path):
    """Shear and axial modes at once (independent in the linear range): the bond breaks in shear when
    tau > c - sigma_n tan(phi), sigma_n = F_n/A < 0 under compression; with phi = 0 it breaks earlier."""
    first, second, omega2 = MODES["shear"]
    omega_s, omega_a = math.sqrt(omega2), math.sqrt(2 * KN * AREA / M)
    dt = 0.02 / max(omega_s, omega_a)
    rate = 2 * V * (1 + M * C * C / INERTIA)
    push = 0.5 * V  # each sphere toward the other: compression
    first = {**first, "vx": push}
    second = {**second, "vx": -push}
    n = np.arange(0, 200)
    tau = KS * rate * dt / math.sin(discrete_theta(omega_s, dt)) * np.sin(n * discrete_theta(omega_s, dt))
    sigma_n = -KN * 2 * push * dt / math.sin(discrete_theta(omega_a, dt)) * np.sin(n * discrete_theta(omega_a, dt))
    cohesion, angle = float(0.6 * tau.max()), 30.0
    expected = {a: int(n[tau > cohesion - sigma_n * math.tan(math.radians(a))][0]) for a in (0.0, angle)}
    assert expected[angle] > expected[0.0]
    for a in (0.0, angle):
        _, run = run_dimer(tmp_path, f"phi{a:g}", first, second, GAP, dt, 200, bond_cohesion=cohesion,
                           bond_friction_angle=a)
        assert break_record(run)[["step", "mode"]].values.tolist() == [[expected[a], "shear"]]


def test_the_bending_moment_counts_in_the_tensile_stress(tmp_path):
    """sigma = F_n/A + |M_b| R/I: the bending mode alone (F_n = 0) breaks the bond in tension."""
    first, second, omega2 = MODES["bending"]
    omega = math.sqrt(omega2)
    dt = 0.02 / omega
    theta = discrete_theta(omega, dt)
    per_step = KN * 2 * SPIN * dt * R  # |M_b| R/I = kn I dtheta_b R / I = kn R x relative rotation
    strength = 0.5 * per_step / (omega * dt)
    _, run = run_dimer(tmp_path, "bend", first, second, GAP, dt, 100, bond_tensile_strength=strength)
    assert break_record(run)[["step", "mode"]].values.tolist() == [[first_step_above(strength, per_step, theta, 100),
                                                                    "tension"]]


def test_local_damping_takes_the_closed_form_share_of_each_half_cycle(tmp_path):
    """Cundall's local damping on a linear oscillator: F~ = F (1 - alpha) while it speeds up and (1 + alpha)
    while it slows down, so the energy at equilibrium falls by (1 - alpha)/(1 + alpha) each half cycle."""
    alpha = 0.3
    omega = math.sqrt(2 * KN * AREA / M)
    dt = 0.002 / omega
    steps = int(3.2 * math.pi / (omega * dt))
    df, _ = run_dimer(tmp_path, "damped", {"vx": -V}, {"vx": V}, GAP, dt, steps, local_damping=alpha)
    energy = df["kinetic_energy_J"].to_numpy()
    peaks = [k for k in range(1, len(energy) - 1) if energy[k] >= energy[k - 1] and energy[k] > energy[k + 1]]
    ratios = energy[peaks[1:]] / energy[peaks[:-1]]
    assert len(ratios) >= 2
    np.testing.assert_allclose(ratios, (1 - alpha) / (1 + alpha), rtol=2e-2)


# ----------------------------------------------------------------------------- friction


def test_a_sphere_sliding_between_platens_decelerates_at_the_friction_limit(tmp_path):
    """One sphere squeezed by both platens (each at speed U, normal force k_w pi r^2 U t) and sliding along
    x: both contacts slip, their moments cancel, m dv/dt = -2 mu k_w pi r^2 U t, v = v0 - mu k_w pi r^2 U t^2/m."""
    k_w, mu, U, v0 = 2e13, 0.4, 1e-3, 0.5
    folder = tmp_path / "slide"
    omega = math.sqrt(2 * k_w * AREA / M)
    dt = 0.01 / omega
    steps = 400
    path = write_scenario(folder, [sphere(0.0, vx=v0)], None, law=law(wall_stiffness=k_w, wall_friction=mu),
                          loading={"motion": "velocity", "velocity": U}, time={"dt": dt, "steps": steps})
    df = run_ok(path, "reference", folder / "run")
    t = df["time_s"].to_numpy()
    v = np.sqrt(2 * df["kinetic_energy_J"].to_numpy() / M)
    expected = v0 - mu * k_w * AREA * U * t**2 / M
    # after the shear springs have slipped (mu F_n / k_ws of slide, a few steps) the friction limit holds
    late = t > 20 * dt
    np.testing.assert_allclose(v[late], expected[late], rtol=0, atol=1e-3 * (v0 - expected[-1]))
    assert df["rotational_kinetic_energy_J"].max() < 1e-12 * df["kinetic_energy_J"].iloc[0]
    assert v[-1] < v0 - 0.5 * (v0 - expected[-1])  # the friction did act


def test_an_oblique_impact_in_gross_sliding_spins_by_mu_and_the_normal_impulse(tmp_path):
    """Two equal spheres, elastic linear contact, in gross sliding all through the contact: the normal
    impulse reverses the relative normal velocity, J_n = m v_n (reduced mass m/2 x 2 v_n); the tangential
    impulse is mu J_n, so each sphere leaves spinning at mu J_n r / I, the same sense for both."""
    # gross sliding: the final slip vt - 2 mu vn - 5 mu vn stays > 0; they touch at t = 0, so the line of
    # centres turns only by the slide during the contact (vt pi/omega / 2r, 3e-5 rad: 1e-4 of the result)
    mu, vn, vt = 0.2, 0.02, 0.06
    folder = tmp_path / "impact"
    omega = math.sqrt(2 * KN * AREA / M)  # the contact's normal frequency, reduced mass m/2
    dt = 0.001 / omega  # the contact starts and ends between steps: its impulse is exact to O(omega dt)
    steps = int(1.2 * math.pi / omega / dt)
    first = sphere(-R, vx=vn / 2, vy=-vt / 2)
    second = sphere(R, vx=-vn / 2, vy=vt / 2)
    path = write_scenario(folder, [first, second], [], law=law(friction=mu), time={"dt": dt, "steps": steps},
                          engines={"reference": {"platens": False}})
    df = run_ok(path, "reference", folder / "run")
    impulse = M * vn
    spin = mu * impulse * R / INERTIA
    assert df["rotational_kinetic_energy_J"].iloc[-1] == pytest.approx(2 * 0.5 * INERTIA * spin**2, rel=1e-3)
    vt_after = vt - 2 * mu * impulse / M  # relative tangential velocity after the impulse
    assert df["kinetic_energy_J"].iloc[-1] == pytest.approx(2 * 0.5 * M * ((vn / 2) ** 2 + (vt_after / 2) ** 2),
                                                            rel=1e-3)


def test_an_oblique_impact_on_a_frictional_platen_spins_by_mu_and_the_normal_impulse(tmp_path):
    """A sphere hitting the bottom platen in gross sliding: omega = mu m v_n (1 + e) r / I with e = 1."""
    mu, vn, vt = 0.1, 0.05, 1.0
    folder = tmp_path / "platen"
    k_w = 2e13
    omega = math.sqrt(k_w * AREA / M)
    dt = 0.005 / omega
    gap = 1e-8
    steps = int((gap / vn + math.pi / omega) / dt * 1.2)
    path = write_scenario(folder, [sphere(0.0, vx=vt, vz=-vn)], None, law=law(wall_stiffness=k_w, wall_friction=mu),
                          loading={"motion": "velocity", "velocity": 0.0, "platen_gap": gap},
                          time={"dt": dt, "steps": steps})
    df = run_ok(path, "reference", folder / "run")
    spin = mu * 2 * M * vn * R / INERTIA
    assert df["rotational_kinetic_energy_J"].iloc[-1] == pytest.approx(0.5 * INERTIA * spin**2, rel=1e-3)
    assert df["kinetic_energy_J"].iloc[-1] == pytest.approx(0.5 * M * (vn**2 + (vt - 2 * mu * vn) ** 2), rel=1e-3)


# ----------------------------------------------------------------------------- the formulas


def test_the_contact_plane_rotation_is_the_smallest_rotation_and_keeps_lengths():
    rng = np.random.default_rng(3)
    old = rng.normal(size=(50, 3))
    old /= np.linalg.norm(old, axis=1)[:, None]
    new = old + 0.3 * rng.normal(size=(50, 3))
    new /= np.linalg.norm(new, axis=1)[:, None]
    vectors = np.cross(old, rng.normal(size=(50, 3)))  # in the old plane
    turned = pb.rotate_onto_plane(vectors, old, new)
    axis = np.cross(old, new)
    angle = np.arctan2(np.linalg.norm(axis, axis=1), np.einsum("pk,pk->p", old, new))
    expected = Rotation.from_rotvec(axis / np.linalg.norm(axis, axis=1)[:, None] * angle[:, None]).apply(vectors)
    np.testing.assert_allclose(turned, expected, atol=1e-14)
    np.testing.assert_allclose(np.einsum("pk,pk->p", turned, new), 0.0, atol=1e-14)
    np.testing.assert_allclose(pb.rotate_onto_plane(vectors, old, old), vectors, atol=1e-15)
    spun = pb.twirl(turned, new, np.full(50, 0.7))
    np.testing.assert_allclose(spun, Rotation.from_rotvec(new * 0.7).apply(turned), atol=1e-14)


def test_contact_shear_slips_at_the_friction_limit_and_sticks_below_it():
    shear = np.zeros((3, 3))
    du = np.array([[1e-6, 0, 0], [1e-6, 0, 0], [0, -4e-6, 0]])
    force, slipping = pb.contact_shear(shear, du, np.full(3, 1e6), np.array([10.0, 0.5, 1.0]), 0.5)
    np.testing.assert_allclose(force, [[-1.0, 0, 0], [-0.25, 0, 0], [0, 0.5, 0]])
    assert slipping.tolist() == [False, True, True]


# ----------------------------------------------------------------------------- every load case


def lattice_scenario(folder: Path, n: int, case: str, steps: int, every: int, **law_changes):
    """The simple-cubic lattice of tests/test_load_cases.py (radius R there, 2 x 2 columns, touching) under
    the parallel bond with the normal stiffness of its nowicki tests: kn = K; contacts 1 % of it."""
    from test_load_cases import K, lattice

    pb_law = law(density=1000.0, bond_normal_stiffness=K, bond_shear_stiffness=0.4 * K,
                 contact_normal_stiffness=0.01 * K, contact_shear_stiffness=0.004 * K, wall_stiffness=K,
                 friction=0.5, **law_changes)
    return write_scenario(folder, lattice(n), specimen={"bond_tolerance": 1e-6}, law=pb_law,
                          loading={"case": case, "motion": "accelerate", "acceleration": 5e-6},
                          # the nowicki tests' dt (2.86 ms), 0.076 of this law's limit here (37.9 ms)
                          time={"dt": 0.00286, "steps": steps}, output={"every": every})


def test_a_lattice_in_tension_breaks_whole_layers_at_the_tensile_strength(tmp_path):
    """Grips pull the lattice: its vertical bonds stretch alone (no shear, no moment by symmetry), so the
    parallel bond is the paper's bond with k = kn and a break distance sigma_c / kn: the nowicki test's
    closed forms hold (check_lattice_tension), and the breaks are tension breaks."""
    from test_load_cases import K, R as LATTICE_R, check_lattice_tension

    n, d_t = 4, 1e-4
    path = lattice_scenario(tmp_path, n, "tension", 3600, 1, bond_tensile_strength=K * d_t, bond_cohesion="none")
    df = run_ok(path, "reference", tmp_path / "run")
    import json
    props = json.loads((tmp_path / "run" / "run.json").read_text())["response"]
    table = pd.read_parquet(tmp_path / "run" / "response.parquet")
    check_lattice_tension(df, table, props, n, d_t)
    assert props["peak_stress_Pa"] == pytest.approx(K * math.pi * LATTICE_R**2 * d_t / (2 * LATTICE_R) ** 2, rel=0.01)
    assert (df["bonds_broken_shear"] == 0).all() and df["bonds_broken_compression"].isna().all()
    assert (df["rotational_kinetic_energy_J"] < 1e-20).all()


@pytest.mark.parametrize("case", ["platens", "confined"])
def test_a_lattice_between_platens_has_the_series_modulus_of_bonds_contacts_and_walls(tmp_path, case):
    """Platens (and under confined the side walls, which this lattice never pushes) squeeze the lattice:
    per column n - 1 layers of bond + contact (kn + k_cn) A in series with two wall springs k_w A."""
    from test_load_cases import K, R as LATTICE_R

    n = 4
    path = lattice_scenario(tmp_path, n, case, 4400, 20, bond_tensile_strength="none", bond_cohesion="none")
    df = run_ok(path, "reference", tmp_path / "run")
    area = math.pi * LATTICE_R**2
    column = 1 / ((n - 1) / (1.01 * K * area) + 2 / (K * area))  # N/m
    expected = column * (2 * n * LATTICE_R) / (2 * LATTICE_R) ** 2
    # nothing breaks in compression under this law, so the response has no peak to fit below: the slope
    # of the mean platen stress against the strain over the run (two columns by two: cross-section 16 R^2)
    h0 = 2 * n * LATTICE_R
    strain = (h0 - df["platen_gap_m"].to_numpy()) / h0
    stress = 0.5 * (df["top_force_N"] + df["bottom_force_N"]).to_numpy() / (4 * LATTICE_R) ** 2
    assert np.polyfit(strain[1:], stress[1:], 1)[0] == pytest.approx(expected, rel=1e-3)
    if case == "confined":
        assert float(df["side_force_N"].abs().max()) == 0.0


# ----------------------------------------------------------------------------- the presets

PBM_PRESETS = ["pbm-smoke", "pbm-ucs", "pbm-brazilian", "pbm-tension", "pbm-confined"]


@pytest.mark.parametrize("preset", PBM_PRESETS)
def test_the_pbm_presets_keep_potyondy_and_cundalls_ratios(preset):
    """kn/ks = 2.5 for bonds and contacts, contact modulus = bond modulus, cohesion = tensile strength,
    friction 0.5, lambda 1, local damping 0.7 (Potyondy & Cundall 2004, Lac du Bonnet granite); every preset
    but pbm-smoke on the paper's packing."""
    from demcross.scenario import load_scenario

    sc = load_scenario(preset)
    law = sc.law
    assert law.model == "parallel-bond"
    assert law.bond_normal_stiffness / law.bond_shear_stiffness == pytest.approx(2.5, rel=1e-12)
    assert law.contact_normal_stiffness / law.contact_shear_stiffness == pytest.approx(2.5, rel=1e-12)
    assert law.contact_normal_stiffness == law.bond_normal_stiffness == law.wall_stiffness
    assert law.bond_cohesion == law.bond_tensile_strength == 1.75e8
    assert (law.friction, law.bond_radius_ratio, law.local_damping, law.density) == (0.5, 1.0, 0.7, 2630.0)
    if preset != "pbm-smoke":
        assert sc.specimen.box == (0.05, 0.05, 0.05) and sc.specimen.radius == (0.001, 0.005)


def test_pbm_smoke_runs_and_breaks_bonds_in_tension_and_shear(tmp_path):
    df = run_ok("pbm-smoke", "reference", tmp_path / "run")
    last = df.iloc[-1]
    assert last["bonds_intact"] < df["bonds_intact"].iloc[0]
    assert last["bonds_broken_tension"] + last["bonds_broken_shear"] == df["bonds_intact"].iloc[0] - last["bonds_intact"]
    assert df["rotational_kinetic_energy_J"].iloc[-1] > 0
    from demcross.snapshots import read_particles_vtu

    _, data = read_particles_vtu(tmp_path / "run" / "snapshots" / "step_000500.vtu")
    assert data["angular_velocity"].shape == (127, 3) and np.abs(data["angular_velocity"]).max() > 0


@pytest.mark.parametrize("factor,stable", [(0.95, True), (1.05, False)])
def test_the_reference_fails_just_above_the_six_dof_limit(tmp_path, factor, stable):
    """pbm-smoke made linear (no breaks, no friction, no damping, platens held; contacts 1e-4 as stiff as
    the bonds, since K counts on every bonded pair the contact it can close, a bound where the pair's gap
    never closes) with random velocities: bounded at 0.95 of the 6N-DOF limit of demcross/stability.py,
    exponential growth at 1.05."""
    from demcross.runner import resolve_dt
    from demcross.scenario import load_scenario
    from demcross.specimen import build_specimen

    sets = ['law.bond_tensile_strength="none"', 'law.bond_cohesion="none"', "law.friction=0.0", "law.local_damping=0.0",
            "law.contact_normal_stiffness=2.07e9", "law.contact_shear_stiffness=8.28e8", "law.wall_stiffness=2.07e9",
            "loading.velocity=0.0", "time.steps=300", "output.every=1", "output.snapshots=[]",
            "engines.reference.initial_velocity_std=0.01"]
    sc = load_scenario("pbm-smoke", sets)
    limit = resolve_dt(sc, build_specimen(sc), allow_unstable=True, solve=True)[1].dt_limit
    args = [a for s in sets + [f"time.dt={factor * limit!r}"] for a in ("--set", s)]
    from helpers import demcross

    proc = demcross("run", "pbm-smoke", "--out", tmp_path / "run", "--quiet", "--allow-unstable", *args)
    series = pd.read_csv(tmp_path / "run" / "raw" / "series.csv")
    energy = (series["kinetic_energy_J"] + series["rotational_kinetic_energy_J"] + series["potential_energy_J"]).to_numpy()
    if stable:
        assert proc.returncode == 0, proc.stderr
        assert energy.max() < 1.5 * energy[0]
    else:
        assert proc.returncode != 0 or energy[-1] > 1e3 * energy[0]
