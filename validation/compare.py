"""Agreement between engines that means something.

Bond-breaking cascades amplify round-off: two exact implementations drift apart after the first breaks.
So a comparison has two parts, split at the first step where any run of the scenario has a broken bond:

* before it (elastic, "pre-peak"): the curves must agree tightly. Metric: the largest difference from
  the reference run over that window, relative to the reference's largest value there; for the
  bond counts, the largest difference in bonds. Threshold PRE_TOLERANCE.
* after it: each engine's realisations (the same scenario with the centres perturbed by a tiny amount)
  give a band; an engine is flagged when its mean curve leaves the band of all the *other* engines'
  realisations, widened by POST_MARGIN of the signal's range, on more than POST_OUTSIDE_LIMIT of the
  steps.

An engine whose law differs from the paper's is held to the reference emulating that law: the runs whose
run.json says `"engine": {"name": "reference", "emulates": NAME}`. Both parts compare it with that
oracle only. Its distance from the paper's law is reported as `law_deviation`, which its fidelity table
explains, and is not flagged.

Macro properties (run.json["response"], demcross/response.py): per engine, the ensemble mean and the
min-max spread over its realisations of each property its load case produces, and the mean's difference
from its oracle's mean. A realisation whose run ended before the peak has no value: it is counted, not
averaged. The stress-strain curves (response.parquet) are banded like the force curves.

`compare(runs, failed)` computes everything once into a `Comparison`, a plain data object that the
report renders (validation/report.py) and `demcross compare --check` reads.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from demcross import events as events_record, fragments as fragments_record
from demcross.response import produced_properties
from demcross.errors import InputError
from demcross.snapshots import snapshot_name

from .milestones import FAILURE_NUMBERS, MILESTONES, evaluate_run, failure_numbers
from demcross.rundir import RunDir
from demcross.runs import read_run, read_run_meta, refuse_stand_in

QUANTITIES = {
    "top_force_N": "top platen force F1 [N]",
    "bottom_force_N": "bottom platen force F2 [N]",
    "bonds_intact": "intact bonds",
}
# The failure record's quantities (demcross/events.py, fragments.py), per dataset row: banded after the
# split like QUANTITIES, but not flagged (informational: how far the engines' failure agrees).
FAILURE_QUANTITIES = {
    "breaks_tension": "bonds broken in tension, cumulative",
    "breaks_compression": "bonds broken in compression, cumulative",
    "breaks_shear": "bonds broken in shear, cumulative",
    "fragments": "fragments",
    "largest_fragment_mass_fraction": "largest fragment / specimen mass",
}
PRE_TOLERANCE = 0.01  # relative, forces; bonds must agree exactly before breaking starts
POST_MARGIN = 0.05  # of the quantity's range over all runs
POST_OUTSIDE_LIMIT = 0.2  # fraction of post-split steps
REFERENCE = "reference"


def engine_identity(meta: dict) -> tuple[str, str | None]:
    """(engine name, the engine whose law it emulates or None) from a run.json.

    Run directories written before run.json carried `engine.emulates` record the reference's emulation
    only in the resolved scenario (`engines.reference.emulate`).
    """
    engine = meta["engine"]
    name = engine["name"]
    if "emulates" in engine:
        return name, engine["emulates"] or None
    if name == REFERENCE:
        emulate = meta.get("scenario", {}).get("engines", {}).get(REFERENCE, {}).get("emulate", "none")
        return name, None if emulate in (None, "none") else emulate
    return name, None


def display_label(engine: str, emulates: str | None) -> str:
    """What users read; formatted here only, never parsed back."""
    return f"{engine}~{emulates}" if emulates else engine


@dataclass
class Run:
    path: Path
    meta: dict
    data: pd.DataFrame
    response: pd.DataFrame | None = None  # response.parquet; None in run directories written before it
    events: pd.DataFrame | None = None  # events.parquet; None where the engine logs no breaks (or before it)

    @property
    def engine(self) -> str:
        return engine_identity(self.meta)[0]

    @property
    def emulates(self) -> str | None:
        return engine_identity(self.meta)[1]

    @property
    def label(self) -> str:
        return display_label(self.engine, self.emulates)

    @property
    def scenario(self) -> str:
        return self.meta["scenario"]["name"]

    @property
    def realisation(self) -> int:
        spec = self.meta["scenario"]["specimen"]
        return int(spec.get("seed", 0)) if spec.get("perturbation", 0) else 0

    @property
    def perturbed(self) -> bool:
        return bool(self.meta["scenario"]["specimen"].get("perturbation", 0))


def load_runs(paths) -> tuple[list[Run], list[dict]]:
    """Finished runs, and the ones that failed (engine failure or interrupted), for the report."""
    runs, failed = [], []
    for p in map(Path, paths):
        meta = read_run_meta(p)
        refuse_stand_in(meta, RunDir(p).run_json)
        _check_identity(meta, RunDir(p).run_json)
        if meta.get("status") != "ok":
            engine, emulates = engine_identity(meta)
            failed.append({"path": str(p), "engine": display_label(engine, emulates), "emulates": emulates,
                           "scenario": meta["scenario"]["name"], "status": meta.get("status"),
                           "error": meta.get("error", "")})
            continue
        meta, df = read_run(p, need_dataset=True)
        ev = _read_events(p)
        runs.append(Run(p, meta, with_break_counts(df, ev), _read_response(p), ev))
    return runs, failed


def _read_table(path: Path, columns: set[str]) -> pd.DataFrame | None:
    """A run's optional Parquet table (None where the run has none), refused when damaged or lacking a column."""
    if not path.is_file():
        return None
    try:
        table = pd.read_parquet(path)
    except Exception as exc:  # pyarrow raises several types for a damaged file
        raise InputError(f"{path}: not readable as Parquet ({type(exc).__name__}: {exc})") from None
    missing = columns - set(table.columns)
    if missing:
        raise InputError(f"{path}: no column {', '.join(sorted(missing))}")
    return table


