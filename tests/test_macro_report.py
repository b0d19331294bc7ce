"""The macro-property table of the comparison, the report and comparison.json, and `demcross show`.

The runs are real reference runs of `ucs-smoke` and `brazilian-smoke` made here: two realisations each,
one of the reference emulating ESyS-Particle's law, and one `ucs-smoke` cut short before its peak.
Relabelled copies of them test only how run.json is read (which oracle an engine is held to).
"""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from demcross.adapters import get_adapter
from demcross.response import produced_properties
from demcross.validation.compare import compare, load_runs
from demcross.validation.report import PEAK_NOT_REACHED, fmt, write_report
from helpers import demcross, run_dir_ok
from test_report import _relabel, _text

PERTURBED = ("--set", "specimen.perturbation=1e-9", "--set", "specimen.seed=1", "--set", "output.snapshots=[]")
SHORT_STEPS = 40  # ucs-smoke peaks at step 66


def _run(preset: str, out: Path, *extra: str) -> Path:
    return run_dir_ok(preset, out, *extra)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("runs")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("DEMCROSS_CACHE", str(tmp_path_factory.mktemp("cache")))
        emulate_esys = [a for k, v in get_adapter("esys").reference_emulation.items() for a in ("--set", f"{k}={v}")]
        return {
            "ucs0": _run("ucs-smoke", root / "ucs-r0"),
            "ucs1": _run("ucs-smoke", root / "ucs-r1", *PERTURBED),
            "ucs-emulation": _run("ucs-smoke", root / "ucs-emulation", *emulate_esys, "--set", "output.snapshots=[]"),
            "ucs-short": _run("ucs-smoke", root / "ucs-short", "--set", f"time.steps={SHORT_STEPS}",
                              "--set", "output.snapshots=[]"),
            "disc0": _run("brazilian-smoke", root / "disc-r0", "--set", "output.snapshots=[]"),
            "disc1": _run("brazilian-smoke", root / "disc-r1", *PERTURBED),
            "confined0": _run("confined-smoke", root / "confined-r0", "--set", "output.snapshots=[]"),
            "confined1": _run("confined-smoke", root / "confined-r1", *PERTURBED),
        }


def _response(run_dir: Path) -> dict:
    return json.loads((run_dir / "run.json").read_text())["response"]


def _documents(result, out: Path) -> tuple[str, str, dict]:
    report, summary = write_report(result, out)
    return _text(report.read_text()), summary.read_text(), json.loads((out / "comparison.json").read_text())


@pytest.mark.parametrize("case, dirs, shape, strength", [
    ("ucs", ("ucs0", "ucs1"), "cylinder", "youngs_modulus_Pa"),
    ("brazilian", ("disc0", "disc1"), "disc", "tensile_strength_Pa"),
])
def test_the_table_holds_each_engines_ensemble_of_its_run_json_responses(runs, tmp_path, case, dirs, shape, strength):
    loaded, _ = load_runs([runs[d] for d in dirs])
    (s,) = compare(loaded).scenarios
    assert (s.case, s.shape) == ("platens", shape)
    assert s.macro_properties == list(produced_properties("platens", shape))
    assert strength in s.macro_properties and len(s.macro_properties) == {"cylinder": 4, "disc": 3}[shape]

    text, md, saved = _documents(compare(loaded), tmp_path / "out")
    (ref,) = s.engines
    for p in s.macro_properties:
        values = [_response(runs[d])[p] for d in dirs]
        assert all(isinstance(v, float) for v in values), (p, values)  # both runs pass their peak
        v = ref.macro[p]
        assert v.values == values
        assert v.mean == pytest.approx(sum(values) / len(values), rel=1e-12)
        assert (v.low, v.high) == (min(values), max(values))
        assert v.low < v.high  # the perturbed realisation differs: the spread is not a copy of the mean
        assert v.peak_not_reached == 0 and v.difference is None  # the reference is its own oracle
        for shown in (fmt(v.mean), fmt(v.high - v.low)):
            assert shown in text, (p, shown)
            assert shown in md, (p, shown)
        assert saved[s.name]["macro"]["properties"][p]["reference"]["values"] == values
    assert saved[s.name]["macro"]["spread"] == "min-max over realisations"
    assert "Macro properties (platens on a " + shape + ")" in text and "Macro properties (platens on a " in md


