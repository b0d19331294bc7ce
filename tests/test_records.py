"""run.json through RunRecord: written only through it, read only through it, refused with exit 2 and a
message naming the field when it cannot be read."""

from __future__ import annotations

import json

import pytest

from demcross.errors import InputError
from demcross.records import RUN_RECORD_VERSION, RunRecord
from helpers import demcross, run_ok

MINIMAL = {"status": "ok", "scenario": {"name": "x"}, "specimen": {"hash": "abc"}, "engine": {"name": "reference"}}


def write_run_json(tmp_path, data) -> object:
    run = tmp_path / "run"
    run.mkdir(exist_ok=True)
    (run / "run.json").write_text(json.dumps(data) if not isinstance(data, str) else data)
    return run


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    out = tmp_path_factory.mktemp("records") / "run"
    run_ok("smoke", "reference", out, "--set", "time.steps=20", "--set", "output.snapshots=[]")
    return out


def test_the_runner_writes_a_versioned_record_that_reads_back_field_for_field(finished):
    data = json.loads((finished / "run.json").read_text())
    assert data["version"] == RUN_RECORD_VERSION
    record = RunRecord.read(finished)
    assert record.model_dump(mode="json") == data
    assert record.status == "ok" and record.engine.name == "reference" and record.response.case == "platens"
    assert set(data) == set(RunRecord.model_fields)  # every field written, None where the run has none


@pytest.mark.parametrize("change, words", [
    ({"allow_unstable": "no"}, ["allow_unstable = 'no': a str, not true or false"]),
    ({"timings_s": [1, 2]}, ["timings_s = [1, 2]: a list, not a table"]),
    ({"profile": {"ranks": "2"}}, ["profile.ranks = '2': a str, not an int"]),
    ({"overrides": "law.k=1"}, ["overrides = 'law.k=1': a str, not a list"]),
    ({"status": "fine"}, ["status = 'fine'"]),
    ({"engine": {"name": ""}}, ["engine.name = ''"]),
    ({"version": RUN_RECORD_VERSION + 1}, [f"version {RUN_RECORD_VERSION + 1}", "newer demcross"]),
    ({"version": "2"}, ["version = '2'", "whole number"]),
])
def test_a_run_json_it_cannot_read_is_refused_naming_the_field(tmp_path, change, words):
    run = write_run_json(tmp_path, {**MINIMAL, **change})
    with pytest.raises(InputError) as err:
        RunRecord.read(run)
    assert all(w in str(err.value) for w in words), str(err.value)
    assert "run.json" in str(err.value)
    proc = demcross("show", run)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr and words[0] in proc.stderr, proc.stderr


@pytest.mark.parametrize("text, words", [("", ["is empty"]), ("{", ["not valid JSON"]), ("[1]", ["a JSON list"]),
                                         ("{}", ["lacks 'status'"]), ("1" * 5000, ["not valid JSON"])])
def test_not_a_run_json_at_all(tmp_path, text, words):
    run = write_run_json(tmp_path, text)
    with pytest.raises(InputError) as err:
        RunRecord.read(run)
    assert all(w in str(err.value) for w in words), str(err.value)


def test_a_file_without_version_reads_as_version_1_and_unknown_fields_are_ignored(tmp_path):
    record = RunRecord.read(write_run_json(tmp_path, {**MINIMAL, "from_a_newer_minor": {"x": 1}}))
    assert record.version == 1 and record.scenario == {"name": "x"}


def test_a_writer_may_not_set_a_field_the_record_does_not_declare():
    with pytest.raises(ValueError, match="not_a_field"):
        RunRecord.of({**MINIMAL, "not_a_field": 1})


def test_a_refused_candidates_stand_in_reads_but_is_no_run_to_rerun_or_compare(tmp_path):
    # what workflows/calibrate_candidates.smk writes for a candidate `demcross run` refused (exit 2)
    run = write_run_json(tmp_path, {"status": "invalid-input", "exit_code": 2})
    record = RunRecord.read(run)
    assert record.status == "invalid-input" and record.is_stand_in and record.exit_code == 2
    for command in (["rerun", run, "--out", tmp_path / "again"], ["compare", run, "--out", tmp_path / "cmp"]):
        proc = demcross(*command)
        assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
        assert "stand-in of a run that demcross run refused" in proc.stderr, proc.stderr
    # any other status needs the whole record
    with pytest.raises(InputError, match="lacks 'engine'"):
        RunRecord.from_data({"status": "ok", "scenario": {"name": "x"}, "specimen": {"hash": "a"}}, "run.json")


def test_optional_parts_a_run_may_not_have():
    record = RunRecord.of({**MINIMAL, "stability": {"dt_used": 1e-7, "dt_over_limit": None, "dt_limit": None,
                                                    "dt_gershgorin": 2e-7},
                           "events": {"available": True, "count": 3}, "fragments": {"available": False}})
    assert record.stability.dt_over_limit is None and record.stability.model_extra == {"dt_gershgorin": 2e-7}
    assert record.events.available and record.events.model_extra == {"count": 3}
    with pytest.raises(ValueError, match="events.available"):
        RunRecord.of({**MINIMAL, "events": {"count": 3}})


def test_the_pipelines_stand_in_is_written_through_the_record(tmp_path):
    from demcross.records import main

    stderr = tmp_path / "r0.stderr"
    stderr.write_text("warning: something\ndemcross: law.k = -1: must be positive\n")
    assert main(["stand-in", str(tmp_path / "r0"), str(stderr)]) == 0
    record = RunRecord.read(tmp_path / "r0")
    assert record.is_stand_in and record.exit_code == 2 and record.error == "demcross: law.k = -1: must be positive"
    assert main(["nonsense"]) == 2