def _read_events(run_dir: Path) -> pd.DataFrame | None:
    return _read_table(RunDir(run_dir).events_parquet, {"step", "bond", "mode", "x", "y", "z"})


def with_break_counts(df: pd.DataFrame, ev: pd.DataFrame | None) -> pd.DataFrame:
    """The dataset with the events' cumulative count of each mode at its steps (columns FAILURE_QUANTITIES'
    breaks_MODE; null without events)."""
    df = df.copy()
    for mode in events_record.MODES:
        df[f"breaks_{mode}"] = (events_record.cumulative(ev, df["step"].to_numpy(), mode).astype(float)
                                if ev is not None else np.nan)
    return df


def _read_response(run_dir: Path) -> pd.DataFrame | None:
    return _read_table(RunDir(run_dir).response_parquet, {"step", "axial_strain", "axial_stress_Pa"})


def _check_identity(meta: dict, path: Path) -> None:
    """What a comparison reads beyond what every run reader checks (demcross.runs.read_run)."""
    for key, value in (("engine.name", meta["engine"].get("name")), ("scenario.name", meta["scenario"].get("name"))):
        if not isinstance(value, str) or not value:
            raise InputError(f"{path}: {key} = {value!r}: must be a non-empty string")
    emulates = meta["engine"].get("emulates")
    if emulates is not None and (not isinstance(emulates, str) or not emulates):
        raise InputError(f"{path}: engine.emulates = {emulates!r}: must be an engine name or null")


@dataclass
class Group:
    """All realisations of one scenario on one engine (or one emulation of the reference)."""

    scenario: str
    label: str
    engine: str
    emulates: str | None
    runs: list[Run] = field(default_factory=list)

    def base(self) -> Run:
        unperturbed = [r for r in self.runs if not r.perturbed]
        return unperturbed[0] if unperturbed else self.runs[0]

    def table(self, quantity: str) -> pd.DataFrame:
        """steps x realisations."""
        return pd.concat(
            {i: r.data.set_index("step")[quantity].astype(float) for i, r in enumerate(self.runs)}, axis=1
        )


def group_runs(runs: list[Run]) -> dict[str, dict[str, Group]]:
    out: dict[str, dict[str, Group]] = {}
    for r in runs:
        groups = out.setdefault(r.scenario, {})
        groups.setdefault(r.label, Group(r.scenario, r.label, r.engine, r.emulates)).runs.append(r)
    return out


