"""The engine drivers are static files that read data (issue 11), and no scenario string reaches an
engine's input as code (issue 12).

* templates/yade/crush.py and templates/esys/crush.py parse as they stand, are copied unchanged into a
  run's inputs/, and take every number from inputs/params.json, which holds numbers and flags only;
* their pure parts run on Debian's /usr/bin/python3 without the engines (tests/driver_checks.py);
* hostile scenario names and specimen paths run normally on every engine and execute nothing;
* the LIGGGHTS deck holds numbers only, its run segments come from run_segments, and fix platens
  follows inputs/platen_path.csv, the platen path every engine is given.
"""

from __future__ import annotations

import ast
import dataclasses
import json
import math
import re
import shutil
import subprocess
from pathlib import Path
from typing import Optional

import numpy as np
import pandas as pd
import pytest
from driver_checks import CHECKS
from helpers import demcross, prepared_job, run_ok, write_scenario

from demcross.laws import nowicki as demcross_law
from demcross.adapters import get_adapter
from demcross.adapters.base import TEMPLATES, Job, Profile
from demcross.adapters.liggghts import GAUGE_COLUMN, SIDE_POSITION_COLUMNS, THERMO_COLUMNS, run_segments
from demcross.templates.driver_files import null_is_infinite

DRIVERS = {"yade": TEMPLATES / "yade" / "crush.py", "esys": TEMPLATES / "esys" / "crush.py"}
DEBIAN_PYTHON = Path("/usr/bin/python3")
ENGINES = ["reference", "liggghts", "yade", "esys", "lammps"]
PLACEHOLDER = re.compile(r"\$\{?[A-Za-z_]")

HOSTILE_NAMES = {
    "triple-quote": 'x"""; import os; os.system("touch pwned") #',
    "python-newline": 'x\nimport os; os.system("touch pwned")\n#',
    "deck-newline": "x\nshell touch pwned\n#",
}
# quotes of both kinds, $ expansions of the shell, Python's string.Template and LAMMPS, and a newline
HOSTILE_FOLDER = "spec \"dq\" 'sq' $HOME ${pwned} $(touch pwned)\nshell touch pwned\n#"

# Two spheres touching, bonded at their initial distance (ESyS takes that as rest length).
R1, R2 = 0.002, 0.0015
PAIR = [{"x": 0.0, "y": 0.0, "z": 0.0, "r": R1}, {"x": R1 + R2, "y": 0.0, "z": 0.0, "r": R2}]
PAIR_BOND = [{"i": 0, "j": 1, "l0": R1 + R2}]
LAW = {"bond_stiffness": 1000.0, "repulsion_stiffness": 700.0, "wall_stiffness": 1300.0}
TINY = dict(loading={"platen_gap": 1e-4, "acceleration": 0.3}, time={"dt": 1e-3, "steps": 7},
            output={"every": 3, "snapshots": [7]})


def make_job(folder: Path, engine: str, name: str = "tiny", law: dict | None = None) -> Job:
    sc_path = write_scenario(folder / "sc", PAIR, PAIR_BOND, name=name, law={**LAW, **(law or {})}, **TINY)
    return prepared_job(sc_path, folder / "run", Profile(), get_adapter(engine).parse_options)


def strings_in(value) -> list[str]:
    if isinstance(value, str):
        return [value]
    if isinstance(value, dict):
        return [s for v in value.values() for s in strings_in(v)]
    if isinstance(value, list):
        return [s for v in value for s in strings_in(v)]
    return []


# ----------------------------------------------------------------------------- static drivers


@pytest.mark.parametrize("engine", sorted(DRIVERS))
def test_driver_parses_as_it_stands_in_the_repository(engine):
    for path in (DRIVERS[engine], TEMPLATES / "driver_files.py", TEMPLATES / "contracts.py"):
        text = path.read_text()
        tree = ast.parse(text, filename=str(path))
        assert not PLACEHOLDER.search(text), f"{path} has a $placeholder"
        names = {n.name for n in tree.body if isinstance(n, ast.FunctionDef)}
        assert path.name != "crush.py" or "main" in names


