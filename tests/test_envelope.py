"""Strength envelopes (demcross/envelope.py): the fits against their closed forms, their uncertainties."""

import math
import re
from pathlib import Path

import numpy as np
import pytest

from demcross.envelope import Point, fit_envelope, hoek_brown, hoek_brown_sigma1, mohr_coulomb


def mohr_coulomb_sigma1(sigma3, cohesion, phi_deg):
    """sigma_1 at failure on the Mohr-Coulomb line tau = c + sigma tan(phi), written from the Mohr circle
    touching it (not from the fit's own formula): centre p, radius t with t = c cos phi + p sin phi."""
    phi = math.radians(phi_deg)
    s3 = np.asarray(sigma3, float)
    # p - t = sigma3 and t = c cos(phi) + p sin(phi)  =>  t = (c cos(phi) + sigma3 sin(phi)) / (1 - sin(phi))
    t = (cohesion * math.cos(phi) + s3 * math.sin(phi)) / (1 - math.sin(phi))
    return s3 + 2 * t


def write_finished_run(run: Path, response: dict) -> None:
    """A finished run's run.json written by hand through RunRecord (parsing tests: no engine ran)."""
    from demcross.records import RunRecord

    RunRecord.of({"status": "ok", "scenario": {"name": "by-hand"}, "specimen": {"hash": "none"},
                  "engine": {"name": "reference"},
                  "response": {"case": "triaxial", "shape": "cylinder", "geometry": {}, **response}}).write(run)


@pytest.mark.parametrize("cohesion, phi", [(30e6, 45.0), (5e6, 20.0), (1e8, 60.0), (2e6, 0.0)])
def test_mohr_coulomb_recovers_a_known_cohesion_and_friction_angle(cohesion, phi):
    s3 = np.array([2e6, 10e6, 25e6, 40e6])
    fit = mohr_coulomb(s3, mohr_coulomb_sigma1(s3, cohesion, phi))
    assert fit["cohesion_Pa"] == pytest.approx(cohesion, rel=1e-10)
    assert fit["friction_angle_deg"] == pytest.approx(phi, rel=1e-10, abs=1e-9)
    # the unconfined strength of the same line: 2 c cos(phi) / (1 - sin(phi))
    ucs = 2 * cohesion * math.cos(math.radians(phi)) / (1 - math.sin(math.radians(phi)))
    assert fit["ucs_Pa"] == pytest.approx(ucs, rel=1e-10)
    assert fit["standard_error"]["cohesion_Pa"] == pytest.approx(0, abs=1e-6 * cohesion)


def test_two_points_give_the_line_through_them_and_no_standard_error():
    fit = mohr_coulomb([1e6, 3e6], [10e6, 16e6])
    assert fit["slope"] == pytest.approx(3.0) and fit["ucs_Pa"] == pytest.approx(7e6)
    assert fit["friction_angle_deg"] == pytest.approx(30.0)  # q = 3 <=> sin(phi) = 1/2
    assert all(v is None for v in fit["standard_error"].values())


def test_a_slope_below_zero_has_no_friction_angle():
    fit = mohr_coulomb([1e6, 3e6], [10e6, 8e6])
    assert fit["slope"] < 0 and fit["friction_angle_deg"] is None and fit["cohesion_Pa"] is None


def test_one_confinement_is_not_an_envelope():
    with pytest.raises(ValueError, match="two different confinements"):
        mohr_coulomb([5e6, 5e6], [50e6, 52e6])


@pytest.mark.parametrize("sigma_ci, m_i", [(200e6, 28.0), (50e6, 7.0)])
def test_hoek_brown_recovers_a_known_sigma_ci_and_m_i(sigma_ci, m_i):
    s3 = np.array([0.0, 5e6, 20e6, 60e6])
    fit = hoek_brown(s3, hoek_brown_sigma1(s3, sigma_ci, m_i))
    assert fit["sigma_ci_Pa"] == pytest.approx(sigma_ci, rel=1e-10)
    assert fit["m_i"] == pytest.approx(m_i, rel=1e-10)
    # Lac du Bonnet's m_i = 28, sigma_ci = 200 MPa at 60 MPa: sigma_1 = 60 + 200 sqrt(28 * 0.3 + 1) = 673 MPa
    if m_i == 28.0:
        assert hoek_brown_sigma1([60e6], sigma_ci, m_i)[0] == pytest.approx(60e6 + 200e6 * math.sqrt(9.4))


