"""The calibrated `paper` preset (docs/calibration.md) on the reference engine, and the milestone checks."""

from __future__ import annotations

import re
import tomllib
from importlib import resources
from pathlib import Path

import pandas as pd
import pytest
from helpers import run_once

from demcross.scenario import load_scenario
from demcross.validation.milestones import MILESTONES, evaluate, max_penetration_ratio

DOC = Path(__file__).resolve().parents[1] / "docs" / "calibration.md"
CHANGED_FIELDS = {("loading", "acceleration"), ("loading", "platen_gap"), ("law", "density"),
                  ("law", "wall_stiffness")}


def fields_the_doc_says_changed() -> set[tuple[str, ...]]:
    """The backticked field names in the first column of the table under '## What changed'."""
    section = DOC.read_text().split("## What changed", 1)[1].split("\n## ", 1)[0]
    return {tuple(m.group(1).split(".")) for m in re.finditer(r"^\| `([a-z_.]+)` \|", section, re.M)}


def preset_dict(name: str) -> dict:
    return tomllib.loads((resources.files("demcross.presets") / f"{name}.toml").read_text())


def flatten(d: dict, prefix=()) -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(flatten(v, prefix + (k,)))
        else:
            out[prefix + (k,)] = v
    return out


@pytest.fixture(scope="module")
def paper_run(tmp_path_factory):
    return run_once(tmp_path_factory, "paper")


def test_paper_preset_meets_every_milestone_on_the_reference(paper_run):
    run_dir, df = paper_run
    assert list(df["step"]) == list(range(101))
    result = evaluate(df, 10350)
    for m in MILESTONES:
        got = result["milestones"][m.name]
        assert got["ok"], f"{m.name}: step {got['step']}, wanted {m.target_step} +- {m.tolerance}"
    assert result["all_ok"]
    # the paper's images: nothing broken when the platens arrive, crushed at the end
    assert result["broken_fraction_at"][10] == 0.0
    assert result["broken_fraction_at"][100] >= 0.5
    assert len(list((run_dir / "snapshots").glob("*.vtu"))) == 4


def test_platens_never_pass_a_sphere_centre(paper_run):
    run_dir, _ = paper_run
    ratio = max_penetration_ratio(run_dir)
    assert ratio is not None
    assert 0.05 < ratio < 1.0  # they do press into the spheres, yet never reach a centre (0.79 measured)


def test_paper_differs_from_paper_literal_only_in_the_documented_fields():
    literal, paper = flatten(preset_dict("paper-literal")), flatten(preset_dict("paper"))
    changed = {k for k in set(literal) | set(paper) if literal.get(k) != paper.get(k)}
    assert fields_the_doc_says_changed() == CHANGED_FIELDS
    assert changed == CHANGED_FIELDS | {("name",), ("description",)}
    # what the paper states is kept
    sc = load_scenario("paper")
    assert (sc.law.bond_stiffness, sc.law.repulsion_stiffness) == (1000.0, 1000.0)
    assert (sc.law.break_tension, sc.law.break_compression) == (1e-3, 1e-3)
    assert (sc.time.dt, sc.time.steps, sc.output.every) == (0.001, 100, 1)
    assert sc.output.snapshots == [10, 50, 75, 100]
    assert sc.loading.motion == "accelerate"


def _dataset(intact, top, bottom=None):
    n = len(intact)
    return pd.DataFrame({"step": range(n), "top_force_N": top, "bottom_force_N": bottom or top,
                         "bonds_intact": pd.array(intact, dtype="Int64")})


def test_milestones_find_the_first_step_over_each_threshold():
    intact = [100] * 50 + [99] * 25 + [75] * 15 + [50] * 11  # 1 % at 50, 25 % at 75, 50 % at 90
    force = [0.0] * 10 + [1.0] * 91
    result = evaluate(_dataset(intact, force))
    steps = {k: v["step"] for k, v in result["milestones"].items()}
    assert steps == {"contact": 10, "breaking_starts": 50, "large_part_broken": 75, "crushed": 90}
    assert result["all_ok"] and result["first_break_step"] == 50
    assert result["milestones"]["crushed"]["window"] == [88, 100]  # the run ends at step 100
    assert result["broken_fraction_at"] == pytest.approx({10: 0.0, 50: 0.01, 75: 0.25, 100: 0.5})


def test_milestones_fail_when_the_narrative_is_not_followed():
    intact = [100] * 101  # nothing breaks: the literal preset's null result
    force = [0.0] + [1e-8] * 100
    result = evaluate(_dataset(intact, force))
    assert not result["all_ok"]
    assert result["milestones"]["contact"]["step"] == 1 and not result["milestones"]["contact"]["ok"]
    assert result["milestones"]["breaking_starts"]["step"] is None
    # only one platen loaded is no contact
    one_sided = evaluate(_dataset(intact, [0.0] * 10 + [1.0] * 91, [0.0] * 101))
    assert one_sided["milestones"]["contact"]["step"] is None


def test_milestones_need_bond_counts():
    df = _dataset([100] * 101, [0.0] * 10 + [1.0] * 91)
    df["bonds_intact"] = pd.array([pd.NA] * 101, dtype="Int64")
    result = evaluate(df)
    assert result["milestones"]["crushed"]["step"] is None and not result["all_ok"]
