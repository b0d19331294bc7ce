"""YADE adapter, with the real YADE: two-particle law tests and whole-run comparisons with the reference.

Every JCFpm detail the adapter relies on (adapters/yade.py docstring) is pinned here by a run whose
result would change if YADE changed it: the stiffness k*pi*min(r)^2 and its rest length l0 (first-step
displacement of pre-stretched bonds), the tension and compression break criteria (counts and the force
right after), the first penetration of a new contact (the contact fix matters, and without it the run
differs), the platen law (k_w through the platen material, one-sided past the face), the leapfrog
started as velocity Verlet (trajectories equal the reference's to round-off).
"""

from __future__ import annotations

import json
import math
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from demcross.snapshots import read_particles_vtu
from helpers import demcross, run_ok, write_scenario

pytestmark = pytest.mark.engine("yade")

K, KR, KW, RHO = 1000.0, 700.0, 1300.0, 1000.0
R1, R2 = 0.002, 0.0015
A = math.pi * min(R1, R2) ** 2
M1, M2 = (RHO * 4.0 / 3.0 * math.pi * r**3 for r in (R1, R2))
DT = 1e-3
LAW = {"density": RHO, "bond_stiffness": K, "repulsion_stiffness": KR, "wall_stiffness": KW}
NO_PLATENS = {"yade": {"platens": False}, "reference": {"platens": False}}


def pair_at(y, gap_or_x1, vx=(0.0, 0.0)):
    """Spheres R1 at (0, y, 0) and R2 at (x1, y, 0); pairs sit 2 cm apart in y, out of each other's reach."""
    return [{"x": 0.0, "y": y, "z": 0.0, "r": R1, "vx": vx[0], "vy": 0.0, "vz": 0.0},
            {"x": gap_or_x1, "y": y, "z": 0.0, "r": R2, "vx": vx[1], "vy": 0.0, "vz": 0.0}]


def run_both(tmp_path, scenario, *extra):
    """The same scenario on yade and on the reference: (yade dataset, reference dataset)."""
    y = run_ok(scenario, "yade", tmp_path / "yade", *extra)
    r = run_ok(scenario, "reference", tmp_path / "reference")
    return y, r


def snapshot(run: Path, step: int):
    pts, data = read_particles_vtu(run / "snapshots" / f"step_{step:06d}.vtu")
    return pts, data["velocity"]


def trajectories(run: Path, steps):
    return np.array([snapshot(run, s)[0] for s in steps]), np.array([snapshot(run, s)[1] for s in steps])


def assert_same_trajectories(tmp_path, steps, rtol=1e-9):
    """yade's positions and velocities equal the reference's to `rtol` of the largest motion."""
    xy, vy = trajectories(tmp_path / "yade", steps)
    xr, vr = trajectories(tmp_path / "reference", steps)
    moved = np.abs(xr - xr[0]).max()
    assert moved > 0
    np.testing.assert_allclose(xy - xr[0], xr - xr[0], rtol=0, atol=rtol * moved)
    np.testing.assert_allclose(vy, vr, rtol=0, atol=rtol * np.abs(vr).max())


# ------------------------------------------------------------------------------------------- bonds