def test_hoek_brown_without_a_positive_intercept_is_no_fit():
    # (s1 - s3)^2 falling to a negative intercept: strength growing faster than any intact envelope
    fit = hoek_brown([10e6, 20e6], [20e6, 60e6])
    assert fit["sigma_ci_Pa"] is None and "intercept" in fit["why_none"]


def test_the_standard_errors_are_the_scatter_of_repeated_fits():
    """The carried covariance predicts how fitted c, phi, sigma_ci, m_i scatter over noisy repetitions of the
    same campaign (delta method: right to first order, so to ~10 % at 1 % noise)."""
    rng = np.random.default_rng(7)
    s3 = np.array([5e6, 10e6, 20e6, 30e6, 40e6, 60e6])
    exact = mohr_coulomb_sigma1(s3, 25e6, 40.0)
    noise = 0.01 * exact.mean()
    fits = [mohr_coulomb(s3, exact + rng.normal(0, noise, len(s3))) for _ in range(800)]
    # each fit's own model: Hoek-Brown fitted to Mohr-Coulomb peaks would count its misfit as noise
    exact_hb = hoek_brown_sigma1(s3, 150e6, 20.0)
    hbs = [hoek_brown(s3, exact_hb + rng.normal(0, 0.01 * exact_hb.mean(), len(s3))) for _ in range(800)]
    for name in ("cohesion_Pa", "friction_angle_deg"):
        observed = np.std([f[name] for f in fits])
        predicted = np.sqrt(np.mean([f["standard_error"][name] ** 2 for f in fits]))
        assert predicted == pytest.approx(observed, rel=0.1), name
    for name in ("sigma_ci_Pa", "m_i"):
        observed = np.std([f[name] for f in hbs])
        predicted = np.sqrt(np.mean([f["standard_error"][name] ** 2 for f in hbs]))
        assert predicted == pytest.approx(observed, rel=0.1), name


def test_the_ensemble_spread_is_that_of_each_realisations_own_fit():
    s3 = [5e6, 20e6, 40e6]
    lines = {0: (30e6, 45.0), 1: (32e6, 44.0), 2: (29e6, 46.5)}
    points = [Point(c, c, float(mohr_coulomb_sigma1([c], *cp)[0]), real) for real, cp in lines.items() for c in s3]
    # realisation 3 reached one peak only: it has no envelope of its own, its point still counts in the pooled fit
    points.append(Point(5e6, 5.1e6, 120e6, 3))
    fit = fit_envelope(points)["mohr_coulomb"]
    assert set(fit["per_realisation"]) == {"0", "1", "2"}
    assert fit["ensemble_spread"]["cohesion_Pa"] == pytest.approx(np.std([30e6, 32e6, 29e6], ddof=1), rel=1e-9)
    assert fit["ensemble_spread"]["friction_angle_deg"] == pytest.approx(np.std([45.0, 44.0, 46.5], ddof=1), rel=1e-9)
    assert fit["points"] == 10


def test_one_realisation_has_no_ensemble_spread():
    points = [Point(c, c, 3 * c + 1e7, 0) for c in (1e6, 2e6, 4e6)]
    fit = fit_envelope(points)
    assert fit["mohr_coulomb"]["ensemble_spread"]["cohesion_Pa"] is None
    assert fit["mohr_coulomb"]["friction_angle_deg"] == pytest.approx(30.0)


# ----------------------------------------------------------------------------- `demcross envelope`

def write_campaign(path, **fields) -> "Path":
    from helpers import toml_value

    fields = {"scenario": "pbm-envelope-smoke", "confining_stress_Pa": [5e6, 4e7], **fields}
    path.write_text("".join(f"{k} = {toml_value(v)}\n" for k, v in fields.items()))
    return path


