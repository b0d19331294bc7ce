"""What an engine adapter is, and which adapters are installed: the one interface between the core and adapters/.

As in ASE's file-IO calculators, an adapter is the engine *template* -- how to write the inputs for a
scenario (`write_inputs`), which command runs them (`command`), how to read the results back
(`read_outputs`, pure: it returns `Results` and writes nothing) -- and it is kept apart from the frozen
*profile* (`Profile`: which binary, which launcher and its environment, how many ranks or threads, the
timeout, `version()`). An engine whose law differs from the paper's says how, as data, in
`emulated_law`, which the reference engine then runs. The runner (demcross/runner.py) owns everything
else: run directories, child processes, timeouts, writing the dataset and the snapshots.

The core (everything in demcross/ but adapters/) never imports an adapter module: it holds adapters by
this interface and finds them by name in demcross/registry.py. tests/test_imports.py keeps it so.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from enum import Enum
from pathlib import Path
from typing import ClassVar

import numpy as np
import pandas as pd
from pydantic import BaseModel, ConfigDict, ValidationError

from demcross.errors import InputError
from demcross.rundir import RunDir
from demcross.scenario import Scenario
from demcross.snapshots import SnapshotFrame
from demcross.specimen import Specimen


class Level(str, Enum):
    EXACT = "exact"
    APPROXIMATED = "approximated"
    UNSUPPORTED = "unsupported"


#: the parts of a break event an engine may know exactly, approximately or not (Adapter.events_fidelity)
EVENT_PARTS = {
    "step": "the step whose break test broke the bond",
    "bond": "which bond, and its two spheres",
    "position": "the midpoint of its two centres at the break",
    "mode": "tension, compression or shear",
    "at_break": "what the bond carried at the break (extension, forces, stresses)",
}


@dataclass
class FidelityItem:
    part: str
    level: Level
    how: str  # for approximated: how, and how much it changes the result; for exact: why it is

    def as_dict(self, parts: Mapping[str, str]) -> dict:
        """The fidelity table's row; `parts`: the law's PARTS (demcross/laws/), what each part must do."""
        return {"part": self.part, "law": parts[self.part], "level": self.level.value, "how": self.how}


@dataclass(frozen=True)
class Mpirun:
    """Open MPI's mpirun, the one launcher of engines that run as several processes."""

    program: str = "mpirun"
    #: True: always --oversubscribe; None: only when more processes than this machine's cores
    oversubscribe: bool | None = None

    def argv(self, processes: int) -> list[str]:
        over = self.oversubscribe if self.oversubscribe is not None else processes > (os.cpu_count() or 1)
        return [self.program, *(["--oversubscribe"] if over else []), "-np", str(processes)]

    def env(self) -> dict[str, str]:
        return mpirun_env()


# In a profile's version_argv, the word that stands for the binary found on PATH.
BINARY = "{binary}"


@dataclass(frozen=True)
class Profile:
    """How to launch an engine on this machine: kept apart from what the engine is asked to do.

    Frozen: the runner derives the run's profile once, dataclasses.replace(adapter.default_profile(),
    ranks=..., threads=..., timeout_s=...), and nothing changes it afterwards.
    """

    binary: str | None = None
    launcher: Mpirun | None = None  # used when a run needs more than one process
    ranks: int = 1
    threads: int = 1
    timeout_s: float | None = None
    env: Mapping[str, str] = field(default_factory=dict)  # extra environment of every launch
    version_argv: tuple[str, ...] = ()  # a command printing the version (BINARY: the binary found)
    version_pattern: str = r"(\S.*)"  # its first group is the version

    def found_binary(self) -> str | None:
        return which(self.binary) if self.binary else None

    def launch(self, argv: list[str], env: Mapping[str, str] | None = None,
               processes: int = 1) -> tuple[list[str], dict[str, str]]:
        """The engine's argv under the launcher (when it needs more than one process) and the whole extra
        environment: the launcher's, the profile's, then the adapter's own."""
        argv, merged = list(argv), {}
        # inside a SLURM job a process started without mpirun aborts in MPI_Init (docs/cluster.md)
        if processes > 1 or (self.launcher is not None and in_slurm_job()):
            if self.launcher is None:
                raise InputError(f"{processes} processes need a launcher (mpirun), and this profile has none")
            argv = self.launcher.argv(processes) + argv
            merged.update(self.launcher.env())
        merged.update(self.env)
        merged.update(env or {})
        return argv, merged

    def version(self) -> str | None:
        """The engine's version from version_argv, None when it cannot be run or says none. Never raises."""
        if not self.version_argv:
            return None
        binary = self.found_binary() or self.binary
        argv = [binary if word == BINARY else word for word in self.version_argv]
        if None in argv:
            return None
        try:
            proc = subprocess.run(argv, capture_output=True, text=True, timeout=60, stdin=subprocess.DEVNULL)
        except (OSError, subprocess.TimeoutExpired):
            return None
        found = re.search(self.version_pattern, proc.stdout + proc.stderr)
        return found.group(1).strip() if proc.returncode == 0 and found else None