def split_step(groups: dict[str, Group]) -> int | None:
    """First step where any run of this scenario has a broken bond (None: nothing breaks)."""
    first = []
    for g in groups.values():
        for r in g.runs:
            broken = r.data["bonds_intact"].astype(float) < float(r.data["bonds_intact"].iloc[0])
            if broken.any():
                first.append(int(r.data["step"][broken.to_numpy()].iloc[0]))
    return min(first) if first else None


def _pre_difference(a: pd.Series, ref: pd.Series, quantity: str) -> float:
    joined = pd.concat([a, ref], axis=1, join="inner").dropna()
    if joined.empty:
        return float("nan")
    diff = np.abs(joined.iloc[:, 0] - joined.iloc[:, 1]).max()
    if quantity == "bonds_intact":
        return float(diff)
    scale = np.abs(joined.iloc[:, 1]).max()
    return float(diff / scale) if scale > 0 else float(diff)


def oracle_of(group: Group, groups: dict[str, Group], reference: str) -> str:
    """The label of the runs an engine is held to: itself for an emulation (an oracle), the reference
    emulating its law where that was run, else the reference."""
    if group.emulates:
        return group.label
    for other in groups.values():
        if other.engine == REFERENCE and other.emulates == group.engine:
            return other.label
    return reference


# ----------------------------------------------------------------------------- the result


@dataclass
class Curve:
    """One engine's ensemble of one quantity: the unperturbed run and the min-max band over realisations."""

    step: list[int]
    base_step: list[int]
    base: list[float]
    low: list[float]
    high: list[float]
    realisations: int


@dataclass
class StressStrain:
    """One engine's stress-strain ensemble: the unperturbed run, and per step the min-max band of the
    stress over realisations drawn at the realisations' mean strain, and the unperturbed run's peak; under
    `confined` the same for the lateral stress (None in the other cases)."""

    base_strain: list[float]
    base_stress: list[float]
    strain: list[float]
    low: list[float]
    high: list[float]
    realisations: int
    base_peak: tuple[float, float] | None = None  # (strain, stress); None where its run ended before the peak
    base_lateral: list[float] | None = None
    lateral_low: list[float] | None = None
    lateral_high: list[float] | None = None


@dataclass
class MacroValue:
    """One macro property of one engine over its realisations (None where no realisation has a value)."""

    mean: float | None
    low: float | None  # spread: min and max over the realisations with a value
    high: float | None
    values: list[float | None]  # per realisation, None where the run ended before the peak (or undefined)
    peak_not_reached: int  # realisations whose run ended before the peak
    oracle_mean: float | None = None
    difference: float | None = None  # mean - the oracle's mean (None for an oracle itself)
    relative_difference: float | None = None  # difference / |the oracle's mean|
    law_deviation: float | None = None  # (mean - the paper's reference's mean) / |that|, where the oracle is
    # another law (as EngineResult.law_deviation: explained by the fidelity table, not flagged)


@dataclass
class Spread:
    """One number of the paper's narrative over an engine's realisations (None where none has it)."""

    mean: float | None
    low: float | None
    high: float | None
    values: list[float | None]


@dataclass
class FailureResult:
    """One engine's break events and fragments (demcross/events.py, fragments.py) in a scenario."""

    curves: dict[str, Curve]  # FAILURE_QUANTITIES, ensembles as the force curves
    narrative: dict[str, Spread]  # FAILURE_NUMBERS (validation/milestones.py)
    final_masses: list[list[float]]  # per realisation (the unperturbed first), fragment masses at the end, kg
    events_path: str  # the unperturbed run's events.parquet (the crack pictures)
    events: int  # the unperturbed run's break count
    by_mode: dict[str, int]
    agreement: dict | None = None  # events.divergence from the oracle's unperturbed run (None for an oracle)
    post: dict[str, dict | None] = field(default_factory=dict)  # outside-band fraction after the split