@pytest.mark.parametrize("fields, expected", [
    ({"confining_stress_Pa": [5e6]}, "confining_stress_Pa"),
    ({"confining_stress_Pa": [5e6, -1e6]}, "must be > 0"),
    ({"confining_stress_Pa": [5e6, 5e6]}, "given twice"),
    ({"realisations": 0}, "realisations"),
    ({"colour": "red"}, "colour"),
    ({"scenario": "pbm-smoke"}, "loading.case = 'platens' on a box does not give deviatoric_peak_Pa"),
    ({"scenario": "no-such-preset"}, "scenario = 'no-such-preset'"),
    ({"confining_stress_Pa": [5e6, float("inf")]}, "confining_stress_Pa"),
    ({"set": ["novalue"]}, "set = 'novalue': --set 'novalue': expected key.path=value"),
    ({"set": ["law.no_such_field=1.0"]}, "no_such_field"),
    ({"set": ["loading.case=\"platens\""]}, "does not give deviatoric_peak_Pa"),
])
def test_a_bad_campaign_is_refused_naming_the_field(tmp_path, fields, expected):
    from demcross.envelope import load_campaign
    from demcross.errors import InputError

    with pytest.raises(InputError, match=re.escape(expected)):
        load_campaign(write_campaign(tmp_path / "c.toml", **fields))


def test_an_engine_without_servo_walls_is_refused_before_any_run(tmp_path, monkeypatch):
    """Every engine has servo walls now: an adapter declaring none (the refusal's input) stands in for the
    next engine, in process (the command's exit 2 for an InputError is tested throughout)."""
    import demcross.registry
    from demcross.adapters.reference import ReferenceAdapter
    from demcross.envelope import load_campaign
    from demcross.errors import InputError

    class PlatensOnly(ReferenceAdapter):
        name = "reference"
        boundary_parts = {}

    monkeypatch.setattr(demcross.registry, "get_adapter", lambda name: PlatensOnly())
    with pytest.raises(InputError, match="--engine 'reference': it cannot run loading.case = 'triaxial'.*servo_walls"):
        load_campaign(write_campaign(tmp_path / "c.toml"), "reference")
    assert not (tmp_path / "runs").exists()


def test_the_envelope_of_the_reference_from_one_command(tmp_path):
    """Two confinements of a scenario file (its copy runs in the pipeline folder) and its unconfined (UCS) run:
    each run's peak is a point, sigma_1 at the peak rises with confinement, the fits are those of the points,
    the report is written; the same command again reuses the runs."""
    import json

    from helpers import demcross

    (tmp_path / "scenario.toml").write_text(
        (Path(__file__).parents[1] / "demcross" / "presets" / "pbm-envelope-smoke.toml").read_text())
    campaign = write_campaign(tmp_path / "c.toml", scenario="scenario.toml", unconfined=True)
    proc = demcross("envelope", campaign, "--out", tmp_path / "o", "--cores", "1")
    assert proc.returncode == 0, proc.stderr
    out = tmp_path / "o"
    result = json.loads((out / "envelope.json").read_text())
    assert result["points"] == 3 and [r["status"] for r in result["runs"]] == ["ok", "ok", "ok"]
    metas = [json.loads((out / r["run"] / "run.json").read_text()) for r in result["runs"]]
    assert [m["scenario"]["loading"]["case"] for m in metas] == ["platens", "triaxial", "triaxial"]
    responses = [m["response"] for m in metas]
    s3 = [0.0] + [r["confining_stress_held_Pa"] for r in responses[1:]]
    s1 = [r["peak_stress_Pa"] for r in responses]
    assert [r["confining_stress_Pa"] for r in responses[1:]] == [5e6, 4e7]
    assert all(abs(h / t - 1) < 0.1 for h, t in zip(s3[1:], (5e6, 4e7)))  # the servo held it (lag at 1 m/s: < 10 %)
    assert s1[0] < s1[1] < s1[2]  # the peak strength rises with confinement
    mc, expected = result["mohr_coulomb"], mohr_coulomb(s3, s1)
    for name in ("ucs_Pa", "slope", "cohesion_Pa", "friction_angle_deg"):
        assert mc[name] == pytest.approx(expected[name], rel=1e-9, abs=1e-9), name
    assert mc["standard_error"]["cohesion_Pa"] > 0  # three points: a scatter about the line
    assert result["hoek_brown"]["sigma_ci_Pa"] is None or result["hoek_brown"]["sigma_ci_Pa"] > 0
    assert '<img src="data:image/png;base64,' in (out / "report.html").read_text()
    assert len((out / "envelope.csv").read_text().splitlines()) == 4
    stamps = [(out / r["run"] / "run.json").stat().st_mtime_ns for r in result["runs"]]
    proc = demcross("envelope", campaign, "--out", out, "--cores", "1")
    assert proc.returncode == 0, proc.stderr
    assert [(out / r["run"] / "run.json").stat().st_mtime_ns for r in result["runs"]] == stamps


