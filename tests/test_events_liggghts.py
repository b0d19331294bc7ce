"""Break events on LIGGGHTS: bond_style linear/breakable's break log, serial and with 2 MPI ranks, against
the closed forms of tests/break_cases.py and break for break against the reference."""

from __future__ import annotations

import pytest

import break_cases as bc
from demcross import events
from helpers import run_dir_ok
from test_liggghts import liggghts, liggghts_binary, ranks_args  # noqa: F401 (fixtures)

pytestmark = pytest.mark.engine("liggghts")


@pytest.mark.parametrize("ranks", [1, 2])
@pytest.mark.parametrize("mode", ["tension", "compression"])
def test_lattice_breaks_every_vertical_bond_at_step_1_at_the_closed_form_midpoints(tmp_path, liggghts, mode, ranks):
    n = 4
    run = run_dir_ok(bc.lattice_stretch(tmp_path, "liggghts", n, mode), tmp_path / "run", *ranks_args(ranks),
                     engine="liggghts")
    bc.check_lattice_events(bc.run_events(run), n, mode)
    if mode == "tension":
        bc.check_lattice_fragments(run, n)
    assert len(list((run / "raw").glob("breaks.*.txt"))) == ranks  # one log per process


def test_chain_breaks_at_its_junction_only(tmp_path, liggghts):
    run = run_dir_ok(bc.chain_split(tmp_path, "liggghts"), tmp_path / "run", engine="liggghts")
    bc.check_chain_events(bc.run_events(run))
    bc.check_chain_fragments(run)


@pytest.mark.parametrize("ranks", [1, 2])
def test_smoke_events_are_the_references_break_for_break(tmp_path, liggghts, ranks):
    # measured: all 195 breaks of smoke identical in step, bond and mode, midpoints within 1.4e-17 m and
    # extensions within 6.3e-14 relative, on 1 and 2 ranks (2026-12-21)
    ref = events.read(run_dir_ok("smoke", tmp_path / "ref"))
    lig = events.read(run_dir_ok("smoke", tmp_path / "lig", *ranks_args(ranks), engine="liggghts"))
    d = events.divergence(ref, lig)
    assert len(ref) > 100 and d["split_step"] is None and d["identical_events"] == len(ref)
    assert d["max_position_difference_m"] < 1e-15 and d["max_extension_difference_rel"] < 1e-11
