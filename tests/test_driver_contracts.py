"""params.json, the contract between the YADE and ESyS-Particle adapters and their static drivers, is declared
once (templates/contracts.py) and read by the drivers through the copy of that declaration beside them.

* every key each adapter writes, under each law and load case, is declared, and every declared key is written;
* write_params refuses what its declaration does not say, before writing anything;
* each driver, under Debian's /usr/bin/python3 (the engines' interpreter), refuses a params.json with a key
  missing, mistyped or undeclared, naming it; the real engines stop on it too, naming it;
* YADE's series.csv columns have one declaration, which the driver's copy gives it.
"""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import typing
from pathlib import Path
from typing import Optional

import pytest
from helpers import prepared_job, write_scenario

from demcross.adapters import get_adapter
from demcross.adapters.base import TEMPLATES, Job
from demcross.adapters.drivers import write_params
from demcross.errors import InputError
from demcross.templates import contracts
from demcross.templates.driver_files import ParamsError, checked, null_is_infinite, read_declared

DEBIAN_PYTHON = Path("/usr/bin/python3")
R1, R2 = 0.002, 0.0015
PAIR = [{"x": 0.0, "y": 0.0, "z": 0.0, "r": R1}, {"x": R1 + R2, "y": 0.0, "z": 0.0, "r": R2}]
PAIR_BOND = [{"i": 0, "j": 1, "l0": R1 + R2}]
NOWICKI = {"bond_stiffness": 1000.0, "repulsion_stiffness": 700.0, "wall_stiffness": 1300.0,
           "break_compression": "none"}
PARALLEL_BOND = {"model": "parallel-bond", "bond_normal_stiffness": 2e13, "bond_shear_stiffness": 8e12,
                 "bond_tensile_strength": "none", "bond_cohesion": 1e6, "contact_normal_stiffness": 2e13,
                 "contact_shear_stiffness": 8e12, "friction": 0.5, "local_damping": 0.7}
LAWS = {"nowicki": NOWICKI, "parallel-bond": PARALLEL_BOND}
DECLARATIONS = {("yade", "nowicki"): contracts.YadeNowickiParams,
                ("yade", "parallel-bond"): contracts.YadeParallelBondParams,
                ("esys", "nowicki"): contracts.EsysNowickiParams,
                ("esys", "parallel-bond"): contracts.EsysParallelBondParams}
DRIVERS = {("yade", "nowicki"): "crush.py", ("yade", "parallel-bond"): "parallel_bond.py",
           ("esys", "nowicki"): "crush.py", ("esys", "parallel-bond"): "parallel_bond.py"}
# a load case per kind of boundary: platens, side walls, grips (each adds its own keys or values)
CASES = {"platens": {}, "confined": {"case": "confined"}, "tension": {"case": "tension"}}


def job_of(folder: Path, engine: str, law: str, case: str = "platens") -> Job:
    """The run's job, its inputs/ as the adapter writes them for the two-sphere pair."""
    dt = 1e-3 if law == "nowicki" else 1e-9
    loading = {"platen_gap": 1e-4, "acceleration": 0.3, **CASES[case]}
    sc = write_scenario(folder / "sc", PAIR, PAIR_BOND, name="contract", law=LAWS[law], loading=loading,
                        time={"dt": dt, "steps": 7}, output={"every": 3, "snapshots": [7]})
    adapter = get_adapter(engine)
    job = prepared_job(sc, folder / "run", adapter.default_profile(), adapter.parse_options)
    adapter.write_inputs(job)
    return job


def inputs_of(folder: Path, engine: str, law: str, case: str = "platens") -> Path:
    return job_of(folder, engine, law, case).inputs


def declared_keys(declaration) -> set[str]:
    return {f.name for f in dataclasses.fields(declaration)}


@pytest.mark.parametrize("case", sorted(CASES))
@pytest.mark.parametrize("engine, law", sorted(DECLARATIONS))
def test_every_key_an_adapter_writes_is_declared_and_every_declared_key_written(tmp_path, engine, law, case):
    inputs = inputs_of(tmp_path, engine, law, case)
    declaration = DECLARATIONS[engine, law]
    written = json.loads((inputs / "params.json").read_text())
    assert set(written) == declared_keys(declaration)
    hints = typing.get_type_hints(declaration)
    for name, kind in hints.items():  # nested objects: every key of each entry declared and written
        item = typing.get_args(kind)[0] if typing.get_origin(kind) is list else None
        if item is not None and dataclasses.is_dataclass(item):
            assert written[name], f"{name} is empty: nothing of {item.__name__} checked"
            for entry in written[name]:
                assert set(entry) == declared_keys(item), name
    if engine == "esys" and case == "tension":
        assert set(written["grips"]) == declared_keys(contracts.EsysGrips)
    # the driver's copy is the declaration itself
    assert (inputs / "contracts.py").read_bytes() == (TEMPLATES / "contracts.py").read_bytes()
    read = read_declared(inputs / "params.json", declaration)
    assert read["steps"] == 7 and isinstance(read["dt"], float)


def test_null_is_infinite_fields_read_as_infinity(tmp_path):
    read = read_declared(inputs_of(tmp_path, "yade", "nowicki") / "params.json", contracts.YadeNowickiParams)
    assert read["break_compression"] == float("inf") and read["break_tension"] == 1e-3
    read = read_declared(inputs_of(tmp_path / "pb", "yade", "parallel-bond") / "params.json",
                         contracts.YadeParallelBondParams)
    assert read["bond_tensile_strength"] == float("inf") and read["bond_cohesion"] == 1e6


