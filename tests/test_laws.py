"""The laws as modules (demcross/laws/): law.model in the scenario, each law's fields validated, adapters
refusing the laws they do not declare, each law's fidelity parts, the reference's series by name."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from demcross import dataset, laws
from demcross.adapters import engine_names, get_adapter
from demcross.scenario import NowickiLaw, ParallelBondLaw, load_scenario, validate
from helpers import demcross, demcross_in_process, write_scenario

refused = demcross_in_process

PB = {"model": "parallel-bond", "bond_normal_stiffness": 2e13, "bond_shear_stiffness": 8e12,
      "bond_tensile_strength": 1e8, "bond_cohesion": 1e8, "contact_normal_stiffness": 2e13,
      "contact_shear_stiffness": 8e12}


def scenario_with(law: dict):
    return validate({"name": "x", "specimen": {"generator": "esys-random-box"}, "law": law})


def assert_refused(proc, words):
    assert proc.returncode == 2, f"exit {proc.returncode}\n{proc.stdout}\n{proc.stderr}"
    assert "Traceback" not in proc.stderr
    for word in words:
        assert word in proc.stderr, f"{word!r} not in: {proc.stderr}"


def test_the_default_law_is_nowicki_with_todays_fields():
    sc = load_scenario("paper-literal")
    assert isinstance(sc.law, NowickiLaw) and sc.law.model == "nowicki"
    assert sc.law.model_dump()["model"] == "nowicki"
    assert laws.of(sc) is laws.law_module("nowicki")


def test_the_parallel_bond_fields_take_their_defaults_and_none():
    law = scenario_with({**PB, "bond_cohesion": "none"}).law
    assert isinstance(law, ParallelBondLaw)
    assert (law.bond_radius_ratio, law.bond_friction_angle, law.friction, law.wall_friction, law.local_damping) == \
        (1.0, 0.0, 0.0, 0.0, 0.0)
    assert law.strength("cohesion") == np.inf and law.strength("tensile") == 1e8
    # no wall shear stiffness given: the contacts' ratio times the wall stiffness
    assert law.wall_shear == pytest.approx(law.wall_stiffness * 8e12 / 2e13, rel=1e-15)


@pytest.mark.parametrize("field", ["bond_normal_stiffness", "bond_shear_stiffness", "bond_tensile_strength",
                                   "bond_cohesion", "contact_normal_stiffness", "contact_shear_stiffness"])
def test_each_required_parallel_bond_field_is_named_when_missing(field):
    from demcross.errors import InputError

    with pytest.raises(InputError, match=f"law.{field}: missing"):
        scenario_with({k: v for k, v in PB.items() if k != field})


@pytest.mark.parametrize("override,words", [
    ('law.model="coulomb"', ["law.model", "coulomb", "nowicki", "parallel-bond"]),
    ("law.bond_cohesion=1e6", ["law.bond_cohesion", "parallel-bond", "nowicki"]),
    ("law.local_damping=1.0", ["law.local_damping", "[0, 1)"]),
    ("law.bond_radius_ratio=1.5", ["law.bond_radius_ratio", "(0, 1]"]),
    ("law.bond_friction_angle=90", ["law.bond_friction_angle", "[0, 90)"]),
    ("law.friction=-0.1", ["law.friction", ">= 0"]),
    ('law.bond_tensile_strength="never"', ["law.bond_tensile_strength", "never"]),
    ("law.bond_stiffness=1e3", ["law.bond_stiffness", "a field of law.model = 'nowicki'"]),
], ids=["unknown-law", "other-laws-field", "damping-one", "ratio", "angle", "friction", "strength-word",
        "nowicki-field"])
def test_bad_law_fields_exit_2_naming_them(tmp_path, override, words):
    preset = "paper-literal" if "cohesion" in override or "coulomb" in override else "pbm-smoke"
    assert_refused(refused("run", preset, "--out", tmp_path / "r", "--set", override), words)


@pytest.mark.parametrize("engine", [e for e in engine_names() if "parallel-bond" not in get_adapter(e).laws])
def test_an_engine_refuses_a_law_it_does_not_declare(tmp_path, engine):
    proc = refused("run", "pbm-smoke", "--engine", engine, "--out", tmp_path / "r")
    assert_refused(proc, ["law.model = 'parallel-bond'", f"the {engine} engine", "bond shear", "it runs: nowicki"])
    assert not (tmp_path / "r").exists()


def test_every_adapter_declares_laws_that_exist():
    for engine in engine_names():
        declared = get_adapter(engine).laws
        assert declared and set(declared) <= set(laws.LAWS), engine


def test_each_law_module_declares_its_parts_and_break_modes():
    for model in laws.LAWS:
        module = laws.law_module(model)
        assert module.NAME == model and module.PARTS
        assert set(module.BREAK_MODES) <= {"tension", "compression", "shear"}
        assert all(f"bonds_broken_{mode}" in dataset.COLUMNS for mode in module.BREAK_MODES)
        assert load_scenario(module.EXAMPLE).law.model == model


def test_the_fidelity_table_lists_the_scenarios_laws_parts():
    nowicki, pb = load_scenario("paper-literal"), load_scenario("pbm-smoke")
    for engine in engine_names():
        adapter = get_adapter(engine)
        for sc in (nowicki, pb):
            table = adapter.fidelity_table(sc)
            assert [row["part"] for row in table] == list(laws.of(sc).PARTS), (engine, sc.law.model)
            if sc.law.model not in adapter.laws:
                assert {row["level"] for row in table} == {"unsupported"}


@pytest.mark.parametrize("model", list(laws.LAWS))
def test_docs_laws_md_tables_each_adapters_level_per_part(model):
    """docs/laws.md's part-by-engine table is what the adapters declare (regenerate it with
    laws.level_table after changing a fidelity row's level)."""
    from pathlib import Path

    doc = (Path(__file__).resolve().parent.parent / "docs" / "laws.md").read_text()
    table = laws.level_table(model, [get_adapter(e) for e in engine_names()])
    assert table in doc, f"docs/laws.md's {model} table is not the adapters':\n{table}"
    assert "| `bond_shear` | exact |" in laws.level_table("parallel-bond", [get_adapter("reference")])


