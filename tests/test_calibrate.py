"""`demcross calibrate` (demcross/calibrate.py): the law's scaling on a real run, a round trip on the
reference engine, and bad input (exit 2 naming the field and the value)."""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from demcross.calibrate import EXIT_NOT_MET, STIFFNESS_POWER, load_plan, stiffness_overrides
from demcross.calibrate_methods import calibrate
from demcross.errors import InputError
from demcross.response import produced_properties
from demcross.scenario import load_scenario
from helpers import demcross
from test_liggghts import liggghts, liggghts_binary  # noqa: F401 (fixtures)

KNOWN = {"law.bond_stiffness": 1000.0, "law.break_tension": 3e-4, "law.break_compression": 3e-4}


def measured(run_dir: Path) -> dict:
    return json.loads((run_dir / "run.json").read_text())["response"]


def run_ok(scenario, out: Path, sets: list[str]) -> dict:
    proc = demcross("run", scenario, "--engine", "reference", "--out", out, "--quiet",
                    *(a for s in sets for a in ("--set", s)))
    assert proc.returncode == 0, proc.stderr
    return measured(out)


def write_calibration(path: Path, experiments: list[tuple[str, dict]], parameters: dict, method: dict) -> Path:
    lines = []
    for scenario, targets in experiments:
        lines += ["[[experiment]]", f"scenario = {json.dumps(scenario)}",
                  "targets = { " + ", ".join(f"{k} = {v!r}" for k, v in targets.items()) + " }"]
    lines += ["[parameters]"] + [f'"{k}" = [{lo!r}, {hi!r}]' for k, (lo, hi) in parameters.items()]
    lines += ["[method]"] + [f"{k} = {json.dumps(v)}" for k, v in method.items()]
    path.write_text("\n".join(lines) + "\n")
    return path


def test_scaling_identity_on_the_reference(tmp_path):
    """k x 4 (bond, repulsion and wall together), platen velocity x 2, dt / 2: the same run in dimensionless
    time, so the stress-strain curve is the original's stress x 4 at the same strains, to round-off."""
    sc = load_scenario("ucs-smoke")
    scaled = stiffness_overrides(sc, {"law.bond_stiffness": 4 * sc.law.bond_stiffness})
    assert sorted(scaled) == sorted(["law.bond_stiffness=4000.0", "law.repulsion_stiffness=4000.0",
                                     "law.wall_stiffness=4000.0", "loading.velocity=0.008", "time.dt=0.001"])
    base = run_ok("ucs-smoke", tmp_path / "k1", ["output.snapshots=[]"])
    four = run_ok("ucs-smoke", tmp_path / "k4", ["output.snapshots=[]", *scaled])
    a, b = (pd.read_csv(tmp_path / d / "response.csv") for d in ("k1", "k4"))
    assert len(a) == len(b) == 201
    np.testing.assert_allclose(b["axial_strain"], a["axial_strain"], rtol=1e-12, atol=0)
    scale = np.abs(a["axial_stress_Pa"]).max()
    assert scale > 0
    np.testing.assert_allclose(b["axial_stress_Pa"], 4 * a["axial_stress_Pa"], rtol=0, atol=1e-12 * 4 * scale)
    assert four["youngs_modulus_Pa"] == pytest.approx(4 * base["youngs_modulus_Pa"], rel=1e-12)
    assert four["peak_stress_Pa"] == pytest.approx(4 * base["peak_stress_Pa"], rel=1e-12)
    assert four["strain_at_peak"] == pytest.approx(base["strain_at_peak"], rel=1e-12)
    # the targets a calibration may take are exactly the properties the run gives a value for
    given = {p for p in STIFFNESS_POWER if base.get(p) is not None}
    assert given == set(produced_properties(base["case"], base["shape"]))


