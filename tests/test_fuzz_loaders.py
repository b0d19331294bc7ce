"""Property-based fuzzing of the scenario and specimen loaders: any input is accepted or gets an InputError."""

from __future__ import annotations

import math
import string

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from demcross.errors import InputError
from demcross.scenario import load_scenario, validate
from demcross.specimen import read_bond_file, read_particle_file

SETTINGS = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])

toml_scalars = st.one_of(
    st.integers(-10**6, 10**6), st.floats(allow_nan=True, allow_infinity=True), st.booleans(),
    st.text(max_size=8), st.just("none"), st.just("auto"),
)
toml_values = st.recursive(toml_scalars, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                                 st.dictionaries(st.text(max_size=6), inner, max_size=3)),
                           max_leaves=8)
SECTIONS = ["specimen", "law", "loading", "time", "output", "engines"]
FIELDS = ["generator", "file", "box", "radius", "bond_tolerance", "density", "bond_stiffness", "break_tension",
          "break_compression", "platen_gap", "motion", "acceleration", "velocity", "dt", "steps", "every",
          "snapshots", "safety", "perturbation", "seed", "x"]


@SETTINGS
@given(st.dictionaries(st.sampled_from(SECTIONS + ["name", "junk"]),
                       st.one_of(toml_values, st.dictionaries(st.sampled_from(FIELDS), toml_values, max_size=6)),
                       max_size=6))
def test_scenario_validation_never_raises_anything_else(data):
    try:
        validate(data, "fuzz")
    except InputError as exc:
        assert str(exc).startswith("fuzz")


@SETTINGS
@given(st.lists(st.tuples(st.sampled_from([f"{s}.{f}" for s in SECTIONS for f in FIELDS] + ["name", "a.b.c"]),
                          st.text(alphabet=string.printable, max_size=12)), max_size=4))
def test_overrides_never_raise_anything_else(pairs):
    try:
        load_scenario("smoke", [f"{k}={v}" for k, v in pairs])
    except InputError:
        pass


@SETTINGS
@given(st.text(max_size=300))
def test_scenario_text_never_raises_anything_else(tmp_path, text):
    path = tmp_path / "s.toml"
    path.write_text(text)
    try:
        load_scenario(path)
    except InputError:
        pass


csv_cells = st.one_of(st.floats(allow_nan=True, allow_infinity=True).map(repr), st.integers(-5, 5).map(str),
                      st.text(alphabet="0123456789.-eE,x \"", max_size=6))


@SETTINGS
@given(header=st.lists(st.sampled_from(["id", "x", "y", "z", "r", "vx", "vy", "vz", "q", ""]), max_size=8),
       rows=st.lists(st.lists(csv_cells, max_size=8), max_size=6))
def test_particle_file_reader_never_raises_anything_else(tmp_path, header, rows):
    path = tmp_path / "p.csv"
    path.write_text("\n".join([",".join(header)] + [",".join(r) for r in rows]) + "\n")
    try:
        ids, xyz, r, v = read_particle_file(path)
    except InputError:
        return
    assert all(math.isfinite(x) for x in xyz.ravel()) and (r > 0).all()


@SETTINGS
@given(header=st.lists(st.sampled_from(["i", "j", "l0", "k"]), max_size=4),
       rows=st.lists(st.lists(csv_cells, max_size=4), max_size=6))
def test_bond_file_reader_never_raises_anything_else(tmp_path, header, rows):
    path = tmp_path / "b.csv"
    path.write_text("\n".join([",".join(header)] + [",".join(r) for r in rows]) + "\n")
    try:
        read_bond_file(path, 4)
    except InputError:
        pass
