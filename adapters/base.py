"""The one small interface every engine adapter implements.

As in ASE's file-IO calculators, an adapter is the engine *template* -- how to write the inputs for a
scenario, which command runs them, how to read the results back -- and it is kept apart from the
*profile*, which says which binary, which launcher and how many ranks or threads. The runner
(demcross/runner.py) owns everything else: run directories, child processes, timeouts, the dataset.

An adapter module defines one subclass of `Adapter` and registers it in adapters/__init__.py.
"""

from __future__ import annotations

import os
import shutil
from abc import ABC, abstractmethod
from dataclasses import asdict, dataclass, field
from enum import Enum
from pathlib import Path
from string import Template
from typing import ClassVar

import numpy as np
import pandas as pd
from pydantic import BaseModel, ConfigDict, ValidationError

from demcross.errors import EngineFailure, InputError
from demcross.scenario import Scenario
from demcross.specimen import Specimen

TEMPLATES = Path(__file__).resolve().parent.parent / "templates"


class Level(str, Enum):
    EXACT = "exact"
    APPROXIMATED = "approximated"
    UNSUPPORTED = "unsupported"


# The parts of the paper's law every fidelity table covers, in this order.
LAW_PARTS = {
    "bond_force": "F = k*pi*min(ri,rj)^2*(l-l0), central, equal and opposite",
    "bond_rest_length": "l0 = the centre distance when the bond is made",
    "break_tension": "broken for good when l-l0 reaches break_tension",
    "break_compression": "broken for good when l0-l reaches break_compression",
    "repulsion": "unbonded overlapping pairs: F = k_r*pi*min(ri,rj)^2*overlap, from true contact",
    "repulsion_after_break": "a broken bond's pair repels like any unbonded pair",
    "bonded_pair_no_repulsion": "an intact bond is the only force between its two spheres",
    "wall_law": "sphere-platen: F = k_w*pi*r^2*penetration, pushing only",
    "platen_motion": "platens at exactly s(t) at every step boundary",
    "translations_only": "no rotation, no friction, no gravity, no damping",
    "integrator": "all forces first, then all positions",
}


@dataclass
class FidelityItem:
    part: str
    level: Level
    how: str  # for approximated: how, and how much it changes the result; for exact: why it is

    def as_dict(self) -> dict:
        return {"part": self.part, "law": LAW_PARTS[self.part], "level": self.level.value, "how": self.how}


@dataclass
class Profile:
    """How to launch an engine on this machine: kept apart from what the engine is asked to do."""

    binary: str | None = None
    ranks: int = 1
    threads: int = 1
    timeout_s: float | None = None
    env: dict[str, str] = field(default_factory=dict)


@dataclass
class EngineInfo:
    name: str
    found: bool
    version: str | None = None
    binary: str | None = None
    detail: str = ""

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
    engine_timings: dict[str, float] = field(default_factory=dict)  # what the engine itself reports

    @property
    def inputs(self) -> Path:
        return self.run_dir / "inputs"

    @property
    def raw(self) -> Path:
        return self.run_dir / "raw"

    @property
    def dt(self) -> float:
        return self.scenario.numeric_dt

    def write_platen_path(self, path: Path, count: int) -> Path:
        """Both platen faces at steps 0..count-1 (demcross.law.platen_travel), for engine scripts that aim
        their platens at them step by step."""
        from demcross.law import platen_travel

        ld = self.scenario.loading
        travel = platen_travel(np.arange(count) * self.dt, ld.motion, ld.acceleration, ld.velocity)
        bottom, top = self.platen_z0
        pd.DataFrame({"step": np.arange(count), "bottom_z": bottom + travel, "top_z": top - travel}).to_csv(
            path, index=False, float_format="%.17g")
        return path


class NoOptions(BaseModel):
    model_config = ConfigDict(extra="forbid")


