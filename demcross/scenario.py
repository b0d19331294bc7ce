"""The scenario: one bonded cube crush, as TOML in SI units, validated with pydantic.

The field names are the project's public interface (README "Scenario reference").
"""

from __future__ import annotations

import copy
import math
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any, Literal, Union

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    field_validator,
    model_validator,
)

from .errors import InputError

PRESETS_PACKAGE = "demcross.presets"


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=False, allow_inf_nan=False)


def _finite_positive(name: str, value: float) -> float:
    if not math.isfinite(value) or value <= 0:
        raise ValueError(f"{name} must be a finite number > 0")
    return value


class SpecimenSpec(_Strict):
    generator: Literal["esys-random-box"] | None = Field(
        None, description="packer that makes the spheres; or give `file`"
    )
    file: Path | None = Field(
        None, description="CSV with columns x,y,z,r in metres (optional id; optional vx,vy,vz in m/s)"
    )
    bonds_file: Path | None = Field(
        None,
        description="CSV with columns i,j: row indices of the particle file (optional l0 in m: a bond "
        "made pre-stretched or pre-compressed); default: found by gap",
    )
    box: tuple[float, float, float] = Field((0.05, 0.05, 0.05), description="m")
    radius: tuple[float, float] = Field((0.001, 0.005), description="m, min and max")
    bond_tolerance: float = Field(5e-5, description="d0 in m: pairs with -d0 <= gap <= d0 are bonded")
    perturbation: float = Field(
        0.0, ge=0.0, description="m, random displacement of every centre (ensembles); 0 = none"
    )
    seed: int = Field(0, ge=0, description="seed of the perturbation")
    shape: Literal["box", "cylinder", "disc"] = Field(
        "box", description="carved from the packing (spheres whose centre lies inside): box; cylinder (axis z, "
        "diameter = box x, height = box z); disc (axis x, a Brazilian disc: diameter = box z, thickness = box x). "
        "The box is the packing box (generator) or the spheres' bounding box (file); demcross/shapes.py",
    )
    format: Literal["csv", "yade-text", "liggghts-data", "esys-geo"] = Field(
        "csv", description="format of `file`: csv (x,y,z,r header), yade-text (yade.export.text), liggghts-data "
        "(read_data, atom_style sphere), esys-geo (gengeo/ESyS-Particle .geo); demcross/formats.py",
    )

    @field_validator("box")
    @classmethod
    def _box_positive(cls, v):
        for x in v:
            _finite_positive("every box edge", x)
        return v

    @field_validator("radius")
    @classmethod
    def _radius_range(cls, v):
        lo, hi = v
        _finite_positive("the minimum radius", lo)
        if hi < lo:
            raise ValueError(f"radius range is inverted: min {lo} > max {hi}")
        return v

    @field_validator("bond_tolerance")
    @classmethod
    def _tol(cls, v):
        if not math.isfinite(v) or v < 0:
            raise ValueError("bond_tolerance must be >= 0")
        return v

    @model_validator(mode="after")
    def _one_source(self):
        if (self.generator is None) == (self.file is None):
            raise ValueError("give exactly one of `generator` and `file`")
        if self.bonds_file is not None and self.file is None:
            raise ValueError("`bonds_file` needs `file`")
        if self.format != "csv" and self.file is None:
            raise ValueError(f"`format = {self.format!r}` is the format of `file`; a generator makes its own packing")
        return self


BreakDistance = Union[float, Literal["none"]]


