"""Targets of several runs and the parallel bond's scaling in `demcross calibrate` (issue 27): the
compressive-to-tensile ratio ([strength_ratio]) and the Mohr-Coulomb cohesion and friction angle of an
[[envelope]] (one triaxial run per confinement in each candidate's batch), their closed forms, bad input
(exit 2 naming the field, the value and why), and the Lac du Bonnet granite example on the reference."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from demcross.calibrate import EXIT_NOT_MET, RATIO_TARGET, Candidate, Runner, load_plan, stiffness_overrides
from demcross.calibrate_methods import calibrate
from demcross.envelope import mohr_coulomb, mohr_coulomb_sigma1
from demcross.errors import InputError
from demcross.pipeline import PipelineDir
from demcross.scenario import load_scenario
from helpers import demcross

GRANITE = Path(__file__).resolve().parents[1] / "examples" / "granite"
PB_STIFFNESSES = ("bond_normal_stiffness", "bond_shear_stiffness", "contact_normal_stiffness",
                  "contact_shear_stiffness", "wall_stiffness")
PB_STRENGTHS = ("bond_tensile_strength", "bond_cohesion")


def write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


RATIO_FILE = """
[[experiment]]
scenario = "ucs-smoke"
targets = { youngs_modulus_Pa = 2.4 }
[[experiment]]
scenario = "tension-smoke"
[strength_ratio]
compressive = "ucs-smoke"
tensile = "tension-smoke"
target = 3.0
[parameters]
"law.bond_stiffness" = [500.0, 2000.0]
[method]
name = "grid"
realisations = 2
budget = 8
"""

ENVELOPE_FILE = """
[[envelope]]
scenario = "pbm-envelope-smoke"
confining_stress_Pa = [2e7, 5e6]
targets = { cohesion_Pa = 4e7, friction_angle_deg = 20.0 }
[parameters]
"law.bond_tensile_strength" = [1.75e8, 1.75e8]
[method]
name = "grid"
budget = 4
"""


def run(status: str, **response) -> dict:
    return {"dir": "x", "status": status, "response": response}


# ----------------------------------------------------------------------------- the parallel bond's scaling


def test_a_parallel_bond_candidate_carries_the_laws_scaling():
    """The overrides of a candidate at 4 x pbm-smoke's bond normal stiffness are exactly the rule
    tests/test_parallel_bond_scaling.py runs and finds bit-identical (every stiffness and both strengths x 4,
    velocity x 2, dt / 2); a strength the candidate gives itself is taken as given."""
    sc = load_scenario("pbm-smoke")
    law = sc.law
    sets = stiffness_overrides(sc, {"law.bond_normal_stiffness": 4 * law.bond_normal_stiffness})
    expected = [f"law.{f}={getattr(law, f) * 4.0!r}" for f in (*PB_STIFFNESSES, *PB_STRENGTHS)]
    assert sorted(sets) == sorted([*expected, "loading.velocity=2.0", "time.dt=5e-08"])
    own = stiffness_overrides(sc, {"law.bond_normal_stiffness": 4 * law.bond_normal_stiffness,
                                   "law.bond_tensile_strength": 1e8})
    assert "law.bond_tensile_strength=100000000.0" in own
    assert f"law.bond_cohesion={law.bond_cohesion * 4.0!r}" in own


def test_a_rescaled_parallel_bond_candidate_multiplies_its_strengths(tmp_path):
    """The no-run image at another k (Runner.rescaled): the varied strengths and stiffnesses x the factor
    (the law scales them), stresses x the factor, ratios and strains unchanged."""
    plan = load_plan(GRANITE / "granite.toml")
    runner = Runner(plan, PipelineDir(tmp_path), 1, None)
    values = {"law.bond_normal_stiffness": 1e14, "law.bond_shear_stiffness": 2e13,
              "law.bond_tensile_strength": 1e8, "law.bond_cohesion": 2e8}
    source = Candidate(values, tag="c0")
    source.results = {"e0-granite-ucs": {"runs": [], "mean": {"youngs_modulus_Pa": 5e10, "poissons_ratio": 0.2,
                                                              "peak_stress_Pa": 1e8},
                                         "spread": {"youngs_modulus_Pa": None, "poissons_ratio": None,
                                                    "peak_stress_Pa": None}},
                      "strength_ratio": {"runs": [], "mean": {RATIO_TARGET: 2.5}, "spread": {RATIO_TARGET: None}}}
    image = runner.rescaled(source, 3e14)
    assert image.values == pytest.approx({n: 3 * v for n, v in values.items()}, rel=1e-15)
    mean = image.results["e0-granite-ucs"]["mean"]
    assert mean["youngs_modulus_Pa"] == pytest.approx(1.5e11) and mean["peak_stress_Pa"] == pytest.approx(3e8)
    assert mean["poissons_ratio"] == 0.2 and image.results["strength_ratio"]["mean"][RATIO_TARGET] == 2.5


# ----------------------------------------------------------------------------- closed forms


def test_the_strength_ratio_is_ucs_over_t_per_realisation_then_averaged(tmp_path):
    plan = load_plan(write(tmp_path / "c.toml", RATIO_FILE))
    (ratio,) = plan.derived
    assert ratio.inputs == [("e0-ucs-smoke", "peak_stress_Pa"), ("e1-tension-smoke", "peak_stress_Pa")]
    assert set(plan.experiments[1].properties()) == {"peak_stress_Pa"}  # read, not a target of its own
    results = {"e0-ucs-smoke": {"runs": [run("ok", peak_stress_Pa=0.09), run("ok", peak_stress_Pa=0.12)]},
               "e1-tension-smoke": {"runs": [run("ok", peak_stress_Pa=0.03), run("ok", peak_stress_Pa=0.03)]}}
    got = ratio.evaluate(results, 2)
    assert got["mean"][RATIO_TARGET] == pytest.approx((3.0 + 4.0) / 2, rel=1e-15)
    assert got["spread"][RATIO_TARGET] == pytest.approx(math.sqrt(0.5), rel=1e-14)  # sample std of 3 and 4
    assert len(got["runs"]) == 4
    results["e1-tension-smoke"]["runs"][1] = run("failed")
    assert ratio.evaluate(results, 2)["mean"][RATIO_TARGET] is None  # a failed realisation: no value


def test_the_envelope_target_is_the_mohr_coulomb_fit_of_its_runs_peaks(tmp_path):
    """Peaks on the line of a known cohesion and friction angle (demcross.envelope.mohr_coulomb_sigma1) give
    them back to round-off; each realisation is fitted alone, then averaged."""
    plan = load_plan(write(tmp_path / "c.toml", ENVELOPE_FILE))
    (env,) = plan.derived
    names = [e.name for e in plan.experiments]
    assert names == ["v0-pbm-envelope-smoke-sigma3-5000000.0Pa", "v0-pbm-envelope-smoke-sigma3-20000000.0Pa"]
    assert [e.sets for e in plan.experiments] == [("loading.confining_stress=5000000.0",),
                                                  ("loading.confining_stress=20000000.0",)]
    assert [e.scenario.loading.confining_stress for e in plan.experiments] == [5e6, 2e7]
    held = [5.1e6, 19.7e6]  # what the servo held: the fit is on these, not on the asked values
    results = {}
    for name, s3 in zip(names, held):
        results[name] = {"runs": [run("ok", confining_stress_held_Pa=s3,
                                      peak_stress_Pa=float(mohr_coulomb_sigma1(s3, c, 30.0 + i)))
                                  for i, c in enumerate((40e6, 44e6))]}
    got = env.evaluate(results, 2)
    assert got["mean"]["cohesion_Pa"] == pytest.approx(42e6, rel=1e-10)
    assert got["mean"]["friction_angle_deg"] == pytest.approx(30.5, rel=1e-10)
    one = mohr_coulomb(held, [results[n]["runs"][0]["response"]["peak_stress_Pa"] for n in names])
    assert one["cohesion_Pa"] == pytest.approx(40e6, rel=1e-10)


# ----------------------------------------------------------------------------- bad input


@pytest.mark.parametrize("text, expected", [
    (ENVELOPE_FILE.replace("[2e7, 5e6]", "[2e7, 2e7]"),
     "envelope.0.confining_stress_Pa"),
    (ENVELOPE_FILE.replace("[2e7, 5e6]", "[2e7, -5e6]"), "-5000000.0: every confining stress must be > 0"),
    (ENVELOPE_FILE.replace("[2e7, 5e6]", "[2e7]"), "envelope.0.confining_stress_Pa"),
    (ENVELOPE_FILE.replace("cohesion_Pa = 4e7", "cohesion = 4e7"),
     "envelope[0].targets.cohesion = 40000000.0: an envelope gives cohesion_Pa, friction_angle_deg"),
    (ENVELOPE_FILE.replace("friction_angle_deg = 20.0", "friction_angle_deg = 95.0"),
     "envelope[0].targets.friction_angle_deg = 95.0: must be > 0 and < 90 degrees"),
    (ENVELOPE_FILE.replace("pbm-envelope-smoke", "pbm-smoke"),
     "envelope[0].scenario = 'pbm-smoke': loading.case = 'platens' on a box does not give deviatoric_peak_Pa"),
    (RATIO_FILE.replace('tensile = "tension-smoke"', 'tensile = "tension"'),
     "strength_ratio.tensile = 'tension': no [[experiment]] has this scenario; they are 'ucs-smoke', "
     "'tension-smoke'"),
    (RATIO_FILE.replace('compressive = "ucs-smoke"\ntensile = "tension-smoke"',
                        'compressive = "tension-smoke"\ntensile = "ucs-smoke"'),
     "strength_ratio.compressive = 'tension-smoke': loading.case = 'tension' on a box measures a tensile "
     "strength, not a compressive one"),
    (RATIO_FILE.replace("target = 3.0", "target = -3.0"), "strength_ratio.target = -3.0: UCS / T must be > 0"),
    (RATIO_FILE.replace("target = 3.0", "target = 'many'"), "strength_ratio.target"),
    (RATIO_FILE.replace("[strength_ratio]", "[strength_ratio]\nweight = 2.0"), "strength_ratio.weight"),
    (RATIO_FILE.replace('[[experiment]]\nscenario = "tension-smoke"',
                        '[[experiment]]\nscenario = "tension-smoke"\n[[experiment]]\nscenario = "tension-smoke"'),
     "strength_ratio.tensile = 'tension-smoke': 2 experiments have this scenario: which one is ambiguous"),
    (RATIO_FILE.split("[strength_ratio]")[0] + '[parameters]\n"law.bond_stiffness" = [500.0, 2000.0]\n'
     '[method]\nname = "grid"\nbudget = 8\n',
     "experiment[1].targets: none, and no [strength_ratio] reads it: the experiment would run for nothing"),
    (RATIO_FILE.replace('scenario = "tension-smoke"\n', 'scenario = "pbm-tension"\n').replace(
        'tensile = "tension-smoke"', 'tensile = "pbm-tension"'),
     "experiment[1]: law.model = 'parallel-bond', where experiment[0]'s is 'nowicki': one calibration fits one "
     "law's parameters"),
    (ENVELOPE_FILE.replace('"law.bond_tensile_strength" = [1.75e8, 1.75e8]',
                           '"law.bond_normal_stiffness" = [1e13, 4e13]').replace('name = "grid"', 'name = "scaling"'),
     "holds loading.confining_stress = 5000000.0 Pa, a stress the law's scaling does not multiply"),
    ('[method]\nname = "grid"\nbudget = 4\n[parameters]\n"law.bond_stiffness" = [1.0, 2.0]\n',
     "no [[experiment]] and no [[envelope]]: nothing to calibrate against"),
])
def test_bad_targets_are_refused_naming_the_field_and_the_value(tmp_path, text, expected):
    with pytest.raises(InputError) as err:
        load_plan(write(tmp_path / "bad.toml", text))
    assert expected in str(err.value)


def test_bad_targets_on_the_command_line_are_exit_2(tmp_path):
    bad = write(tmp_path / "bad.toml", RATIO_FILE.replace("target = 3.0", "target = 0.0"))
    proc = demcross("calibrate", bad, "--out", tmp_path / "out")
    assert proc.returncode == 2 and "strength_ratio.target = 0.0" in proc.stderr
    assert "Traceback" not in proc.stderr and not (tmp_path / "out").exists()


def test_the_granite_examples_load():
    for name in ("granite-smoke", "granite"):
        plan = load_plan(GRANITE / f"{name}.toml")
        assert plan.law == "parallel-bond" and plan.stiffness == "law.bond_normal_stiffness"
        assert [d.name for d in plan.derived] == ["strength_ratio"], name
        assert plan.derived[0].targets == {RATIO_TARGET: 29.0}


# ----------------------------------------------------------------------------- on the reference


def test_an_envelope_target_runs_its_confinements_in_the_candidates_batch(tmp_path):
    """Two triaxial runs of pbm-envelope-smoke in one batch; calibration.json's cohesion and friction angle
    are the Mohr-Coulomb fit of the two runs' own held stress and peak (run.json)."""
    toml = write(tmp_path / "c.toml", ENVELOPE_FILE)
    result, status = calibrate(toml, tmp_path / "cal", cores=2)
    assert result["runs"] == 2 and status in (0, EXIT_NOT_MET)
    tag = result["best_candidate"]
    points = []
    for s in ("5000000.0", "20000000.0"):
        meta = json.loads((tmp_path / "cal" / "runs" / f"v0-pbm-envelope-smoke-sigma3-{s}Pa" / tag / "r0" /
                           "run.json").read_text())
        assert meta["status"] == "ok"
        points.append((meta["response"]["confining_stress_held_Pa"], meta["response"]["peak_stress_Pa"]))
    fit = mohr_coulomb(*zip(*points))
    got = result["targets"]["envelope0"]
    assert got["cohesion_Pa"]["achieved"] == pytest.approx(fit["cohesion_Pa"], rel=1e-12)
    assert got["friction_angle_deg"]["achieved"] == pytest.approx(fit["friction_angle_deg"], rel=1e-12, abs=1e-12)
    assert points[1][1] > points[0][1]  # sigma_1 rises with confinement