@dataclass
class EngineInfo:
    name: str
    found: bool
    version: str | None = None
    binary: str | None = None
    detail: str = ""
    #: the engine's own packages or modules, where it lists them (LAMMPS: `lmp -h`'s installed packages)
    packages: list[str] | None = None

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass
class Job:
    """One run being prepared: what the adapter needs to write inputs and read outputs.

    `run_dir` is the temporary folder the runner renames into place when the run is finished.
    Platen heights at t=0 and the resolved (numeric) dt are already in here: adapters never
    recompute a physical rule.
    """

    scenario: Scenario
    specimen: Specimen
    run_dir: Path
    profile: Profile
    platen_z0: tuple[float, float]  # bottom, top at t = 0
    options: BaseModel | None = None  # the adapter's validated [engines.NAME] table

    @property
    def inputs(self) -> Path:
        return RunDir(self.run_dir).inputs

    @property
    def raw(self) -> Path:
        return RunDir(self.run_dir).raw

    @property
    def dt(self) -> float:
        return self.scenario.numeric_dt

    def write_platen_path(self, path: Path, count: int) -> Path:
        """Both platen faces at steps 0..count-1 (demcross.laws.shared.platen_travel), for engine scripts that aim
        their platens at them step by step."""
        from demcross.laws.shared import platen_heights

        ld = self.scenario.loading
        bottom, top = platen_heights(np.arange(count) * self.dt, *self.platen_z0, ld.motion, ld.acceleration,
                                     ld.velocity)
        pd.DataFrame({"step": np.arange(count), "bottom_z": bottom, "top_z": top}).to_csv(
            path, index=False, float_format="%.17g")
        return path


@dataclass(frozen=True)
class Results:
    """What an adapter read back from one run, without writing anything: the dataset (built by
    demcross.dataset.table), the snapshot frames, what the engine itself reports about its time, and the
    break events (built by demcross.events.table, usually through events.read_break_logs from the
    engine's break log; None only for an engine that cannot tell which bonds broke). The runner writes
    the dataset, the snapshots and the events into the run directory."""

    dataset: pd.DataFrame
    snapshots: tuple[SnapshotFrame, ...] = ()
    engine_timings: Mapping[str, float] = field(default_factory=dict)
    events: pd.DataFrame | None = None

    def __len__(self) -> int:
        """Rows of the dataset."""
        return len(self.dataset)


@dataclass(frozen=True)
class EmulatedLaw:
    """An engine's own law where it differs from the scenario's, as data the reference engine runs.

    Under `nowicki`: per bond (M) and per sphere (N), in the specimen's order; None keeps the paper's rule
    for that part. Under `parallel-bond`: `variants`, per part of docs/laws.md the engine's own choice
    among demcross.laws.parallel_bond_variants.VARIANTS (a part left out is the law's own).
    """

    engine: str
    bond_stiffness: np.ndarray | None = None  # (M,) kA, N/m
    break_tension: np.ndarray | None = None  # (M,) m; inf: never
    break_compression: np.ndarray | None = None  # (M,) m; inf: never
    repulsion_stiffness: np.ndarray | None = None  # (N,) N/m; a pair repels with the smaller of its two
    wall_stiffness: np.ndarray | None = None  # (N,) N/m
    break_after_acting: bool = False  # a bond still acts in the step it breaks
    variants: Mapping[str, str] = field(default_factory=dict)  # parallel bond: part -> the engine's choice
    bond_data: pd.DataFrame | None = None  # parallel bond: the engine's own numbers per bond (M rows), by name
    sphere_data: pd.DataFrame | None = None  # parallel bond: the engine's own numbers per sphere (N rows)

    def bond_table(self) -> pd.DataFrame:
        return pd.DataFrame({"kA": self.bond_stiffness, "break_tension": self.break_tension,
                             "break_compression": self.break_compression})

    def particle_table(self) -> pd.DataFrame | None:
        if self.repulsion_stiffness is None and self.wall_stiffness is None:
            return None
        return pd.DataFrame({"repulsion_k": self.repulsion_stiffness, "wall_k": self.wall_stiffness})