def test_bond_force_is_kA_times_extension_in_tension_and_compression(tmp_path):
    """JCFpm on joints: kn = k*pi*min(r)^2, rest length = bonds.csv's l0 (not the initial distance).

    Unbreakable bonds ("none") exercise the infinite FnMax and FsMax the script gives them.
    """
    l0_gap, stretch = R1 + R2 + 1e-5, 4e-5  # bonded across a gap, stretched
    l0_overlap, squeeze = R1 + R2 - 2e-5, 3e-5  # bonded while overlapping, compressed further
    particles = (pair_at(0.0, l0_gap + stretch) + pair_at(0.02, l0_overlap - squeeze)
                 + pair_at(0.04, R1 + R2, vx=(-1e-4, 1e-4)))  # touching, unbonded, flying apart
    bonds = [{"i": 0, "j": 1, "l0": l0_gap}, {"i": 2, "j": 3, "l0": l0_overlap}]
    steps = [0, 1, 2, 3, 10, 20, 30, 40, 50]
    sc = write_scenario(tmp_path, particles, bonds, law={**LAW, "break_tension": "none", "break_compression": "none"},
                        time={"dt": DT, "steps": 50}, output={"every": 1, "snapshots": steps}, engines=NO_PLATENS)
    y, r = run_both(tmp_path, sc)

    x1, _ = snapshot(tmp_path / "yade", 1)
    x0, _ = snapshot(tmp_path / "yade", 0)
    moved = x1 - x0
    # velocity Verlet from rest: the first step moves a sphere by dt^2/2 * F/m
    for first, extension in ((0, stretch), (2, -squeeze)):
        force = K * A * extension  # on the first sphere, along +x when stretched
        assert moved[first, 0] == pytest.approx(0.5 * DT**2 * force / M1, rel=1e-8)
        assert moved[first + 1, 0] == pytest.approx(-0.5 * DT**2 * force / M2, rel=1e-8)
    np.testing.assert_array_equal(moved[:, 1:], 0.0)
    # the unbonded touching pair flies apart freely: no bond made by YADE itself
    x50, _ = snapshot(tmp_path / "yade", 50)
    assert x50[4, 0] - x0[4, 0] == pytest.approx(-1e-4 * 50 * DT, rel=1e-12)
    assert x50[5, 0] - x0[5, 0] == pytest.approx(1e-4 * 50 * DT, rel=1e-12)

    assert_same_trajectories(tmp_path, steps)
    assert (y["bonds_intact"] == 2).all()
    np.testing.assert_allclose(y["kinetic_energy_J"].to_numpy(float), r["kinetic_energy_J"].to_numpy(float),
                               rtol=1e-9, atol=0)


BT, BC = 1e-4, 2e-4


def test_bonds_break_at_each_break_distance_and_a_compression_break_repels(tmp_path):
    """Tension: l - l0 > FnMax/kn; compression: the shear criterion with tan(phi) = -1 at l0 - l > FsMax/kn."""
    l0 = R1 + R2
    margin = 1e-6
    v = 5e-3  # the last two pairs are thrown apart and together: they break mid-run
    particles = (pair_at(0.00, l0 + BT * (1 + margin)) + pair_at(0.02, l0 + BT * (1 - margin))
                 + pair_at(0.04, l0 - BC * (1 + margin)) + pair_at(0.06, l0 - BC * (1 - margin))
                 + pair_at(0.08, l0, vx=(-v, v)) + pair_at(0.10, l0, vx=(v, -v)))
    bonds = [{"i": 2 * k, "j": 2 * k + 1, "l0": l0} for k in range(6)]
    steps = [0, 1, 2, 5, 10, 20, 30, 40]
    sc = write_scenario(tmp_path, particles, bonds, law={**LAW, "break_tension": BT, "break_compression": BC},
                        time={"dt": DT, "steps": 40}, output={"every": 1, "snapshots": steps}, engines=NO_PLATENS,
                        specimen={"bond_tolerance": 1e-3})  # the compressed pairs start overlapping 0.2 mm
    y, r = run_both(tmp_path, sc)

    first = y.iloc[0]
    assert (first["bonds_intact"], first["bonds_broken_tension"], first["bonds_broken_compression"]) == (4, 1, 1)
    for col in ("bonds_intact", "bonds_broken_tension", "bonds_broken_compression"):
        assert y[col].tolist() == r[col].tolist()
    # the survivors started at rest at their largest strain: they hold for the whole run
    last = y.iloc[-1]
    assert (last["bonds_intact"], last["bonds_broken_tension"], last["bonds_broken_compression"]) == (2, 2, 2)
    # The contact fix passes over the interactions only when the law's crack counters (or the number of
    # real interactions) change: step 0 and the two mid-run breaks, nothing else.
    info = json.loads((tmp_path / "yade" / "raw" / "yade_info.json").read_text())
    assert info["steps_with_a_pass"] == 3, info

    x0, _ = snapshot(tmp_path / "yade", 0)
    x1, _ = snapshot(tmp_path / "yade", 1)
    moved = x1 - x0
    assert moved[0, 0] == 0.0 and moved[1, 0] == 0.0, "broken in tension across a gap: no force at all"
    overlap = BC * (1 + margin)
    repulsion = KR * A * overlap  # k_r, not the bond's k, and from true contact, not from l0
    assert moved[4, 0] == pytest.approx(-0.5 * DT**2 * repulsion / M1, rel=1e-8)
    assert moved[5, 0] == pytest.approx(0.5 * DT**2 * repulsion / M2, rel=1e-8)
    assert_same_trajectories(tmp_path, steps)


