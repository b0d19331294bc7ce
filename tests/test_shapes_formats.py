"""Specimen shapes carved from a packing, and packing files written by YADE, LIGGGHTS and gengeo."""

from __future__ import annotations

import math
import subprocess
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from demcross.errors import InputError
from demcross.formats import read_particles
from demcross.scenario import load_scenario
from demcross.specimen import DEBIAN_PYTHON, build_specimen
from helpers import demcross, write_scenario

R = 0.001


def lattice(n: tuple[int, int, int], r: float = R) -> list[dict]:
    """Touching equal spheres on a simple-cubic lattice, corner sphere at (r, r, r)."""
    return [{"x": r + 2 * r * i, "y": r + 2 * r * j, "z": r + 2 * r * k, "r": r}
            for k in range(n[2]) for j in range(n[1]) for i in range(n[0])]


def specimen_of(tmp_path, particles, **specimen):
    path = write_scenario(tmp_path, particles, specimen={"bond_tolerance": 1e-6, **specimen})
    return build_specimen(load_scenario(path))


def test_box_keeps_the_packing_bit_for_bit(tmp_path):
    box = specimen_of(tmp_path / "a", lattice((3, 3, 3)))
    same = specimen_of(tmp_path / "b", lattice((3, 3, 3)), shape="box")
    assert box.hash == same.hash and box.n == 27
    geom = box.extra["geometry"]
    assert geom.height_m == pytest.approx(6 * R, rel=1e-12)
    assert geom.cross_section_m2 == pytest.approx((6 * R) ** 2, rel=1e-12)


def test_cylinder_keeps_centres_inside_and_bonds_between_kept(tmp_path):
    full = specimen_of(tmp_path / "full", lattice((5, 5, 3)))
    cyl = specimen_of(tmp_path / "cyl", lattice((5, 5, 3)), shape="cylinder")
    # region 10R x 10R x 6R, axis through (5R, 5R): centres at (1+2i)R, inside when rho <= 5R
    rho = np.hypot(full.positions[:, 0] - 5 * R, full.positions[:, 1] - 5 * R)
    expected = rho <= 5 * R * (1 + 1e-12)
    assert cyl.n == int(expected.sum()) == 3 * 21  # the 4 corners of every 5x5 layer are cut
    kept_ids = set(full.ids[expected].tolist())
    assert set(cyl.ids.tolist()) == kept_ids
    # every bond of the full lattice between two kept spheres, and no other
    full_pairs = {(int(full.ids[i]), int(full.ids[j])) for i, j in full.bonds}
    want = {p for p in full_pairs if p[0] in kept_ids and p[1] in kept_ids}
    got = {(int(cyl.ids[i]), int(cyl.ids[j])) for i, j in cyl.bonds}
    assert got == want and len(got) < len(full_pairs)
    geom = cyl.extra["geometry"]
    assert geom.diameter_m == pytest.approx(10 * R) and geom.cross_section_m2 == pytest.approx(math.pi * 25 * R * R)


def test_disc_axis_x_diameter_z_thickness_x(tmp_path):
    disc = specimen_of(tmp_path, lattice((2, 5, 5)), shape="disc")
    # region 4R x 10R x 10R: the circle in the y-z plane of diameter 10R, both x layers
    assert disc.n == 2 * 21
    yz = np.hypot(disc.positions[:, 1] - 5 * R, disc.positions[:, 2] - 5 * R)
    assert yz.max() <= 5 * R * (1 + 1e-12)
    geom = disc.extra["geometry"]
    assert geom.diameter_m == pytest.approx(10 * R) and geom.thickness_m == pytest.approx(4 * R)
    assert geom.cross_section_m2 == pytest.approx(40 * R * R)


def test_shapes_carve_a_generated_packing(tmp_path):
    sc = load_scenario("smoke", ["specimen.shape=cylinder"])
    cyl, box = build_specimen(sc), build_specimen(load_scenario("smoke"))
    assert 2 <= cyl.n < box.n
    rho = np.hypot(cyl.positions[:, 0] - 0.0075, cyl.positions[:, 1] - 0.0075)
    assert rho.max() <= 0.0075


