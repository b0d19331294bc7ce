"""The reference adapter: the paper's law exactly (adapters/reference_solver.py), run as a child process.

It is the oracle for every engine and the embedded default when no engine is installed. It can also
emulate an engine's deviation from the paper's law (`[engines.reference] emulate = "esys"`): the law
then comes, as data, from that engine's adapter (`Adapter.emulated_law`), so that a difference between
an engine and the paper can be split into law and implementation. run.json records it as
`"engine": {"name": "reference", "emulates": "esys", ...}`.
"""

from __future__ import annotations

import json
import sys
from typing import Literal

import numpy as np
import pandas as pd
from pydantic import BaseModel, ConfigDict, Field, field_validator

from demcross import dataset, events
from demcross.errors import EngineFailure, InputError
from demcross.laws.nowicki import pair_stiffness
from demcross.loadcases import boundary as load_case_boundary
from demcross.scenario import Scenario
from demcross.snapshots import SnapshotFrame

from .base import Adapter, EmulatedLaw, EngineInfo, FidelityItem, Job, Level, Profile, Results
from .reference_solver import EXTRA_QUANTITIES


class ReferenceOptions(BaseModel):
    model_config = ConfigDict(extra="forbid")
    integrator: Literal["velocity-verlet", "symplectic-euler"] = "velocity-verlet"
    skin: float | None = Field(None, gt=0, description="neighbour-list skin, m (default: the smallest radius)")
    emulate: str = Field("none", description="an engine whose law to use instead of the paper's (one whose "
                         "adapter has an emulated_law, e.g. esys), or none")
    platens: bool = Field(True, description="false: no platens at all (energy tests)")
    initial_velocity_std: float = Field(0.0, ge=0, description="m/s, random initial velocities (energy tests)")
    seed: int = 0
    variants: dict[str, str] = Field(
        default_factory=dict, description="parallel bond: parts run as an engine's variant (demcross.laws."
        "parallel_bond_variants.VARIANTS), over the emulated engine's, to measure what one difference changes")

    @field_validator("variants")
    @classmethod
    def _known_variants(cls, value: dict[str, str]) -> dict[str, str]:
        from demcross.laws.parallel_bond_variants import NEEDS_ENGINE_DATA, VARIANTS

        for part, choice in value.items():
            if part not in VARIANTS:
                raise ValueError(f"{part!r} is not a part with variants; choose among {sorted(VARIANTS)}")
            if choice not in VARIANTS[part]:
                raise ValueError(f"{part} = {choice!r}: choose one of {list(VARIANTS[part])}")
            if choice in NEEDS_ENGINE_DATA:
                raise ValueError(f"{part} = {choice!r} needs the engine's own numbers: set emulate = "
                                 f"{NEEDS_ENGINE_DATA[choice]!r} instead")
        return value

    @field_validator("emulate")
    @classmethod
    def _emulable(cls, value: str) -> str:
        if value != "none" and value not in emulable_engines():
            raise ValueError(f"{value!r} is not an engine whose law differs from the paper's; "
                             f"choose one of {['none', *emulable_engines()]}")
        return value


def emulable_engines() -> list[str]:
    """Engines whose adapter states a law of its own for the reference to emulate."""
    from demcross.registry import engine_names, get_adapter

    return [name for name in engine_names() if name != "reference"
            and (get_adapter(name).reference_emulation or get_adapter(name).law_emulations)]


def emulated_law(scenario: Scenario, specimen, options: ReferenceOptions) -> EmulatedLaw | None:
    """The engine's law the reference runs instead of the paper's, from that engine's adapter; None for
    the paper's law."""
    if options.emulate == "none":
        return None
    from demcross.registry import get_adapter

    engine = get_adapter(options.emulate)
    return engine.emulated_law(scenario, specimen, engine.parse_options(scenario))