# ----------------------------------------------------------------------------------- new contacts


def approaching_pair(tmp_path, fix: str):
    v = 1e-5
    particles = pair_at(0.0, R1 + R2 + 2e-7, vx=(v, -v))  # unbonded, meeting after ~10 steps
    steps = list(range(0, 201, 5))
    sc = write_scenario(tmp_path, particles, [], law={**LAW, "repulsion_stiffness": K},
                        time={"dt": DT, "steps": 200}, output={"every": 1, "snapshots": steps},
                        engines={"yade": {"platens": False, "contact_fix": fix}, "reference": {"platens": False}})
    return sc, steps


def test_a_new_contact_repels_from_true_contact(tmp_path):
    sc, steps = approaching_pair(tmp_path, "exact")
    run_both(tmp_path, sc)
    assert_same_trajectories(tmp_path, steps)
    x, _ = trajectories(tmp_path / "yade", steps)
    overlap = R1 + R2 - (x[:, 1, 0] - x[:, 0, 0])
    assert overlap.max() > 5e-7 and overlap[-1] < 0, "the pair must meet, overlap and part again"
    # What the fix relies on to skip steps: with neverErase the parted pair keeps its interaction, and
    # the new contact raised the count of real interactions: passes at step 0 and at the contact only.
    info = json.loads((tmp_path / "yade" / "raw" / "yade_info.json").read_text())
    assert info["interactions_at_end"] == 1 and info["steps_with_a_pass"] == 2, info


def test_without_the_fix_jcfpm_starts_a_new_contact_at_its_first_penetration(tmp_path):
    """Pins the reason for the contact fix: if YADE stops doing this, the fix may have to change."""
    sc, steps = approaching_pair(tmp_path, "none")
    run_both(tmp_path, sc)
    xy, _ = trajectories(tmp_path / "yade", steps)
    xr, _ = trajectories(tmp_path / "reference", steps)
    relative = np.abs(xy - xr).max() / np.abs(xr - xr[0]).max()
    assert relative > 1e-4  # the exact run agrees to 1e-9 (test above)
    # it repels less: the pair overlaps deeper than the paper's law lets it
    depth = lambda x: (R1 + R2 - (x[:, 1, 0] - x[:, 0, 0])).max()  # noqa: E731
    assert depth(xy) > depth(xr)


# ---------------------------------------------------------------------------------------- platens


