"""`method = "grainlearning"` of `demcross calibrate` (demcross/calibrate_bayes.py): a round trip on the reference
engine through GrainLearning's iterative Bayesian filter, its budget rule, and bad input (exit 2)."""

from __future__ import annotations

import json
import sys
import time

import pandas as pd
import pytest

from demcross.calibrate import load_plan, minimum_budget, samples_floor
from demcross.calibrate_bayes import grainlearning_module, iteration_plan
from demcross.calibrate_methods import calibrate
from demcross.errors import InputError
from helpers import demcross
from test_calibrate import run_ok, write_calibration

# break_tension 0.2 mm: brazilian-smoke's tensile strength is a step function of the break distance (its few
# hundred spheres fail along one of a few paths; docs/calibration.md), and around 0.2 mm its 2 % window is
# between 0.19 and 0.225 mm, around the preset's 0.3 mm only 0.2805-0.305 mm
KNOWN = {"law.bond_stiffness": 1000.0, "law.break_tension": 2e-4}
BOUNDS = {"law.bond_stiffness": (200.0, 2e4), "law.break_tension": (1e-4, 1e-3)}


def test_round_trip_grainlearning_recovers_k_and_the_break_distance(tmp_path):
    """Measure ucs-smoke's E and brazilian-smoke's tensile strength at known k and break_tension (the break in
    compression stays the presets' 0.3 mm), calibrate back from a range around other values (start: k = 2000,
    0.316 mm): the scaling stage gives k exactly, GrainLearning's filter the break distance within 5 %, with a
    posterior whose 5-95 % interval holds the known value, in at most the budget's 18 runs."""
    sets = [f"{k}={v!r}" for k, v in KNOWN.items()] + ["output.snapshots=[]"]
    ucs = run_ok("ucs-smoke", tmp_path / "known-ucs", sets)
    disc = run_ok("brazilian-smoke", tmp_path / "known-disc", sets)
    toml = write_calibration(
        tmp_path / "cal.toml",
        [("ucs-smoke", {"youngs_modulus_Pa": ucs["youngs_modulus_Pa"]}),
         ("brazilian-smoke", {"tensile_strength_Pa": disc["tensile_strength_Pa"]})],
        BOUNDS, {"name": "grainlearning", "realisations": 1, "budget": 18, "tolerance": 0.02})
    out = tmp_path / "cal"
    started = time.monotonic()
    result, status = calibrate(toml, out, cores=2)
    print(f"grainlearning round trip: {result['runs']} runs, {time.monotonic() - started:.1f} s, "
          f"{json.dumps(result['posterior'])}, stop: {result['grainlearning']['stop']}")
    assert status == 0 and result["met"]
    assert result["runs"] <= 18
    k, brk = result["parameters"]["law.bond_stiffness"], result["parameters"]["law.break_tension"]
    assert k == pytest.approx(KNOWN["law.bond_stiffness"], rel=1e-9)  # exact by the law's scaling
    assert abs(brk / KNOWN["law.break_tension"] - 1) < 0.05
    for per in result["targets"].values():
        for v in per.values():
            assert v["relative_misfit"] <= 0.02
    post = result["posterior"]["law.break_tension"]
    assert post["q05"] <= KNOWN["law.break_tension"] <= post["q95"]
    assert 0 < post["std"] < 0.5 * post["mean"] and BOUNDS["law.break_tension"][0] <= post["mean"]
    assert post["q05"] <= post["q50"] <= post["q95"]
    assert result["posterior"]["law.bond_stiffness"]["mean"] == pytest.approx(1000.0, rel=1e-9)
    info = result["grainlearning"]
    assert info["scaling_stage"] and info["filtered"] == ["law.break_tension"] and info["version"] == "2.0.5"
    assert len(info["iterations"]) >= 1
    for it in info["iterations"]:
        assert sum(it["weights"]) == pytest.approx(1.0)
    saved = json.loads((out / "calibration.json").read_text())
    assert saved["posterior"] == result["posterior"] and saved["runs"] == result["runs"]
    table = pd.read_csv(out / "calibration.csv")
    assert set(table["stage"]) >= {"start", "rescale", "grainlearning-0"}
    report = (out / "report.html").read_text()
    assert "Posterior (GrainLearning 2.0.5)" in report and "law.break_tension" in report
    assert (out / "report.html").stat().st_size < 400_000
    assert (out / "calibrated" / "e1-brazilian-smoke.toml").is_file()