@dataclass
class EngineResult:
    label: str
    engine: str
    emulates: str | None
    oracle: str
    runs: int
    version: str
    pre: dict[str, float]
    post: dict[str, dict | None]
    law_deviation: dict[str, float]
    timings_s: dict[str, float]  # mean per run: setup, solve, total
    curves: dict[str, Curve]
    snapshots: list[tuple[int, str]]  # (step, VTU path) of the unperturbed run
    milestones: dict | None = None
    macro: dict[str, MacroValue] = field(default_factory=dict)  # property -> value, in macro_properties' order
    stress_strain: StressStrain | None = None
    failure: FailureResult | None = None  # None where the engine logs no breaks


@dataclass
class ScenarioResult:
    name: str
    description: str
    split_step: int | None
    reference: str
    engines: list[EngineResult]
    pairwise: dict[str, dict[str, dict[str, float]]]
    flags: list[str]
    steps: int
    law: dict
    elastic: dict | None  # where nothing breaks: platen travel, duration, largest force
    case: str | None = None  # the load case and shape of run.json["response"] (None: runs without it)
    shape: str | None = None
    macro_properties: list[str] = field(default_factory=list)  # what the case produces (response.py)

    def engine(self, label: str) -> EngineResult:
        return next(e for e in self.engines if e.label == label)

    @property
    def labels(self) -> list[str]:
        return [e.label for e in self.engines]

    def as_json(self) -> dict:
        """The agreement numbers, keyed by engine label (comparison.json)."""
        return {
            "split_step": self.split_step,
            "reference": self.reference,
            "engines": self.labels,
            "oracle": {e.label: e.oracle for e in self.engines},
            "pre": {q: {e.label: e.pre[q] for e in self.engines} for q in QUANTITIES},
            "law_deviation": {q: {e.label: e.law_deviation[q] for e in self.engines if q in e.law_deviation}
                              for q in QUANTITIES},
            "pairwise": self.pairwise,
            "post": {q: {e.label: e.post[q] for e in self.engines if e.post.get(q)} for q in QUANTITIES},
            "flags": self.flags,
            # no run times here: comparison.json is the agreement, equal for equal runs wherever they ran
            # (the README's cluster self-test compares it byte for byte); times are in the report
            "macro": {"case": self.case, "shape": self.shape, "spread": "min-max over realisations",
                      "properties": {p: {e.label: asdict(e.macro[p]) for e in self.engines if p in e.macro}
                                     for p in self.macro_properties}},
            "failure": {e.label: {"events": e.failure.events, "by_mode": e.failure.by_mode,
                                  "agreement": e.failure.agreement, "post": e.failure.post,
                                  "narrative": {k: asdict(v) for k, v in e.failure.narrative.items()}}
                        for e in self.engines if e.failure is not None},
            "records": {e.label: {"engine": e.engine, "emulates": e.emulates, "label": e.label, "oracle": e.oracle,
                                  "runs": e.runs, "version": e.version}
                        for e in self.engines},
        }


@dataclass
class Comparison:
    scenarios: list[ScenarioResult]
    failed: list[dict]
    fidelity: dict[str, list[dict]]  # engine label -> its fidelity table
    missing_engines: dict[str, str] = field(default_factory=dict)
    specimen: dict | None = None

    @property
    def flags(self) -> list[str]:
        return [f for s in self.scenarios for f in s.flags]

    @property
    def ok(self) -> bool:
        return not self.flags and not self.failed

    def scenario(self, name: str) -> ScenarioResult:
        return next(s for s in self.scenarios if s.name == name)

    def as_json(self) -> dict:
        return {s.name: s.as_json() for s in self.scenarios}


def _curve(g: Group, q: str) -> Curve:
    table = g.table(q)
    base = g.base().data
    return Curve(step=[int(s) for s in table.index], base_step=[int(s) for s in base["step"]],
                 base=[float(v) for v in base[q].astype(float)], low=[float(v) for v in table.min(axis=1)],
                 high=[float(v) for v in table.max(axis=1)], realisations=int(table.shape[1]))


def _finite(x) -> float | None:
    """A run.json number, or None for null, NaN and anything that is not a number."""
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        return None
    return float(x) if np.isfinite(x) else None


def _response_of(run: Run) -> dict:
    response = run.meta.get("response")
    return response if isinstance(response, dict) else {}


