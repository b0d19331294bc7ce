"""`demcross calibrate CALIBRATION.toml --out DIR`: micro-parameters from macro targets (issue 15).

    [[experiment]]                       # one or more lab tests matched at once
    scenario = "ucs-smoke"               # a preset or a scenario TOML
    targets = { youngs_modulus_Pa = 2.4, peak_stress_Pa = 0.095 }
    [parameters]                         # dotted scenario fields, [lo, hi]; one value for every experiment
    "law.bond_stiffness" = [3e3, 3e4]
    "law.break_tension" = [1e-4, 1e-3]
    [method]
    name = "scaling"                     # or "grid", or "grainlearning" (demcross/calibrate_bayes.py)
    realisations = 1                     # runs per candidate and experiment; targets are met in the mean
    budget = 12                          # engine runs at most
    tolerance = 0.02                     # relative, on every target
    [strength_ratio]                     # optional: UCS / T of each candidate, from two of its experiments
    compressive = "ucs-smoke"            # named by their scenario
    tensile = "tension-smoke"
    target = 3.0
    [[envelope]]                         # optional: one triaxial run per confinement in each candidate's batch,
    scenario = "pbm-envelope-smoke"      # their Mohr-Coulomb fit's cohesion_Pa, friction_angle_deg as targets
    confining_stress_Pa = [5e6, 2e7]
    targets = { cohesion_Pa = 4e7, friction_angle_deg = 20.0 }

A target must be a property the experiment's load case and shape produce (demcross.response.
produced_properties) or a run property (RUN_PROPERTIES: a milestone's step, `milestone_<name>_step`, met
within its own window from validation/milestones.py; the deepest platen penetration over the radius;
dt / stability limit). An experiment's optional `limits = { property = most }` are constraints: a
candidate beyond one ranks after every candidate within them and does not meet the calibration.
The ratio and the envelope's targets are DerivedTargets: evaluated per realisation from the runs of the
experiments they read (an envelope is one experiment per confinement), met in the mean.
Candidates run as Snakemake batches (workflows/calibrate_candidates.smk): one `demcross run` per candidate
x experiment x realisation, under DIR/runs, reused when the same command runs again.

The law's scaling (the relation the scaling method stands on, and the convention both methods keep).
Every force of the law is linear in a stiffness: bonds k, repulsion k_r, walls k_w (demcross/laws/nowicki.py), and
there is no damping or gravity. Scale all three by c and write tau = t sqrt(c): m x'' = c F(x) becomes
m d^2x/dtau^2 = F(x), the unscaled equation, provided the platens follow the same path in tau, i.e.
velocity x sqrt(c) (acceleration x c), and the integrator takes the same steps in tau, dt / sqrt(c). Velocity
Verlet keeps this exactly: v dt, a dt^2 and the break tests on lengths are unchanged, so every position
at every step is the same, every force is c times the original, and the stress-strain curve is the
original's stress x c at the same strains (tests/test_calibrate.py: bit-identical for c = 4). So E, the
peak stress, the tensile strength are proportional to k and the strains do not depend on k. A candidate's
k therefore always comes with k_r, k_w, the platen rate and dt scaled from the scenario as written
(`stiffness_overrides`): the scenario's loading is kept the same in dimensionless time. The parallel bond
scales the same way with its strengths (it breaks on stresses): each law module names the fields its scaling
multiplies (SCALED_FIELDS) and the stiffness that sets c (SCALING_STIFFNESS); tests/test_parallel_bond_scaling.py.

method = "scaling": k from one run, strength from a 1-D iteration on the break distances.
  - A run at (k_i, s_i) gives E_i; k_{i+1} = k_i E_target / E_i makes E exact (no run needed: the
    rescaled candidate's curve is the run's curve times k_{i+1}/k_i).
  - The break distances are the starting ones times one factor s. The ratio of each other target to E
    (peak stress / E: a strain) does not depend on k and grows with s; a secant (regula falsi, safeguarded
    by bisection, once bracketed) on log(ratio / ratio_target) against log s finds the s, one run per step.
  Without a modulus target k is rescaled on the stress targets instead, and s is not searched.
method = "grid": geometric points on every parameter's [lo, hi], as many per axis as the budget allows.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Literal, get_args

from pydantic import BaseModel, ConfigDict, Field, Strict, ValidationError, field_validator

from . import atomic
from .errors import EngineFailure, InputError
from .outdir import OutputFolder
from .response import PROPERTIES, produced_properties
from .runs import read_run_meta
from .validation.milestones import MILESTONE_TARGETS, milestone_properties
from .inputfile import MAX_TOML_BYTES, describe_path, read_text_file
from .scenario import (Scenario, _read_toml, apply_overrides, format_validation_error, load_scenario, parse_toml,
                       preset_names, resolve_paths, toml_text)  # noqa: F401 (toml_text: calibrate's name for it too)

EXIT_NOT_MET = 4  # the search ended (budget spent, or no better point) without meeting the tolerance
STIFFNESS = "law.bond_stiffness"  # the paper law's (nowicki) k; a plan's own is Plan.stiffness
BREAKS = ("law.break_tension", "law.break_compression")
# Targets of several runs of one candidate (a DerivedTarget): the Mohr-Coulomb envelope of an [[envelope]]
# (one run per confinement, demcross/envelope.py's fit) and the compressive-to-tensile strength ratio of
# [strength_ratio] (UCS / T from two experiments). Each maps to how it scales with the stiffness factor c.
ENVELOPE_TARGETS = {"cohesion_Pa": 1, "friction_angle_deg": 0}
RATIO_TARGET = "compressive_to_tensile_ratio"
DERIVED_TARGETS = {**ENVELOPE_TARGETS, RATIO_TARGET: 0}
# Targets a common factor on the strengths (the scaling method's s) does not move, to first order: ratios of
# two stiffnesses' effects or of two strengths. The strength search leaves them out of its average (they
# would only shift its root); their misfit stays in the ranking.
SCALE_FREE = ("poissons_ratio", "lateral_stress_ratio", RATIO_TARGET, "friction_angle_deg")
# the elastic moduli among the macro properties (demcross.response.Response): the scaling method's k target
MODULUS_TARGETS = tuple(name for name, info in PROPERTIES.items() if info.modulus)
# Properties of a run besides its response (run.json["response"]): every milestone's step
# (validation/milestones.py's MILESTONE_TARGETS), the deepest platen penetration over the sphere's radius
# (where the engine reports it) and dt over the stability limit (run.json["stability"]).
RUN_PROPERTIES = (*MILESTONE_TARGETS, "max_platen_penetration_ratio", "dt_over_limit")
# How each property scales with the stiffness factor c (law's scaling above): Pa quantities x c, strains and
# other ratios x 1 (each macro property's unit, demcross.response.PROPERTIES); steps, length ratios and
# dt / limit x 1 (the scaled run takes the same positions at every step).
STIFFNESS_POWER = {**{name: 1 if info.unit == "Pa" else 0 for name, info in PROPERTIES.items()},
                   **{p: 0 for p in RUN_PROPERTIES}, **DERIVED_TARGETS}

Float = Annotated[float, Strict()]
Int = Annotated[int, Strict()]
Str = Annotated[str, Strict()]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class ExperimentSpec(_Strict):
    scenario: Str = Field(..., min_length=1, description="a preset name or a scenario TOML file")
    targets: dict[str, Float] = Field({}, description="macro property -> measured value (none: an experiment "
                                                      "only [strength_ratio] reads)")
    limits: dict[str, Float] = Field({}, description="property -> the most a candidate may show (a constraint, "
                                                     "e.g. max_platen_penetration_ratio = 0.8)")


class MethodSpec(_Strict):
    name: Literal["scaling", "grid", "grainlearning"]  # grainlearning: demcross/calibrate_bayes.py
    realisations: Int = Field(1, ge=1, le=100)
    budget: Int = Field(..., ge=1, le=100000, description="engine runs at most")
    tolerance: Float = Field(0.02, gt=0, lt=1, description="relative, on every target")


class EnvelopeSpec(_Strict):
    """An [[envelope]]: one triaxial run per confinement for every candidate, in the candidate's batch, and
    the Mohr-Coulomb fit of their peaks (demcross.envelope.mohr_coulomb) as targets."""

    scenario: Str = Field(..., min_length=1, description="a preset or a scenario TOML, loading.case = 'triaxial'")
    confining_stress_Pa: list[Float] = Field(..., min_length=2, max_length=20,
                                             description="Pa, at least 2, each > 0, all different")
    targets: dict[str, Float] = Field(..., min_length=1, description=f"{' and/or '.join(ENVELOPE_TARGETS)}")

    @field_validator("confining_stress_Pa")
    @classmethod
    def _confinements(cls, values):
        from .envelope import checked_confinements

        return checked_confinements(values)


class StrengthRatioSpec(_Strict):
    """[strength_ratio]: UCS / T of one candidate, from two of its experiments, named by their scenario."""

    compressive: Str = Field(..., min_length=1, description="the experiment (its `scenario`, as written) whose "
                                                            "compressive strength is the UCS")
    tensile: Str = Field(..., min_length=1, description="the experiment whose tensile strength is T (direct "
                                                        "tension or Brazilian)")
    target: Float = Field(..., description="UCS / T")


class CalibrationSpec(_Strict):
    experiment: list[ExperimentSpec] = Field([], max_length=50)
    envelope: list[EnvelopeSpec] = Field([], max_length=5)
    strength_ratio: StrengthRatioSpec | None = None
    parameters: dict[str, tuple[Float, Float]] = Field(..., min_length=1)
    method: MethodSpec


@dataclass
class Experiment:
    name: str  # the folder under DIR/runs
    source: str  # what `demcross run` is given: the preset name or the absolute path of the TOML
    raw: dict  # the scenario's TOML as read, its specimen paths made absolute
    scenario: Scenario
    targets: dict[str, float]
    limits: dict[str, float] = field(default_factory=dict)
    reads: tuple[str, ...] = ()  # properties a DerivedTarget takes from its runs
    sets: tuple[str, ...] = ()  # overrides of every candidate's runs (an envelope's confinement)

    def properties(self) -> list[str]:
        return list(dict.fromkeys([*self.targets, *self.limits, *self.reads]))


@dataclass
class DerivedTarget:
    """Targets of several experiments' runs of one candidate, evaluated per realisation (realisation r of
    each experiment together) and met in the mean over realisations, as an experiment's targets are.

    kind "envelope": the Mohr-Coulomb fit (demcross.envelope.mohr_coulomb, sigma_1 = sigma_c + q sigma_3)
    of the points (confining_stress_held_Pa, peak_stress_Pa) of its experiments, one per confinement;
    kind "strength_ratio": peak of the compressive experiment over the tensile experiment's strength."""

    name: str  # its key in calibration.json's targets, beside the experiments'
    kind: str
    targets: dict[str, float]
    inputs: list[tuple[str, str]]  # (experiment name, the property read from each of its runs)
    limits: dict[str, float] = field(default_factory=dict)

    def properties(self) -> list[str]:
        return list(self.targets)

    def values(self, runs: dict[str, dict]) -> dict[str, float | None]:
        """Its properties from one realisation's run of each input experiment ({name: run}); None where a
        run failed or lacks what it needs, or the fit has no angle."""
        got = [runs[e]["response"].get(p) if runs[e]["status"] == "ok" else None for e, p in self.inputs]
        if any(v is None for v in got):
            return {p: None for p in self.targets}
        if self.kind == "strength_ratio":
            compressive, tensile = got
            return {RATIO_TARGET: compressive / tensile if tensile > 0 else None}
        from .envelope import mohr_coulomb

        sigma3 = [float(v) for v in got[0::2]]
        sigma1 = [float(v) for v in got[1::2]]
        try:
            fit = mohr_coulomb(sigma3, sigma1)
        except ValueError:  # the servo held the same stress at every confinement
            return {p: None for p in self.targets}
        return {p: fit[p] for p in self.targets}

    def evaluate(self, results: dict[str, dict], realisations: int) -> dict:
        """Its entry of Candidate.results: the runs it read, the mean and spread over realisations."""
        names = list(dict.fromkeys(e for e, _ in self.inputs))
        per_real = [self.values({e: results[e]["runs"][r] for e in names}) for r in range(realisations)]
        mean, spread = {}, {}
        for p in self.targets:
            values = [v[p] for v in per_real]
            if any(v is None for v in values):
                mean[p] = spread[p] = None
                continue
            mean[p] = sum(values) / len(values)
            spread[p] = (math.sqrt(sum((v - mean[p]) ** 2 for v in values) / (len(values) - 1))
                         if len(values) > 1 else None)
        return {"runs": [run for e in names for run in results[e]["runs"]], "mean": mean, "spread": spread}