@pytest.mark.parametrize("engine", sorted(DRIVERS))
def test_write_inputs_copies_the_driver_and_writes_numbers_only(tmp_path, engine):
    job = make_job(tmp_path, engine, name=HOSTILE_NAMES["triple-quote"], law={"break_compression": "none"})
    get_adapter(engine).write_inputs(job)
    assert (job.inputs / "crush.py").read_bytes() == DRIVERS[engine].read_bytes()
    assert (job.inputs / "law.py").read_bytes() == Path(demcross_law.__file__).read_bytes()
    assert (job.inputs / "driver_files.py").read_bytes() == (TEMPLATES / "driver_files.py").read_bytes()
    assert (job.inputs / "contracts.py").read_bytes() == (TEMPLATES / "contracts.py").read_bytes()
    text = (job.inputs / "params.json").read_text()
    params = json.loads(text, parse_constant=lambda c: pytest.fail(f"params.json holds {c}"))
    assert strings_in(params) == [], "params.json holds numbers, flags and lists of them only"
    assert params["dt"] == 1e-3 and params["steps"] == 7
    for path in job.inputs.iterdir():
        assert b"pwned" not in path.read_bytes(), f"the scenario name reached inputs/{path.name}"


def debian_python_or_skip():
    if not DEBIAN_PYTHON.is_file():
        pytest.skip("Debian's /usr/bin/python3 (the engines' interpreter) is not on this machine")
    return str(DEBIAN_PYTHON)


@pytest.fixture(scope="module")
def driver_inputs(tmp_path_factory):
    """Each driver's inputs/ as its adapter writes them (break_compression "none"; ESyS's break_tension
    "none" too, so that its bond group's break ratio is null)."""
    out = {}
    for engine, law in (("yade", {"break_compression": "none"}),
                        ("esys", {"break_compression": "none", "break_tension": "none"})):
        job = make_job(tmp_path_factory.mktemp(engine), engine, law=law)
        get_adapter(engine).write_inputs(job)
        out[engine] = job.inputs
    return out


@pytest.mark.parametrize("engine, check", [(e, c.__name__) for e, checks in CHECKS.items() for c in checks])
def test_pure_parts_on_debian_python_without_the_engine(driver_inputs, engine, check):
    python = debian_python_or_skip()
    script = Path(__file__).with_name("driver_checks.py")
    proc = subprocess.run([python, str(script), engine, str(driver_inputs[engine]), check],
                          capture_output=True, text=True, timeout=120, cwd=driver_inputs[engine].parent)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert proc.stdout.strip() == f"ok {check}"


# ----------------------------------------------------------------------------- LIGGGHTS deck

# the parallel-bond law on the tiny pair (its fields without defaults)
PARALLEL_BOND_LAW = {"model": "parallel-bond", "bond_normal_stiffness": 1000.0, "bond_shear_stiffness": 800.0,
                     "bond_tensile_strength": 5.0, "bond_cohesion": "none", "contact_normal_stiffness": 700.0,
                     "contact_shear_stiffness": 600.0, "wall_stiffness": 1300.0}


def test_run_segments_cut_the_run_at_each_snapshot():
    assert run_segments(10, []) == [(10, None)]
    assert run_segments(10, [3]) == [(3, 3), (7, None)]
    assert run_segments(10, [10, 0, 5, 5]) == [(0, 0), (5, 5), (5, 10)]
    assert sum(length for length, _ in run_segments(400, [0, 100, 400])) == 400


@pytest.mark.parametrize("law, deck", [({}, "deck.in"), (PARALLEL_BOND_LAW, "parallel_bond.in")])
def test_deck_is_its_template_reading_numbers_only(tmp_path, law, deck):
    """The deck is the law's template byte for byte; inputs/parameters.txt holds one number (or the word
    none) a line, named as the deck's `variable NAME string ${p}` lines read them, in their order."""
    sc_path = write_scenario(tmp_path / "sc", PAIR, PAIR_BOND, name=HOSTILE_NAMES["deck-newline"], law=law or LAW,
                             **TINY)
    job = prepared_job(sc_path, tmp_path / "run", Profile(), get_adapter("liggghts").parse_options)
    get_adapter("liggghts").write_inputs(job)
    template = (TEMPLATES / "liggghts" / deck).read_bytes()
    assert (job.inputs / "deck.in").read_bytes() == template
    read = re.findall(r"^variable +(\w+) string \$\{p\}$", template.decode(), re.M)
    lines = (job.inputs / "parameters.txt").read_text().splitlines()
    written = [line.split("#", 1)[1].split(":")[0].strip() for line in lines]
    assert written == read, "parameters.txt is written in the order the deck reads it"
    values = dict(zip(written, (line.split()[0] for line in lines)))
    for name, value in values.items():
        assert value == "none" or math.isfinite(float(value)), f"{name} = {value!r}"
    assert values["dt"] == "0.001" and values["every"] == "3"
    assert values["wall_stiffness" if not law else "wall_kn"] == "1300.0"
    assert (job.inputs / "run_lengths.txt").read_text() == "7\n" and (job.inputs / "run_snapshots.txt").read_text() == "7\n"
    heights = np.fromfile(job.inputs / "platen_path.bin", dtype=np.float64).reshape(-1, 2)
    assert len(heights) == 8, "forces at steps 0..steps use rows 0..steps"
    # the same numbers, bit for bit, as the platen path the YADE and ESyS drivers read
    job.write_platen_path(tmp_path / "platen_path.csv", 8)
    csv = pd.read_csv(tmp_path / "platen_path.csv")
    assert (heights[:, 0] == csv["bottom_z"].to_numpy()).all() and (heights[:, 1] == csv["top_z"].to_numpy()).all()
    for path in job.inputs.iterdir():
        assert b"pwned" not in path.read_bytes(), f"the scenario name reached inputs/{path.name}"


