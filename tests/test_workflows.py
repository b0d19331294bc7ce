"""The Snakemake pipelines: the smoke check over every installed engine, reuse of finished runs."""

from __future__ import annotations

import json


from demcross.reproduce import installed_engines, with_emulations
from helpers import demcross, engines_required


def test_smoke_pipeline_runs_every_installed_engine_and_they_agree(tmp_path):
    engines, missing = installed_engines()
    if engines_required():
        assert not missing, f"CI must run every engine: {missing}"
    out = tmp_path / "smoke"
    proc = demcross("smoke", "--out", out, "--realisations", "3")
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    comparison = json.loads((out / "comparison.json").read_text())["smoke"]
    assert sorted(comparison["engines"]) == sorted(with_emulations(engines))
    assert comparison["flags"] == []
    assert comparison["split_step"] is not None, "bonds must break in the smoke preset"
    assert (out / "report.html").stat().st_size > 10_000


def test_a_rerun_reuses_finished_runs(tmp_path):
    out = tmp_path / "rep"
    args = ("reproduce", "--out", out, "--engine", "reference", "--preset", "smoke", "--realisations", "2")
    first = demcross(*args)
    assert first.returncode == 0, first.stderr[-3000:]
    datasets = sorted(out.glob("runs/smoke/reference/r*/dataset.parquet"))
    assert len(datasets) == 2
    before = {p: p.read_bytes() for p in datasets}
    stamps = {p: p.stat().st_mtime_ns for p in datasets}
    second = demcross(*args)
    assert second.returncode == 0
    assert "Nothing to be done" in second.stdout + second.stderr
    assert {p: p.stat().st_mtime_ns for p in datasets} == stamps
    assert {p: p.read_bytes() for p in datasets} == before


def test_compare_check_fails_when_an_engine_disagrees(tmp_path):
    base = tmp_path / "a"
    other = tmp_path / "b"
    assert demcross("run", "smoke", "--out", base, "--quiet").returncode == 0
    # the same engine with a stiffer wall law, relabelled as another engine, must be flagged
    assert demcross("run", "smoke", "--out", other, "--quiet", "--set", "law.wall_stiffness=3000.0").returncode == 0
    meta = json.loads((other / "run.json").read_text())
    meta["engine"]["name"] = "impostor"
    meta["scenario"]["law"]["wall_stiffness"] = 1000.0
    (other / "run.json").write_text(json.dumps(meta))
    proc = demcross("compare", base, other, "--out", tmp_path / "cmp", "--check")
    assert proc.returncode == 1
    assert "impostor" in proc.stderr and "before breaking starts" in proc.stderr
