"""ESyS-Particle's part of the `confined` (side walls), `tension` (grips) and `triaxial` (servo walls) load cases.

ESyS-Particle cannot break a bond in compression and bins its stiffnesses by radius class, so it is held
to the reference emulating its law (`[engines.reference] emulate = "esys"`, symplectic Euler), which it
must match to round-off; the simple-cubic lattice's closed forms (tests/test_load_cases.py) are checked
on ESyS itself where its law allows them (one radius: no binning; no compression break: the lattice
under platens or confined never peaks, so its modulus is fitted over the whole loading: the response's
fit window "loading").
The grips' reaction comes from an ESyS SUM saver that writes 6 significant digits (SAVER_DIGITS).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest

from demcross.laws.shared import platen_travel, sphere_mass
from helpers import demcross, run_ok, write_scenario
from test_load_cases import NOWICKI_TRIAXIAL, K, R, check_lattice_tension, lattice_modulus, sc_scenario

pytestmark = pytest.mark.engine("esys")

ROUND_OFF = 1e-12
SAVER_DIGITS = 5e-6  # ESyS's SUM savers (grip forces, kinetic energy) write 6 significant digits
EMULATED = {"emulate": "esys", "integrator": "symplectic-euler"}
EMULATING = ["--set", 'engines.reference.emulate="esys"', "--set", 'engines.reference.integrator="symplectic-euler"']


def rel(a, b) -> float:
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))


def esys_and_emulated(tmp_path, path):
    esys = run_ok(path, "esys", tmp_path / "esys")
    emulated = run_ok(path, "reference", tmp_path / "emulated", *EMULATING)
    return esys, emulated


def response_of(run_dir):
    return (pd.read_parquet(run_dir / "response.parquet"),
            json.loads((run_dir / "run.json").read_text())["response"])


def snapshot_positions(run_dir, step):
    from demcross.snapshots import read_particles_vtu

    return read_particles_vtu(run_dir / "snapshots" / f"step_{step:06d}.vtu")[0]


# ----------------------------------------------------------------------------- triaxial: servo walls


def test_servo_walls_under_the_paper_law_match_the_emulated_reference_to_round_off(tmp_path):
    """The driver's moveWallBy walls, moved by shared.ServoWalls from getWallForce, hold and load as the
    reference's planes under ESyS's binned law: wall forces and gaps at every row to round-off (measured
    2026-12-21: forces 5.6e-14 of each column's largest value, gaps 3.5e-16, platen gap 0), the kinetic energy
    to the saver's 6 digits, the same bonds intact, the same held stress."""
    scenario, *sets = NOWICKI_TRIAXIAL
    esys = run_ok(scenario, "esys", tmp_path / "esys", *sets)
    emulated = run_ok(scenario, "reference", tmp_path / "emulated", *EMULATING, *sets)
    assert esys["step"].tolist() == emulated["step"].tolist()
    for col in ("top_force_N", "bottom_force_N", "side_force_x_N", "side_force_y_N", "side_force_N"):
        assert rel(esys[col], emulated[col]) < ROUND_OFF, col
    for col in ("platen_gap_m", "side_gap_x_m", "side_gap_y_m"):
        assert rel(esys[col], emulated[col]) < 1e-14, col
    assert rel(esys["kinetic_energy_J"], emulated["kinetic_energy_J"]) < SAVER_DIGITS
    assert esys["bonds_intact"].tolist() == emulated["bonds_intact"].tolist()
    assert float(emulated["side_force_x_N"].iloc[-1]) > 0
    props, expected = response_of(tmp_path / "esys")[1], response_of(tmp_path / "emulated")[1]
    assert props["confining_stress_held_Pa"] == pytest.approx(expected["confining_stress_held_Pa"], rel=1e-9)


# ----------------------------------------------------------------------------- confined: side walls


def test_confined_lattice_has_the_platens_modulus_and_silent_side_walls(tmp_path):
    n = 4
    path = sc_scenario(tmp_path, n=n, case="confined", steps=4400, every=20)
    esys, emulated = esys_and_emulated(tmp_path, path)
    for col in ("top_force_N", "bottom_force_N", "side_force_N", "platen_gap_m"):
        assert rel(esys[col], emulated[col]) < ROUND_OFF, col
    # no Poisson coupling in this lattice: the side walls, touching the outer spheres, feel nothing
    assert esys["side_force_N"].notna().all() and float(esys["side_force_N"].abs().max()) == 0.0
    table, props = response_of(tmp_path / "esys")
    assert (table["lateral_stress_Pa"] == 0).all()
    # ESyS's bonds never break in compression: no first break, so the constrained modulus is fitted over
    # the loading so far (an elastic test); the lattice stays linear, and its slope is the closed form
    assert (esys["bonds_intact"] == 28).all() and props["fit_window"]["basis"] == "loading"
    strain, stress = table["axial_strain"].to_numpy(), table["axial_stress_Pa"].to_numpy()
    fit = (strain > 0) & (stress > 0.1 * stress.max()) & (stress < 0.5 * stress.max())
    assert fit.sum() >= 10
    slope = np.polyfit(strain[fit], stress[fit], 1)[0]
    assert slope == pytest.approx(lattice_modulus(n, n + 1), rel=1e-4)
    assert props["constrained_modulus_Pa"] == pytest.approx(slope, rel=1e-9)


def test_platens_lattice_never_peaks_on_esys_and_has_the_closed_form_modulus(tmp_path):
    """Under platens the lattice's bonds are compressed only, and ESyS's bonds never break in compression
    (fidelity row break_compression: unsupported): no peak, so youngs_modulus_Pa is fitted over the loading
    so far (fit_window "loading"), where the paper's law peaks at the closed-form strain (n+1) d_c/(2nR).
    The lattice stays linear: its slope over the whole loading is the closed form n/(n+1) k pi R/2."""
    n, d_c = 4, 1e-4
    path = sc_scenario(tmp_path, n=n, case="platens", steps=4400, every=20)
    esys, emulated = esys_and_emulated(tmp_path, path)
    for col in ("top_force_N", "bottom_force_N", "platen_gap_m"):
        assert rel(esys[col], emulated[col]) < ROUND_OFF, col
    assert (esys["bonds_intact"] == 28).all() and (emulated["bonds_intact"] == 28).all()
    table, props = response_of(tmp_path / "esys")
    assert props["peak_reached"] is False and props["fit_window"]["basis"] == "loading"
    strain, stress = table["axial_strain"].to_numpy(), table["axial_stress_Pa"].to_numpy()
    fit = (strain > 0) & (stress > 0.1 * stress.max()) & (stress < 0.5 * stress.max())
    assert fit.sum() >= 10
    slope = np.polyfit(strain[fit], stress[fit], 1)[0]
    assert slope == pytest.approx(lattice_modulus(n, n + 1), rel=1e-4)
    assert props["youngs_modulus_Pa"] == pytest.approx(slope, rel=1e-9)
    # the paper's law on the reference: all vertical bonds break in compression at the closed-form strain
    run_ok(path, "reference", tmp_path / "paper")
    _, paper = response_of(tmp_path / "paper")
    assert paper["peak_reached"] and paper["strain_at_peak"] == pytest.approx((n + 1) * d_c / (2 * n * R), rel=0.01)
    assert paper["youngs_modulus_Pa"] == pytest.approx(slope, rel=1e-4)
    assert strain[-1] > paper["strain_at_peak"]  # ESyS is loaded past it with every bond intact


def test_the_mid_height_gauge_gives_the_emulating_references_radial_strain(tmp_path):
    """The FCC block under platens (tests/fcc_lattice.py, one radius: ESyS's law unbinned): the gauge's
    radial strain at every row, and Poisson's ratio, are those of the reference emulating ESyS."""
    from fcc_lattice import write_fcc_scenario

    esys, emulated = esys_and_emulated(tmp_path, write_fcc_scenario(tmp_path, steps=440, acceleration=2.5e-5))
    assert float(emulated["radial_strain"].iloc[-1]) > 0  # the block bulges
    for col in ("top_force_N", "radial_strain"):
        assert rel(esys[col], emulated[col]) < 1e-10, col
    _, props = response_of(tmp_path / "esys")
    _, held = response_of(tmp_path / "emulated")
    assert props["poissons_ratio"] == pytest.approx(held["poissons_ratio"], rel=1e-9)


def test_a_side_wall_pushes_with_the_wall_law(tmp_path):
    """One sphere between the four side walls, moving toward x_low: a linear spring impact, peak wall
    force v*sqrt(m*k_w*pi*r^2) (one radius: ESyS's wall stiffness is exact), a quarter of it as the mean."""
    v, density = 0.01, 1000.0
    particles = [{"x": 0.0, "y": 0.0, "z": 0.0, "r": R, "vx": -v, "vy": 0.0, "vz": 0.0}]
    path = write_scenario(tmp_path, particles, specimen={"bond_tolerance": 1e-6},
                          law={"wall_stiffness": K, "density": density, "break_compression": "none"},
                          loading={"case": "confined", "platen_gap": 0.01, "acceleration": 1e-6},
                          time={"dt": "auto", "safety": 0.01, "steps": 800}, output={"every": 1})
    esys, emulated = esys_and_emulated(tmp_path, path)
    m = float(sphere_mass(R, density))
    peak = v * math.sqrt(m * K * math.pi * R * R)
    assert float(esys["side_force_N"].max()) == pytest.approx(peak / 4, rel=1e-4)
    assert rel(esys["side_force_N"], emulated["side_force_N"]) < ROUND_OFF
    assert float(esys["top_force_N"].abs().max()) == 0.0
    ke = esys["kinetic_energy_J"].to_numpy(float)
    later = ke[len(ke) // 2:]
    assert ke.min() < 0.05 * ke[0] and later.max() == pytest.approx(ke[0], rel=1e-3)
    fidelity = json.loads((tmp_path / "esys" / "run.json").read_text())["fidelity"]
    (row,) = [r for r in fidelity if r["part"] == "side_walls"]
    assert row["level"] == "approximated" and "NRotElasticWallPrms" in row["how"]


def test_confined_smoke_matches_the_emulated_reference_to_round_off(tmp_path):
    esys = run_ok("confined-smoke", "esys", tmp_path / "esys")
    emulated = run_ok("confined-smoke", "reference", tmp_path / "emulated", *EMULATING)
    assert esys["bonds_intact"].iloc[-1] < esys["bonds_intact"].iloc[0]  # it really breaks bonds
    assert (esys["bonds_intact"] == emulated["bonds_intact"]).all()
    for col in ("top_force_N", "bottom_force_N", "side_force_N", "platen_gap_m"):
        assert rel(esys[col], emulated[col]) < ROUND_OFF, col
    assert float(esys["side_force_N"].max()) > 0
    assert rel(esys["kinetic_energy_J"], emulated["kinetic_energy_J"]) < SAVER_DIGITS
    _, props = response_of(tmp_path / "esys")
    _, want = response_of(tmp_path / "emulated")
    assert props["constrained_modulus_Pa"] == pytest.approx(want["constrained_modulus_Pa"], rel=ROUND_OFF)


# ----------------------------------------------------------------------------- tension: grips


def test_gripped_spheres_move_exactly_with_their_grips(tmp_path):
    """A column of three bonded spheres, the end ones gripped: ESyS's non-dynamic spheres moved by
    moveTaggedParticlesBy land on x0 +- s(t), and the free one follows the emulated reference."""
    steps, a = 300, 2e-4
    particles = [{"x": 0.0, "y": 0.0, "z": R + 2 * R * k, "r": R} for k in range(3)]
    path = write_scenario(tmp_path, particles, specimen={"bond_tolerance": 1e-6},
                          law={"bond_stiffness": K, "repulsion_stiffness": K, "wall_stiffness": K,
                               "break_tension": "none", "break_compression": "none"},
                          loading={"case": "tension", "motion": "accelerate", "acceleration": a},
                          time={"dt": "auto", "steps": steps}, output={"every": 1, "snapshots": [0, steps]})
    esys, emulated = esys_and_emulated(tmp_path, path)
    dt = float(esys["time_s"].iloc[1])
    s = float(platen_travel(steps * dt, "accelerate", a, None))
    x = snapshot_positions(tmp_path / "esys", steps)
    assert x[0, 2] == pytest.approx(R - s, abs=1e-17) and x[2, 2] == pytest.approx(5 * R + s, abs=1e-17)
    assert np.abs(x[[0, 2], :2]).max() == 0.0
    xm = snapshot_positions(tmp_path / "emulated", steps)
    assert np.max(np.abs(x - xm)) < 1e-15
    # the free sphere stays midway; each grip is pulled by the stretched bond: tension is negative
    assert rel(esys["platen_gap_m"], emulated["platen_gap_m"]) < ROUND_OFF
    for col in ("top_force_N", "bottom_force_N"):
        assert rel(esys[col], emulated[col]) < SAVER_DIGITS, col
    assert float(esys["top_force_N"].iloc[-1]) < 0 and float(esys["bottom_force_N"].iloc[-1]) < 0
    # only the free sphere's kinetic energy counts, and by symmetry it stays at rest; the grips' would be
    grips_ke = float(sphere_mass(R, 1000.0)) * (a * steps * dt) ** 2
    assert float(esys["kinetic_energy_J"].abs().max()) < 1e-9 * grips_ke
    assert float(emulated["kinetic_energy_J"].abs().max()) < 1e-9 * grips_ke
    fidelity = json.loads((tmp_path / "esys" / "run.json").read_text())["fidelity"]
    (row,) = [r for r in fidelity if r["part"] == "grips"]
    assert row["level"] == "exact"


def test_tension_lattice_breaks_whole_layers_at_the_closed_form_strain(tmp_path):
    """The reference's closed-form test (tests/test_load_cases.py) at 16x its acceleration, so that ESyS
    (about 10 ms per step for the grips' moves on this machine) runs it in seconds: the reference's own
    modulus is then 2.6e-4 from the closed form, its peak 1.5e-3."""
    n, d_t = 4, 1e-4
    path = sc_scenario(tmp_path, n=n, case="tension", steps=900, every=1, acceleration=8e-5)
    esys, emulated = esys_and_emulated(tmp_path, path)
    assert (esys["bonds_intact"] == emulated["bonds_intact"]).all()
    table, props = response_of(tmp_path / "esys")
    first = check_lattice_tension(esys, table, props, n, d_t, modulus_rel=1e-3)
    assert props["peak_stress_Pa"] == pytest.approx(K * math.pi * R * R * d_t / (2 * R) ** 2, rel=0.01)
    for col in ("top_force_N", "bottom_force_N"):
        assert rel(esys[col].iloc[:first], emulated[col].iloc[:first]) < SAVER_DIGITS, col
    assert rel(esys["platen_gap_m"], emulated["platen_gap_m"]) < ROUND_OFF


def test_tension_smoke_matches_the_emulated_reference_before_the_first_break(tmp_path):
    esys = run_ok("tension-smoke", "esys", tmp_path / "esys")
    emulated = run_ok("tension-smoke", "reference", tmp_path / "emulated", *EMULATING)
    intact = emulated["bonds_intact"].to_numpy()
    first = int(np.flatnonzero(intact < intact[0])[0])
    before = slice(0, first)
    for col in ("top_force_N", "bottom_force_N", "kinetic_energy_J"):
        assert rel(esys[col].iloc[before], emulated[col].iloc[before]) < SAVER_DIGITS, col
    assert rel(esys["platen_gap_m"], emulated["platen_gap_m"]) < ROUND_OFF
    _, props = response_of(tmp_path / "esys")
    _, want = response_of(tmp_path / "emulated")
    # the peak comes after the first breaks; measured: bond counts identical to step 296 of 400
    assert (esys["bonds_intact"].iloc[:first + 20] == emulated["bonds_intact"].iloc[:first + 20]).all()
    assert props["peak_reached"] and props["peak_step"] == want["peak_step"]
    for key in ("peak_stress_Pa", "youngs_modulus_Pa"):
        assert props[key] == pytest.approx(want[key], rel=SAVER_DIGITS), key


def test_too_many_radius_classes_for_the_grips_are_refused(tmp_path):
    path = sc_scenario(tmp_path, case="tension", engines={"esys": {"bins": 29}})
    proc = demcross("run", path, "--engine", "esys", "--out", tmp_path / "run", "--quiet")
    assert proc.returncode == 2, proc.stderr
    assert "engines.esys.bins = 29" in proc.stderr and "tension" in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "run").exists()