class ReferenceAdapter(Adapter):
    name = "reference"
    Options = ReferenceOptions
    laws = ("nowicki", "parallel-bond")  # demcross/laws/: it is each law's definition
    boundary_parts = {  # demcross/loadcases/: it runs every case made of these parts
        "servo_walls": ("exact", "loadcases/triaxial.py's ReferenceServo, i.e. demcross.laws.shared.ServoWalls: the "
                                 "servo's steps 1-4 as written there, for both laws"),
        "side_walls": ("exact", "the platens' wall law on planes normal to x and y (loadcases/confined.py)"),
        "grips": ("exact", "positions x0 +- s(t) and velocities +-s'(t) set at every force evaluation; the gripped "
                           "spheres' forces are the grips' reaction (loadcases/tension.py)"),
    }

    def probe(self, profile: Profile) -> EngineInfo:
        import numpy
        import scipy

        return EngineInfo(
            self.name, True, version=f"numpy {numpy.__version__}, scipy {scipy.__version__}",
            binary=sys.executable, detail="built in",
        )

    def fidelity(self, scenario: Scenario, options: ReferenceOptions | None = None) -> list[FidelityItem]:
        options = options or ReferenceOptions()
        if scenario.law.model == "parallel-bond":
            from demcross.laws import parallel_bond

            items = {part: FidelityItem(part, Level.EXACT, "written out as docs/laws.md states it (demcross/laws/"
                                        "parallel_bond.py, adapters/reference_parallel_bond.py)")
                     for part in parallel_bond.PARTS}
        else:
            items = self._nowicki_fidelity(options)
        if options.emulate != "none":
            from demcross.registry import get_adapter

            engine = get_adapter(options.emulate)
            for part, note in engine.emulated_law_notes(scenario, engine.parse_options(scenario)).items():
                items[part] = FidelityItem(part, Level.APPROXIMATED, f"emulating {engine.title or engine.name}: {note}")
        if scenario.law.model == "parallel-bond" and options.variants:
            from demcross.laws.parallel_bond_variants import AFFECTS, VARIANTS

            for variant, choice in options.variants.items():
                for part in AFFECTS[variant]:
                    items[part] = FidelityItem(part, Level.APPROXIMATED,
                                               f"variant {variant} = {choice}: {VARIANTS[variant][choice]}")
        return list(items.values())

    @staticmethod
    def _nowicki_fidelity(options: ReferenceOptions) -> dict[str, FidelityItem]:
        exact = "written out from the paper's text"
        items = {part: FidelityItem(part, Level.EXACT, exact) for part in (
            "bond_force", "bond_rest_length", "break_tension", "break_compression", "repulsion",
            "repulsion_after_break", "bonded_pair_no_repulsion", "wall_law", "platen_motion",
            "translations_only")}
        items["integrator"] = FidelityItem(
            "integrator", Level.EXACT,
            "velocity Verlet: all forces, then all positions" if options.integrator == "velocity-verlet"
            else "symplectic Euler (ESyS-Particle's scheme): all forces, then all velocities and positions",
        )
        return items

    def emulated_law(self, scenario: Scenario, specimen, options: ReferenceOptions | None = None) -> EmulatedLaw | None:
        """The law this run applies when it emulates an engine: the runner takes its stability limit from
        these stiffnesses, the ones the run really has."""
        return emulated_law(scenario, specimen, options or self.parse_options(scenario))

    def initial_strain(self, scenario: Scenario, specimen, options: ReferenceOptions | None = None) -> float:
        """The emulated engine's (Adapter.initial_strain), when this run emulates one."""
        options = options or self.parse_options(scenario)
        if options.emulate == "none":
            return 0.0
        from demcross.registry import get_adapter

        engine = get_adapter(options.emulate)
        return engine.initial_strain(scenario, specimen, engine.parse_options(scenario))

    def emulates(self, scenario: Scenario) -> str | None:
        emulate = self.parse_options(scenario).emulate
        return None if emulate == "none" else emulate

    def check(self, job: Job) -> list[str]:
        """The parallel bond has one integrator (velocity Verlet with rotations) and no emulated engine yet."""
        opt = job.options or ReferenceOptions()
        if job.scenario.law.model == "parallel-bond":
            if opt.integrator != "velocity-verlet":
                raise InputError(f"engines.reference.integrator = {opt.integrator!r}: law.model = 'parallel-bond' runs "
                                 "velocity Verlet in v and omega only (docs/laws.md)")
            if opt.emulate != "none":
                from demcross.registry import get_adapter

                if not get_adapter(opt.emulate).emulation_for("parallel-bond"):
                    raise InputError(f"engines.reference.emulate = {opt.emulate!r}: the {opt.emulate} engine runs "
                                     "law.model = 'parallel-bond' as the law states it, or not at all: there is no "
                                     "law of its own to emulate; leave emulate at none")
        return []

    def bond_law(self, job: Job, emulated: EmulatedLaw | None = None) -> pd.DataFrame:
        """Per-bond stiffness kA and break distances: the paper's, or an emulated engine's."""
        if emulated is not None:
            return emulated.bond_table()
        sp, law = job.specimen, job.scenario.law
        ri, rj = sp.radii[sp.bonds[:, 0]], sp.radii[sp.bonds[:, 1]]
        m = len(sp.bonds)
        return pd.DataFrame({
            "kA": pair_stiffness(law.bond_stiffness, ri, rj),
            "break_tension": np.full(m, law.break_distance("tension")),
            "break_compression": np.full(m, law.break_distance("compression")),
        })

    def write_inputs(self, job: Job) -> None:
        sc, opt = job.scenario, job.options
        parallel_bond = sc.law.model == "parallel-bond"
        emulated = emulated_law(sc, job.specimen, opt)
        if not parallel_bond:
            self.bond_law(job, emulated).to_csv(job.inputs / "bond_law.csv", index=False, float_format="%.17g")
        case = load_case_boundary(sc, job.specimen)
        cfg = {
            "particles": "particles.csv",
            "bonds": "bonds.csv",
            "bond_law": None if parallel_bond else "bond_law.csv",
            "law": parallel_bond_params(sc.law) if parallel_bond else {
                "density": sc.law.density, "repulsion_stiffness": sc.law.repulsion_stiffness,
                "wall_stiffness": sc.law.wall_stiffness},
            "boundary": case.write(job.inputs),
            "platens": {"enabled": opt.platens and case.platens, "bottom_z0": job.platen_z0[0], "top_z0": job.platen_z0[1],
                        "motion": sc.loading.motion, "acceleration": sc.loading.acceleration,
                        "velocity": sc.loading.velocity},
            "dt": job.dt,
            "steps": sc.time.steps,
            "every": sc.output.every,
            "snapshots": sc.output.snapshots,
            "integrator": opt.integrator,
            "skin": opt.skin or float(job.specimen.radii.min()),  # 12 % faster than half (docs/benchmarks.md)
            "initial_velocity_std": opt.initial_velocity_std,
            "seed": opt.seed,
        }
        if parallel_bond and opt.variants:
            cfg["variants"] = {**(pb_variants(emulated) if emulated is not None else {}), **opt.variants}
        elif emulated is not None and parallel_bond:
            cfg["variants"] = pb_variants(emulated)
        if emulated is not None and parallel_bond:
            for key, table in (("bond_data", emulated.bond_data), ("sphere_data", emulated.sphere_data)):
                if table is not None:
                    table.to_csv(job.inputs / f"{key}.csv", index=False, float_format="%.17g")
                    cfg[key] = f"{key}.csv"
        elif emulated is not None:
            particle_law = emulated.particle_table()
            if particle_law is not None:
                particle_law.to_csv(job.inputs / "particle_law.csv", index=False, float_format="%.17g")
                cfg["particle_law"] = "particle_law.csv"
            if emulated.break_after_acting:
                cfg["break_after_acting"] = True
        # json writes inf as Infinity, which json reads back: "none" break distances survive.
        (job.inputs / "reference.json").write_text(json.dumps(cfg, indent=2) + "\n")

    def command(self, job: Job):
        return [sys.executable, "-m", "demcross.adapters.reference_solver", "inputs/reference.json"], {}

    def read_outputs(self, job: Job) -> Results:
        series = job.raw / "series.csv"
        if not series.is_file():
            raise EngineFailure(f"reference wrote no {series.name}")
        df = pd.read_csv(series)
        stray = [c for c in df.columns if c not in dataset.COLUMNS and c not in EXTRA_QUANTITIES]
        if stray or not df.columns.is_unique:
            raise EngineFailure(f"reference: raw/{series.name} has columns {list(df.columns)}: {stray or 'repeated'} "
                                f"are neither dataset columns nor the reference's own {EXTRA_QUANTITIES}")
        try:  # by name: a declared column the solver does not write is null (dataset.table)
            table = dataset.table(self.name, extra={q: df[q] for q in EXTRA_QUANTITIES if q in df},
                                  **{c: df[c] for c in df.columns if c in dataset.COLUMNS})
        except ValueError as exc:
            raise EngineFailure(f"reference: raw/{series.name}: {exc}") from None
        frames = []
        for step in job.scenario.output.snapshots:
            path = job.raw / f"snapshot_{step:06d}.npz"
            if not path.is_file():
                raise EngineFailure(f"reference wrote no snapshot for step {step} ({path.name})")
            snap = np.load(path)
            extra = {"velocity": snap["velocity"]}
            if "angular_velocity" in snap:
                extra["angular_velocity"] = snap["angular_velocity"]
            frames.append(SnapshotFrame(step, snap["positions"], snap["broken_bonds"], extra))
        ev = events.read_break_logs(self.name, [job.raw / events.BREAK_LOG], job.specimen.bonds, job.dt)
        return Results(table, tuple(frames), events=ev)

    def events_fidelity(self, scenario: Scenario, options: ReferenceOptions | None = None) -> dict[str, dict]:
        exact = "the solver logs each bond it breaks as it breaks it (raw/breaks.txt)"
        carried = ("the bond's normal and shear force and the two stresses its break test compared"
                   if scenario.law.model == "parallel-bond" else
                   "extension l - l0 and normal force kA (l - l0) of the test; no shear or stresses under a law that "
                   "breaks on distances")
        return {"step": {"level": "exact", "how": exact},
                "bond": {"level": "exact", "how": exact},
                "position": {"level": "exact", "how": "(x_i + x_j)/2 at the positions the break test saw"},
                "mode": {"level": "exact", "how": "the break test that fired"},
                "at_break": {"level": "exact", "how": carried}}