@pytest.mark.engine("liggghts")
def test_fix_platens_follows_the_platen_path_file(tmp_path):
    """The platens are where inputs/platen_path.bin says, bit for bit: edited, the rerun follows it; too
    short or malformed, LIGGGHTS stops naming the file."""
    sc = write_scenario(tmp_path / "sc", PAIR, PAIR_BOND, law=LAW, **TINY)
    run = tmp_path / "run"
    df = run_ok(sc, "liggghts", run)
    heights = np.fromfile(run / "inputs" / "platen_path.bin", dtype=np.float64).reshape(-1, 2)
    steps = df["step"].to_numpy()
    assert (df["platen_gap_m"].to_numpy() == (heights[steps, 1] - heights[steps, 0])).all()
    reference = run_ok(sc, "reference", tmp_path / "reference")
    assert (df["platen_gap_m"].to_numpy() == reference["platen_gap_m"].to_numpy()).all()

    def rerun(path_rows: np.ndarray | bytes) -> tuple[subprocess.CompletedProcess, str]:
        target = copy / "inputs" / "platen_path.bin"
        target.write_bytes(path_rows if isinstance(path_rows, bytes) else path_rows.astype(np.float64).tobytes())
        proc = subprocess.run(["sh", "inputs/rerun.sh"], cwd=copy, capture_output=True, text=True, errors="replace",
                              timeout=120)
        return proc, proc.stdout + proc.stderr + (copy / "raw" / "log.liggghts").read_text(errors="replace")

    adapter = get_adapter("liggghts")
    copy = tmp_path / "copy"
    shutil.copytree(run, copy)
    moved = heights.copy()
    moved[:, 0] -= 1e-3 * np.arange(len(moved))
    proc, log = rerun(moved)
    assert proc.returncode == 0, log
    thermo = adapter.read_thermo(copy / "raw" / "log.liggghts", THERMO_COLUMNS + SIDE_POSITION_COLUMNS + [GAUGE_COLUMN]).set_index("step")
    assert (thermo["bottom_z"].loc[steps].to_numpy() == moved[steps, 0]).all()
    assert (thermo["top_z"].loc[steps].to_numpy() == heights[steps, 1]).all()

    proc, log = rerun(heights[:4])
    assert proc.returncode != 0 and "beyond the last step of its platen path file" in log
    proc, log = rerun(heights.tobytes()[:-3])
    assert proc.returncode != 0 and "is not pairs of doubles" in log


# ----------------------------------------------------------------------------- hostile strings, every engine


def assert_nothing_ran(root: Path, run: Path):
    touched = [p for p in root.rglob("*pwned*") if p.name == "pwned"]
    assert touched == [], f"a scenario string was executed: {touched}"
    for path in (run / "inputs").rglob("*"):
        if path.is_file():
            assert b"touch pwned" not in path.read_bytes(), f"a scenario string reached {path.relative_to(run)}"


@pytest.mark.parametrize("engine", [pytest.param(e, marks=pytest.mark.engine(e)) for e in ENGINES])
@pytest.mark.parametrize("case", sorted(HOSTILE_NAMES))
def test_hostile_scenario_name_runs_and_executes_nothing(tmp_path, engine, case):
    name = HOSTILE_NAMES[case]
    sc = write_scenario(tmp_path / "sc", PAIR, PAIR_BOND, name=name, law=LAW, **TINY)
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    run = tmp_path / "run"
    proc = demcross("run", sc, "--engine", engine, "--out", run, "--quiet", cwd=cwd)
    assert proc.returncode == 0, proc.stderr
    assert json.loads((run / "run.json").read_text())["scenario"]["name"] == name
    assert len(pd.read_parquet(run / "dataset.parquet")) == 4
    assert_nothing_ran(tmp_path, run)


