"""The main job (`demcross reproduce`) and the smoke pipeline, as Snakemake workflows run as a child.

Snakemake gives what a sweep of engine runs needs and users already run on clusters: finished runs are
reused, an interrupted pipeline resumes, and a profile (workflows/profiles/slurm) runs it unchanged on
SLURM. Its own progress lines ("N of M steps done") are what the user sees.
"""

from __future__ import annotations

import os
import shlex
import shutil
import subprocess
import sys
from contextlib import contextmanager
from importlib import resources
from pathlib import Path

from . import atomic
from .cluster import SlurmSettings, check_controller
from .errors import EngineFailure, InputError, Interrupted
from .outdir import OutputFolder
from .pipeline import LOST, PipelineDir, check_presets
from .processes import interruption_reason, run_pipeline, signals_interrupt_the_run
from .records import RunRecord
from .rundir import RunDir

WORKFLOWS = "demcross.workflows"


def workflow_file(name: str) -> Path:
    return Path(str(resources.files(WORKFLOWS) / name))


def installed_engines() -> tuple[list[str], dict[str, str]]:
    """Engines that answer their probe, and why the others are missing."""
    from .registry import engine_names, get_adapter

    found, missing = [], {}
    for name in engine_names():
        try:
            adapter = get_adapter(name)
            info = adapter.probe(adapter.default_profile())
        except Exception as exc:  # an adapter that cannot even load is reported, not fatal
            found_ok, detail = False, str(exc)
        else:
            found_ok, detail = info.found, info.detail
        if found_ok:
            found.append(name)
        else:
            missing[name] = detail or "not found"
    return found, missing


def parse_engines(values: list[str] | tuple[str, ...] | None) -> list[str] | None:
    """`--engine a,b` and `--engine a --engine b` are the same list; an unknown name is refused (exit 2)
    before anything starts. None = every installed engine."""
    from .registry import engine_names

    names = []
    for value in values or ():
        for name in value.split(","):
            name = name.strip()
            if not name:
                raise InputError(f"--engine {value!r}: an empty engine name; give names such as reference,liggghts")
            if name not in engine_names():
                raise InputError(f"--engine {name!r}: unknown engine; known: {', '.join(engine_names())}")
            if name not in names:
                names.append(name)
    return names or None


def run_table(engines: list[str], law: str = "nowicki") -> dict[str, dict]:
    """The pipeline's runs, by the label that names their folder: each engine as it is, and for each engine
    whose own law differs from law.model `law` the reference emulating it (the like-for-like oracle),
    labelled `reference~NAME`. The label is only a name: what a run is, is the data beside it."""
    from .registry import get_adapter

    table = {e: {"engine": e, "emulates": None, "overrides": {}} for e in engines}
    for e in engines:
        emulation = get_adapter(e).emulation_for(law)
        if emulation:
            table[f"reference~{e}"] = {"engine": "reference", "emulates": e, "overrides": dict(emulation)}
    return table


def with_emulations(engines: list[str]) -> list[str]:
    """The run labels of these engines (run_table): each engine and the oracles they bring."""
    return list(run_table(engines))


def demcross_command() -> str:
    return f"{shlex.quote(sys.executable)} -m demcross.cli"


#: the kind of pipeline folder (demcross/outdir.py) each workflow writes
WORKFLOW_KINDS = {"reproduce.smk": "reproduce", "smoke.smk": "smoke", "calibrate_candidates.smk": "calibration",
                  "envelope.smk": "envelope"}


