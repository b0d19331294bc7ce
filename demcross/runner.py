"""One run, end to end: scenario -> specimen -> inputs -> engine child process -> dataset + run.json.

A run directory (demcross/rundir.py: its layout, its lock, how it is published) is built under a
temporary name beside its target and renamed into place only when it is complete (finished, failed or
interrupted, each marked in run.json), so a crash never leaves a half-written dataset and an existing
run is never overwritten silently. The engine's processes (demcross/processes.py) never outlive the run.
"""

from __future__ import annotations

import math
import os
import platform
import shlex
import shutil
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from datetime import datetime, timezone
from pathlib import Path

from . import __version__, budget, dataset, events, fragments, laws, loadcases, response, snapshots
from .errors import EngineFailure, InputError, Interrupted
from .blowup import detect_blowup
from .engine import Job
from .laws.shared import initial_platen_z, sphere_mass
from .processes import interruption_reason, run_child, signals_deferred, signals_interrupt_the_run
from .rundir import RunDir, RunTarget
from .records import STATUS_ENGINE_FAILURE, STATUS_INTERRUPTED, STATUS_OK, RunRecord
from .runs import read_run_meta, refuse_stand_in
from .scenario import Scenario
from .shapes import ShapeGeometry
from .specimen import Specimen, build_specimen, inputs_digest
from .stability import (EIGEN_SKIP_MIN_SPHERES, LIMIT_TOLERANCE, TimeStep, damping_of, dt_for_accuracy, dt_upper_bound, engine_stiffness,
                        largest_dt_over_limit_for_accuracy, platen_error_constant, predicted_error, prescribed_spheres,
                        scenario_limit)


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
    # a rerun's specimen is its source's spheres as a file; this is the shape they were carved as (its
    # run.json["response"]["geometry"]), so that the response divides by the carved cross-section
    carved: ShapeGeometry | None = None


def check_launch(req: RunRequest) -> None:
    """--timeout, --ranks and --threads, for the CLI and for workflows that build a RunRequest alike."""
    from .registry import get_adapter

    timeout = req.timeout_s
    if timeout is not None:
        if isinstance(timeout, bool) or not isinstance(timeout, (int, float)):
            raise InputError(f"--timeout {timeout!r}: must be a number of seconds")
        if not (math.isfinite(timeout) and timeout > 0):
            raise InputError(f"--timeout {timeout:g}: must be a finite number of seconds above 0 "
                             "(leave --timeout out for no timeout)")
    adapter = get_adapter(req.engine)
    for knob in ("ranks", "threads"):
        value = getattr(req, knob)
        if value is None:
            continue
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise InputError(f"--{knob} {value!r}: must be a whole number >= 1")
        if value > 1 and not adapter.supports.get(knob):
            raise InputError(f"--{knob} {value}: the {req.engine} adapter does not take {knob}")
    if req.ranks is not None and req.ranks > 1:
        check_ranks_fit(req.ranks)


def check_ranks_fit(ranks: int) -> None:
    """More ranks than cores only slow a run down, unless a launcher places them on other machines:
    inside a SLURM allocation mpirun places them on the CPUs the allocation holds."""
    if os.environ.get("SLURM_JOB_ID"):
        # mpirun places the ranks on the CPUs this job step holds (Snakemake's executor runs each run as
        # `srun -n1 -c N`: one task of N CPUs), demcross.cluster.slurm_mpi_env
        env = os.environ
        tasks, per_task = env.get("SLURM_NTASKS", ""), env.get("SLURM_CPUS_PER_TASK", "") or "1"
        if not (tasks.isdigit() and per_task.isdigit()):
            return
        cpus = int(tasks) * int(per_task)
        if ranks > cpus:
            raise InputError(f"--ranks {ranks}: this SLURM allocation (job {env['SLURM_JOB_ID']}) has {tasks} tasks "
                             f"of {per_task} CPUs each; ask for more (e.g. srun -n1 -c {ranks}, or sbatch -c {ranks}) "
                             "or use fewer ranks")
        return
    cores = len(os.sched_getaffinity(0))
    if ranks > cores:
        raise InputError(
            f"--ranks {ranks}: this machine has {cores} cores available, and more ranks than cores only slow "
            f"a run down here; use --ranks {cores} or fewer, or run it on a cluster inside a SLURM allocation "
            f"(salloc -n {ranks} demcross run ..., or an sbatch script with -n {ranks}), where mpirun places "
            "the ranks on the allocated nodes"
        )