def test_wall_law_pushes_only_even_past_the_face_and_platens_follow_their_schedule(tmp_path):
    """k_w*pi*r^2*penetration against box platens; a centre that passes the face is pushed back out."""
    particles = [
        {"x": 0.0, "y": 0.0, "z": 0.0, "r": 0.001, "vx": 0.0, "vy": 0.0, "vz": -0.05},  # dives into the bottom
        {"x": 0.02, "y": 0.0, "z": 0.0, "r": 0.0015, "vx": 0.0, "vy": 0.0, "vz": 0.0},  # squeezed later
    ]
    steps = list(range(0, 251, 5))
    sc = write_scenario(tmp_path, particles, [], law=LAW,
                        loading={"platen_gap": 5e-4, "motion": "accelerate", "acceleration": 0.02},
                        time={"dt": DT, "steps": 250}, output={"every": 1, "snapshots": steps})
    y, r = run_both(tmp_path, sc)

    meta = json.loads((tmp_path / "yade" / "run.json").read_text())
    bottom0 = meta["platen_z0_m"]["bottom"]
    t = np.array(steps) * DT
    x, _ = trajectories(tmp_path / "yade", steps)
    below_face = x[:, 0, 2] - (bottom0 + 0.5 * 0.02 * t**2)
    assert below_face.min() < -0.3e-3, "the diving sphere's centre must pass the platen face"
    assert x[-1, 0, 2] > x[0, 0, 2] - 0.001, "and be pushed back out, not pulled through"
    assert_same_trajectories(tmp_path, steps)

    for col in ("top_force_N", "bottom_force_N"):
        assert y[col].max() > 0
        np.testing.assert_allclose(y[col].to_numpy(float), r[col].to_numpy(float), rtol=0,
                                   atol=1e-9 * r[col].abs().max())
    assert (y["top_force_N"] >= 0).all() and (y["bottom_force_N"] >= 0).all()
    np.testing.assert_allclose(y["platen_gap_m"].to_numpy(float), r["platen_gap_m"].to_numpy(float),
                               rtol=0, atol=1e-15)


# -------------------------------------------------------------------------------------- whole runs

SMOKE_TOLERANCE = 1e-9  # of the largest value of the column over the run


@pytest.fixture(scope="module")
def smoke_runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("yade_smoke")
    runs = {
        "reference": (root / "reference", "reference", ()),
        "yade": (root / "yade", "yade", ()),
        "yade-j2": (root / "yade-j2", "yade", ("--threads", "2")),
        "yade-nofix": (root / "yade-nofix", "yade", ("--set", 'engines.yade.contact_fix="none"')),
    }
    out = {}
    for label, (path, engine, extra) in runs.items():
        out[label] = (path, run_ok("smoke", engine, path, *extra))
    return out


def largest_differences(a: pd.DataFrame, b: pd.DataFrame) -> dict:
    out = {}
    for col in ("top_force_N", "bottom_force_N", "platen_gap_m", "kinetic_energy_J"):
        x, y = a[col].to_numpy(float), b[col].to_numpy(float)
        out[col] = float(np.abs(x - y).max() / np.abs(y).max())
    for col in ("bonds_intact", "bonds_broken_tension", "bonds_broken_compression"):
        out[col] = int((a[col].astype(int) - b[col].astype(int)).abs().max())
    return out


def test_smoke_matches_the_reference_to_round_off(smoke_runs):
    diff = largest_differences(smoke_runs["yade"][1], smoke_runs["reference"][1])
    assert smoke_runs["reference"][1]["bonds_broken_compression"].iloc[-1] > 0, "the test needs both kinds of break"
    for col in ("top_force_N", "bottom_force_N", "platen_gap_m", "kinetic_energy_J"):
        assert diff[col] < SMOKE_TOLERANCE, (col, diff)
    for col in ("bonds_intact", "bonds_broken_tension", "bonds_broken_compression"):
        assert diff[col] == 0, (col, diff)


def test_two_threads_agree_with_one(smoke_runs):
    diff = largest_differences(smoke_runs["yade-j2"][1], smoke_runs["yade"][1])
    for col in ("top_force_N", "bottom_force_N", "platen_gap_m", "kinetic_energy_J"):
        assert diff[col] < SMOKE_TOLERANCE, (col, diff)
    assert diff["bonds_intact"] == 0 and diff["bonds_broken_compression"] == 0
    meta = json.loads((smoke_runs["yade-j2"][0] / "run.json").read_text())
    assert meta["profile"]["threads"] == 2
    assert "-j2" in meta["command"] and meta["command_env"]["OMP_WAIT_POLICY"] == "passive"
    assert json.loads((smoke_runs["yade-j2"][0] / "raw" / "yade_info.json").read_text())["threads"] == 2


