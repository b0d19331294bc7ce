"""One run, end to end: scenario -> specimen -> inputs -> engine child process -> dataset + run.json.

A run directory is built under a temporary name beside its target and renamed into place only when
it is complete (finished, failed or interrupted, each marked in run.json), so a crash never leaves a
half-written dataset and an existing run is never overwritten silently.
"""

from __future__ import annotations

import json
import os
import platform
import shlex
import shutil
import signal
import subprocess
import sys
import time
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from datetime import datetime, timezone
from pathlib import Path

from . import __version__, budget, dataset, loadcases, response, snapshots
from .errors import EngineFailure, InputError, Interrupted
from .blowup import detect_blowup
from .law import initial_platen_z
from .scenario import Scenario
from .specimen import Specimen, build_specimen, inputs_digest
from .stability import (TimeStep, dt_for_accuracy, dt_limit_upper_bound, engine_stiffness,
                        largest_dt_over_limit_for_accuracy, platen_reach, predicted_error, specimen_stability_limit)

STATUS_OK = "ok"
STATUS_ENGINE_FAILURE = "engine-failure"
STATUS_INTERRUPTED = "interrupted"


@dataclass
class RunRequest:
    scenario: Scenario
    engine: str
    out: Path
    force: bool = False
    ranks: int | None = None
    threads: int | None = None
    timeout_s: float | None = None
    allow_unstable: bool = False
    scenario_source: str = ""
    overrides: list[str] = field(default_factory=list)
    quiet: bool = False
    limits: budget.Limits = budget.Limits()  # size/memory/time bounds (--max-hours, --no-limits)


def resolve_dt(scenario: Scenario, specimen: Specimen, allow_unstable: bool,
               emulated=None) -> tuple[Scenario, TimeStep]:
    """Replace dt = "auto" by the largest dt whose predicted error meets time.accuracy (or, when
    time.safety is given, by safety x limit); refuse an explicit dt above the limit. The limit counts a
    platen spring on the spheres a platen can reach within the run, so it needs the run's length: for
    "auto" that is bounded with an upper bound of any limit of this specimen. `emulated`: the engine's
    own law where it differs (Adapter.emulated_law), whose stiffnesses then set the limit."""
    spec, law = scenario.time, scenario.law
    stiffness = engine_stiffness(specimen, emulated)
    resolved = scenario
    if spec.dt == "auto":
        rule = "safety" if spec.safety is not None else "accuracy"
        fraction = spec.safety if spec.safety is not None else largest_dt_over_limit_for_accuracy(spec.accuracy)
        duration = spec.steps * fraction * dt_limit_upper_bound(specimen, law, stiffness)
    else:
        rule, duration = "explicit", spec.steps * float(spec.dt)
    limit = specimen_stability_limit(specimen, law, platen_reach(specimen, scenario.loading, duration), stiffness)
    if rule in ("safety", "accuracy"):
        chosen = spec.safety * limit.dt_limit if rule == "safety" else dt_for_accuracy(spec.accuracy, limit)
        resolved = scenario.model_copy(update={"time": spec.model_copy(update={"dt": chosen})})
    elif spec.dt > limit.dt_limit and not allow_unstable:
        raise InputError(
            f"time.dt = {spec.dt:g} s is above this specimen's stability limit "
            f"{limit.dt_limit:.4g} s (2/omega_max of the linearised bonded system, platen springs on the "
            f"{limit.spheres_in_platen_reach:.0f} spheres a platen can reach); use dt = \"auto\" "
            f"(time.accuracy = {spec.accuracy:g}: {dt_for_accuracy(spec.accuracy, limit):.4g} s) "
            "or pass --allow-unstable to run it anyway"
        )
    dt = float(resolved.time.dt)
    return resolved, TimeStep(limit=limit, dt=dt, rule=rule, accuracy_target=spec.accuracy if rule == "accuracy" else None,
                              predicted_error=predicted_error(dt, limit))


def host_info() -> dict:
    try:
        load = os.getloadavg()
    except OSError:
        load = None
    return {
        "node": platform.node(),
        "machine": platform.machine(),
        "system": platform.platform(),
        "cpus": os.cpu_count(),
        "loadavg": load,
        "python": sys.version.split()[0],
    }