def law_scaling(model: str) -> tuple[str, tuple[str, ...], tuple[str, ...]]:
    """A law's scaling, as dotted scenario fields: the stiffness whose ratio to the scenario's is c, the
    fields x c, and the scaling method's strength parameters (the law module's SCALING_STIFFNESS,
    SCALED_FIELDS, STRENGTH_FIELDS)."""
    from .laws import law_module

    law = law_module(model)
    return (f"law.{law.SCALING_STIFFNESS}", tuple(f"law.{f}" for f in law.SCALED_FIELDS),
            tuple(f"law.{f}" for f in law.STRENGTH_FIELDS))


@dataclass
class Plan:
    experiments: list[Experiment]
    parameters: dict[str, tuple[float, float]]
    method: MethodSpec
    engine: str
    derived: list[DerivedTarget] = field(default_factory=list)
    law: str = "nowicki"  # every experiment's law.model

    @property
    def groups(self) -> list:
        """Everything with targets: the experiments, then the derived targets."""
        return [*self.experiments, *self.derived]

    @property
    def stiffness(self) -> str:
        """The parameter whose ratio to the scenario's is the law's stiffness factor c."""
        return law_scaling(self.law)[0]

    @property
    def strengths(self) -> tuple[str, ...]:
        """The scaling method's strength parameters."""
        return law_scaling(self.law)[2]

    @property
    def strengths_scale(self) -> bool:
        """Whether the strengths are x c under the law's scaling (stresses: the parallel bond) or stay
        (lengths: the paper's break distances)."""
        return all(n in law_scaling(self.law)[1] for n in self.strengths)