def test_round_trip_scaling_recovers_k(tmp_path):
    """Measure ucs-smoke's E and brazilian-smoke's tensile strength at known parameters, calibrate from them
    as targets with a starting range around other values: k within 5 % (in fact to round-off) in 4 runs."""
    sets = [f"{k}={v!r}" for k, v in KNOWN.items()] + ["output.snapshots=[]"]
    ucs = run_ok("ucs-smoke", tmp_path / "known-ucs", sets)
    disc = run_ok("brazilian-smoke", tmp_path / "known-disc", sets)
    assert set(produced_properties(disc["case"], disc["shape"])) == {p for p in STIFFNESS_POWER if disc.get(p)}
    toml = write_calibration(
        tmp_path / "cal.toml",
        [("ucs-smoke", {"youngs_modulus_Pa": ucs["youngs_modulus_Pa"]}),
         ("brazilian-smoke", {"tensile_strength_Pa": disc["tensile_strength_Pa"]})],
        {"law.bond_stiffness": (200.0, 2e4), "law.break_tension": (5e-5, 1e-3), "law.break_compression": (5e-5, 1e-3)},
        {"name": "scaling", "realisations": 1, "budget": 12, "tolerance": 0.02})
    out = tmp_path / "cal"
    started = time.monotonic()
    result, status = calibrate(toml, out, cores=2)
    print(f"round trip: {result['runs']} runs, {time.monotonic() - started:.1f} s")
    assert status == 0 and result["met"]
    assert result["runs"] == 4  # the starting run, then one strength step (each: 2 experiments)
    k = result["parameters"]["law.bond_stiffness"]
    assert abs(k / KNOWN["law.bond_stiffness"] - 1) < 0.05
    for per in result["targets"].values():
        for v in per.values():
            assert v["relative_misfit"] <= 0.02
    saved = json.loads((out / "calibration.json").read_text())
    assert saved["parameters"] == result["parameters"] and saved["runs"] == 4
    table = pd.read_csv(out / "calibration.csv")
    assert set(table["experiment"]) == {"e0-ucs-smoke", "e1-brazilian-smoke"}
    assert (out / "report.html").stat().st_size < 300_000
    # the calibrated scenario, run as written, gives the target E: the rescale is exact
    calibrated = out / "calibrated" / "e0-ucs-smoke.toml"
    sc = load_scenario(calibrated)
    assert sc.law.bond_stiffness == k
    again = run_ok(calibrated, tmp_path / "check", [])
    assert again["youngs_modulus_Pa"] == pytest.approx(ucs["youngs_modulus_Pa"], rel=1e-9)


EXAMPLES = Path(__file__).resolve().parents[1] / "examples" / "calibration"


def test_round_trip_quasistatic_recovers_k_and_the_break_distances(tmp_path):
    """examples/calibration/round-trip.toml: tension-quasistatic.toml's E, tensile peak and strain at peak,
    measured at k = 1000 N/m^3 and breaks 0.3 mm, as targets from a start at k = 1732, breaks 0.224 mm:
    k and both break distances come back within 5 % (measured: +0.4 % and -1.2 %) in 3 engine runs."""
    toml = EXAMPLES / "round-trip.toml"
    known = run_ok(EXAMPLES / "tension-quasistatic.toml", tmp_path / "known", [])
    spec = load_plan(toml).experiments[0]
    for prop, target in spec.targets.items():  # the example's targets are what the known parameters give
        assert known[prop] == pytest.approx(target, rel=1e-9), prop
    check_round_trip(toml, tmp_path, "reference")


def test_round_trip_ucs_brazilian_recovers_k_and_the_tensile_break(tmp_path):
    """examples/calibration/ucs-brazilian.toml: ucs-quasistatic's E and peak and brazilian-quasistatic's
    tensile strength, measured at k = 1000 N/m^3 and breaks 0.3 mm, as targets from a start at k = 1732,
    breaks 0.224 mm: met (tolerance 0.02) in 6 engine runs with k and the break distances within 5 %
    (measured: k -1.4 %, breaks +4.7 %; docs/calibration.md says why this is the edge, not a margin)."""
    check_round_trip(EXAMPLES / "ucs-brazilian.toml", tmp_path, "reference", runs=6, tolerance=0.02)


@pytest.mark.engine("liggghts")
def test_round_trip_quasistatic_on_liggghts(tmp_path, liggghts):
    """The same round trip on LIGGGHTS, its targets measured on LIGGGHTS at the known parameters."""
    known = json.loads((run_liggghts(EXAMPLES / "tension-quasistatic.toml", tmp_path / "known") / "run.json")
                       .read_text())["response"]
    text = (EXAMPLES / "round-trip.toml").read_text()
    start = text.index("targets = {")
    end = text.index("\n", start)
    text = (text[:start] + "targets = { " + ", ".join(f"{p} = {known[p]!r}" for p in
            ("youngs_modulus_Pa", "peak_stress_Pa", "strain_at_peak")) + " }" + text[end:])
    text = text.replace('scenario = "tension-quasistatic.toml"',
                        f"scenario = {json.dumps(str(EXAMPLES / 'tension-quasistatic.toml'))}")
    toml = tmp_path / "round-trip.toml"
    toml.write_text(text)
    check_round_trip(toml, tmp_path, "liggghts")


