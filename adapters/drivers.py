"""How an adapter hands a static engine driver its run: files copied unchanged, parameters as data.

The YADE and ESyS-Particle drivers (templates/ENGINE/crush.py) are ordinary Python files that parse and
import as they stand; nothing is ever substituted into them. An adapter copies the driver into the run's
inputs/ together with what it imports there -- the run's law as law.py (its module in demcross/laws/, with
shared.py, what every law shares; so that a driver uses the law's own rules rather than restating them)
and templates/driver_files.py (how drivers read and write their files) -- and writes the run's numbers and flags into inputs/params.json with json.dump.
What params.json holds is declared once per engine and law in templates/contracts.py, which is copied beside
the driver too: write_params checks the adapter's dict against the declaration before writing, and the
driver reads the file through the same declaration.
No scenario string (name, description, paths, options) goes into params.json: a driver needs numbers.
"""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import demcross.laws.shared
from demcross import laws
from demcross.errors import InputError
from demcross.templates import contracts, driver_files
from demcross.templates.driver_files import ParamsError, checked
from demcross.templates.driver_files import finite_or_null  # noqa: F401  (the writer's side of null_is_infinite)

from .base import TEMPLATES

PARAMS = "params.json"
# `triaxial`: the platens' travel k = 0, 1, ... steps after the consolidation, for drivers running shared.ServoWalls
SERVO_PATH = contracts.SERVO_PATH
LAW = "law.py"
SHARED = "shared.py"
DRIVER_FILES = "driver_files.py"
CONTRACTS = "contracts.py"


def copy_driver(inputs: Path, template: str, script: str, law: str = laws.DEFAULT, beside: tuple[str, ...] = ()
                ) -> Path:
    """templates/TEMPLATE as inputs/SCRIPT, byte for byte, with the law's module as law.py (law.model
    `law`), shared.py, driver_files.py and contracts.py beside it, and the templates `beside` (which the
    driver imports) under their own names."""
    shutil.copyfile(TEMPLATES / template, inputs / script)
    for name in beside:
        shutil.copyfile(TEMPLATES / name, inputs / Path(name).name)
    shutil.copyfile(Path(laws.law_module(law).__file__), inputs / LAW)
    shutil.copyfile(Path(demcross.laws.shared.__file__), inputs / SHARED)
    shutil.copyfile(Path(driver_files.__file__), inputs / DRIVER_FILES)
    shutil.copyfile(Path(contracts.__file__), inputs / CONTRACTS)
    return inputs / script


def write_servo_path(job, count: int) -> Path:
    """inputs/servo_path.csv: the platens' travel demcross.laws.shared.platen_travel(k dt) for k = 0..count-1
    (column travel_m), what shared.ServoWalls moves the platens by k steps after the consolidation (the
    reference computes the same numbers itself)."""
    import numpy as np
    import pandas as pd

    from demcross.laws.shared import platen_travel

    ld = job.scenario.loading
    path = job.inputs / SERVO_PATH
    pd.DataFrame({"step": np.arange(count), "travel_m": platen_travel(np.arange(count) * job.dt, ld.motion,
                                                                     ld.acceleration, ld.velocity)}).to_csv(
        path, index=False, float_format="%.17g")
    return path


def write_params(inputs: Path, declaration: type, params: dict) -> Path:
    """inputs/params.json, holding exactly what `declaration` (a dataclass of templates/contracts.py) declares;
    infinite values must come as None (finite_or_null): NaN or inf is refused here rather than written as
    non-JSON. A key the declaration lacks, a declared key missing or a value of another type is a bug of
    the adapter: ValueError naming it, and nothing is written."""
    try:
        text = json.dumps(params, indent=2, allow_nan=False)
    except ValueError:
        bad = sorted(k for k, v in params.items() if isinstance(v, float) and not math.isfinite(v))
        raise InputError(f"engine parameters {bad} are not finite numbers") from None
    try:
        checked(declaration, json.loads(text), PARAMS)
    except ParamsError as e:
        raise ValueError(f"the adapter's {PARAMS} does not match its declaration: {e}") from None
    path = inputs / PARAMS
    path.write_text(text + "\n")
    return path