@pytest.mark.parametrize("shape, particles", [
    # x edge 6R, y edge 2R: a cylinder of diameter 6R does not fit
    ("cylinder", [{"x": R, "y": R, "z": R, "r": R}, {"x": 5 * R, "y": R, "z": R, "r": R}]),
    ("disc", lattice((1, 1, 2))),  # diameter = z edge 4R > y edge 2R
])
def test_shape_that_does_not_fit_is_refused(tmp_path, shape, particles):
    path = write_scenario(tmp_path, particles, specimen={"shape": shape, "bond_tolerance": 1e-6})
    proc = demcross("specimen", path)
    assert proc.returncode == 2, proc.stderr
    assert "specimen.shape" in proc.stderr and "does not fit" in proc.stderr, proc.stderr
    assert "Traceback" not in proc.stderr


def test_shape_leaving_fewer_than_two_spheres_is_refused(tmp_path):
    # four corner spheres of a 10R square lie 5.66R from its centre, outside the cylinder of radius 5R
    lone = [{"x": R, "y": R, "z": R, "r": R}, {"x": 9 * R, "y": 9 * R, "z": R, "r": R},
            {"x": R, "y": 9 * R, "z": R, "r": R}, {"x": 9 * R, "y": R, "z": R, "r": R},
            {"x": 5 * R, "y": 5 * R, "z": R, "r": R}]
    path = write_scenario(tmp_path, lone, specimen={"shape": "cylinder", "bond_tolerance": 1e-6})
    proc = demcross("specimen", path)
    assert proc.returncode == 2, proc.stderr
    assert "leaves 1 sphere" in proc.stderr and "at least 2" in proc.stderr and "Traceback" not in proc.stderr


# ----------------------------------------------------------------------------- formats

SPHERES = [(0.001, 0.001, 0.001, 0.001), (0.003, 0.001, 0.001, 0.001), (0.002, 0.0027, 0.0015, 0.0008),
           (0.0015, 0.0012, 0.003, 0.00075)]


def csv_specimen(tmp_path):
    return specimen_of(tmp_path / "csv", [dict(zip("xyzr", s)) for s in SPHERES])


def file_specimen(tmp_path, path: Path, fmt: str):
    scenario = tmp_path / f"{fmt}.toml"
    scenario.write_text(f'name = "f"\n[specimen]\nfile = "{path.name}"\nformat = "{fmt}"\nbond_tolerance = 1e-6\n')
    return build_specimen(load_scenario(scenario))


def assert_same_specimen(a, b):
    assert a.hash == b.hash
    np.testing.assert_array_equal(a.positions, b.positions)
    np.testing.assert_array_equal(a.radii, b.radii)
    np.testing.assert_array_equal(a.bonds, b.bonds)


@pytest.mark.engine("yade")
def test_yade_export_text_gives_the_csv_specimen(tmp_path):
    script = tmp_path / "export.py"
    script.write_text(
        "from yade import export\n"
        f"for x, y, z, r in {SPHERES!r}:\n"
        "    O.bodies.append(sphere((x, y, z), r))\n"
        "export.text('packing.txt')\n"
    )
    proc = subprocess.run(["yade", "-n", "-x", str(script)], cwd=tmp_path, capture_output=True, text=True,
                          timeout=120, stdin=subprocess.DEVNULL)
    assert proc.returncode == 0, proc.stderr[-2000:]
    text = (tmp_path / "packing.txt").read_text()
    assert text.startswith("#")  # YADE's own header comment is part of what is read
    assert_same_specimen(file_specimen(tmp_path, tmp_path / "packing.txt", "yade-text"), csv_specimen(tmp_path))


@pytest.mark.engine("liggghts")
def test_liggghts_write_data_gives_the_csv_specimen(tmp_path):
    from demcross.adapters import get_adapter

    adapter = get_adapter("liggghts")
    binary = adapter.probe(adapter.default_profile()).binary
    lines = ["atom_style sphere", "atom_modify map array", "boundary f f f", "newton off", "units si",
             "region box block -0.01 0.01 -0.01 0.01 -0.01 0.01 units box", "create_box 1 box"]
    for k, (x, y, z, r) in enumerate(SPHERES, start=1):
        lines += [f"create_atoms 1 single {x!r} {y!r} {z!r} units box",
                  f"set atom {k} diameter {2 * r!r} density 1000"]
    lines.append("write_data packing.data")
    (tmp_path / "w.in").write_text("\n".join(lines) + "\n")
    proc = subprocess.run([binary, "-in", "w.in", "-log", "none", "-screen", "/dev/null"], cwd=tmp_path,
                          capture_output=True, text=True, timeout=120, stdin=subprocess.DEVNULL)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert "Velocities" in (tmp_path / "packing.data").read_text()  # the all-zero section: at rest
    assert_same_specimen(file_specimen(tmp_path, tmp_path / "packing.data", "liggghts-data"), csv_specimen(tmp_path))


