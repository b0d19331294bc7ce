"""The pipeline folder of `demcross reproduce`, `smoke` and `calibrate`: its layout, for the workflows
(workflows/*.smk) and Python alike, and the shell commands its jobs run.

    OUT/
      .demcross-output           what kind of pipeline folder this is (demcross/outdir.py)
      .demcross-pipeline.lock    held (flock) by the live demcross pipeline, which it names
      pipeline.json              the workflow's configuration: everything it runs, as data
      runs/{scenario}/{label}/r{real}/   one `demcross run` each: a run directory (demcross/rundir.py)
      runs/{scenario}/{label}/r{real}.stderr   a calibration candidate's messages
      .snakemake/                Snakemake's own: its lock, logs, the SLURM executor's job logs
      report.html, summary.md, comparison.json    (reproduce, smoke)
      calibration.json, calibration.csv, calibrated/, report.html    (calibrate)

`scenario` is a preset name (reproduce, smoke) or a calibration experiment's name, `label` a run label
(demcross.reproduce.run_table) or a calibration candidate's tag, `real` the realisation. Each is a NAME
before it becomes part of a path, and every word a job's shell command is made of is quoted here, so no
value in pipeline.json (nor one given by hand with `--config`) is ever run as code.
"""

from __future__ import annotations

import fcntl
import glob
import json
import os
import re
import shlex
import sys
from contextlib import contextmanager
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

from .errors import InputError
from .records import STATUS_LOST
from .rundir import RunDir

RUN_DIR = "runs/{scenario}/{label}/r{real}"
RUN_JSON = RUN_DIR + "/run.json"
#: a scenario, run label or candidate tag: a folder name that is also a plain shell word (no slash,
#: no leading dot or dash, nothing a shell reads)
NAME_PATTERN = r"[A-Za-z0-9][A-Za-z0-9_.+~-]{0,99}"
NAME = re.compile(NAME_PATTERN)
#: Snakemake's wildcard_constraints for RUN_DIR
WILDCARDS = {"scenario": NAME_PATTERN, "label": NAME_PATTERN, "real": "[0-9]+"}
CONFIG_FILE = "pipeline.json"
LOCK_FILE = ".demcross-pipeline.lock"
# The status of a run.json written for a run whose job ended without writing its own (declared in records.py).
LOST = STATUS_LOST


def check_name(value, what: str) -> str:
    """A scenario, label or tag as a NAME, or an InputError naming it."""
    if not isinstance(value, str) or not NAME.fullmatch(value):
        raise InputError(f"{what} {value!r:.80}: not a name a pipeline folder may hold (letters, digits and "
                         "_ . + ~ -, not first a dot or a dash, at most 100)")
    return value


def run_dir(scenario: str, label: str, real) -> str:
    """The run folder of one job, relative to the pipeline folder."""
    return RUN_DIR.format(scenario=check_name(scenario, "scenario"), label=check_name(label, "run label"),
                          real=int(real))


def run_json(scenario: str, label: str, real) -> str:
    return f"{run_dir(scenario, label, real)}/run.json"


def run_of(path) -> tuple[str, str, int]:
    """(scenario, label, realisation) of a run folder or its run.json, relative to the pipeline folder."""
    parts = Path(path).parts
    if parts and parts[-1] == "run.json":
        parts = parts[:-1]
    if len(parts) != 4 or parts[0] != "runs" or not re.fullmatch(r"r[0-9]+", parts[3]):
        raise ValueError(f"{path}: not a pipeline run folder ({RUN_DIR})")
    return parts[1], parts[2], int(parts[3][1:])


def run_dirs_of(run_jsons) -> list[str]:
    """The run folders of a list of RUN_JSON paths (a rule's input)."""
    return [run_dir(*run_of(p)) for p in run_jsons]


def realisation_overrides(real: int, perturbation: float) -> list[str]:
    """Realisation 0 is the scenario as written; 1..N-1 displace every centre by `perturbation` m, seeded
    by the realisation: the ensemble the comparison's bands are made of."""
    if int(real) == 0:
        return []
    return [f"specimen.perturbation={float(perturbation)!r}", f"specimen.seed={int(real)}"]


def shell_words(*words) -> str:
    """Words for a job's shell command, each quoted: a value is data, never shell syntax."""
    return " ".join(shlex.quote(str(w)) for w in words)


def run_arguments(scenario_source: str, engine: str, out: str, overrides: list[str]) -> str:
    """The quoted arguments of a job's `demcross run` (after `demcross run`)."""
    sets = [a for s in overrides for a in ("--set", s)]
    return shell_words(scenario_source, "--engine", engine, "--out", out, "--force", "--quiet", *sets)


def stand_in_command(run_dir: str, stderr: str) -> str:
    """The quoted command a job runs when `demcross run` refused its run (exit 2): the stand-in run.json,
    written through demcross.records (`python -m demcross.records stand-in`) by the Python that runs the
    workflow, which imports demcross already."""
    return shell_words(sys.executable, "-m", "demcross.records", "stand-in", run_dir, stderr)


def compare_arguments(run_jsons, title: str, missing=(), specimen: str | None = None, check: bool = False) -> str:
    """The quoted arguments of a pipeline's `demcross compare` step, which writes into the pipeline folder."""
    words = [*run_dirs_of(run_jsons), "--out", ".", "--title", title]
    if specimen:
        words += ["--specimen", specimen]
    words += [a for m in missing if m for a in ("--missing", m)]
    if check:
        words.append("--check")
    return shell_words(*words)


