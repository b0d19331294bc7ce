"""Load cases (platens, confined, tension) and the macro response.

The response's measurements are tested on synthetic curves with known answers; the reference engine's
side walls and grips against closed forms on a simple-cubic bonded lattice (touching equal spheres,
face-neighbour bonds, k_w = k): under platens and under confinement E = n/(n+1) * k*pi*R/2 (the two
platen contacts in series with the n-1 bonds of a column), under tension with the end layers gripped
E = n/(n-1) * k*pi*R/2 and all vertical bonds break together at strain (n-1) d_t / (2 n R).
"""

from __future__ import annotations

import json
import math
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

from demcross import response
from demcross.loadcases import measures
from demcross.errors import InputError
from demcross.laws.shared import sphere_mass
from demcross.shapes import ShapeGeometry
from helpers import demcross, run_ok, write_scenario

# ----------------------------------------------------------------------------- synthetic curves

H0, AREA = 0.01, 1e-4
BOX = ShapeGeometry("box", (0.0, 0.0, 0.0), (0.01, 0.01, 0.01), H0, AREA)


def scenario(case="platens"):
    return SimpleNamespace(loading=SimpleNamespace(case=case))


def platen_dataset(strain, stress, intact, side=None, geometry=BOX, radial=None):
    """A dataset whose platens give exactly these strains and stresses (compression positive)."""
    n = len(strain)
    force = np.asarray(stress) * geometry.cross_section_m2
    df = pd.DataFrame({"step": np.arange(n) * 10, "time_s": np.arange(n) * 0.01, "top_force_N": force,
                       "bottom_force_N": force, "platen_gap_m": geometry.height_m * (1 - np.asarray(strain)),
                       "bonds_intact": pd.array(intact, dtype="Int64")})
    if side is not None:
        df["side_force_N"] = pd.array(side, dtype="Float64")
    if radial is not None:
        df["radial_strain"] = pd.array(radial, dtype="Float64")
    return df


def failing_curve(modulus=2.0e6, peak_strain=0.01, rebound=1.5, rows=60):
    """Linear to the peak, a sudden drop with every bond lost, then a rebound spike above the peak."""
    strain = np.linspace(0.0, 3 * peak_strain, rows)
    stress = modulus * strain
    intact = np.full(rows, 100)
    k = int(np.searchsorted(strain, peak_strain, side="right")) - 1
    stress[k + 1:] = 0.05 * modulus * peak_strain
    intact[k + 1:] = 0
    stress[k + 10] = rebound * modulus * strain[k]  # the rebound's force exceeds the failure stress
    return strain, stress, intact, k


