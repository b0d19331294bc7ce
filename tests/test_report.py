"""The comparison result, computed once from run directories, and the report rendered from it.

The runs are real reference runs of `smoke` made here: two realisations of the paper's law and one of
the reference emulating ESyS-Particle's law. Relabelled copies of them test only how run.json is read
(which oracle an engine is held to), never an engine.
"""

from __future__ import annotations

import json
import re
import shutil
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from demcross.validation.compare import QUANTITIES, compare, load_runs
from demcross.validation.report import fmt, write_report
from helpers import demcross, emulating, own_cache, run_dir_ok


def _run(out: Path, *extra: str) -> Path:
    return run_dir_ok("smoke", out, *extra)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("runs")
    with own_cache(tmp_path_factory):
        emulate_esys = emulating("esys")
        return {
            "r0": _run(root / "reference-r0"),
            "r1": _run(root / "reference-r1", "--set", "specimen.perturbation=1e-9", "--set", "specimen.seed=1",
                       "--set", "output.snapshots=[]"),
            "emulation": _run(root / "emulation-r0", *emulate_esys),
        }


def _relabel(src: Path, dst: Path, **engine) -> Path:
    """A copy of a run whose run.json names another engine (tests how run.json is read, nothing else)."""
    shutil.copytree(src, dst)
    meta = json.loads((dst / "run.json").read_text())
    meta["engine"].update(engine)
    (dst / "run.json").write_text(json.dumps(meta))
    return dst


def _first_break(run_dir: Path) -> int:
    d = pd.read_parquet(run_dir / "dataset.parquet")
    return int(d["step"][d["bonds_intact"] < d["bonds_intact"].iloc[0]].iloc[0])


def _relative_difference_before(a: Path, b: Path, split: int, q: str = "top_force_N") -> float:
    da, db = (pd.read_parquet(p / "dataset.parquet").set_index("step")[q] for p in (a, b))
    da, db = da[da.index < split], db[db.index < split]
    return float(np.abs(da - db).max() / np.abs(db).max())


def _text(html: str) -> str:
    class Text(HTMLParser):
        parts: list[str] = []

        def handle_data(self, data):
            self.parts.append(data)

    parser = Text()
    parser.parts = []
    parser.feed(html)
    return " ".join(parser.parts)


def test_the_comparison_holds_the_runs_numbers_and_both_documents_show_them(runs, tmp_path):
    loaded, failed = load_runs([runs["r0"], runs["r1"], runs["emulation"]])
    result = compare(loaded, failed)
    assert result.ok and result.failed == []
    (smoke,) = result.scenarios
    assert smoke.name == "smoke"
    split = min(_first_break(p) for p in runs.values())
    assert smoke.split_step == split
    assert smoke.labels == ["reference", "reference~esys"]

    ref, emulation = smoke.engine("reference"), smoke.engine("reference~esys")
    assert (ref.engine, ref.emulates, ref.oracle, ref.runs) == ("reference", None, "reference", 2)
    assert (emulation.engine, emulation.emulates, emulation.oracle, emulation.runs) == ("reference", "esys",
                                                                                     "reference~esys", 1)
    assert all(ref.pre[q] == 0 for q in QUANTITIES)
    deviation = _relative_difference_before(runs["emulation"], runs["r0"], split)
    assert deviation > 0  # the emulated law is another law: the metric must see it
    assert emulation.law_deviation["top_force_N"] == pytest.approx(deviation, rel=1e-12)
    assert "top_force_N" not in ref.law_deviation
    # the paper's law and the emulated one are each their own oracle: no band to leave, nothing flagged
    assert ref.post["top_force_N"] is None and smoke.flags == []

    timings = [json.loads((runs[k] / "run.json").read_text())["timings_s"] for k in ("r0", "r1")]
    assert ref.timings_s["solve"] == pytest.approx(np.mean([t["solve"] for t in timings]))
    curve = ref.curves["bonds_intact"]
    r0 = pd.read_parquet(runs["r0"] / "dataset.parquet")
    assert curve.realisations == 2 and curve.base == [float(v) for v in r0["bonds_intact"]]
    snapshot_steps = json.loads((runs["r0"] / "run.json").read_text())["scenario"]["output"]["snapshots"]
    assert [s for s, _ in ref.snapshots] == snapshot_steps and emulation.snapshots == []

    report, summary = write_report(result, tmp_path / "out", title="report test")
    page, md = report.read_text(), summary.read_text()
    text = _text(page)
    for shown in (fmt(deviation), fmt(ref.timings_s["solve"]), f"step {split}", "reference~esys"):
        assert shown in text, shown
        assert shown in md, shown
    assert "No engine flagged." in text and "No engine flagged." in md
    # self-contained: every picture inlined, one per snapshot of the unperturbed run, plus the curves
    sources = re.findall(r'<img src="([^"]+)"', page)
    assert sources and all(s.startswith("data:image/png;base64,") for s in sources)
    # ... and the failure section's: its curves, the fragment masses, the reference's cracks (an emulation
    # has no pictures)
    assert len(sources) == 1 + len(snapshot_steps) + 3
    assert "bonds broken per sphere" in text
    assert json.loads((tmp_path / "out" / "comparison.json").read_text()) == json.loads(
        json.dumps(result.as_json(), default=float))


