"""The paper's specimen: statistics, a stable content hash, and the same hash when regenerated."""

from __future__ import annotations

import json

import numpy as np
import pytest

from demcross.scenario import load_scenario
from demcross.specimen import build_specimen, generator_key, run_esys_packer, shipped_particle_file
from demcross.snapshots import read_particles_vtu
from helpers import demcross

PAPER_HASH = "f597ab82a6d4ac425646cf6760a37926039528f6b290674c7ccea266203ec203"


def test_paper_specimen_statistics_and_hash():
    sp = build_specimen(load_scenario("paper-literal"))
    stats = sp.statistics()
    assert stats["particles"] == 3348  # the paper: 3334
    assert stats["bonds"] == 10350  # the paper: 10350
    assert stats["porosity"] == pytest.approx(0.368, abs=5e-4)  # the paper: 0.35
    assert 0.001 <= stats["radius_m"]["min"] and stats["radius_m"]["max"] <= 0.005
    assert sp.hash == PAPER_HASH
    gaps = np.linalg.norm(sp.positions[sp.bonds[:, 0]] - sp.positions[sp.bonds[:, 1]], axis=1) - sp.radii[
        sp.bonds].sum(axis=1)
    assert np.all(np.abs(gaps) <= 5e-5 + 1e-15), "every bond has |gap| <= d0"
    assert np.allclose(sp.rest_lengths, gaps + sp.radii[sp.bonds].sum(axis=1), rtol=0, atol=1e-18)


@pytest.mark.engine("esys")
@pytest.mark.parametrize("preset", ["paper-literal", "smoke"])
def test_regenerating_with_the_esys_packer_gives_the_shipped_specimen(tmp_path, preset):
    spec = load_scenario(preset).specimen
    fresh = run_esys_packer(spec, tmp_path / "fresh.csv")
    assert fresh.read_bytes() == shipped_particle_file(spec).read_bytes()


def test_perturbation_keeps_the_bond_topology_and_starts_stress_free():
    base = build_specimen(load_scenario("smoke"))
    moved = build_specimen(load_scenario("smoke", ["specimen.perturbation=1e-7", "specimen.seed=3"]))
    assert np.array_equal(base.bonds, moved.bonds)
    assert 0 < np.abs(moved.positions - base.positions).max() < 1e-6
    l = np.linalg.norm(moved.positions[moved.bonds[:, 1]] - moved.positions[moved.bonds[:, 0]], axis=1)
    assert np.array_equal(l, moved.rest_lengths)
    assert moved.hash != base.hash


def test_specimen_command_prints_statistics_and_exports_vtu(tmp_path):
    proc = demcross("specimen", "smoke", "--out", tmp_path, "--json")
    assert proc.returncode == 0, proc.stderr
    stats = json.loads(proc.stdout)
    assert stats["particles"] == 127 and stats["bonds"] == 324
    points, data = read_particles_vtu(tmp_path / "specimen.vtu")
    assert points.shape == (127, 3)
    assert data["coordination"].sum() == 2 * 324


def test_generated_specimens_are_keyed_by_their_recipe():
    a = load_scenario("smoke").specimen
    b = load_scenario("smoke", ["specimen.box=[0.02, 0.02, 0.02]"]).specimen
    assert generator_key(a) != generator_key(b)
    assert shipped_particle_file(b) is None