def run_workflow(snakefile: str, out: Path | PipelineDir, config: dict, force: bool = False, cores: int = 2,
                 profile: str | None = None, slurm: SlurmSettings | None = None, timeout_s: float | None = None) -> None:
    """Run a pipeline as a child (ended after timeout_s, if given). Its configuration is written to OUT/pipeline.json, so that the same
    pipeline can be run by hand (`snakemake -s ... --configfile OUT/pipeline.json`). `out`: a pipeline folder
    opened with open_pipeline (a calibration holds it over all its batches), or a path, opened here."""
    if not isinstance(out, PipelineDir):
        with open_pipeline(out, WORKFLOW_KINDS[snakefile]) as layout:
            return run_workflow(snakefile, layout, config, force, cores, profile, slurm, timeout_s)
    layout = out
    slurm = slurm or SlurmSettings()
    atomic.write_json(layout.config_file, {"demcross": demcross_command(), **config, "slurm": slurm.pipeline_config()})
    profile_path = checked_profile(profile)
    argv = [sys.executable, "-m", "snakemake", "-s", str(workflow_file(snakefile)), "--directory", str(layout.path),
            "--profile", str(profile_path), "--configfile", str(layout.config_file)]
    if profile_executor(profile_path) == "slurm":
        argv += slurm.snakemake_args()
    else:
        argv += ["--cores", str(cores), "--resources", f"engine_runs={cores}"]
    if force:
        argv.append("--forceall")
    runs = layout.runs(config)
    clear_lost_runs(runs)
    rc = _snakemake(layout, argv, timeout_s)
    if rc != 0:
        lost = mark_lost_runs(runs, layout)
        if lost:
            print(f"demcross: {len(lost)} run(s) ended without a result (job cancelled, failed or over its time "
                  f"limit): {', '.join(layout.relative(r) for r in lost)}. They are failed runs in the report; "
                  "the same command runs them again.", file=sys.stderr)
            rc = _snakemake(layout, [a for a in argv if a != "--forceall"], timeout_s)  # the report, now that every run has a result
    if rc != 0:
        raise EngineFailure(f"the {snakefile} pipeline failed (snakemake exit {rc}); "
                            f"its log is under {layout.snakemake_logs}")


@contextmanager
def open_pipeline(out: Path, kind: str):
    """The pipeline folder at `out`, claimed for `kind` (demcross/outdir.py) and locked for as long as the
    pipeline lives (PipelineDir.lock: a second pipeline there is refused, naming this one). Ctrl-C, SIGTERM
    and SIGHUP interrupt it as they interrupt a run (exit 130, the folder resumable)."""
    folder = OutputFolder.of(out, kind)
    with signals_interrupt_the_run():
        folder.claim()
        layout = PipelineDir(folder.path)
        with layout.lock(kind):
            yield layout


def _snakemake(layout: PipelineDir, argv: list[str], timeout_s: float | None = None) -> int:
    clear_stale_snakemake_lock(layout, argv)
    try:
        return run_pipeline(argv, timeout_s=timeout_s)
    except KeyboardInterrupt as exc:
        raise Interrupted(f"interrupted ({interruption_reason(exc)}): the pipeline's jobs were stopped and its "
                          "finished runs kept; run the same command again to resume") from None


def _ancestors() -> set[int]:
    """This process and those it runs under (the user's shell may well sit in the folder)."""
    found, pid = set(), os.getpid()
    while pid > 1 and pid not in found:
        found.add(pid)
        try:
            with open(f"/proc/{pid}/stat", "rb") as f:
                pid = int(f.read().rsplit(b")", 1)[1].split()[1])
        except (OSError, IndexError, ValueError):
            break
    return found


def working_in(folder: Path) -> list[tuple[int, str]]:
    """Snakemake or demcross processes (not this one, nor what it runs under, nor a guard) whose working
    folder is `folder` or inside it: a Snakemake run by hand there, or a job of a pipeline that outlived
    it. (pid, command line)."""
    found, skip = [], _ancestors()
    for entry in os.scandir("/proc"):
        if not entry.name.isdigit() or int(entry.name) in skip:
            continue
        try:
            cwd = Path(os.readlink(f"/proc/{entry.name}/cwd"))
            with open(f"/proc/{entry.name}/cmdline", "rb") as f:
                command = f.read().replace(b"\0", b" ").decode(errors="replace").strip()
        except OSError:
            continue
        if not (cwd == folder or folder in cwd.parents):
            continue
        if ("snakemake" in command or "demcross" in command) and "guard.py" not in command:
            found.append((int(entry.name), command))
    return found