class NoOptions(BaseModel):
    model_config = ConfigDict(extra="forbid")


class Adapter(ABC):
    name: ClassVar[str]
    #: how people write the engine's name
    title: ClassVar[str] = ""
    #: what the runner may pass: {"ranks": bool, "threads": bool}
    supports: ClassVar[dict[str, bool]] = {"ranks": False, "threads": False}
    #: the adapter's [engines.NAME] options, validated before anything is written
    Options: ClassVar[type[BaseModel]] = NoOptions
    #: for an engine whose law differs from the paper's: the --set overrides (key: TOML value) that make
    #: the reference emulate it (its law through `emulated_law`, and its integrator), giving the
    #: like-for-like oracle that comparisons hold this engine to. emulation_overrides below
    #: gives them as --set arguments.
    reference_emulation: ClassVar[dict[str, str] | None] = None
    #: the same for the other laws, by law.model, where this engine's law differs from that one's
    law_emulations: ClassVar[dict[str, dict[str, str]]] = {}
    #: the laws (law.model, demcross/laws/) whose parts this adapter has written; the others are refused
    laws: ClassVar[tuple[str, ...]] = ("nowicki",)
    #: the load cases' boundary parts (demcross/loadcases/: side_walls, grips, ...) this adapter has written,
    #: and how it does each, {part: (level, how)} for the fidelity tables. It runs every case whose parts it
    #: has (platens needs none); loadcases.check refuses the others. The adapter reads a run's parts from
    #: loadcases.boundary(scenario, specimen), never from loading.case.
    boundary_parts: ClassVar[dict[str, tuple[str, str]]] = {}

    # ------------------------------------------------------------------ profile side
    @abstractmethod
    def probe(self, profile: Profile) -> EngineInfo:
        """Is the engine here, which version, which binary. Cheap; never raises."""

    def default_profile(self) -> Profile:
        return Profile()

    def build(self, force: bool = False) -> str:
        """Build what the engine needs from source (cached); returns what was done. Most need nothing."""
        return f"{self.name}: nothing to build"

    # ------------------------------------------------------------------ the engine's law
    def emulated_law(self, scenario: Scenario, specimen: Specimen, options: BaseModel | None = None
                     ) -> EmulatedLaw | None:
        """What this engine really applies where it differs from the paper's law (demcross.laws.nowicki), for the
        reference to emulate; None for an engine that is exact."""
        return None

    def emulation_for(self, model: str = "nowicki") -> dict[str, str] | None:
        """The --set overrides that make the reference emulate this engine under law.model `model`, or None
        where the engine runs that law exactly (reference_emulation for nowicki, law_emulations for others)."""
        return self.reference_emulation if model == "nowicki" else self.law_emulations.get(model)

    def initial_strain(self, scenario: Scenario, specimen: Specimen, options: BaseModel | None = None) -> float:
        """The strain energy this engine's own law starts the specimen with beyond the law's, J (ESyS's
        rotational bonds across a gap), which the blow-up check counts as initial energy; 0 by default."""
        return 0.0

    def emulates(self, scenario: Scenario) -> str | None:
        """The engine whose law this run emulates instead of the paper's (run.json engine.emulates)."""
        return None

    def emulated_law_notes(self, scenario: Scenario, options: BaseModel | None = None) -> dict[str, str]:
        """Per part of the law (its PARTS, demcross/laws/) that emulated_law changes: how, for the emulating reference's
        fidelity table."""
        return {}

    def events_fidelity(self, scenario: Scenario, options: BaseModel | None = None) -> dict[str, dict]:
        """How this engine knows its break events (demcross/events.py), per part of the record: `step`, `bond`,
        `position`, `mode` and `at_break` (what it tells at the break: extension, forces, stresses), each
        {"level": exact|approximated|unsupported, "how": ...}; run.json["events"]["fidelity"]."""
        return {part: {"level": Level.UNSUPPORTED.value, "how": f"the {self.name} adapter reads no break log"}
                for part in EVENT_PARTS}

    # ------------------------------------------------------------------ template side
    @abstractmethod
    def fidelity(self, scenario: Scenario, options: BaseModel | None = None) -> list[FidelityItem]:
        """Per part of the scenario's law (its PARTS, demcross/laws/), for a law in `laws`: exact,
        approximated (how, how much) or unsupported."""

    def check(self, job: Job) -> list[str]:
        """Refuse (InputError) what this engine cannot run; return warnings for what it approximates."""
        return []

    @abstractmethod
    def write_inputs(self, job: Job) -> None:
        """Write the engine's script or deck (and whatever it reads) under job.inputs."""

    @abstractmethod
    def command(self, job: Job) -> tuple[list[str], dict[str, str]]:
        """argv and extra environment, run with the run directory as working directory (through
        job.profile.launch, which adds the launcher and its environment)."""

    @abstractmethod
    def read_outputs(self, job: Job) -> Results:
        """Read job.raw into Results: the dataset through demcross.dataset.table, the snapshot frames,
        the engine's own timings. Pure: writes nothing and changes nothing in job.

        Raise EngineFailure for missing, truncated or malformed output, naming the file.
        """

    def progress(self, job: Job) -> int | None:
        """The step the running engine has reached (for the progress bar): by default the number the
        engine's script writes to raw/progress now and then."""
        try:
            return int((job.raw / "progress").read_text())
        except (OSError, ValueError):
            return None

    def filter_log(self, text: str) -> str:
        """The engine's console output as the user should see it (banners removed)."""
        return text

    # ------------------------------------------------------------------ helpers
    def parse_options(self, scenario: Scenario) -> BaseModel:
        raw = scenario.engines.get(self.name, {})
        try:
            return self.Options.model_validate(raw)
        except ValidationError as exc:
            from demcross.scenario import format_validation_error

            raise InputError(format_validation_error(f"engines.{self.name}", exc)) from None

    def fidelity_table(self, scenario: Scenario, options: BaseModel | None = None) -> list[dict]:
        """One row per part of the scenario's law, in the law's order; every part unsupported for a law
        this adapter does not declare in `laws`."""
        from demcross import laws

        model = scenario.law.model
        if model not in self.laws:
            return laws.unsupported_rows(self, model)
        parts = laws.law_module(model).PARTS
        items = self.fidelity(scenario, options)
        missing = set(parts) - {i.part for i in items}
        if missing:
            raise RuntimeError(f"{self.name} adapter's fidelity table of law {model!r} lacks {sorted(missing)}")
        order = list(parts)
        return [i.as_dict(parts) for i in sorted(items, key=lambda i: order.index(i.part))]


