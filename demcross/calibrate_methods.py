"""`demcross calibrate`: the calibration methods by name, and the command that runs a plan's method.

The methods are calibrate.py's scaling and grid searches and calibrate_bayes.py's GrainLearning filter; the
plan, its candidates, runner and misfits, which every method shares, are calibrate.py's. This module imports
both and neither imports it, so the methods' modules need not import each other.
"""

from __future__ import annotations

import math
from pathlib import Path

from .calibrate import (EXIT_NOT_MET, Plan, Runner, load_plan, meets, ranking, search_grid, search_scaling,
                        worst_misfit, write_outputs)
from .calibrate_bayes import search_grainlearning
from .errors import InputError
from .outdir import OutputFolder


def _scaling(plan: Plan, runner: Runner) -> tuple[list, dict]:
    return search_scaling(plan, runner, plan.method.tolerance), {}


def _grid(plan: Plan, runner: Runner) -> tuple[list, dict]:
    return search_grid(plan, runner), {}


# method.name -> the search: (its candidates in the order run, what calibration.json adds for it)
METHODS = {"scaling": _scaling, "grid": _grid, "grainlearning": search_grainlearning}


def calibrate(path: Path, out: Path, engine: str = "reference", cores: int = 2, profile: str | None = None,
              slurm=None) -> tuple[dict, int]:
    """Run the calibration; returns calibration.json's content and the exit status (0 met, EXIT_NOT_MET)."""
    plan = load_plan(Path(path), engine)
    from .reproduce import checked_profile, open_pipeline

    OutputFolder.of(out, "calibration").check()
    checked_profile(profile)
    with open_pipeline(out, "calibration") as layout:
        return _calibrate(plan, path, layout, cores, profile, slurm)


def _calibrate(plan: Plan, path: Path, layout, cores: int, profile: str | None, slurm) -> tuple[dict, int]:
    runner = Runner(plan, layout, cores, profile, slurm)
    history, extra = METHODS[plan.method.name](plan, runner)
    best = min(history, key=lambda c: ranking(c, plan))
    if not math.isfinite(worst_misfit(best, plan)):
        raise InputError(f"{path}: no candidate gave every target (every run failed or ended before its peak); "
                         f"see {layout.runs_of()}")
    met = meets(best, plan)
    result = write_outputs(plan, runner, history, layout.path, best, met, extra)
    return result, (0 if met else EXIT_NOT_MET)