# ----------------------------------------------------------------------------- input


def _section_models(annotation) -> list[type[BaseModel]]:
    """The pydantic models a field's annotation can hold: itself, or each member of a tagged union (the
    law: NowickiLaw | ParallelBondLaw)."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    return [model for arg in get_args(annotation) for model in _section_models(arg)]


def scenario_field(dotted: str):
    """The pydantic field a dotted name points at, or None: a numeric leaf of Scenario. A section that is a
    union (the law) offers the fields of every member; a field of a law the scenario does not use is then
    refused when the scenario is validated."""
    models, info = [Scenario], None
    for part in dotted.split("."):
        owners = [model for model in models if part in model.model_fields]
        if not owners:
            return None
        info = owners[0].model_fields[part]
        models = _section_models(info.annotation)
    if models:
        return None
    return info if "float" in repr(info.annotation) else None


def samples_floor(n_parameters: int) -> int:
    """The fewest samples of one GrainLearning iteration (calibrate_bayes): one more than the parameters, 3 at
    least (a Gaussian mixture needs a few distinct weighted points to propose from)."""
    return max(3, n_parameters + 1)


def minimum_budget(method: str, n_parameters: int, runs_per_candidate: int) -> int:
    """Scaling: the starting run and one corrected run; grid: two points on every axis; grainlearning: the
    scaling stage's candidate and two iterations of the fewest samples (one to weigh, one drawn from the
    trained proposal: less is not iterative)."""
    if method == "grainlearning":
        return runs_per_candidate * (1 + 2 * samples_floor(n_parameters))
    return runs_per_candidate * (2 if method == "scaling" else 2 ** n_parameters)


def minimum_reason(method: str, n_parameters: int) -> str:
    """Why minimum_budget is what it is, for the methods whose floor needs saying ("" for the others)."""
    if method != "grainlearning":
        return ""
    return (f": the scaling stage's candidate and two GrainLearning iterations of {samples_floor(n_parameters)} "
            f"samples for {n_parameters} parameter(s)")


def experiment_name(index: int, source: str) -> str:
    stem = Path(source).stem if source.endswith(".toml") else source
    return f"e{index}-" + re.sub(r"[^A-Za-z0-9_.-]", "_", stem)[:40]


def _scenario_source(path: Path, scenario: str) -> str:
    """A file relative to the calibration's folder, else a preset."""
    as_file = Path(path).resolve().parent / scenario
    return str(as_file) if as_file.is_file() or scenario not in preset_names() else scenario


def _read_experiment(path: Path, where: str, scenario: str, sets: list[str]):
    """(source, raw data with absolute paths, validated Scenario) of one experiment's scenario, with `sets`."""
    source = _scenario_source(path, scenario)
    try:
        data, base, _ = _read_toml(source)
        sc = load_scenario(source, sets)
    except InputError as exc:
        raise InputError(f"{where}.scenario = {scenario!r}: {exc}") from None
    return source, resolve_paths(data, base), sc


def _check_values(where: str, part: str, values: dict[str, float], produced, about: str) -> None:
    for target, value in values.items():
        if target not in produced:
            raise InputError(f"{where}.{part}.{target} = {value!r}: {about} does not produce it; it gives "
                             f"{', '.join(produced)}")
        if not value > 0:
            raise InputError(f"{where}.{part}.{target} = {value!r}: a {part[:-1]} must be > 0")


