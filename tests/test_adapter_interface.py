"""The adapter interface (adapters/base.py): frozen Profile with the one launcher, pure read_outputs
returning Results, the emulated-law hook recorded as data in run.json, and the law in one module."""

from __future__ import annotations

import ast
import dataclasses
import hashlib
import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from demcross.laws import nowicki as law
from demcross.adapters import emulation_overrides, get_adapter
from demcross.adapters.base import Job, Mpirun, Profile, Results
from demcross.adapters.yade import RADIAL_STRAIN_COLUMN, SERIES_COLUMNS, YadeOptions
from demcross.scenario import load_scenario, validate
from demcross.snapshots import read_particles_vtu
from demcross.specimen import build_specimen, read_specimen_folder
from helpers import run_ok, write_scenario

ROOT = Path(__file__).resolve().parent.parent


def tree_digest(folder: Path) -> dict[str, str]:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def job_of(run_dir: Path, engine: str) -> Job:
    """The Job of a finished run, rebuilt from its run.json and its own specimen files."""
    meta = json.loads((run_dir / "run.json").read_text())
    scenario = validate(meta["scenario"])
    adapter = get_adapter(engine)
    return Job(scenario=scenario, specimen=read_specimen_folder(run_dir / "inputs"), run_dir=run_dir,
               profile=adapter.default_profile(),
               platen_z0=(meta["platen_z0_m"]["bottom"], meta["platen_z0_m"]["top"]),
               options=adapter.parse_options(scenario))


# ----------------------------------------------------------------------------- profile


def test_profile_is_frozen_and_the_runner_derives_it_with_replace():
    profile = Profile(binary="yade")
    with pytest.raises(dataclasses.FrozenInstanceError):
        profile.ranks = 4
    assert dataclasses.replace(profile, threads=3).threads == 3 and profile.threads == 1
    runner = (ROOT / "demcross" / "runner.py").read_text()
    assert "setattr(profile" not in runner and "replace(adapter.default_profile()" in runner


def test_the_launcher_is_one_place():
    esys = dataclasses.replace(get_adapter("esys").default_profile(), ranks=2)
    argv, env = esys.launch(["esysparticle", "inputs/crush.py"], processes=3)
    assert argv == ["mpirun", "--oversubscribe", "-np", "3", "esysparticle", "inputs/crush.py"]
    assert env["OMPI_MCA_mpi_yield_when_idle"] == "1"
    serial = Profile(launcher=Mpirun())
    assert serial.launch(["liggghts", "-in", "deck"], {"A": "1"}) == (["liggghts", "-in", "deck"], {"A": "1"})
    argv, env = serial.launch(["liggghts"], processes=2)
    assert argv[:1] == ["mpirun"] and argv[-3:] == ["-np", "2", "liggghts"]
    assert "OMPI_MCA_mpi_yield_when_idle" in env
    assert Mpirun().argv(10_000) == ["mpirun", "--oversubscribe", "-np", "10000"]
    for name in ("yade", "esys", "liggghts"):  # no adapter writes an mpirun of its own
        source = (ROOT / "adapters" / f"{name}.py").read_text()
        assert '"mpirun"' not in source and "mpirun_env" not in source, name


def test_adapters_build_commands_through_the_profile(tmp_path):
    run = tmp_path / "run"
    job = Job(scenario=None, specimen=None, run_dir=run, profile=Profile(binary="/bin/true", ranks=2,
              launcher=Mpirun()), platen_z0=(0.0, 1.0))
    argv, env = get_adapter("liggghts").command(job)
    assert argv[:1] == ["mpirun"] and argv[argv.index("-np") + 1] == "2" and "/bin/true" in argv
    job = dataclasses.replace(job, profile=dataclasses.replace(job.profile, ranks=1))
    argv, env = get_adapter("liggghts").command(job)
    assert argv[0] == "/bin/true" and env == {}


def test_version_comes_from_the_profile():
    assert Profile(binary="sh", version_argv=("{binary}", "-c", "echo tool version 1.2.3"),
                   version_pattern=r"version (\S+)").version() == "1.2.3"
    assert Profile(binary="sh", version_argv=("{binary}", "-c", "exit 1")).version() is None
    assert Profile(binary="no-such-binary-here", version_argv=("{binary}", "--version")).version() is None
    assert Profile().version() is None


# ----------------------------------------------------------------------------- pure read_outputs


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("smoke") / "run"
    run_ok("smoke", "reference", out)
    return out


