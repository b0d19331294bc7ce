"""Hostile input, in-process: each case is refused with an InputError naming the file, field or value and why.

These call the validators directly (no CLI start-up); tests/test_hostile_cli.py checks what only the command
line can show (exit codes, flags, run directories).
"""

from __future__ import annotations

import os
import socket

import numpy as np
import pytest
from pydantic import ValidationError

from demcross import budget
from demcross.errors import EngineFailure, InputError
from demcross.scenario import Scenario, load_scenario, parse_override, validate
from demcross.specimen import build_specimen, read_bond_file, read_particle_file

from helpers import write_scenario

TWO = [{"x": 0.0, "y": 0.0, "z": 0.0, "r": 0.001}, {"x": 0.00205, "y": 0.0, "z": 0.0, "r": 0.001}]
GOOD_CSV = "x,y,z,r\n0,0,0,0.001\n0.00205,0,0,0.001\n"


def refused(fn, *words):
    with pytest.raises(InputError) as info:
        fn()
    message = str(info.value)
    for word in words:
        assert word in message, f"{word!r} not in {message!r}"
    assert "np." not in message, f"numpy repr in {message!r}"
    return message


def smoke_with(*overrides):
    return lambda: load_scenario("smoke", list(overrides))


# ----------------------------------------------------------------------------- strict types

@pytest.mark.parametrize("assignment,field", [
    ("law.density=true", "law.density"),
    ("time.steps=true", "time.steps"),
    ("law.break_tension=true", "law.break_tension"),
    ('time.steps="20"', "time.steps"),
    ("time.steps=1e12", "time.steps"),
    ("time.steps=20.0", "time.steps"),
    ('specimen.box=[0.01, "0.01", 0.01]', "specimen.box"),
    ("specimen.seed=false", "specimen.seed"),
    ("output.snapshots=[true]", "output.snapshots"),
    ("name=3", "name"),
])
def test_wrong_types_are_refused_not_coerced(assignment, field):
    refused(smoke_with(assignment), field)


def test_an_integer_where_a_float_is_expected_stays_fine():
    sc = load_scenario("smoke", ["law.density=2000", "specimen.bond_tolerance=0", "loading.velocity=1"])
    assert sc.law.density == 2000.0 and isinstance(sc.law.density, float)


def test_steps_beyond_int64_are_refused_by_the_schema():
    refused(smoke_with("time.steps=9223372036854775808"), "time.steps", "9223372036854775807")


# ----------------------------------------------------------------------------- --set

@pytest.mark.parametrize("assignment", ['name="abc', "law.density=1 2", "name=a b", "law.density=[1,", 'name="a"\nb=1'])
def test_malformed_toml_in_set_is_an_error(assignment):
    refused(lambda: parse_override(assignment), "--set", "TOML" if "\n" not in assignment else "one TOML value")


@pytest.mark.parametrize("assignment,value", [("law.break_tension=none", "none"), ("loading.motion=velocity", "velocity"),
                                              ("specimen.generator=esys-random-box", "esys-random-box"),
                                              ('name="a b"', "a b"), ("time.steps=20", 20)])
def test_a_bare_word_or_toml_value_is_taken(assignment, value):
    assert parse_override(assignment)[1] == value


# ----------------------------------------------------------------------------- engines, motion

def test_unknown_engine_table_is_an_error_naming_it():
    refused(smoke_with("engines.nosuch.x=1"), "engines", "nosuch", "reference")


def test_known_engine_tables_pass():
    assert load_scenario("smoke", ["engines.esys.bins=8"]).engines["esys"] == {"bins": 8}


def test_velocity_zero_written_out_holds_the_platens_still():
    sc = load_scenario("smoke", ['loading.motion="velocity"', "loading.velocity=0"])
    assert sc.loading.velocity == 0.0


def test_velocity_motion_without_a_velocity_is_still_refused():
    refused(smoke_with('loading.motion="velocity"', "loading.velocity=-1.0"), "loading.velocity")


# ----------------------------------------------------------------------------- immutability

def test_a_loaded_scenario_is_frozen():
    sc = load_scenario("smoke")
    for obj, name, value in [(sc, "name", "x"), (sc.time, "dt", 1.0), (sc.specimen, "file", None),
                             (sc.law, "density", 1.0), (sc.loading, "velocity", 0.0), (sc.output, "every", 2)]:
        with pytest.raises(ValidationError):
            setattr(obj, name, value)


def test_relative_paths_are_resolved_when_the_scenario_is_built(tmp_path):
    path = write_scenario(tmp_path, TWO)
    sc = load_scenario(path)
    assert sc.specimen.file == (tmp_path / "particles.csv").resolve()


def test_resolve_dt_returns_a_new_scenario_and_keeps_the_input():
    from demcross.runner import resolve_dt

    sc = load_scenario("smoke", ['time.dt="auto"', 'time.safety=0.05'])
    resolved, limit = resolve_dt(sc, build_specimen(sc), False)
    assert sc.time.dt == "auto"
    assert resolved.time.dt == pytest.approx(sc.time.safety * limit.dt_limit)


