"""The paper's narrative (Nowicki, section 3, figures 14-16) as measurable milestones on a dataset.

The narrative: at step 10 the platens reach the specimen and nothing visible happens; bond destruction
starts at step 50 with fragments and chips; at step 75 a large part of the bonds is destroyed; at step
100 the specimen is completely crushed. Each milestone is the first output step at which a quantity of
the normalised dataset crosses a threshold, with a target step and a tolerance; docs/calibration.md
says why each threshold is what it is. Any engine's dataset can be checked:

    from demcross.validation.milestones import evaluate
    result = evaluate(df)            # df = demcross.dataset.read(run_dir)
    result["all_ok"], result["milestones"]["breaking_starts"]["step"]

The thresholds are relative (to the bond count at step 0 and to the run's own peak platen force), so
they do not depend on an engine's force scale or on the specimen's size.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from demcross import dataset
from demcross.rundir import RunDir
from demcross.runs import read_run_meta

CONTACT_FORCE_FRACTION = 0.01  # of the run's peak mean platen force, on both platens at once


@dataclass(frozen=True)
class Milestone:
    name: str
    narrative: str  # the paper's words (translated)
    quantity: str  # "platen_force" or "broken_fraction"
    threshold: float  # fraction of the peak mean platen force, or of the bonds at step 0
    target_step: int
    tolerance: int  # steps either side of the target (the run ends at the last step)

    def window(self) -> tuple[int, int]:
        return self.target_step - self.tolerance, self.target_step + self.tolerance


# The paper shows images at steps 10, 50, 75 and 100. An event it places at one of the later images is
# accepted while it lies nearer to that image than to the neighbouring one: half their 25-step spacing.
IMAGE_TOLERANCE = 12

MILESTONES: tuple[Milestone, ...] = (
    Milestone("contact", "step 10: the platens reach the specimen; only the particles touching them move",
              "platen_force", CONTACT_FORCE_FRACTION, 10, 3),
    Milestone("breaking_starts", "step 50: destruction of bonds starts, fragments and chips appear",
              "broken_fraction", 0.01, 50, IMAGE_TOLERANCE),
    Milestone("large_part_broken", "step 75: a large part of the bonds is destroyed, temporary columns form",
              "broken_fraction", 0.25, 75, IMAGE_TOLERANCE),
    Milestone("crushed", "step 100: the specimen is completely crushed",
              "broken_fraction", 0.50, 100, IMAGE_TOLERANCE),
)


# The milestones as `demcross calibrate` targets (docs/calibration.md): a run's property
# `milestone_<name>_step` is the milestone's step (None if never reached); its target is the narrative's
# step and its tolerance the window, as a fraction of the target (met exactly when evaluate() says ok).
def target_property(m: Milestone) -> str:
    return f"milestone_{m.name}_step"


MILESTONE_TARGETS: dict[str, Milestone] = {target_property(m): m for m in MILESTONES}


def broken_fraction(df: pd.DataFrame, n_bonds: int | None = None) -> pd.Series:
    """Fraction of the initial bonds that are no longer intact, per row."""
    intact = df["bonds_intact"].astype("float64")
    n = float(n_bonds if n_bonds is not None else intact.iloc[0])
    if not n > 0:
        raise ValueError("the specimen has no bonds: the bond milestones are undefined")
    return 1.0 - intact / n


def _first_step(steps: np.ndarray, mask: np.ndarray) -> int | None:
    hit = np.flatnonzero(mask)
    return int(steps[hit[0]]) if len(hit) else None


def milestone_step(df: pd.DataFrame, m: Milestone, n_bonds: int | None = None) -> int | None:
    """First step at which milestone m is reached, None if never (or undefined, e.g. no bond counts)."""
    steps = df["step"].to_numpy()
    if m.quantity == "platen_force":
        top = df["top_force_N"].to_numpy(float)
        bottom = df["bottom_force_N"].to_numpy(float)
        peak = float(np.nanmax(0.5 * (top + bottom)))
        if not peak > 0:
            return None
        return _first_step(steps, np.minimum(top, bottom) >= m.threshold * peak)
    if m.quantity == "broken_fraction":
        if df["bonds_intact"].isna().any():
            return None
        return _first_step(steps, broken_fraction(df, n_bonds).to_numpy() >= m.threshold)
    raise ValueError(f"unknown milestone quantity {m.quantity!r}")


def evaluate(df: pd.DataFrame, n_bonds: int | None = None, milestones=MILESTONES) -> dict:
    """Each milestone's step, target window and verdict; plus the broken fraction at the paper's images.

    n_bonds: bonds at the start (default: bonds_intact of the first row).
    """
    out = {}
    last_step = int(df["step"].iloc[-1])
    for m in milestones:
        step = milestone_step(df, m, n_bonds)
        lo, hi = m.window()
        hi = min(hi, max(last_step, m.target_step))  # nothing happens after the run's last step
        out[m.name] = {**asdict(m), "step": step, "window": [lo, hi],
                       "ok": step is not None and lo <= step <= hi}
    fractions = {}
    if not df["bonds_intact"].isna().any():
        frac = broken_fraction(df, n_bonds)
        by_step = dict(zip(df["step"].astype(int), frac))
        fractions = {int(s): float(by_step[s]) for s in (10, 50, 75, 100) if s in by_step}
        first_break = _first_step(df["step"].to_numpy(), frac.to_numpy() > 0)
    else:
        first_break = None
    return {
        "milestones": out,
        "all_ok": all(v["ok"] for v in out.values()),
        "first_break_step": first_break,
        "broken_fraction_at": fractions,
    }


# The narrative's failure as numbers (the break events and fragments of demcross/events.py, fragments.py):
# when the first bond breaks, when the largest fragment falls below half the specimen's mass (the
# specimen "completely crushed"), and how many fragments there are at the paper's last image, step 100.
FAILURE_NUMBERS = {
    "first_break_step": "first step with a broken bond",
    "step_largest_below_half": "first step where the largest fragment holds less than 50 % of the mass",
    "fragments_at_step_100": "fragments at step 100 (the paper's last image)",
}
FAILURE_NUMBERS_STEP = 100


def failure_numbers(df: pd.DataFrame, events: pd.DataFrame | None = None) -> dict:
    """FAILURE_NUMBERS of one run from its dataset and break events (None where never reached, the run has
    no row at step 100, or the engine gives no events)."""
    steps = df["step"].to_numpy()
    first_break = int(events["step"].min()) if events is not None and len(events) else None
    out = {"first_break_step": first_break, "step_largest_below_half": None, "fragments_at_step_100": None}
    if "largest_fragment_mass_fraction" in df and df["largest_fragment_mass_fraction"].notna().all():
        out["step_largest_below_half"] = _first_step(
            steps, df["largest_fragment_mass_fraction"].astype("float64").to_numpy() < 0.5)
        at = np.flatnonzero(steps == FAILURE_NUMBERS_STEP)
        if len(at):
            out["fragments_at_step_100"] = int(df["fragments"].iloc[at[0]])
    return out


# The dataset's extra column (demcross.dataset) in which the reference reports, per step, the deepest
# platen penetration over that sphere's radius.
PENETRATION_COLUMN = "reference.max_platen_penetration_ratio"


def max_penetration_ratio(run_dir: Path, df: pd.DataFrame | None = None) -> float | None:
    """Deepest platen penetration / that sphere's radius over the run, where the engine reports it
    (the reference, as the dataset column PENETRATION_COLUMN); above 1 a platen passed a sphere's centre."""
    if df is None:
        if not RunDir(Path(run_dir)).dataset_parquet.is_file():
            return None
        df = dataset.read(run_dir)
    if PENETRATION_COLUMN not in df.columns:
        return None
    return float(df[PENETRATION_COLUMN].max())


def evaluate_run(run_dir: Path) -> dict:
    """evaluate() on a finished run directory, with the bond count from run.json."""
    run_dir = Path(run_dir)
    meta = read_run_meta(run_dir)
    df = dataset.read(run_dir)
    result = evaluate(df, (meta.get("specimen") or {}).get("bonds"))
    result["max_penetration_ratio"] = max_penetration_ratio(run_dir, df)
    return result


def milestone_properties(run_dir: Path) -> dict:
    """A finished run's milestone steps by their target names (MILESTONE_TARGETS), and its
    max_platen_penetration_ratio (None where the engine does not report it)."""
    result = evaluate_run(run_dir)
    props = {target_property(m): result["milestones"][m.name]["step"] for m in MILESTONES}
    props["max_platen_penetration_ratio"] = result["max_penetration_ratio"]
    return props


def summary_line(result: dict) -> str:
    parts = []
    for name, m in result["milestones"].items():
        mark = "ok" if m["ok"] else "MISS"
        parts.append(f"{name} {m['step']} ({m['window'][0]}-{m['window'][1]}) {mark}")
    return "; ".join(parts)