def test_read_outputs_is_pure_and_the_runner_writes_its_frames(smoke_run):
    job = job_of(smoke_run, "reference")
    before, fields = tree_digest(smoke_run), dict(vars(job))
    results = get_adapter("reference").read_outputs(job)
    assert tree_digest(smoke_run) == before
    assert vars(job) == fields and not hasattr(job, "engine_timings")
    assert isinstance(results, Results) and len(results) == len(results.dataset) == len(job.scenario.output_steps()) > 1
    with pytest.raises(dataclasses.FrozenInstanceError):
        results.dataset = None
    assert [f.step for f in results.snapshots] == job.scenario.output.snapshots
    # the runner adds the fragment columns (demcross/fragments.py, from the events): the adapter leaves them null
    derived = ["fragments", "largest_fragment_mass_fraction"]
    published = pd.read_parquet(smoke_run / "dataset.parquet")
    assert results.dataset[derived].isna().all().all() and published[derived].notna().all().all()
    pd.testing.assert_frame_equal(results.dataset.drop(columns=derived), published.drop(columns=derived))
    pd.testing.assert_frame_equal(results.events, pd.read_parquet(smoke_run / "events.parquet"))
    for frame in results.snapshots:  # what the runner wrote from the frames
        x, data = read_particles_vtu(smoke_run / "snapshots" / f"step_{frame.step:06d}.vtu")
        np.testing.assert_array_equal(x, frame.positions)
        np.testing.assert_array_equal(data["broken_bonds"], frame.broken_bonds)
        np.testing.assert_array_equal(data["velocity"], frame.extra["velocity"])
        np.testing.assert_array_equal(data["displacement"], frame.positions - job.specimen.positions)
        assert "fragment" in data and "fragment" not in frame.extra  # the runner's, not the adapter's


def test_yade_read_outputs_returns_frames_and_timings_without_writing(tmp_path):
    """Parsing only, from hand-written raw files (the engine tests run YADE itself)."""
    sc_path = write_scenario(tmp_path / "sc", [{"x": 0.0, "y": 0.0, "z": 0.0, "r": 0.001},
                                               {"x": 0.002, "y": 0.0, "z": 0.0, "r": 0.001}],
                             time={"dt": 1e-3, "steps": 4}, output={"every": 2, "snapshots": [4]})
    scenario = load_scenario(sc_path)
    run = tmp_path / "run"
    (run / "raw").mkdir(parents=True)
    rows = [[s, s * 1e-3, 0.5, 0.25, 0.004, 1, 0, 0, 0.0, 0.0] for s in (0, 2, 4)]
    pd.DataFrame(rows, columns=SERIES_COLUMNS + [RADIAL_STRAIN_COLUMN]).to_csv(run / "raw" / "series.csv", index=False)
    (run / "raw" / "snapshot_000004.csv").write_text(
        "x,y,z,vx,vy,vz,broken_bonds\n0,0,0,0,0,0,0\n0.002,0,0,1,0,0,0\n")
    (run / "raw" / "yade_info.json").write_text(json.dumps({"yade_solve_s": 1.5, "other": 2}))
    (run / "raw" / "breaks.txt").write_text("step i j mode x y z bond extension_m normal_force_N\n4 1 0 tension "
                                            "0.001 0 0 0 1e-3 2e-6\n")
    job = Job(scenario=scenario, specimen=build_specimen(scenario), run_dir=run, profile=Profile(binary="yade"),
              platen_z0=(-0.01, 0.01), options=YadeOptions())
    before = tree_digest(run)
    results = get_adapter("yade").read_outputs(job)
    assert tree_digest(run) == before and not (run / "snapshots").exists()
    assert dict(results.engine_timings) == {"yade_solve_s": 1.5}
    assert results.dataset["top_force_N"].tolist() == [0.5, 0.5, 0.5]
    (frame,) = results.snapshots
    assert frame.step == 4 and frame.extra["velocity"][1].tolist() == [1.0, 0.0, 0.0]
    # the break log, pair in either order, read into the events record
    assert results.events[["step", "bond", "i", "j", "mode"]].values.tolist() == [[4, 0, 0, 1, "tension"]]
    assert results.events["time_s"].tolist() == [4e-3] and results.events["normal_force_N"].tolist() == [2e-6]


# ----------------------------------------------------------------------------- the emulated law