def test_each_engine_is_held_to_its_oracles_mean(runs, tmp_path):
    # an "esys" run (here a copy of the paper's law's second realisation) is held to reference~esys
    esys = _relabel(runs["ucs1"], tmp_path / "esys", name="esys", emulates=None)
    loaded, _ = load_runs([runs["ucs0"], runs["ucs1"], runs["ucs-emulation"], esys])
    result = compare(loaded)
    (s,) = result.scenarios
    text, md, saved = _documents(result, tmp_path / "out")
    paper = {p: np.mean([_response(runs[d])[p] for d in ("ucs0", "ucs1")]) for p in s.macro_properties}
    for p in s.macro_properties:
        emulated, held = _response(runs["ucs-emulation"])[p], _response(runs["ucs1"])[p]
        e = s.engine("esys").macro[p]
        assert s.engine("esys").oracle == "reference~esys"
        assert e.oracle_mean == emulated and e.difference == pytest.approx(held - emulated, rel=1e-12, abs=1e-300)
        assert e.relative_difference == pytest.approx((held - emulated) / abs(emulated), rel=1e-12, abs=1e-300)
        law = s.engine("reference~esys").macro[p]
        assert law.difference is None  # its own oracle
        assert law.law_deviation == pytest.approx((emulated - paper[p]) / abs(paper[p]), rel=1e-9)
        assert saved[s.name]["macro"]["properties"][p]["esys"]["difference"] == e.difference
    deviation = s.engine("reference~esys").macro["peak_stress_Pa"].law_deviation
    assert deviation != 0  # another law: the table must see it
    for doc in (text, md):
        assert fmt(100 * deviation) + " %" in doc
        assert fmt(s.engine("esys").macro["peak_stress_Pa"].difference) in doc


def test_a_run_that_ends_before_its_peak_shows_so(runs, tmp_path):
    assert _response(runs["ucs-short"])["peak_reached"] is False
    loaded, _ = load_runs([runs["ucs-short"]])
    (s,) = compare(loaded).scenarios
    text, md, saved = _documents(compare(loaded), tmp_path / "alone")
    v = s.engines[0].macro["peak_stress_Pa"]
    assert (v.mean, v.values, v.peak_not_reached) == (None, [None], 1)
    assert saved[s.name]["macro"]["properties"]["peak_stress_Pa"]["reference"]["mean"] is None
    # the peak's properties are null; E and Poisson's ratio come from the loading so far (fit_window)
    assert _response(runs["ucs-short"])["fit_window"]["basis"] == "loading"
    assert s.engines[0].macro["youngs_modulus_Pa"].mean == _response(runs["ucs-short"])["youngs_modulus_Pa"] > 0
    for doc in (text, md):
        assert doc.count(f"null: {PEAK_NOT_REACHED}") == 2  # peak_stress_Pa, strain_at_peak

    # with a realisation that passes its peak: counted, left out of the mean
    loaded, _ = load_runs([runs["ucs0"], runs["ucs-short"]])
    (s,) = compare(loaded).scenarios
    text, md, _ = _documents(compare(loaded), tmp_path / "mixed")
    v = s.engines[0].macro["peak_stress_Pa"]
    peak = _response(runs["ucs0"])["peak_stress_Pa"]
    assert (v.mean, v.low, v.high, v.peak_not_reached) == (peak, peak, peak, 1)
    for doc in (text, md):
        assert f"1 of 2 (1 {PEAK_NOT_REACHED})" in doc and fmt(peak) in doc


def test_the_curves_figure_gains_the_stress_strain_panel_and_no_more_pictures(runs, tmp_path):
    import matplotlib.image

    loaded, _ = load_runs([runs["ucs0"], runs["ucs1"]])
    report, _ = write_report(compare(loaded), tmp_path / "out")
    snapshots = json.loads((runs["ucs0"] / "run.json").read_text())["scenario"]["output"]["snapshots"]
    # the failure section's three (its curves, the fragment masses, the cracks) are its own, not the panel's
    assert len(re.findall(r'<img src="data:image/png', report.read_text())) == 1 + len(snapshots) + 3
    height, width = matplotlib.image.imread(tmp_path / "out" / "figures" / "ucs-smoke-curves.png").shape[:2]
    assert height > 0.5 * width  # two rows: the forces above, the stress-strain curves below