# ----------------------------------------------------------------------------- what the scenario file really is

def test_directory_as_scenario(tmp_path):
    refused(lambda: load_scenario(tmp_path), str(tmp_path), "is a directory")


def test_symlink_loop_as_scenario(tmp_path):
    (tmp_path / "a").symlink_to(tmp_path / "b")
    (tmp_path / "b").symlink_to(tmp_path / "a")
    refused(lambda: load_scenario(tmp_path / "a"), "symbolic link loop")


def test_dangling_symlink_as_scenario(tmp_path):
    (tmp_path / "a.toml").symlink_to(tmp_path / "gone.toml")
    refused(lambda: load_scenario(tmp_path / "a.toml"), "a.toml", "gone.toml", "does not exist")


def test_zero_device_as_scenario():
    refused(lambda: load_scenario("/dev/zero"), "/dev/zero", "device")


def test_standard_input_as_scenario():
    refused(lambda: load_scenario("-"), "standard input")


def test_pipe_as_scenario(tmp_path):
    os.mkfifo(tmp_path / "fifo")
    refused(lambda: load_scenario(tmp_path / "fifo"), "pipe")


def test_socket_as_scenario(tmp_path):
    path = tmp_path / "sock"
    with socket.socket(socket.AF_UNIX) as s:
        s.bind(str(path))
        refused(lambda: load_scenario(path), "socket")


def test_scenario_with_a_utf8_bom_is_read(tmp_path):
    path = write_scenario(tmp_path, TWO)
    path.write_bytes(b"\xef\xbb\xbf" + path.read_bytes())
    assert load_scenario(path).name == "tiny"


@pytest.mark.parametrize("content,words", [
    (b'name = "caf\xe9"\n', ["not UTF-8", "0xe9", "offset 11"]),
    (b"\x7fELF\x02\x01\x01\x00\x00\x00", ["binary"]),
    ('name = "x"\n'.encode("utf-16"), ["UTF-16"]),
])
def test_scenario_that_is_not_utf8_text(tmp_path, content, words):
    path = tmp_path / "s.toml"
    path.write_bytes(content)
    refused(lambda: load_scenario(path), "s.toml", *words)


def test_huge_scenario_file_is_not_read_whole(tmp_path):
    path = tmp_path / "s.toml"
    path.write_bytes(b"# " + b"x" * (2 << 20))
    refused(lambda: load_scenario(path), "s.toml", "bytes")


# ----------------------------------------------------------------------------- specimen files