def test_the_reference_takes_an_emulated_law_from_the_engines_adapter_only():
    tree = ast.parse((ROOT / "adapters" / "reference.py").read_text())
    imported = {node.module for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)}
    assert not any(m and m.endswith("esys") for m in imported)
    sc = load_scenario("smoke")
    sp = build_specimen(sc)
    esys = get_adapter("esys")
    emulated = esys.emulated_law(sc, sp, esys.parse_options(sc))
    assert emulated.engine == "esys" and emulated.break_after_acting
    assert len(emulated.bond_stiffness) == len(sp.bonds) and np.isinf(emulated.break_compression).all()
    assert len(emulated.repulsion_stiffness) == len(emulated.wall_stiffness) == sp.n
    for exact in ("reference", "yade", "liggghts"):
        adapter = get_adapter(exact)
        assert adapter.emulated_law(sc, sp, adapter.parse_options(sc)) is None
        assert emulation_overrides(exact) is None
    assert emulation_overrides("esys") == ['engines.reference.emulate="esys"',
                                           'engines.reference.integrator="symplectic-euler"']


def test_run_json_records_what_the_reference_emulates(tmp_path):
    particles = [{"x": 0.0, "y": 0.0, "z": 0.0, "r": 0.001}, {"x": 0.0025, "y": 0.0, "z": 0.0, "r": 0.0015}]
    sc = write_scenario(tmp_path / "sc", particles, [{"i": 0, "j": 1}], time={"dt": 0.001, "steps": 3})
    run_ok(sc, "reference", tmp_path / "paper")
    run_ok(sc, "reference", tmp_path / "emulated", *[w for arg in emulation_overrides("esys") for w in ("--set", arg)])
    paper = json.loads((tmp_path / "paper" / "run.json").read_text())
    emulated = json.loads((tmp_path / "emulated" / "run.json").read_text())
    assert paper["engine"]["name"] == emulated["engine"]["name"] == "reference"
    assert paper["engine"]["emulates"] is None and emulated["engine"]["emulates"] == "esys"
    kA = pd.read_csv(tmp_path / "emulated" / "inputs" / "bond_law.csv")["kA"]
    sc_loaded = load_scenario(sc)
    esys = get_adapter("esys")
    expected = esys.emulated_law(sc_loaded, build_specimen(sc_loaded), esys.parse_options(sc_loaded))
    np.testing.assert_array_equal(kA.to_numpy(), expected.bond_stiffness)
    approximated = {i["part"] for i in emulated["fidelity"] if i["level"] == "approximated"}
    assert {"bond_force", "break_compression", "wall_law"} <= approximated


# ----------------------------------------------------------------------------- the law, once


@pytest.mark.parametrize("module", ["nowicki.py", "parallel_bond.py", "shared.py"])
def test_law_imports_numpy_and_math_only(module):
    """Engine drivers copy a law's module (demcross/laws/) and shared.py next to them and import them under
    Debian's python: numpy, math and the shared module (relative in the package, plain beside a driver)."""
    tree = ast.parse((ROOT / "demcross" / "laws" / module).read_text())
    modules = {a.name.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    modules |= {n.module.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module}
    assert modules <= {"numpy", "math", "__future__", "shared"}


def test_law_rules_in_closed_form():
    r1, r2 = 0.001, 0.002
    assert law.pair_stiffness(1000.0, r1, r2) == 1000.0 * math.pi * r1**2
    assert law.sphere_wall_stiffness(1300.0, r2) == pytest.approx(1300.0 * math.pi * r2**2, rel=1e-15)
    tension, compression = law.bond_breaks(np.array([1e-3, 0.9e-3, -1e-3, 0.0]), 1e-3, 1e-3)
    assert tension.tolist() == [True, False, False, False]  # at the break distance exactly: broken
    assert compression.tolist() == [False, False, True, False]
    assert not law.bond_breaks(np.array([1.0]), math.inf, math.inf)[0].any()
    f = law.central_force(np.array([2.0]), np.array([0.5]), np.array([[0.0, 0.0, 3.0]]), np.array([3.0]))
    assert f.tolist() == [[0.0, 0.0, 1.0]]  # toward the second sphere when stretched
    pen_b, pen_t = law.platen_penetration(np.array([0.0005, -0.0005, 0.5]), 0.001, 0.0, 1.0)
    assert pen_b.tolist() == pytest.approx([0.0005, 0.0015, 0.0])  # a centre past the platen: r + depth
    assert pen_t.tolist() == [0.0, 0.0, 0.0]
    bottom, top = law.platen_heights(2.0, 0.0, 1.0, "accelerate", 0.1, 0.0)
    assert (float(bottom), float(top)) == (0.2, 0.8)
    assert float(law.platen_heights(2.0, 0.0, 1.0, "velocity", 0.0, 0.1)[1]) == 0.8