def load_plan(path: Path, engine: str = "reference") -> Plan:
    """Read and check a calibration file: every field, every scenario at every bound (exit 2 before any run)."""
    label = str(path)
    if describe_path(Path(path)) == "does not exist":
        raise InputError(f"{label}: no such file")
    raw = parse_toml(read_text_file(Path(path), "calibration file", MAX_TOML_BYTES), label)
    try:
        spec = CalibrationSpec.model_validate(raw)
    except ValidationError as exc:
        raise InputError(format_validation_error(label, exc)) from None
    from .registry import engine_names

    if engine not in engine_names():
        raise InputError(f"--engine {engine!r}: unknown engine; known: {', '.join(engine_names())}")
    if not spec.experiment and not spec.envelope:
        raise InputError(f"{label}: no [[experiment]] and no [[envelope]]: nothing to calibrate against")
    for name, (lo, hi) in spec.parameters.items():
        where = f"{label}: parameters.{name}"
        if scenario_field(name) is None:
            raise InputError(f"{where}: not a numeric scenario field (e.g. law.bond_stiffness, law.break_tension)")
        if not (lo > 0 and hi > 0):
            raise InputError(f"{where} = [{lo!r}, {hi!r}]: bounds must be > 0")
        if lo > hi:
            raise InputError(f"{where} = [{lo!r}, {hi!r}]: bounds are inverted (lo > hi)")
    method = spec.method
    experiments: list[Experiment] = []
    derived: list[DerivedTarget] = []
    laws: list[tuple[str, str]] = []  # (where, law.model) of every experiment
    for i, exp in enumerate(spec.experiment):
        where = f"{label}: experiment[{i}]"
        source, data, sc = _read_experiment(path, where, exp.scenario, [])
        produced = (*produced_properties(sc.loading.case, sc.specimen.shape), *RUN_PROPERTIES)
        about = f"the scenario {exp.scenario!r} (loading.case = {sc.loading.case!r} on a {sc.specimen.shape})"
        _check_values(where, "targets", exp.targets, produced, about)
        _check_values(where, "limits", exp.limits, produced, about)
        experiments.append(Experiment(experiment_name(i, exp.scenario), source, data, sc, dict(exp.targets),
                                      dict(exp.limits)))
        laws.append((where, sc.law.model))
    for j, env in enumerate(spec.envelope):
        where = f"{label}: envelope[{j}]"
        for target, value in env.targets.items():
            if target not in ENVELOPE_TARGETS:
                raise InputError(f"{where}.targets.{target} = {value!r}: an envelope gives "
                                 f"{', '.join(ENVELOPE_TARGETS)} (its Mohr-Coulomb fit)")
            if not value > 0 or (target == "friction_angle_deg" and not value < 90):
                raise InputError(f"{where}.targets.{target} = {value!r}: must be > 0" +
                                 (" and < 90 degrees" if target == "friction_angle_deg" else ""))
        inputs = []
        for s in env.confining_stress_Pa:
            sets = (f"loading.confining_stress={float(s)!r}",)
            source, data, sc = _read_experiment(path, where, env.scenario, list(sets))
            lacking = [p for p in ("peak_stress_Pa", "deviatoric_peak_Pa")
                       if p not in produced_properties(sc.loading.case, sc.specimen.shape)]
            if lacking:
                raise InputError(f"{where}.scenario = {env.scenario!r}: loading.case = {sc.loading.case!r} on a "
                                 f"{sc.specimen.shape} does not give {', '.join(lacking)}: an envelope is made of "
                                 "runs at a held confining stress (loading.case = 'triaxial')")
            stem = experiment_name(j, env.scenario).replace("e", "v", 1)
            exp = Experiment(f"{stem}-sigma3-{float(s)!r}Pa", source, data, sc, {},
                             reads=("confining_stress_held_Pa", "peak_stress_Pa"), sets=sets)
            experiments.append(exp)
            inputs += [(exp.name, "confining_stress_held_Pa"), (exp.name, "peak_stress_Pa")]
        laws.append((where, sc.law.model))
        derived.append(DerivedTarget(f"envelope{j}", "envelope", dict(env.targets), inputs))
    if spec.strength_ratio is not None:
        ratio, where = spec.strength_ratio, f"{label}: strength_ratio"
        if not ratio.target > 0:
            raise InputError(f"{where}.target = {ratio.target!r}: UCS / T must be > 0")
        inputs = []
        for role in ("compressive", "tensile"):
            named = getattr(ratio, role)
            found = [(i, e) for i, e in enumerate(spec.experiment) if e.scenario == named]
            if len(found) != 1:
                raise InputError(f"{where}.{role} = {named!r}: " + (
                    "no [[experiment]] has this scenario; they are " +
                    ", ".join(repr(e.scenario) for e in spec.experiment) if not found else
                    f"{len(found)} experiments have this scenario: which one is ambiguous"))
            exp = experiments[found[0][0]]
            case = exp.scenario.loading.case
            from .loadcases import case_module

            measures = getattr(case_module(case), "strength", None)
            kind, prop = measures(exp.scenario.specimen.shape) if measures else (None, None)
            if kind != role:
                raise InputError(f"{where}.{role} = {named!r}: loading.case = {case!r} on a "
                                 f"{exp.scenario.specimen.shape} measures " +
                                 (f"a {kind} strength" if kind else "no uniaxial strength") +
                                 f", not a {role} one (compressive: platens on a box or cylinder; tensile: "
                                 "tension, or platens on a disc)")
            experiments[found[0][0]] = exp = Experiment(exp.name, exp.source, exp.raw, exp.scenario, exp.targets,
                                                        exp.limits, reads=(*exp.reads, prop), sets=exp.sets)
            inputs.append((exp.name, prop))
        if inputs[0][0] == inputs[1][0]:
            raise InputError(f"{where}: compressive and tensile name the same experiment")
        derived.append(DerivedTarget("strength_ratio", "strength_ratio", {RATIO_TARGET: ratio.target}, inputs))
    idle = [i for i, e in enumerate(spec.experiment) if not experiments[i].targets and not experiments[i].reads]
    if idle:
        raise InputError(f"{label}: experiment[{idle[0]}].targets: none, and no [strength_ratio] reads it: "
                         "the experiment would run for nothing")
    models = {m for _, m in laws}
    if len(models) > 1:
        where, model = next((w, m) for w, m in laws if m != laws[0][1])
        raise InputError(f"{where}: law.model = {model!r}, where {laws[0][0].split(': ', 1)[1]}'s is "
                         f"{laws[0][1]!r}: one calibration fits one law's parameters")
    law = laws[0][1]
    stiffness, scaled, strengths = law_scaling(law)
    plan = Plan(experiments, {k: (float(lo), float(hi)) for k, (lo, hi) in spec.parameters.items()}, method,
                engine, derived, law)
    if method.name == "scaling":
        other = [n for n in spec.parameters if n != stiffness and n not in strengths]
        if other:
            raise InputError(f"{label}: parameters.{other[0]}: the scaling method varies only {stiffness} and "
                             f"{', '.join(strengths)} (law.model = {law!r}); use method.name = 'grid' for other "
                             "fields")
        if stiffness not in spec.parameters:
            raise InputError(f"{label}: parameters: the scaling method needs {stiffness} (law.model = {law!r}: "
                             "its E is one run and a rescale of the stiffnesses)")
    for e in experiments:
        for name, bounds in spec.parameters.items():
            for value in bounds:  # the scenario's own checks on each bound (with its scaled companions)
                try:
                    load_scenario(e.source, [*stiffness_overrides(e.scenario, {name: value}), *e.sets])
                except InputError as exc:
                    raise InputError(f"{label}: parameters.{name} = {list(bounds)}: the bound {value!r} is refused "
                                     f"by {e.name}'s scenario: {exc}") from None
        if method.name == "scaling":
            if not rescales_exactly(e.scenario):
                raise InputError(f"{label}: {e.name}: loading.case = {e.scenario.loading.case!r} holds "
                                 f"loading.confining_stress = {e.scenario.loading.confining_stress!r} Pa, a stress "
                                 "the law's scaling does not multiply: the scaling method's rescaled runs would not "
                                 "be exact; use method.name = 'grid' or 'grainlearning'")
            if e.scenario.time.dt == "auto":
                raise InputError(f"{label}: {e.name}: scenario {e.source!r} has time.dt = 'auto': the scaling "
                                 "method needs a numeric dt (it scales it by sqrt(k0/k), which keeps the run the "
                                 "same in dimensionless time)")
    if method.name == "scaling" and not any(STIFFNESS_POWER[p] == 1 for g in plan.groups for p in g.targets):
        raise InputError(f"{label}: the scaling method needs a stiffness-like target (a modulus or a stress: "
                         f"{', '.join(p for p, n in STIFFNESS_POWER.items() if n == 1)}) to set k; "
                         "use method.name = 'grid'")
    runs_per_candidate = len(experiments) * method.realisations
    least = minimum_budget(method.name, len(spec.parameters), runs_per_candidate)
    if method.budget < least:
        raise InputError(f"{label}: method.budget = {method.budget}: below the {method.name} method's minimum of "
                         f"{least} runs here ({runs_per_candidate} per candidate: {len(experiments)} run(s) "
                         f"x {method.realisations} realisation(s))" + minimum_reason(method.name, len(spec.parameters)))
    return plan


