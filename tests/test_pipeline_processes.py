"""Issue 22: `demcross calibrate`, `demcross reproduce` and `demcross envelope` own their processes as `demcross run` does.

Any signal stops Snakemake, its jobs and their engines; SIGINT (to demcross alone, or to its process
group as a terminal's Ctrl-C) exits 130 and the same command then resumes; a Snakemake lock left by a
killed pipeline is removed when nothing holds the folder; a second pipeline on a live --out is refused,
naming the first. Real pipelines on the reference engine: each run is either endless (400000 steps,
caught and stopped) or a few seconds (5000 steps, caught, stopped, then resumed to its end).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ENDLESS = {"time.steps": "400000", "loading.velocity": "1e-7", "output.every": "1000", "output.snapshots": "[]"}
# seconds each: ucs-smoke's strain at a fifth of its rate (its modulus is then still measured), smoke barely moving
SHORT = {"calibrate": {"time.steps": "2000", "loading.velocity": "0.0008", "output.every": "10"},
         "reproduce": {"time.steps": "5000", "loading.velocity": "1e-7", "output.every": "100",
                       "output.snapshots": "[]"}}

# `demcross reproduce` whose run table's runs carry OVERRIDES: the real command line, its runs made long
REPRODUCE = """
import json, sys
import demcross.reproduce as reproduce
table = reproduce.run_table
reproduce.run_table = lambda engines, *law: {label: {**info, "overrides": json.loads(sys.argv[1])}
                                             for label, info in table(engines, *law).items()}