@contextmanager
def run_lock(target: Path):
    """Two runs into one directory: the second refuses instead of interleaving."""
    lock = target.parent / f".{target.name}.lock"
    try:
        fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
    except FileExistsError:
        raise InputError(
            f"--out {str(target)!r}: another run is writing there (lock {lock.name}; "
            "delete it if that run is gone)"
        ) from None
    try:
        os.write(fd, str(os.getpid()).encode())
        os.close(fd)
        yield
    finally:
        lock.unlink(missing_ok=True)


def write_json_atomic(path: Path, data: dict) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(data, indent=2, default=str) + "\n")
    os.replace(tmp, path)


def publish(tmp_dir: Path, target: Path, force: bool) -> None:
    """Rename the finished temporary folder onto its target; with force, the old run goes last."""
    if target.exists():
        if not force:  # checked before the run as well; a run may have appeared meanwhile
            raise InputError(f"--out {str(target)!r} already exists (use --force to replace it)")
        trash = target.parent / f".{target.name}.replaced-{os.getpid()}"
        os.rename(target, trash)
        os.rename(tmp_dir, target)
        shutil.rmtree(trash, ignore_errors=True)
    else:
        os.rename(tmp_dir, target)


def run_child(argv, env_extra, cwd: Path, log_path: Path, timeout_s, progress=None) -> tuple[int, float]:
    """Run the engine in its own process group, output to log_path; Ctrl-C and timeouts end it."""
    env = dict(os.environ)
    env.update(env_extra)
    start = time.perf_counter()
    with open(log_path, "wb") as log:
        proc = subprocess.Popen(
            argv, cwd=cwd, env=env, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
            start_new_session=True,
        )
        try:
            while True:
                try:
                    rc = proc.wait(timeout=0.25)
                    break
                except subprocess.TimeoutExpired:
                    if progress:
                        progress()
                    if timeout_s and time.perf_counter() - start > timeout_s:
                        _kill_group(proc)
                        raise EngineFailure(
                            f"engine did not finish within the timeout of {timeout_s:g} s and was killed"
                        )
        except BaseException:
            _kill_group(proc)
            raise
        # An engine that died may leave workers behind (mpirun's ranks): they share its process group.
        _end_stragglers(proc.pid)
    return rc, time.perf_counter() - start


def _end_stragglers(group: int) -> None:
    try:
        os.killpg(group, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass


def _kill_group(proc: subprocess.Popen) -> None:
    if proc.poll() is not None:
        _end_stragglers(proc.pid)
        return
    for sig in (signal.SIGTERM, signal.SIGKILL):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            return
        try:
            proc.wait(timeout=3)
            return
        except subprocess.TimeoutExpired:
            continue


def execute(req: RunRequest) -> Path:
    """Run one scenario on one engine into req.out; returns the run directory."""
    from demcross.adapters import get_adapter

    t0 = time.perf_counter()
    adapter = get_adapter(req.engine)
    options = adapter.parse_options(req.scenario)
    knobs = {}
    for knob in ("ranks", "threads"):
        value = getattr(req, knob)
        if value is not None:
            if value < 1:
                raise InputError(f"--{knob} {value}: must be >= 1")
            if value > 1 and not adapter.supports.get(knob):
                raise InputError(f"--{knob} {value}: the {req.engine} adapter does not take {knob}")
            knobs[knob] = value
    profile = replace(adapter.default_profile(), **knobs, timeout_s=req.timeout_s)

    target = Path(req.out).resolve()
    if target.exists() and not req.force:
        raise InputError(f"--out {str(target)!r} already exists (use --force to replace it)")
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"--out {str(target)!r}: cannot create its parent folder: {exc.strerror}") from None
    if not os.access(target.parent, os.W_OK):
        raise InputError(f"--out {str(target)!r}: the folder {str(target.parent)!r} is not writable")

    budget.check(req.scenario, req.engine, req.limits)
    specimen = build_specimen(req.scenario)
    loadcases.check(adapter, req.scenario, specimen)  # the engine runs this case; the case's own refusals
    # an engine whose law deviates (ESyS's binned stiffnesses) is held to the limit of its own stiffnesses
    emulated = adapter.emulated_law(req.scenario, specimen, options)
    scenario, limit = resolve_dt(req.scenario, specimen, req.allow_unstable, emulated)
    info = adapter.probe(profile)
    if not info.found:
        raise EngineFailure(f"engine {req.engine!r} is not available: {info.detail}")
    z0 = initial_platen_z(specimen.positions[:, 2], specimen.radii, scenario.loading.platen_gap)

    try:
        return _execute_locked(req, adapter, options, profile, target, specimen, scenario, limit, info, z0, t0)
    except OSError as exc:
        # disk full or a folder made read-only mid-run: the partial folder is gone, earlier runs untouched
        raise EngineFailure(
            f"could not write the run directory {str(target)!r}: {exc.strerror or exc}"
            f"{f' ({exc.filename})' if getattr(exc, 'filename', None) else ''}; nothing was published"
        ) from None