def rescales_exactly(sc: Scenario) -> bool:
    """Whether a run of this scenario at another stiffness factor is the exact image the law's scaling
    gives: not under a held confining stress (data in Pa the scaling leaves as written)."""
    return getattr(sc.loading, "confining_stress", None) is None


# ----------------------------------------------------------------------------- candidates


def stiffness_overrides(sc: Scenario, values: dict[str, float]) -> list[str]:
    """The --set overrides of a candidate on one scenario. The law's stiffness (law_scaling: k of the paper's
    law, the bond's normal stiffness of the parallel bond) comes with the law's scaling (module docstring):
    c = k / k0, and every other field the law scales (its SCALED_FIELDS: the other stiffnesses; the parallel
    bond's strengths too) times c unless the candidate gives it itself, the platen velocity times sqrt(c)
    (acceleration times c) and dt over sqrt(c), from the scenario as written. What the candidate does not
    vary thus keeps its ratio to the stiffness (a break distance, a strength over a stiffness)."""
    stiffness, scaled, _ = law_scaling(sc.law.model)
    sets = {name: value for name, value in values.items()}
    if stiffness in values:
        c = values[stiffness] / getattr(sc.law, stiffness.split(".", 1)[1])
        for name in scaled:
            written = getattr(sc.law, name.split(".", 1)[1])
            if name != stiffness and name not in values and isinstance(written, (int, float)):  # not None, "none"
                sets[name] = written * c
        if sc.loading.motion == "velocity":
            sets["loading.velocity"] = sc.loading.velocity * math.sqrt(c)
        else:
            sets["loading.acceleration"] = sc.loading.acceleration * c
        if sc.time.dt != "auto":
            sets["time.dt"] = float(sc.time.dt) / math.sqrt(c)
    return [f"{k}={float(v)!r}" for k, v in sets.items()]


@dataclass
class Candidate:
    values: dict[str, float]  # the varied parameters
    tag: str = ""
    stage: str = ""
    scaled_from: str | None = None  # a rescaled candidate: the tag of the run it is the image of
    factor: float = 1.0  # its stiffness factor k / k(run)
    results: dict[str, dict] = field(default_factory=dict)  # experiment -> {"runs": [...], "mean": {...}}

    def overrides(self, exp: Experiment) -> list[str]:
        return [*stiffness_overrides(exp.scenario, self.values), *exp.sets]