def run_liggghts(scenario: Path, out: Path) -> Path:
    proc = demcross("run", scenario, "--engine", "liggghts", "--out", out, "--quiet")
    assert proc.returncode == 0, proc.stderr
    return out


def test_the_example_calibrations_and_scenarios_load():
    for path in sorted(EXAMPLES.glob("*.toml")):
        text = path.read_text()
        if "[[experiment]]" in text:
            plan = load_plan(path)
            assert plan.experiments and plan.method.budget >= 2, path
        else:
            assert load_scenario(path).name == path.stem, path
    paper = load_plan(EXAMPLES / "paper.toml").experiments[0]
    assert paper.limits == {"max_platen_penetration_ratio": 0.8, "dt_over_limit": 0.5}


def check_round_trip(toml: Path, tmp_path: Path, engine: str, runs: int = 3, tolerance: float = 0.01) -> None:
    result, status = calibrate(toml, tmp_path / "cal", engine=engine, cores=2)
    assert status == 0 and result["met"]
    assert result["runs"] == runs
    for name, value in result["parameters"].items():
        assert abs(value / KNOWN[name] - 1) < 0.05, (name, value)
    for per in result["targets"].values():
        for v in per.values():
            assert v["relative_misfit"] <= tolerance


def test_experiment_failing_at_the_start_is_exit_2(tmp_path):
    # break distances of 1 mm: ucs-smoke's 400 steps end before its peak, so its peak stress is not measured
    # (its E is: fitted over the loading so far, the elastic window)
    toml = write_calibration(tmp_path / "c.toml", [("ucs-smoke", {"peak_stress_Pa": 0.09})],
                             {"law.bond_stiffness": (500.0, 2000.0), "law.break_tension": (1e-3, 1e-3),
                              "law.break_compression": (1e-3, 1e-3)}, {"name": "scaling", "budget": 4})
    proc = demcross("calibrate", toml, "--out", tmp_path / "out")
    assert proc.returncode == 2, proc.stderr
    assert "e0-ucs-smoke" in proc.stderr and "starting point" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_not_met_within_the_bounds_is_its_own_exit_status(tmp_path):
    # E = 2.37 Pa needs k = 1000; the bounds stop k at 2000
    toml = write_calibration(tmp_path / "c.toml", [("ucs-smoke", {"youngs_modulus_Pa": 2.372917786383056})],
                             {"law.bond_stiffness": (2000.0, 4000.0)}, {"name": "scaling", "budget": 2})
    proc = demcross("calibrate", toml, "--out", tmp_path / "out")
    assert proc.returncode == EXIT_NOT_MET == 4, proc.stderr
    result = json.loads((tmp_path / "out" / "calibration.json").read_text())
    assert result["met"] is False and result["parameters"]["law.bond_stiffness"] == 2000.0
    assert result["targets"]["e0-ucs-smoke"]["youngs_modulus_Pa"]["relative_misfit"] == pytest.approx(1.0)


GOOD = {"experiments": [("ucs-smoke", {"youngs_modulus_Pa": 2.0})],
        "parameters": {"law.bond_stiffness": (500.0, 2000.0)},
        "method": {"name": "scaling", "budget": 4}}


def bad(tmp_path, **change) -> str:
    spec = {**GOOD, **change}
    toml = write_calibration(tmp_path / "bad.toml", spec["experiments"], spec["parameters"], spec["method"])
    with pytest.raises(InputError) as err:
        load_plan(toml)
    return str(err.value)


def test_good_input_is_accepted(tmp_path):
    plan = load_plan(write_calibration(tmp_path / "ok.toml", GOOD["experiments"], GOOD["parameters"], GOOD["method"]))
    assert plan.method.realisations == 1 and plan.experiments[0].name == "e0-ucs-smoke"


@pytest.mark.parametrize("parameters, expected", [
    ({"law.bond_stifness": (1.0, 2.0)}, "parameters.law.bond_stifness: not a numeric scenario field"),
    ({"specimen.shape": (1.0, 2.0)}, "parameters.specimen.shape: not a numeric scenario field"),
    ({"law": (1.0, 2.0)}, "parameters.law: not a numeric scenario field"),
    ({"law.bond_stiffness": (2000.0, 500.0)}, "parameters.law.bond_stiffness = [2000.0, 500.0]: bounds are inverted"),
    ({"law.bond_stiffness": (0.0, 500.0)}, "parameters.law.bond_stiffness = [0.0, 500.0]: bounds must be > 0"),
    ({"law.bond_stiffness": (-5.0, 500.0)}, "= [-5.0, 500.0]: bounds must be > 0"),
    ({"law.bond_stiffness": (500.0, 2000.0), "law.density": (1.0, 2.0)},
     "parameters.law.density: the scaling method varies only"),
])
def test_bad_parameters(tmp_path, parameters, expected):
    assert expected in bad(tmp_path, parameters=parameters)