def clear_stale_snakemake_lock(layout: PipelineDir, argv: list[str]) -> None:
    """Snakemake's own lock, left by a Snakemake that was killed, is removed (`snakemake --unlock`) when
    nothing holds the folder: this demcross holds its pipeline lock, and no process works in the folder."""
    try:
        locked = any(layout.snakemake_locks.iterdir())
    except OSError:
        return
    if not locked:
        return
    busy = working_in(layout.path)
    if busy:
        pid, command = busy[0]
        raise InputError(f"--out {str(layout.path)!r}: a process works in it (pid {pid}: {command[:120]}) and "
                         "Snakemake's lock is held; wait for it to end or stop it, or choose another --out")
    unlock = [a for a in argv if a not in ("--forceall",)] + ["--unlock"]
    proc = subprocess.run(unlock, stdin=subprocess.DEVNULL, capture_output=True, text=True)
    if proc.returncode != 0:
        raise EngineFailure(f"--out {str(layout.path)!r}: Snakemake's stale lock could not be removed "
                            f"(snakemake --unlock, exit {proc.returncode}): {proc.stderr.strip()[-300:]}")
    print(f"demcross: removed the lock a stopped pipeline left in {layout.snakemake_locks}", file=sys.stderr)


def slurm_job_of(layout: PipelineDir, run: RunDir) -> tuple[str, str, Path] | None:
    """The last SLURM job of a run (id, state from sacct, log), from the SLURM executor's log folder
    (PipelineDir.slurm_logs_of)."""
    logs = sorted(layout.slurm_logs_of(run), key=lambda p: p.stat().st_mtime)
    if not logs:
        return None
    job = logs[-1].stem
    try:
        state = subprocess.run(["sacct", "-n", "-X", "-P", "-j", job, "-o", "State"], capture_output=True,
                               text=True, timeout=30).stdout.strip() or "in an unknown state"
    except (OSError, subprocess.SubprocessError):
        state = "in an unknown state"
    return job, state, logs[-1]


def clear_lost_runs(runs: list[tuple[RunDir, dict]]) -> None:
    """A run that was lost last time is run again: its stand-in run.json goes."""
    for run, _ in runs:
        if not run.run_json.is_file():
            continue
        try:
            lost = RunRecord.read(run.path).status == LOST
        except InputError:  # not a run.json demcross wrote: not a stand-in of its own either
            continue
        if lost:
            shutil.rmtree(run.path)


def mark_lost_runs(runs: list[tuple[RunDir, dict]], layout: PipelineDir) -> list[RunDir]:
    """Give each run whose job ended without a run.json a stand-in one, so the report lists it as failed."""
    lost = []
    for run, info in runs:
        if run.run_json.exists():
            continue
        run.path.mkdir(parents=True, exist_ok=True)
        job = slurm_job_of(layout, run)
        why = (f"SLURM job {job[0]} ended {job[1]} without a result; its log: {job[2]}" if job else
               f"the run's job ended without a result (cancelled, failed or over its time limit); "
               f"Snakemake's log under {layout.snakemake_logs} says which")
        meta = {"status": LOST, "engine": {"name": info["engine"], "emulates": info["emulates"]},
                "scenario": {"name": info["scenario"]}, "specimen": {"hash": "none: the job was lost"},
                "error": why}
        RunRecord.of(meta).write(run.path)
        lost.append(run)
    return lost


def checked_profile(profile: str | None) -> Path:
    """The profile's folder; for a SLURM profile, only once a controller answers (fail fast: nothing is
    written or submitted otherwise)."""
    path = profile_dir(profile or "local")
    if profile_executor(path) == "slurm":
        check_controller()
    return path


