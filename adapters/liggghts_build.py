"""Builds LIGGGHTS-PUBLIC 3.8.0 from Debian's source with the project's styles, into a keyed cache.

    demcross build liggghts [--force]

Steps: fetch Debian's orig tarball with `apt-get source --download-only` through a deb-src copy of
this system's own apt sources, made in a temporary folder (no host name is written anywhere); check
its sha256 against the .dsc; unpack; apply templates/liggghts/patches/*.patch (gcc-12 fixes); drop
dump_mesh_vtk (it includes VTK headers unconditionally); copy styles/liggghts/* into src/; CMake;
make -j$(nproc); install bin/liggghts and lib/libliggghts.so.

The install folder is  <cache>/liggghts/<key>/  where <cache> is $DEMCROSS_CACHE or ~/.cache/demcross
and <key> hashes everything that goes into the build (tarball sha256, patches, removed files, style
sources, CMake flags): a second call with the same inputs finds <key>/BUILD.json and does nothing.
The unpacked, configured tree is kept in <cache>/liggghts/tree-<base key> (base key = tarball, patches,
removed files, flags), so a build after a style change recompiles only what changed (~1-2 min instead
of ~6). Compiler output goes to <key>/build.log; the user sees each step and the elapsed time.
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
import tarfile
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from demcross.errors import EngineFailure
from demcross.specimen import cache_dir

PROJECT = Path(__file__).resolve().parent.parent
STYLES = PROJECT / "styles" / "liggghts"
PATCHES = PROJECT / "templates" / "liggghts" / "patches"

SOURCE_PACKAGE = "liggghts"
ORIG_TARBALL = "liggghts_3.8.0+repack1.orig.tar.xz"
ORIG_SHA256 = "c18721d9a870c5170f03b91e4f1ffe13335c66ed1f0ff2c64ebd3be91c37867a"
TREE_TOP = "LIGGGHTS-PUBLIC-3.8.0"
REMOVED_FILES = ("src/dump_mesh_vtk.cpp", "src/dump_mesh_vtk.h")
CMAKE_FLAGS = ("-DCMAKE_BUILD_TYPE=Release",)

@dataclass(frozen=True)
class RequiredStyle:
    """A style (or keyword) of styles/liggghts/ that a deck uses, as a user's own binary (DEMCROSS_LIGGGHTS) is
    probed for it: the probe deck's lines that use it, whether they go before read_data, the load cases'
    boundary parts it writes (demcross/loadcases/ PARTS) and the laws (law.model) whose deck uses it; None:
    every case, every law."""
    lines: tuple[str, ...]
    parts: tuple[str, ...] | None = None
    laws: tuple[str, ...] | None = None
    before_read_data: bool = False

    def needed_by(self, law: str, parts) -> bool:
        """Whether a run of this law whose case is made of these boundary parts needs the style."""
        return (self.laws is None or law in self.laws) and (self.parts is None or bool(set(parts) & set(self.parts)))


NOWICKI, PARALLEL_BOND = ("nowicki",), ("parallel-bond",)
# In deck order (templates/liggghts/deck.in, parallel_bond.in).
REQUIRED_STYLES = {
    "pair_style linear/area": RequiredStyle(("pair_style linear/area 1000",), laws=NOWICKI, before_read_data=True),
    "bond_style linear/breakable": RequiredStyle(("bond_style linear/breakable 1000 0.001 none log breaks",), laws=NOWICKI,
                                                 before_read_data=True),
    "pair_style linear/friction": RequiredStyle(("pair_style linear/friction 1000 1000 0.3",), laws=PARALLEL_BOND,
                                                before_read_data=True),
    "bond_style parallel": RequiredStyle(("bond_style parallel 1000 1000 1 none none 0",), laws=PARALLEL_BOND,
                                         before_read_data=True),
    "fix bond/rest_lengths": RequiredStyle(("fix l0 all bond/rest_lengths path bond_rest_lengths.bin",)),
    "fix pair/history": RequiredStyle(("fix contacts all pair/history",), laws=PARALLEL_BOND),
    "fix platens": RequiredStyle(("fix p all platens path platen_path.bin stiffness 1000",)),
    "fix platens ... sides": RequiredStyle(("fix s all platens path platen_path.bin stiffness 1000 sides -1 1 -1 1",),
                                           parts=("side_walls",)),
    "fix platens ... servo": RequiredStyle(
        ("fix sv all platens path platen_path.bin stiffness 1000 sides -1 1 -1 1 servo 1 1 0 0.5 1e-6 -1 1",),
        parts=("servo_walls",)),
    "fix platens ... friction": RequiredStyle(("fix f all platens path platen_path.bin stiffness 1000 friction 0.3 1000",),
                                              laws=PARALLEL_BOND),
    "fix grips": RequiredStyle(("group top id 1", "group bottom id 2",
                                "fix g all grips path grip_path.bin top top bottom bottom"), parts=("grips",),
                               laws=NOWICKI),
    "fix grips ... velocity step": RequiredStyle(
        ("group top id 1", "group bottom id 2", "fix gv all grips path grip_path.bin top top bottom bottom velocity step"),
        parts=("grips",), laws=PARALLEL_BOND),
    "fix damping/local": RequiredStyle(("fix damping all damping/local 0.5",), laws=PARALLEL_BOND),
    "compute bond/counts": RequiredStyle(("compute c all bond/counts",)),
}
# each law's probe deck settings before its styles (as its deck has them)
PROBE_SETTINGS = {"nowicki": ("newton on",), "parallel-bond": ("newton off on", "communicate single vel yes")}


def root() -> Path:
    return cache_dir() / "liggghts"


def style_files() -> list[Path]:
    return sorted(p for p in STYLES.iterdir() if p.suffix in (".cpp", ".h"))


def patch_files() -> list[Path]:
    return sorted(PATCHES.glob("*.patch"))


def _digest(parts: list[tuple[str, bytes]]) -> str:
    h = hashlib.sha256()
    for name, data in parts:
        h.update(name.encode() + b"\0" + hashlib.sha256(data).digest())
    return h.hexdigest()[:16]


def base_key() -> str:
    parts = [("orig", ORIG_SHA256.encode()), ("removed", "\n".join(REMOVED_FILES).encode()),
             ("cmake", "\n".join(CMAKE_FLAGS).encode())]
    parts += [(f"patch/{p.name}", p.read_bytes()) for p in patch_files()]
    return _digest(parts)


def build_key() -> str:
    parts = [("base", base_key().encode())] + [(f"style/{p.name}", p.read_bytes()) for p in style_files()]
    return _digest(parts)


def install_dir() -> Path:
    return root() / build_key()


def built_binary() -> Path | None:
    """The cached binary for the current inputs, or None if it has not been built."""
    folder = install_dir()
    binary = folder / "bin" / "liggghts"
    if (folder / "BUILD.json").is_file() and os.access(binary, os.X_OK):
        return binary
    return None


class _Steps:
    """Prints each step and the elapsed time; names the failing step and the log."""

    def __init__(self, log: Path):
        self.log = log
        self.start = time.perf_counter()
        self.current = ""

    def say(self, text: str) -> None:
        print(f"[liggghts build {time.perf_counter() - self.start:6.0f} s] {text}", file=sys.stderr, flush=True)

    def step(self, name: str) -> None:
        self.current = name
        self.say(name)
        with open(self.log, "a") as f:
            f.write(f"\n===== {name}\n")

    def run(self, argv: list[str], cwd: Path, env: dict | None = None, ok_codes=(0,), watch_percent=False) -> int:
        with open(self.log, "a") as f:
            f.write("$ " + " ".join(argv) + "\n")
            f.flush()
            proc = subprocess.Popen(argv, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                    stdin=subprocess.DEVNULL, env={**os.environ, **(env or {})}, text=True)
            last_report = time.perf_counter()
            for line in proc.stdout:
                f.write(line)
                if watch_percent and time.perf_counter() - last_report > 30:
                    m = re.match(r"\[\s*(\d+)%\]", line)
                    if m:
                        self.say(f"{self.current}: {m.group(1)} %")
                        last_report = time.perf_counter()
            rc = proc.wait()
        if rc not in ok_codes:
            self.fail(f"`{' '.join(argv[:3])} ...` exited with code {rc}")
        return rc

    def fail(self, why: str):
        raise EngineFailure(f"LIGGGHTS build failed at step '{self.current}': {why}; full log: {self.log}")


def fetch_source(steps: _Steps, dest: Path) -> Path:
    """Debian's orig tarball into dest (cached, checked against its sha256)."""
    tarball = dest / ORIG_TARBALL
    if tarball.is_file() and _sha256(tarball) == ORIG_SHA256:
        steps.say(f"source: {tarball} (cached)")
        return tarball
    steps.step("fetch Debian source (apt-get source --download-only liggghts)")
    system_sources = Path("/etc/apt/sources.list.d/debian.sources")
    if not system_sources.is_file():
        steps.fail(f"{system_sources} not found: this build needs a Debian system's apt sources")
    with tempfile.TemporaryDirectory(prefix="demcross-apt-") as tmp:
        tmp = Path(tmp)
        (tmp / "parts").mkdir()
        (tmp / "lists" / "partial").mkdir(parents=True)
        # The system's own sources, with Types: deb -> deb-src: no host name is written by us.
        text = re.sub(r"^Types:\s*deb\s*$", "Types: deb-src", system_sources.read_text(), flags=re.M)
        (tmp / "parts" / "debian-src.sources").write_text(text)
        apt = ["apt-get", "-o", "Dir::Etc::SourceList=/dev/null", "-o", f"Dir::Etc::SourceParts={tmp / 'parts'}",
               "-o", f"Dir::State::Lists={tmp / 'lists'}"]
        if os.geteuid() == 0:  # the downloads land in a folder the _apt user cannot enter
            apt += ["-o", "APT::Sandbox::User=root"]
        steps.run(apt + ["update"], cwd=tmp)
        # The Debian packaging tarball of this version is missing on the mirrors (404), so apt-get
        # exits non-zero; only the orig tarball is needed and its checksum decides.
        steps.run(apt + ["source", "--download-only", SOURCE_PACKAGE], cwd=tmp, ok_codes=range(256))
        got = tmp / ORIG_TARBALL
        if not got.is_file():
            steps.fail(f"apt-get source did not fetch {ORIG_TARBALL}")
        digest = _sha256(got)
        if digest != ORIG_SHA256:
            steps.fail(f"{ORIG_TARBALL} has sha256 {digest}, expected {ORIG_SHA256}")
        dest.mkdir(parents=True, exist_ok=True)
        shutil.copy2(got, tarball)
    return tarball


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def extract_source(tar: tarfile.TarFile, dest: Path) -> None:
    """Unpack a source tarball into dest with tarfile's "data" filter, or, on a Python without it (Debian
    12's own 3.11.2: the filter came with 3.11.4), after the same refusals made by hand: no member outside
    dest (absolute names, "..", links that lead out), no device or FIFO."""
    if hasattr(tarfile, "data_filter"):
        tar.extractall(dest, filter="data")
        return
    root = dest.resolve()
    for member in tar.getmembers():
        target = (root / member.name).resolve()
        if not target.is_relative_to(root) or not (member.isfile() or member.isdir() or member.issym()
                                                   or member.islnk()):
            raise EngineFailure(f"source tarball member {member.name!r} would be written outside {dest} "
                                "or is a device: refused")
        if member.issym() and not (target.parent / member.linkname).resolve().is_relative_to(root):
            raise EngineFailure(f"source tarball link {member.name!r} -> {member.linkname!r} leads outside {dest}")
        if member.islnk() and not (root / member.linkname).resolve().is_relative_to(root):
            raise EngineFailure(f"source tarball hard link {member.name!r} -> {member.linkname!r} leads outside {dest}")
    tar.extractall(dest)


