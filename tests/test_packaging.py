"""A normal (non-editable) install carries everything `demcross build liggghts` needs."""

from __future__ import annotations

import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from demcross.adapters import liggghts_build

REPO = Path(__file__).resolve().parent.parent


@pytest.mark.slow
@pytest.mark.engine("liggghts")
def test_a_wheel_install_in_a_fresh_venv_finds_the_same_liggghts_build(tmp_path):
    wheels = tmp_path / "wheels"
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(wheels), str(REPO)],
                   check=True, capture_output=True)
    (wheel,) = wheels.glob("demcross-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    for style in liggghts_build.style_files():
        assert f"demcross/styles/liggghts/{style.name}" in names
    for patch in liggghts_build.patch_files():
        assert f"demcross/templates/liggghts/patches/{patch.name}" in names

    venv = tmp_path / "fresh"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    install = subprocess.run([str(venv / "bin" / "python"), "-m", "pip", "install", "-q", str(wheel)],
                             capture_output=True, text=True)
    assert install.returncode == 0, install.stdout[-2000:] + install.stderr[-2000:]
    # the installed copy computes the same build key from its own files, so it finds the build made from
    # the repository (the real cache, not the test's isolated one)
    env = {"PATH": "/usr/bin:/bin", "HOME": str(Path.home()), "DEMCROSS_CACHE": str(liggghts_build.root().parent)}
    probe = subprocess.run(
        [str(venv / "bin" / "python"), "-c",
         "from demcross.adapters import liggghts_build as b; print(b.__file__); print(b.build_key())"],
        capture_output=True, text=True, env=env, cwd=tmp_path)
    location, key = probe.stdout.split()
    assert str(venv) in location
    assert key == liggghts_build.build_key()
    build = subprocess.run([str(venv / "bin" / "demcross"), "build", "liggghts"], capture_output=True, text=True,
                           env=env, cwd=tmp_path)
    assert build.returncode == 0, build.stdout + build.stderr
    assert key in build.stdout + build.stderr
    # and the installed copy runs a scenario end to end (every module it needs is in the wheel)
    run = subprocess.run([str(venv / "bin" / "demcross"), "run", "smoke", "--engine", "reference", "--out",
                          str(tmp_path / "run"), "--quiet", "--set", "time.steps=5", "--set", "output.snapshots=[]"],
                         capture_output=True, text=True, env=env, cwd=tmp_path)
    assert run.returncode == 0, run.stdout + run.stderr
    assert (tmp_path / "run" / "dataset.parquet").is_file() and (tmp_path / "run" / "response.parquet").is_file()