def test_the_stress_strain_panel_shows_the_confined_lateral_stress(runs, tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from demcross.validation.report import curve_style, plot_stress_strain

    loaded, _ = load_runs([runs["confined0"], runs["confined1"]])
    (s,) = compare(loaded).scenarios
    c = s.engines[0].stress_strain
    tables = [pd.read_parquet(runs[d] / "response.parquet") for d in ("confined0", "confined1")]
    assert c.base_lateral == tables[0]["lateral_stress_Pa"].tolist() and max(c.base_lateral) > 0
    np.testing.assert_array_equal(c.lateral_low, np.minimum(*(t["lateral_stress_Pa"] for t in tables)))
    np.testing.assert_array_equal(c.lateral_high, np.maximum(*(t["lateral_stress_Pa"] for t in tables)))
    fig, ax = plt.subplots()
    plot_stress_strain(s, {e.label: curve_style(i) for i, e in enumerate(s.engines)}, ax)
    drawn = {line.get_label(): line for line in ax.get_lines()}
    assert drawn["reference, lateral stress"].get_ydata().tolist() == c.base_lateral
    assert "lateral" in ax.get_ylabel() and "lateral stress" in ax.get_title()
    plt.close(fig)
    # under platens there is no lateral curve
    loaded, _ = load_runs([runs["ucs0"]])
    (s,) = compare(loaded).scenarios
    assert s.engines[0].stress_strain.base_lateral is None
    fig, ax = plt.subplots()
    plot_stress_strain(s, {e.label: curve_style(i) for i, e in enumerate(s.engines)}, ax)
    assert not any("lateral" in line.get_label() for line in ax.get_lines()) and "lateral" not in ax.get_ylabel()
    plt.close(fig)
    report, _ = write_report(compare(load_runs([runs["confined0"], runs["confined1"]])[0]), tmp_path / "out")
    assert (tmp_path / "out" / "figures" / "confined-smoke-curves.png").stat().st_size > 0


def test_show_prints_every_column_with_its_value(runs):
    shown = demcross("show", runs["ucs0"])
    assert shown.returncode == 0, shown.stderr[-2000:]
    header = next(line for line in shown.stdout.splitlines() if line.split()[:2] == ["step", "time_s"])
    from demcross import dataset

    df = dataset.read(runs["ucs0"])
    assert set(df.columns) | {"axial_strain", "axial_stress_Pa"} <= set(header.split())
    energy = float(df["kinetic_energy_J"].iloc[max(1, len(df) // 10)])  # the second row shown
    assert 0 < energy < 1e-6  # small enough that fixed decimals print 0.0
    assert f"{energy:.6g}" in shown.stdout


def test_a_damaged_response_is_refused_naming_the_file_and_so_is_a_damaged_run_json_response(runs, tmp_path):
    damaged = tmp_path / "damaged"
    shutil.copytree(runs["ucs0"], damaged)
    (damaged / "response.parquet").write_bytes(b"PAR1 not really")
    proc = demcross("compare", runs["ucs0"], damaged, "--out", tmp_path / "cmp")
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert "response.parquet: not readable as Parquet" in proc.stderr and "Traceback" not in proc.stderr

    odd = _relabel(runs["ucs1"], tmp_path / "odd", name="odd")
    meta = json.loads((odd / "run.json").read_text())
    meta["response"].update(peak_stress_Pa="high", strain_at_peak=[1])
    (odd / "run.json").write_text(json.dumps(meta))
    proc = demcross("compare", runs["ucs0"], odd, "--out", tmp_path / "cmp-odd")  # RunRecord's Response reads it
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr[-2000:]
    assert "response.peak_stress_Pa = 'high'" in proc.stderr, proc.stderr[-2000:]

    meta["response"].update(peak_stress_Pa=float("nan"), strain_at_peak=None)  # a number, but none to average
    (odd / "run.json").write_text(json.dumps(meta))
    loaded, _ = load_runs([runs["ucs0"], odd])
    (s,) = compare(loaded).scenarios
    assert s.engine("odd").macro["peak_stress_Pa"].values == [None]
    assert s.engine("odd").macro["strain_at_peak"].mean is None
    assert s.engine("odd").macro["peak_stress_Pa"].peak_not_reached == 0  # its run.json says it reached it