def _execute_locked(req, adapter, options, profile, target, specimen, scenario, limit, info, z0, t0) -> Path:
    from demcross.adapters.base import Job

    with run_lock(target):
        tmp = target.parent / f".{target.name}.partial-{os.getpid()}"
        shutil.rmtree(tmp, ignore_errors=True)
        (tmp / "inputs").mkdir(parents=True)
        (tmp / "raw").mkdir()
        job = Job(scenario=scenario, specimen=specimen, run_dir=tmp, profile=profile, platen_z0=z0, options=options)
        meta = {
            "demcross_version": __version__,
            "created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
            "scenario_source": req.scenario_source,
            "overrides": req.overrides,
            "scenario": scenario.model_dump(mode="json"),
            "specimen": {"hash": specimen.hash, "origin": specimen.origin, "particles": specimen.n,
                         "bonds": int(len(specimen.bonds))},
            "stability": {**limit.as_dict(), "dt_used": scenario.numeric_dt,
                          "dt_over_limit": scenario.numeric_dt / limit.dt_limit},
            "platen_z0_m": {"bottom": z0[0], "top": z0[1]},
            "engine": {"name": req.engine, **info.as_dict(), "emulates": adapter.emulates(scenario)},
            "profile": {"ranks": profile.ranks, "threads": profile.threads, "timeout_s": profile.timeout_s},
            "fidelity": adapter.fidelity_table(scenario, options) + loadcases.fidelity_rows(adapter, scenario),
            "host": host_info(),
            "allow_unstable": req.allow_unstable,
        }
        log_lines: list[str] = []
        status, failure = STATUS_OK, None
        try:
            specimen.write_csv(job.inputs)
            warnings = adapter.check(job)
            adapter.write_inputs(job)
            argv, env_extra = adapter.command(job)
            meta["command"] = argv
            meta["command_env"] = env_extra
            rerun = job.inputs / "rerun.sh"
            env_words = " ".join(f"{k}={shlex.quote(v)}" for k, v in env_extra.items())
            rerun.write_text(
                "#!/bin/sh\n# Reruns this engine by hand: run from the run directory.\n"
                f'cd "$(dirname "$0")/.."\n{env_words + " " if env_words else ""}{shlex.join(argv)}\n'
            )
            rerun.chmod(0o755)
            meta["inputs_sha256"] = inputs_digest(job.inputs)  # what `demcross rerun` checks for edits
            meta["warnings"] = warnings
            for w in warnings:
                log_lines.append(f"warning: {w}")
                if not req.quiet:
                    print(f"warning: {w}", file=sys.stderr)
            t_setup = time.perf_counter() - t0

            with _progress(req, scenario, adapter, job) as tick:
                rc, t_solve = run_child(argv, env_extra, tmp, job.raw / "engine.log", profile.timeout_s, tick)
            meta["exit_code"] = rc
            engine_text = (job.raw / "engine.log").read_text(errors="replace")
            log_lines.append(adapter.filter_log(engine_text))
            if rc != 0:
                tail = "\n".join(adapter.filter_log(engine_text).strip().splitlines()[-15:])
                raise EngineFailure(f"{req.engine} exited with code {rc}; last lines of its log:\n{tail}")
            t1 = time.perf_counter()
            try:
                results = adapter.read_outputs(job)
                df = dataset.normalise(results.dataset)
            except (ValueError, KeyError) as exc:
                raise EngineFailure(f"{req.engine} output under raw/ is malformed: {exc}") from None
            snapshots.write_frames(tmp, results.snapshots, specimen.radii, specimen.positions)
            check_output_steps(df, scenario, req.engine)
            blowup = dataset.finite_or_blowup(df) or detect_blowup(df, scenario, specimen)
            if blowup:
                raise EngineFailure(f"{req.engine} blew up: {blowup}")
            dataset.write(df, tmp)
            meta["response"] = response.write(df, scenario, specimen, tmp)
            t_parse = time.perf_counter() - t1
            meta["timings_s"] = {"setup": t_setup, "solve": t_solve, "parse": t_parse,
                                 "total": time.perf_counter() - t0, **results.engine_timings}
            meta["summary"] = summarise(df)
        except EngineFailure as exc:
            status, failure = STATUS_ENGINE_FAILURE, exc
        except KeyboardInterrupt:
            status, failure = STATUS_INTERRUPTED, Interrupted("interrupted (Ctrl-C): the engine was stopped")
        except (InputError, OSError):
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        meta["status"] = status
        if failure is not None:
            meta["error"] = str(failure)
            log_lines.append(f"error: {failure}")
        meta.setdefault("timings_s", {"total": time.perf_counter() - t0})
        try:
            (tmp / "log").write_text("\n".join(log_lines) + "\n")
            write_json_atomic(tmp / "run.json", meta)
            publish(tmp, target, req.force)
        except OSError:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
    if failure is not None:
        failure.args = (f"{failure}\nrun directory (status {status}): {target}",)
        raise failure
    return target


