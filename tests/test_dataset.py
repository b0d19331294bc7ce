"""The dataset schema (demcross/dataset.py): declared once, extras kept, nulls where an engine cannot tell."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from demcross import dataset
from demcross.validation.milestones import PENETRATION_COLUMN, evaluate_run, max_penetration_ratio
from helpers import run_ok, run_once, write_scenario

README = Path(__file__).resolve().parent.parent / "README.md"


def _rows(n=3):
    return dict(step=range(n), time_s=np.arange(n) * 1e-3, top_force_N=np.zeros(n), bottom_force_N=np.zeros(n),
                platen_gap_m=np.full(n, 0.05))


def test_readme_table_is_the_schema():
    assert dataset.markdown_table() in README.read_text()
    assert list(dataset.COLUMNS) == [c.name for c in dataset.SCHEMA] == dataset.names()
    assert set(dataset.NULLABLE) == {"bonds_intact", "bonds_broken_tension", "bonds_broken_compression",
                                     "bonds_broken_shear", "kinetic_energy_J", "rotational_kinetic_energy_J",
                                     "side_force_N", "side_force_x_N", "side_force_y_N",
                                     "side_gap_x_m", "side_gap_y_m", "radial_strain",
                                     "fragments", "largest_fragment_mass_fraction"}


def test_a_left_out_nullable_column_is_null_and_a_missing_required_one_is_refused():
    df = dataset.table("x", **_rows(), bonds_intact=[3, 3, 2])
    assert list(df.columns) == dataset.names()
    assert df["bonds_broken_compression"].isna().all() and str(df["bonds_broken_compression"].dtype) == "Int64"
    assert df["kinetic_energy_J"].isna().all()
    rows = _rows()
    del rows["platen_gap_m"]
    with pytest.raises(ValueError, match="platen_gap_m"):
        dataset.table("x", **rows)


def test_an_unknown_column_name_is_refused_not_dropped():
    with pytest.raises(ValueError, match="bonds_intakt"):
        dataset.table("x", **_rows(), bonds_intakt=[1, 1, 1])
    df = pd.DataFrame({**_rows(), "stray": [1, 2, 3]})
    with pytest.raises(ValueError, match="stray"):
        dataset.normalise(df)


def test_extra_columns_are_namespaced_and_kept_through_normalise():
    df = dataset.table("liggghts", **_rows(), extra={"top_platen_z_m": [0.1, 0.2, 0.3]})
    again = dataset.normalise(df)
    assert list(again.columns) == dataset.names() + ["liggghts.top_platen_z_m"]
    assert again["liggghts.top_platen_z_m"].tolist() == [0.1, 0.2, 0.3]
    assert dataset.extra_columns(again, "liggghts") == ["liggghts.top_platen_z_m"]
    assert dataset.extra_columns(again, "esys") == []
    with pytest.raises(ValueError, match="ENGINE.QUANTITY"):
        dataset.extra_name("reference", "not a name")


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory):
    return run_once(tmp_path_factory, "smoke")


def test_the_reference_keeps_its_own_quantities_as_extra_columns(smoke_run):
    out, df = smoke_run
    series = pd.read_csv(out / "raw" / "series.csv")
    assert dataset.extra_columns(df) == ["reference.potential_energy_J", "reference.max_platen_penetration_ratio"]
    np.testing.assert_array_equal(df["reference.potential_energy_J"], series["potential_energy_J"])
    np.testing.assert_array_equal(df[PENETRATION_COLUMN], series["max_platen_penetration_ratio"])
    assert pd.read_csv(out / "dataset.csv").columns.tolist() == df.columns.tolist()


def test_validation_reads_only_the_dataset_and_run_json(smoke_run, tmp_path):
    out, df = smoke_run
    copy = tmp_path / "run"
    shutil.copytree(out, copy)
    shutil.rmtree(copy / "raw")
    shutil.rmtree(copy / "inputs")
    ratio = max_penetration_ratio(copy)
    assert ratio is not None and ratio == float(df[PENETRATION_COLUMN].max()) > 0
    assert evaluate_run(copy)["max_penetration_ratio"] == ratio


@pytest.mark.engine("esys")
def test_an_esys_dataset_has_null_compression_breaks(tmp_path):
    """ESyS bonds cannot break in compression: the column is null, not a count of 0."""
    particles = [{"x": 0.0, "y": 0.0, "z": 0.0, "r": 0.001}, {"x": 0.002, "y": 0.0, "z": 0.0, "r": 0.001}]
    sc = write_scenario(tmp_path / "sc", particles, [{"i": 0, "j": 1}], law={"break_compression": "none"},
                        time={"dt": 0.001, "steps": 5}, engines={"esys": {"platens": False}})
    df = run_ok(sc, "esys", tmp_path / "esys")
    assert str(df["bonds_broken_compression"].dtype) == "Int64"
    assert df["bonds_broken_compression"].isna().all()
    assert (df["bonds_intact"] == 1).all() and (df["bonds_broken_tension"] == 0).all()
    csv = pd.read_csv(tmp_path / "esys" / "dataset.csv")
    assert csv["bonds_broken_compression"].isna().all()
    assert {"esys.bottom_platen_z_m", "esys.top_platen_z_m"} <= set(df.columns)
    ref = run_ok(sc, "reference", tmp_path / "reference")
    assert (ref["bonds_broken_compression"] == 0).all() and not ref["bonds_broken_compression"].isna().any()
    summary = json.loads((tmp_path / "esys" / "run.json").read_text())["summary"]
    assert summary["bonds_intact_last"] == 1