def check_run_table(runs) -> dict:
    """config["runs"]: label -> {"engine", "emulates", "overrides"} and optionally "scenario" (a label run on
    that scenario only, not on each of config["presets"]), each label a NAME, the engine and scenario NAMEs and
    the overrides key/value strings (they reach `demcross run --set` quoted, where they are validated)."""
    if not isinstance(runs, dict) or not runs:
        raise InputError(f"pipeline configuration: runs = {runs!r:.80}: expected a table of run labels")
    for label, info in runs.items():
        check_name(label, "run label")
        if not isinstance(info, dict) or not isinstance(info.get("engine"), str):
            raise InputError(f"pipeline configuration: runs.{label}: expected a table with an engine name")
        check_name(info["engine"], f"runs.{label}.engine")
        if info.get("scenario") is not None:
            check_name(info["scenario"], f"runs.{label}.scenario")
        overrides = info.get("overrides") or {}
        if not isinstance(overrides, dict) or not all(isinstance(k, str) and isinstance(v, str)
                                                      for k, v in overrides.items()):
            raise InputError(f"pipeline configuration: runs.{label}.overrides: expected a table of strings")
    return runs


def check_presets(presets) -> list[str]:
    """Scenario names of reproduce and smoke: presets from the registry (a path would leave the folder)."""
    from .scenario import preset_names

    known = preset_names()
    for name in presets:
        if name not in known:
            raise InputError(f"--preset {name!r:.80}: not a preset; known: {', '.join(known)} (a pipeline runs "
                             "presets only: for a scenario file of your own use demcross run)")
    return list(presets)


@dataclass(frozen=True)
class PipelineDir:
    """One pipeline folder and the names of everything in it."""

    path: Path

    @property
    def config_file(self) -> Path:
        return self.path / CONFIG_FILE

    @property
    def lock_file(self) -> Path:
        return self.path / LOCK_FILE

    @property
    def snakemake(self) -> Path:
        return self.path / ".snakemake"

    @property
    def snakemake_locks(self) -> Path:
        return self.snakemake / "locks"

    @property
    def snakemake_logs(self) -> Path:
        return self.snakemake / "log"

    @property
    def slurm_logs(self) -> Path:
        return self.snakemake / "slurm_logs"

    @property
    def report(self) -> Path:
        return self.path / "report.html"

    def run(self, scenario: str, label: str, real) -> RunDir:
        return RunDir(self.path / run_dir(scenario, label, real))

    def runs_of(self, scenario: str | None = None, label: str | None = None) -> Path:
        """The folder of every run (no argument), of a scenario's runs, or of one label's realisations."""
        if scenario is None:
            return self.path / RUN_DIR.split("/")[0]
        if label is None:
            return self.run(scenario, "x", 0).path.parent.parent
        return self.run(scenario, label, 0).path.parent

    def runs(self, config: dict) -> list[tuple[RunDir, dict]]:
        """Every run the pipeline of `config` makes, with its run-table entry and its scenario's name: each label
        on each of the presets, or on its own "scenario" where it names one."""
        scenarios = config.get("presets") or ["smoke"]
        pairs = [(sc, label, info) for sc in scenarios for label, info in config["runs"].items()
                 if info.get("scenario") is None]
        pairs += [(info["scenario"], label, info) for label, info in config["runs"].items()
                  if info.get("scenario") is not None]
        return [(self.run(sc, label, real), {**info, "scenario": sc})
                for sc, label, info in pairs for real in range(config["realisations"])]

    def slurm_logs_of(self, run: RunDir) -> list[Path]:
        """The SLURM executor's job logs of a run: slurm_logs/rule_RULE/WILDCARDS/JOBID.log, the wildcards of
        RUN_DIR joined by "_" (rule `run` of runs.smk, rule `candidate` of calibrate_candidates.smk)."""
        scenario, label, real = run_of(self.relative(run))
        return list(self.slurm_logs.glob(f"rule_*/{glob.escape(f'{scenario}_{label}_{real}')}/*.log"))

    def relative(self, run: RunDir) -> str:
        return str(run.path.relative_to(self.path))

    @contextmanager
    def lock(self, kind: str):
        """Held while a demcross pipeline works in the folder; a second one is refused with a message naming
        the first (its command, pid and start). The kernel drops an flock when its holder dies, so a killed
        pipeline never blocks the next; the file itself stays."""
        fd = os.open(self.lock_file, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                raise InputError(f"--out {str(self.path)!r}: {holder_text(os.pread(fd, 4096, 0))} is working in "
                                 "this folder; wait for it to end or stop it, or choose another --out") from None
            holder = {"pid": os.getpid(), "kind": kind, "command": " ".join(["demcross", *sys.argv[1:]])[:500],
                      "started": datetime.now(timezone.utc).isoformat(timespec="seconds")}
            try:  # who holds it only makes a refusal clearer: a full disk must not stop the pipeline here
                os.ftruncate(fd, 0)
                os.pwrite(fd, (json.dumps(holder) + "\n").encode(), 0)
            except OSError:
                pass
            yield self
        finally:
            os.close(fd)


def holder_text(raw: bytes) -> str:
    """Who holds a pipeline lock, in words, from what it wrote there (anything unreadable: "a pipeline")."""
    try:
        holder = json.loads(raw.decode())
        pid, command, started = int(holder["pid"]), str(holder["command"]), str(holder["started"])
    except (ValueError, KeyError, TypeError, UnicodeDecodeError):
        return "another demcross pipeline"
    shown = "".join(c if c.isprintable() else "?" for c in command)[:200]
    return f"another demcross pipeline ({shown!r}, pid {pid}, started {started})"
