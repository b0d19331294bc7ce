"""Break events on ESyS-Particle: the driver finds the bonds missing from each group's saved bond list
(ESyS 2.3.5 has no per-break hook: templates/esys/crush.py, BreakWatch), against the closed forms of
tests/break_cases.py and break for break against the reference emulating ESyS's law."""

from __future__ import annotations

import numpy as np
import pytest

import break_cases as bc
from demcross import events
from helpers import emulating, run_dir_ok

pytestmark = pytest.mark.engine("esys")


def test_lattice_breaks_every_vertical_bond_at_step_1(tmp_path):
    # two layers: the pair's centre of mass moves freely whatever the bond does, so the midpoint ESyS
    # reports (positions two steps after the break) is known in closed form too
    run = run_dir_ok(bc.lattice_stretch(tmp_path, "esys", 2, "tension"), tmp_path / "run", engine="esys")
    bc.check_lattice_events(bc.run_events(run), 2, "tension", position_atol=1e-12, step_delay=2,
                            extension_rtol=1e-5)  # the strain ESyS writes has 6 significant digits
    bc.check_lattice_fragments(run, 2)
    fidelity = bc.run_meta(run)["events"]["fidelity"]
    assert fidelity["step"]["level"] == "exact" and fidelity["position"]["level"] == "approximated"


def test_chain_breaks_at_its_junction_only(tmp_path):
    run = run_dir_ok(bc.chain_split(tmp_path, "esys"), tmp_path / "run", engine="esys")
    bc.check_chain_events(bc.run_events(run))
    bc.check_chain_fragments(run)


def test_output_steps_only_gives_each_break_the_first_output_step_that_lacks_it(tmp_path):
    path = bc.lattice_stretch(tmp_path, "esys", 2, "tension", steps=6)
    run = run_dir_ok(path, tmp_path / "run", "--set", "output.every=3", "--set", 'engines.esys.break_steps="output"',
                     engine="esys")
    ev = bc.run_events(run)
    assert len(ev) == 4 and (ev["step"] == 3).all() and ev["extension_m"].isna().all()
    assert bc.run_meta(run)["events"]["fidelity"]["step"]["level"] == "approximated"


def test_smoke_events_are_the_emulating_references_break_for_break(tmp_path):
    # measured: all 131 breaks identical in step, bond and mode; extensions within 4.7e-6 relative (ESyS's
    # 6 digits); midpoints within 7.6e-5 m (ESyS's positions two steps late), 2026-12-21
    ref = events.read(run_dir_ok("smoke", tmp_path / "ref", *emulating("esys")))
    esys = events.read(run_dir_ok("smoke", tmp_path / "esys", engine="esys"))
    d = events.divergence(ref, esys)
    assert len(ref) > 100 and d["split_step"] is None and d["identical_events"] == len(ref)
    assert d["max_extension_difference_rel"] < 1e-5 and d["max_position_difference_m"] < 2e-4
    # no raw/ pile-up: the driver deletes the bond lists it has read
    assert not list((tmp_path / "esys" / "raw").glob("break_check_*"))
    assert np.isnan(esys["normal_force_N"].astype(float)).all()