def test_the_contact_fix_changes_the_smoke_crush(smoke_runs):
    """Without it the platen forces differ from the paper's law by percents (docs/yade.md)."""
    diff = largest_differences(smoke_runs["yade-nofix"][1], smoke_runs["reference"][1])
    assert max(diff["top_force_N"], diff["bottom_force_N"]) > 1e-2
    meta = json.loads((smoke_runs["yade-nofix"][0] / "run.json").read_text())
    levels = {item["part"]: item["level"] for item in meta["fidelity"]}
    assert levels["repulsion"] == "approximated" and levels["bond_force"] == "exact"


def test_run_directory_is_rerunnable_by_hand_and_its_log_has_no_banners(smoke_runs, tmp_path):
    run = smoke_runs["yade"][0]
    log = (run / "log").read_text()
    assert "Welcome to Yade" not in log and "TCP python prompt" not in log
    assert "bonds intact" in log
    meta = json.loads((run / "run.json").read_text())
    assert {item["level"] for item in meta["fidelity"]} == {"exact"}
    copy = tmp_path / "copy"
    shutil.copytree(run, copy)
    (copy / "raw" / "series.csv").unlink()
    proc = subprocess.run(["sh", "inputs/rerun.sh"], cwd=copy, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert (copy / "raw" / "series.csv").read_text() == (run / "raw" / "series.csv").read_text()
    # an uncaught exception in the script makes YADE exit 1 (the runner turns any non-zero code into exit 3)
    (copy / "inputs" / "particles.csv").unlink()
    proc = subprocess.run(["sh", "inputs/rerun.sh"], cwd=copy, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1 and "particles.csv" in proc.stdout + proc.stderr


def test_a_blow_up_is_an_engine_failure_naming_the_step(tmp_path):
    # 30 times the stable dt: YADE itself would carry on; the script stops at the first output step after
    proc = demcross("run", "smoke", "--engine", "yade", "--out", tmp_path / "run", "--quiet", "--allow-unstable",
                    "--set", "time.dt=1.0")
    assert proc.returncode == 3, proc.stderr
    assert "blew up at step 10" in proc.stderr and "ten specimen sizes" in proc.stderr
    assert json.loads((tmp_path / "run" / "run.json").read_text())["status"] == "engine-failure"


@pytest.mark.slow
def test_paper_literal_matches_the_reference(tmp_path):
    y = run_ok("paper-literal", "yade", tmp_path / "yade")
    r = run_ok("paper-literal", "reference", tmp_path / "reference")
    diff = largest_differences(y, r)
    # The box platen's face is its centre +- half its thickness: its round-off (7e-18 m at 5 cm) is
    # 1e-12 of the micrometre penetrations of this run.
    for col in ("top_force_N", "bottom_force_N", "kinetic_energy_J"):
        assert diff[col] < 1e-10, (col, diff)
    assert diff["platen_gap_m"] < 1e-15
    assert diff["bonds_intact"] == 0
    meta = json.loads((tmp_path / "yade" / "run.json").read_text())
    assert meta["timings_s"]["yade_solve_s"] > 0


# ------------------------------------------------------------------------------------- bad input


def test_contact_fix_none_refuses_a_repulsion_stiffness_it_cannot_give(tmp_path):
    sc = write_scenario(tmp_path, pair_at(0.0, R1 + R2), [], law=LAW, time={"dt": DT, "steps": 2},
                        engines={"yade": {"contact_fix": "none"}})
    proc = demcross("run", sc, "--engine", "yade", "--out", tmp_path / "run", "--quiet")
    assert proc.returncode == 2
    assert "engines.yade.contact_fix" in proc.stderr and "repulsion_stiffness" in proc.stderr
    assert "Traceback" not in proc.stderr


@pytest.mark.parametrize("args, words", [
    (("--ranks", "2"), "--ranks"),
    (("--set", "engines.yade.contact_fix=\"sometimes\""), "engines.yade"),
    (("--set", "engines.yade.skin=1"), "engines.yade"),
])
def test_bad_yade_options_exit_2_naming_the_field(tmp_path, args, words):
    proc = demcross("run", "smoke", "--engine", "yade", "--out", tmp_path / "run", "--quiet", *args)
    assert proc.returncode == 2, proc.stderr
    assert words in proc.stderr and "Traceback" not in proc.stderr
