"""LAMMPS from PyPI and the project's plugin, into a keyed cache.

    demcross build lammps [--force]

Two cached parts, each keyed by its inputs as the LIGGGHTS build is:

- the engine: a virtual environment of its own, <cache>/lammps/env-<env key>/, with the pinned `lammps`
  wheel (LAMMPS 22 Jul 2025, update 4: BPM, GRANULAR, OPENMP, PLUGIN, ...) and the `mpich` wheel that
  provides the libmpi.so.12 it links and MPICH's launchers (`mpiexec.gforker` starts the ranks). Its own
  environment, never the project's .venv: the mpich wheel puts MPICH's `mpiexec`/`mpirun` into the bin/
  of the environment it is installed in, and LIGGGHTS and ESyS-Particle are launched with Debian's Open
  MPI `mpirun`, which a user who activates the project's .venv must still find first. The env key hashes the
  pins only (the wheels are `py3-none`: any Python installs the same files).
- the plugin: styles/lammps/*.cpp compiled with Debian's g++ against the headers the lammps wheel ships
  (site-packages/lammps/include/lammps) and the mpich wheel's mpi.h, into
  <cache>/lammps/<key>/demcross_lammps.so, which a deck loads with `plugin load`. The key hashes the env
  key, the style sources, the compiler flags and the compiler's version.

<cache> is $DEMCROSS_CACHE or ~/.cache/demcross. BUILD.json in each folder marks a finished part and
records what the engine reports of itself (version line, installed packages), which run.json repeats.
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

from demcross.errors import EngineFailure
from demcross.specimen import cache_dir

PROJECT = Path(__file__).resolve().parent.parent
STYLES = PROJECT / "styles" / "lammps"
# headers of the LIGGGHTS styles the plugin includes (part of its build key): the servo walls (no engine API in
# them). Not contact_kinematics.h, rewritten for LIGGGHTS in 65c772e: the plugin has its verified copy in
# styles/lammps/
SHARED_HEADERS: tuple[Path, ...] = (PROJECT / "styles" / "liggghts" / "servo_walls.h",)

# The wheel calls itself unofficial: pinned, and its version and packages recorded in run.json.
PINS = ("lammps==2025.7.22.4.0", "mpich==5.0.2")
PLUGIN = "demcross_lammps.so"
# -DLAMMPS_*: the wheel's own compile-time flags (`lmp -h`, "Active compile time flags"), which the
# headers' type sizes depend on (LAMMPS_SMALLBIG: 32-bit tags, 64-bit step counts).
CXXFLAGS = ("-O3", "-fPIC", "-std=c++17", "-DNDEBUG", "-DLAMMPS_SMALLBIG", "-DLAMMPS_GZIP", "-DLAMMPS_JPEG")
CXX = "g++"
# What each law's deck needs from the plugin, checked when it is built: a probe deck per law, each style with
# the probe deck's line that uses it (bond_style and pair_style go before read_data, the others after it),
# and the newton and special_bonds settings of the law's deck.
REQUIRED_STYLES = {
    "nowicki": {
        "pair_style linear/area": "pair_style linear/area 1000",
        "bond_style linear/breakable": "bond_style linear/breakable 1000 0.001 none",
        "fix bond/rest_lengths": "fix l0 all bond/rest_lengths path bond_rest_lengths.bin",
        "fix platens": "fix p all platens path platen_path.bin stiffness 1000 sides -1 1 -1 1 servo 1 1 0 0.5 1e-6 -1 1",
        "fix grips": "fix g all grips path grip_path.bin top all bottom all",
        "compute bond/counts": "compute c all bond/counts",
    },
    "parallel-bond": {
        "pair_style linear/friction": "pair_style linear/friction 1000 1000 0.5",
        "bond_style parallel": "bond_style parallel 1000 1000 1 none 1e6 0",
        "fix bond/rest_lengths": "fix l0 all bond/rest_lengths path bond_rest_lengths.bin history 11",
        "fix pair/history": "fix h all pair/history",
        "fix platens": "fix p all platens path platen_path.bin stiffness 1000 sides -1 1 -1 1 servo 1 1 0 0.5 1e-6 -1 1 friction 0.5 1000",
        "fix grips": "fix g all grips path grip_path.bin top all bottom all velocity step",
        "fix damping/local": "fix d all damping/local 0.7",
        "compute bond/counts": "compute c all bond/counts",
    },
}
PROBE_SETTINGS = {"nowicki": ("newton on", "comm_modify mode single"),
                  "parallel-bond": ("newton off on", "comm_modify mode single vel yes")}


def root() -> Path:
    return cache_dir() / "lammps"


def _digest(parts: list[tuple[str, bytes]]) -> str:
    h = hashlib.sha256()
    for name, data in parts:
        h.update(name.encode() + b"\0" + hashlib.sha256(data).digest())
    return h.hexdigest()[:16]


def style_files() -> list[Path]:
    """The plugin's sources: styles/lammps/ and the LIGGGHTS styles' headers it includes (SHARED_HEADERS)."""
    return sorted(p for p in STYLES.iterdir() if p.suffix in (".cpp", ".h")) + list(SHARED_HEADERS)


def env_key() -> str:
    return _digest([("pins", "\n".join(PINS).encode())])


def env_dir() -> Path:
    return root() / f"env-{env_key()}"


def compiler_version() -> str:
    try:
        proc = subprocess.run([CXX, "--version"], capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.TimeoutExpired):
        return ""
    return proc.stdout.splitlines()[0] if proc.returncode == 0 and proc.stdout else ""


def build_key() -> str:
    parts = [("env", env_key().encode()), ("cxx", compiler_version().encode()),
             ("flags", "\n".join(CXXFLAGS).encode())]
    parts += [(f"style/{p.name}" if p.parent == STYLES else f"shared/{p.parent.name}/{p.name}", p.read_bytes())
              for p in style_files()]
    return _digest(parts)


def install_dir() -> Path:
    return root() / build_key()


@dataclass(frozen=True)
class Engine:
    """The installed engine: its binary, the folders it needs, what it says of itself."""

    lmp: Path            # the lmp executable (the ELF, not the wheel's Python wrapper)
    lib: Path            # the environment's lib/ with MPICH's libmpi.so.12: LD_LIBRARY_PATH
    mpiexec: Path        # MPICH's gforker mpiexec (ranks forked in its own process group)
    plugin: Path         # demcross_lammps.so
    version: str         # "22 Jul 2025 - Update 4"
    packages: tuple[str, ...]
    pins: tuple[str, ...]
    key: str

    def env(self) -> dict[str, str]:
        """The environment every lmp or mpiexec launch needs."""
        current = os.environ.get("LD_LIBRARY_PATH", "")
        return {"LD_LIBRARY_PATH": str(self.lib) + (":" + current if current else ""),
                # the wheel is built with OpenMP; the project's styles are serial: one thread per rank
                "OMP_NUM_THREADS": "1"}


def _site_packages(env: Path) -> Path:
    found = sorted(env.glob("lib/python3*/site-packages/lammps"))
    if not found:
        raise EngineFailure(f"no lammps package in {env}")
    return found[0].parent


def installed() -> Engine | None:
    """The cached engine and plugin for the current pins and styles, or None when not built."""
    folder, env = install_dir(), env_dir()
    try:
        info = json.loads((folder / "BUILD.json").read_text())
        engine_info = json.loads((env / "ENGINE.json").read_text())
        site = _site_packages(env)
    except (OSError, ValueError, EngineFailure):
        return None
    engine = Engine(lmp=site / "lammps" / "lmp", lib=env / "lib", mpiexec=env / "bin" / "mpiexec.gforker",
                    plugin=folder / PLUGIN, version=engine_info["version"],
                    packages=tuple(engine_info["packages"]), pins=tuple(engine_info["pins"]), key=info["key"])
    if all(os.access(p, os.X_OK) for p in (engine.lmp, engine.mpiexec)) and engine.plugin.is_file():
        return engine
    return None


class _Steps:
    """Prints each step and the elapsed time; names the failing step and the log."""

    def __init__(self, log: Path):
        self.log = log
        self.start = time.perf_counter()
        self.current = ""

    def say(self, text: str) -> None:
        print(f"[lammps build {time.perf_counter() - self.start:5.0f} s] {text}", file=sys.stderr, flush=True)

    def step(self, name: str) -> None:
        self.current = name
        self.say(name)
        with open(self.log, "a") as f:
            f.write(f"\n===== {name}\n")

    def run(self, argv: list[str], cwd: Path | None = None, env: dict | None = None) -> str:
        with open(self.log, "a") as f:
            f.write("$ " + " ".join(argv) + "\n")
        proc = subprocess.run(argv, cwd=cwd, capture_output=True, text=True, stdin=subprocess.DEVNULL,
                              env={**os.environ, **(env or {})})
        with open(self.log, "a") as f:
            f.write(proc.stdout + proc.stderr)
        if proc.returncode != 0:
            self.fail(f"`{' '.join(argv[:3])} ...` exited with code {proc.returncode}")
        return proc.stdout

    def fail(self, why: str):
        raise EngineFailure(f"LAMMPS build failed at step '{self.current}': {why}; full log: {self.log}")


def build(force: bool = False) -> str:
    root().mkdir(parents=True, exist_ok=True)
    with open(root() / "build.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # a second build waits for the first
        return _build(force)


def _build(force: bool) -> str:
    if not force and installed() is not None:
        return f"lammps: up to date ({install_dir() / PLUGIN})"
    if shutil.which(CXX) is None:
        raise EngineFailure(f"the LAMMPS plugin build needs `{CXX}` (Debian package g++; ./run.sh setup installs it)")
    t0 = time.perf_counter()
    env = env_dir()
    env_log = root() / f"env-{env_key()}.log"
    if force or not (env / "ENGINE.json").is_file():
        _install_engine(_Steps(env_log), env)
    folder = install_dir()
    shutil.rmtree(folder, ignore_errors=True)
    folder.mkdir(parents=True)
    steps = _Steps(folder / "build.log")
    _compile_plugin(steps, env, folder)
    elapsed = time.perf_counter() - t0
    info = {"key": build_key(), "env_key": env_key(), "pins": list(PINS), "cxx": compiler_version(),
            "cxxflags": list(CXXFLAGS), "styles": [p.name for p in style_files()],
            "build_seconds": round(elapsed, 1), "loadavg": os.getloadavg()}
    (folder / "BUILD.json").write_text(json.dumps(info, indent=2) + "\n")
    steps.say(f"done in {elapsed:.0f} s")
    return f"lammps: built in {elapsed:.0f} s ({folder / PLUGIN})"


def _install_engine(steps: _Steps, env: Path) -> None:
    """A fresh virtual environment with the pinned wheels, then what its lmp says of itself."""
    shutil.rmtree(env, ignore_errors=True)
    steps.step(f"virtual environment {env}")
    steps.run([sys.executable, "-m", "venv", str(env)])
    steps.step(f"pip install {' '.join(PINS)}")
    steps.run([str(env / "bin" / "python"), "-m", "pip", "install", "--no-input", "--disable-pip-version-check",
               "--no-deps", *PINS])
    site = _site_packages(env)
    lmp = site / "lammps" / "lmp"
    steps.step("lmp -h")
    text = steps.run([str(lmp), "-h"], cwd=env, env={"LD_LIBRARY_PATH": str(env / "lib"), "OMP_NUM_THREADS": "1"})
    info = {"pins": list(PINS), **describe(text)}
    (env / "ENGINE.json").write_text(json.dumps(info, indent=2) + "\n")


def describe(help_text: str) -> dict:
    """The version line, the LAMMPS_VERSION string and the installed packages from `lmp -h`."""
    lines = help_text.splitlines()
    head = next((x for x in lines if "Large-scale Atomic/Molecular Massively Parallel Simulator" in x), "")
    version = head.split(" - ", 1)[1].strip() if " - " in head else ""
    release = version.split(" - ")[0].strip()
    packages: list[str] = []
    if "Installed packages:" in lines:
        for line in lines[lines.index("Installed packages:") + 1:]:
            if not line.strip():
                if packages:
                    break
                continue
            packages += line.split()
    compile_flags = [x.strip() for x in lines if re.fullmatch(r"\s*-D\w+", x)]
    return {"version": version, "release": release, "packages": packages, "compile_flags": compile_flags}


def _compile_plugin(steps: _Steps, env: Path, folder: Path) -> None:
    site = _site_packages(env)
    release = json.loads((env / "ENGINE.json").read_text())["release"]
    includes = [f"-I{site / 'lammps' / 'include' / 'lammps'}", f"-I{env / 'include'}", f"-I{STYLES}"]
    sources = [p for p in style_files() if p.suffix == ".cpp" and p.parent == STYLES]
    steps.step(f"compile {len(sources)} styles ({CXX} {' '.join(CXXFLAGS)})")
    objects = folder / "objects"
    objects.mkdir()

    def compile_one(source: Path) -> Path:
        target = objects / (source.stem + ".o")
        steps.run([CXX, *CXXFLAGS, f"-DDEMCROSS_LAMMPS_VERSION=\"{release}\"", *includes, "-c", str(source),
                   "-o", str(target)])
        return target

    with ThreadPoolExecutor(max_workers=os.cpu_count() or 1) as pool:
        built = list(pool.map(compile_one, sources))
    steps.step("link")
    steps.run([CXX, "-shared", "-o", str(folder / PLUGIN), *map(str, built)])
    shutil.rmtree(objects)
    steps.step("load the plugin and every style in LAMMPS")
    for model in REQUIRED_STYLES:
        error = probe_plugin(env, folder / PLUGIN, model)
        if error:
            steps.fail(f"the {model} probe deck failed: {error}")


def probe_plugin(env: Path, plugin: Path, model: str = "nowicki") -> str | None:
    """Loads the plugin into the environment's lmp and runs a two-atom deck that uses every style
    REQUIRED_STYLES lists for law `model`; returns LAMMPS' error line (None: every style is there and runs)."""
    import numpy as np

    from .liggghts import write_rest_lengths

    lmp = _site_packages(env) / "lammps" / "lmp"
    with tempfile.TemporaryDirectory(prefix="demcross-lammps-probe-") as tmp:
        tmp = Path(tmp)
        (tmp / "specimen.data").write_text(
            "probe\n\n2 atoms\n1 bonds\n1 atom types\n1 bond types\n\n-0.01 0.01 xlo xhi\n"
            "-0.01 0.01 ylo yhi\n-0.01 0.01 zlo zhi\n\nBond Coeffs\n\n1\n\nAtoms\n\n1 1 0 0 0 0.002 1000 1\n"
            "2 1 0.002 0 0 0.002 1000 1\n\nBonds\n\n1 1 1 2\n")
        write_rest_lengths(2, np.array([[0, 1]]), np.array([0.002]), tmp / "bond_rest_lengths.bin")
        np.array([[-1.0, 1.0]]).tofile(tmp / "platen_path.bin")
        np.array([[0.0, 0.0]]).tofile(tmp / "grip_path.bin")
        styles = REQUIRED_STYLES[model]
        before = [v for k, v in styles.items() if k.startswith(("pair_style", "bond_style"))]
        after = [v for k, v in styles.items() if not k.startswith(("pair_style", "bond_style"))]
        deck = ["units si", "atom_style hybrid sphere bond", "atom_modify map array", "boundary m m m",
                *PROBE_SETTINGS[model], f"plugin load {plugin}", *before, "special_bonds lj/coul 1.0 1.0 1.0",
                "read_data specimen.data", "pair_coeff * *", *after, "run 0"]
        (tmp / "probe.in").write_text("\n".join(deck) + "\n")
        proc = subprocess.run([str(lmp), "-in", "probe.in", "-log", "none", "-echo", "screen"], cwd=tmp,
                              capture_output=True, text=True, errors="replace", timeout=60, stdin=subprocess.DEVNULL,
                              env={**os.environ, "LD_LIBRARY_PATH": str(env / "lib"), "OMP_NUM_THREADS": "1"})
        out = proc.stdout + proc.stderr
    if proc.returncode == 0 and "ERROR" not in out:
        return None
    return next((line.strip() for line in out.splitlines() if "ERROR" in line), out.strip()[-300:])
