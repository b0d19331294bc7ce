"""Fragments (demcross/fragments.py): the components of the intact-bond graph, against brute force and
closed forms, and as the runner writes them."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings, strategies as st

import break_cases as bc
from demcross import fragments
from demcross.laws.shared import sphere_mass
from demcross.snapshots import read_particles_vtu
from helpers import run_dir_ok


def brute_force(n, bonds, masses):
    """Components by repeated relabelling: slow, obviously right."""
    label = list(range(n))
    changed = True
    while changed:
        changed = False
        for a, b in bonds:
            lo = min(label[a], label[b])
            if label[a] != lo or label[b] != lo:
                label[a] = label[b] = lo
                changed = True
    groups = {}
    for k, lab in enumerate(label):
        groups.setdefault(lab, 0.0)
        groups[lab] += masses[k]
    return len(groups), max(groups.values()) / sum(masses)


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 12).flatmap(lambda n: st.tuples(
    st.just(n),
    st.lists(st.tuples(st.integers(0, n - 1), st.integers(0, n - 1)).filter(lambda p: p[0] != p[1]), max_size=30),
    st.data())))
def test_series_equals_brute_force_at_every_step(case):
    n, pairs, data = case
    bonds = np.array(sorted({(min(a, b), max(a, b)) for a, b in pairs}), dtype=np.int64).reshape(-1, 2)
    masses = np.array(data.draw(st.lists(st.floats(0.1, 10.0), min_size=n, max_size=n)))
    broke_at = np.array(data.draw(st.lists(st.sampled_from([0, 1, 2, 5, 7, fragments.NEVER]),
                                           min_size=len(bonds), max_size=len(bonds))), dtype=np.int64)
    steps = [0, 1, 3, 5, 6, 9]
    s = fragments.series(bonds, masses, broke_at, steps)
    for row, step in enumerate(steps):
        count, largest = brute_force(n, [tuple(b) for b, t in zip(bonds.tolist(), broke_at) if t > step], masses)
        assert s["fragments"][row] == count
        assert s["largest_fragment_mass_fraction"][row] == pytest.approx(largest, rel=1e-12)


def test_snapshot_table_ranks_by_mass_and_gives_centres_of_mass():
    # spheres 0-1 bonded (masses 1 and 3), 2 alone (mass 2)
    labels = fragments.components(3, np.array([[0, 1]]))[1]
    positions = np.array([[0.0, 0.0, 0.0], [4.0, 0.0, 0.0], [0.0, 2.0, 0.0]])
    table, rank = fragments.snapshot_table(7, labels, np.array([1.0, 3.0, 2.0]), positions)
    assert table["fragment"].tolist() == [0, 1] and table["spheres"].tolist() == [2, 1]
    assert table["mass_kg"].tolist() == [4.0, 2.0] and table["mass_fraction"].tolist() == [4 / 6, 2 / 6]
    assert table[["x", "y", "z"]].to_numpy().tolist() == [[3.0, 0.0, 0.0], [0.0, 2.0, 0.0]]
    assert rank.tolist() == [0, 0, 1] and (table["step"] == 7).all()


def test_a_million_spheres_take_seconds():
    # linear in the bonds: a random graph of 1e6 spheres and 3e6 bonds, half of them broken during the run
    rng = np.random.default_rng(0)
    n, m = 1_000_000, 3_000_000
    bonds = np.sort(rng.integers(0, n, size=(m, 2)), axis=1)
    broke_at = np.where(rng.random(m) < 0.5, rng.integers(0, 100, m), fragments.NEVER)
    import time

    t0 = time.process_time()
    s = fragments.series(bonds, np.ones(n), broke_at, np.arange(0, 101, 10))
    assert time.process_time() - t0 < 60  # measured 1.4 s of CPU at load 14 (2026-12-21); a bound, not a benchmark
    assert s["fragments"].is_monotonic_increasing


# ----------------------------------------------------------------------------- closed forms, through the runner


def test_lattice_pulled_apart_leaves_one_fragment_per_layer(tmp_path):
    n = 4
    run = run_dir_ok(bc.lattice_stretch(tmp_path, "reference", n), tmp_path / "run")
    bc.check_lattice_fragments(run, n)


def test_chain_broken_at_one_bond_gives_two_fragments_of_the_known_masses(tmp_path):
    run = run_dir_ok(bc.chain_split(tmp_path, "reference"), tmp_path / "run")
    bc.check_chain_fragments(run)
    left, right = bc.chain_masses()
    assert (left, right) == pytest.approx((float(sphere_mass(np.array(bc.CHAIN_RADII[:3]), bc.DENSITY).sum()),
                                           float(sphere_mass(np.array(bc.CHAIN_RADII[3:]), bc.DENSITY).sum())))


def test_show_prints_the_break_and_fragment_summary(tmp_path):
    from helpers import demcross

    run = run_dir_ok(bc.chain_split(tmp_path, "reference"), tmp_path / "run")
    out = demcross("show", run).stdout
    left, right = bc.chain_masses()
    assert "breaks     1 (tension 1), the first at step 1" in out
    assert f"fragments  2 at step 3, the largest {max(left, right) / (left + right):.3g} of the mass" in out