def test_the_granite_smoke_calibration_states_met_and_unmet_targets(tmp_path):
    """examples/granite/granite-smoke.toml from one command: E is met (the law's scaling sets it), UCS / T is not (bonded spheres miss it), and calibration.json's ratio is that of the best candidate's own
    runs."""
    out = tmp_path / "granite"
    proc = demcross("calibrate", GRANITE / "granite-smoke.toml", "--out", out)
    assert proc.returncode == EXIT_NOT_MET, proc.stderr
    result = json.loads((out / "calibration.json").read_text())
    assert result["runs"] == 6
    ucs = result["targets"]["e0-granite-ucs"]
    assert ucs["youngs_modulus_Pa"]["relative_misfit"] <= 0.05  # met (a rescaled image meets it exactly)
    assert "rescale" in (out / "calibration.csv").read_text()
    ratio = result["targets"]["strength_ratio"][RATIO_TARGET]
    tension = result["targets"]["e2-granite-tension"]["peak_stress_Pa"]
    assert ratio["achieved"] == pytest.approx(ucs["peak_stress_Pa"]["achieved"] / tension["achieved"], rel=1e-12)
    assert ratio["achieved"] < 0.5 * 29.0  # the law's UCS / T is under half the granite's 29
    html = (out / "report.html").read_text()
    assert "strength_ratio" in html and RATIO_TARGET in html and "not met: x " in html
