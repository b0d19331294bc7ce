"""Faults cost one run, never the data: each is injected into a real (reference) engine run."""

from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from demcross.errors import EngineFailure
from helpers import demcross, run_ok, small_tmpfs, write_scenario

# Runs long enough to be caught in the middle (LIGGGHTS and LAMMPS do 200000 smoke steps in a few seconds).
STEPS = {"liggghts": 10_000_000, "lammps": 10_000_000}


def long_run(engine: str) -> list[str]:
    steps = STEPS.get(engine, 200_000)
    return ["--set", "loading.velocity=1e-7", "--set", f"time.steps={steps}", "--set", f"output.every={steps // 200}",
            "--set", "output.snapshots=[]"]


ENGINES = [pytest.param(e, marks=pytest.mark.engine(e)) for e in ("reference", "liggghts", "yade", "esys", "lammps")]


def start(out: Path, *extra, engine: str = "reference") -> subprocess.Popen:
    # A shell starts background jobs with SIGINT ignored, and Python then keeps it ignored: give the
    # run the default disposition a terminal's foreground process has, whatever ran these tests.
    return subprocess.Popen([sys.executable, "-m", "demcross.cli", "run", "smoke", "--engine", engine, "--out",
                             str(out), "--quiet", *long_run(engine), *extra], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))


def children(pid: int) -> list[int]:
    found = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            found.append(int(stat.parent.name))
    return found


def wait_for_engine(proc: subprocess.Popen, out: Path) -> int:
    """The engine's process (or its mpirun), once it has run for a while."""
    deadline = time.time() + 90
    while time.time() < deadline:
        kids = children(proc.pid)
        if kids and list(out.parent.glob(f".{out.name}.partial-*/raw/engine.log")):
            time.sleep(3)  # well into its set-up or its loop
            assert proc.poll() is None, "the long run ended by itself"
            # the children again: one seen before the sleep may have been a short probe that has ended since
            # (a ProcessLookupError at load 25), the engine is the one there now
            kids = children(proc.pid)
            assert kids, "demcross has no child 3 s into its engine's log"
            return kids[0]
        time.sleep(0.1)
    raise AssertionError("the engine never started")