def which(binary: str) -> str | None:
    return shutil.which(binary)


def mpirun_env() -> dict[str, str]:
    """Environment for Open MPI's mpirun: idle ranks yield their core instead of spinning (on a loaded
    2-core machine spinning made 2 LIGGGHTS ranks 4-5x slower than 1, docs/liggghts.md), and root,
    which CI runs as, is allowed."""
    env = {"OMPI_MCA_mpi_yield_when_idle": "1", **slurm_mpi_env()}  # inside a SLURM job: ranks on its node
    if os.geteuid() == 0:
        env.update({"OMPI_ALLOW_RUN_AS_ROOT": "1", "OMPI_ALLOW_RUN_AS_ROOT_CONFIRM": "1"})
    return env


# ----------------------------------------------------------------------------- launching inside SLURM

def in_slurm_job(environ=os.environ) -> bool:
    return "SLURM_JOB_ID" in environ


def slurm_mpi_env(environ=os.environ) -> dict[str, str]:
    """Open MPI settings for an engine started by mpirun inside a SLURM job (none outside one).

    Inside a job step (Snakemake's executor runs each job as `srun -n1 -c CORES`), Open MPI sees the
    step's SLURM variables: a process started without mpirun takes itself for one direct-launched by
    srun and aborts in MPI_Init (this Open MPI has no PMI support for srun), and mpirun reads the step's
    one task as one slot. So engines always start under mpirun in a job, and mpirun does not ask SLURM:
    its ranks go on this node, which the job was given with CORES cores (ras), and it starts them itself
    instead of through a nested srun that would wait for cores the step already holds (plm).
    """
    if not in_slurm_job(environ):
        return {}
    return {"OMPI_MCA_ras": "^slurm", "OMPI_MCA_plm": "^slurm"}

