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

An engine whose law differs from the paper's (its adapter names a `reference_emulation`, e.g. ESyS's
tension-only, binned bonds) is held to `reference~NAME`, the reference emulating that law: both parts
compare it with that oracle only. Its distance from the paper's law is reported as `law_deviation`,
which its fidelity table explains, and is not flagged.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from demcross import dataset
from demcross.rundir import RunDir

QUANTITIES = {
    "top_force_N": "top platen force F1 [N]",
    "bottom_force_N": "bottom platen force F2 [N]",
    "bonds_intact": "intact bonds",
}
PRE_TOLERANCE = 0.01  # relative, forces; bonds must agree exactly before breaking starts
POST_MARGIN = 0.05  # of the quantity's range over all runs
POST_OUTSIDE_LIMIT = 0.2  # fraction of post-split steps


@dataclass
class Run:
    path: Path
    meta: dict
    data: pd.DataFrame

    @property
    def engine(self) -> str:
        """The engine, or `reference~NAME` for the reference emulating engine NAME's law."""
        name = self.meta["engine"]["name"]
        emulate = self.meta["scenario"].get("engines", {}).get("reference", {}).get("emulate", "none")
        return f"{name}~{emulate}" if name == "reference" and emulate != "none" else name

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
        meta = RunDir.open(p).read_meta()
        if meta.get("status") != "ok":
            failed.append({"path": str(p), "engine": meta["engine"]["name"], "scenario": meta["scenario"]["name"],
                           "status": meta.get("status"), "error": meta.get("error", "")})
            continue
        runs.append(Run(p, meta, dataset.read(p)))
    return runs, failed


@dataclass
class Group:
    """All realisations of one scenario on one engine."""

    scenario: str
    engine: str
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
        out.setdefault(r.scenario, {}).setdefault(r.engine, Group(r.scenario, r.engine)).runs.append(r)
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


def oracle_of(engine: str, engines, reference: str) -> str:
    emulating = f"{reference}~{engine}"
    return emulating if emulating in engines else reference


def compare_scenario(groups: dict[str, Group], reference: str = "reference") -> dict:
    split = split_step(groups)
    engines = sorted(groups, key=lambda e: (e != reference, e))
    ref_engine = reference if reference in groups else engines[0]
    # an emulating reference is its own oracle; everyone is compared with their oracle only
    oracle = {e: (e if "~" in e else oracle_of(e, engines, ref_engine)) for e in engines}

    def window(series: pd.Series, pre: bool) -> pd.Series:
        if split is None:
            return series if pre else series.iloc[:0]
        return series[series.index < split] if pre else series[series.index >= split]

    def base_window(e: str, q: str, pre: bool = True) -> pd.Series:
        return window(groups[e].base().data.set_index("step")[q].astype(float), pre)

    # engines held to the same oracle share a law: post-break bands are made within that class
    law_class = {e: {o for o in engines if oracle[o] == oracle[e]} for e in engines}
    result = {"split_step": split, "reference": ref_engine, "engines": engines, "oracle": oracle, "pre": {},
              "law_deviation": {}, "pairwise": {}, "post": {}, "flags": []}
    for q in QUANTITIES:
        result["pre"][q] = {}
        result["law_deviation"][q] = {}
        for e in engines:
            d = _pre_difference(base_window(e, q), base_window(oracle[e], q), q)
            result["pre"][q][e] = d
            if oracle[e] != ref_engine:
                result["law_deviation"][q][e] = _pre_difference(base_window(e, q), base_window(ref_engine, q), q)
            limit = 0 if q == "bonds_intact" else PRE_TOLERANCE
            if e != oracle[e] and np.isfinite(d) and d > limit:
                result["flags"].append(f"{e}: {q} differs from {oracle[e]} before breaking starts by {d:.3g} "
                                       f"({'bonds' if q == 'bonds_intact' else 'relative'}; limit {limit})")
        result["pairwise"][q] = {a: {b: _pre_difference(base_window(a, q), base_window(b, q), q) for b in engines}
                                 for a in engines}
        result["post"][q] = {}
        if split is None or len(engines) < 2:
            continue
        tables = {e: window(groups[e].table(q), False) for e in engines}
        all_values = pd.concat(tables.values(), axis=1)
        margin = POST_MARGIN * float(all_values.max().max() - all_values.min().min() or 1.0)
        for e in engines:
            peers = [o for o in engines if o != e and o in law_class[e]]
            if not peers:
                continue
            others = pd.concat([tables[o] for o in peers], axis=1)
            mean = tables[e].mean(axis=1)
            lo, hi = others.min(axis=1) - margin, others.max(axis=1) + margin
            joined = pd.concat([mean, lo, hi], axis=1, join="inner").dropna()
            outside = ((joined.iloc[:, 0] < joined.iloc[:, 1]) | (joined.iloc[:, 0] > joined.iloc[:, 2])).mean()
            result["post"][q][e] = {"outside_fraction": float(outside), "realisations": int(tables[e].shape[1]),
                                    "band_of": peers}
            if outside > POST_OUTSIDE_LIMIT:
                result["flags"].append(f"{e}: {q} leaves the band of {', '.join(peers)} on {outside:.0%} of the "
                                       f"steps after breaking starts (limit {POST_OUTSIDE_LIMIT:.0%})")
    return result


def compare(runs: list[Run], reference: str = "reference") -> dict[str, dict]:
    return {scenario: compare_scenario(groups, reference) for scenario, groups in group_runs(runs).items()}