@dataclasses.dataclass(frozen=True)
class Tiny:
    dt: float
    grid_spacing: float
    break_tension: Optional[float] = null_is_infinite()


def test_write_params_refuses_what_its_declaration_does_not_say_and_writes_nothing(tmp_path):
    good = {"dt": 1e-3, "grid_spacing": 2e-3, "break_tension": None}
    with pytest.raises(ValueError, match="key 'bogus' is not declared by Tiny"):
        write_params(tmp_path, Tiny, {**good, "bogus": 1.0})
    with pytest.raises(ValueError, match="key 'grid_spacing' is missing"):
        write_params(tmp_path, Tiny, {"dt": 1e-3, "break_tension": None})
    with pytest.raises(ValueError, match="'dt' is true, not a finite number"):
        write_params(tmp_path, Tiny, {**good, "dt": True})
    with pytest.raises(InputError, match="grid_spacing"):
        write_params(tmp_path, Tiny, {**good, "grid_spacing": float("inf")})
    assert not (tmp_path / "params.json").exists()
    write_params(tmp_path, Tiny, good)
    assert read_declared(tmp_path / "params.json", Tiny) == {**good, "break_tension": float("inf")}


@pytest.mark.parametrize("value, why", [("7", "'steps' is \"7\", not an integer"),
                                        (7.5, "'steps' is 7.5, not an integer"),
                                        (True, "'steps' is true, not an integer")])
def test_a_mistyped_value_is_named_with_its_value(tmp_path, value, why):
    path = inputs_of(tmp_path, "esys", "nowicki") / "params.json"
    data = json.loads(path.read_text())
    path.write_text(json.dumps({**data, "steps": value}))
    with pytest.raises(ParamsError) as e:
        read_declared(path, contracts.EsysNowickiParams)
    assert why in str(e.value)
    data["classes"][0]["tag"] = 1.5
    with pytest.raises(ParamsError, match=r"'classes'\[0\]: 'tag' is 1.5, not an integer"):
        checked(contracts.EsysNowickiParams, data, "params.json")


# ----------------------------------------------------------------------------- the drivers themselves

# (what is done to params.json, what the driver must say): a key missing, mistyped, undeclared, nested
DAMAGES = {
    "missing": (lambda p: p.pop("dt"), "key 'dt' is missing"),
    "mistyped": (lambda p: p.update(steps="seven"), "'steps' is \"seven\", not an integer"),
    "undeclared": (lambda p: p.update(dtt=1e-3), "key 'dtt' is not declared"),
    "nested": (lambda p: p.update(snapshots=[7, None]), "'snapshots'[1] is null, not an integer"),
}
READ = "import sys; sys.path.insert(0, 'inputs'); import {module} as driver; driver.read_inputs('inputs')"


def damaged(inputs: Path, damage: str) -> None:
    path = inputs / "params.json"
    params = json.loads(path.read_text())
    DAMAGES[damage][0](params)
    path.write_text(json.dumps(params))


@pytest.mark.parametrize("damage", sorted(DAMAGES))
@pytest.mark.parametrize("engine, law", sorted(DECLARATIONS))
def test_each_driver_on_debian_python_refuses_a_damaged_params_json_naming_the_key(tmp_path, engine, law, damage):
    if not DEBIAN_PYTHON.is_file():
        pytest.skip("Debian's /usr/bin/python3 (the engines' interpreter) is not on this machine")
    inputs = inputs_of(tmp_path, engine, law)
    module = DRIVERS[engine, law].removesuffix(".py")
    intact = subprocess.run([str(DEBIAN_PYTHON), "-c", READ.format(module=module)], cwd=inputs.parent,
                            capture_output=True, text=True, timeout=120)
    assert intact.returncode == 0, intact.stderr
    damaged(inputs, damage)
    proc = subprocess.run([str(DEBIAN_PYTHON), "-c", READ.format(module=module)], cwd=inputs.parent,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode != 0
    assert "ParamsError: params.json: " + DAMAGES[damage][1] in proc.stderr, proc.stderr


def engine_on_damaged_params(tmp_path: Path, engine: str) -> subprocess.CompletedProcess:
    job = job_of(tmp_path, engine, "nowicki")
    damaged(job.inputs, "missing")
    argv, env = get_adapter(engine).command(job)
    return subprocess.run(argv, cwd=job.inputs.parent, env={**os.environ, **env}, stdin=subprocess.DEVNULL,
                          capture_output=True, text=True, timeout=300)


@pytest.mark.engine("yade")
def test_yade_stops_on_a_params_json_without_a_declared_key_naming_it(tmp_path):
    proc = engine_on_damaged_params(tmp_path, "yade")
    assert proc.returncode != 0
    assert "key 'dt' is missing" in proc.stdout + proc.stderr


@pytest.mark.engine("esys")
def test_esys_stops_on_a_params_json_without_a_declared_key_naming_it(tmp_path):
    proc = engine_on_damaged_params(tmp_path, "esys")
    assert proc.returncode != 0
    assert "key 'dt' is missing" in proc.stdout + proc.stderr


def test_yade_series_columns_have_one_declaration():
    """adapters/yade.py and the drivers take series.csv's columns from contracts.py; neither restates them."""
    from demcross.adapters import yade

    assert yade.SERIES_COLUMNS is contracts.YADE_SERIES_COLUMNS
    assert yade.PB_SERIES_COLUMNS is contracts.YADE_PB_SERIES_COLUMNS
    for path in (TEMPLATES / "yade" / "crush.py", TEMPLATES / "yade" / "parallel_bond.py",
                 Path(yade.__file__)):
        assert '"bonds_broken_tension"' not in path.read_text(), f"{path.name} restates series.csv's columns"