def test_an_engine_is_held_to_the_reference_emulating_its_law_from_run_json(runs, tmp_path):
    # an "esys" run (here a copy of the emulation's numbers) is held to reference~esys, found from the data
    held = _relabel(runs["emulation"], tmp_path / "esys", name="esys", emulates=None)
    # the run.json contract: the emulation named in engine.emulates, whatever the resolved scenario says
    declared = _relabel(runs["emulation"], tmp_path / "declared", emulates="esys")
    meta = json.loads((declared / "run.json").read_text())
    del meta["scenario"]["engines"]
    (declared / "run.json").write_text(json.dumps(meta))
    # a name with a `~` in it is only a name: nobody parses it
    tilde = _relabel(runs["r0"], tmp_path / "tilde", name="odd~esys")

    loaded, _ = load_runs([runs["r0"], declared, held, tilde])
    (smoke,) = compare(loaded).scenarios
    assert smoke.engine("reference~esys").emulates == "esys"
    assert smoke.engine("esys").oracle == "reference~esys"
    assert smoke.engine("esys").pre["top_force_N"] == 0  # the same numbers as its oracle
    assert smoke.engine("esys").law_deviation["top_force_N"] > 0
    odd = smoke.engine("odd~esys")
    assert (odd.engine, odd.emulates, odd.oracle) == ("odd~esys", None, "reference")


def test_the_failure_section_holds_each_engines_events_fragments_and_narrative(runs, tmp_path):
    from demcross import events, fragments
    from demcross.validation.milestones import failure_numbers

    # relabelled copies (the reading only): an exact engine with the reference's own numbers, and one with
    # the emulated law's, whose events part from the reference's
    same = _relabel(runs["r0"], tmp_path / "same", name="liggghts")
    other = _relabel(runs["emulation"], tmp_path / "other", name="yade", emulates=None)
    loaded, _ = load_runs([runs["r0"], runs["r1"], same, other])
    (smoke,) = compare(loaded).scenarios
    ref, lig, yade = smoke.engine("reference"), smoke.engine("liggghts"), smoke.engine("yade")
    ev0, ev1, other_events = events.read(runs["r0"]), events.read(runs["r1"]), events.read(runs["emulation"])
    assert ref.failure.agreement is None and ref.failure.events == len(ev0)
    assert lig.failure.agreement["split_step"] is None and lig.failure.agreement["identical_events"] == len(ev0)
    expected = events.divergence(ev0, other_events)
    assert yade.failure.agreement == expected and expected["split_step"] is not None
    # cumulative breaks by mode from the events, the fragment columns from the dataset, banded
    r0 = pd.read_parquet(runs["r0"] / "dataset.parquet")
    tension = ref.failure.curves["breaks_tension"]
    assert tension.base == events.cumulative(ev0, r0["step"], "tension").astype(float).tolist()
    assert ref.failure.curves["fragments"].base == r0["fragments"].astype(float).tolist()
    assert tension.realisations == 2 and tension.high[-1] >= tension.low[-1]
    numbers = [failure_numbers(pd.read_parquet(runs[k] / "dataset.parquet"), events.read(runs[k])) for k in ("r0", "r1")]
    first = ref.failure.narrative["first_break_step"]
    assert first.values == [numbers[0]["first_break_step"], numbers[1]["first_break_step"]] == [int(ev0["step"].min()),
                                                                                                int(ev1["step"].min())]
    # the final fragment masses: every sphere's mass, the unperturbed run's first
    final = ref.failure.final_masses[0]
    meta = json.loads((runs["r0"] / "run.json").read_text())
    assert len(final) == meta["fragments"]["fragments_at_end"] and sorted(final, reverse=True) == final
    assert fragments.read(runs["r0"]).query("step == 400")["mass_kg"].tolist() == pytest.approx(final, rel=1e-12)
    report, summary = write_report(compare(loaded), tmp_path / "out")
    text, md = _text(report.read_text()), summary.read_text()
    for shown in ("Failure: break events and fragments", "never: every event identical",
                  f"step {expected['split_step']}", "first step where the largest fragment holds less than 50 %"):
        assert shown in text, shown
    assert "never: every event identical" in md and f"step {expected['split_step']}" in md
    assert json.loads((tmp_path / "out" / "comparison.json").read_text())["smoke"]["failure"]["yade"]["agreement"] == \
        json.loads(json.dumps(expected))


