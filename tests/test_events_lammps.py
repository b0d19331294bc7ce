"""Break events on LAMMPS: the plugin's bond_style linear/breakable writes the break log (styles/lammps/),
read as LIGGGHTS' is; the closed forms of tests/break_cases.py, and break for break against the reference."""

from __future__ import annotations

import pytest

import break_cases as bc
from demcross import events
from helpers import run_dir_ok
from test_lammps import lammps, lammps_engine  # noqa: F401 (fixtures)
from test_liggghts import ranks_args

pytestmark = pytest.mark.engine("lammps")


@pytest.mark.parametrize("ranks", [1, 2])
def test_lattice_breaks_every_vertical_bond_at_step_1_at_the_closed_form_midpoints(tmp_path, lammps, ranks):
    n = 4
    run = run_dir_ok(bc.lattice_stretch(tmp_path, "lammps", n), tmp_path / "run", *ranks_args(ranks), engine="lammps")
    bc.check_lattice_events(bc.run_events(run), n)
    bc.check_lattice_fragments(run, n)
    assert bc.run_meta(run)["events"]["fidelity"]["step"]["level"] == "exact"


def test_smoke_events_are_the_references_break_for_break(tmp_path, lammps):
    ref = events.read(run_dir_ok("smoke", tmp_path / "ref"))
    lmp = events.read(run_dir_ok("smoke", tmp_path / "lammps", engine="lammps"))
    d = events.divergence(ref, lmp)
    assert len(ref) > 100 and d["split_step"] is None and d["identical_events"] == len(ref)
    assert d["max_position_difference_m"] < 1e-15 and d["max_extension_difference_rel"] < 1e-11
