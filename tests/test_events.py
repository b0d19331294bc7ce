"""Break events: the record (demcross/events.py), the break-log reader, the runner's check against the
dataset, and the reference's events against closed forms."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import break_cases as bc
from demcross import events
from demcross.errors import EngineFailure
from helpers import run_dir_ok

README = Path(__file__).resolve().parent.parent / "README.md"
BONDS = np.array([[0, 1], [1, 2], [2, 3], [0, 3]])
HEADER = "step i j mode x y z extension_m normal_force_N\n"


def test_readme_has_the_events_table():
    assert events.markdown_table() in README.read_text()


def write_log(path: Path, lines: list[str], header: str = HEADER) -> Path:
    path.write_text(header + "".join(line + "\n" for line in lines))
    return path


def test_break_logs_of_several_processes_make_one_sorted_table(tmp_path):
    # LIGGGHTS-like ids (tags from 1), one file per rank, pairs in either order
    a = write_log(tmp_path / "breaks.0.txt", ["7 3 4 tension 0.1 0.2 0.3 1e-3 2.5", "2 2 1 compression 1 2 3 -1e-3 nan"])
    b = write_log(tmp_path / "breaks.1.txt", ["2 4 1 tension 4 5 6 nan nan"])
    ev = events.read_break_logs("eng", [a, b], BONDS, dt=0.5, first_id=1)
    assert ev["step"].tolist() == [2, 2, 7]
    assert ev["bond"].tolist() == [0, 3, 2]  # sorted by step, then bond
    assert ev[["i", "j"]].to_numpy().tolist() == [[0, 1], [0, 3], [2, 3]]  # bonds.csv's order, not the log's
    assert ev["mode"].tolist() == ["compression", "tension", "tension"]
    assert ev["time_s"].tolist() == [1.0, 1.0, 3.5]
    assert ev["extension_m"].isna().tolist() == [False, True, False]
    assert ev["normal_force_N"].isna().tolist() == [True, True, False]
    assert ev["shear_stress_Pa"].isna().all()
    assert list(ev.columns) == events.names()


def test_an_empty_log_gives_no_events_with_every_column(tmp_path):
    ev = events.read_break_logs("eng", [write_log(tmp_path / "b.txt", [])], BONDS, dt=1.0)
    assert len(ev) == 0 and list(ev.columns) == events.names()


@pytest.mark.parametrize("lines, header, words", [
    (["1 1 3 tension 0 0 0 0 0"], HEADER, "spheres 1 and 3 (step 1) are not a bond"),
    (["1 0 1 sheer 0 0 0 0 0"], HEADER, "modes ['sheer']"),
    (["1 0 1 tension 0 0 0 0 0", "3 1 0 tension 0 0 0 0 0"], HEADER, "more than once"),
    (["1 0 1 tension 0 0 0"], "step i j x y z mode\n", "has columns"),
    (["1 0 1 tension 0 0 0 5"], "step i j mode x y z stress\n", "has columns"),
    (["1.5 0 1 tension 0 0 0 0 0"], HEADER, "not a whole number"),
])
def test_a_bad_break_log_is_an_engine_failure_naming_the_file(tmp_path, lines, header, words):
    path = write_log(tmp_path / "breaks.txt", lines, header)
    with pytest.raises(EngineFailure, match="breaks.txt") as info:
        events.read_break_logs("eng", [path], BONDS, dt=1.0)
    assert words in str(info.value)


def test_a_missing_log_is_an_engine_failure(tmp_path):
    with pytest.raises(EngineFailure, match="wrote no"):
        events.read_break_logs("eng", [tmp_path / "breaks.txt"], BONDS, dt=1.0)
    with pytest.raises(EngineFailure, match="wrote no break log"):
        events.read_break_logs("eng", [], BONDS, dt=1.0)


def test_events_csv_reads_back_as_the_parquet_in_every_value_and_null(tmp_path):
    """events.csv (pyarrow's writer) holds every float to its last bit and every null as an empty field."""
    ev = events.table("t", 1e-3, step=[1, 2, 3], bond=[0, 1, 2], i=[0, 1, 2], j=[1, 2, 3], x=[0.1, 1 / 3, -2e-17],
                      y=[0.0, 1e300, 5e-324], z=[2.0 / 3, -0.0, 1.0], mode=["tension", "shear", "compression"],
                      extension_m=[np.nan, 0.1, 7e-7], normal_force_N=[1.5, pd.NA, 3.0])
    events.write(ev, tmp_path)
    back = pd.read_csv(tmp_path / "events.csv", dtype={"mode": "string"})
    assert list(back.columns) == events.names()
    for name in events.names():
        a, b = ev[name], back[name]
        if name == "mode":
            assert a.tolist() == b.tolist()
        else:
            fa, fb = a.astype("Float64").to_numpy(float, na_value=np.nan), b.to_numpy(float)
            assert np.array_equal(fa, fb, equal_nan=True), name
    assert events.read(tmp_path).equals(ev)
    events.write(events.empty(), tmp_path)
    assert (tmp_path / "events.csv").read_text() == ",".join(events.names()) + "\n"


def test_bond_rows_find_pairs_in_either_order():
    assert events.bond_rows(BONDS, [3, 1, 0, 2], [0, 2, 2, 1]).tolist() == [3, 1, -1, 1]


def test_events_that_disagree_with_the_datasets_counts_are_an_engine_failure():
    ev = events.table("eng", 1.0, step=[1, 3], bond=[0, 2], i=[0, 2], j=[1, 3], x=[0, 0], y=[0, 0], z=[0, 0],
                      mode=["tension", "compression"])
    df = pd.DataFrame({"step": [0, 2, 4], "bonds_intact": pd.array([4, 3, 2], dtype="Int64"),
                       "bonds_broken_tension": pd.array([0, 1, 1], dtype="Int64"),
                       "bonds_broken_compression": pd.array([0, 0, 1], dtype="Int64")})
    events.check_against_dataset(ev, df, 4, "eng")
    df_mode = df.assign(bonds_broken_tension=pd.array([0, 1, 2], dtype="Int64"))
    with pytest.raises(EngineFailure, match="at step 4 2 bonds_broken_tension, 1 in the log"):
        events.check_against_dataset(ev, df_mode, 4, "eng")
    with pytest.raises(EngineFailure, match="at step 2 2 bonds no longer intact"):
        events.check_against_dataset(ev, df.assign(bonds_intact=pd.array([4, 2, 2], dtype="Int64")), 4, "eng")
    # a mode the engine does not count (null) is not checked; the total still is
    events.check_against_dataset(ev, df.assign(bonds_broken_compression=pd.array([None] * 3, dtype="Int64")), 4, "eng")


def test_events_table_refuses_unknown_columns_and_given_times():
    with pytest.raises(ValueError, match="not event columns"):
        events.table("eng", 1.0, step=[1], bond=[0], i=[0], j=[1], x=[0], y=[0], z=[0], mode=["tension"], stress=[1])
    with pytest.raises(ValueError, match="time_s is step x dt"):
        events.table("eng", 1.0, step=[1], time_s=[1.0], bond=[0], i=[0], j=[1], x=[0], y=[0], z=[0], mode=["tension"])


# ----------------------------------------------------------------------------- the reference, in closed form


@pytest.mark.parametrize("mode", ["tension", "compression"])
def test_reference_lattice_breaks_every_vertical_bond_at_step_1_at_the_closed_form_midpoints(tmp_path, mode):
    n = 4
    run = run_dir_ok(bc.lattice_stretch(tmp_path, "reference", n, mode), tmp_path / "run")
    ev = bc.run_events(run)
    bc.check_lattice_events(ev, n, mode)
    assert bc.run_meta(run)["events"]["by_mode"][mode] == (n - 1) * 4
    csv = pd.read_csv(run / "events.csv")
    assert csv["bond"].tolist() == ev["bond"].tolist() and np.array_equal(csv["z"].to_numpy(), ev["z"].to_numpy())


def test_reference_chain_breaks_at_its_junction_only(tmp_path):
    run = run_dir_ok(bc.chain_split(tmp_path, "reference"), tmp_path / "run")
    bc.check_chain_events(bc.run_events(run))


def _events(rows):
    return events.table("eng", 1.0, **{k: [r[n] for r in rows] for n, k in enumerate(
        ("step", "bond", "i", "j", "x", "y", "z", "mode"))})


def test_divergence_is_the_first_step_with_other_breaks():
    a = _events([(1, 0, 0, 1, 0.0, 0, 0, "tension"), (2, 1, 1, 2, 1.0, 0, 0, "tension"), (5, 2, 2, 3, 0, 0, 0, "tension")])
    b = _events([(1, 0, 0, 1, 1e-9, 0, 0, "tension"), (2, 1, 1, 2, 1.0, 0, 0, "tension"), (5, 3, 0, 3, 0, 0, 0, "tension")])
    d = events.divergence(a, b)
    assert (d["split_step"], d["identical_events"]) == (5, 2)
    assert d["max_position_difference_m"] == pytest.approx(1e-9)
    assert events.divergence(a, a)["split_step"] is None
    # one run breaks a bond more at step 2: they part there, and only step 1 agrees
    c = _events([(1, 0, 0, 1, 0.0, 0, 0, "tension"), (2, 1, 1, 2, 1.0, 0, 0, "tension"), (2, 3, 0, 3, 0, 0, 0, "tension")])
    assert (events.divergence(a, c)["split_step"], events.divergence(a, c)["identical_events"]) == (2, 1)
    assert events.divergence(a.iloc[:2], a)["split_step"] == 5