def _macro_values(g: Group, produced: list[str]) -> dict[str, MacroValue]:
    responses = [_response_of(r) for r in g.runs]
    out = {}
    for p in produced:
        values = [_finite(resp.get(p)) for resp in responses]
        present = [v for v in values if v is not None]
        out[p] = MacroValue(mean=float(np.mean(present)) if present else None,
                            low=min(present) if present else None, high=max(present) if present else None,
                            values=values, peak_not_reached=sum(resp.get("peak_reached") is False for resp in responses))
    return out


def _relative(a: float | None, b: float | None) -> float | None:
    return (a - b) / abs(b) if a is not None and b else None


def _held_to_oracle(macro: dict[str, MacroValue], oracle: dict[str, MacroValue]) -> None:
    for p, v in macro.items():
        o = oracle.get(p)
        v.oracle_mean = o.mean if o else None
        if v.mean is not None and v.oracle_mean is not None:
            v.difference = v.mean - v.oracle_mean
            v.relative_difference = _relative(v.mean, v.oracle_mean)


def _deviating_from(macro: dict[str, MacroValue], reference: dict[str, MacroValue]) -> None:
    for p, v in macro.items():
        v.law_deviation = _relative(v.mean, reference[p].mean if p in reference else None)


def _stress_strain(g: Group) -> StressStrain | None:
    responses = [r.response for r in g.runs]
    if any(r is None for r in responses):
        return None
    stress = pd.concat({i: r.set_index("step")["axial_stress_Pa"].astype(float) for i, r in enumerate(responses)},
                       axis=1)
    strain = pd.concat({i: r.set_index("step")["axial_strain"].astype(float) for i, r in enumerate(responses)},
                       axis=1)
    base = g.base().response
    props = _response_of(g.base())
    peak = (_finite(props.get("strain_at_peak")), _finite(props.get("peak_stress_Pa")))
    lateral = {}
    if all("lateral_stress_Pa" in r for r in responses):
        side = pd.concat({i: r.set_index("step")["lateral_stress_Pa"].astype(float) for i, r in enumerate(responses)},
                         axis=1)
        lateral = dict(base_lateral=[float(v) for v in base["lateral_stress_Pa"]],
                       lateral_low=[float(v) for v in side.min(axis=1)], lateral_high=[float(v) for v in side.max(axis=1)])
    return StressStrain(base_peak=peak if None not in peak else None, **lateral,
                        base_strain=[float(v) for v in base["axial_strain"]],
                        base_stress=[float(v) for v in base["axial_stress_Pa"]],
                        strain=[float(v) for v in strain.mean(axis=1)], low=[float(v) for v in stress.min(axis=1)],
                        high=[float(v) for v in stress.max(axis=1)], realisations=int(stress.shape[1]))


def _snapshots(run: Run) -> list[tuple[int, str]]:
    steps = run.meta["scenario"].get("output", {}).get("snapshots", [])
    found = [(int(s), RunDir(run.path).snapshots / snapshot_name(int(s))) for s in steps]
    return [(s, str(p)) for s, p in found if p.is_file()]


def _mean_timings(g: Group) -> dict[str, float]:
    t = [r.meta.get("timings_s", {}) for r in g.runs]
    return {k: float(np.mean([x.get(k, np.nan) for x in t])) for k in ("setup", "solve", "total")}


def _elastic_facts(run: Run) -> dict:
    """What the run did when no bond broke: how far each platen moved, for how long, the largest force."""
    d = run.data
    gap = d["platen_gap_m"].astype(float)
    law = run.meta["scenario"].get("law", {})
    return {"platen_travel_m": float(gap.iloc[0] - gap.iloc[-1]) / 2,
            "duration_s": float(d["time_s"].iloc[-1] - d["time_s"].iloc[0]),
            "max_force_N": float(np.nanmax(d[["top_force_N", "bottom_force_N"]].to_numpy(float))),
            "break_tension": law.get("break_tension"), "break_compression": law.get("break_compression")}


def _spread(values: list[float | None]) -> Spread:
    present = [v for v in values if v is not None]
    return Spread(mean=float(np.mean(present)) if present else None, low=min(present) if present else None,
                  high=max(present) if present else None, values=values)


