"""Break events on YADE: the driver's break log (templates/yade/crush.py writes raw/breaks.txt from its pass
over the bonds JCFpm broke), against the closed forms of tests/break_cases.py and break for break against
the reference."""

from __future__ import annotations

import pytest

import break_cases as bc
from demcross import events
from helpers import run_dir_ok

pytestmark = pytest.mark.engine("yade")


@pytest.mark.parametrize("mode", ["tension", "compression"])
def test_lattice_breaks_every_vertical_bond_at_step_1_at_the_closed_form_midpoints(tmp_path, mode):
    n = 4
    run = run_dir_ok(bc.lattice_stretch(tmp_path, "yade", n, mode), tmp_path / "run", engine="yade")
    bc.check_lattice_events(bc.run_events(run), n, mode)
    if mode == "tension":
        bc.check_lattice_fragments(run, n)


def test_chain_breaks_at_its_junction_only(tmp_path):
    run = run_dir_ok(bc.chain_split(tmp_path, "yade"), tmp_path / "run", engine="yade")
    bc.check_chain_events(bc.run_events(run))
    bc.check_chain_fragments(run)


def test_smoke_events_are_the_references_break_for_break(tmp_path):
    # measured: all 195 breaks of smoke identical in step, bond and mode, midpoints within 1.6e-17 m,
    # extensions within 5.5e-14 relative (2026-12-21)
    ref = events.read(run_dir_ok("smoke", tmp_path / "ref"))
    yade = events.read(run_dir_ok("smoke", tmp_path / "yade", engine="yade"))
    d = events.divergence(ref, yade)
    assert len(ref) > 100 and d["split_step"] is None and d["identical_events"] == len(ref)
    assert d["max_position_difference_m"] < 1e-15 and d["max_extension_difference_rel"] < 1e-11


def test_without_the_contact_fix_breaks_are_still_found_in_the_step_they_happen(tmp_path):
    # the pass then only finds breaks; it runs whenever JCFpm's crack counters move, so the lattice's
    # breaks carry step 1 although no dataset row needs a pass there
    n = 3
    path = bc.lattice_stretch(tmp_path, "yade", n, "tension", steps=6)
    run = run_dir_ok(path, tmp_path / "run", "--set", 'engines.yade.contact_fix="none"', "--set", "output.every=3",
                     engine="yade")
    bc.check_lattice_events(bc.run_events(run), n, "tension")
