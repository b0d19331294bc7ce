"""ESyS-Particle 2.3.5: the paper's own engine, with its deviations from the paper's text measured.

ESyS-Particle cannot give every bond its own stiffness k*pi*min(ri,rj)^2: its interaction groups carry
one stiffness (and, for bonds, one break ratio) each. So the spheres are sorted into radius classes and
the bonds into groups, and each group gets the value that keeps its worst relative error smallest.
The rule lives in `esys_model` and nowhere else: the adapter writes its result into inputs/params.json
for the static driver (templates/esys/crush.py), and `EsysAdapter.emulated_law` hands the same numbers
to the reference adapter as data (`[engines.reference] emulate = "esys"`), which is then the
like-for-like oracle for this engine.

How each part of the law is expressed (what is approximate is measured in docs/esys.md):

* radius classes: `bins` classes with geometric edges between the smallest and largest radius (one
  class per distinct radius when there are no more than `bins`, which makes everything below exact for
  a one-radius specimen). A sphere of class c gets the particle tag 2^(c+1) - 1 ("thermometer" code),
  so that ESyS's tag/mask test can select "exactly class c" and "class c or larger".
* bonds: NRotShortBondPrms, rest length = the initial distance (the specimen's l0; a bond whose l0
  differs from its initial distance cannot be expressed and is refused), F = K*(l - l0). A bond goes to
  the group (class of its smaller sphere, rest-length bin): `break_bins` geometric bins of l0 within
  each class. Each group's K is k*pi*rho^2 with rho^2 chosen so that the relative stiffness error of its
  bonds lies in +-e, e as small as possible (K = 2ab/(a+b) for true stiffnesses in [a, b]); its
  breakDistance ratio is break_tension / L with L the mid-range of its rest lengths (ESyS breaks at
  l - l0 > ratio*l0, relative, and only in tension).
* repulsion: one NRotElasticPrms group per class c (scaling off: F = K*overlap from true contact),
  for pairs whose smaller sphere is of class c (tags: first exactly c, second c or larger), K from the
  class's radius range as above; an exclusion per bond group keeps repulsion off bonded pairs while the
  bond holds. A pair whose bond broke joins its repulsion group at ESyS's next neighbour rebuild; the
  Verlet distance is kept below half the shortest approach a broken pair needs to touch again, which
  forces that rebuild before it can: repulsion after a break is then exact.
* platens: two ESyS walls (infinite planes) with NRotElasticWallPrms per wall and class. ESyS applies
  3.141592654*r*K*penetration (its own pi), so K = k_w*pi/3.141592654*R with R from the class's radius
  range. A centre that passes the wall is pushed back with r + depth, as the reference's plane does.
  The script moves each wall before each step to the height demcross computed for it
  (demcross.laws.shared.platen_travel), and forces a neighbour rebuild when the walls have moved far enough that
  a sphere could meet one without being listed near it (ESyS does not rebuild for moving walls).
* load cases (demcross/loadcases/, inputs/boundary.json): `confined` adds four fixed walls grouped per
  radius class as the platens; `triaxial` moves those six walls before every call by shared.ServoWalls (the
  reference's servo, copied beside the driver) from the last call's getWallForce, with each sphere's wall
  stiffness as ESyS applies it (esys_particles.csv wall_k); under `tension` each gripped sphere's tag carries its grip's bit, the
  grips are non-dynamic (measured: ESyS never integrates them) and moveTaggedParticlesBy moves them to
  each step's height (inputs/grip_path.csv); a tagged force saver gives each grip's reaction.
* what ESyS cannot do: break a bond in compression (unsupported: compressed bonds keep pushing with
  the bond stiffness and never break; `check` warns), and it applies a bond's force once more in the
  step its extension passes the break, removing it at the start of the next step.
* time stepping: ESyS's step m removes the bonds that broke in step m-1, computes all forces from the
  positions of step m-1, then integrates v += F/m*dt, x += v*dt (symplectic Euler). The dataset's step
  n therefore takes positions and kinetic energy after call n, platen forces from call n+1 (walls at
  step n's heights) and intact-bond counts after call n+2: the script runs steps+2 calls.
* particles are created with one `createParticles` call (exact masses from demcross.laws.shared.sphere_mass);
  measured against `createParticle` per sphere and a geometry-file read in docs/esys.md.

The script is the static driver templates/esys/crush.py, copied unchanged into inputs/ (adapters/drivers.py);
write_inputs gives it its numbers, classes and bond groups in inputs/params.json, declared in
templates/contracts.py (EsysNowickiParams, EsysParallelBondParams; copied beside the driver). Run as
`mpirun -np W+1 esysparticle inputs/crush.py` (one master, W workers = `--ranks`) under Debian's Python,
never imported here.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass
from typing import Literal

import numpy as np
import pandas as pd
from pydantic import BaseModel, ConfigDict, Field

from demcross import dataset, events
from demcross.errors import EngineFailure, InputError
from demcross.laws.shared import platen_travel, sphere_mass, sphere_wall_stiffness
from demcross.laws.nowicki import pair_stiffness
from demcross.loadcases import boundary as load_case_boundary
from demcross.loadcases.base import BOTTOM_GRIP, TOP_GRIP
from demcross.scenario import Scenario
from demcross.snapshots import SnapshotFrame
from demcross.specimen import Specimen, rest_lengths
from demcross.templates import contracts

from .base import (Adapter, EmulatedLaw, EngineInfo, FidelityItem, Job, Level, Mpirun, Profile, Results,
                   read_raw_table, which)
from . import esys_pb
from .esys_binning import ESYS_PI, classes as _classes, minimax_ratio_value as _minimax_ratio_value
from .drivers import copy_driver, finite_or_null, write_params, write_servo_path

SCRIPT = "crush.py"
# the parallel bond's driver (RotBond, RotFriction), which imports crush.py beside it for the loop and walls
PB_SCRIPT = "parallel_bond.py"
# Tags are 32-bit ints and class c uses bits c and c+1.
MAX_CLASSES = 30
# Under `tension` a gripped sphere's tag also carries its grip's bit (above every class bit), so that
# moveTaggedParticlesBy, setParticleNonDynamic (exact tag match) and the tagged savers find the grips.
TOP_GRIP_BIT, BOTTOM_GRIP_BIT = 1 << 29, 1 << 30
MAX_CLASSES_WITH_GRIPS = 28
# A bond whose l0 differs from its initial distance by more than this (relative) is pre-stretched.
REST_LENGTH_TOLERANCE = 1e-9
# Chosen from the measured trade-off in docs/esys.md (paper specimen crushed, ESyS worker CPU time against
# the deviation from the paper's law): 12 classes halve the platen-force error of 8 for ~13% more CPU;
# more classes cost more and gain little; 4 rest-length bins as good as 8.
DEFAULT_BINS = 12
DEFAULT_BREAK_BINS = 4
# ESyS's own console lines that say nothing about this run, and mpirun's boxed notice when a process
# exits non-zero (the script's traceback comes before it).
BANNER = re.compile(
    r"^(CSubLatticeControler::initMPI\(\)|slave started at local/global rank .*|constructing FieldMaster for .*"
    r"|----TIME STEP: .*----|-+|Primary job +terminated normally, but \d+ process returned"
    r"|a non-zero exit code\. Per user-direction, the job has been aborted\."
    r"|mpirun detected that one or more processes exited with non-zero status, thus causing"
    r"|the job to be terminated\. The first process to do so was:|Process name: .*|Exit code: +\d+)$"
)


class EsysOptions(BaseModel):
    model_config = ConfigDict(extra="forbid")
    bins: int = Field(DEFAULT_BINS, ge=1, le=MAX_CLASSES,
                      description="radius classes: bond stiffness bins by min(ri,rj), repulsion and wall classes")
    break_bins: int = Field(DEFAULT_BREAK_BINS, ge=1, le=64,
                            description="rest-length bins per radius class, for the relative break ratio")
    verlet_distance: float | None = Field(
        None, gt=0, description="m; default 0.2 x smallest radius, capped so repulsion after a break is exact")
    grid_spacing: float | None = Field(None, gt=0, description="m; default max(2.5 rmax, 2 rmax + verlet distance)")
    platens: bool = Field(True, description="false: no walls at all (two-particle and energy tests)")
    bond_bins: int = Field(
        esys_pb.DEFAULT_BOND_BINS, ge=1, le=256,
        description="parallel bond: initial-length bins of the bonds (one RotBondPrms group each; ESyS scales the "
        "rest by the spheres' radii exactly)")
    break_steps: Literal["exact", "output"] = Field(
        "exact", description="exact: the driver reads every bond group's list after every step, so each break "
        "carries its own step (measured cost in docs/esys.md); output: only at the output steps, a break then "
        "carries the first output step that lacks it")
    break_fix: bool = Field(
        True, description="true: an empty first group takes the pair list ESyS hands out after bond breaks "
        "(else contacts between spheres whose bonds broke in the same step repel twice until the next rebuild)")


# ----------------------------------------------------------------------------- the binning rule


@dataclass
class EsysModel:
    """What ESyS will really be given, and what each bond and sphere will really feel."""

    particle_class: np.ndarray  # (N,) radius class of each sphere
    class_tag: np.ndarray  # (C,) particle tag of each class
    class_exact_mask: np.ndarray  # (C,) mask selecting exactly the class
    class_at_least_mask: np.ndarray  # (C,) mask selecting the class and larger ones
    class_repulsion_k: np.ndarray  # (C,) N/m, NRotElasticPrms normalK
    class_wall_k: np.ndarray  # (C,) NRotElasticWallPrms normalK (ESyS multiplies by ESYS_PI*r)
    bond_group: np.ndarray  # (M,) group (= connection tag) of each bond
    group_class: np.ndarray  # (G,) radius class of the smaller sphere of the group's bonds
    group_k: np.ndarray  # (G,) N/m
    group_break_ratio: np.ndarray  # (G,) l - l0 > ratio * l0 breaks; inf when nothing breaks
    initial_distance: np.ndarray  # (M,) what ESyS takes as rest length

    # per bond / per sphere, as ESyS applies them
    @property
    def bond_k(self) -> np.ndarray:
        return self.group_k[self.bond_group]

    @property
    def bond_break_tension(self) -> np.ndarray:
        return self.group_break_ratio[self.bond_group] * self.initial_distance

    @property
    def particle_repulsion_k(self) -> np.ndarray:
        """A pair repels with the smaller of its two spheres' values (its smaller sphere's class)."""
        return self.class_repulsion_k[self.particle_class]

    def particle_wall_k(self, radii) -> np.ndarray:
        # the product in ESyS's order: (3.141592654 * r) * K
        return (ESYS_PI * np.asarray(radii)) * self.class_wall_k[self.particle_class]


def esys_options(scenario: Scenario) -> EsysOptions:
    from pydantic import ValidationError

    try:
        return EsysOptions.model_validate(scenario.engines.get("esys", {}))
    except ValidationError as exc:
        from demcross.scenario import format_validation_error

        raise InputError(format_validation_error("engines.esys", exc)) from None


def esys_model(specimen: Specimen, scenario: Scenario, options: EsysOptions | None = None) -> EsysModel:
    """THE binning rule: radius classes, bond groups and the one value each group gets."""
    options = options or esys_options(scenario)
    law = scenario.law
    r = specimen.radii
    cls = _classes(r, options.bins)
    n_classes = int(cls.max()) + 1
    c = np.arange(n_classes)
    tag = (1 << (c + 1)) - 1
    exact_mask = (1 << c) | (1 << (c + 1))
    at_least_mask = 1 << c
    r_lo = np.array([r[cls == k].min() for k in c])
    r_hi = np.array([r[cls == k].max() for k in c])
    # pairs whose smaller sphere is in class k have min(r) in the class's radius range
    repulsion_k = _minimax_ratio_value(pair_stiffness(law.repulsion_stiffness, r_lo, r_lo),
                                       pair_stiffness(law.repulsion_stiffness, r_hi, r_hi))
    # ESyS multiplies the wall's K by its own pi times r, so the K each sphere needs is linear in r
    wall_k = _minimax_ratio_value(sphere_wall_stiffness(law.wall_stiffness, r_lo) / (ESYS_PI * r_lo),
                                  sphere_wall_stiffness(law.wall_stiffness, r_hi) / (ESYS_PI * r_hi))

    b = specimen.bonds
    dist = rest_lengths(specimen.positions, b)
    group = np.zeros(len(b), dtype=np.int64)
    group_class, group_k, group_ratio = [], [], []
    if len(b):
        true_k = pair_stiffness(law.bond_stiffness, r[b[:, 0]], r[b[:, 1]])
        bond_class = np.minimum(cls[b[:, 0]], cls[b[:, 1]])
        d_t = law.break_distance("tension")
        for k in range(n_classes):
            members = np.flatnonzero(bond_class == k)
            if not len(members):
                continue
            sub = _classes(dist[members], options.break_bins)
            for s in range(int(sub.max()) + 1):
                mine = members[sub == s]
                group[mine] = len(group_k)
                group_class.append(k)
                group_k.append(_minimax_ratio_value(true_k[mine].min(), true_k[mine].max()))
                mid = 0.5 * (dist[mine].min() + dist[mine].max())
                group_ratio.append(math.inf if math.isinf(d_t) else d_t / mid)
    return EsysModel(
        particle_class=cls, class_tag=tag, class_exact_mask=exact_mask, class_at_least_mask=at_least_mask,
        class_repulsion_k=repulsion_k, class_wall_k=wall_k, bond_group=group,
        group_class=np.array(group_class, dtype=np.int64), group_k=np.array(group_k, dtype=float),
        group_break_ratio=np.array(group_ratio, dtype=float), initial_distance=dist,
    )


def binning_errors(specimen: Specimen, scenario: Scenario, model: EsysModel) -> dict[str, float]:
    """Largest relative deviation of what ESyS applies from the paper's law, per part, on this specimen."""
    law, r, b = scenario.law, specimen.radii, specimen.bonds
    out = {}
    if len(b):
        true_k = pair_stiffness(law.bond_stiffness, r[b[:, 0]], r[b[:, 1]])
        out["bond_stiffness"] = float(np.max(np.abs(model.bond_k / true_k - 1.0)))
        d_t = law.break_distance("tension")
        out["break_tension"] = 0.0 if math.isinf(d_t) else float(np.max(np.abs(model.bond_break_tension / d_t - 1.0)))
    rk = model.particle_repulsion_k
    out["repulsion_stiffness"] = float(np.max(np.abs(rk / pair_stiffness(law.repulsion_stiffness, r, r) - 1.0)))
    out["wall_stiffness"] = float(np.max(np.abs(model.particle_wall_k(r) / sphere_wall_stiffness(law.wall_stiffness, r)
                                                - 1.0)))
    return out