def test_a_run_that_hardens_past_its_first_peak_gives_no_point(tmp_path):
    """run.json and response.csv written by hand (parsing only): the response's first-fall peak is not the
    strength of a run whose deviatoric stress later rises above it."""
    from demcross.envelope import Campaign, CampaignSpec, run_points

    spec = CampaignSpec(scenario="pbm-envelope-smoke", confining_stress_Pa=[1e6, 2e6])
    campaign = Campaign(spec, "pbm-envelope-smoke", "pbm-envelope-smoke", None, "reference")
    curves = {1e6: [0.0, 5e6, 9e6, 6e6, 4e6], 2e6: [0.0, 1e6, 0.5e6, 3e6, 7e6]}
    for s3, dev in curves.items():
        run = tmp_path / f"runs/pbm-envelope-smoke/{campaign.label(s3)}/r0"
        run.mkdir(parents=True)
        peak = 2 if s3 == 1e6 else 1
        write_finished_run(run, {"peak_reached": True, "peak_step": peak * 10, "peak_stress_Pa": dev[peak] + s3,
                                 "deviatoric_peak_Pa": dev[peak], "confining_stress_held_Pa": s3})
        (run / "response.csv").write_text("step,deviatoric_stress_Pa\n" + "".join(
            f"{10 * i},{d!r}\n" for i, d in enumerate(dev)))
    rows, points = run_points(tmp_path, campaign)
    assert [p.confining_stress_Pa for p in points] == [1e6]
    assert "rose past the peak found at step 10" in rows[1]["why_no_point"] and "7e+06 Pa" in rows[1]["why_no_point"]


def test_the_campaigns_overrides_reach_every_run_and_a_scenario_file_is_named_by_its_content(tmp_path):
    from demcross.envelope import load_campaign

    campaign = load_campaign(write_campaign(tmp_path / "c.toml", set=["law.bond_friction_angle=30.0"]))
    assert campaign.run_table()["sigma3-40000000.0Pa"]["overrides"] == {"law.bond_friction_angle": "30.0",
                                                                        "loading.confining_stress": "40000000.0"}
    close = load_campaign(write_campaign(tmp_path / "c.toml", confining_stress_Pa=[1.0000001e7, 1.0000002e7]))
    assert len(close.run_table()) == 2  # one folder each, however close
    preset = (Path(__file__).parents[1] / "demcross" / "presets" / "pbm-envelope-smoke.toml").read_text()
    (tmp_path / "s.toml").write_text(preset)
    first = load_campaign(write_campaign(tmp_path / "c.toml", scenario="s.toml")).scenario
    (tmp_path / "s.toml").write_text(preset.replace("steps = 1300", "steps = 1400"))
    second = load_campaign(write_campaign(tmp_path / "c.toml", scenario="s.toml")).scenario
    assert first.startswith("scenario-s-") and first.endswith(".toml") and second != first