class LawSpec(_Strict):
    density: float = Field(1000.0, description="kg/m^3")
    bond_stiffness: float = Field(1000.0, description="k, N/m^3: F = k*pi*min(ri,rj)^2*(l-l0)")
    repulsion_stiffness: float = Field(1000.0, description="k_r, N/m^3: F = k_r*pi*min(ri,rj)^2*overlap")
    wall_stiffness: float = Field(1000.0, description="k_w, N/m^3: F = k_w*pi*r^2*penetration")
    break_tension: BreakDistance = Field(1e-3, description='m, or "none"')
    break_compression: BreakDistance = Field(1e-3, description='m, or "none"')

    @field_validator("density", "bond_stiffness", "repulsion_stiffness", "wall_stiffness")
    @classmethod
    def _positive(cls, v, info):
        return _finite_positive(info.field_name, v)

    @field_validator("break_tension", "break_compression")
    @classmethod
    def _break(cls, v, info):
        if v == "none":
            return v
        return _finite_positive(info.field_name, v)

    def break_distance(self, kind: str) -> float:
        """The break distance as a number; +inf for "none"."""
        v = getattr(self, f"break_{kind}")
        return math.inf if v == "none" else float(v)


class LoadingSpec(_Strict):
    platen_gap: float = Field(0.0, description="m, initial gap between each platen and the specimen")
    motion: Literal["accelerate", "velocity"] = Field(
        "accelerate", description="from rest with uniform acceleration, or at constant velocity"
    )
    acceleration: float = Field(0.001, description="m/s^2, each platen, for motion = accelerate")
    velocity: float = Field(0.0, description="m/s, each platen, for motion = velocity")
    case: Literal["platens", "confined", "tension"] = Field(
        "platens", description="load case (demcross/loadcases/): platens (the crush); confined (platens plus four "
        "fixed frictionless side walls); tension (grips pull the specimen apart, no platens)",
    )
    grip_depth: float | None = Field(
        None, gt=0, allow_inf_nan=False,
        description="m, tension only: spheres whose centre lies within grip_depth of the top or bottom face move "
        "with their grip (default: the largest radius)",
    )

    @field_validator("platen_gap", "acceleration", "velocity")
    @classmethod
    def _non_negative(cls, v, info):
        if not math.isfinite(v) or v < 0:
            raise ValueError(f"{info.field_name} must be >= 0")
        return v

    @model_validator(mode="after")
    def _motion_has_rate(self):
        if self.motion == "velocity" and self.velocity <= 0:
            raise ValueError("motion = 'velocity' needs velocity > 0")
        if self.motion == "accelerate" and self.acceleration <= 0:
            raise ValueError("motion = 'accelerate' needs acceleration > 0")
        return self


class TimeSpec(_Strict):
    dt: float | Literal["auto"] = Field(
        0.001, description='s, or "auto": the largest dt whose predicted error meets `accuracy` (or safety x limit)'
    )
    steps: int = Field(100, gt=0)
    accuracy: float = Field(
        1e-4, gt=0, lt=1,
        description='relative pre-break platen-force error that dt = "auto" aims at, from the measured error '
        "law of demcross/stability.py (docs/benchmarks.md)",
    )
    safety: float | None = Field(
        None,
        description='if given, dt = "auto" is safety x stability limit instead (0 < safety <= 1); 0.05 keeps '
        "velocity Verlet within 1e-3 of energy conservation (tests/test_reference_law.py)",
    )

    @field_validator("dt")
    @classmethod
    def _dt(cls, v):
        if v == "auto":
            return v
        return _finite_positive("dt", v)

    @field_validator("safety")
    @classmethod
    def _safety(cls, v):
        if v is not None and not (math.isfinite(v) and 0 < v <= 1):
            raise ValueError("safety must be a fraction of the stability limit, 0 < safety <= 1")
        return v


class OutputSpec(_Strict):
    every: int = Field(1, gt=0, description="dataset row every N steps")
    snapshots: list[int] = Field(default_factory=list, description="steps saved as particle snapshots (VTU)")