def resolve_dt(scenario: Scenario, specimen: Specimen, allow_unstable: bool,
               emulated=None, solve: bool = False) -> tuple[Scenario, TimeStep]:
    """Replace dt = "auto" by the largest dt whose predicted error meets time.accuracy (or, when
    time.safety is given, by safety x limit); refuse an explicit dt above the limit. The limit counts a
    platen spring on the spheres a platen can reach within the run, so it needs the run's length: for
    "auto" that is bounded with an upper bound of any limit of this specimen. `emulated`: the engine's
    own law where it differs (Adapter.emulated_law), whose stiffnesses then set the limit. An explicit dt
    below the Gershgorin bound of the limit (a rigorous lower bound, O(bonds)) is stable without the
    eigen-solve, which is then skipped on a specimen of EIGEN_SKIP_MIN_SPHERES or more unless `solve`
    (below that size the solve costs less than a second and run.json keeps the limit); a dt at the limit
    (within LIMIT_TOLERANCE) is refused as above it."""
    spec, law = scenario.time, scenario.law
    stiffness = engine_stiffness(specimen, emulated)
    prescribed = prescribed_spheres(specimen, scenario)  # gripped spheres leave the eigenproblem
    resolved = scenario
    if spec.dt == "auto":
        rule = "safety" if spec.safety is not None else "accuracy"
        fraction = spec.safety if spec.safety is not None else largest_dt_over_limit_for_accuracy(spec.accuracy)
        duration = spec.steps * fraction * dt_upper_bound(specimen, scenario, stiffness, prescribed)
    else:
        rule, duration = "explicit", spec.steps * float(spec.dt)
    limit = None
    if rule == "explicit" and not solve and specimen.n >= EIGEN_SKIP_MIN_SPHERES:
        bound = scenario_limit(specimen, scenario, duration, stiffness, prescribed, eigen=False)
        limit = bound if float(spec.dt) < bound.dt_gershgorin * (1.0 - LIMIT_TOLERANCE) else None
    if limit is None:
        limit = scenario_limit(specimen, scenario, duration, stiffness, prescribed)
    # the error law's platen term for this loading and these walls
    platen = platen_error_constant(scenario.loading, limit, law.wall_to_bond_stiffness)
    damping = damping_of(law)  # and its damping term's weight
    if rule in ("safety", "accuracy"):
        chosen = (spec.safety * limit.dt_limit if rule == "safety" else
                  dt_for_accuracy(spec.accuracy, limit, platen, damping))
        resolved = scenario.model_copy(update={"time": spec.model_copy(update={"dt": chosen})})
    elif spec.dt >= limit.dt_limit * (1.0 - LIMIT_TOLERANCE) and not allow_unstable:
        raise InputError(
            f"time.dt = {spec.dt:g} s is {'at' if spec.dt <= limit.dt_limit else 'above'} this specimen's stability limit "
            f"{limit.dt_limit:.4g} s (2/omega_max of the linearised bonded system, platen springs on the "
            f"{limit.spheres_in_platen_reach:.0f} spheres a platen can reach); use dt = \"auto\" "
            f"(time.accuracy = {spec.accuracy:g}: {dt_for_accuracy(spec.accuracy, limit, platen, damping):.4g} s) "
            "or pass --allow-unstable to run it anyway"
        )
    dt = float(resolved.time.dt)
    return resolved, TimeStep(limit=limit, dt=dt, rule=rule, accuracy_target=spec.accuracy if rule == "accuracy" else None,
                              predicted_error=predicted_error(dt, limit, platen, damping), platen_constant=platen,
                              damping=damping)


class Stages:
    """Seconds per stage of the set-up and the parse, each from the end of the one before."""

    def __init__(self, t0: float):
        self.last = t0
        self.parts: dict[str, dict[str, float]] = {"setup": {}, "parse": {}}

    def restart(self, t: float) -> None:
        self.last = t

    def mark(self, phase: str, stage: str) -> None:
        now = time.perf_counter()
        self.parts[phase][stage] = now - self.last
        self.last = now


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


def execute(req: RunRequest) -> Path:
    """Run one scenario on one engine into req.out; returns the run directory.

    SIGTERM and SIGHUP end it as Ctrl-C does: the engine is stopped, the run published as interrupted.
    """
    check_launch(req)
    with signals_interrupt_the_run():
        return _execute(req)


