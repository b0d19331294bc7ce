"""The scenario: one bonded cube crush, as TOML in SI units, validated with pydantic.

The field names are the project's public interface (README "Scenario reference").
"""

from __future__ import annotations

import copy
import math
import re
import tomllib
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Literal, Union

from pydantic_core import PydanticCustomError
from pydantic import (
    BaseModel,
    ConfigDict,
    Discriminator,
    Field,
    Tag,
    Strict,
    ValidationError,
    field_validator,
    model_validator,
)

from . import loadcases
from .errors import InputError
from .inputfile import decode_text, describe_path, read_text_file  # noqa: F401 (also named from here)

PRESETS_PACKAGE = "demcross.presets"

#: A scenario is a few kilobytes of TOML; anything far larger is not one (and is not read whole).
MAX_SCENARIO_BYTES = 1 << 20
#: Radii a specimen may have, m: outside, masses (r^3) and stiffnesses (r^2) leave double precision's
#: comfortable range or the coordinates cannot resolve a gap (checked for files and generators alike).
RADIUS_RANGE_M = (1e-9, 1e3)
#: The smallest time.accuracy: dt = "auto" is then 5e-4 of the stability limit, 2000x more steps than at
#: it; the error law behind it (demcross/stability.py) was measured down to errors of 5e-6.
MIN_ACCURACY = 1e-8
#: Counts are stored as int64 (numpy, parquet, the engines' own integers).
INT64_MAX = 2**63 - 1