def profile_dir(profile: str) -> Path:
    """A profile shipped under workflows/profiles, or a folder of the user's own."""
    shipped = workflow_file(f"profiles/{profile}")
    if "/" not in profile and shipped.is_dir():
        return shipped
    if Path(profile).is_dir():
        return Path(profile).resolve()
    names = sorted(p.name for p in Path(str(resources.files(WORKFLOWS) / "profiles")).iterdir() if p.is_dir())
    raise InputError(f"--profile {profile!r}: neither a shipped profile ({', '.join(names)}) nor a folder")


def profile_executor(profile: Path) -> str:
    import yaml

    try:
        return str((yaml.safe_load((profile / "config.yaml").read_text()) or {}).get("executor", "local"))
    except (OSError, yaml.YAMLError) as exc:
        raise InputError(f"--profile {profile}: cannot read its config.yaml: {exc}") from None


def choose_engines(engines: list[str] | None, law: str = "nowicki") -> tuple[list[str], dict[str, str]]:
    """The installed engines that run law.model `law` (of `engines`, or all), and why the others are missing."""
    from .registry import get_adapter

    found, missing = installed_engines()
    for name in list(found):
        if law not in get_adapter(name).laws:
            found.remove(name)
            missing[name] = f"does not run law.model = {law!r}"
    chosen = [e for e in (engines or found) if e in found]
    for e in engines or []:
        if e not in found:
            print(f"demcross: engine {e} is not available ({missing.get(e, 'unknown')}): left out", file=sys.stderr)
    if missing:
        print("demcross: engines left out: " + ", ".join(f"{k} ({v})" for k, v in missing.items()),
              file=sys.stderr)
    if not chosen:
        raise EngineFailure("no engine to run: " + (", ".join(engines) if engines else "none is installed"))
    return chosen, missing


REPORT_TITLES = {"nowicki": "demcross: reproduction of Nowicki cube crush",
                 "parallel-bond": "demcross: the parallel bond on every engine that runs it"}


def reproduce(out: Path, force: bool = False, engines: list[str] | None = None, realisations: int = 5,
              presets: tuple[str, ...] | None = None, cores: int = 2, profile: str | None = None,
              slurm: SlurmSettings | None = None, law: str = "nowicki") -> Path:
    """The reproduction of law.model `law`: its presets (the law module's REPRODUCTION unless given, each of
    that law) on every installed engine that runs it and the reference emulating each engine's own law."""
    from . import laws
    from .scenario import load_scenario

    module = laws.law_module(law)
    presets = tuple(check_presets(presets or module.REPRODUCTION))
    OutputFolder.of(out, "reproduce").check()
    checked_profile(profile)
    for name in presets:
        model = load_scenario(name).law.model
        if model != law:
            raise InputError(f"--preset {name}: its law.model is {model!r}, not the reproduction's {law!r} (--law)")
    chosen, missing = choose_engines(engines, law)
    print(f"demcross: reproducing {', '.join(presets)} on {', '.join(chosen)}, {realisations} realisations each",
          file=sys.stderr)
    run_workflow("reproduce.smk", out, {
        "runs": run_table(chosen, law), "presets": list(presets), "realisations": realisations,
        "missing": list(missing), "title": REPORT_TITLES.get(law, f"demcross: {law}"), "specimen": presets[0],
    }, force=force, cores=cores, profile=profile, slurm=slurm)
    return Path(out) / "report.html"


def smoke(out: Path, engines: list[str] | None = None, realisations: int = 3, cores: int = 2,
          profile: str | None = None, slurm: SlurmSettings | None = None) -> Path:
    OutputFolder.of(out, "smoke").check()
    checked_profile(profile)
    chosen, _ = choose_engines(engines)
    run_workflow("smoke.smk", out, {"runs": run_table(chosen), "realisations": realisations}, force=True,
                 cores=cores, profile=profile, slurm=slurm)
    return Path(out) / "report.html"