@pytest.mark.parametrize("engine", [pytest.param(e, marks=pytest.mark.engine(e)) for e in ENGINES])
def test_hostile_specimen_path_runs_and_executes_nothing(tmp_path, engine):
    folder = tmp_path / HOSTILE_FOLDER
    sc = write_scenario(folder, PAIR, PAIR_BOND, law=LAW, **TINY)
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    run = tmp_path / "run"
    proc = demcross("run", sc, "--engine", engine, "--out", run, "--quiet", cwd=cwd)
    assert proc.returncode == 0, proc.stderr
    meta = json.loads((run / "run.json").read_text())
    assert HOSTILE_FOLDER in json.dumps(meta["scenario"], ensure_ascii=False) or HOSTILE_FOLDER in str(
        meta["scenario_source"])
    assert len(pd.read_parquet(run / "dataset.parquet")) == 4
    assert_nothing_ran(tmp_path, run)


@dataclasses.dataclass(frozen=True)
class TinyParams:
    dt: float
    grid_spacing: float
    break_tension: Optional[float] = null_is_infinite()


def test_params_json_refuses_what_json_cannot_hold(tmp_path):
    from demcross.adapters.drivers import finite_or_null, write_params
    from demcross.errors import InputError

    with pytest.raises(InputError, match="grid_spacing"):
        write_params(tmp_path, TinyParams, {"dt": 1e-3, "grid_spacing": float("inf"), "break_tension": None})
    with pytest.raises(InputError, match="dt"):
        write_params(tmp_path, TinyParams, {"dt": float("nan"), "grid_spacing": 1.0, "break_tension": None})
    assert not (tmp_path / "params.json").exists()
    write_params(tmp_path, TinyParams, {"break_tension": finite_or_null(float("inf")), "dt": finite_or_null(1e-3),
                                        "grid_spacing": 1.0})
    assert json.loads((tmp_path / "params.json").read_text()) == {"break_tension": None, "dt": 1e-3,
                                                                  "grid_spacing": 1.0}


# ----------------------------------------------------------------------------- the parallel bond's drivers

PB_DRIVERS = {"yade": TEMPLATES / "yade" / "parallel_bond.py", "esys": TEMPLATES / "esys" / "parallel_bond.py"}
PB_LAW = {"model": "parallel-bond", "bond_normal_stiffness": 2e13, "bond_shear_stiffness": 8e12,
          "bond_tensile_strength": "none", "bond_cohesion": 1e6, "contact_normal_stiffness": 2e13,
          "contact_shear_stiffness": 8e12, "friction": 0.5, "local_damping": 0.7}


@pytest.mark.parametrize("engine", sorted(PB_DRIVERS))
def test_parallel_bond_driver_is_copied_with_crush_beside_it_and_reads_numbers_only(tmp_path, engine):
    """Each engine's parallel-bond driver parses as it stands, runs on crush.py (copied beside it, unchanged)
    and the parallel bond's law.py, and its params.json holds numbers, flags and lists only."""
    path = PB_DRIVERS[engine]
    assert not PLACEHOLDER.search(path.read_text())
    ast.parse(path.read_text(), filename=str(path))
    sc = write_scenario(tmp_path / "sc", PAIR, PAIR_BOND, name=HOSTILE_NAMES["python-newline"], law=PB_LAW,
                        time={"dt": 1e-9, "steps": 7}, output={"every": 3, "snapshots": [7]})
    adapter = get_adapter(engine)
    job = prepared_job(sc, tmp_path / "run", adapter.default_profile(), adapter.parse_options)
    adapter.write_inputs(job)
    assert (job.inputs / "parallel_bond.py").read_bytes() == path.read_bytes()
    assert (job.inputs / "crush.py").read_bytes() == DRIVERS[engine].read_bytes()
    from demcross.laws import parallel_bond

    assert (job.inputs / "law.py").read_bytes() == Path(parallel_bond.__file__).read_bytes()
    params = json.loads((job.inputs / "params.json").read_text(),
                        parse_constant=lambda c: pytest.fail(f"params.json holds {c}"))
    assert strings_in(params) == []
    argv, _ = get_adapter(engine).command(job)
    assert "inputs/parallel_bond.py" in argv
    for file in job.inputs.iterdir():
        assert b"pwned" not in file.read_bytes(), f"the scenario name reached inputs/{file.name}"
