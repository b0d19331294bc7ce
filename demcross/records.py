"""run.json, declared once: `RunRecord` is what the runner writes and what every reader reads.

The runner builds a RunRecord and writes it (`RunRecord.write`); show, rerun, compare, calibrate and the
milestones read a run.json only through `RunRecord.read`, which refuses one it cannot read with an
InputError (exit 2) naming the file, the field, the value and why: not JSON, not an object, a field of the
wrong type, or a version newer than this demcross's.

Adding a field is one line here: an optional field with a default, so that run.json files written before
it still read. `RUN_RECORD_VERSION` changes only for a change an older reader would misread (a field
renamed, removed or given another type); a reader refuses a version above its own, and reads a file
without `version` (written before records had one) as version 1, the same fields. A reader ignores the
fields it does not know (those of a newer demcross of the same version), a writer may not set one.

The macro response is demcross/response.py's `Response`; the dataset's columns are demcross/dataset.py's.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Literal

from pydantic import (BaseModel, ConfigDict, Field, StrictBool, StrictFloat, StrictInt, StrictStr, ValidationError,
                      field_validator, model_validator)

from . import atomic
from .errors import InputError
from .inputfile import describe_path, read_text_file
from .response import Response
from .rundir import RunDir

RUN_RECORD_VERSION = 2
#: run.json is a few hundred kilobytes at most (its fidelity table is the largest part)
MAX_RUN_JSON_BYTES = 64 << 20

STATUS_OK = "ok"
STATUS_ENGINE_FAILURE = "engine-failure"
STATUS_INTERRUPTED = "interrupted"
STATUS_LOST = "job-lost"  # a pipeline's job that ended without a result (demcross reproduce on SLURM)
STATUS_INVALID_INPUT = "invalid-input"  # a pipeline's run that demcross run refused (exit 2): its placeholder
Status = Literal["ok", "engine-failure", "interrupted", "job-lost", "invalid-input"]

Number = StrictFloat | StrictInt


class _Record(BaseModel):
    # a section of run.json: a field a newer demcross added is ignored (the record's own: refused, RunRecord.of)
    model_config = ConfigDict(extra="ignore")


class SpecimenRecord(_Record):
    """The specimen the run used."""

    hash: StrictStr
    origin: StrictStr | None = None
    particles: StrictInt | None = None
    bonds: StrictInt | None = None


class EngineRecord(_Record):
    """The engine as probed (demcross.engine.EngineInfo) and the engine whose law the run emulates."""

    name: StrictStr = Field(min_length=1)
    found: StrictBool = True
    version: StrictStr | None = None
    binary: StrictStr | None = None
    detail: StrictStr = ""
    packages: list[StrictStr] | None = None
    emulates: StrictStr | None = Field(None, min_length=1)


class ProfileRecord(_Record):
    """How the engine was launched (the frozen Profile's knobs a rerun repeats)."""

    ranks: StrictInt | None = Field(None, ge=1)
    threads: StrictInt | None = Field(None, ge=1)
    timeout_s: Number | None = Field(None, gt=0)


class StabilityRecord(BaseModel):
    """The stability limit and the dt used (demcross.stability.TimeStep.as_dict and the runner's two)."""

    model_config = ConfigDict(extra="allow")  # the limit's parts (stability.py) are its own to add to
    dt_used: Number
    dt_over_limit: Number | None = None  # None: the eigen-solve was skipped (an explicit dt, a large specimen)
    dt_limit: Number | None = None


class SummaryRecord(_Record):
    """The run in five numbers (demcross.runner.summarise)."""

    rows: StrictInt
    max_top_force_N: Number
    max_bottom_force_N: Number
    bonds_intact_first: StrictInt | None = None
    bonds_intact_last: StrictInt | None = None


class EventsRecord(BaseModel):
    """The break events' summary (demcross.events.publish): whether the engine logged them, then their count,
    modes, first break and the adapter's events fidelity, which demcross/events.py declares."""

    model_config = ConfigDict(extra="allow")  # the summary's keys are demcross/events.py's to add to
    available: StrictBool


class FragmentsRecord(BaseModel):
    """The fragments' summary (demcross.fragments.publish): whether they were computed, then theirs."""

    model_config = ConfigDict(extra="allow")  # the summary's keys are demcross/fragments.py's
    available: StrictBool


#: what only a refused run's stand-in may lack (a pipeline's candidate that `demcross run` refused, exit 2)
NEEDED_BUT_BY_A_STAND_IN = ("scenario", "specimen", "engine")


class RunRecord(BaseModel):
    """run.json: one run of one scenario on one engine, finished, failed, interrupted or lost."""

    model_config = ConfigDict(extra="forbid")

    version: StrictInt = RUN_RECORD_VERSION
    status: Status
    demcross_version: StrictStr | None = None
    created: StrictStr | None = None
    scenario_source: StrictStr = ""
    overrides: list[StrictStr] = Field(default_factory=list)
    scenario: dict[str, Any] | None = Field(None, description="the validated, frozen scenario "
                                                             "(demcross.scenario.Scenario)")

    @field_validator("scenario")
    @classmethod
    def _named(cls, value):
        name = None if value is None else value.get("name")
        if value is not None and not isinstance(name, str):
            raise ValueError(f"scenario.name = {name!r:.40}: not a string")
        return value

    specimen: SpecimenRecord | None = None
    stability: StabilityRecord | None = None
    platen_z0_m: dict[str, Number] | None = None
    engine: EngineRecord | None = None
    profile: ProfileRecord = Field(default_factory=ProfileRecord)
    fidelity: list[dict[str, Any]] = Field(default_factory=list)
    host: dict[str, Any] | None = None
    allow_unstable: StrictBool = False
    timings_breakdown_s: dict[str, dict[str, Number]] | None = None
    command: list[StrictStr] | None = None
    command_env: dict[str, StrictStr] | None = None
    inputs_sha256: dict[str, StrictStr] | None = None
    warnings: list[StrictStr] = Field(default_factory=list)
    exit_code: StrictInt | None = None
    response: Response | None = None
    timings_s: dict[str, Number | None] = Field(default_factory=dict)
    summary: SummaryRecord | None = None
    error: StrictStr | None = None
    events: EventsRecord | None = None
    fragments: FragmentsRecord | None = None

    @model_validator(mode="after")
    def _whole_unless_a_stand_in(self):
        # a refused candidate's stand-in (workflows/calibrate_candidates.smk) knows only that it was refused
        if self.status != STATUS_INVALID_INPUT:
            for name in NEEDED_BUT_BY_A_STAND_IN:
                if getattr(self, name) is None:
                    raise ValueError(f"lacks {name!r}: not a complete demcross run.json")
        return self

    @property
    def is_stand_in(self) -> bool:
        """A pipeline's stand-in for a run that `demcross run` refused: it has no scenario, nothing to read."""
        return self.scenario is None

    # ------------------------------------------------------------------ writing
    @classmethod
    def of(cls, data: dict) -> "RunRecord":
        """A writer's record from its fields, checked as a reader will check the file (numpy scalars as
        numbers): a field this class does not declare, or of another type, is the writer's bug, raised here."""
        plain = json.loads(json.dumps(data, default=_plain))
        return cls.model_validate(plain)

    def write(self, run_dir) -> Path:
        """run.json in `run_dir`, whole or not at all."""
        path = RunDir(Path(run_dir)).run_json
        atomic.write_json(path, self.model_dump(mode="json"), default=str)
        return path

    # ------------------------------------------------------------------ reading
    @classmethod
    def read(cls, run_dir) -> "RunRecord":
        """The run.json of a run directory; InputError (exit 2) naming the file and what is wrong."""
        run_dir = Path(run_dir)
        problem = describe_path(run_dir)
        if problem is not None and problem != "is a directory, not a file":
            raise InputError(f"{run_dir}: not a run directory: {str(run_dir)!r} {problem}")
        if problem is None:
            raise InputError(f"{run_dir}: not a run directory: it is a file")
        path = RunDir(run_dir).run_json
        if describe_path(path) == "does not exist":
            raise InputError(f"{run_dir}: not a run directory (no run.json)")
        text = read_text_file(path, "run.json", MAX_RUN_JSON_BYTES)  # a device, a FIFO, 3 GiB: refused unread
        if not text.strip():
            raise InputError(f"{path}: is empty (the run was not completed, or the file was truncated)")
        try:
            data = json.loads(text)
        except (ValueError, RecursionError) as exc:  # ValueError: also an integer of more than 4300 digits
            where = f" (line {exc.lineno}, column {exc.colno})" if isinstance(exc, json.JSONDecodeError) else ""
            raise InputError(f"{path}: is corrupt: not valid JSON{where}") from None
        return cls.from_data(data, str(path))

    @classmethod
    def from_data(cls, data, label: str) -> "RunRecord":
        """A run.json's content, checked; `label` names it in messages."""
        if not isinstance(data, dict):
            raise InputError(f"{label}: is not a demcross run.json (a JSON {type(data).__name__}, not an object)")
        version = data.get("version", 1)
        if isinstance(version, bool) or not isinstance(version, int):
            raise InputError(f"{label}: version = {version!r:.40}: not a whole number")
        if version > RUN_RECORD_VERSION:
            raise InputError(f"{label}: version {version}: written by a newer demcross (this one reads run.json "
                             f"up to version {RUN_RECORD_VERSION}); read it with that demcross, or rerun the run")
        known = {key: value for key, value in data.items() if key in cls.model_fields}  # a newer demcross's: ignored
        try:
            return cls.model_validate({**known, "version": version})
        except ValidationError as exc:
            raise InputError(f"{label}: not a run.json this demcross can read: {_first_error(exc)}") from None


_TYPES = {"dict_type": "a table", "list_type": "a list", "string_type": "a str", "int_type": "an int",
          "bool_type": "true or false", "float_type": "a number", "model_type": "a table"}
_KINDS = {dict: "a table", list: "a list", str: "a str", int: "an int", float: "a number", bool: "a bool",
          type(None): "null"}


def _first_error(exc: ValidationError) -> str:
    """The first problem of a validation error as `field.path = value: why` (the value cut short)."""
    err = exc.errors(include_url=False)[0]
    where = ".".join(str(p) for p in err["loc"]) or "(top level)"
    if err["type"] == "value_error" and not err["loc"]:  # the record's own check (_whole_unless_a_stand_in)
        return err["msg"].removeprefix("Value error, ")
    if err["type"] == "missing":
        return f"lacks {where!r}"
    value = err.get("input")
    more = f" (and {exc.error_count() - 1} more)" if exc.error_count() > 1 else ""
    shown = repr(value)
    shown = shown if len(shown) <= 60 else shown[:57] + "..."
    expected = _TYPES.get(err["type"])
    if expected is not None:
        kind = _KINDS.get(type(value), f"a {type(value).__name__}")
        return f"{where} = {shown}: {kind}, not {expected}{more}"
    return f"{where} = {shown}: {err['msg']}{more}"


def _plain(value):
    """json.dumps' fallback for what a writer hands over: numpy scalars as Python numbers, paths as text."""
    item = getattr(value, "item", None)
    return item() if callable(item) else str(value)


def write_stand_in(run_dir, stderr_file=None) -> Path:
    """The run.json a pipeline writes for a run that `demcross run` refused (exit 2): status invalid-input,
    the refusal's message from its saved standard error (its last `demcross:` line, at most 2000 characters)."""
    error = None
    if stderr_file is not None:
        try:
            text = Path(stderr_file).read_text(errors="replace")
        except OSError:
            text = ""
        lines = [line for line in text.splitlines() if line.strip()]
        said = [line for line in lines if line.startswith("demcross:")] or lines
        error = said[-1][:2000] if said else None
    Path(run_dir).mkdir(parents=True, exist_ok=True)
    return RunRecord(status=STATUS_INVALID_INPUT, exit_code=2, error=error).write(run_dir)


def main(argv=None) -> int:
    """`python -m demcross.records stand-in RUN_DIR [STDERR_FILE]`: the workflows' one writer of run.json."""
    import sys

    args = sys.argv[1:] if argv is None else list(argv)
    if len(args) not in (2, 3) or args[0] != "stand-in":
        print("usage: python -m demcross.records stand-in RUN_DIR [STDERR_FILE]", file=sys.stderr)
        return 2
    write_stand_in(args[1], args[2] if len(args) == 3 else None)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
