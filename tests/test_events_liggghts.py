"""Break events on LIGGGHTS: bond_style linear/breakable's break log, serial and with 2 MPI ranks, against
the closed forms of tests/break_cases.py and break for break against the reference; bond_style parallel's
against the parallel-bond reference."""

from __future__ import annotations

import json

import numpy as np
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


@pytest.mark.parametrize("ranks", [1, 2])
def test_parallel_bond_smoke_events_are_the_references_break_for_break(tmp_path, liggghts, ranks):
    # bond_style parallel's log against the parallel-bond reference's: pbm-smoke without local damping and with
    # frictional platens, the settings under which test_liggghts_parallel_bond's datasets match the reference.
    # measured (2026-12-21): all 104 breaks (93 tension, 11 shear) identical in step, bond and mode on 1 and 2
    # ranks, midpoints within 4.9e-17 m, forces and stresses within 3.7e-12 of their largest
    settings = ["--set", "law.local_damping=0", "--set", "law.wall_friction=0.3"]
    ref_run = run_dir_ok("pbm-smoke", tmp_path / "ref", *settings)
    lig_run = run_dir_ok("pbm-smoke", tmp_path / "lig", *settings, *ranks_args(ranks), engine="liggghts")
    ref, lig = events.read(ref_run), events.read(lig_run)
    d = events.divergence(ref, lig)
    agree = d["identical_events"]
    assert len(ref) > 50 and d["split_step"] is None and agree == len(ref) and d["max_position_difference_m"] < 1e-15
    assert set(ref["mode"]) == {"tension", "shear"}  # both of the parallel bond's tests fire
    for column in ("normal_force_N", "shear_force_N", "normal_stress_Pa", "shear_stress_Pa"):
        x, y = ref[column].astype(float).to_numpy()[:agree], lig[column].astype(float).to_numpy()[:agree]
        assert np.isfinite(y).all() and np.abs(x - y).max() <= 1e-10 * np.abs(x).max(), column
    fidelity = json.loads((lig_run / "run.json").read_text())["events"]["fidelity"]
    assert "bond_style parallel" in fidelity["step"]["how"] and "stresses" in fidelity["at_break"]["how"]