def test_modulus_and_peak_of_a_failing_curve_ignore_the_rebound():
    strain, stress, intact, k = failing_curve()
    df = platen_dataset(strain, stress, intact)
    table = response.response_table(df, scenario(), BOX)
    np.testing.assert_allclose(table["axial_strain"], strain, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(table["axial_stress_Pa"], stress, rtol=1e-12)
    props = response.properties(table, df, scenario(), BOX)
    assert props["peak_reached"] is True
    assert props["peak_stress_Pa"] == pytest.approx(stress[k], rel=1e-12)
    assert props["peak_stress_Pa"] < stress.max()  # the rebound is higher, and is not the peak
    assert props["strain_at_peak"] == pytest.approx(strain[k], rel=1e-12)
    assert props["peak_step"] == 10 * k
    assert props["youngs_modulus_Pa"] == pytest.approx(2.0e6, rel=1e-9)
    assert props["constrained_modulus_Pa"] is None and props["tensile_strength_Pa"] is None  # not this case's


def test_modulus_is_fitted_between_10_and_50_percent_of_the_peak_only():
    # a soft toe below 10 % and a softening above 55 % of the peak must not change the fitted slope
    strain = np.linspace(0.0, 0.02, 201)
    slope = 5000.0 / 0.006
    row = np.arange(201)  # strain = row x 1e-4
    stress = np.select(
        [row < 20, row < 80, row <= 150],
        [500.0 * strain / 0.002, 500.0 + slope * (strain - 0.002), 5500.0 + 4500.0 * (strain - 0.008) / 0.007],
        1000.0)
    intact = np.where(row > 150, 10, 20)
    df = platen_dataset(strain, stress, intact)
    props = response.properties(response.response_table(df, scenario(), BOX), df, scenario(), BOX)
    assert props["peak_stress_Pa"] == pytest.approx(1.0e4, rel=1e-9)
    assert props["strain_at_peak"] == pytest.approx(0.015, rel=1e-9)
    assert props["youngs_modulus_Pa"] == pytest.approx(slope, rel=1e-9)
    assert props["fit_rows"] == 49  # strains 0.0026 .. 0.0074: stresses 1000 .. 5000 Pa


def test_a_run_that_ends_before_the_peak_has_moduli_over_the_loading_so_far():
    # an elastic test (no bond breaks, no peak): no peak properties, but E and Poisson's ratio fitted over
    # 10-50 % of the largest stress so far, and run.json says that window was used
    strain = np.linspace(0, 0.01, 30)
    df = platen_dataset(strain, 1e6 * strain, np.full(30, 50), radial=0.25 * strain)
    props = response.properties(response.response_table(df, scenario(), BOX), df, scenario(), BOX)
    assert props["peak_reached"] is False
    assert all(props[k] is None for k in ("peak_stress_Pa", "strain_at_peak", "peak_step"))
    assert props["youngs_modulus_Pa"] == pytest.approx(1e6, rel=1e-9)
    assert props["poissons_ratio"] == pytest.approx(0.25, rel=1e-9)
    window = props["fit_window"]
    assert window["basis"] == "loading" and window["stress_Pa"] == pytest.approx(1e4, rel=1e-12)
    assert window["rows"] == props["fit_rows"] == 12  # rows 3..14: 1034 .. 4828 Pa of 10000
    assert window["strain_from"] == pytest.approx(strain[3]) and window["strain_to"] == pytest.approx(strain[14])


def test_a_run_that_never_loads_has_no_moduli():
    strain = np.zeros(10)
    df = platen_dataset(strain, np.zeros(10), np.full(10, 50))
    props = response.properties(response.response_table(df, scenario(), BOX), df, scenario(), BOX)
    assert props["youngs_modulus_Pa"] is None and props["poissons_ratio"] is None and props["fit_window"] is None


def test_poissons_ratio_is_fitted_over_the_rows_of_youngs_modulus():
    # lateral expansion nu * strain inside 10-50 % of the peak, anything outside it: nu comes back exactly
    strain, stress, intact, k = failing_curve()
    radial = np.where(stress < 0.5 * stress[k], 0.2 * strain, 3.0 * strain)
    df = platen_dataset(strain, stress, intact, radial=radial)
    table = response.response_table(df, scenario(), BOX)
    np.testing.assert_allclose(table["lateral_strain"], -radial, rtol=1e-12)  # compression positive
    props = response.properties(table, df, scenario(), BOX)
    assert props["fit_window"]["basis"] == "peak"
    assert props["poissons_ratio"] == pytest.approx(0.2, rel=1e-9)
    # under tension the lateral strain is the radial one (extension positive): contraction gives nu > 0
    tension = response.response_table(df.assign(radial_strain=pd.array(-radial, dtype="Float64")),
                                      scenario("tension"), BOX)
    np.testing.assert_allclose(tension["lateral_strain"], -radial, rtol=1e-12)
    # an engine that does not report the gauge: no lateral strain, Poisson's ratio null
    df["radial_strain"] = pd.array([pd.NA] * len(df), dtype="Float64")
    table = response.response_table(df, scenario(), BOX)
    assert "lateral_strain" not in table and response.properties(table, df, scenario(), BOX)["poissons_ratio"] is None


def test_an_oscillation_without_breaking_does_not_end_the_loading_branch():
    strain = np.linspace(0, 0.01, 100)
    stress = 1e6 * strain * (1 + 0.5 * np.sin(40 * strain / 0.01))  # drops of more than 20 %, no breaks
    df = platen_dataset(strain, stress, np.full(100, 50))
    assert measures.loading_branch_end(stress, np.full(100, 50.0)) is None
    assert response.properties(response.response_table(df, scenario(), BOX), df, scenario(), BOX)[
        "peak_reached"] is False
    # without bond counts (an engine that cannot count them) the drop alone ends the branch
    assert measures.loading_branch_end(stress, None) is not None


def test_bonds_broken_before_the_running_maximum_do_not_make_a_wobble_a_peak():
    # ESyS's pbm-ucs (emulate = "esys"): gapped bonds break in the first steps, then the stress wobbles 10 %
    # below its first maximum (4.24 -> 3.80 MPa) with no further break, and goes on to its real failure
    strain, stress, intact, k = failing_curve()
    intact = intact.copy()
    intact[1:] -= 2  # two bonds gone by the second row, none more until the failure
    stress[1], stress[2], stress[3] = 2.0 * stress[3], 2.1 * stress[3], 1.85 * stress[3]
    assert stress[3] < 0.9 * stress[2] and stress[2] < stress[k]
    assert measures.loading_branch_end(stress, intact) == k
    df = platen_dataset(strain, stress, intact)
    props = response.properties(response.response_table(df, scenario(), BOX), df, scenario(), BOX)
    assert props["peak_stress_Pa"] == pytest.approx(stress[k], rel=1e-12)
    # the same wobble with a bond broken since its maximum is a fall at breaking: the branch ends there
    intact[3] -= 1
    assert measures.loading_branch_end(stress, intact) == 2


def test_bonds_broken_in_the_maximum_s_own_row_are_its_failure():
    # ESyS's rows hold a step's forces with the bond count after it: a lattice's layers all break in the row of
    # the maximum, and the fall that follows breaks nothing more
    stress = np.array([0.0, 1.0, 2.0, 3.0, 0.1, 0.0])
    intact = np.array([12.0, 12.0, 12.0, 0.0, 0.0, 0.0])
    assert measures.loading_branch_end(stress, intact) == 3
    assert measures.loading_branch_end(stress, np.full(6, 12.0)) is None


def test_disc_gives_the_brazilian_tensile_strength():
    d, t = 0.05, 0.02
    disc = ShapeGeometry("disc", (0.0, 0.0, 0.0), (t, d, d), d, d * t, diameter_m=d, thickness_m=t)
    strain, stress, intact, k = failing_curve()
    df = platen_dataset(strain, stress, intact, geometry=disc)
    props = response.properties(response.response_table(df, scenario(), disc), df, scenario(), disc)
    f_peak = stress[k] * d * t  # the mean platen force at the peak
    assert props["tensile_strength_Pa"] == pytest.approx(2 * f_peak / (math.pi * d * t), rel=1e-12)
    assert props["youngs_modulus_Pa"] is None


def test_confined_gives_the_constrained_modulus_and_lateral_stress():
    strain, stress, intact, k = failing_curve(modulus=3.0e6)
    side = 0.25 * stress * AREA
    df = platen_dataset(strain, stress, intact, side=side)
    table = response.response_table(df, scenario("confined"), BOX)
    # the mean side force over the mean side area H0 * (Lx + Ly) / 2
    np.testing.assert_allclose(table["lateral_stress_Pa"], side / (H0 * 0.01), rtol=1e-12)
    props = response.properties(table, df, scenario("confined"), BOX)
    assert props["constrained_modulus_Pa"] == pytest.approx(3.0e6, rel=1e-9)
    assert props["youngs_modulus_Pa"] is None


def test_confined_without_a_peak_fits_below_the_first_break():
    # oedometric compression stiffens and never peaks: the window is 10-50 % of the stress before the
    # first break, and the stiffening after it does not count
    strain = np.arange(100) * 1e-3
    stress = np.where(strain <= 0.05, 2.0e6 * strain, 1.0e5 + 5.0e6 * (strain - 0.05))
    intact = np.where(strain > 0.05 + 1e-9, 90, 100)
    df = platen_dataset(strain, stress, intact, side=0.3 * stress * AREA)
    props = response.properties(response.response_table(df, scenario("confined"), BOX), df, scenario("confined"), BOX)
    assert props["peak_reached"] is False and props["peak_stress_Pa"] is None
    assert props["first_break_stress_Pa"] == pytest.approx(1.0e5, rel=1e-12)
    assert props["constrained_modulus_Pa"] == pytest.approx(2.0e6, rel=1e-9)


def test_confined_without_a_break_fits_the_loading_so_far_and_gives_the_lateral_stress_ratio():
    strain = np.arange(50) * 1e-3
    stress = 2.0e6 * strain
    df = platen_dataset(strain, stress, np.full(50, 100), side=0.5 * stress * H0 * 0.01)
    props = response.properties(response.response_table(df, scenario("confined"), BOX), df, scenario("confined"), BOX)
    assert props["first_break_stress_Pa"] is None and props["fit_window"]["basis"] == "loading"
    assert props["constrained_modulus_Pa"] == pytest.approx(2.0e6, rel=1e-9)
    assert props["lateral_stress_ratio"] == pytest.approx(0.5, rel=1e-9)
    assert props["poissons_ratio"] is None  # not this case's (the walls prevent lateral strain)


def test_tension_signs_extension_and_tension_positive():
    strain, stress, intact, k = failing_curve()
    force = -stress * AREA  # compression-positive columns: a specimen in tension pulls the grips inward
    df = pd.DataFrame({"step": np.arange(len(strain)), "time_s": np.arange(len(strain)) * 1.0,
                       "top_force_N": force, "bottom_force_N": force, "platen_gap_m": H0 * (1 + strain),
                       "bonds_intact": pd.array(intact, dtype="Int64")})
    table = response.response_table(df, scenario("tension"), BOX)
    np.testing.assert_allclose(table["axial_strain"], strain, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(table["axial_stress_Pa"], stress, rtol=1e-12)
    props = response.properties(table, df, scenario("tension"), BOX)
    assert props["youngs_modulus_Pa"] == pytest.approx(2.0e6, rel=1e-9)
    assert props["peak_stress_Pa"] == pytest.approx(stress[k], rel=1e-12)


# ----------------------------------------------------------------------------- refusals

R = 0.002
K = 1000.0
# the paper's law under servo walls, in seconds: confined-smoke's packing and law as a triaxial test at 0.02 Pa,
# slow enough to break bonds after its consolidation (first break at step 412 of 600 on the reference); each
# engine with servo walls equals the reference on it (tests/test_load_cases_ENGINE.py)
NOWICKI_TRIAXIAL = ("confined-smoke", "--set", 'loading.case="triaxial"', "--set", "loading.confining_stress=0.02",
                    "--set", "loading.velocity=0.001", "--set", "loading.consolidation_steps=200",
                    "--set", "time.steps=600")


def lattice(n: int, columns: int = 2, r: float = R) -> list[dict]:
    return [{"x": r + 2 * r * i, "y": r + 2 * r * j, "z": r + 2 * r * k, "r": r}
            for k in range(n) for j in range(columns) for i in range(columns)]


def sc_scenario(folder, n=4, case="platens", steps=100, every=1, acceleration=5e-6, **extra):
    loading = {"case": case, "motion": "accelerate", "acceleration": acceleration, **extra.pop("loading", {})}
    return write_scenario(
        folder, extra.pop("particles", None) or lattice(n), specimen={"bond_tolerance": 1e-6, **extra.pop("specimen", {})},
        law={"bond_stiffness": K, "repulsion_stiffness": 0.01 * K, "wall_stiffness": K, "density": 1000.0,
             "break_tension": 1e-4, "break_compression": 1e-4},
        loading=loading, time={"dt": "auto", "steps": steps}, output={"every": every}, **extra)


@pytest.mark.parametrize("changes, words", [
    ({"case": "confined", "specimen": {"shape": "disc"}, "n": 5, "columns": 5},
     ["case = 'confined'", "disc", "platens"]),
    ({"case": "tension", "loading": {"grip_depth": 3.5 * R}}, ["grip takes 8 of the 16", "40 %"]),
    ({"case": "tension", "loading": {"grip_depth": 0.5 * R}}, ["holds no sphere"]),
    ({"case": "tension", "n": 2}, ["takes 4 of the 8"]),
    ({"case": "tension", "n": 2, "loading": {"grip_depth": 3 * R}}, ["would share 8 of the 8"]),
    ({"case": "platens", "loading": {"grip_depth": R}}, ["loading.grip_depth", "only with case = 'tension'"]),
    ({"case": "tension", "loading": {"platen_gap": 1e-4}}, ["loading.platen_gap", "grips hold"]),
    ({"case": "shear"}, ["loading.case", "'shear'"]),
])
def test_bad_load_cases_are_refused(tmp_path, changes, words):
    n, columns = changes.pop("n", 4), changes.pop("columns", 2)
    particles = lattice(n, columns)
    path = sc_scenario(tmp_path, n=n, case=changes.pop("case"), particles=particles, **changes)
    proc = demcross("run", path, "--engine", "reference", "--out", tmp_path / "run", "--quiet")
    assert proc.returncode == 2, proc.stderr
    assert all(w in proc.stderr for w in words), proc.stderr
    assert "Traceback" not in proc.stderr and not (tmp_path / "run").exists()


@pytest.mark.parametrize("case, part", [("confined", "side walls"), ("tension", "grips")])
def test_an_engine_without_the_case_refuses_it_naming_engine_and_part(case, part):
    # every engine runs every case now; the refusal stays for the next engine, so it is checked on an adapter
    # that declares only the crush (the declaration is what loadcases.check reads)
    from demcross import loadcases
    from demcross.adapters.reference import ReferenceAdapter
    from demcross.scenario import validate

    class PlatensOnly(ReferenceAdapter):
        name = "platens-only"
        boundary_parts = {}  # the crush only: no side walls, no grips

    scenario = validate({"name": "x", "specimen": {"generator": "esys-random-box"}, "loading": {"case": case}})
    with pytest.raises(InputError, match=rf"the platens-only engine cannot run it.*{part}"):
        loadcases.check(PlatensOnly(), scenario, specimen=None)


# ----------------------------------------------------------------------------- the reference, in closed form


def lattice_modulus(n: int, series_elements: int) -> float:
    """k*pi*R^2 springs, series_elements of them per column of height 2nR, columns (2R)^2 apart."""
    return K * math.pi * R * R / series_elements * (2 * n * R) / (2 * R) ** 2


def run_response(tmp_path, **kw):
    path = sc_scenario(tmp_path, **kw)
    df = run_ok(path, "reference", tmp_path / "run")
    meta = json.loads((tmp_path / "run" / "run.json").read_text())
    return df, pd.read_parquet(tmp_path / "run" / "response.parquet"), meta["response"]


@pytest.mark.parametrize("case", ["platens", "confined"])
def test_simple_cubic_lattice_modulus_under_platens_and_confined(tmp_path, case):
    n = 4
    df, table, props = run_response(tmp_path, n=n, case=case, steps=4400, every=20)
    expected = n / (n + 1) * K * math.pi * R / 2
    assert expected == pytest.approx(lattice_modulus(n, n + 1), rel=1e-12)
    measured = props["youngs_modulus_Pa"] if case == "platens" else props["constrained_modulus_Pa"]
    assert measured == pytest.approx(expected, rel=1e-4)
    # the peak: every vertical bond compressed by d_c, the platens travelled (n + 1) d_c in all
    assert props["peak_reached"] and props["strain_at_peak"] == pytest.approx((n + 1) * 1e-4 / (2 * n * R), rel=0.01)
    assert props["peak_stress_Pa"] == pytest.approx(K * math.pi * R * R * 1e-4 / (2 * R) ** 2, rel=0.01)
    if case == "confined":
        # no Poisson coupling in this lattice: the side walls, touching the outer spheres, feel nothing
        assert df["side_force_N"].notna().all() and float(df["side_force_N"].abs().max()) == 0.0
        assert (table["lateral_stress_Pa"] == 0).all()
    else:
        assert df["side_force_N"].isna().all()


def check_lattice_tension(df, table, props, n: int, d_t: float, modulus_rel: float = 1e-4) -> int:
    """The closed forms of an n-layer simple-cubic lattice pulled by its grips (every engine's test):
    whole layers of vertical bonds break in one step, at the strain where n - 1 bonds share the grips'
    travel; the modulus is the series one; the grips are pulled. Returns the first row with a break."""
    columns = 4
    broken = df["bonds_broken_tension"].to_numpy()
    first = int(np.flatnonzero(broken > 0)[0])
    # every vertical bond of a layer breaks in the same step: whole layers, no horizontal bond
    assert broken[first] % columns == 0 and 0 < broken[first] <= (n - 1) * columns
    assert int(df["bonds_intact"].iloc[-1]) >= n * 4  # the 4 horizontal bonds of each layer hold
    strain = table["axial_strain"].to_numpy()
    closed_form = (n - 1) * d_t / (2 * n * R)  # n - 1 bonds share the grips' travel
    step_strain = strain[first] - strain[first - 1]
    assert abs(strain[first] - closed_form) <= 1e-3 * closed_form + step_strain
    assert props["youngs_modulus_Pa"] == pytest.approx(lattice_modulus(n, n - 1), rel=modulus_rel)
    # the grips: compression-positive columns, so the specimen in tension pulls them (negative)
    assert df["top_force_N"].iloc[first - 1] < 0 and df["bottom_force_N"].iloc[first - 1] < 0
    return first


def test_simple_cubic_lattice_in_tension_breaks_whole_layers_at_the_closed_form_strain(tmp_path):
    n, d_t = 4, 1e-4
    # dt = "auto" is 2.86 ms here: the break comes in step 2707 of the 3600
    df, table, props = run_response(tmp_path, n=n, case="tension", steps=3600, every=1)
    check_lattice_tension(df, table, props, n, d_t)
    assert props["peak_stress_Pa"] == pytest.approx(K * math.pi * R * R * d_t / (2 * R) ** 2, rel=0.01)
    assert df["platen_gap_m"].iloc[-1] > df["platen_gap_m"].iloc[0] == pytest.approx(2 * n * R, rel=1e-12)


def test_a_side_wall_pushes_with_the_wall_law(tmp_path):
    """One sphere between the four side walls, moving toward x_low: a linear spring impact, so the peak
    wall force is v * sqrt(m * k_w * pi r^2), and the side force (mean of four walls) a quarter of it."""
    v, density = 0.01, 1000.0
    particles = [{"x": 0.0, "y": 0.0, "z": 0.0, "r": R, "vx": -v, "vy": 0.0, "vz": 0.0}]
    path = write_scenario(tmp_path, particles, specimen={"bond_tolerance": 1e-6},
                          law={"wall_stiffness": K, "density": density},
                          # platens far away: only the side walls touch the sphere
                          loading={"case": "confined", "platen_gap": 0.01, "acceleration": 1e-6},
                          time={"dt": "auto", "safety": 0.01, "steps": 800}, output={"every": 1})
    df = run_ok(path, "reference", tmp_path / "run")
    m = float(sphere_mass(R, density))
    peak = v * math.sqrt(m * K * math.pi * R * R)
    assert float(df["side_force_N"].max()) == pytest.approx(peak / 4, rel=1e-4)
    assert float(df["top_force_N"].abs().max()) == 0.0  # it moves along x only: the platens feel nothing
    ke = df["kinetic_energy_J"].to_numpy(float)
    # it bounces between x_low and x_high and keeps its energy: full speed again at every crossing
    later = ke[len(ke) // 2:]
    assert ke.min() < 0.05 * ke[0] and later.max() == pytest.approx(ke[0], rel=1e-3)


# ----------------------------------------------------------------------------- presets

SMOKE_PRESETS = {"ucs-smoke": "youngs_modulus_Pa", "brazilian-smoke": "tensile_strength_Pa",
                 "confined-smoke": "constrained_modulus_Pa", "tension-smoke": "youngs_modulus_Pa"}


@pytest.mark.parametrize("preset", list(SMOKE_PRESETS))
def test_smoke_presets_run_past_their_peak_on_the_reference(tmp_path, preset):
    df = run_ok(preset, "reference", tmp_path / "run")
    props = json.loads((tmp_path / "run" / "run.json").read_text())["response"]
    table = pd.read_csv(tmp_path / "run" / "response.csv")
    assert len(table) == len(df) and table["step"].tolist() == df["step"].tolist()
    assert props["peak_reached"] is True
    assert props["peak_stress_Pa"] > 0 and 0 < props["strain_at_peak"] < 1
    assert props[SMOKE_PRESETS[preset]] > 0
    assert ("lateral_stress_Pa" in table) == (preset == "confined-smoke")
    shown = demcross("show", tmp_path / "run")
    assert shown.returncode == 0 and f"{SMOKE_PRESETS[preset]} {props[SMOKE_PRESETS[preset]]:.4g}" in shown.stdout


def test_engines_shows_each_engines_fidelity_to_every_load_cases_parts():
    from demcross.adapters import engine_names, get_adapter
    from demcross.loadcases import CASES, case_module

    proc = demcross("engines", "--json")
    assert proc.returncode == 0, proc.stderr
    report = {e["name"]: e for e in json.loads(proc.stdout)}
    expected_rows = [(case, part) for case in CASES for part in (case_module(case).PARTS or [None])]
    for name in engine_names():
        adapter = get_adapter(name)
        rows = report[name]["load_cases"]
        assert [(r["case"], r["part"]) for r in rows] == expected_rows
        for row in rows:
            if row["part"] is not None and row["part"] in adapter.boundary_parts:
                assert (row["level"], row["how"]) == adapter.boundary_parts[row["part"]]
            elif row["part"] is not None:  # a part the engine has not written (yet): unsupported, saying why
                assert row["level"] == "unsupported" and "cannot run it yet" in row["how"]
    text = demcross("engines").stdout
    for shown in ("case platens ", "case confined: side_walls ", "case tension: grips ", "case triaxial: servo_walls "):
        assert text.count(shown) == len(engine_names()), shown
    # an adapter that runs the platens only: its other cases are unsupported, saying why
    from demcross.loadcases import case_fidelity

    only_platens = SimpleNamespace(name="toy", boundary_parts={})
    rows = {(r["case"], r["part"]): r for r in case_fidelity(only_platens)}
    assert rows[("platens", None)]["level"] == "exact"
    assert rows[("confined", "side_walls")]["level"] == "unsupported"
    assert "toy engine cannot run it yet: its part for the grips is not written" in rows[("tension", "grips")]["how"]


@pytest.mark.parametrize("preset, strength", [("ucs-smoke", "youngs_modulus_Pa"),
                                              ("brazilian-smoke", "tensile_strength_Pa")])
def test_a_rerun_of_a_carved_specimen_divides_by_the_carved_cross_section(tmp_path, preset, strength):
    """The rerun's specimen is the carved spheres as a file (a box to the specimen builder); its response is
    still that of the cylinder or disc: the same geometry, properties and stress-strain table."""
    run_ok(preset, "reference", tmp_path / "run", "--set", "output.snapshots=[]")
    proc = demcross("rerun", tmp_path / "run", "--out", tmp_path / "again", "--quiet")
    assert proc.returncode == 0, proc.stderr[-3000:]
    first, again = (json.loads((tmp_path / d / "run.json").read_text()) for d in ("run", "again"))
    assert again["scenario"]["specimen"]["shape"] == "box"  # the specimen read back from its own file
    assert again["specimen"]["hash"] == first["specimen"]["hash"]
    shape = {"ucs-smoke": "cylinder", "brazilian-smoke": "disc"}[preset]
    assert again["response"]["geometry"]["shape"] == shape
    assert again["response"] == first["response"] and again["response"][strength] > 0
    bounding = np.ptp(pd.read_csv(tmp_path / "run" / "inputs" / "particles.csv")[["x", "y"]].to_numpy(), axis=0)
    assert again["response"]["geometry"]["cross_section_m2"] != pytest.approx(float(np.prod(bounding)), rel=0.05)
    pd.testing.assert_frame_equal(pd.read_csv(tmp_path / "again" / "response.csv"),
                                  pd.read_csv(tmp_path / "run" / "response.csv"))


@pytest.mark.parametrize("field, value, words", [
    ("cross_section_m2", -1.0, "cross_section_m2 = -1.0: expected a finite number > 0"),
    ("shape", "torus", "shape = 'torus': unknown shape"),
    ("region_lo", [0, 0], "region_lo = [0, 0]: expected three finite numbers"),
    ("diameter_m", "import os", "diameter_m = 'import os': expected a finite number > 0"),
    (None, [1, 2], "response = [1, 2]: a list, not a table"),  # RunRecord's words
])
def test_a_rerun_refuses_a_damaged_carved_geometry(tmp_path, field, value, words):
    run_ok("brazilian-smoke", "reference", tmp_path / "run", "--set", "output.snapshots=[]", "--set", "time.steps=4",
           "--set", "output.every=1")
    meta_path = tmp_path / "run" / "run.json"
    meta = json.loads(meta_path.read_text())
    if field is None:
        meta["response"] = value
    else:
        meta["response"]["geometry"][field] = value
    meta_path.write_text(json.dumps(meta))
    proc = demcross("rerun", tmp_path / "run", "--out", tmp_path / "again", "--quiet")
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert (words if field is None else "response.geometry." + words) in proc.stderr, proc.stderr
    assert not (tmp_path / "again").exists()


@pytest.mark.engine("esys")
@pytest.mark.parametrize("preset", ["brazilian", "brazilian-smoke"])
def test_regenerating_the_disc_packings_gives_the_shipped_files(tmp_path, preset):
    from demcross.scenario import load_scenario
    from demcross.specimen import run_esys_packer, shipped_particle_file

    spec = load_scenario(preset).specimen
    shipped = shipped_particle_file(spec)
    assert shipped is not None
    assert run_esys_packer(spec, tmp_path / "fresh.csv").read_bytes() == shipped.read_bytes()


def test_the_fidelity_table_gains_the_cases_parts(tmp_path):
    path = sc_scenario(tmp_path, case="tension", steps=5)
    run_ok(path, "reference", tmp_path / "run")
    table = json.loads((tmp_path / "run" / "run.json").read_text())["fidelity"]
    grips = [row for row in table if row["part"] == "grips"]
    assert len(grips) == 1 and grips[0]["level"] == "exact"
    assert not any(row["part"] == "side_walls" for row in table)
    assert (tmp_path / "run" / "inputs" / "grips.csv").is_file()
    boundary = json.loads((tmp_path / "run" / "inputs" / "boundary.json").read_text())
    assert boundary["platens"] is False and boundary["grips"]["top"] == 4 == boundary["grips"]["bottom"]


@pytest.mark.parametrize("engine", [pytest.param("liggghts", marks=pytest.mark.engine("liggghts")),
                                    pytest.param("yade", marks=pytest.mark.engine("yade"))])
def test_simple_cubic_lattice_modulus_under_platens_on_the_exact_engines(tmp_path, engine):
    """The closed form on the engines that break bonds in compression as the paper does (ESyS-Particle
    cannot, so its lattice never peaks)."""
    n = 4
    path = sc_scenario(tmp_path, n=n, case="platens", steps=4400, every=20)
    run_ok(path, engine, tmp_path / "run")
    props = json.loads((tmp_path / "run" / "run.json").read_text())["response"]
    assert props["youngs_modulus_Pa"] == pytest.approx(n / (n + 1) * K * math.pi * R / 2, rel=1e-4)
    assert props["strain_at_peak"] == pytest.approx((n + 1) * 1e-4 / (2 * n * R), rel=0.01)