def candidate_tag(values: dict[str, float], plan: Plan) -> str:
    key = json.dumps({"engine": plan.engine, "values": values,
                      "sets": {e.name: [*stiffness_overrides(e.scenario, values), *e.sets]
                               for e in plan.experiments}},
                     sort_keys=True)
    return "c" + hashlib.sha256(key.encode()).hexdigest()[:12]


class Runner:
    """Runs batches of candidates as Snakemake workflows and reads their results back."""

    def __init__(self, plan: Plan, layout, cores: int, profile: str | None, slurm=None):
        """layout: the calibration's pipeline folder (demcross.pipeline.PipelineDir), locked by the caller."""
        self.plan, self.layout, self.cores, self.profile, self.slurm = plan, layout, cores, profile, slurm
        self.out = layout.path
        self.known: dict[str, Candidate] = {}
        self.runs_used = 0

    def runs_per_candidate(self) -> int:
        return len(self.plan.experiments) * self.plan.method.realisations

    def run(self, batch: list[Candidate]) -> list[Candidate]:
        from .reproduce import run_workflow

        for c in batch:
            c.tag = candidate_tag(c.values, self.plan)
        fresh = [c for c in batch if c.tag not in self.known]
        for c in fresh:
            self.known[c.tag] = c
        if fresh:
            config = {
                "experiments": {e.name: e.source for e in self.plan.experiments},
                "candidates": {t: {e.name: c.overrides(e) for e in self.plan.experiments}
                               for t, c in self.known.items() if c.scaled_from is None},
                "runs": {t: {"engine": self.plan.engine, "emulates": None, "overrides": {}}
                         for t, c in self.known.items() if c.scaled_from is None},
                "presets": [e.name for e in self.plan.experiments],
                "realisations": self.plan.method.realisations,
            }
            try:
                run_workflow("calibrate_candidates.smk", self.layout, config, cores=self.cores, profile=self.profile,
                             slurm=self.slurm)
            except EngineFailure as exc:  # lost jobs have stand-ins by now: they are failed candidates
                # (an interruption is not caught: Ctrl-C ends the calibration, exit 130, the runs kept)
                print(f"demcross: {exc}", file=sys.stderr)
            self.runs_used += len(fresh) * self.runs_per_candidate()
            for c in fresh:
                self.read(c)
        return [self.known[c.tag] for c in batch]

    def read(self, c: Candidate) -> None:
        for e in self.plan.experiments:
            runs = []
            for real in range(self.plan.method.realisations):
                run = self.layout.run(e.name, c.tag, real)
                try:
                    meta = read_run_meta(run.path)
                except InputError:  # no run.json (the run was never published) or one it cannot read
                    meta = {"status": "missing"}
                runs.append({"dir": self.layout.relative(run), "status": meta.get("status"),
                             "response": run_properties(run.path, meta, e.properties())})
            c.results[e.name] = {"runs": runs, "mean": mean_response(runs, e.properties()),
                                 "spread": spread_response(runs, e.properties())}
        for d in self.plan.derived:
            c.results[d.name] = d.evaluate(c.results, self.plan.method.realisations)

    def rescaled(self, source: Candidate, k: float) -> Candidate:
        """The exact image of a finished candidate at another k (the law's scaling): no run. Every varied
        parameter the law scales (the parallel bond's strengths, another stiffness) is x the same factor."""
        stiffness, scaled, _ = law_scaling(self.plan.law)
        factor = k / source.values[stiffness]
        values = {n: (v * factor if n in scaled else v) for n, v in source.values.items()}
        c = Candidate({**values, stiffness: k}, stage="rescale", scaled_from=source.tag, factor=factor)
        c.tag = candidate_tag(c.values, self.plan)
        for name, res in source.results.items():
            scaled = {part: {p: (None if v is None else v * factor ** STIFFNESS_POWER[p]) for p, v in res[part].items()}
                      for part in ("mean", "spread")}
            c.results[name] = {"runs": res["runs"], **scaled}
        self.known.setdefault(c.tag, c)
        return c


def run_properties(run_dir: Path, meta: dict, names: list[str]) -> dict:
    """run.json's response, and the RUN_PROPERTIES among `names` (read only when asked for)."""
    props = dict(meta.get("response") or {})
    if meta.get("status") == "ok" and any(n in RUN_PROPERTIES for n in names):
        stability = meta.get("stability") or {}
        # a run whose explicit dt was below the limit's Gershgorin bound skipped the eigen-solve: dt over
        # that bound is an upper bound of dt over the limit
        props["dt_over_limit"] = stability.get("dt_over_limit", None)
        if props["dt_over_limit"] is None:
            props["dt_over_limit"] = stability.get("dt_over_gershgorin_bound")
        if any(n in MILESTONE_TARGETS or n == "max_platen_penetration_ratio" for n in names):
            try:
                props.update(milestone_properties(run_dir))
            except (OSError, ValueError) as exc:  # e.g. a specimen without bonds: the milestones are undefined
                print(f"demcross: {run_dir}: no milestones: {exc}", file=sys.stderr)
    return props


def mean_response(runs: list[dict], targets: dict[str, float]) -> dict[str, float | None]:
    """The ensemble mean of each target property; None when any realisation failed or lacks it."""
    return {p: (None if v is None else v[0]) for p, v in ensemble(runs, targets).items()}


def spread_response(runs: list[dict], targets: dict[str, float]) -> dict[str, float | None]:
    """The ensemble's sample standard deviation of each target property; None with one realisation."""
    return {p: (None if v is None else v[1]) for p, v in ensemble(runs, targets).items()}


def ensemble(runs: list[dict], targets: dict[str, float]) -> dict[str, tuple[float, float | None] | None]:
    out = {}
    for prop in targets:
        values = [r["response"].get(prop) if r["status"] == "ok" else None for r in runs]
        if any(v is None for v in values):
            out[prop] = None
            continue
        mean = sum(values) / len(values)
        spread = math.sqrt(sum((v - mean) ** 2 for v in values) / (len(values) - 1)) if len(values) > 1 else None
        out[prop] = (mean, spread)
    return out