def group_gone(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return True
    return False


def alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def status_of(out: Path) -> dict:
    return json.loads((out / "run.json").read_text())


@pytest.mark.parametrize("engine", ENGINES)
def test_engine_killed_mid_run(tmp_path, engine):
    out = tmp_path / "run"
    proc = start(out, engine=engine)
    child = wait_for_engine(proc, out)
    os.kill(child, signal.SIGKILL)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 3, err
    assert "exited with code -9" in err and "Traceback" not in err
    time.sleep(0.5)
    assert group_gone(child), "no rank or worker of the killed engine may live on"
    meta = status_of(out)
    assert meta["status"] == "engine-failure"
    assert (out / "raw" / "engine.log").is_file() and (out / "log").is_file()
    assert not (out / "dataset.parquet").exists() and not (out / "dataset.csv").exists()


@pytest.mark.parametrize("engine", ENGINES)
def test_engine_that_hangs_is_killed_at_the_timeout(tmp_path, engine):
    out = tmp_path / "run"
    proc = start(out, "--timeout", "6", engine=engine)
    _, err = proc.communicate(timeout=180)
    assert proc.returncode == 3, err
    assert "timeout of 6 s" in err
    assert status_of(out)["status"] == "engine-failure"
    assert (out / "raw" / "engine.log").is_file()
    assert not children(proc.pid)


@pytest.mark.parametrize("engine", ENGINES)
def test_ctrl_c_stops_the_engine_and_marks_the_run(tmp_path, engine):
    out = tmp_path / "run"
    proc = start(out, engine=engine)
    child = wait_for_engine(proc, out)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert status_of(out)["status"] == "interrupted"
    time.sleep(0.5)
    assert not alive(child) and group_gone(child), "the engine must not outlive an interrupted run"


def test_blow_up_is_an_engine_failure_not_data(tmp_path):
    out = tmp_path / "run"
    proc = demcross("run", "smoke", "--out", out, "--quiet", "--allow-unstable", "--set", "time.dt=5.0",
                    "--set", "time.steps=400")
    assert proc.returncode == 3, proc.stderr
    assert "blew up" in proc.stderr or "not finite" in proc.stderr
    assert status_of(out)["status"] == "engine-failure"
    assert not (out / "dataset.parquet").exists()


def test_truncated_output_is_refused(tmp_path):
    from demcross.runner import check_output_steps
    from demcross.scenario import load_scenario

    run_ok("smoke", "reference", tmp_path / "run")
    df = pd.read_parquet(tmp_path / "run" / "dataset.parquet")
    with pytest.raises(EngineFailure, match="truncated or malformed: 20 rows, expected 41; first missing step 200"):
        check_output_steps(df.iloc[:20], load_scenario("smoke"), "reference")


def test_out_under_a_file_is_invalid_input(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    proc = demcross("run", "smoke", "--out", blocker / "run")
    assert proc.returncode == 2 and "cannot create its parent folder" in proc.stderr


def digest(folder: Path) -> str:
    h = hashlib.sha256()
    for p in sorted(folder.rglob("*")):
        if p.is_file():
            h.update(p.relative_to(folder).as_posix().encode() + p.read_bytes())
    return h.hexdigest()


def test_disk_full_loses_nothing_already_written(tmp_path):
    with small_tmpfs(tmp_path / "disk", "400k") as disk:
        sc = write_scenario(tmp_path / "tiny", [{"x": 0.0, "y": 0.0, "z": 0.0, "r": 0.001}], time={"steps": 5})
        run_ok(sc, "reference", disk / "first")
        before = digest(disk / "first")
        proc = demcross("run", "paper-literal", "--out", disk / "second")  # its inputs alone exceed the disk
        assert proc.returncode == 3, proc.stderr
        assert "No space left" in proc.stderr and "Traceback" not in proc.stderr
        assert digest(disk / "first") == before
        assert sorted(p.name for p in disk.iterdir()) == ["first"]


def test_second_run_into_the_same_directory_refuses(tmp_path):
    out = tmp_path / "run"
    first = start(out)
    wait_for_engine(first, out)
    second = demcross("run", "smoke", "--out", out, "--force", "--quiet")
    first.kill()
    first.communicate()
    assert second.returncode == 2
    assert "another run is writing there" in second.stderr


def test_rerun_repeats_a_run_bitwise(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    run_ok("smoke", "reference", a, "--set", "specimen.perturbation=1e-8", "--set", "specimen.seed=4")
    proc = demcross("rerun", a, "--out", b, "--quiet")
    assert proc.returncode == 0, proc.stderr
    assert (a / "dataset.csv").read_bytes() == (b / "dataset.csv").read_bytes()
    assert status_of(a)["specimen"]["hash"] == status_of(b)["specimen"]["hash"]


def test_serial_runs_are_bitwise_reproducible(tmp_path):
    run_ok("smoke", "reference", tmp_path / "a")
    run_ok("smoke", "reference", tmp_path / "b")
    assert (tmp_path / "a" / "dataset.csv").read_bytes() == (tmp_path / "b" / "dataset.csv").read_bytes()


@pytest.mark.parametrize("engine,env", [("yade", {"PATH": "/nonexistent"}), ("esys", {"PATH": "/nonexistent"}),
                                        ("liggghts", {"DEMCROSS_LIGGGHTS": "/nonexistent/liggghts"}),
                                        ("lammps", {"DEMCROSS_CACHE": "/nonexistent/cache"})])
def test_missing_engine_binary_is_a_clear_engine_failure(tmp_path, engine, env):
    proc = subprocess.run([sys.executable, "-m", "demcross.cli", "run", "smoke", "--engine", engine, "--out",
                           str(tmp_path / "run")], capture_output=True, text=True, env={**os.environ, **env})
    assert proc.returncode == 3, proc.stderr
    assert f"engine {engine!r} is not available" in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "run").exists()