def test_target_the_load_case_does_not_produce(tmp_path):
    msg = bad(tmp_path, experiments=[("smoke", {"tensile_strength_Pa": 4.0})])
    assert "experiment[0].targets.tensile_strength_Pa = 4.0" in msg and "on a box" in msg
    msg = bad(tmp_path, experiments=[("brazilian-smoke", {"youngs_modulus_Pa": 2.0})])
    assert "targets.youngs_modulus_Pa = 2.0" in msg and "on a disc" in msg
    assert "targets.made_up = 1.0" in bad(tmp_path, experiments=[("ucs-smoke", {"made_up": 1.0})])


def test_bad_method(tmp_path):
    assert "method.budget = 1: below the scaling method's minimum of 2" in bad(
        tmp_path, method={"name": "scaling", "budget": 1})
    assert "below the grid method's minimum of 4" in bad(
        tmp_path, method={"name": "grid", "budget": 3},
        parameters={"law.bond_stiffness": (500.0, 2000.0), "law.break_tension": (1e-4, 1e-3)})
    assert "method.name = 'annealing'" in bad(tmp_path, method={"name": "annealing", "budget": 4})
    assert "GrainLearning" in bad(tmp_path, method={"name": "grainlearning", "budget": 4})
    assert "method.tolerance = 2.0" in bad(tmp_path, method={"name": "grid", "budget": 4, "tolerance": 2.0})
    assert "method.realisations = 'three'" in bad(tmp_path, method={"name": "grid", "budget": 4,
                                                                      "realisations": "three"})


def test_bad_file_and_engine_on_the_command_line(tmp_path):
    (tmp_path / "x.toml").write_text("[[experiment]\n")
    proc = demcross("calibrate", tmp_path / "x.toml", "--out", tmp_path / "o")
    assert proc.returncode == 2 and "not valid TOML" in proc.stderr and "Traceback" not in proc.stderr
    good = write_calibration(tmp_path / "ok.toml", GOOD["experiments"], GOOD["parameters"], GOOD["method"])
    proc = demcross("calibrate", good, "--out", tmp_path / "o", "--engine", "nope")
    assert proc.returncode == 2 and "--engine 'nope'" in proc.stderr
    proc = demcross("calibrate", tmp_path / "missing.toml", "--out", tmp_path / "o")
    assert proc.returncode == 2 and "no such file" in proc.stderr
    assert not (tmp_path / "o" / "runs").exists()


def test_a_failed_candidate_is_recorded_and_the_search_goes_on(tmp_path):
    # dt = 0.2 s is above ucs-smoke's stability limit: that candidate's run is refused (exit 2 of demcross run)
    toml = write_calibration(tmp_path / "c.toml", [("ucs-smoke", {"youngs_modulus_Pa": 2.372917786383056})],
                             {"time.dt": (0.002, 0.2)}, {"name": "grid", "budget": 2})
    result, status = calibrate(toml, tmp_path / "out")
    assert status == 0 and result["parameters"] == {"time.dt": 0.002} and result["runs"] == 2
    table = pd.read_csv(tmp_path / "out" / "calibration.csv")
    assert list(table["statuses"]) == ["ok", "invalid-input"]
    assert list(table["worst_misfit"])[1] == float("inf")
    refused = Path(tmp_path / "out" / table["runs"][1]).with_suffix(".stderr").read_text()
    assert "stability limit" in refused


def test_experiment_scenario_is_named(tmp_path):
    assert "experiment[0].scenario = 'no-such-preset'" in bad(
        tmp_path, experiments=[("no-such-preset", {"youngs_modulus_Pa": 2.0})])
    # a file is found relative to the calibration file
    (tmp_path / "mine.toml").write_text(load_scenario_text("ucs-smoke"))
    plan = load_plan(write_calibration(tmp_path / "ok.toml", [("mine.toml", {"youngs_modulus_Pa": 2.0})],
                                       GOOD["parameters"], GOOD["method"]))
    assert plan.experiments[0].source == str(tmp_path / "mine.toml")
    assert plan.experiments[0].name == "e0-mine"


def load_scenario_text(preset: str) -> str:
    from importlib import resources

    return (resources.files("demcross.presets") / f"{preset}.toml").read_text()