def prepare_tree(steps: _Steps, tarball: Path, tree: Path) -> Path:
    """Unpacked, patched source tree (once per base key); returns its src/ folder."""
    src = tree / TREE_TOP / "src"
    if (tree / "PREPARED").is_file():
        return src
    shutil.rmtree(tree, ignore_errors=True)
    tree.mkdir(parents=True)
    steps.step("unpack source")
    with tarfile.open(tarball) as tar:
        extract_source(tar, tree)
    steps.step("apply patches")
    for patch in patch_files():
        steps.run(["patch", "-p1", "--forward", "-i", str(patch)], cwd=tree / TREE_TOP)
    for name in REMOVED_FILES:
        (tree / TREE_TOP / name).unlink()
    (tree / "PREPARED").write_text(base_key() + "\n")
    return src


def sync_styles(steps: _Steps, src: Path, tree: Path) -> None:
    steps.step("add project styles")
    manifest = tree / "STYLES"
    previous = manifest.read_text().split() if manifest.is_file() else []
    current = [p.name for p in style_files()]
    for name in set(previous) - set(current):
        (src / name).unlink(missing_ok=True)
    for p in style_files():
        target = src / p.name
        # Unchanged files keep their time stamps, so make recompiles only what changed.
        if not target.is_file() or target.read_bytes() != p.read_bytes():
            shutil.copyfile(p, target)
    manifest.write_text("\n".join(current) + "\n")


