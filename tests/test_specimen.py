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


# ---------------------------------------------------------------- the bond search and tiles


def brute_force_pairs(x, r, tolerance):
    """Every pair i<j with gap <= tolerance, by looking at all of them (n^2)."""
    i, j = np.triu_indices(len(r), k=1)
    gap = np.linalg.norm(x[i] - x[j], axis=1) - r[i] - r[j]
    keep = gap <= tolerance
    return np.column_stack([i[keep], j[keep]]), gap[keep]


@pytest.mark.parametrize("tolerance", [0.0, 5e-5, 1e-3])
def test_bond_search_by_radius_class_finds_every_pair_a_full_comparison_finds(tolerance):
    from demcross.specimen import pairs_within

    sp = build_specimen(load_scenario("smoke"))
    pairs, gap = pairs_within(sp.positions, sp.radii, tolerance)
    want, want_gap = brute_force_pairs(sp.positions, sp.radii, tolerance)
    assert len(want) > 0
    assert np.array_equal(pairs, want) and np.array_equal(gap, want_gap)


def test_tiles_are_the_packing_side_by_side_with_the_bonds_of_a_search_over_the_whole_set(tmp_path):
    from demcross.specimen import pairs_within, read_specimen_folder

    base = build_specimen(load_scenario("paper-literal"))
    tiled = build_specimen(load_scenario("paper-literal", ["specimen.tiles=[2,1,3]"]))
    assert tiled.n == 6 * base.n
    # copy (a, b, c) is the packing shifted by (a, b, c) box edges, c fastest
    assert np.array_equal(tiled.positions[base.n:2 * base.n], base.positions + np.array([0.0, 0.0, 0.05]))
    assert np.array_equal(tiled.radii, np.tile(base.radii, 6))
    pairs, _ = pairs_within(tiled.positions, tiled.radii, 5e-5)
    assert np.array_equal(tiled.bonds, pairs)
    assert len(tiled.bonds) > 6 * len(base.bonds)  # bonds across the copies' faces
    assert tiled.box == pytest.approx((0.1, 0.05, 0.15), rel=1e-15)
    tiled.write_csv(tmp_path)
    assert read_specimen_folder(tmp_path).hash == tiled.hash  # the files hold it to the last bit


def test_a_tiled_file_specimen_repeats_its_bounding_box(tmp_path):
    from demcross.specimen import pairs_within
    from helpers import write_scenario

    path = write_scenario(tmp_path, [{"x": 0.001, "y": 0.001, "z": 0.001, "r": 0.001},
                                     {"x": 0.003, "y": 0.001, "z": 0.001, "r": 0.001}],
                          specimen={"tiles": [3, 1, 1]})
    sp = build_specimen(load_scenario(str(path)))
    assert sp.n == 6
    assert np.allclose(sp.positions[:, 0], [0.001, 0.003, 0.005, 0.007, 0.009, 0.011], rtol=0, atol=1e-15)
    assert np.array_equal(sp.ids, np.arange(6))
    assert np.array_equal(sp.bonds, pairs_within(sp.positions, sp.radii, 5e-5)[0])
    assert len(sp.bonds) == 5  # a chain: each copy touches the next


def test_tiles_refuse_a_bonds_file_and_counts_below_one(tmp_path):
    from helpers import write_scenario

    path = write_scenario(tmp_path, [{"x": 0.0, "y": 0.0, "z": 0.0, "r": 0.001},
                                     {"x": 0.002, "y": 0.0, "z": 0.0, "r": 0.001}],
                          bonds=[{"i": 0, "j": 1}], specimen={"tiles": [2, 1, 1]})
    proc = demcross("run", path, "--engine", "reference", "--out", tmp_path / "run", "--quiet")
    assert proc.returncode == 2 and "tiles" in proc.stderr and "bonds_file" in proc.stderr
    proc = demcross("run", "smoke", "--set", "specimen.tiles=[0,1,1]", "--out", tmp_path / "run2", "--quiet")
    assert proc.returncode == 2 and "tiles" in proc.stderr