def _final_masses(run) -> list[float]:
    """The run's fragment masses at its last step, from its own inputs/; none (an empty list, drawn as no
    curve) when those can no longer be read: a damaged run directory is still compared by its dataset."""
    try:
        return [float(m) for m in fragments_record.run_masses_at_end(run.path, run.meta, run.events)]
    except (InputError, OSError, KeyError, ValueError):
        return []


def _failure(g: Group) -> FailureResult | None:
    """The engine's failure record over its realisations; None unless every realisation has events."""
    if any(r.events is None for r in g.runs):
        return None
    base = g.base()
    order = [base] + [r for r in g.runs if r is not base]
    numbers = [failure_numbers(r.data, r.events) for r in order]
    return FailureResult(
        curves={q: _curve(g, q) for q in FAILURE_QUANTITIES},
        narrative={k: _spread([n[k] for n in numbers]) for k in FAILURE_NUMBERS},
        final_masses=[_final_masses(r) for r in order],
        events_path=str(RunDir(base.path).events_parquet), events=int(len(base.events)),
        by_mode={m: int((base.events["mode"] == m).sum()) for m in events_record.MODES})


def _failure_post(groups: dict[str, Group], labels: list[str], law_class: dict, failure: dict, split) -> None:
    """Outside-band fractions of the failure quantities after the split (the force curves' rule), unflagged."""
    if split is None:
        return
    having = [e for e in labels if failure[e] is not None]
    for q in FAILURE_QUANTITIES:
        tables = {e: groups[e].table(q)[lambda t: t.index >= split] for e in having}
        if not tables:
            continue
        values = pd.concat(tables.values(), axis=1)
        margin = POST_MARGIN * float(values.max().max() - values.min().min() or 1.0)
        for e in having:
            peers = [o for o in having if o != e and o in law_class[e]]
            if not peers:
                continue
            others = pd.concat([tables[o] for o in peers], axis=1)
            joined = pd.concat([tables[e].mean(axis=1), others.min(axis=1) - margin, others.max(axis=1) + margin],
                               axis=1, join="inner").dropna()
            outside = ((joined.iloc[:, 0] < joined.iloc[:, 1]) | (joined.iloc[:, 0] > joined.iloc[:, 2])).mean()
            failure[e].post[q] = {"outside_fraction": float(outside) if len(joined) else None, "band_of": peers}


def narrative_applies(steps: int, split: int | None) -> bool:
    """The paper's narrative is a crush over 100 steps: its milestones are measured on scenarios that run
    that many steps and break bonds."""
    return split is not None and steps == max(m.target_step for m in MILESTONES)