@pytest.mark.parametrize("f", [lambda x: x ** 3 + x - 0.5, lambda x: math.tanh(4 * (x - 0.3)),
                               lambda x: math.exp(x) - 3.0])
def test_the_strength_iteration_finds_the_root_of_a_monotone_relation(f):
    from demcross.calibrate import next_factor

    tried, side, x = [], 0, 0.0
    for _ in range(40):
        tried.append((x, f(x)))
        if abs(tried[-1][1]) < 1e-10:
            break
        x, side = next_factor(tried, side)
        assert all(abs(x - xi) > 0 for xi, _ in tried)  # never the same point twice
    assert abs(f(x)) < 1e-10 and len(tried) < 40


def test_a_milestone_target_is_met_exactly_within_its_window():
    """The milestone-to-target mapping: milestone_<name>_step with the narrative's step as target is met
    (worst misfit <= the method's tolerance) exactly when validation/milestones.py's window holds the step."""
    from demcross.calibrate import Candidate, Experiment, MethodSpec, Plan, meets
    from demcross.validation.milestones import MILESTONE_TARGETS, MILESTONES, target_property

    assert set(MILESTONE_TARGETS) == {target_property(m) for m in MILESTONES}
    assert "milestone_breaking_starts_step" in MILESTONE_TARGETS
    for m in MILESTONES:
        prop = target_property(m)
        exp = Experiment("e0-paper", "paper", {}, None, {prop: float(m.target_step)})
        plan = Plan([exp], {"law.density": (1.0, 2.0)}, MethodSpec(name="grid", budget=4), "reference")
        lo, hi = m.window()
        for step, ok in ((lo - 1, False), (lo, True), (m.target_step, True), (hi, True), (hi + 1, False)):
            c = Candidate({"law.density": 1.0}, results={"e0-paper": {"runs": [], "mean": {prop: float(step)},
                                                                       "spread": {prop: None}}})
            assert meets(c, plan) is ok, (m.name, step)


def test_limits_rank_a_candidate_beyond_them_last(tmp_path):
    # dt = 0.004 s is 0.12 of ucs-smoke's stability limit, 0.002 s 0.06: with dt_over_limit <= 0.1 the
    # candidate whose E is the target exactly (dt 0.004, E 2.5 % above dt 0.002's) is passed over for the one within it
    toml = tmp_path / "c.toml"
    toml.write_text('[[experiment]]\nscenario = "ucs-smoke"\ntargets = { youngs_modulus_Pa = 2.432015023497813 }\n'
                    'limits = { dt_over_limit = 0.1, max_platen_penetration_ratio = 100.0 }\n'
                    '[parameters]\n"time.dt" = [0.002, 0.004]\n[method]\nname = "grid"\nbudget = 2\ntolerance = 0.03\n')
    result, status = calibrate(toml, tmp_path / "out")
    assert status == 0 and result["met"] and result["limits_violated"] == []
    assert result["parameters"] == {"time.dt": 0.002}
    limits = result["limits"]["e0-ucs-smoke"]
    assert limits["dt_over_limit"]["achieved"] == pytest.approx(0.0613, abs=1e-3)
    assert 0 < limits["max_platen_penetration_ratio"]["achieved"] < 100
    table = pd.read_csv(tmp_path / "out" / "calibration.csv")
    assert list(table["dt_over_limit"].round(3)) == [0.061, 0.123]
    assert table["worst_misfit"][1] < table["worst_misfit"][0]  # the better fit, beyond the limit


def test_bad_limits_and_targets_for_the_scaling_method(tmp_path):
    toml = tmp_path / "l.toml"
    toml.write_text('[[experiment]]\nscenario = "ucs-smoke"\ntargets = { youngs_modulus_Pa = 2.0 }\n'
                    'limits = { made_up = 1.0 }\n[parameters]\n"law.bond_stiffness" = [500.0, 2000.0]\n'
                    '[method]\nname = "scaling"\nbudget = 4\n')
    with pytest.raises(InputError, match=r"experiment\[0\]\.limits\.made_up = 1\.0: the scenario"):
        load_plan(toml)
    toml.write_text(toml.read_text().replace("made_up = 1.0", "dt_over_limit = -0.5"))
    with pytest.raises(InputError, match=r"limits\.dt_over_limit = -0\.5: a limit must be > 0"):
        load_plan(toml)
    msg = bad(tmp_path, experiments=[("ucs-smoke", {"milestone_contact_step": 10.0})])
    assert "the scaling method needs a stiffness-like target" in msg