def test_budget_below_the_minimum_is_exit_2(tmp_path):
    toml = write_calibration(tmp_path / "c.toml", [("ucs-smoke", {"youngs_modulus_Pa": 2.0}),
                                                   ("brazilian-smoke", {"tensile_strength_Pa": 0.05})],
                             BOUNDS, {"name": "grainlearning", "budget": 13})
    proc = demcross("calibrate", toml, "--out", tmp_path / "out")
    assert proc.returncode == 2, proc.stderr
    # 2 runs per candidate x (1 + 2 x 3 samples)
    assert "method.budget = 13: below the grainlearning method's minimum of 14 runs" in proc.stderr
    assert "GrainLearning iterations of 3 samples" in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "out" / "runs").exists()
    assert minimum_budget("grainlearning", 2, 2) == 14
    toml = write_calibration(tmp_path / "ok.toml", [("ucs-smoke", {"youngs_modulus_Pa": 2.0})], BOUNDS,
                             {"name": "grainlearning", "budget": 7, "realisations": 1})
    assert load_plan(toml).method.name == "grainlearning"  # 1 x (1 + 2 x 3): the minimum itself is accepted


@pytest.mark.parametrize("n_parameters", [1, 2, 3, 5])
def test_every_budget_from_the_minimum_gives_two_iterations_within_it(n_parameters):
    for runs_per_candidate in (1, 2, 6):
        least = minimum_budget("grainlearning", n_parameters, runs_per_candidate)
        for budget in range(least, least + 200):
            left = budget // runs_per_candidate - 1  # after the scaling stage's candidate
            iterations, samples = iteration_plan(left, n_parameters)
            assert iterations >= 2 and samples >= samples_floor(n_parameters)
            assert (1 + iterations * samples) * runs_per_candidate <= budget


def test_the_iteration_plan_prefers_six_samples_per_iteration():
    assert iteration_plan(8, 1) == (2, 4)  # the round trip above: 18 runs, 2 per candidate, after the stage
    assert iteration_plan(14, 1) == (2, 7)  # not 4 x 3: a 3-sample ensemble collapsed (docs)
    assert iteration_plan(40, 2) == (4, 10)
    assert samples_floor(7) == 8 and iteration_plan(16, 7) == (2, 8)  # the minimum: 2 iterations of 8


def test_missing_grainlearning_is_input_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "grainlearning", None)  # import grainlearning raises ImportError
    with pytest.raises(InputError) as err:
        grainlearning_module()
    assert "pip install --no-deps grainlearning==2.0.5" in str(err.value)


def test_a_failed_sample_weighs_nothing_and_the_search_goes_on(tmp_path):
    # no stiffness: no scaling stage, the filter samples log10 dt on [0.002, 0.2] (first 0.002, 0.02, 0.0063);
    # at dt = 0.02 ucs-smoke's run fails on the reference (a failed candidate), dt = 0.002 gives the target E
    toml = write_calibration(tmp_path / "c.toml", [("ucs-smoke", {"youngs_modulus_Pa": 2.372917786383056})],
                             {"time.dt": (0.002, 0.2)}, {"name": "grainlearning", "budget": 7})
    result, status = calibrate(toml, tmp_path / "out")
    assert status == 0 and result["parameters"]["time.dt"] == pytest.approx(0.002, rel=1e-12)  # 10 ** log10
    info = result["grainlearning"]
    assert not info["scaling_stage"] and info["filtered"] == ["time.dt"] and info["stop"] == "tolerance met"
    (first,) = info["iterations"]
    table = pd.read_csv(tmp_path / "out" / "calibration.csv")
    assert "ok" in set(table["statuses"]) and set(table["statuses"]) - {"ok"}  # dt = 0.02: engine-failure
    failed = set(table.loc[table["statuses"] != "ok", "candidate"])
    weights = dict(zip(first["candidates"], first["weights"]))
    assert failed and all(weights[tag] == 0.0 for tag in failed)
    assert result["runs"] == 3 <= 7