def check_output_steps(df, scenario: Scenario, engine: str) -> None:
    """An engine that exits 0 but wrote fewer (or other) rows than asked for has failed."""
    expected = scenario.output_steps()
    got = df["step"].tolist()
    if got != expected:
        missing = sorted(set(expected) - set(got))
        raise EngineFailure(
            f"{engine} output is truncated or malformed: {len(got)} rows, expected {len(expected)}"
            + (f"; first missing step {missing[0]}" if missing else "")
        )


def rerun_request(run_dir: Path, out: Path, force: bool = False) -> RunRequest:
    """A request that repeats a finished run exactly, from its run.json and its own specimen files."""
    from .scenario import validate

    run_dir = Path(run_dir)
    meta_path = run_dir / "run.json"
    if not meta_path.is_file():
        raise InputError(f"{run_dir}: not a run directory (no run.json)")
    meta = json.loads(meta_path.read_text())
    data = meta["scenario"]
    inputs = (run_dir / "inputs").resolve()
    data["specimen"] = {
        "file": str(inputs / "particles.csv"),
        "bonds_file": str(inputs / "bonds.csv"),
        "bond_tolerance": data["specimen"]["bond_tolerance"],
    }
    scenario = validate(data, f"{meta_path}")
    profile = meta.get("profile", {})
    return RunRequest(
        scenario=scenario, engine=meta["engine"]["name"], out=out, force=force,
        ranks=profile.get("ranks"), threads=profile.get("threads"), timeout_s=profile.get("timeout_s"),
        allow_unstable=meta.get("allow_unstable", False), scenario_source=f"rerun of {run_dir}",
        overrides=meta.get("overrides", []),
    )


def summarise(df) -> dict:
    force = df[["top_force_N", "bottom_force_N"]].to_numpy(dtype=float)
    intact = df["bonds_intact"].dropna()
    return {
        "rows": int(len(df)),
        "max_top_force_N": float(force[:, 0].max()),
        "max_bottom_force_N": float(force[:, 1].max()),
        "bonds_intact_first": int(intact.iloc[0]) if len(intact) else None,
        "bonds_intact_last": int(intact.iloc[-1]) if len(intact) else None,
    }


@contextmanager
def _progress(req: RunRequest, scenario: Scenario, adapter, job):
    """A progress bar (steps where the adapter can tell, elapsed time always) on a terminal."""
    if req.quiet or not sys.stderr.isatty():
        yield None
        return
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    with Progress(
        TextColumn(f"{req.engine} {scenario.name}"), BarColumn(), TextColumn("{task.completed}/{task.total} steps"),
        TimeElapsedColumn(), transient=True,
    ) as bar:
        task = bar.add_task("run", total=scenario.time.steps)

        def tick():
            step = adapter.progress(job)
            if step is not None:
                bar.update(task, completed=step)

        yield tick