class Scenario(_Strict):
    name: str = Field(..., min_length=1)
    description: str = ""
    specimen: SpecimenSpec
    law: LawSpec = LawSpec()
    loading: LoadingSpec = LoadingSpec()
    time: TimeSpec = TimeSpec()
    output: OutputSpec = OutputSpec()
    engines: dict[str, dict[str, Any]] = Field(
        default_factory=dict, description="per-engine adapter options, e.g. [engines.esys] bins = 8"
    )

    @model_validator(mode="after")
    def _snapshots_in_range(self):
        for s in self.output.snapshots:
            if s < 0 or s > self.time.steps:
                raise ValueError(f"output.snapshots: step {s} is outside 0..{self.time.steps}")
        return self

    def output_steps(self) -> list[int]:
        steps = list(range(0, self.time.steps + 1, self.output.every))
        if steps[-1] != self.time.steps:
            steps.append(self.time.steps)
        return steps

    @property
    def numeric_dt(self) -> float:
        if self.time.dt == "auto":
            raise RuntimeError("dt is still 'auto': resolve the scenario against its specimen first")
        return float(self.time.dt)


# ----------------------------------------------------------------------------- loading


def preset_names() -> list[str]:
    return sorted(
        p.name[: -len(".toml")]
        for p in resources.files(PRESETS_PACKAGE).iterdir()
        if p.name.endswith(".toml")
    )


def _read_toml(source: str | Path) -> tuple[dict, Path, str]:
    """Read a scenario file or a preset name; returns (raw dict, base folder, label for messages)."""
    path = Path(source)
    if path.is_file():
        text, base, label = path.read_text(), path.resolve().parent, str(path)
    elif str(source) in preset_names():
        res = resources.files(PRESETS_PACKAGE) / f"{source}.toml"
        text, base, label = res.read_text(), Path(str(res)).parent, f"preset {source}"
    else:
        raise InputError(
            f"scenario {str(source)!r}: no such file, and not a preset ({', '.join(preset_names())})"
        )
    try:
        return tomllib.loads(text), base, label
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{label}: not valid TOML: {exc}") from None


def parse_override(assignment: str) -> tuple[list[str], Any]:
    """`law.break_compression=none` -> (['law', 'break_compression'], 'none'); values are TOML."""
    if "=" not in assignment:
        raise InputError(f"--set {assignment!r}: expected key.path=value")
    key, raw = assignment.split("=", 1)
    path = [p for p in key.strip().split(".")]
    if not all(path):
        raise InputError(f"--set {assignment!r}: empty part in key {key!r}")
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()  # a bare word such as none or accelerate
    return path, value


def apply_overrides(data: dict, overrides: list[str]) -> dict:
    data = copy.deepcopy(data)
    for assignment in overrides:
        path, value = parse_override(assignment)
        node = data
        for part in path[:-1]:
            child = node.setdefault(part, {})
            if not isinstance(child, dict):
                raise InputError(f"--set {assignment!r}: {part!r} is a value, not a table")
            node = child
        node[path[-1]] = value
    return data


def format_validation_error(label: str, exc: ValidationError) -> str:
    lines = []
    for err in exc.errors():
        loc = ".".join(str(p) for p in err["loc"] if not str(p).startswith("function-after"))
        msg = err["msg"].removeprefix("Value error, ")
        if err["type"] == "extra_forbidden":
            msg = "unknown key"
        if err["type"] == "missing":
            lines.append(f"{label}: {loc}: missing (required)")
            continue
        value = err.get("input")
        shown = repr(value) if not isinstance(value, dict) else "{...}"
        lines.append(f"{label}: {loc or '(top level)'} = {shown}: {msg}")
    return "\n".join(dict.fromkeys(lines))


def validate(data: dict, label: str = "scenario") -> Scenario:
    try:
        return Scenario.model_validate(data)
    except ValidationError as exc:
        raise InputError(format_validation_error(label, exc)) from None


def load_scenario(source: str | Path, overrides: list[str] | None = None) -> Scenario:
    """Load a scenario file or preset, apply `--set` overrides, validate, resolve relative paths."""
    data, base, label = _read_toml(source)
    data = apply_overrides(data, overrides or [])
    scenario = validate(data, label)
    spec = scenario.specimen
    for field in ("file", "bonds_file"):
        p = getattr(spec, field)
        if p is not None and not p.is_absolute():
            setattr(spec, field, (base / p).resolve())
    return scenario


def json_schema() -> dict:
    return Scenario.model_json_schema()