def test_gengeo_geo_file_gives_the_csv_specimen(tmp_path):
    # gengeo runs under Debian's python, never in this process
    probe = subprocess.run([DEBIAN_PYTHON, "-c", "import gengeo"], capture_output=True)
    if probe.returncode != 0:
        pytest.skip("python3-gengeo is not installed for Debian's /usr/bin/python3")
    script = tmp_path / "geo.py"
    script.write_text(
        "from gengeo import MNTable3D, Sphere, Vector3\n"
        "mnt = MNTable3D(Vector3(-0.01, -0.01, -0.01), Vector3(0.02, 0.02, 0.02), 0.0025, 1)\n"
        f"for x, y, z, r in {SPHERES!r}:\n"
        "    mnt.insert(Sphere(Vector3(x, y, z), r), 0)\n"
        "mnt.generateBonds(0, 1e-5, 0)\n"
        "mnt.write('packing.geo', 1)\n"
    )
    proc = subprocess.run([DEBIAN_PYTHON, str(script)], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert (tmp_path / "packing.geo").read_text().startswith("LSMGeometry")
    assert_same_specimen(file_specimen(tmp_path, tmp_path / "packing.geo", "esys-geo"), csv_specimen(tmp_path))


SECRET = "s3cr3t-content"


@pytest.mark.parametrize("fmt, text, line", [
    ("yade-text", f"#format x_y_z_r\n0 0 0 0.001\n0 0 {SECRET} 0.001\n", 3),
    ("yade-text", f"0 0 0 0.001 {SECRET}\n", 1),
    ("liggghts-data", f"title\n\n2 atoms\n\nAtoms\n\n1 1 0.002 1000 0 0 0\n2 1 0.002 1000 0 0 {SECRET}\n", 8),
    ("liggghts-data", "title\n\n2 atoms\n\nAtoms\n\n1 1 0.002 1000 0 0 0\n2 1 0.002 1000 0 0\n", 8),
    ("esys-geo", f"LSMGeometry 1.2\nBeginParticles\nSimple\n2\n0 0 0 0.001 0 0\n0 0 nan 0.001 1 0\nEndParticles\n", 6),
    ("esys-geo", f"LSMGeometry 1.2\nBeginParticles\nSimple\n2\n0 0 0 0.001 0 0\n{SECRET}\n", 6),
])
def test_unparsable_row_is_refused_naming_file_and_line(tmp_path, fmt, text, line):
    path = tmp_path / "packing.dat"
    path.write_text(text)
    with pytest.raises(InputError) as err:
        read_particles(path, fmt)
    message = str(err.value)
    assert f"packing.dat line {line}" in message and fmt in message
    assert SECRET not in message


@pytest.mark.parametrize("fmt, text, words", [
    ("liggghts-data", "title\n\n3 atoms\n\nAtoms\n\n1 1 0.002 1000 0 0 0\n", ["3 atoms", "holds 1"]),
    ("liggghts-data", "title\n\n1 atoms\n", ["no Atoms section"]),
    ("esys-geo", "not a geo file\n", ["LSMGeometry"]),
    ("yade-text", "# only a comment\n", ["no spheres"]),
    ("yade-text", "0 0 0 -0.001\n", ["radius", "> 0"]),
])
def test_malformed_files_are_refused(tmp_path, fmt, text, words):
    path = tmp_path / "packing.dat"
    path.write_text(text)
    with pytest.raises(InputError) as err:
        read_particles(path, fmt)
    assert all(w in str(err.value) for w in words), str(err.value)


def test_unknown_format_is_refused_with_exit_2(tmp_path):
    path = write_scenario(tmp_path, [dict(zip("xyzr", s)) for s in SPHERES], specimen={"format": "xyz"})
    proc = demcross("specimen", path)
    assert proc.returncode == 2 and "specimen.format" in proc.stderr and "'xyz'" in proc.stderr, proc.stderr


def test_format_without_file_is_refused():
    proc = demcross("specimen", "smoke", "--set", "specimen.format=yade-text")
    assert proc.returncode == 2 and "format of `file`" in proc.stderr and "Traceback" not in proc.stderr, proc.stderr