def misfits(c: Candidate, plan: Plan) -> dict[str, dict[str, float]]:
    out = {}
    for e in plan.groups:
        mean = c.results.get(e.name, {}).get("mean", {})
        out[e.name] = {p: (math.inf if mean.get(p) is None else abs(mean[p] - t) / abs(t)) for p, t in e.targets.items()}
    return out


def target_tolerance(prop: str, target: float, tolerance: float) -> float:
    """A target's relative tolerance: the method's, but a milestone's own window (validation/milestones.py)."""
    m = MILESTONE_TARGETS.get(prop)
    return m.tolerance / target if m is not None else tolerance


def worst_misfit(c: Candidate, plan: Plan) -> float:
    """The largest relative misfit, each on the method's tolerance's scale (misfit x tolerance / the target's
    own tolerance: the same thing but for milestones), so worst_misfit <= tolerance means every target is met."""
    tol = plan.method.tolerance
    return max(m * tol / target_tolerance(p, e.targets[p], tol)
               for e in plan.groups for p, m in misfits(c, plan)[e.name].items())


def violated_limits(c: Candidate, plan: Plan) -> list[str]:
    """'experiment.property = value > limit' for every limit a candidate exceeds (or does not report)."""
    out = []
    for e in plan.groups:
        mean = c.results.get(e.name, {}).get("mean", {})
        for p, most in e.limits.items():
            v = mean.get(p)
            if v is None or v > most:
                out.append(f"{e.name}.{p} = {v!r} > {most!r}" if v is not None else f"{e.name}.{p}: not reported")
    return out


def meets(c: Candidate, plan: Plan) -> bool:
    return worst_misfit(c, plan) <= plan.method.tolerance and not violated_limits(c, plan)


def ranking(c: Candidate, plan: Plan) -> tuple[bool, bool, float]:
    """Candidates that gave every target first, of those the ones within every limit, then the smallest worst
    misfit."""
    worst = worst_misfit(c, plan)
    return not math.isfinite(worst), bool(violated_limits(c, plan)), worst


def failed_experiments(c: Candidate, plan: Plan) -> list[str]:
    return [e.name for e in plan.groups
            if any(r["status"] != "ok" for r in c.results[e.name]["runs"])
            or any(c.results[e.name]["mean"].get(p) is None for p in e.targets)]  # a limit's None: violated_limits


# ----------------------------------------------------------------------------- methods


def geometric_mean(lo: float, hi: float) -> float:
    return math.sqrt(lo * hi)


def clip(x: float, lo: float, hi: float) -> float:
    return min(max(x, lo), hi)


def log_ratio_targets(c: Candidate, plan: Plan, names) -> list[float]:
    """log(value / target) of the named target properties over every experiment (None if one is missing)."""
    out = []
    for e in plan.groups:
        for p, t in e.targets.items():
            if p in names:
                v = c.results[e.name]["mean"][p]
                if v is None or v <= 0:
                    return None
                out.append(math.log(v / t))
    return out


def search_scaling(plan: Plan, runner: Runner, tolerance: float) -> list[Candidate]:
    bounds = plan.parameters
    stiffness = plan.stiffness
    k_lo, k_hi = bounds[stiffness]
    k_start = geometric_mean(k_lo, k_hi)
    start_breaks = {n: (geometric_mean(*bounds[n]) if n in bounds else None) for n in plan.strengths}
    varied = [n for n in plan.strengths if n in bounds]
    # The common factor s is on the strength-to-stiffness ratio: the break distances themselves (paper law),
    # the strengths over k / k_start (parallel bond, whose strengths the law's scaling multiplies), so that s
    # alone sets the peak strain. It stays inside every strength's bounds at the candidate's k.
    follow = plan.strengths_scale

    def strength(n: str, k: float, s: float) -> float:
        return start_breaks[n] * s * (k / k_start if follow else 1.0)

    def s_bounds(k: float) -> tuple[float, float]:
        return (max([bounds[n][0] / strength(n, k, 1.0) for n in varied], default=1.0),
                min([bounds[n][1] / strength(n, k, 1.0) for n in varied], default=1.0))

    targets = {p for e in plan.groups for p in e.targets}
    modulus = [p for p in targets if p in MODULUS_TARGETS]
    stiffness_on = modulus or [p for p in targets if STIFFNESS_POWER[p] == 1]
    shape_on = [p for p in targets if p not in stiffness_on and p not in SCALE_FREE] if varied else []

    def values(k: float, s: float) -> dict[str, float]:
        return {stiffness: k, **{n: strength(n, k, s) for n in varied}}

    history: list[Candidate] = []
    tried: list[tuple[float, float]] = []  # (log s, f(s)) of the finished runs
    k, s, stage = geometric_mean(k_lo, k_hi), 1.0, "start"
    side = 0
    while runner.runs_used + runner.runs_per_candidate() <= plan.method.budget:
        if candidate_tag(values(k, s), plan) in runner.known:  # no new point to try
            break
        (ran,) = runner.run([Candidate(values(k, s), stage=stage)])
        history.append(ran)
        failed = failed_experiments(ran, plan)
        if failed:
            if stage == "start":
                raise InputError(f"experiment {failed[0]!r} fails on the {plan.engine} engine at the starting point "
                                 f"{ran.values} (runs under {runner.layout.runs_of(failed[0], ran.tag)})")
            # a failed step: halve it in log s toward the last good point, the search goes on
            s = math.exp((math.log(s) + tried[-1][0]) / 2) if tried else s
            stage = "retry"
            continue
        ratios = log_ratio_targets(ran, plan, stiffness_on)
        k_new = clip(k * math.exp(-sum(ratios) / len(ratios)), k_lo, k_hi)
        scaled = runner.rescaled(ran, k_new)
        if scaled.tag != ran.tag:  # k moved: the rescaled image is a candidate of its own
            history.append(scaled)
        if meets(scaled, plan) or not shape_on:
            break
        f = sum(log_ratio_targets(scaled, plan, shape_on)) / len(shape_on)
        tried.append((math.log(s), f))
        k = k_new
        log_s, side = next_factor(tried, side)
        s_new = clip(math.exp(log_s), *s_bounds(k))
        if any(abs(math.log(s_new) - x) < 1e-9 for x, _ in tried):  # pinned at a bound, or nowhere new to go
            break
        s, stage = s_new, "strength"
    return history