def compare_scenario(groups: dict[str, Group], reference: str = REFERENCE) -> ScenarioResult:
    split = split_step(groups)
    labels = sorted(groups, key=lambda e: (e != reference, e))
    ref_label = reference if reference in groups else labels[0]
    oracle = {e: oracle_of(groups[e], groups, ref_label) for e in labels}

    def window(series: pd.Series, pre: bool) -> pd.Series:
        if split is None:
            return series if pre else series.iloc[:0]
        return series[series.index < split] if pre else series[series.index >= split]

    def base_window(e: str, q: str, pre: bool = True) -> pd.Series:
        return window(groups[e].base().data.set_index("step")[q].astype(float), pre)

    # engines held to the same oracle share a law: post-break bands are made within that class
    law_class = {e: {o for o in labels if oracle[o] == oracle[e]} for e in labels}
    pre = {e: {} for e in labels}
    post = {e: {q: None for q in QUANTITIES} for e in labels}
    deviation = {e: {} for e in labels}
    pairwise, flags = {}, []
    for q in QUANTITIES:
        for e in labels:
            d = _pre_difference(base_window(e, q), base_window(oracle[e], q), q)
            pre[e][q] = d
            if oracle[e] != ref_label:
                deviation[e][q] = _pre_difference(base_window(e, q), base_window(ref_label, q), q)
            limit = 0 if q == "bonds_intact" else PRE_TOLERANCE
            if e != oracle[e] and np.isfinite(d) and d > limit:
                flags.append(f"{e}: {q} differs from {oracle[e]} before breaking starts by {d:.3g} "
                             f"({'bonds' if q == 'bonds_intact' else 'relative'}; limit {limit})")
        pairwise[q] = {a: {b: _pre_difference(base_window(a, q), base_window(b, q), q) for b in labels}
                       for a in labels}
        if split is None or len(labels) < 2:
            continue
        tables = {e: window(groups[e].table(q), False) for e in labels}
        all_values = pd.concat(tables.values(), axis=1)
        margin = POST_MARGIN * float(all_values.max().max() - all_values.min().min() or 1.0)
        for e in labels:
            peers = [o for o in labels if o != e and o in law_class[e]]
            if not peers:
                continue
            others = pd.concat([tables[o] for o in peers], axis=1)
            mean = tables[e].mean(axis=1)
            lo, hi = others.min(axis=1) - margin, others.max(axis=1) + margin
            joined = pd.concat([mean, lo, hi], axis=1, join="inner").dropna()
            outside = ((joined.iloc[:, 0] < joined.iloc[:, 1]) | (joined.iloc[:, 0] > joined.iloc[:, 2])).mean()
            post[e][q] = {"outside_fraction": float(outside), "realisations": int(tables[e].shape[1]),
                          "band_of": peers}
            if outside > POST_OUTSIDE_LIMIT:
                flags.append(f"{e}: {q} leaves the band of {', '.join(peers)} on {outside:.0%} of the "
                             f"steps after breaking starts (limit {POST_OUTSIDE_LIMIT:.0%})")

    ref_run = groups[ref_label].base()
    scenario = ref_run.meta["scenario"]
    steps = int(scenario.get("time", {}).get("steps", int(ref_run.data["step"].iloc[-1])))
    with_milestones = narrative_applies(steps, split)
    response = _response_of(ref_run)
    case, shape = response.get("case"), response.get("shape")
    produced = list(produced_properties(case, shape)) if isinstance(case, str) else []
    macro = {e: _macro_values(groups[e], produced) for e in labels}
    for e in labels:
        if oracle[e] != e:
            _held_to_oracle(macro[e], macro[oracle[e]])
        if oracle[e] != ref_label:
            _deviating_from(macro[e], macro[ref_label])
    failure = {e: _failure(groups[e]) for e in labels}
    for e in labels:
        if failure[e] is not None and oracle[e] != e and failure.get(oracle[e]) is not None:
            failure[e].agreement = events_record.divergence(groups[oracle[e]].base().events, groups[e].base().events)
    _failure_post(groups, labels, law_class, failure, split)
    engines = []
    for e in labels:
        g = groups[e]
        milestones = None
        if with_milestones:
            milestones = evaluate_run(g.base().path)
        engines.append(EngineResult(
            label=e, engine=g.engine, emulates=g.emulates, oracle=oracle[e], runs=len(g.runs),
            version=str(g.base().meta["engine"].get("version") or ""), pre=pre[e], post=post[e],
            law_deviation=deviation[e], timings_s=_mean_timings(g), curves={q: _curve(g, q) for q in QUANTITIES},
            snapshots=[] if g.emulates else _snapshots(g.base()), milestones=milestones, macro=macro[e],
            stress_strain=_stress_strain(g), failure=failure[e]))
    return ScenarioResult(name=ref_run.scenario, description=scenario.get("description", ""), split_step=split,
                          reference=ref_label, engines=engines, pairwise=pairwise, flags=flags, steps=steps,
                          law=dict(scenario.get("law", {})),
                          elastic=_elastic_facts(ref_run) if split is None else None,
                          case=case, shape=shape, macro_properties=produced)


def compare(runs: list[Run], failed: list[dict] = (), reference: str = REFERENCE,
            missing_engines: dict[str, str] | None = None, specimen: dict | None = None) -> Comparison:
    """Every scenario's agreement, ensembles, timings and pictures, and every engine's fidelity table."""
    fidelity: dict[str, list[dict]] = {}
    for r in runs:
        fidelity.setdefault(r.label, r.meta.get("fidelity", []))
    return Comparison(
        scenarios=[compare_scenario(groups, reference) for groups in group_runs(runs).values()],
        failed=list(failed), fidelity=dict(sorted(fidelity.items())), missing_engines=dict(missing_engines or {}),
        specimen=specimen)