def _particles(tmp_path, text, name="p.csv"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_unknown_bond_column_is_an_error(tmp_path):
    path = _particles(tmp_path, "i,j,stiffness\n0,1,3\n", "b.csv")
    refused(lambda: read_bond_file(path, 2), "b.csv", "unknown column", "stiffness", "i,j,l0")


@pytest.mark.parametrize("big", [str(2**63), str(2**70), "-" + str(2**63 + 1), "1e30"])
def test_ids_that_do_not_fit_int64_are_refused(tmp_path, big):
    path = _particles(tmp_path, f"id,x,y,z,r\n{big},0,0,0,0.001\n2,0.01,0,0,0.001\n")
    refused(lambda: read_particle_file(path), "p.csv", "row 2", "64-bit")


def test_largest_int64_id_is_kept_exactly(tmp_path):
    path = _particles(tmp_path, f"id,x,y,z,r\n{2**63 - 1},0,0,0,0.001\n-{2**63},0.01,0,0,0.001\n")
    ids = read_particle_file(path)[0]
    assert ids.tolist() == [2**63 - 1, -(2**63)]


def test_a_foreign_file_is_named_not_echoed(tmp_path):
    secret = "root:$6$saltsalt$hashhashhash:19000:0:99999:7:::"
    path = _particles(tmp_path, secret + "\ndaemon:*:19000:0:99999:7:::\n", "shadow")
    message = refused(lambda: read_particle_file(path), "shadow", "lacks column")
    assert "root" not in message and "hash" not in message and "19000" not in message


def test_binary_specimen_file(tmp_path):
    path = tmp_path / "p.csv"
    path.write_bytes(b"x,y,z,r\n\x00\x01\x02")
    refused(lambda: read_particle_file(path), "p.csv", "binary")


def test_specimen_file_that_is_a_directory_or_device(tmp_path):
    refused(lambda: read_particle_file(tmp_path), "is a directory")
    refused(lambda: read_particle_file(type(tmp_path)("/dev/zero")), "device")


def test_nan_cell_is_shown_without_numpy_repr(tmp_path):
    path = _particles(tmp_path, "x,y,z,r\n0,0,0,0.001\nnan,0,0,0.001\n")
    refused(lambda: read_particle_file(path), "row 3", "column x", "nan")


def test_duplicate_bond_is_shown_as_plain_integers(tmp_path):
    path = _particles(tmp_path, "i,j\n0,1\n1,0\n", "b.csv")
    refused(lambda: read_bond_file(path, 2), "bond (0, 1)", "listed twice")


def _scenario_from(tmp_path, csv_text, **sections):
    (tmp_path / "particles.csv").write_text(csv_text)
    lines = ['name = "h"', "[specimen]", 'file = "particles.csv"']
    for key, value in sections.pop("specimen", {}).items():
        lines.append(f"{key} = {value!r}")
    for table, values in sections.items():
        lines += [f"[{table}]"] + [f"{k} = {v!r}" for k, v in values.items()]
    (tmp_path / "s.toml").write_text("\n".join(lines) + "\n")
    return load_scenario(tmp_path / "s.toml")


@pytest.mark.parametrize("csv_text,sections,words", [
    ("x,y,z,r\n0,0,0,0.001\n0,0,0,0.001\n", {"specimen": {"bond_tolerance": 0.01}}, ["same centre", "rows 0 and 1"]),
    ("x,y,z,r\n0,0,0,1e-300\n0.1,0,0,1e-300\n", {}, ["r = 1e-300", "radius must lie in"]),
    ("x,y,z,r\n1e300,0,0,0.001\n0,0,0,0.001\n", {}, ["1e+300", "too large"]),
    (GOOD_CSV, {"specimen": {"perturbation": 1e300}}, ["specimen.perturbation", "1e+300", "smallest radius"]),
    (GOOD_CSV, {"law": {"density": 1e-300}}, ["masses", "law.density"]),
    (GOOD_CSV, {"law": {"bond_stiffness": 1e300}}, ["stiffness", "law.density"]),
])
def test_numerically_hopeless_specimens_are_input_errors(tmp_path, csv_text, sections, words):
    refused(lambda: build_specimen(_scenario_from(tmp_path, csv_text, **sections)), *words)


def test_generator_radius_outside_the_domain():
    refused(smoke_with("specimen.radius=[1e-300, 1e-3]"), "specimen.radius", "1e-09")


def test_unwritable_cache_names_the_folder_and_the_variable(monkeypatch):
    monkeypatch.setenv("DEMCROSS_CACHE", "/proc/demcross-cache")  # unwritable even for root
    sc = load_scenario("smoke", ["specimen.box=[0.0151, 0.015, 0.015]"])  # not shipped, not cached
    with pytest.raises(InputError) as info:
        build_specimen(sc)
    assert "/proc/demcross-cache" in str(info.value) and "DEMCROSS_CACHE" in str(info.value)
    assert not isinstance(info.value, EngineFailure)


# ----------------------------------------------------------------------------- budget

def test_budget_refuses_a_trillion_steps_and_names_the_override():
    sc = load_scenario("smoke", ["time.steps=1000000000000"])
    msg = refused(lambda: budget.check(sc, "reference"), "--max-hours", "--no-limits", "1000000000000 steps")
    assert "particle-steps" in msg


def test_budget_refuses_a_kilometre_box_before_packing():
    sc = load_scenario("smoke", ["specimen.box=[1e6, 1e6, 1e6]"])
    refused(lambda: budget.check(sc, None), "memory", "--no-limits")
    refused(lambda: budget.check(sc, "liggghts"), "memory", "--no-limits")


def test_budget_lets_the_presets_and_a_million_sphere_liggghts_run_through():
    for name in ("smoke", "paper-literal", "paper", "quasistatic"):
        for engine in budget.ENGINE_COSTS:
            budget.check(load_scenario(name), engine)
    big = load_scenario("quasistatic", ["specimen.box=[0.2, 0.25, 0.5]", "time.steps=2000"])
    est = budget.check(big, "liggghts")
    assert 5e5 < est.particles < 2e6


def test_no_limits_and_max_hours_move_the_bound():
    sc = load_scenario("smoke", ["time.steps=1000000000", "output.every=1000000"])
    refused(lambda: budget.check(sc, "reference"), "24 h")
    budget.check(sc, "reference", budget.Limits(max_hours=1e6))
    budget.check(sc, "reference", budget.Limits(enforce=False))


def test_particle_estimate_against_the_shipped_packings():
    for name, n in (("paper-literal", 3348), ("smoke", 127)):
        est, _ = budget.estimated_particles(load_scenario(name).specimen)
        assert 0.7 * n < est < 1.4 * n, (name, est)


def test_file_specimen_is_counted_by_its_rows(tmp_path):
    sc = load_scenario(write_scenario(tmp_path, TWO))
    assert budget.estimated_particles(sc.specimen)[0] == 2


def test_validate_rejects_numpy_values_without_numpy_reprs():
    data = load_scenario("smoke").model_dump(mode="json")
    data["law"]["density"] = np.float64("nan")
    refused(lambda: validate(data, "x"), "law.density", "nan")


def test_schema_is_still_generated():
    schema = Scenario.model_json_schema()
    assert schema["$defs"]["TimeSpec"]["properties"]["steps"]["maximum"] == 2**63 - 1