def test_the_report_writes_every_value_as_text(tmp_path):
    from demcross.envelope import report_html

    runs = [{"confining_stress_Pa": s, "realisation": 0, "status": "ok", "run": f"runs/x/{s}/r0",
             "confining_stress_held_Pa": s, "peak_stress_Pa": 3 * s + 1e7, "deviatoric_peak_Pa": 2 * s + 1e7,
             "strain_at_peak": 0.006, "confining_stress_deviation": 0.01, "youngs_modulus_Pa": 1.5e10,
             "poissons_ratio": 0.2} for s in (1e6, 2e6, 4e6)]
    runs.append({**runs[0], "realisation": 1, "status": "failed", "why_no_point": "<script>alert(1)</script>"})
    points = [Point(r["confining_stress_Pa"], r["confining_stress_held_Pa"], r["peak_stress_Pa"], 0) for r in runs[:3]]
    result = {"scenario": "<b>mine</b>", "engine": "reference", "set": ["law.friction=0.3"], "perturbation": 1e-7,
              "realisations": 2, "confining_stress_Pa": [1e6, 2e6, 4e6],
              "runs": runs, "points": 3, **fit_envelope(points)}
    # an unconfined (platens) run's table has no stage and no deviatoric column; a triaxial one has both
    (tmp_path / runs[0]["run"]).mkdir(parents=True)
    (tmp_path / runs[0]["run"] / "response.csv").write_text("step,axial_strain,axial_stress_Pa\n0,0,0\n10,0.001,1e7\n")
    (tmp_path / runs[1]["run"]).mkdir(parents=True)
    (tmp_path / runs[1]["run"] / "response.csv").write_text(
        "step,axial_strain,deviatoric_stress_Pa,stage\n0,0,0,consolidation\n10,0.001,1e7,axial\n")
    (tmp_path / runs[2]["run"]).mkdir(parents=True)
    (tmp_path / runs[2]["run"] / "response.csv").write_text("not,a table we know\n\x00\n")  # left out, no traceback
    page = report_html(result, tmp_path)
    assert "<script>" not in page and "&lt;script&gt;" in page and "&lt;b&gt;mine&lt;/b&gt;" in page
    assert "<td>30</td>" in page  # phi of sigma_1 = 3 sigma_3 + c': q = 3
    assert "<code>law.friction=0.3</code>" in page and "displaced by 1e-07 m" in page


def test_the_peaks_of_a_known_envelope_are_what_the_fit_recovers():
    """demcross.envelope.mohr_coulomb_sigma1 (the targets of a calibration to c, phi) against the Mohr-circle
    construction of this file, and back through the fit."""
    from demcross.envelope import mohr_coulomb_sigma1 as sigma1

    s3 = np.array([0.0, 5e6, 40e6])
    np.testing.assert_allclose(sigma1(s3, 30e6, 50.0), mohr_coulomb_sigma1(s3, 30e6, 50.0), rtol=1e-13)
    fit = mohr_coulomb(s3, sigma1(s3, 30e6, 50.0))
    assert fit["cohesion_Pa"] == pytest.approx(30e6, rel=1e-10) and fit["friction_angle_deg"] == pytest.approx(50.0)


def test_the_unconfined_point_is_the_scenario_as_a_ucs_test(tmp_path):
    from demcross.envelope import UNCONFINED_LABEL, load_campaign, run_points
    from demcross.scenario import validate

    campaign = load_campaign(write_campaign(tmp_path / "c.toml", unconfined=True, set=["law.friction=0.3"]))
    ucs = validate(campaign.unconfined_raw)
    assert ucs.loading.case == "platens" and ucs.loading.confining_stress is None
    assert ucs.loading.consolidation_steps is None and ucs.law.friction == 0.5  # `set` is applied by the run
    config = campaign.config()
    assert config["runs"][UNCONFINED_LABEL]["overrides"] == {"law.friction": "0.3"}
    assert config["confinements"] == ["sigma3-5000000.0Pa", "sigma3-40000000.0Pa"]
    first = campaign.run_folders()[0]
    assert first[:2] == (0.0, 0) and first[2].startswith(f"runs/{campaign.unconfined}/{UNCONFINED_LABEL}/")
    run = tmp_path / first[2]
    run.mkdir(parents=True)
    write_finished_run(run, {"peak_reached": True, "peak_step": 500, "peak_stress_Pa": 9e7, "case": "platens"})
    rows, points = run_points(tmp_path, campaign)
    assert points == [Point(0.0, 0.0, 9e7, 0)] and rows[0]["deviatoric_peak_Pa"] == 9e7
    assert all(r["status"] == "missing" for r in rows[1:])
    with pytest.raises(Exception, match="unconfined"):
        load_campaign(write_campaign(tmp_path / "c.toml", unconfined="yes"))