def next_factor(tried: list[tuple[float, float]], side: int) -> tuple[float, int]:
    """Next log s on f(log s) = 0, f increasing: first a step assuming f ~ log s (strength proportional to the
    break distance), then the secant; once the root is bracketed, regula falsi between the closest points on
    either side, bisecting instead when the same end has moved twice in a row (regula falsi's slow side) or
    the points are not in order (the relation is not monotone at this scale)."""
    x, f = tried[-1]
    if len(tried) == 1:
        return x - f, 0
    below = [t for t in tried if t[1] < 0]
    above = [t for t in tried if t[1] > 0]
    if below and above:
        (xa, fa), (xb, fb) = max(below), min(above)
        new_side = 1 if f > 0 else -1
        if new_side == side or not xa < xb:
            return (xa + xb) / 2, 0
        return xa - fa * (xb - xa) / (fb - fa), new_side
    x0, f0 = tried[-2]
    slope = (f - f0) / (x - x0) if x != x0 else 0.0
    if slope <= 0:  # no usable slope (noise, or a flat stretch): the proportional step
        slope = 1.0
    return x - f / slope, 0


def search_grid(plan: Plan, runner: Runner) -> list[Candidate]:
    names = list(plan.parameters)
    per_axis = int(math.floor((plan.method.budget / runner.runs_per_candidate()) ** (1 / len(names)) + 1e-9))
    axes = []
    for n in names:
        lo, hi = plan.parameters[n]
        axes.append([lo * (hi / lo) ** (i / (per_axis - 1)) for i in range(per_axis)] if lo != hi else [lo])
    points = [{}]
    for n, axis in zip(names, axes):
        points = [{**p, n: v} for p in points for v in axis]
    batch = runner.run([Candidate(p, stage="grid") for p in points])
    first = batch[0]
    failed = failed_experiments(first, plan) if len(batch) and all(failed_experiments(c, plan) for c in batch) else []
    if failed:
        raise InputError(f"experiment {failed[0]!r} fails on the {plan.engine} engine at every grid point "
                         f"(e.g. runs under {runner.layout.runs_of(failed[0], first.tag)})")
    return batch


# ----------------------------------------------------------------------------- outputs


def write_outputs(plan: Plan, runner: Runner, history: list[Candidate], out: Path, best: Candidate,
                  met: bool, extra: dict | None = None) -> dict:
    per_misfit = misfits(best, plan)
    result = {
        "method": plan.method.name,
        "engine": plan.engine,
        "parameters": dict(best.values),
        "targets": {e.name: {p: {"target": t, "achieved": best.results[e.name]["mean"][p],
                                 "spread": best.results[e.name]["spread"][p],
                                 "relative_misfit": per_misfit[e.name][p] if math.isfinite(per_misfit[e.name][p])
                                 else None,
                                 "tolerance": target_tolerance(p, t, plan.method.tolerance)}
                             for p, t in e.targets.items()} for e in plan.groups},
        "limits": {e.name: {p: {"limit": most, "achieved": best.results[e.name]["mean"][p]}
                            for p, most in e.limits.items()} for e in plan.groups if e.limits},
        "limits_violated": violated_limits(best, plan),
        "met": met,
        "tolerance": plan.method.tolerance,
        "runs": runner.runs_used,
        "budget": plan.method.budget,
        "best_candidate": best.tag,
        "scaled_from": best.scaled_from,
        "experiments": {e.name: e.source for e in plan.experiments},
        **(extra or {}),  # a method's own results: grainlearning's posterior
    }
    atomic.write_json(out / "calibration.json", result)
    calibrated = out / "calibrated"
    calibrated.mkdir(exist_ok=True)
    for e in plan.experiments:
        data = apply_overrides(e.raw, best.overrides(e))
        data["description"] = (f"{data.get('description', '')} | calibrated by demcross calibrate "
                               f"({plan.method.name}, {plan.engine}): " +
                               ", ".join(f"{k} = {v:.6g}" for k, v in best.values.items())).lstrip(" |")
        atomic.write_text(calibrated / f"{e.name}.toml", toml_text(data))
    names = list(plan.parameters)
    props = sorted({p for e in plan.groups for p in e.properties()})
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["order", "candidate", "stage", "scaled_from", *names, "experiment", "runs", "statuses",
                *props, *(f"spread_{p}" for p in props), "worst_misfit"])
    for i, c in enumerate(history):
        worst = worst_misfit(c, plan)
        for e in plan.groups:
            res = c.results[e.name]
            w.writerow([i, c.tag, c.stage, c.scaled_from or "", *(repr(c.values.get(n)) for n in names), e.name,
                        " ".join(r["dir"] for r in res["runs"]), " ".join(str(r["status"]) for r in res["runs"]),
                        *("" if res["mean"].get(p) is None else repr(res["mean"][p]) for p in props),
                        *("" if res["spread"].get(p) is None else repr(res["spread"][p]) for p in props),
                        repr(worst) if math.isfinite(worst) else "inf"])
    atomic.write_text(out / "calibration.csv", buf.getvalue())
    from .calibrate_report import report_html

    worst = [worst_misfit(c, plan) for c in history]
    atomic.write_text(out / "report.html", report_html(plan, history, worst, best, result, out, plan.stiffness))
    return result
