"""Hostile input through the command line: exit 2 and one message, never a traceback and never exit 1.

Only what the CLI itself decides is tested here (flags, exit codes, run directories as input); the
validators are tested in-process in tests/test_hostile_inputs.py.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess

import pytest

from demcross.cli import os_error_text

from helpers import demcross, demcross_in_process, small_tmpfs, write_scenario

TWO = [{"x": 0.0, "y": 0.0, "z": 0.0, "r": 0.001}, {"x": 0.00205, "y": 0.0, "z": 0.0, "r": 0.001}]


def clean_failure(proc, *words, code=2):
    assert proc.returncode == code, f"exit {proc.returncode}\n{proc.stdout}\n{proc.stderr}"
    assert "Traceback" not in proc.stderr, proc.stderr
    for word in words:
        assert word in proc.stderr, f"{word!r} not in {proc.stderr!r}"


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("hostile_cli")
    sc = write_scenario(folder / "case", TWO, time={"steps": 4})
    out = folder / "run"
    proc = demcross("run", sc, "--out", out, "--quiet")
    assert proc.returncode == 0, proc.stderr
    return out


@pytest.fixture
def run_copy(finished_run, tmp_path):
    copy = tmp_path / "run"
    shutil.copytree(finished_run, copy)
    return copy


# ----------------------------------------------------------------------------- unbounded work

def test_a_trillion_steps_is_refused_with_the_estimate_and_the_override(tmp_path):
    proc = demcross_in_process("run", "smoke", "--out", tmp_path / "r", "--set", "time.steps=1000000000000")
    clean_failure(proc, "time.steps", "particle-steps", "--max-hours", "--no-limits")
    assert not (tmp_path / "r").exists()


def test_a_huge_box_is_refused_before_the_packer_runs(tmp_path):
    proc = demcross_in_process("run", "smoke", "--out", tmp_path / "r", "--set", "specimen.box=[1e6, 1e6, 1e6]")
    clean_failure(proc, "memory", "--no-limits")
    proc = demcross_in_process("specimen", "smoke", "--set", "specimen.box=[1e6, 1e6, 1e6]")
    clean_failure(proc, "memory", "--no-limits")


@pytest.mark.parametrize("hours", ["0", "-1", "nan", "inf"])
def test_max_hours_must_be_a_positive_number(tmp_path, hours):
    clean_failure(demcross_in_process("run", "smoke", "--out", tmp_path / "r", "--max-hours", hours), "--max-hours")


def test_what_fits_runs_with_the_limit_flags(tmp_path):
    sc = write_scenario(tmp_path / "case", TWO, time={"steps": 2})
    assert demcross("run", sc, "--out", tmp_path / "a", "--quiet", "--max-hours", "1").returncode == 0
    assert demcross("run", sc, "--out", tmp_path / "b", "--quiet", "--no-limits").returncode == 0


# ----------------------------------------------------------------------------- run directories as input

DAMAGE = {
    "empty-run-json": ("run.json", b"", "is empty"),
    "corrupt-run-json": ("run.json", b'{"status": "ok", "scen', "not valid JSON"),
    "list-run-json": ("run.json", b"[1, 2]", "not a demcross run.json"),
    "keyless-run-json": ("run.json", b'{"status": "ok"}', "lacks 'scenario'"),
    "wrong-type-run-json": ("run.json", b'{"status": "ok", "scenario": [], "engine": {"name": "x"}}', "scenario = []: a list, not a table"),
    "binary-run-json": ("run.json", b"\x00\x01\xff", "binary"),
    "truncated-dataset": ("dataset.parquet", None, "dataset.parquet"),
    "foreign-dataset": ("dataset.parquet", b"PAR1 not really", "dataset.parquet"),
}


def _damage(run_dir, name):
    file, content, words = DAMAGE[name]
    path = run_dir / file
    if content is None:
        content = path.read_bytes()[: path.stat().st_size // 2]
    path.write_bytes(content)
    return words


@pytest.mark.parametrize("damage", list(DAMAGE))
def test_show_rerun_compare_on_a_damaged_run(run_copy, tmp_path, damage):
    words = _damage(run_copy, damage)
    clean_failure(demcross("show", run_copy), words)
    clean_failure(demcross("compare", run_copy, "--out", tmp_path / "cmp"), words)
    if not damage.endswith("dataset"):  # rerun reads run.json and inputs/, never the dataset
        clean_failure(demcross("rerun", run_copy, "--out", tmp_path / "again"), words)


@pytest.mark.parametrize("target", ["missing", "file", "plain-folder"])
def test_show_on_what_is_not_a_run_directory(tmp_path, target):
    path = tmp_path / "x"
    if target == "file":
        path.write_text("hello")
    if target == "plain-folder":
        path.mkdir()
    proc = demcross_in_process("show", path)
    clean_failure(proc, "not a run directory")
    assert "hello" not in proc.stderr


def test_rerun_refuses_edited_inputs_and_accept_edits_makes_a_new_run(run_copy, tmp_path):
    meta = json.loads((run_copy / "run.json").read_text())
    assert {"particles.csv", "bonds.csv"} <= set(meta["inputs_sha256"])
    particles = run_copy / "inputs" / "particles.csv"
    lines = particles.read_text().splitlines()
    cells = lines[2].split(",")
    cells[1] = repr(float(cells[1]) + 1e-6)
    particles.write_text("\n".join(lines[:2] + [",".join(cells)] + lines[3:]) + "\n")
    proc = demcross("rerun", run_copy, "--out", tmp_path / "again")
    clean_failure(proc, "inputs/particles.csv", "changed", "--accept-edits")
    assert not (tmp_path / "again").exists()
    proc = demcross("rerun", run_copy, "--out", tmp_path / "again", "--accept-edits", "--quiet")
    assert proc.returncode == 0, proc.stderr
    new = json.loads((tmp_path / "again" / "run.json").read_text())
    assert "--accept-edits" in new["scenario_source"] and "inputs/particles.csv" in new["scenario_source"]
    assert new["specimen"]["hash"] != meta["specimen"]["hash"]


def test_rerun_of_an_old_run_without_file_hashes_checks_the_specimen_hash(run_copy, tmp_path):
    meta = json.loads((run_copy / "run.json").read_text())
    del meta["inputs_sha256"]
    (run_copy / "run.json").write_text(json.dumps(meta))
    (run_copy / "inputs" / "bonds.csv").write_text("i,j,l0\n0,1,0.0021\n")  # was l0 = 0.00205
    clean_failure(demcross("rerun", run_copy, "--out", tmp_path / "again"), "specimen hash")


def test_unedited_rerun_still_runs(run_copy, tmp_path):
    assert demcross("rerun", run_copy, "--out", tmp_path / "again", "--quiet").returncode == 0


# ----------------------------------------------------------------------------- --out that is not a folder

def test_compare_out_onto_a_file(finished_run, tmp_path):
    (tmp_path / "f").write_text("x")
    clean_failure(demcross("compare", finished_run, "--out", tmp_path / "f"), "is a file")


def test_specimen_out_onto_a_file_or_an_unwritable_place(tmp_path):
    sc = write_scenario(tmp_path / "case", TWO)
    (tmp_path / "f").write_text("x")
    clean_failure(demcross("specimen", sc, "--out", tmp_path / "f"), "--out", "is a file")
    clean_failure(demcross("specimen", sc, "--out", "/proc/demcross-out"), "--out", "/proc/demcross-out")
    if os.geteuid() != 0:
        ro = tmp_path / "ro"
        ro.mkdir(mode=0o555)
        clean_failure(demcross("specimen", sc, "--out", ro / "x"), "--out")


# ----------------------------------------------------------------------------- scenario arguments

@pytest.mark.parametrize("arg,words", [("/dev/zero", ["device"]), ("-", ["standard input"]), ("/", ["directory"])])
def test_what_is_not_a_scenario_file(tmp_path, arg, words):
    clean_failure(demcross("run", arg, "--out", tmp_path / "r"), *words)


def test_unwritable_cache_through_the_cli(tmp_path):
    env_cache = "/proc/demcross-cache"
    proc = subprocess.run(
        [*demcross_argv(), "specimen", "smoke", "--set", "specimen.box=[0.0151, 0.015, 0.015]"],
        capture_output=True, text=True, env={**os.environ, "DEMCROSS_CACHE": env_cache})
    clean_failure(proc, env_cache, "DEMCROSS_CACHE")


def demcross_argv():
    import sys

    return [sys.executable, "-m", "demcross.cli"]


# ----------------------------------------------------------------------------- disk full

def test_os_error_text_never_ends_in_empty_parentheses():
    assert os_error_text(OSError(28, "No space left on device")) == "No space left on device"
    assert os_error_text(OSError(28, "No space left on device", "a/b.csv")) == "No space left on device: 'a/b.csv'"


def test_disk_full_message_names_no_empty_file(tmp_path):
    with small_tmpfs(tmp_path / "disk", "200k") as disk:
        proc = demcross("run", "paper-literal", "--out", disk / "r")
        assert "No space left" in proc.stderr and "Traceback" not in proc.stderr
        assert "()" not in proc.stderr


def test_platens_held_still_run(tmp_path):
    sc = write_scenario(tmp_path / "case", TWO, time={"steps": 3}, loading={"motion": "velocity", "velocity": 0.0})
    proc = demcross("run", sc, "--out", tmp_path / "r", "--quiet")
    assert proc.returncode == 0, proc.stderr
    meta = json.loads((tmp_path / "r" / "run.json").read_text())
    assert meta["summary"]["max_top_force_N"] == 0.0 and meta["summary"]["max_bottom_force_N"] == 0.0


def test_show_keeps_a_hostile_name_on_one_line(tmp_path):
    name = 'two\nlines \x1b[2J cleared'
    sc = write_scenario(tmp_path / "case", TWO, name=name, time={"steps": 2})
    assert demcross("run", sc, "--out", tmp_path / "r", "--quiet").returncode == 0
    proc = demcross("show", tmp_path / "r")
    assert proc.returncode == 0, proc.stderr
    scenario_line = next(line for line in proc.stdout.splitlines() if line.startswith("scenario"))
    assert "two\\nlines \\x1b[2J cleared" in scenario_line
    assert "\x1b" not in proc.stdout