# Strict scalars: true is not 1.0 and "20" is not 20; an integer where a float is expected stays fine.
Float = Annotated[float, Strict()]
Int = Annotated[int, Strict()]
Str = Annotated[str, Strict()]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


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
    box: tuple[Float, Float, Float] = Field((0.05, 0.05, 0.05), description="m")
    radius: tuple[Float, Float] = Field((0.001, 0.005), description="m, min and max")
    bond_tolerance: Float = Field(5e-5, description="d0 in m: pairs with -d0 <= gap <= d0 are bonded")
    perturbation: Float = Field(
        0.0, ge=0.0, description="m, random displacement of every centre (ensembles); 0 = none"
    )
    seed: Int = Field(0, ge=0, le=INT64_MAX, description="seed of the perturbation")
    shape: Literal["box", "cylinder", "disc"] = Field(
        "box", description="carved from the packing (spheres whose centre lies inside): box; cylinder (axis z, "
        "diameter = box x, height = box z); disc (axis x, a Brazilian disc: diameter = box z, thickness = box x). "
        "The box is the packing box (generator) or the spheres' bounding box (file); demcross/shapes.py",
    )
    format: Literal["csv", "yade-text", "liggghts-data", "esys-geo"] = Field(
        "csv", description="format of `file`: csv (x,y,z,r header), yade-text (yade.export.text), liggghts-data "
        "(read_data, atom_style sphere), esys-geo (gengeo/ESyS-Particle .geo); demcross/formats.py",
    )
    tiles: tuple[Int, Int, Int] = Field(
        (1, 1, 1), description="copies of the packing side by side along x, y, z (each shifted by the packing "
        "box, or the spheres' bounding box for a file), bonds found by gap over the whole set; e.g. [10, 10, 3] "
        "of the paper's 3348-sphere packing = 1004400 spheres; demcross/specimen.py",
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
        if lo < RADIUS_RANGE_M[0] or hi > RADIUS_RANGE_M[1]:
            raise ValueError(f"radii must lie in {RADIUS_RANGE_M[0]:g}..{RADIUS_RANGE_M[1]:g} m")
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
        if any(t < 1 for t in self.tiles):
            raise ValueError(f"tiles = {list(self.tiles)}: each count must be a whole number >= 1")
        if self.bonds_file is not None and self.tiles != (1, 1, 1):
            raise ValueError("`tiles` needs bonds found by gap: a `bonds_file` names the rows of one packing")
        return self


BreakDistance = Union[Float, Literal["none"]]
Strength = Union[Float, Literal["none"]]


def _fields_of_other_law(data, model: str) -> None:
    """Refuse, naming it, a field that belongs to another law than `model` (before `unknown key`)."""
    if not isinstance(data, dict):
        return
    for other, spec in LAW_SPECS.items():
        if other == model:
            continue
        stray = [k for k in data if k in spec.model_fields and k not in LAW_SPECS[model].model_fields]
        if stray:
            raise PydanticCustomError("law_field", "\n".join(
                f"law.{k} = {shown_value(data[k])}: a field of law.model = {other!r}, and this scenario's "
                f"law.model is {model!r} (docs/laws.md lists each law's fields)" for k in stray))


class NowickiLaw(_Strict):
    """`law.model = "nowicki"`, the paper's law (demcross/laws/nowicki.py)."""

    model: Literal["nowicki"] = Field("nowicki", description='"nowicki" (the paper\'s law) or "parallel-bond"')
    density: Float = Field(1000.0, description="kg/m^3")
    bond_stiffness: Float = Field(1000.0, description="k, N/m^3: F = k*pi*min(ri,rj)^2*(l-l0)")
    repulsion_stiffness: Float = Field(1000.0, description="k_r, N/m^3: F = k_r*pi*min(ri,rj)^2*overlap")
    wall_stiffness: Float = Field(1000.0, description="k_w, N/m^3: F = k_w*pi*r^2*penetration")
    break_tension: BreakDistance = Field(1e-3, description='m, or "none"')
    break_compression: BreakDistance = Field(1e-3, description='m, or "none"')

    @model_validator(mode="before")
    @classmethod
    def _own_fields(cls, data):
        _fields_of_other_law(data, "nowicki")
        return data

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

    @property
    def largest_stiffness(self) -> float:
        """The stiffest of the law's springs per area, N/m^3 (the specimen's scale checks)."""
        return max(self.bond_stiffness, self.repulsion_stiffness, self.wall_stiffness)

    @property
    def wall_to_bond_stiffness(self) -> float:
        """The walls' stiffness over the stiffer of bond and repulsion (the error law's strike term)."""
        return self.wall_stiffness / max(self.bond_stiffness, self.repulsion_stiffness)


class ParallelBondLaw(_Strict):
    """`law.model = "parallel-bond"`: Potyondy & Cundall's parallel bond with the linear frictional contact
    (demcross/laws/parallel_bond.py, docs/laws.md)."""

    model: Literal["parallel-bond"] = Field(..., description='"parallel-bond"')
    density: Float = Field(1000.0, description="kg/m^3")
    bond_normal_stiffness: Float = Field(..., description="k_n of the bond, N/m^3: F_n = k_n*A*du_n, A = pi R^2")
    bond_shear_stiffness: Float = Field(..., description="k_s of the bond, N/m^3: F_s = k_s*A*du_s")
    bond_radius_ratio: Float = Field(1.0, description="bond radius R = ratio*min(ri,rj), 0 < ratio <= 1")
    bond_tensile_strength: Strength = Field(..., description='Pa, or "none"; breaks when F_n/A + |M_b|R/I exceeds it')
    bond_cohesion: Strength = Field(..., description='Pa, or "none"; shear strength = cohesion - sigma tan(angle)')
    bond_friction_angle: Float = Field(0.0, description="degrees, 0 <= angle < 90; sigma = F_n/A tensile positive")
    contact_normal_stiffness: Float = Field(..., description="N/m^3: contact k_n = this*pi*min(ri,rj)^2")
    contact_shear_stiffness: Float = Field(..., description="N/m^3: contact k_s = this*pi*min(ri,rj)^2")
    friction: Float = Field(0.0, description="Coulomb coefficient of sphere-sphere contacts, >= 0")
    wall_stiffness: Float = Field(1000.0, description="k_w, N/m^3: F = k_w*pi*r^2*penetration")
    wall_shear_stiffness: Float | None = Field(
        None, description="N/m^3: wall shear k = this*pi*r^2 (default: wall_stiffness x contact_shear_stiffness / "
        "contact_normal_stiffness, the contacts' ratio)")
    wall_friction: Float = Field(0.0, description="Coulomb coefficient of sphere-platen and sphere-wall contacts, >= 0")
    local_damping: Float = Field(0.0, description="Cundall's local non-viscous damping coefficient, 0 <= alpha < 1")

    @model_validator(mode="before")
    @classmethod
    def _own_fields(cls, data):
        _fields_of_other_law(data, "parallel-bond")
        return data

    @field_validator("density", "bond_normal_stiffness", "bond_shear_stiffness", "contact_normal_stiffness",
                     "wall_stiffness")
    @classmethod
    def _positive(cls, v, info):
        return _finite_positive(info.field_name, v)

    @field_validator("contact_shear_stiffness", "friction", "wall_friction", "wall_shear_stiffness")
    @classmethod
    def _non_negative(cls, v, info):
        if v is not None and not (math.isfinite(v) and v >= 0):
            raise ValueError(f"{info.field_name} must be a finite number >= 0")
        return v

    @field_validator("bond_tensile_strength", "bond_cohesion")
    @classmethod
    def _strength(cls, v, info):
        if v == "none":
            return v
        return _finite_positive(info.field_name, v)

    @field_validator("bond_radius_ratio")
    @classmethod
    def _ratio(cls, v):
        if not (math.isfinite(v) and 0 < v <= 1):
            raise ValueError("bond_radius_ratio must be in (0, 1]: the bond's disc within the smaller sphere")
        return v

    @field_validator("bond_friction_angle")
    @classmethod
    def _angle(cls, v):
        if not (math.isfinite(v) and 0 <= v < 90):
            raise ValueError("bond_friction_angle must be in [0, 90) degrees")
        return v

    @field_validator("local_damping")
    @classmethod
    def _damping(cls, v):
        if not (math.isfinite(v) and 0 <= v < 1):
            raise ValueError("local_damping must be in [0, 1): at 1 a sphere could not accelerate at all")
        return v

    def strength(self, kind: str) -> float:
        """bond_tensile_strength ("tensile") or bond_cohesion ("cohesion") as a number; +inf for "none"."""
        v = getattr(self, "bond_tensile_strength" if kind == "tensile" else "bond_cohesion")
        return math.inf if v == "none" else float(v)

    @property
    def largest_stiffness(self) -> float:
        """The stiffest of the law's springs per area, N/m^3 (the specimen's scale checks)."""
        return max(self.bond_normal_stiffness, self.bond_shear_stiffness, self.contact_normal_stiffness,
                   self.contact_shear_stiffness, self.wall_stiffness, self.wall_shear)

    @property
    def wall_to_bond_stiffness(self) -> float:
        """The walls' normal stiffness over the stiffer of bond and contact normal (the error law's strike term)."""
        return self.wall_stiffness / max(self.bond_normal_stiffness, self.contact_normal_stiffness)

    @property
    def wall_shear(self) -> float:
        """The wall shear stiffness, N/m^3: given, or the contacts' shear-to-normal ratio x wall_stiffness."""
        if self.wall_shear_stiffness is not None:
            return float(self.wall_shear_stiffness)
        return self.wall_stiffness * self.contact_shear_stiffness / self.contact_normal_stiffness


#: law.model -> the scenario's fields of that law (the formulas: demcross/laws/)
LAW_SPECS: dict[str, type[_Strict]] = {"nowicki": NowickiLaw, "parallel-bond": ParallelBondLaw}


def _law_model(value) -> str | None:
    if isinstance(value, dict):
        model = value.get("model", "nowicki")
        return model if isinstance(model, str) and model in LAW_SPECS else None
    return getattr(value, "model", None)


AnyLaw = Annotated[
    Union[Annotated[NowickiLaw, Tag("nowicki")], Annotated[ParallelBondLaw, Tag("parallel-bond")]],
    Discriminator(_law_model, custom_error_type="law_model",
                  custom_error_message=f"law.model must be one of {', '.join(map(repr, LAW_SPECS))}"),
]


class LoadingSpec(_Strict):
    platen_gap: Float = Field(0.0, description="m, initial gap between each platen and the specimen")
    motion: Literal["accelerate", "velocity"] = Field(
        "accelerate", description="from rest with uniform acceleration, or at constant velocity"
    )
    acceleration: Float = Field(0.001, description="m/s^2, each platen, for motion = accelerate")
    velocity: Float = Field(
        0.0, description="m/s, each platen, for motion = velocity; 0 (the default) = platens held still"
    )
    case: Literal[tuple(loadcases.CASES)] = Field(  # one home: the case modules' registry
        "platens", description=f"load case (demcross/loadcases/): {loadcases.summary()}",
    )
    confining_stress: Float | None = Field(
        None, gt=0, allow_inf_nan=False,
        description="Pa, triaxial only (required there): the stress the servo walls hold, every wall while the "
        "specimen consolidates, then the side walls while the platens load it",
    )
    consolidation_steps: Int | None = Field(
        None, gt=0, le=INT64_MAX,
        description="triaxial only: steps of the consolidation before the platens move, a multiple of "
        "output.every (default: a quarter of time.steps, rounded down to one)",
    )
    servo_gain: Float | None = Field(
        None, gt=0, le=1, allow_inf_nan=False,
        description="triaxial only: the share of the rigid-specimen correction a servo wall makes per step "
        "(default 0.5; demcross/loadcases/triaxial.py)",
    )
    grip_depth: Float | None = Field(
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
        # A platen held still is a real boundary condition: velocity = 0, written out or the default, holds
        # them. But a scenario that gives the other motion's rate (an acceleration) and no velocity was
        # switched to `velocity` and its rate forgotten: that is not silently a run without loading.
        if (self.motion == "velocity" and "velocity" not in self.model_fields_set
                and "acceleration" in self.model_fields_set):
            raise ValueError(
                f"motion = 'velocity' with acceleration = {self.acceleration:g} (the rate of motion = 'accelerate') "
                "and no velocity: give velocity > 0, or velocity = 0 for platens held still"
            )
        if self.motion == "accelerate" and self.acceleration <= 0:
            raise ValueError("motion = 'accelerate' needs acceleration > 0")
        return self


class TimeSpec(_Strict):
    dt: Float | Literal["auto"] = Field(
        0.001, description='s, or "auto": the largest dt whose predicted error meets `accuracy` (or safety x limit)'
    )
    steps: Int = Field(100, gt=0, le=INT64_MAX)
    accuracy: Float = Field(
        1e-4, gt=0, lt=1,
        description='relative pre-break platen-force error that dt = "auto" aims at, from the measured error '
        "law of demcross/stability.py (docs/benchmarks.md)",
    )
    safety: Float | None = Field(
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

    @field_validator("accuracy")
    @classmethod
    def _accuracy(cls, v):
        if v < MIN_ACCURACY:
            raise ValueError(
                f"accuracy must be at least {MIN_ACCURACY:g}: dt = \"auto\" is then at most 5e-4 of the stability "
                "limit (less when platens strike or under local damping), and the error law that sets it was measured down to 5e-6 (docs/benchmarks.md 2b)"
            )
        return v

    @field_validator("safety")
    @classmethod
    def _safety(cls, v):
        if v is not None and not (math.isfinite(v) and 0 < v <= 1):
            raise ValueError("safety must be a fraction of the stability limit, 0 < safety <= 1")
        return v


class OutputSpec(_Strict):
    every: Int = Field(1, gt=0, le=INT64_MAX, description="dataset row every N steps")
    snapshots: list[Int] = Field(default_factory=list, description="steps saved as particle snapshots (VTU)")


class Scenario(_Strict):
    name: Str = Field(..., min_length=1)
    description: Str = ""
    specimen: SpecimenSpec
    law: AnyLaw = NowickiLaw()
    loading: LoadingSpec = LoadingSpec()
    time: TimeSpec = TimeSpec()
    output: OutputSpec = OutputSpec()
    engines: dict[str, dict[str, Any]] = Field(
        default_factory=dict, description="per-engine adapter options, e.g. [engines.esys] bins = 8"
    )

    @field_validator("engines")
    @classmethod
    def _known_engines(cls, v):
        from demcross.registry import engine_names

        known = engine_names()
        unknown = [name for name in v if name not in known]
        if unknown:
            raise ValueError(
                f"unknown engine(s) {', '.join(map(repr, unknown))} in "
                f"{', '.join(f'[engines.{name}]' for name in unknown)}; known: {', '.join(known)}"
            )
        return v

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
    if str(source) in preset_names() and describe_path(path) is not None:
        res = resources.files(PRESETS_PACKAGE) / f"{source}.toml"
        text, base, label = res.read_text(), Path(str(res)).parent, f"preset {source}"
    else:
        problem = describe_path(path)
        if problem == "does not exist":
            raise InputError(
                f"scenario {str(source)!r}: no such file, and not a preset ({', '.join(preset_names())})"
            )
        text = read_text_file(path, "scenario", MAX_SCENARIO_BYTES)
        base, label = path.resolve().parent, str(path)
    return parse_toml(text, label), base, label


def toml_text(data: dict) -> str:
    """A scenario's data as TOML, through a TOML writer (tomli-w): any name, emoji and quotes included,
    reads back as it was (the calibrated scenarios, a campaign's copies)."""
    import tomli_w

    return tomli_w.dumps(data)


def parse_toml(text: str, label: str) -> dict:
    """TOML text as a dict, or an InputError: invalid TOML, or an integer Python will not convert (more
    than sys.get_int_max_str_digits() digits, 4300 by default)."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{label}: not valid TOML: {exc}") from None
    except ValueError as exc:  # "Exceeds the limit (4300 digits) for integer string conversion"
        raise InputError(f"{label}: not valid TOML here: {exc}") from None


BARE_WORD = re.compile(r"[A-Za-z][A-Za-z0-9_-]*")


def parse_override(assignment: str) -> tuple[list[str], Any]:
    """`law.break_compression=none` -> (['law', 'break_compression'], 'none'); values are TOML.

    A value that is not TOML is taken as a string only when it is one bare word (none, accelerate);
    anything else that fails to parse (`name="abc`) is an error, never a string made of the typo.
    """
    if "=" not in assignment:
        raise InputError(f"--set {assignment!r:.120}: expected key.path=value")
    key, raw = assignment.split("=", 1)
    path = [p.strip() for p in key.strip().split(".")]
    if not all(path):
        raise InputError(f"--set {assignment!r:.120}: empty part in key {key!r}")
    raw = raw.strip()
    try:
        parsed = tomllib.loads(f"v = {raw}")
    except ValueError as exc:  # TOMLDecodeError, or an integer of more digits than Python converts
        if BARE_WORD.fullmatch(raw):
            return path, raw
        raise InputError(
            f"--set {assignment!r:.120}: the value is not valid TOML ({exc}); quote a string: "
            f"{key.strip()}='\"...\"', or give one bare word"
        ) from None
    if set(parsed) != {"v"}:
        raise InputError(f"--set {assignment!r:.120}: the value must be one TOML value, not several lines")
    return path, parsed["v"]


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


def plain(value: Any) -> Any:
    """numpy scalars and containers of them as plain Python values, for messages (no np.float64(...))."""
    if isinstance(value, dict):
        return {plain(k): plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return type(value)(plain(v) for v in value)
    item = getattr(value, "item", None)
    if callable(item) and type(value).__module__ == "numpy":
        try:
            return item()
        except (TypeError, ValueError):
            return value
    return value


def shown_value(value: Any, limit: int = 60) -> str:
    """A value as it may appear in a message: plain Python repr, cut to `limit` characters."""
    if isinstance(value, dict):
        return "{...}"
    text = repr(plain(value))
    return text if len(text) <= limit else text[:limit] + "..."


def format_validation_error(label: str, exc: ValidationError) -> str:
    lines = []
    for err in exc.errors():
        parts = [str(p) for p in err["loc"] if not str(p).startswith("function-after")]
        # a law's fields are validated under its tag (law.parallel-bond.x): show them as law.x
        parts = [p for k, p in enumerate(parts) if not (k and parts[k - 1] == "law" and p in LAW_SPECS)]
        loc = ".".join(parts)
        msg = err["msg"].removeprefix("Value error, ")
        if err["type"] == "law_field":
            lines.extend(f"{label}: {line}" for line in msg.splitlines())
            continue
        if err["type"] == "law_model":
            given = err.get("input")
            model = given.get("model") if isinstance(given, dict) else given
            lines.append(f"{label}: {loc}.model = {shown_value(model)}: {msg}")
            continue
        if err["type"] == "extra_forbidden":
            msg = "unknown key"
        if err["type"] == "missing":
            lines.append(f"{label}: {loc}: missing (required)")
            continue
        lines.append(f"{label}: {loc or '(top level)'} = {shown_value(err.get('input'))}: {msg}")
    return "\n".join(dict.fromkeys(lines))


def validate(data: dict, label: str = "scenario") -> Scenario:
    try:
        return Scenario.model_validate(data)
    except ValidationError as exc:
        raise InputError(format_validation_error(label, exc)) from None


def resolve_paths(data: dict, base: Path) -> dict:
    """The specimen's relative file paths made absolute against the scenario's folder, in the raw data.

    Done before validation so that the Scenario is built once, complete, and never changed.
    """
    spec = data.get("specimen") if isinstance(data, dict) else None
    if not isinstance(spec, dict):
        return data
    resolved = dict(spec)
    for field in ("file", "bonds_file"):
        p = spec.get(field)
        if isinstance(p, str) and p and "\0" not in p:
            path = Path(p)
            resolved[field] = str(path if path.is_absolute() else (base / path).resolve())
    return {**data, "specimen": resolved}


def load_scenario(source: str | Path, overrides: list[str] | None = None) -> Scenario:
    """Load a scenario file or preset, apply `--set` overrides, resolve relative paths, validate."""
    data, base, label = _read_toml(source)
    data = apply_overrides(data, overrides or [])
    return validate(resolve_paths(data, base), label)


def json_schema() -> dict:
    return Scenario.model_json_schema()