def build(force: bool = False) -> str:
    root().mkdir(parents=True, exist_ok=True)
    with open(root() / "build.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # a second build of the same tree waits for the first
        return _build(force)


def _build(force: bool) -> str:
    key = build_key()
    folder = root() / key
    if not force and built_binary() is not None:
        return f"liggghts: up to date ({folder / 'bin' / 'liggghts'})"
    for tool in ("apt-get", "cmake", "make", "patch", "mpicxx"):
        if shutil.which(tool) is None:
            raise EngineFailure(
                f"LIGGGHTS build needs `{tool}` (Debian packages: libopenmpi-dev cmake g++ make libjpeg-dev; "
                "./run.sh setup installs them)")
    shutil.rmtree(folder, ignore_errors=True)
    folder.mkdir(parents=True)
    log = folder / "build.log"
    steps = _Steps(log)
    steps.say(f"building LIGGGHTS 3.8.0 with the project's styles into {folder} (log: {log})")
    t0 = time.perf_counter()
    tarball = fetch_source(steps, root() / "source")
    tree = root() / f"tree-{base_key()}"
    src = prepare_tree(steps, tarball, tree)
    sync_styles(steps, src, tree)
    objdir = tree / "build"
    objdir.mkdir(exist_ok=True)
    # Configured every time: CMake globs src/*.cpp, so a new style needs a fresh glob.
    steps.step("configure (cmake)")
    steps.run(["cmake", str(src), *CMAKE_FLAGS], cwd=objdir)
    jobs = str(os.cpu_count() or 1)
    steps.step(f"compile (make -j{jobs})")
    steps.run(["make", f"-j{jobs}"], cwd=objdir, watch_percent=True)
    steps.step("install")
    (folder / "bin").mkdir()
    (folder / "lib").mkdir()
    shutil.copy2(objdir / "liggghts", folder / "bin" / "liggghts")
    shared = objdir / "libliggghts.so"
    if shared.is_file():
        shutil.copy2(shared, folder / "lib" / "libliggghts.so")
    elapsed = time.perf_counter() - t0
    info = {"key": key, "base_key": base_key(), "orig_sha256": ORIG_SHA256, "cmake_flags": list(CMAKE_FLAGS),
            "patches": [p.name for p in patch_files()], "removed": list(REMOVED_FILES),
            "styles": [p.name for p in style_files()], "build_seconds": round(elapsed, 1),
            "loadavg": os.getloadavg()}
    (folder / "BUILD.json").write_text(json.dumps(info, indent=2) + "\n")
    steps.say(f"done in {elapsed:.0f} s")
    return f"liggghts: built in {elapsed:.0f} s ({folder / 'bin' / 'liggghts'})"