def _execute(req: RunRequest) -> Path:
    """Run one scenario on one engine into req.out; returns the run directory."""
    from .registry import get_adapter

    t0 = time.perf_counter()
    adapter = get_adapter(req.engine)
    options = adapter.parse_options(req.scenario)
    laws.check(adapter, req.scenario)  # the engine runs this law (exit 2 naming the parts it lacks)
    knobs = {k: getattr(req, k) for k in ("ranks", "threads") if getattr(req, k) is not None}  # check_launch checked them
    profile = replace(adapter.default_profile(), **knobs, timeout_s=req.timeout_s)

    out = RunTarget.of(req.out)
    out.check(req.force)
    out.prepare_parent()
    target = out.path

    stages = Stages(t0)  # where set-up and parse spend their time: run.json timings_breakdown_s
    budget.check(req.scenario, req.engine, req.limits)
    specimen = build_specimen(req.scenario)
    if req.carved is not None:
        specimen.extra["geometry"] = req.carved
    stages.mark("setup", "specimen")
    loadcases.check(adapter, req.scenario, specimen)  # the engine runs this case; the case's own refusals
    # an engine whose law deviates (ESyS's binned stiffnesses) is held to the limit of its own stiffnesses
    emulated = adapter.emulated_law(req.scenario, specimen, options)
    scenario, limit = resolve_dt(req.scenario, specimen, req.allow_unstable, emulated)
    stages.mark("setup", "stability")
    info = adapter.probe(profile)
    if not info.found:
        raise EngineFailure(f"engine {req.engine!r} is not available: {info.detail}")
    z0 = initial_platen_z(specimen.positions[:, 2], specimen.radii, scenario.loading.platen_gap)

    try:
        return _execute_locked(req, adapter, options, profile, target, specimen, scenario, limit, info, z0, t0,
                               stages)
    except OSError as exc:
        # disk full or a folder made read-only mid-run: the partial folder is gone, earlier runs untouched
        raise EngineFailure(
            f"could not write the run directory {str(target)!r}: {exc.strerror or exc}"
            f"{f' ({exc.filename})' if getattr(exc, 'filename', None) else ''}; nothing was published"
        ) from None


def _execute_locked(req, adapter, options, profile, target, specimen, scenario, limit, info, z0, t0,
                    stages: Stages) -> Path:
    out = RunTarget(target)
    with out.lock():
        run_dir = out.start()
        tmp = run_dir.path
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
                          "dt_over_limit": scenario.numeric_dt / limit.dt_limit if limit.limit.eigen_solved else None,
                          "dt_over_gershgorin_bound": scenario.numeric_dt / limit.limit.dt_gershgorin},
            "platen_z0_m": {"bottom": z0[0], "top": z0[1]},
            "engine": {"name": req.engine, **info.as_dict(), "emulates": adapter.emulates(scenario)},
            "profile": {"ranks": profile.ranks, "threads": profile.threads, "timeout_s": profile.timeout_s},
            "fidelity": adapter.fidelity_table(scenario, options) + loadcases.fidelity_rows(adapter, scenario),
            "host": host_info(),
            "allow_unstable": req.allow_unstable,
            "timings_breakdown_s": stages.parts,  # filled in as the run goes, so a failed run has its part too
        }
        log_lines: list[str] = []
        status, failure = STATUS_OK, None
        stages.mark("setup", "probe_and_run_json")
        try:
            # the specimen's CSVs are formatted outside the GIL while the adapter writes its own inputs (no
            # adapter reads them before the engine starts): at 1e6 spheres both take seconds
            with ThreadPoolExecutor(1) as pool:
                csv_written = pool.submit(specimen.write_csv, job.inputs)
                warnings = adapter.check(job)
                adapter.write_inputs(job)
                stages.mark("setup", "engine_inputs")
                csv_written.result()
                stages.mark("setup", "specimen_csv_after_engine_inputs")
            argv, env_extra = adapter.command(job)
            meta["command"] = argv
            meta["command_env"] = env_extra
            rerun = run_dir.rerun_script
            env_words = " ".join(f"{k}={shlex.quote(v)}" for k, v in env_extra.items())
            rerun.write_text(
                "#!/bin/sh\n# Reruns this engine by hand: run from the run directory.\n"
                f'cd "$(dirname "$0")/.."\n{env_words + " " if env_words else ""}{shlex.join(argv)}\n'
            )
            rerun.chmod(0o755)
            meta["inputs_sha256"] = inputs_digest(job.inputs)  # what `demcross rerun` checks for edits
            stages.mark("setup", "inputs_digest")
            meta["warnings"] = warnings
            for w in warnings:
                log_lines.append(f"warning: {w}")
                if not req.quiet:
                    print(f"warning: {w}", file=sys.stderr)
            t_setup = time.perf_counter() - t0

            with _progress(req, scenario, adapter, job) as tick:
                rc, t_solve = run_child(argv, env_extra, tmp, run_dir.engine_log, profile.timeout_s, tick)
            meta["exit_code"] = rc
            engine_text = run_dir.engine_log.read_text(errors="replace")
            log_lines.append(adapter.filter_log(engine_text))
            if rc != 0:
                tail = "\n".join(adapter.filter_log(engine_text).strip().splitlines()[-15:])
                raise EngineFailure(f"{req.engine} exited with code {rc}; last lines of its log:\n{tail}")
            t1 = time.perf_counter()
            stages.restart(t1)
            try:
                results = adapter.read_outputs(job)
                df = laws.complete(dataset.normalise(results.dataset), scenario)
            except (ValueError, KeyError) as exc:
                raise EngineFailure(f"{req.engine} output under raw/ is malformed: {exc}") from None
            stages.mark("parse", "read_outputs")
            frames = results.snapshots
            try:  # the snapshots are written also when the checks below fail: they show what went wrong
                check_output_steps(df, scenario, req.engine)
                blowup = dataset.finite_or_blowup(df) or detect_blowup(
                    df, scenario, specimen, adapter.initial_strain(scenario, specimen, options))
                if blowup:
                    raise EngineFailure(f"{req.engine} blew up: {blowup}")
                stages.mark("parse", "blowup_check")
                run_events, meta["events"] = events.publish(results.events, df, len(specimen.bonds), tmp, req.engine)
                meta["events"]["fidelity"] = adapter.events_fidelity(scenario, options)
                stages.mark("parse", "events")
                df, frames, meta["fragments"] = fragments.publish(
                    df, frames, specimen.bonds, sphere_mass(specimen.radii, scenario.law.density), run_events, tmp)
                stages.mark("parse", "fragments")
            finally:
                snapshots.write_frames(tmp, frames, specimen.radii, specimen.positions)
                stages.mark("parse", "snapshots")
            dataset.write(df, tmp)
            meta["response"] = response.write(df, scenario, specimen, tmp)
            stages.mark("parse", "dataset_and_response")
            t_parse = time.perf_counter() - t1
            meta["timings_s"] = {"setup": t_setup, "solve": t_solve, "parse": t_parse,
                                 "total": time.perf_counter() - t0, **results.engine_timings}
            meta["summary"] = summarise(df)
        except EngineFailure as exc:
            status, failure = STATUS_ENGINE_FAILURE, exc
        except KeyboardInterrupt as exc:  # Ctrl-C, SIGTERM, SIGHUP
            status, failure = STATUS_INTERRUPTED, Interrupted(
                f"interrupted ({interruption_reason(exc)}): the engine was stopped")
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        with signals_deferred():
            _publish(out, run_dir, meta, status, failure, log_lines, t0, req.force)
    if failure is not None:
        failure.args = (f"{failure}\nrun directory (status {status}): {target}",)
        raise failure
    return target