class Adapter(ABC):
    name: ClassVar[str]
    #: what the runner may pass: {"ranks": bool, "threads": bool}
    supports: ClassVar[dict[str, bool]] = {"ranks": False, "threads": False}
    #: the adapter's [engines.NAME] options, validated before anything is written
    Options: ClassVar[type[BaseModel]] = NoOptions
    #: for an engine whose law differs from the paper's: the --set overrides that make the reference
    #: emulate it, giving the like-for-like oracle that comparisons hold this engine to
    reference_emulation: ClassVar[dict[str, str] | None] = None

    # ------------------------------------------------------------------ profile side
    @abstractmethod
    def probe(self, profile: Profile) -> EngineInfo:
        """Is the engine here, which version, which binary. Cheap; never raises."""

    def default_profile(self) -> Profile:
        return Profile()

    def build(self, force: bool = False) -> str:
        """Build what the engine needs from source (cached); returns what was done. Most need nothing."""
        return f"{self.name}: nothing to build"

    # ------------------------------------------------------------------ template side
    @abstractmethod
    def fidelity(self, scenario: Scenario, options: BaseModel | None = None) -> list[FidelityItem]:
        """Per part of the law (LAW_PARTS): exact, approximated (how, how much) or unsupported."""

    def check(self, job: Job) -> list[str]:
        """Refuse (InputError) what this engine cannot run; return warnings for what it approximates."""
        return []

    @abstractmethod
    def write_inputs(self, job: Job) -> None:
        """Write the engine's script or deck (and whatever it reads) under job.inputs."""

    @abstractmethod
    def command(self, job: Job) -> tuple[list[str], dict[str, str]]:
        """argv and extra environment, run with the run directory as working directory."""

    @abstractmethod
    def read_outputs(self, job: Job) -> pd.DataFrame:
        """Parse job.raw into the normalised dataset (demcross.dataset.COLUMNS); write snapshots.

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
        items = self.fidelity(scenario, options)
        missing = set(LAW_PARTS) - {i.part for i in items}
        if missing:
            raise RuntimeError(f"{self.name} adapter's fidelity table lacks {sorted(missing)}")
        order = list(LAW_PARTS)
        return [i.as_dict() for i in sorted(items, key=lambda i: order.index(i.part))]


def render_template(name: str, target: Path, values: dict) -> Path:
    """Render templates/NAME (string.Template, $name placeholders) to target: a readable file."""
    text = Template((TEMPLATES / name).read_text()).substitute(values)
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_text(text)
    return target


def read_raw_table(engine: str, path: Path, columns: list[str], steps: list[int] | None = None) -> pd.DataFrame:
    """A CSV an engine script wrote under raw/, refused (EngineFailure, naming the file) when it is
    missing, unreadable, has other columns, or does not hold exactly the expected steps."""
    name = f"raw/{Path(path).name}"
    if not Path(path).is_file():
        raise EngineFailure(f"{engine} wrote no {name}")
    try:
        df = pd.read_csv(path)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise EngineFailure(f"{engine}: {name} is malformed: {exc}") from None
    if list(df.columns) != columns:
        raise EngineFailure(f"{engine}: {name} has columns {list(df.columns)}, expected {columns}")
    if steps is not None and df["step"].tolist() != steps:
        have = df["step"].tolist()
        raise EngineFailure(
            f"{engine}: {name} is truncated or out of order: {len(have)} rows, steps {have[:3]}...{have[-3:]} "
            f"where {len(steps)} rows ending at step {steps[-1]} were expected"
        )
    return df


def which(binary: str) -> str | None:
    return shutil.which(binary)


def mpirun_env() -> dict[str, str]:
    """Environment for Open MPI's mpirun: idle ranks yield their core instead of spinning (on a loaded
    2-core machine spinning made 2 LIGGGHTS ranks 4-5x slower than 1, docs/liggghts.md), and root,
    which CI runs as, is allowed."""
    from demcross.cluster import slurm_mpi_env

    env = {"OMPI_MCA_mpi_yield_when_idle": "1", **slurm_mpi_env()}  # inside a SLURM job: ranks on its node
    if os.geteuid() == 0:
        env.update({"OMPI_ALLOW_RUN_AS_ROOT": "1", "OMPI_ALLOW_RUN_AS_ROOT_CONFIRM": "1"})
    return env