# ----------------------------------------------------------------------------- the reference's emulation


def emulated_bond_law(specimen: Specimen, scenario: Scenario) -> pd.DataFrame:
    """Per bond: the stiffness and tension break distance ESyS really applies; it never breaks in compression."""
    return EsysAdapter().emulated_law(scenario, specimen).bond_table()


def emulated_particle_law(specimen: Specimen, scenario: Scenario) -> pd.DataFrame:
    """Per sphere: repulsion stiffness (a pair takes the smaller of its two values) and wall stiffness, N/m."""
    return EsysAdapter().emulated_law(scenario, specimen).particle_table()


def emulated_law_note(scenario: Scenario) -> dict[str, str]:
    o = esys_options(scenario)
    binned = f"{o.bins} radius classes"
    return {
        "bond_force": f"one stiffness per bond group ({binned} of min(ri,rj) x {o.break_bins} rest-length bins)",
        "break_tension": "relative: breaks at l - l0 > ratio*l0, one ratio per bond group; the bond still acts "
                         "in the step it passes the break",
        "break_compression": "never: ESyS bonds break in tension only",
        "repulsion": f"one stiffness per radius class of the smaller sphere ({binned})",
        "wall_law": f"3.141592654*r*K with one K per radius class ({binned})",
    }


# ----------------------------------------------------------------------------- the adapter