def pb_variants(emulated: EmulatedLaw) -> dict[str, str]:
    """An engine's parallel-bond variants (EmulatedLaw.variants) as the solver reads them (reference.json
    "variants"), each one checked against demcross.laws.parallel_bond_variants.VARIANTS."""
    from demcross.laws.parallel_bond_variants import VARIANTS

    for part, choice in emulated.variants.items():
        if choice not in VARIANTS.get(part, {}):
            raise RuntimeError(f"the {emulated.engine} adapter's emulated law has variant {part} = {choice!r}, which "
                               "demcross.laws.parallel_bond_variants.VARIANTS does not define")
    return dict(emulated.variants)


def parallel_bond_params(law) -> dict:
    """The parallel-bond law's numbers as the solver reads them (reference.json "law"): strengths of
    "none" as inf (json writes Infinity, which it reads back), the wall shear stiffness resolved."""
    return {"model": law.model, "density": law.density, "bond_normal_stiffness": law.bond_normal_stiffness,
            "bond_shear_stiffness": law.bond_shear_stiffness, "bond_radius_ratio": law.bond_radius_ratio,
            "bond_tensile_strength": law.strength("tensile"), "bond_cohesion": law.strength("cohesion"),
            "bond_friction_angle": law.bond_friction_angle, "contact_normal_stiffness": law.contact_normal_stiffness,
            "contact_shear_stiffness": law.contact_shear_stiffness, "friction": law.friction,
            "wall_stiffness": law.wall_stiffness, "wall_shear_stiffness": law.wall_shear,
            "wall_friction": law.wall_friction, "local_damping": law.local_damping}