def test_check_exits_by_the_same_result(runs, tmp_path):
    agreeing = demcross("compare", runs["r0"], runs["r1"], runs["emulation"], "--out", tmp_path / "ok", "--check")
    assert agreeing.returncode == 0, agreeing.stderr[-3000:]
    assert "flagged" not in agreeing.stderr

    broken = _relabel(runs["r0"], tmp_path / "broken", name="yade")
    meta = json.loads((broken / "run.json").read_text())
    meta.update(status="engine-failure", error="the engine exited with code 1")
    (broken / "run.json").write_text(json.dumps(meta))
    # the emulation's numbers under another engine's name: held to the reference, it breaks other bonds
    impostor = _relabel(runs["emulation"], tmp_path / "impostor", name="impostor", emulates=None)
    proc = demcross("compare", runs["r0"], runs["r1"], impostor, broken, "--out", tmp_path / "bad", "--check")
    assert proc.returncode == 1
    assert "flagged: impostor: bonds_intact leaves the band of reference" in proc.stderr
    assert "failed: yade smoke (engine-failure)" in proc.stderr
    md = (tmp_path / "bad" / "summary.md").read_text()
    assert "## Runs that failed" in md and "impostor: bonds_intact leaves the band of reference" in md


def test_names_users_chose_are_text_in_the_page_and_never_paths(runs, tmp_path):
    hostile = '../<b>x</b>"""; import os #'
    run = _relabel(runs["r0"], tmp_path / "runs" / "hostile", name="<i>e</i>/..")
    meta = json.loads((run / "run.json").read_text())
    meta["scenario"]["name"] = hostile
    (run / "run.json").write_text(json.dumps(meta))
    loaded, _ = load_runs([run])
    report, summary = write_report(compare(loaded), tmp_path / "out" / "report")
    page = report.read_text()
    assert "<b>x</b>" not in page and "<i>e</i>" not in page
    assert "&lt;b&gt;x&lt;/b&gt;" in page and "&lt;i&gt;e&lt;/i&gt;/.." in page
    assert f"## {hostile}" in summary.read_text()
    figures = sorted((tmp_path / "out" / "report" / "figures").iterdir())
    # the curves, a picture per snapshot, the failure section's curves, fragment masses and cracks
    assert len(figures) == 1 + len(meta["scenario"]["output"]["snapshots"]) + 3
    written = {p for p in tmp_path.rglob("*") if p.is_file() and not p.is_relative_to(tmp_path / "runs")}
    assert written == {*figures, report, summary, tmp_path / "out" / "report" / "comparison.json"}


@pytest.mark.parametrize("damage, field", [
    (lambda text: text[: len(text) // 2], "is corrupt: not valid JSON"),
    (lambda text: json.dumps({**json.loads(text), "engine": "reference"}), "engine = 'reference': a str, not a table"),
    (lambda text: json.dumps({**json.loads(text), "engine": {"name": "reference", "emulates": 3}}),
     "engine.emulates = 3"),
])
def test_a_damaged_run_json_is_refused_naming_the_field(runs, tmp_path, damage, field):
    run = tmp_path / "damaged"
    shutil.copytree(runs["r0"], run)
    (run / "run.json").write_text(damage((run / "run.json").read_text()))
    proc = demcross("compare", runs["r0"], run, "--out", tmp_path / "cmp")
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert field in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "cmp" / "report.html").exists()