def test_demcross_engines_lists_each_laws_parts_per_engine():
    proc = demcross("engines", "--json")
    assert proc.returncode == 0, proc.stderr
    for engine in json.loads(proc.stdout):
        assert list(engine["laws"]) == list(laws.LAWS)
        for model, rows in engine["laws"].items():
            assert [r["part"] for r in rows] == list(laws.law_module(model).PARTS)
        assert engine["fidelity"] == engine["laws"]["nowicki"]
    text = demcross("engines").stdout
    assert "law parallel-bond" in text and "bond_shear" in text


def test_rotational_energy_is_zero_under_nowicki_and_shear_breaks_null(tmp_path):
    from helpers import run_ok

    df = run_ok("smoke", "reference", tmp_path / "r", "--set", "time.steps=20", "--set", "output.snapshots=[]")
    assert (df["rotational_kinetic_energy_J"] == 0.0).all()
    assert df["bonds_broken_shear"].isna().all()


# ----------------------------------------------------------------------------- the reference's series by name


def test_the_reference_reads_its_series_by_name_whatever_the_order(tmp_path):
    """A declared column the solver does not write is null, the order of the columns does not matter,
    and a column that is neither declared nor the reference's own is refused (naming it)."""
    from demcross.adapters.base import Job, Profile
    from demcross.errors import EngineFailure
    from demcross.scenario import load_scenario
    from demcross.specimen import build_specimen

    sc = load_scenario("smoke", ["time.steps=1", "output.snapshots=[]"])
    job = Job(scenario=sc, specimen=build_specimen(sc), run_dir=tmp_path, profile=Profile(), platen_z0=(0.0, 1.0))
    job.raw.mkdir(parents=True)
    rows = pd.DataFrame({"potential_energy_J": [0.0, 1.0], "time_s": [0.0, 1e-3], "step": [0, 1],
                         "top_force_N": [0.0, 2.0], "bottom_force_N": [0.0, 2.0], "platen_gap_m": [1.0, 0.9]})
    rows.to_csv(job.raw / "series.csv", index=False)
    (job.raw / "breaks.txt").write_text("step i j mode x y z bond\n")  # the solver's break log: no break
    adapter = get_adapter("reference")
    table = adapter.read_outputs(job).dataset
    assert table["top_force_N"].tolist() == [0.0, 2.0]
    assert table["bonds_broken_shear"].isna().all() and table["kinetic_energy_J"].isna().all()
    assert table["reference.potential_energy_J"].tolist() == [0.0, 1.0]
    rows.assign(frobnication=1.0).to_csv(job.raw / "series.csv", index=False)
    with pytest.raises(EngineFailure, match="frobnication"):
        adapter.read_outputs(job)
    rows.drop(columns="top_force_N").to_csv(job.raw / "series.csv", index=False)
    with pytest.raises(EngineFailure, match="top_force_N"):
        adapter.read_outputs(job)


# ----------------------------------------------------------------------------- specimen angular velocities


TWO = [{"x": 0.0, "y": 0.0, "z": 0.0, "r": 0.001}, {"x": 0.00205, "y": 0.0, "z": 0.0, "r": 0.001}]


def test_specimen_files_carry_angular_velocities(tmp_path):
    from demcross.specimen import build_specimen, read_specimen_folder

    spun = [{**p, "wx": 1.0 * k, "wy": 0.0, "wz": -2.0} for k, p in enumerate(TWO)]
    path = write_scenario(tmp_path, spun, law=PB)
    sp = build_specimen(load_scenario(path))
    np.testing.assert_array_equal(sp.angular_velocities, [[0.0, 0.0, -2.0], [1.0, 0.0, -2.0]])
    np.testing.assert_array_equal(sp.velocities, np.zeros((2, 3)))
    sp.write_csv(tmp_path / "inputs")
    back = read_specimen_folder(tmp_path / "inputs")
    np.testing.assert_array_equal(back.angular_velocities, sp.angular_velocities)
    assert back.hash == sp.hash
    still = build_specimen(load_scenario(write_scenario(tmp_path / "still", TWO, law=PB)))
    assert still.angular_velocities is None and still.hash != sp.hash


def test_angular_velocities_are_refused_where_spheres_do_not_rotate(tmp_path):
    spun = [{**p, "wx": 0.0, "wy": 0.0, "wz": 3.0} for p in TWO]
    assert_refused(refused("run", write_scenario(tmp_path, spun), "--out", tmp_path / "r"),
                   ["wx,wy,wz", "law.model = 'nowicki'", "do not rotate"])
    half = [{**p, "wx": 0.0} for p in TWO]
    from demcross.errors import InputError
    from demcross.specimen import build_specimen

    with pytest.raises(InputError, match="wx,wy,wz"):
        build_specimen(load_scenario(write_scenario(tmp_path / "half", half, law=PB)))