class EsysAdapter(Adapter):
    name = "esys"
    title = "ESyS-Particle"
    supports = {"ranks": True, "threads": False}
    Options = EsysOptions
    # ESyS-Particle's own law (tension-only, binned by radius class) and its symplectic Euler, in the
    # reference: the like-for-like oracle the comparisons hold this engine to
    boundary_parts = {  # demcross/loadcases/: it runs every case made of these parts
        "side_walls": ("approximated", "four more ESyS walls (createWall, fixed) with NRotElasticWallPrms per wall and "
                       "radius class, exactly as the platens: 3.141592654*r*K*penetration with one K per class, so "
                       "binned like the wall_law row (exact for one radius); getWallForce per wall. Against the "
                       "reference emulating ESyS's law: round-off (docs/esys.md)"),
        "grips": ("exact", "the gripped spheres are made non-dynamic (measured: the integrator then leaves them "
                  "where they are, whatever their velocity) and moveTaggedParticlesBy puts them at s(t) before "
                  "every step; the reaction is a TaggedParticleVectorFieldSaverPrms SUM of the forces on each "
                  "grip's spheres, which ESyS writes with 6 significant digits (docs/esys.md)"),
        "servo_walls": ("approximated", "the four side walls and the platens moved by moveWallBy before every call by "
                        "demcross.laws.shared.ServoWalls (the reference's servo, copied beside the driver) from the last "
                        "call's getWallForce and the positions its forces saw; the servo's stiffness K sums each "
                        "sphere's wall stiffness as ESyS applies it (3.141592654*r*K of its class): the wall law binned "
                        "as the side_walls row. Against the reference emulating ESyS (docs/esys.md): the paper's law "
                        "to 5.6e-14, the parallel bond within 1.7e-9 undamped; pbm-triaxial-smoke held within 0.2 %"),
    }
    reference_emulation = {"engines.reference.emulate": '"esys"',
                           "engines.reference.integrator": '"symplectic-euler"'}
    # the parallel bond's: ESyS's rotational bond, friction and integrator as variants (esys_pb.VARIANTS)
    law_emulations = {"parallel-bond": {"engines.reference.emulate": '"esys"'}}
    laws = ("nowicki", "parallel-bond")

    def default_profile(self) -> Profile:
        # ESyS always runs 1 master + the workers, so always under mpirun (oversubscribed: the master idles)
        return Profile(binary="esysparticle", launcher=Mpirun(oversubscribe=True),
                       version_argv=("dpkg-query", "-W", "-f", "${Version}", "esys-particle"))

    def probe(self, profile: Profile) -> EngineInfo:
        binary = profile.found_binary()
        if binary is None:
            return EngineInfo(self.name, False, detail="no `esysparticle` on PATH (Debian package esys-particle)")
        if profile.launcher is not None and which(profile.launcher.program) is None:
            return EngineInfo(self.name, False, binary=binary,
                              detail=f"no `{profile.launcher.program}` on PATH (openmpi-bin)")
        return EngineInfo(self.name, True, version=profile.version(), binary=binary,
                          detail="driven by the static inputs/crush.py reading inputs/params.json, under mpirun "
                                 "(1 master + workers)")

    # ------------------------------------------------------------------ the engine's law
    def emulated_law(self, scenario: Scenario, specimen: Specimen, options: EsysOptions | None = None) -> EmulatedLaw:
        """Binned stiffnesses and tension-only, relative breaks (esys_model), a bond acting in the step it
        breaks; under the parallel bond ESyS's rotational bond and friction (esys_pb)."""
        if scenario.law.model == "parallel-bond":
            return esys_pb.emulated_law(specimen, scenario, options or esys_options(scenario))
        model = esys_model(specimen, scenario, options)
        return EmulatedLaw(
            engine=self.name, bond_stiffness=model.bond_k, break_tension=model.bond_break_tension,
            break_compression=np.full(len(specimen.bonds), math.inf),
            repulsion_stiffness=model.particle_repulsion_k, wall_stiffness=model.particle_wall_k(specimen.radii),
            break_after_acting=True,
        )

    def initial_strain(self, scenario: Scenario, specimen: Specimen, options: EsysOptions | None = None) -> float:
        if scenario.law.model != "parallel-bond":
            return 0.0
        return esys_pb.initial_strain(specimen, scenario, options or esys_options(scenario))

    def emulated_law_notes(self, scenario: Scenario, options: EsysOptions | None = None) -> dict[str, str]:
        if scenario.law.model == "parallel-bond":
            return esys_pb.emulated_law_notes()
        return emulated_law_note(scenario)

    # ------------------------------------------------------------------ what the engine does
    def fidelity(self, scenario: Scenario, options: EsysOptions | None = None) -> list[FidelityItem]:
        o = options or EsysOptions()
        if scenario.law.model == "parallel-bond":
            return esys_pb.fidelity(scenario, o)
        bins = f"bins = {o.bins}, break_bins = {o.break_bins}"
        return [
            FidelityItem("bond_force", Level.APPROXIMATED,
                         f"NRotShortBondPrms F = K*(l - l0) with one K per bond group ({bins}): K = k*pi*rho^2 "
                         "keeps each group's relative stiffness error within +-e, e smallest; paper specimen, "
                         "defaults: 13.3% max, 6.6% mean (exact for one radius; each run's maximum is in its "
                         "run.json warnings). With repulsion and walls binned alike it moves the paper crush's "
                         "platen forces by 0.7% of their peak and its intact bonds by 19 of 10350 (docs/esys.md)"),
            FidelityItem("bond_rest_length", Level.EXACT,
                         "NRotShortBondPrms takes the initial distance, which is the specimen's l0 (a bond made "
                         "pre-stretched, l0 != initial distance, is refused)"),
            FidelityItem("break_tension", Level.APPROXIMATED,
                         f"ESyS breaks at l - l0 > ratio*l0, one ratio per bond group ({bins}): ratio = "
                         "break_tension / mid-range l0 of the group, so the break distance is within +-e of "
                         "the paper's (paper specimen, defaults: 13.8% max, 5.7% mean; exact for one bond "
                         "length); the bond still acts in the step it passes the break and is removed at the "
                         "start of the next"),
            FidelityItem("break_compression", Level.UNSUPPORTED,
                         "no ESyS bond breaks in compression: a compressed bond keeps pushing with its bond "
                         "stiffness and still holds in tension (a warning when the scenario asks for it); "
                         "effect on smoke and the paper crush in docs/esys.md"),
            FidelityItem("repulsion", Level.APPROXIMATED,
                         f"NRotElasticPrms (scaling off) F = K*overlap from true contact, one K per radius class "
                         f"of the smaller sphere (bins = {o.bins}), selected by particle tags: paper specimen, "
                         "defaults: within 13.3%"),
            FidelityItem("repulsion_after_break", Level.EXACT,
                         "a broken pair joins its repulsion group at the next neighbour rebuild, and the Verlet "
                         "distance is kept below half the approach it needs to touch again, which forces that "
                         "rebuild first (ESyS's own after-break pair list, which duplicates contacts, is "
                         "diverted to an empty group)"),
            FidelityItem("bonded_pair_no_repulsion", Level.EXACT,
                         "createExclusion(bond group, repulsion group of its class) for every bond group"),
            FidelityItem("wall_law", Level.APPROXIMATED,
                         f"NRotElasticWallPrms: 3.141592654*r*K*penetration with one K per radius class "
                         f"(bins = {o.bins}): within 6.7% (max, 3.3% mean) on the paper specimen; pushes back a "
                         "centre past the wall"),
            FidelityItem("platen_motion", Level.EXACT,
                         "moveWallBy before every step to the height demcross computed for it, with a forced "
                         "neighbour rebuild whenever the walls have moved far enough to meet unlisted spheres"),
            FidelityItem("translations_only", Level.EXACT,
                         "NRotSphere (no rotational DOF), no friction (NRotElastic), no gravity, no damping"),
            FidelityItem("integrator", Level.EXACT,
                         "all forces, then all velocities and positions: symplectic Euler v += F/m dt, "
                         "x += v dt, a leapfrog with the half-step velocity: from a force-free start its "
                         "positions equal velocity Verlet's, its kinetic energy is the half-step one's"),
        ]

    def check(self, job: Job) -> list[str]:
        sc, sp = job.scenario, job.specimen
        if not job.options.platens and load_case_boundary(sc, sp).servo is not None:
            raise InputError(f"engines.esys.platens = false with loading.case = {sc.loading.case!r}: its platens are "
                             "servo walls (they consolidate the specimen, then load it); leave engines.esys.platens "
                             "at true")
        if job.options.bins > MAX_CLASSES_WITH_GRIPS and load_case_boundary(sc, sp).grip is not None:
            raise InputError(f"engines.esys.bins = {job.options.bins}: with grips (loading.case = "
                             f"{sc.loading.case!r}) at most {MAX_CLASSES_WITH_GRIPS} (ESyS's 32-bit particle tags "
                             "hold the radius classes and the two grips' bits)")
        if sc.law.model == "parallel-bond":
            return esys_pb.check(job)
        warnings = []
        if len(sp.bonds):
            dist = rest_lengths(sp.positions, sp.bonds)
            off = np.abs(sp.rest_lengths - dist) > REST_LENGTH_TOLERANCE * dist
            if off.any():
                k = int(np.flatnonzero(off)[0])
                i, j = (int(x) for x in sp.bonds[k])
                raise InputError(
                    f"specimen.bonds_file: bond ({i}, {j}) has l0 = {float(sp.rest_lengths[k])!r} m but its spheres "
                    f"start {float(dist[k])!r} m apart: ESyS-Particle's bonds (NRotShortBondPrms) take the initial distance as "
                    f"rest length, so a pre-stretched or pre-compressed bond cannot be expressed "
                    f"({int(off.sum())} such bonds)"
                )
        if sc.law.break_compression != "none":
            warnings.append(
                f"law.break_compression = {sc.law.break_compression}: ESyS-Particle bonds never break in "
                "compression; compressed bonds keep pushing with the bond stiffness and hold in tension"
            )
        model = esys_model(sp, sc, job.options)
        approach = self.reapproach(job, model)
        if approach is not None and approach <= 0:
            warnings.append(
                f"some bonds overlap their spheres by more than ESyS's break distance (shortest re-approach "
                f"{approach:.3g} m): such a pair, once broken, repels only from ESyS's next neighbour rebuild"
            )
        errors = binning_errors(sp, sc, model)
        approx = {k: v for k, v in errors.items() if v > 1e-9}
        if approx:
            listed = ", ".join(f"{k} {100 * v:.3g}%" for k, v in approx.items())
            warnings.append(
                f"ESyS-Particle groups: {len(model.class_tag)} radius classes, {len(model.group_k)} bond groups "
                f"(engines.esys.bins = {job.options.bins}, break_bins = {job.options.break_bins}); largest "
                f"deviation from the paper's law: {listed}"
            )
        return warnings

    # ------------------------------------------------------------------ inputs
    @staticmethod
    def reapproach(job: Job, model: EsysModel) -> float | None:
        """Shortest relative approach a pair whose bond broke in tension needs to touch again, m."""
        sp = job.specimen
        if not len(sp.bonds):
            return None
        b, r = sp.bonds, sp.radii
        approach = model.bond_break_tension + model.initial_distance - r[b[:, 0]] - r[b[:, 1]]
        approach = approach[np.isfinite(approach)]
        return float(approach.min()) if len(approach) else None

    def neighbour_settings(self, job: Job, model: EsysModel | None) -> tuple[float, float, float]:
        """Verlet distance, grid spacing and how far the walls may move between forced rebuilds, m (model None:
        the parallel bond, whose driver rebuilds before every step: no cap from a broken pair's re-approach)."""
        sp, o = job.specimen, job.options
        r = sp.radii
        verlet = o.verlet_distance or 0.2 * float(r.min())
        approach = self.reapproach(job, model) if model is not None else None
        if approach is not None and approach > 0:
            cap = 0.45 * approach
            if o.verlet_distance is not None and o.verlet_distance > cap:
                raise InputError(
                    f"engines.esys.verlet_distance = {o.verlet_distance:g}: must stay below {cap:g} m (0.45 x "
                    "the shortest approach a broken bond's pair needs to touch again), else a broken pair "
                    "could touch before ESyS lists it for repulsion"
                )
            verlet = min(verlet, cap)
        rmax = float(r.max())
        grid = o.grid_spacing or max(2.5 * rmax, 2.0 * rmax + verlet)
        if grid < 2.0 * rmax + verlet:
            raise InputError(
                f"engines.esys.grid_spacing = {grid:g}: must be at least 2 x largest radius + Verlet distance "
                f"= {2 * rmax + verlet:g} m"
            )
        # a sphere not listed near a wall was at least `grid` from it and has moved less than verlet/2
        wall_travel = 0.9 * (grid - rmax - 0.5 * verlet)
        return verlet, grid, wall_travel

    def write_inputs(self, job: Job) -> None:
        sc, sp, o = job.scenario, job.specimen, job.options
        pb = sc.law.model == "parallel-bond"
        model = esys_pb.pb_model(sp, sc, o) if pb else esys_model(sp, sc, o)
        verlet, grid, wall_travel = self.neighbour_settings(job, None if pb else model)
        steps = sc.time.steps
        case = load_case_boundary(sc, sp)
        case.write(job.inputs)  # boundary.json (side walls; grips) and grips.csv, read by the driver
        tags = model.class_tag[model.particle_class].astype(np.int64)
        grips = None
        grip_travel = 0.0
        if case.grip is not None:
            tags = tags | np.where(case.grip == TOP_GRIP, TOP_GRIP_BIT, 0) | np.where(case.grip == BOTTOM_GRIP,
                                                                                       BOTTOM_GRIP_BIT, 0)
            grips = {"top_bit": TOP_GRIP_BIT, "bottom_bit": BOTTOM_GRIP_BIT,
                     "top_tags": sorted(int(t) for t in np.unique(tags[case.grip == TOP_GRIP])),
                     "bottom_tags": sorted(int(t) for t in np.unique(tags[case.grip == BOTTOM_GRIP]))}
            # the grips' faces at steps 0..steps+1, apart by the platens' travel law (call m: step m-1)
            ld = sc.loading
            travel = platen_travel(np.arange(steps + 2) * job.dt, ld.motion, ld.acceleration, ld.velocity)
            bottom0, top0 = case.grip_faces_z0
            pd.DataFrame({"step": np.arange(steps + 2), "bottom_z": bottom0 - travel, "top_z": top0 + travel}).to_csv(
                job.inputs / "grip_path.csv", index=False, float_format="%.17g")
            grip_travel = float(np.max(np.abs(travel)))

        particles = pd.DataFrame({
            "id": np.arange(sp.n), "x": sp.positions[:, 0], "y": sp.positions[:, 1], "z": sp.positions[:, 2],
            "r": sp.radii, "mass": sphere_mass(sp.radii, sc.law.density),
            "tag": tags,
        })
        if sp.velocities is not None:
            for k, axis in enumerate("xyz"):
                particles[f"v{axis}"] = sp.velocities[:, k]
        if sp.angular_velocities is not None:
            for k, axis in enumerate("xyz"):
                particles[f"w{axis}"] = sp.angular_velocities[:, k]
        if case.servo is not None:  # the servo's stiffness sums these (the emulation's wall_stiffness numbers)
            particles["wall_k"] = (model.sphere_data["wall_kn"].to_numpy(float) if pb
                                   else model.particle_wall_k(sp.radii))
            write_servo_path(job, steps + 2)
        particles.to_csv(job.inputs / "esys_particles.csv", index=False, float_format="%.17g")
        pd.DataFrame({"i": sp.bonds[:, 0], "j": sp.bonds[:, 1], "tag": model.bond_group}).to_csv(
            job.inputs / "esys_bonds.csv", index=False)

        # Calls run to steps+2 and call m places the walls at step m-1: heights for steps 0..steps+1.
        job.write_platen_path(job.inputs / "platen_path.csv", steps + 2)
        z0_bottom, z0_top = job.platen_z0

        lo = (sp.positions - sp.radii[:, None]).min(axis=0)
        hi = (sp.positions + sp.radii[:, None]).max(axis=0)
        # ESyS drops a sphere that leaves its domain: room for spheres squeezed out sideways (along z the
        # walls bound them); a wider domain only adds empty neighbour cells
        margin = 2.0 * float(np.max(hi - lo)) + 2.0 * grid
        dmin = [float(lo[0] - margin), float(lo[1] - margin),
                float(min(lo[2], z0_bottom) - 2.0 * grid - grip_travel - (margin if grips else 0.0))]
        dmax = [float(hi[0] + margin), float(hi[1] + margin),
                float(max(hi[2], z0_top) + 2.0 * grid + grip_travel + (margin if grips else 0.0))]

        common = {
            "workers": int(job.profile.ranks),
            "dt": float(job.dt),
            "steps": int(steps),
            "every": int(sc.output.every),
            "output_steps": [int(s) for s in sc.output_steps()],
            "snapshots": sorted({int(s) for s in sc.output.snapshots}),
            "grid_spacing": float(grid),
            "verlet_distance": float(verlet),
            "domain_min": dmin,
            "domain_max": dmax,
            "platens": bool(o.platens and case.platens),
            "grips": grips,
            "wall_travel_before_rebuild": float(wall_travel),
        }
        if pb:
            write_params(job.inputs, contracts.EsysParallelBondParams,
                         {**common, **esys_pb.params(job, model), "rebuild_every_step": True})
            copy_driver(job.inputs, "esys/parallel_bond.py", PB_SCRIPT, sc.law.model, beside=("esys/crush.py",))
            return
        # The binning rule's result as data (esys_model): one entry per radius class and per bond group.
        classes = [{"tag": int(model.class_tag[c]), "exact_mask": int(model.class_exact_mask[c]),
                    "at_least_mask": int(model.class_at_least_mask[c]),
                    "repulsion_k": float(model.class_repulsion_k[c]), "wall_k": float(model.class_wall_k[c])}
                   for c in range(len(model.class_tag))]
        bond_groups = [{"tag": g, "radius_class": int(model.group_class[g]), "normal_k": float(model.group_k[g]),
                        "break_ratio": finite_or_null(model.group_break_ratio[g])}
                       for g in range(len(model.group_k))]
        params = {
            **common,
            "rebuild_every_step": False,
            "sink_break_pairs": bool(o.break_fix),
            "break_steps_exact": o.break_steps == "exact",
            "classes": classes,
            "bond_groups": bond_groups,
        }
        write_params(job.inputs, contracts.EsysNowickiParams, params)
        copy_driver(job.inputs, "esys/crush.py", SCRIPT)

    def command(self, job: Job):
        profile = job.profile
        # 1 master + ranks workers; the idle master yields its core instead of spinning (mpirun's
        # environment): on a loaded 2-core machine this cut the wall time of paper-literal by a third
        # (docs/esys.md).
        script = PB_SCRIPT if job.scenario.law.model == "parallel-bond" else SCRIPT
        return profile.launch([profile.binary or "esysparticle", f"inputs/{script}"], processes=profile.ranks + 1)

    def filter_log(self, text: str) -> str:
        return "\n".join(line for line in text.splitlines() if not BANNER.match(line.strip()))

    # ------------------------------------------------------------------ outputs
    def read_outputs(self, job: Job) -> Results:
        sc, sp = job.scenario, job.specimen
        steps = sc.output_steps()
        info = _read_json(job.raw / "esys_info.json")
        timings = {k: v for k, v in info.items() if k.endswith("_s") and v is not None}
        if info.get("particles_at_end") != sp.n:
            raise EngineFailure(
                f"esys: {info.get('particles_at_end')} of {sp.n} particles left at the end (raw/esys_info.json): "
                "spheres flew out of ESyS's spatial domain (two specimen sizes around it), which drops them"
            )
        forces = _read_table(job.raw / "platen_forces.csv", ["step", "top_wall_fz", "bottom_wall_fz", "top_wall_z",
                                                             "bottom_wall_z"], steps)
        energy = _read_savers(job, "kinetic_energy", steps)
        pb = sc.law.model == "parallel-bond"
        model = esys_pb.pb_model(sp, sc, job.options) if pb else esys_model(sp, sc, job.options)
        groups = len(model.group_params) if pb else len(model.group_k)
        intact = np.zeros(len(steps), dtype=np.int64)
        for g in range(groups):
            intact += np.rint(_read_savers(job, f"bonds_intact_{g}", steps)).astype(np.int64)
        total = len(sp.bonds)
        time_s = np.asarray(steps, dtype=float) * job.dt
        gap = (forces["top_wall_z"] - forces["bottom_wall_z"]).to_numpy(float)
        top_force = -forces["top_wall_fz"].to_numpy(float)
        bottom_force = forces["bottom_wall_fz"].to_numpy(float)
        side_force = None
        boundary = load_case_boundary(sc, sp)
        if boundary.side_walls:
            side = _read_table(job.raw / "side_wall_forces.csv", ["step", "x_low", "x_high", "y_low", "y_high"], steps)
            side_force = side[["x_low", "x_high", "y_low", "y_high"]].to_numpy(float).mean(axis=1)
        servo = {}
        if boundary.servo is not None:  # the servo's wall columns of each output step (the driver's ServoWalls)
            columns = ["side_force_x_N", "side_force_y_N", "side_gap_x_m", "side_gap_y_m"]
            walls = _read_table(job.raw / "servo_walls.csv", ["step"] + columns, steps)
            servo = {c: walls[c].to_numpy(float) for c in columns}
        gauge = {}
        if boundary.gauge is not None:  # the driver's radial strain of the mid-height gauge
            gauge["radial_strain"] = _read_table(job.raw / "gauge.csv", ["step", "radial_strain"], steps)[
                "radial_strain"].to_numpy(float)
        if boundary.grip is not None:
            # the specimen's force on each grip's spheres, along z (compression positive: up on the top grip)
            top_force = _read_savers(job, "grip_force_top", steps, columns=3)[:, 2]
            bottom_force = -_read_savers(job, "grip_force_bottom", steps, columns=3)[:, 2]
        elif not job.options.platens:
            gap = job.platen_z0[1] - job.platen_z0[0] - 2.0 * platen_travel(
                time_s, sc.loading.motion, sc.loading.acceleration, sc.loading.velocity)
        table = dataset.table(
            self.name, step=steps, time_s=time_s,
            # getWallForce gives the force the wall applies to the spheres: up from the bottom wall
            top_force_N=top_force, bottom_force_N=bottom_force,
            **({} if side_force is None else {"side_force_N": side_force}),
            **servo,
            **gauge,
            platen_gap_m=gap, bonds_intact=intact,
            # bonds_broken_compression stays null: ESyS bonds cannot break in compression; under the parallel
            # bond ESyS removes a broken bond without saying which of its tests it failed: modes null
            **({} if pb else {"bonds_broken_tension": total - intact}),
            kinetic_energy_J=energy,
            **({"rotational_kinetic_energy_J": _read_savers(job, "rotational_kinetic_energy", steps)} if pb else {}),
            extra={"bottom_platen_z_m": forces["bottom_wall_z"].to_numpy(float),
                   "top_platen_z_m": forces["top_wall_z"].to_numpy(float)},
        )
        frames = tuple(self._snapshot(job, groups, n) for n in sc.output.snapshots)
        # the parallel-bond driver (templates/esys/parallel_bond.py) writes no break log yet
        ev = None if pb else events.read_break_logs(self.name, [job.raw / events.BREAK_LOG], sp.bonds, job.dt)
        return Results(table, frames, timings, events=ev)

    def events_fidelity(self, scenario: Scenario, options: EsysOptions | None = None) -> dict[str, dict]:
        if scenario.law.model == "parallel-bond":
            return super().events_fidelity(scenario, options)
        o = options or EsysOptions()
        why = ("ESyS 2.3.5 removes a broken bond silently and lists no bonds to Python, so the driver saves every "
               "bond group's list (RAW_WITH_ID strain savers) and finds the bonds missing from it")
        step = ({"level": "exact", "how": f"{why} after every step: a bond is missing after call n+2 when step n's "
                 "positions broke it"} if o.break_steps == "exact" else
                {"level": "approximated", "how": f"{why} at the output steps only (break_steps = \"output\"): a "
                 f"break carries the first output step that lacks it, up to output.every - 1 = "
                 f"{scenario.output.every - 1} steps late"})
        return {"step": step,
                "bond": {"level": "exact", "how": "the pair's particle ids (id = sphere row)"},
                "position": {"level": "approximated", "how": "midpoint of the positions (getParticlePosn) after "
                             "the call that removed the bond: two steps after the break's positions, off by the "
                             "pair's mean displacement over those steps"},
                "mode": {"level": "exact", "how": "ESyS bonds break in tension only"},
                "at_break": {"level": "approximated", "how": "extension -strain x l0 from the list saved one step "
                             "earlier (the strain ESyS's test saw, 6 significant digits as ESyS writes savers); "
                             "null with break_steps = \"output\"; no forces"}}

    def _snapshot(self, job: Job, groups: int, n: int) -> SnapshotFrame:
        sp = job.specimen
        path = job.raw / f"snapshot_{n:06d}.csv"
        if not path.is_file():
            raise EngineFailure(f"esys wrote no snapshot for step {n} (raw/{path.name})")
        snap = pd.read_csv(path)
        if len(snap) != sp.n or snap["id"].tolist() != list(range(sp.n)):
            raise EngineFailure(f"esys: raw/{path.name} has {len(snap)} rows for {sp.n} spheres")
        intact_pairs = []
        for g in range(groups):
            raw = _saver_file(job, f"bonds_intact_snapshot_{n:06d}_{g}")
            intact_pairs.append(_read_id_pairs(raw))
        intact = np.concatenate(intact_pairs) if intact_pairs else np.zeros((0, 2), dtype=np.int64)
        key = sp.bonds[:, 0] * sp.n + sp.bonds[:, 1]
        intact_key = np.sort(intact, axis=1) @ np.array([sp.n, 1]) if len(intact) else np.zeros(0, dtype=np.int64)
        broken = ~np.isin(key, intact_key)
        per_particle = np.bincount(sp.bonds[broken].ravel(), minlength=sp.n) if len(sp.bonds) else np.zeros(sp.n)
        fields = {"velocity": snap[["vx", "vy", "vz"]].to_numpy(float)}
        if "wx" in snap:
            fields["angular_velocity"] = snap[["wx", "wy", "wz"]].to_numpy(float)
        return SnapshotFrame(n, snap[["x", "y", "z"]].to_numpy(float), per_particle, fields)


