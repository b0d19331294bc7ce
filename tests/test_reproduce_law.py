"""`demcross reproduce --law parallel-bond`: the parallel bond's lab tests on every engine that runs it,
each engine beside the reference emulating its own law."""

from __future__ import annotations

import json

from demcross.laws import parallel_bond
from demcross.registry import get_adapter
from demcross.reproduce import choose_engines, run_table
from helpers import demcross


def test_the_parallel_bonds_run_table_pairs_each_engine_with_its_own_laws_emulation():
    table = run_table(["reference", "esys", "yade", "liggghts"], "parallel-bond")
    assert table["reference~esys"]["overrides"] == get_adapter("esys").law_emulations["parallel-bond"]
    assert table["reference~yade"]["overrides"] == get_adapter("yade").law_emulations["parallel-bond"]
    # LIGGGHTS runs the law exactly: no emulation beside it
    assert "reference~liggghts" not in table and table["liggghts"]["emulates"] is None
    # under the paper's law ESyS's emulation is its binned one
    assert run_table(["esys"])["reference~esys"]["overrides"] == dict(get_adapter("esys").reference_emulation)


def test_engines_that_do_not_run_the_law_are_missing_with_the_reason():
    chosen, missing = choose_engines(None, "parallel-bond")
    for name in chosen:
        assert "parallel-bond" in get_adapter(name).laws
    for name, why in missing.items():
        if "parallel-bond" not in get_adapter(name).laws:
            assert why == "does not run law.model = 'parallel-bond'"


def test_a_preset_of_another_law_is_exit_2_naming_it(tmp_path):
    out = tmp_path / "rep"
    proc = demcross("reproduce", "--law", "parallel-bond", "--preset", "smoke", "--out", out, "--engine", "reference")
    assert proc.returncode == 2, proc.stderr
    assert "--preset smoke" in proc.stderr and "'nowicki'" in proc.stderr and "'parallel-bond'" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not out.exists()


def test_reproduce_law_parallel_bond_runs_its_presets_and_reports_them(tmp_path):
    assert parallel_bond.REPRODUCTION == ("pbm-ucs", "pbm-brazilian", "pbm-tension")
    # no --out: the law's own default, beside (never over) the paper reproduction's results/reproduce
    proc = demcross("reproduce", "--law", "parallel-bond", "--preset", "pbm-smoke", "--engine", "reference",
                    "--realisations", "1", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = tmp_path / "results" / "reproduce-parallel-bond"
    assert not (tmp_path / "results" / "reproduce").exists()
    run = json.loads((out / "runs" / "pbm-smoke" / "reference" / "r0" / "run.json").read_text())
    assert run["status"] == "ok" and run["scenario"]["law"]["model"] == "parallel-bond"
    assert "the parallel bond on every engine that runs it" in (out / "report.html").read_text()