def _publish(out: RunTarget, run_dir: RunDir, meta: dict, status: str, failure, log_lines: list[str], t0: float,
             force: bool) -> None:
    """Mark the finished, failed or interrupted run in run.json and put it in place; on any error the
    partial folder goes and nothing is published."""
    meta["status"] = status
    if failure is not None:
        meta["error"] = str(failure)
        log_lines.append(f"error: {failure}")
    meta.setdefault("timings_s", {"total": time.perf_counter() - t0})
    try:
        run_dir.log.write_text("\n".join(log_lines) + "\n")
        RunRecord.of(meta).write(run_dir.path)
        out.publish(run_dir.path, force)
    except BaseException:
        shutil.rmtree(run_dir.path, ignore_errors=True)
        raise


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

    source = RunDir.open(run_dir)
    meta = read_run_meta(source.path)
    meta_path = source.run_json
    refuse_stand_in(meta, meta_path)
    data = meta["scenario"]
    inputs = source.inputs.resolve()
    data["specimen"] = {
        "file": str(inputs / "particles.csv"),
        "bonds_file": str(inputs / "bonds.csv"),
        "bond_tolerance": data["specimen"]["bond_tolerance"],
    }
    scenario = validate(data, f"{meta_path}")
    response = meta.get("response")  # None: a run from before shapes, or a failed one
    if response is not None and not isinstance(response, dict):
        raise InputError(f"{meta_path}: response is a {type(response).__name__}: expected a table with the "
                         "specimen's carved geometry")
    geometry = None if response is None else response.get("geometry")
    carved = None if geometry is None else ShapeGeometry.from_dict(geometry, f"{meta_path}: response.geometry")
    profile = meta.get("profile", {})
    return RunRequest(
        scenario=scenario, engine=meta["engine"]["name"], out=out, force=force,
        ranks=profile.get("ranks"), threads=profile.get("threads"), timeout_s=profile.get("timeout_s"),
        allow_unstable=meta.get("allow_unstable", False), scenario_source=f"rerun of {run_dir}",
        overrides=meta.get("overrides", []), carved=carved,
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