from demcross.cli import main
main(sys.argv[2:], prog_name="demcross")
"""


def processes_under(folder: Path) -> list[tuple[int, str]]:
    """Live processes working in `folder` (their working folder is in it) or naming it on their command
    line: demcross, its guards, Snakemake, its jobs and their engines."""
    found = []
    for entry in os.scandir("/proc"):
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            state = Path(f"/proc/{entry.name}/stat").read_text().rsplit(")", 1)[1].split()[0]
            cwd = os.readlink(f"/proc/{entry.name}/cwd")
            command = Path(f"/proc/{entry.name}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        if state != "Z" and (cwd == str(folder) or cwd.startswith(f"{folder}/") or str(folder) in command):
            found.append((int(entry.name), command.strip()))
    return found


def wait_until_nothing_is_left(folder: Path, seconds: float = 60) -> None:
    deadline = time.monotonic() + seconds
    while processes_under(folder):
        if time.monotonic() > deadline:
            raise AssertionError(f"left running: {processes_under(folder)}")
        time.sleep(0.2)


@pytest.fixture(autouse=True)
def nothing_left_behind(tmp_path):
    """Whatever a test leaves running (a failed test, or the code before issue 22) goes afterwards, so the
    suite goes on: SIGTERM first (a demcross run then stops its engine), SIGKILL for what is still there."""
    yield
    for sig in (signal.SIGTERM, signal.SIGKILL, signal.SIGKILL, signal.SIGKILL):
        left = processes_under(tmp_path)
        if not left:
            return
        for pid, _ in left:
            try:
                os.kill(pid, sig)
            except ProcessLookupError:
                pass
        time.sleep(5)


def engine_running(folder: Path) -> bool:
    return any("reference_solver" in command for _, command in processes_under(folder))


def wait_for_engine(proc: subprocess.Popen, folder: Path, seconds: float = 180) -> None:
    deadline = time.monotonic() + seconds
    while not engine_running(folder):
        assert proc.poll() is None, f"the pipeline ended before its engine ran:\n{proc.communicate()[1][-3000:]}"
        assert time.monotonic() < deadline, "the pipeline's engine never started"
        time.sleep(0.1)
    time.sleep(0.5)


def calibration(tmp_path: Path, overrides: dict) -> Path:
    from demcross.calibrate import toml_text
    from demcross.scenario import _read_toml, apply_overrides, resolve_paths

    data, base, _ = _read_toml("ucs-smoke")
    sets = [f"{k}={v}" for k, v in overrides.items()]
    (tmp_path / "slow-ucs.toml").write_text(toml_text(apply_overrides(resolve_paths(data, base), sets)))
    cal = tmp_path / "cal.toml"
    cal.write_text('[[experiment]]\nscenario = "slow-ucs.toml"\ntargets = { youngs_modulus_Pa = 2.372917786383056 }\n'
                   '[parameters]\n"law.bond_stiffness" = [200.0, 2e4]\n[method]\nname = "scaling"\nbudget = 2\n')
    return cal


def command(kind: str, tmp_path: Path, overrides: dict) -> list[str]:
    out = str(tmp_path / "out")
    if kind == "calibrate":
        return [sys.executable, "-m", "demcross.cli", "calibrate", str(calibration(tmp_path, overrides)), "--out", out,
                "--cores", "1"]
    if kind == "envelope":
        campaign = tmp_path / "campaign.toml"
        # output at the servo's consolidation steps (400), which the response needs as a row
        sets = ", ".join(json.dumps(f"{k}={v}") for k, v in {**overrides, "output.every": "100"}.items())
        campaign.write_text(f'scenario = "pbm-envelope-smoke"\nconfining_stress_Pa = [5e6, 2e7]\nrealisations = 1\n'
                            f'set = [{sets}]\n')
        return [sys.executable, "-m", "demcross.cli", "envelope", str(campaign), "--out", out, "--cores", "1"]
    return [sys.executable, "-c", REPRODUCE, json.dumps(overrides), "reproduce", "--engine", "reference",
            "--preset", "smoke", "--realisations", "1", "--cores", "1", "--out", out]


def default_signals() -> None:
    """In the child: the signals these tests send at their defaults, whatever ran the suite.

    pytest under `nohup` (or a shell's background job) passes SIG_IGN for SIGHUP (SIGINT) on to every child, and
    demcross honours an ignored signal, so without this the tests would test the runner's shell, not demcross.
    """
    for sig in (signal.SIGINT, signal.SIGHUP, signal.SIGTERM):
        signal.signal(sig, signal.SIG_DFL)


def start(argv: list[str], tmp_path: Path) -> subprocess.Popen:
    # its own process group, as a terminal's foreground job
    return subprocess.Popen(argv, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True, preexec_fn=default_signals)


KINDS = ["calibrate", "reproduce"]


@pytest.mark.parametrize("kind,to", [("calibrate", "demcross"), ("reproduce", "demcross"), ("calibrate", "group")])
def test_sigint_stops_everything_exits_130_and_the_same_command_resumes(tmp_path, kind, to):
    argv = command(kind, tmp_path, SHORT[kind])
    proc = start(argv, tmp_path)
    wait_for_engine(proc, tmp_path)
    if to == "demcross":
        os.kill(proc.pid, signal.SIGINT)  # as `kill -INT` or a supervisor sends it
    else:
        os.killpg(proc.pid, signal.SIGINT)  # as a terminal's Ctrl-C
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err[-3000:]
    assert "interrupted" in err and "Traceback" not in err and "starting point" not in err
    wait_until_nothing_is_left(tmp_path, 10)
    again = subprocess.run(argv, cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert again.returncode == 0, again.stderr[-3000:]
    assert "cannot be locked" not in again.stderr
    out = tmp_path / "out"
    if kind == "calibrate":
        assert json.loads((out / "calibration.json").read_text())["met"]
    else:
        assert json.loads((out / "runs/smoke/reference/r0/run.json").read_text())["status"] == "ok"
        assert (out / "report.html").is_file()
    wait_until_nothing_is_left(tmp_path, 10)


@pytest.mark.parametrize("kind,sig", [(kind, sig) for kind in KINDS
                                      for sig in (signal.SIGTERM, signal.SIGHUP, signal.SIGKILL)]
                         + [("envelope", signal.SIGTERM)],  # the same pipeline code: one signal for it
                         ids=lambda v: v.name if isinstance(v, signal.Signals) else v)
def test_any_signal_stops_snakemake_its_jobs_and_their_engines(tmp_path, kind, sig):
    proc = start(command(kind, tmp_path, ENDLESS), tmp_path)
    wait_for_engine(proc, tmp_path)
    os.kill(proc.pid, sig)
    _, err = proc.communicate(timeout=120)
    if sig == signal.SIGKILL:
        assert proc.returncode == -signal.SIGKILL
    else:
        assert proc.returncode == 130, err[-3000:]
        assert f"interrupted ({sig.name})" in err and "Traceback" not in err
    # a killed demcross's guard stops the pipeline (guard.PIPELINE_GRACE_S at most, seconds in practice)
    wait_until_nothing_is_left(tmp_path, 90)


def test_a_second_pipeline_on_a_live_out_is_refused_naming_the_first(tmp_path):
    argv = command("calibrate", tmp_path, ENDLESS)
    first = start(argv, tmp_path)
    try:
        wait_for_engine(first, tmp_path)
        second = subprocess.run(argv, cwd=tmp_path, capture_output=True, text=True, timeout=120)
        assert second.returncode == 2, second.stderr[-3000:]
        assert f"pid {first.pid}" in second.stderr and "demcross calibrate" in second.stderr
        assert "Traceback" not in second.stderr
        assert first.poll() is None and engine_running(tmp_path), "the first pipeline must go on untouched"
        # a reproduce onto a calibration's folder is refused by the folder's kind before any lock
        other = subprocess.run([sys.executable, "-m", "demcross.cli", "reproduce", "--engine", "reference",
                                "--preset", "smoke", "--out", str(tmp_path / "out")], capture_output=True, text=True)
        assert other.returncode == 2 and "calibration folder" in other.stderr, other.stderr[-2000:]
    finally:
        os.kill(first.pid, signal.SIGINT)
        first.communicate(timeout=120)
    assert first.returncode == 130
    wait_until_nothing_is_left(tmp_path, 10)


def stale_lock(out: Path) -> None:
    """What a Snakemake killed outright leaves: its lock files (pipeline folder made by demcross)."""
    locks = out / ".snakemake" / "locks"
    locks.mkdir(parents=True)
    try:
        from demcross.outdir import OUTPUT_MARKER, marker_text
    except ImportError:  # the code before issue 22 (checked once against it) has no folder marker
        pass
    else:
        (out / OUTPUT_MARKER).write_text(marker_text("reproduce"))
    (locks / "0.input.lock").write_text(str(out / "runs/smoke/reference/r0/run.json") + "\n")
    (locks / "0.output.lock").write_text(str(out / "report.html") + "\n")


def test_a_stale_snakemake_lock_is_removed_when_nothing_holds_the_folder(tmp_path):
    out = tmp_path / "out"
    stale_lock(out)
    bystander = subprocess.Popen(["sleep", "120"], cwd=out)  # a shell sitting there holds nothing
    try:
        proc = subprocess.run(command("reproduce", tmp_path, SHORT["reproduce"]), cwd=tmp_path, capture_output=True, text=True,
                              timeout=600)
    finally:
        bystander.kill()
        bystander.wait()
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "removed the lock a stopped pipeline left" in proc.stderr
    assert (out / "report.html").is_file()


def test_a_snakemake_lock_of_a_process_working_in_the_folder_is_kept_and_named(tmp_path):
    out = tmp_path / "out"
    stale_lock(out)
    # a Snakemake run by hand there (a stand-in with Snakemake's name), and a shell that only sits there
    sleeper = subprocess.Popen(["bash", "-c", "exec -a snakemake sleep 120"], cwd=out)
    bystander = subprocess.Popen(["sleep", "120"], cwd=out)
    try:
        proc = subprocess.run(command("reproduce", tmp_path, SHORT["reproduce"]), cwd=tmp_path, capture_output=True, text=True,
                              timeout=300)
    finally:
        for p in (sleeper, bystander):
            p.kill()
            p.wait()
    assert proc.returncode == 2, proc.stderr[-3000:]
    assert f"pid {sleeper.pid}" in proc.stderr and "snakemake 120" in proc.stderr
    assert len(list((out / ".snakemake" / "locks").iterdir())) == 2
    assert not (out / "runs").exists()