# ----------------------------------------------------------------------------- raw-file readers


def _read_json(path) -> dict:
    if not path.is_file():
        raise EngineFailure(f"esys wrote no raw/{path.name}: the script did not finish")
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise EngineFailure(f"esys: raw/{path.name} is malformed: {exc}") from None


def _read_table(path, columns: list[str], steps: list[int]) -> pd.DataFrame:
    return read_raw_table("esys", path, columns, steps)


def _read_column(path, columns: int = 1) -> np.ndarray:
    if not path.is_file():
        raise EngineFailure(f"esys wrote no raw/{path.name}")
    try:
        values = np.loadtxt(path, dtype=float, ndmin=2 if columns > 1 else 1)
        if columns > 1 and values.shape[1] != columns:
            raise ValueError(f"{values.shape[1]} columns, expected {columns}")
        return values
    except ValueError as exc:
        raise EngineFailure(f"esys: raw/{path.name} is malformed: {exc}") from None


def _read_savers(job: Job, stem: str, steps: list[int], columns: int = 1) -> np.ndarray:
    """One value (or vector) per output step from a SUM saver (every `every` steps) and its companion for
    the last step."""
    path = job.raw / f"{stem}.dat"
    values = list(_read_column(path, columns))
    if steps[-1] % job.scenario.output.every:
        values += list(_read_column(job.raw / f"{stem}_last.dat", columns))
    if len(values) != len(steps):
        raise EngineFailure(f"esys: raw/{path.name} (and its _last file) has {len(values)} rows, expected {len(steps)}")
    return np.asarray(values, dtype=float)


def _saver_file(job: Job, stem: str):
    """ESyS names RAW_WITH_ID saver files itself, from the given name and the time step."""
    found = sorted(job.raw.glob(f"{stem}*"))
    if not found:
        raise EngineFailure(f"esys wrote no raw/{stem}*.dat (bond list for a snapshot)")
    return found[0]


def _read_id_pairs(path) -> np.ndarray:
    rows = []
    for line in path.read_text().splitlines():
        words = line.split()
        if not words:
            continue
        try:
            rows.append((int(words[0]), int(words[1])))
        except (ValueError, IndexError):
            raise EngineFailure(f"esys: raw/{path.name} line {line!r} is not 'id1 id2 ...'") from None
    return np.array(rows, dtype=np.int64).reshape(-1, 2)
