"""The LIGGGHTS adapter: the paper's exact law through the project's own styles, compiled into LIGGGHTS.

Stock LIGGGHTS 3.8.0 cannot express the law (no breakable bond; its granular pair acts on bonded pairs
too; contact stiffness only per atom-type pair), so `demcross build liggghts` (adapters/liggghts_build.py)
builds Debian's LIGGGHTS source with six styles from styles/liggghts/:

  pair_style linear/area K_R          repulsion k_r*pi*min(ri,rj)^2*overlap, on a size-based (granular)
                                      neighbour list: pairs within ri+rj+skin only
  bond_style linear/breakable K T C   k*pi*min(ri,rj)^2*(l-l0), l0 per bond from LIGGGHTS' bond history
                                      (one bond type for all); broken for good (type 0) when l-l0 >= T or
                                      l0-l >= C ("none" disables either), checked before the bond acts;
                                      an intact bond cancels the repulsion linear/area gave its pair
  fix platens                         two z-planes that only push, k_w*pi*r^2*penetration, also when a
                                      centre has passed the platen; heights at step n from row n of
                                      inputs/platen_path.bin (demcross.laws.shared.platen_faces, as YADE, ESyS get)
  compute bond/counts                 intact, broken in tension, broken in compression (all ranks)
  fix bond/rest_lengths               holds each bond's l0 in the bond history (atom->bond_hist), moves it
                                      with its atom between ranks, reads it from inputs/bond_rest_lengths.bin
  fix platens ... sides X0 X1 Y0 Y1   (case confined) four fixed side walls with the platens' law
  fix grips                           (case tension) atom types 2 and 3 (top, bottom grip) put at
                                      z0 +- s(t) with velocity +-s'(t) before each step's forces, from
                                      inputs/grip_path.bin; their summed z forces are the reaction, then
                                      zeroed; fix nve integrates only the free atoms (type 1)

The deck (templates/liggghts/deck.in) is the same file for every run, copied to inputs/deck.in as it is: it
reads its numbers (and the word none) from inputs/parameters.txt (write_deck_parameters) and its segments
from inputs/run_lengths.txt and run_snapshots.txt, so no scenario string reaches LIGGGHTS' input. It reads
atoms and bonds from inputs/specimen.data, integrates translations only with fix nve (velocity Verlet: all
forces, then all positions), and prints the dataset quantities as thermo output every output.every steps;
snapshot steps cut the run into segments (run_segments) with a dump each (positions, velocities, forces and
the intact bonds), converted to VTU afterwards.

Fidelity, per part of the law: exact everywhere (see `fidelity()`); the two-particle tests in
tests/test_liggghts.py check each claim against the formula and against the reference engine, serial and
with 2 MPI ranks, and smoke/paper-literal are compared with the reference adapter.

law.model = "parallel-bond" (docs/laws.md) runs on six more styles: bond_style parallel (force and moments in
the bond history, break log), pair_style linear/friction with fix pair/history (contact shear history), fix
damping/local, and fix platens ... friction / fix grips ... velocity step. Its deck,
templates/liggghts/parallel_bond.in, is the same file for every run and reads its numbers from
the same data files; every part is exact (tests/test_liggghts_parallel_bond.py: closed forms, and the
reference to round-off on 1 and 2 ranks for every load case; docs/liggghts.md, "The parallel-bond law").

Binary: $DEMCROSS_LIGGGHTS (a user's own build, probed with tiny decks that name any missing style: one
that every case needs makes the engine unavailable, one that only a load case needs refuses that case with
exit 2), else the cached build for the current styles and patches.
"""

from __future__ import annotations

import functools
import math
import os
import shutil
import struct
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from pydantic import BaseModel, ConfigDict, Field

from demcross import dataset, events
from demcross.errors import EngineFailure, InputError
from demcross.laws.shared import platen_faces, platen_speed, platen_travel
from demcross import loadcases
from demcross.loadcases import boundary as load_case_boundary
from demcross.loadcases.base import BOTTOM_GRIP, TOP_GRIP
from demcross.scenario import Scenario
from demcross.snapshots import SnapshotFrame, broken_bonds_per_particle
from demcross.specimen import write_text_table

from . import liggghts_build
from .base import TEMPLATES, Adapter, EngineInfo, FidelityItem, Job, Level, Mpirun, Profile, Results

THERMO_COLUMNS = ["step", "bottom_force_N", "top_force_N", "bottom_z", "top_z", "bonds_intact",
                  "bonds_broken_tension", "bonds_broken_compression", "kinetic_energy_J",
                  "side_x_low_N", "side_x_high_N", "side_y_low_N", "side_y_high_N"]
SIDE_COLUMNS = THERMO_COLUMNS[-4:]  # fix platens' side walls, in demcross.loadcases.confined's order
# after them in LIGGGHTS' decks: the side walls' positions where the step's forces saw them (fix platens'
# vector 9-12: fixed, or the servo's), in the same order
SIDE_POSITION_COLUMNS = ["side_x_low_m", "side_x_high_m", "side_y_low_m", "side_y_high_m"]
# after them in LIGGGHTS' decks: the mid-height gauge's sum (the decks' `gauge` lines), 0 without one
GAUGE_COLUMN = "gauge_sum"
# the thermo columns of the parallel-bond deck (templates/liggghts/parallel_bond.in): shear breaks and the
# rotational kinetic energy, no compression breaks (the law has none)
PARALLEL_BOND_THERMO_COLUMNS = ["step", "bottom_force_N", "top_force_N", "bottom_z", "top_z", "bonds_intact",
                                "bonds_broken_tension", "bonds_broken_shear", "kinetic_energy_J",
                                "rotational_kinetic_energy_J", *SIDE_COLUMNS]
# The decks, templates/liggghts/NAME, each one file for every run (copied as they are): the paper's law's and
# the parallel bond's. They read their numbers from PARAMETERS and their segments from RUN_LENGTHS and
# RUN_SNAPSHOTS (write_inputs).
NOWICKI_DECK, PARALLEL_BOND_DECK = "deck.in", "parallel_bond.in"
PARAMETERS = "parameters.txt"
RUN_LENGTHS, RUN_SNAPSHOTS = "run_lengths.txt", "run_snapshots.txt"
LOG = "log.liggghts"
# bond_style linear/breakable's break log, one file per process (`log raw/breaks` in the deck)
BREAK_LOGS = "breaks.*.txt"
# fix platens reads the platen heights of every step from here (the deck names it, relative to the run
# directory LIGGGHTS runs in): demcross.laws.shared.platen_faces, the heights YADE and ESyS get in platen_path.csv,
# as native doubles (bottom, top) per step. Binary because LIGGGHTS runs are long: 1e7 steps are 160 MB
# written in 6 s on a loaded machine, where the CSV would be about 460 MB and 140 s (docs/liggghts.md).
PLATEN_PATH = "platen_path.bin"
# rows written at a time, to bound the memory a long run's path takes while it is written
PATH_CHUNK = 1 << 20
# fix grips (case tension) reads the grips' travel s and speed s' of every step from here, native doubles
GRIP_PATH = "grip_path.bin"
# fix platens ... servo (case triaxial) reads the platens' travel since the consolidation from here instead of
# PLATEN_PATH: (bottom, top) per step, native doubles (write_servo_travel_binary)
SERVO_TRAVEL = "servo_travel.bin"
# fix bond/rest_lengths reads each bond's l0 from here into LIGGGHTS' bond history (write_rest_lengths): one
# bond type for all bonds, where a type per bond (its coefficient l0) made LIGGGHTS' memory grow with the
# number of bonds (docs/liggghts.md, "Storage of l0")
REST_LENGTHS = "bond_rest_lengths.bin"
# atom types of the data file: the grips' groups (tension); every atom is FREE_TYPE otherwise
FREE_TYPE, TOP_TYPE, BOTTOM_TYPE = 1, 2, 3


class LiggghtsOptions(BaseModel):
    model_config = ConfigDict(extra="forbid")
    skin: float | None = Field(None, gt=0, description="neighbour-list skin, m (default: the smallest radius)")
    platens: bool = Field(True, description="false: platens push with zero stiffness (free specimen tests)")


def write_deck_parameters(path: Path, parameters: list[tuple[str, str, str]]) -> Path:
    """inputs/parameters.txt from (name, value, what it is) in the order the deck reads them (its
    `variable NAME string ${p}` lines): `value  # name: what`, one a line. LIGGGHTS' file variable keeps the
    line's first word, so a value is a number or the word none and nothing else reaches the deck."""
    for name, value, _ in parameters:
        if value != "none" and not math.isfinite(float(value)):
            raise ValueError(f"deck parameter {name} = {value!r}: not a finite number")
    path.write_text("".join(f"{value}  # {name}: {what}\n" for name, value, what in parameters))
    return path


def write_platen_path_binary(job: Job, path: Path, count: int) -> Path:
    """Both platen heights at steps 0..count-1 (demcross.laws.shared.platen_faces) as native doubles, bottom then
    top per step, for fix platens; bit for bit the numbers of Job.write_platen_path."""
    ld = job.scenario.loading
    with open(path, "wb") as f:
        for start in range(0, count, PATH_CHUNK):
            steps = np.arange(start, min(count, start + PATH_CHUNK))
            bottom, top = platen_faces(steps, job.dt, job.platen_z0, ld.motion, ld.acceleration, ld.velocity)
            np.column_stack([bottom, top]).astype(np.float64).tofile(f)
    return path


def write_grip_path_binary(job: Job, path: Path, count: int) -> Path:
    """The grips' travel s and speed s' at steps 0..count-1 (t = step * dt, demcross.laws.shared.platen_travel and
    platen_speed, as the reference's grips), native doubles per step, for fix grips."""
    ld = job.scenario.loading
    with open(path, "wb") as f:
        for start in range(0, count, PATH_CHUNK):
            t = np.arange(start, min(count, start + PATH_CHUNK)) * job.dt
            travel = platen_travel(t, ld.motion, ld.acceleration, ld.velocity)
            speed = platen_speed(t, ld.motion, ld.acceleration, ld.velocity)
            np.column_stack([travel, speed]).astype(np.float64).tofile(f)
    return path


def write_servo_travel_binary(job: Job, consolidation_steps: int, path: Path, count: int) -> Path:
    """Case triaxial: each platen's travel toward the centre since the consolidation at steps 0..count-1,
    platen_travel((step - consolidation_steps) * dt) from step consolidation_steps on and 0 before, twice
    (bottom, top) per step as native doubles, for fix platens ... servo; the numbers ReferenceServo adds to
    the consolidated heights (demcross/loadcases/triaxial.py)."""
    ld = job.scenario.loading
    with open(path, "wb") as f:
        for start in range(0, count, PATH_CHUNK):
            since = np.arange(start, min(count, start + PATH_CHUNK)) - consolidation_steps
            travel = np.where(since >= 0, platen_travel(np.maximum(since, 0) * job.dt, ld.motion, ld.acceleration,
                                                        ld.velocity), 0.0)
            np.column_stack([travel, travel]).astype(np.float64).tofile(f)
    return path


def write_grip_faces_binary(job: Job, faces_z0: tuple[float, float], path: Path, count: int) -> Path:
    """Case tension: the grips' faces z0 -+ s(t) (bottom, top) in fix platens' path format, so that its
    heights (and the dataset's platen_gap_m) are the grips' faces, as the reference records them."""
    ld = job.scenario.loading
    with open(path, "wb") as f:
        for start in range(0, count, PATH_CHUNK):
            travel = platen_travel(np.arange(start, min(count, start + PATH_CHUNK)) * job.dt, ld.motion,
                                   ld.acceleration, ld.velocity)
            np.column_stack([faces_z0[0] - travel, faces_z0[1] + travel]).astype(np.float64).tofile(f)
    return path


def write_rest_lengths(n: int, bonds: np.ndarray, rest_lengths: np.ndarray, path: Path) -> Path:
    """l0 of every bond for fix bond/rest_lengths, by the bond slots LIGGGHTS makes of the data file's Bonds
    section (bond b = atom1 bonds[b, 0] + 1, atom2 bonds[b, 1] + 1; read_data stores a bond with its first
    atom, in the section's order): int64 n, m; int64 offsets[n + 1] (the slots of atom tag t are
    offsets[t-1]..offsets[t]-1); int64 partner tag per slot; float64 l0 per slot. The l0 are the
    specimen's doubles, bit for bit."""
    bonds = np.asarray(bonds, dtype=np.int64).reshape(-1, 2)
    order = np.argsort(bonds[:, 0], kind="stable")  # stable: an atom's slots keep the section's order
    offsets = np.concatenate([[0], np.cumsum(np.bincount(bonds[:, 0], minlength=n))]).astype(np.int64)
    with open(path, "wb") as f:
        np.array([n, len(bonds)], dtype=np.int64).tofile(f)
        offsets.tofile(f)
        (bonds[order, 1] + 1).astype(np.int64).tofile(f)
        np.asarray(rest_lengths, dtype=np.float64)[order].tofile(f)
    return path


def bond_owners(n: int, bonds: np.ndarray) -> np.ndarray:
    """The bonds (i, j), row by row as in bonds.csv, each turned so that its first atom is the one of the two
    that has fewer bonds (the lower row on a tie). LIGGGHTS stores a bond with its first atom (newton bond
    on: that atom's process computes it) and gives every atom as many bond slots, and bond history slots, as
    the atom that stores the most: a large sphere stored all 39 of its bonds in the paper's packing, so each
    of its 3348 atoms had 39 slots of the parallel bond's 12 doubles (12.5 MB for 10350 bonds); stored with
    their atom of fewer bonds, no atom stores more than 6 (1.9 MB). The parallel bond is the same law in
    either order (to round-off: the normal and the forces' signs turn with it)."""
    bonds = np.asarray(bonds, dtype=np.int64).reshape(-1, 2)
    degree = np.bincount(bonds.ravel(), minlength=n)
    i, j = bonds[:, 0], bonds[:, 1]
    turn = (degree[j] < degree[i]) | ((degree[j] == degree[i]) & (j < i))
    return np.where(turn[:, None], bonds[:, ::-1], bonds)


@dataclass(frozen=True)
class ProbedStyles:
    """What a user's LIGGGHTS binary offers of liggghts_build.REQUIRED_STYLES."""
    version: str | None
    missing: tuple[str, ...] = ()
    error: str | None = None  # the probe deck failed for another reason than a missing style


# the message of LIGGGHTS' error for a style it lacks, where its echo does not show the failing command: the
# probe deck's style whose name begins so
STYLE_ERRORS = {"Invalid pair style": "pair_style ", "Invalid bond style": "bond_style ",
                "Invalid compute style": "compute "}


def probe_styles(binary: str) -> ProbedStyles:
    """Runs tiny decks, one per law, that use each style of liggghts_build.REQUIRED_STYLES; a style whose
    command stops LIGGGHTS is missing. A style every run needs ends the probe, one that a whole law needs
    ends that law's deck; one only some load cases need is left out of the next deck. Memoised per binary
    file (path, size, modification time)."""
    try:
        info = os.stat(binary)
    except OSError as exc:
        return ProbedStyles(None, error=f"cannot stat {binary}: {exc.strerror}")
    return _probe_styles(binary, info.st_size, info.st_mtime_ns)


@functools.lru_cache(maxsize=8)
def _probe_styles(binary: str, _size: int, _mtime_ns: int) -> ProbedStyles:
    styles = liggghts_build.REQUIRED_STYLES
    missing: list[str] = []
    version = None
    for law in liggghts_build.PROBE_SETTINGS:
        while True:
            features = [s for s, style in styles.items() if s not in missing and (style.laws is None or law in style.laws)]
            with tempfile.TemporaryDirectory(prefix="demcross-liggghts-probe-") as tmp:
                proc = _run_probe_deck(binary, Path(tmp), law, features)
            if isinstance(proc, str):
                return ProbedStyles(version, tuple(missing), proc)
            out = proc.stdout + proc.stderr
            lines = out.splitlines()
            version = version or next((line.strip() for line in lines if line.startswith("LIGGGHTS")), None)
            if proc.returncode == 0 and "ERROR" not in out:
                break
            failed = _failed_style(lines, features)
            if failed is None or failed in missing:
                error = next((line.strip() for line in lines if "ERROR" in line), out.strip()[-300:])
                if "Incorrect args for bond coefficients" in error:
                    error += (" (a build of the styles that kept l0 as a bond coefficient, before fix bond/rest_lengths: "
                              "rebuild it from styles/liggghts/)")
                return ProbedStyles(version, tuple(missing), f"failed the {law} probe deck: {error}")
            missing.append(failed)
            if styles[failed].parts is None:
                if styles[failed].laws is None:  # every run needs it: nothing more to learn
                    return ProbedStyles(version, tuple(missing))
                break  # this law is refused whatever else the binary has
    return ProbedStyles(version, tuple(missing))


def _run_probe_deck(binary: str, tmp: Path, law: str, features: list[str]) -> subprocess.CompletedProcess | str:
    """Two bonded atoms, the law's settings and the commands of `features`, with -echo screen so that the
    failing one shows."""
    styles = liggghts_build.REQUIRED_STYLES
    (tmp / "specimen.data").write_text(
        "probe\n\n2 atoms\n1 bonds\n1 atom types\n1 bond types\n\n-0.01 0.01 xlo xhi\n"
        "-0.01 0.01 ylo yhi\n-0.01 0.01 zlo zhi\n\nBond Coeffs\n\n1\n\nAtoms\n\n1 1 0 0 0 0.002 1000 1\n"
        "2 1 0.002 0 0 0.002 1000 1\n\nBonds\n\n1 1 1 2\n")
    write_rest_lengths(2, np.array([[0, 1]]), np.array([0.002]), tmp / "bond_rest_lengths.bin")
    (tmp / "platen_path.bin").write_bytes(struct.pack("=2d", -1.0, 1.0))  # read by fix platens
    (tmp / "grip_path.bin").write_bytes(struct.pack("=2d", 0.0, 0.0))  # read by fix grips
    before = [line for s in features if styles[s].before_read_data for line in styles[s].lines]
    after = [line for s in features if not styles[s].before_read_data for line in styles[s].lines]
    deck = ["units si", "atom_style hybrid sphere molecular", "atom_modify map array", "boundary m m m",
            *liggghts_build.PROBE_SETTINGS[law], *before, "read_data specimen.data", "pair_coeff * *", *after,
            "run 0"]
    (tmp / "probe.in").write_text("\n".join(deck) + "\n")
    try:
        return subprocess.run([binary, "-in", "probe.in", "-log", "none", "-echo", "screen"], cwd=tmp,
                              capture_output=True, text=True, errors="replace", timeout=60,
                              stdin=subprocess.DEVNULL)
    except (OSError, subprocess.TimeoutExpired) as exc:
        return str(exc)


def _failed_style(lines: list[str], features: list[str]) -> str | None:
    """The style whose command LIGGGHTS echoed last before its ERROR line, else the one of `features` its
    message names."""
    styles = liggghts_build.REQUIRED_STYLES
    command_of = {line: s for s in features for line in styles[s].lines}
    error_at = next((k for k, line in enumerate(lines) if "ERROR" in line), len(lines))
    for line in reversed(lines[:error_at]):
        if line.strip() in command_of:
            return command_of[line.strip()]
        if line.strip().startswith(("read_data", "run ")):
            break  # the deck failed past the styles' commands
    message = lines[error_at] if error_at < len(lines) else ""
    for text, prefix in STYLE_ERRORS.items():
        if text in message:
            return next((s for s in features if s.startswith(prefix)), None)
    return None


def _refused_runs(style: liggghts_build.RequiredStyle) -> str:
    """What a binary lacking `style` cannot run, for the probe's detail: "law.model parallel-bond is",
    "the grips part: loading.case tension is", or both."""
    said = []
    if style.laws:
        said.append(f"law.model {', '.join(style.laws)}")
    if style.parts:
        cases = ", ".join(c for p in style.parts for c in loadcases.cases_needing(p))
        said.append(f"the {', '.join(style.parts)} part: loading.case {cases}")
    return " with ".join(said) + " is"


def run_segments(steps: int, snapshots) -> list[tuple[int, int | None]]:
    """(length, snapshot step at its end or None) of each `run` of the deck: the run is cut at every
    snapshot step, so that a dump defined for one segment writes at its last step."""
    out, done = [], 0
    for s in sorted(set(snapshots)):
        out.append((s - done, s))
        done = s
    if done < steps or not out:
        out.append((steps - done, None))
    return out


def _number(x: float) -> str:
    return repr(float(x))


def _break_word(x: float) -> str:
    return "none" if math.isinf(x) else _number(x)


class LiggghtsAdapter(Adapter):
    name = "liggghts"
    #: the bond style's break logs under raw/ (demcross/events.py), one per process
    break_logs: str | None = BREAK_LOGS
    #: the engine's log under raw/, with the thermo rows (the LAMMPS adapter reads its own the same way)
    log_name = LOG
    #: whether the parallel bond's bonds are stored with their atom of fewer bonds (bond_owners)
    turns_bonds = True
    #: whether the deck's thermo rows end with the mid-height gauge's sum (GAUGE_COLUMN)
    gauge_in_thermo = True
    #: whether the deck's thermo rows have the side walls' positions after their forces (SIDE_POSITION_COLUMNS)
    side_positions_in_thermo = True
    supports = {"ranks": True, "threads": False}
    Options = LiggghtsOptions
    laws = ("nowicki", "parallel-bond")
    boundary_parts = {  # demcross/loadcases/: it runs every case made of these parts
        "side_walls": ("exact", "fix platens ... sides: the platens' wall law k_w*pi*r^2*penetration, pushing "
                                "only, on the four planes of inputs/boundary.json (tests/test_load_cases_liggghts.py: "
                                "a sphere bouncing between them and confined-smoke match the reference to round-off)"),
        "grips": ("exact", "fix grips: each gripped atom put at z0 +- s(t) with velocity +-s'(t) before every "
                           "step's forces (s, s' from inputs/grip_path.bin, the reference's numbers); the sum of "
                           "its atoms' z forces after all forces is the grip's reaction, then zeroed; fix nve "
                           "integrates only the free atoms (tension-smoke matches the reference to round-off)"),
        "servo_walls": ("exact", "fix platens ... servo (styles/liggghts/servo_walls.h): after each step's forces "
                                 "every wall's push and stiffness k_w pi r^2 (penetration > -max_move) summed over "
                                 "the ranks, then servo_target, servo_move of demcross.laws.shared operation for "
                                 "operation, the platens from the consolidation on by the travel of "
                                 "inputs/servo_travel.bin: demcross.laws.shared.ServoWalls' step in C++ "
                                 "(tests/test_triaxial_liggghts.py, 1 and 2 ranks: pbm-triaxial-smoke without local "
                                 "damping within 1.3e-12 of the reference's forces, confined-smoke made triaxial "
                                 "1.1e-14; with damping 0.7, 1.9e-4, its sign(v) of round-off velocities)"),
    }

    # ------------------------------------------------------------------ profile side
    def default_profile(self) -> Profile:
        # binary None: the cached build for the current styles (liggghts_build.built_binary)
        return Profile(binary=os.environ.get("DEMCROSS_LIGGGHTS") or None, launcher=Mpirun())

    @staticmethod
    def binary(profile: Profile) -> str | None:
        """The binary a run uses: the profile's (as found on PATH), else the cached build."""
        if profile.binary:
            return shutil.which(profile.binary) or profile.binary
        built = liggghts_build.built_binary()
        return str(built) if built else None

    def probe(self, profile: Profile) -> EngineInfo:
        user_binary = profile.binary
        if user_binary:
            return self._probe_user_binary(user_binary)
        binary = liggghts_build.built_binary()
        if binary is None:
            return EngineInfo(self.name, False, detail=(
                f"no build for the current styles in {liggghts_build.install_dir()}: run `demcross build liggghts` "
                "(or set DEMCROSS_LIGGGHTS to a LIGGGHTS binary that has the styles in styles/liggghts/)"))
        return EngineInfo(self.name, True, version="LIGGGHTS-PUBLIC 3.8.0 + demcross styles", binary=str(binary),
                          detail=f"cached build {binary.parent.parent.name}")

    def _probe_user_binary(self, given: str) -> EngineInfo:
        binary = shutil.which(given) or given
        if not (os.path.isfile(binary) and os.access(binary, os.X_OK)):
            return EngineInfo(self.name, False, binary=given, detail=f"DEMCROSS_LIGGGHTS={given}: not an executable")
        probed = probe_styles(binary)
        if probed.error is not None:
            return EngineInfo(self.name, False, version=probed.version, binary=binary,
                              detail=f"DEMCROSS_LIGGGHTS={given}: {probed.error}")
        required = liggghts_build.REQUIRED_STYLES
        # a style that every case of a law needs refuses the law; without a law left, the engine is unavailable
        whole = [s for s in probed.missing if required[s].parts is None]
        refused = {law for law in liggghts_build.PROBE_SETTINGS for s in whole if required[s].needed_by(law, ())}
        everywhere = whole if refused >= set(liggghts_build.PROBE_SETTINGS) else []
        if everywhere:
            return EngineInfo(self.name, False, version=probed.version, binary=binary, detail=(
                f"DEMCROSS_LIGGGHTS={given} lacks the required style `{everywhere[0]}` (styles/liggghts/)"))
        detail = "DEMCROSS_LIGGGHTS" + "".join(f"; lacks `{s}` ({_refused_runs(required[s])} refused)"
                                               for s in probed.missing)
        return EngineInfo(self.name, True, version=probed.version, binary=binary, detail=detail)

    def check(self, job: Job) -> list[str]:
        """Refuse a scenario whose law or load case needs a style that the user's own binary lacks
        (probe_styles), before LIGGGHTS would stop inside the run with "Invalid bond style"."""
        if not job.profile.binary:
            return []  # the project's build has every style
        binary = self.binary(job.profile)
        law, case = job.scenario.law.model, job.scenario.loading.case
        parts = loadcases.case_module(case).PARTS
        for name in probe_styles(binary).missing:
            style = liggghts_build.REQUIRED_STYLES[name]
            if style.needed_by(law, parts):
                needs = " with ".join(([f"law.model = {law!r}"] if style.laws else []) +
                                      ([f"loading.case = {case!r}"] if style.parts or not style.laws else []))
                raise InputError(
                    f"engine liggghts: the binary {binary} (DEMCROSS_LIGGGHTS) lacks `{name}`, which {needs} "
                    "needs (styles/liggghts/); build the project's LIGGGHTS with `demcross build liggghts` and "
                    "unset DEMCROSS_LIGGGHTS, or add the style to that binary")
        return []

    def build(self, force: bool = False) -> str:
        return liggghts_build.build(force)

    # ------------------------------------------------------------------ template side
    def fidelity(self, scenario: Scenario, options: LiggghtsOptions | None = None) -> list[FidelityItem]:
        if scenario.law.model == "parallel-bond":
            return self._parallel_bond_fidelity()
        exact = Level.EXACT
        return [
            FidelityItem("bond_force", exact, "bond_style linear/breakable: k*pi*min(ri,rj)^2*(l-l0) along the "
                         "centre line, equal and opposite (two-particle test: formula to 1e-9, serial and 2 ranks)"),
            FidelityItem("bond_rest_length", exact, "l0 from the specimen, per bond in LIGGGHTS' bond history "
                         "(fix bond/rest_lengths reads the specimen's doubles from a binary file, bit for bit)"),
            FidelityItem("break_tension", exact, "broken for good (bond type 0) when l-l0 >= break_tension, "
                         "checked before the bond acts; 'none' = never"),
            FidelityItem("break_compression", exact, "broken for good when l0-l >= break_compression, checked "
                         "before the bond acts; 'none' = never"),
            FidelityItem("repulsion", exact, "pair_style linear/area: k_r*pi*min(ri,rj)^2*overlap from true "
                         "contact, no tangential force, no history"),
            FidelityItem("repulsion_after_break", exact, "a broken bond's pair stays in the neighbour list and "
                         "its repulsion is no longer cancelled, from the step of the break on"),
            FidelityItem("bonded_pair_no_repulsion", exact, "an intact bond cancels the repulsion linear/area "
                         "applied to its pair (same formula, same step): round-off only"),
            FidelityItem("wall_law", exact, "fix platens: k_w*pi*r^2*penetration along z, pushing only, also for "
                         "a sphere whose centre has passed the platen"),
            FidelityItem("platen_motion", exact, "fix platens places each platen, when forces are computed at "
                         "step n, at row n of inputs/platen_path.bin: demcross's s(t) at every step boundary, "
                         "the same path YADE and ESyS are given"),
            FidelityItem("translations_only", exact, "fix nve integrates translations only; no friction, "
                         "gravity or damping is defined"),
            FidelityItem("integrator", exact, "velocity Verlet (fix nve): all forces, then all positions"),
        ]

    @staticmethod
    def _parallel_bond_fidelity() -> list[FidelityItem]:
        exact = Level.EXACT
        test = "tests/test_liggghts_parallel_bond.py"
        return [
            FidelityItem("bond_normal", exact, "bond_style parallel: F_n += k_n A du_n from the half-step velocities at "
                         "the contact point, in the bond history (dimer axial frequency, " + test + ")"),
            FidelityItem("bond_shear", exact, "bond_style parallel: F_s -= k_s A du_s, carried into the new contact "
                         "plane by docs/laws.md's exact rotation and twirl (dimer shear mode 7kA/m)"),
            FidelityItem("bond_twist", exact, "bond_style parallel: M_t -= k_s J dtheta_t (dimer twisting frequency)"),
            FidelityItem("bond_bending", exact, "bond_style parallel: M_b -= k_n I dtheta_b, carried with the plane "
                         "(dimer bending frequency)"),
            FidelityItem("bond_stress_free_at_creation", exact, "every bond's history starts at zero (fix "
                         "bond/rest_lengths), whatever the pair's gap or overlap"),
            FidelityItem("break_tension", exact, "sigma = F_n/A + |M_b|R/I > tensile strength, tested after the "
                         "update; the bond no longer acts from that step (dimer pulled apart)"),
            FidelityItem("break_shear", exact, "else tau = |F_s|/A + |M_t|R/J > cohesion - (F_n/A) tan(phi) "
                         "(dimer sheared apart)"),
            FidelityItem("contact_normal", exact, "pair_style linear/friction: k_cn pi min(ri,rj)^2 overlap, pushing "
                         "only, on any overlapping pair, bonded or not"),
            FidelityItem("contact_friction", exact, "pair_style linear/friction: incremental shear with the plane's "
                         "rotation, slipping at mu F_n; the history (fix pair/history) follows neighbour builds, "
                         "sorting and moves between processes (sliding contact at the friction limit, oblique impact)"),
            FidelityItem("wall_law", exact, "fix platens: k_w pi r^2 penetration, pushing only, as under nowicki"),
            FidelityItem("wall_friction", exact, "fix platens ... friction: incremental shear k_ws pi r^2 du_s at "
                         "x - (r - p/2) n_w, slipping at mu_w times the wall's push, unrotated"),
            FidelityItem("platen_motion", exact, "fix platens at row n of inputs/platen_path.bin, as under nowicki"),
            FidelityItem("rotation", exact, "fix nve/sphere: six degrees of freedom, I = 0.4 m r^2 (round-off against "
                         "the reference's division by I), no gravity; gripped spheres held without spin"),
            FidelityItem("local_damping", exact, "fix damping/local on the free spheres after every other force, "
                         "with sign(v(n-1/2)); the signs of the last step are kept for a run's set-up"),
            FidelityItem("integrator", exact, "velocity Verlet in v and omega (nve/sphere); the force step sees "
                         "v(n-1/2), omega(n-1/2), ghosts too (communicate vel yes)"),
        ]

    def write_inputs(self, job: Job) -> None:
        """inputs/deck.in, the law's deck as it is (templates/liggghts/deck.in under nowicki, parallel_bond.in
        under parallel-bond), and the data files it reads: inputs/parameters.txt (its numbers, in its order),
        run_lengths.txt and run_snapshots.txt (its segments), specimen.data, platen_path.bin (the path fix
        platens follows), bond_rest_lengths.bin and, for case tension, grip_path.bin."""
        sc, sp, opt = job.scenario, job.specimen, job.options
        r = sp.radii
        rmax = float(r.max())
        # the smallest radius: 15 % faster than half of it at the identical result (docs/benchmarks.md)
        skin = opt.skin or float(r.min())
        longest_bond = float(sp.rest_lengths.max()) if len(sp.rest_lengths) else 0.0
        parallel = sc.law.model == "parallel-bond"
        # the longest stretch a bond can hold: under parallel-bond F_n/A alone breaks it beyond tensile/k_n
        break_t = (sc.law.strength("tensile") / sc.law.bond_normal_stiffness if parallel
                   else sc.law.break_distance("tension"))
        reach = max(2.0 * rmax, longest_bond + min(break_t, 2.0 * rmax))
        case = load_case_boundary(sc, sp)
        case.write(job.inputs)  # boundary.json (and grips.csv): the case as data, as every engine gets it
        self._write_data(job, case.grip)
        # Forces at step n use row n: steps 0..steps, the same path the other engines are given.
        if case.servo is not None:  # the servo moves the walls on after the last step's forces too: steps + 1
            write_servo_travel_binary(job, case.servo.consolidation_steps, job.inputs / SERVO_TRAVEL,
                                      sc.time.steps + 2)
        elif case.grip is None:
            write_platen_path_binary(job, job.inputs / PLATEN_PATH, sc.time.steps + 1)
        else:
            write_grip_faces_binary(job, case.grip_faces_z0, job.inputs / PLATEN_PATH, sc.time.steps + 1)
            write_grip_path_binary(job, job.inputs / GRIP_PATH, sc.time.steps + 1)
        # side walls in fix platens' order: x low, x high, y low, y high
        walls = {w.name: w.position_m for w in case.side_walls}
        gauge = gauge_numbers(sp, case)
        gripped = case.grip is not None
        wall_stiffness = sc.law.wall_stiffness if opt.platens and case.platens else 0.0
        sides = [walls[n] for n in ("x_low", "x_high", "y_low", "y_high")] if walls else [0.0] * 4
        common = [
            ("comm_cutoff", _number(reach + skin), "ghost shell, m"), ("skin", _number(skin), "neighbour skin, m"),
            ("dt", _number(job.dt), "dt, s"), ("every", str(int(sc.output.every)), "thermo every, steps")]
        case_parameters = [
            ("sides", "1" if walls else "0", "side walls (case confined)"),
            *[(n, _number(v), f"side wall {n}, m") for n, v in zip(("x_low", "x_high", "y_low", "y_high"), sides)],
            ("gripped", "1" if gripped else "0", "grips (case tension)"),
            ("gauge", "1" if gauge else "0", "mid-height gauge"),
            *[(f"gauge_{k}", _number(gauge[k] if gauge else 0.0), f"gauge {what}") for k, what in (
                ("z_low", "band's low z, m"), ("z_high", "band's high z, m"), ("cx", "mean x0, m"), ("cy", "mean y0, m"))],
            *servo_parameters(case.servo, job.platen_z0)]
        deck, law_parameters = self._law_parameters(sc, break_t, wall_stiffness)
        shutil.copyfile(TEMPLATES / "liggghts" / deck, job.inputs / "deck.in")
        write_deck_parameters(job.inputs / PARAMETERS, [*common, *law_parameters, *case_parameters])
        segments = run_segments(sc.time.steps, sc.output.snapshots)
        (job.inputs / RUN_LENGTHS).write_text("".join(f"{int(n)}\n" for n, _ in segments))
        (job.inputs / RUN_SNAPSHOTS).write_text("".join(f"{-1 if s is None else int(s)}\n" for _, s in segments))

    @staticmethod
    def _law_parameters(sc: Scenario, break_t: float, wall_stiffness: float) -> tuple[str, list[tuple[str, str, str]]]:
        """The law's deck (a file of templates/liggghts/) and its numbers, (name, value, what), in its order."""
        law = sc.law
        if law.model == "parallel-bond":
            return PARALLEL_BOND_DECK, [
                ("bond_kn", _number(law.bond_normal_stiffness), "bond k_n, N/m^3"),
                ("bond_ks", _number(law.bond_shear_stiffness), "bond k_s, N/m^3"),
                ("bond_radius_ratio", _number(law.bond_radius_ratio), "bond radius ratio"),
                # a strength "none" is the word none (never breaks)
                ("bond_tensile", _break_word(law.strength("tensile")), "bond tensile strength, Pa"),
                ("bond_cohesion", _break_word(law.strength("cohesion")), "bond cohesion, Pa"),
                ("bond_tan_phi", _number(np.tan(np.radians(law.bond_friction_angle))), "tan(bond friction angle)"),
                ("contact_kn", _number(law.contact_normal_stiffness), "contact k_n, N/m^3"),
                ("contact_ks", _number(law.contact_shear_stiffness), "contact k_s, N/m^3"),
                ("friction", _number(law.friction), "friction"),
                ("wall_kn", _number(wall_stiffness), "wall k_n, N/m^3"),
                ("wall_ks", _number(law.wall_shear), "wall k_s, N/m^3"),
                ("wall_friction", _number(law.wall_friction), "wall friction"),
                ("damping", _number(law.local_damping), "local damping")]
        return NOWICKI_DECK, [
            ("bond_stiffness", _number(law.bond_stiffness), "bond k, N/m^3"),
            # a break distance "none" is the word none (never breaks)
            ("break_tension", _break_word(break_t), "break in tension at l - l0, m"),
            ("break_compression", _break_word(law.break_distance("compression")), "break in compression at l0 - l, m"),
            ("repulsion_stiffness", _number(law.repulsion_stiffness), "repulsion k_r, N/m^3"),
            ("wall_stiffness", _number(wall_stiffness), "wall k_w, N/m^3")]

    def _write_data(self, job: Job, grip: np.ndarray | None = None) -> None:
        sp, sc = job.specimen, job.scenario
        lo = (sp.positions - sp.radii[:, None]).min(axis=0)
        hi = (sp.positions + sp.radii[:, None]).max(axis=0)
        # The box only bounds the atoms (it shrink-wraps as they move): a box much larger than the
        # specimen would cost neighbour bins for nothing.
        margin = float(sp.radii.max())
        lo, hi = lo - margin, hi + margin
        n, m = sp.n, len(sp.bonds)
        # the parallel bond's history is 12 doubles in every slot of every atom's bond table: its bonds are
        # stored with the atom of fewer bonds (bond_owners); the paper's law keeps the specimen's order
        owned = bond_owners(n, sp.bonds) if sc.law.model == "parallel-bond" and self.turns_bonds else sp.bonds
        # One bond type without a coefficient: l0 is per bond, in inputs/bond_rest_lengths.bin.
        lines = [f"demcross specimen {sp.hash[:16]} (atom i = row i-1 of inputs/particles.csv; "
                 f"bond b = row b-1 of inputs/bonds.csv, its l0 in inputs/{REST_LENGTHS})", "",
                 f"{n} atoms", f"{m} bonds", f"{1 if grip is None else 3} atom types", "1 bond types", ""]
        for axis, a, b in zip("xyz", lo, hi):
            lines.append(f"{float(a)!r} {float(b)!r} {axis}lo {axis}hi")
        lines += ["", "Bond Coeffs", "", "1", "", "Atoms", ""]
        types = np.full(n, FREE_TYPE)
        if grip is not None:
            types[grip == TOP_GRIP], types[grip == BOTTOM_GRIP] = TOP_TYPE, BOTTOM_TYPE
        path = job.inputs / "specimen.data"
        path.write_text("\n".join(lines) + "\n")
        # Sections by columns (write_text_table, every float to the last bit): a line per atom and per bond
        # in Python took 9 s of the set-up at 1e5 spheres on a loaded machine.
        atom = np.arange(1, n + 1)
        write_text_table(path, {"atom": atom, "type": types, "x": sp.positions[:, 0], "y": sp.positions[:, 1],
                                "z": sp.positions[:, 2], "diameter": 2.0 * sp.radii,
                                "density": np.full(n, float(sc.law.density)), "molecule": np.ones(n, dtype=np.int64)},
                         delimiter=" ", header=False, append=True)
        spins = sp.angular_velocities
        if sp.velocities is not None or spins is not None:
            with open(path, "a") as f:
                f.write("\nVelocities\n\n")
            velocities = sp.velocities if sp.velocities is not None else np.zeros((n, 3))
            spins = spins if spins is not None else np.zeros((n, 3))
            write_text_table(path, {"atom": atom, "vx": velocities[:, 0], "vy": velocities[:, 1],
                                    "vz": velocities[:, 2], "wx": spins[:, 0], "wy": spins[:, 1], "wz": spins[:, 2]},
                             delimiter=" ", header=False, append=True)
        if m:
            with open(path, "a") as f:
                f.write("\nBonds\n\n")
            write_text_table(path, {"bond": np.arange(1, m + 1), "type": np.ones(m, dtype=np.int64),
                                    "atom1": owned[:, 0] + 1, "atom2": owned[:, 1] + 1},
                             delimiter=" ", header=False, append=True)
        write_rest_lengths(sp.n, owned, sp.rest_lengths, job.inputs / REST_LENGTHS)

    def command(self, job: Job):
        argv = [self.binary(job.profile), "-in", "inputs/deck.in", "-log", f"raw/{LOG}", "-echo", "none"]
        return job.profile.launch(argv, processes=job.profile.ranks)

    # ------------------------------------------------------------------ results
    def progress(self, job: Job) -> int | None:
        try:
            with open(job.raw / self.log_name, "rb") as f:
                f.seek(0, os.SEEK_END)
                f.seek(max(0, f.tell() - 4096))
                tail = f.read().decode(errors="replace").splitlines()
        except OSError:
            return None
        for line in reversed(tail):
            words = line.split()
            extra = self.gauge_in_thermo + len(SIDE_POSITION_COLUMNS) * self.side_positions_in_thermo
            if len(words) - extra in (len(THERMO_COLUMNS), len(PARALLEL_BOND_THERMO_COLUMNS)) and words[0].isdigit():
                return int(words[0])
        return None

    def read_thermo(self, path: Path, columns: list[str] = THERMO_COLUMNS) -> pd.DataFrame:
        if not path.is_file():
            raise EngineFailure(f"{self.name} wrote no {path.name}")
        rows, in_block = {}, False
        for line in path.read_text(errors="replace").splitlines():
            words = line.split()
            if words[:1] == ["Step"]:
                in_block = True
                continue
            if words[:2] == ["Loop", "time"]:
                in_block = False
                continue
            if not in_block or len(words) != len(columns) or not words[0].isdigit():
                continue
            try:
                values = [float(w) for w in words]
            except ValueError:
                continue
            rows.setdefault(int(words[0]), values)  # each segment repeats its first step
        if not rows:
            raise EngineFailure(f"{self.name} {path.name} holds no thermo rows")
        return pd.DataFrame([rows[s] for s in sorted(rows)], columns=columns)

    def read_outputs(self, job: Job) -> Results:
        sc = job.scenario
        parallel = sc.law.model == "parallel-bond"
        columns = PARALLEL_BOND_THERMO_COLUMNS if parallel else THERMO_COLUMNS
        columns = columns + SIDE_POSITION_COLUMNS if self.side_positions_in_thermo else columns
        columns = columns + [GAUGE_COLUMN] if self.gauge_in_thermo else columns
        thermo = self.read_thermo(job.raw / self.log_name, columns).set_index("step")
        wanted = sc.output_steps()
        missing = [s for s in wanted if s not in thermo.index]
        if missing:
            raise EngineFailure(f"{self.name} raw/{self.log_name} lacks thermo rows for steps {missing[:5]} "
                                f"(last step written: {int(thermo.index.max())}): truncated run")
        t = thermo.loc[wanted]
        case_columns = {}
        boundary = load_case_boundary(sc, job.specimen)
        if boundary.side_walls:  # their mean, as the reference takes it, row by row
            case_columns["side_force_N"] = np.array([np.mean(row) for row in t[SIDE_COLUMNS].to_numpy()])
        if boundary.servo is not None:  # the walls move: triaxial's columns, as ReferenceServo records them
            case_columns.update(
                side_force_x_N=0.5 * (t["side_x_low_N"] + t["side_x_high_N"]).to_numpy(),
                side_force_y_N=0.5 * (t["side_y_low_N"] + t["side_y_high_N"]).to_numpy(),
                side_gap_x_m=(t["side_x_high_m"] - t["side_x_low_m"]).to_numpy(),
                side_gap_y_m=(t["side_y_high_m"] - t["side_y_low_m"]).to_numpy())
        counted = ("bonds_intact", "bonds_broken_tension", "bonds_broken_shear" if parallel else "bonds_broken_compression")
        counts = {c: t[c].round().astype("int64").to_numpy() for c in counted}
        if parallel:
            case_columns["rotational_kinetic_energy_J"] = t["rotational_kinetic_energy_J"].to_numpy()
        gauge = gauge_numbers(job.specimen, load_case_boundary(sc, job.specimen)) if self.gauge_in_thermo else None
        if gauge:
            case_columns["radial_strain"] = t[GAUGE_COLUMN].to_numpy() / gauge["spread"]
        table = dataset.table(
            self.name, step=wanted, time_s=np.asarray(wanted, dtype=float) * job.dt,
            top_force_N=t["top_force_N"].to_numpy(), bottom_force_N=t["bottom_force_N"].to_numpy(),
            platen_gap_m=(t["top_z"] - t["bottom_z"]).to_numpy(), kinetic_energy_J=t["kinetic_energy_J"].to_numpy(),
            **case_columns,
            extra={"bottom_platen_z_m": t["bottom_z"].to_numpy(), "top_platen_z_m": t["top_z"].to_numpy()},
            **counts,
        )
        return Results(table, tuple(self._convert_snapshot(job, step) for step in sc.output.snapshots),
                       events=self.read_events(job))

    def read_events(self, job: Job):
        """The events of the bond style's break logs (raw/breaks.RANK.txt); None for a subclass whose bond
        style writes none (`break_logs = None`)."""
        if self.break_logs is None:
            return None
        logs = sorted(job.raw.glob(self.break_logs))
        if not logs:
            raise EngineFailure(f"{self.name} wrote no break log (raw/{self.break_logs}): a build of the styles from "
                                f"before the break log? rebuild it (demcross build {self.name})")
        return events.read_break_logs(self.name, logs, job.specimen.bonds, job.dt, first_id=1)

    def events_fidelity(self, scenario: Scenario, options: LiggghtsOptions | None = None) -> dict[str, dict]:
        if self.break_logs is None:
            return super().events_fidelity(scenario, options)
        parallel = scenario.law.model == "parallel-bond"
        style = "parallel" if parallel else "linear/breakable"
        logged = f"bond_style {style} logs each bond as it breaks it (raw/breaks.RANK.txt, one file per process)"
        carried = ("its normal and shear force and the two stresses its break test compared" if parallel else
                   "extension l - l0 and normal force kA (l - l0) of the test")
        return {"step": {"level": "exact", "how": logged},
                "bond": {"level": "exact", "how": "its two atoms' tags (row + 1)"},
                "position": {"level": "exact", "how": "(x_i + x_j)/2 at the positions the break test saw"},
                "mode": {"level": "exact", "how": "the break test that fired"},
                "at_break": {"level": "exact", "how": carried}}

    def _convert_snapshot(self, job: Job, step: int) -> SnapshotFrame:
        sp = job.specimen
        atoms_path, bonds_path = job.raw / f"snapshot_{step}.txt", job.raw / f"bonds_{step}.txt"
        parallel = job.scenario.law.model == "parallel-bond"
        atoms = _dump_table(atoms_path, "ATOMS", 13 if parallel else 10, self.name)
        if len(atoms) != sp.n:
            raise EngineFailure(f"{self.name} {atoms_path.name}: {len(atoms)} atoms, expected {sp.n}")
        order = np.argsort(atoms[:, 0])
        atoms = atoms[order]
        intact = _dump_table(bonds_path, "ENTRIES", 2, self.name).astype(np.int64) - 1
        key = lambda a, b: np.minimum(a, b) * sp.n + np.maximum(a, b)  # noqa: E731
        still = np.isin(key(sp.bonds[:, 0], sp.bonds[:, 1]), key(intact[:, 0], intact[:, 1]))
        broken = broken_bonds_per_particle(sp.n, sp.bonds, ~still)
        fields = {"velocity": atoms[:, 4:7], "force": atoms[:, 7:10]}
        if parallel:
            fields["angular_velocity"] = atoms[:, 10:13]
        return SnapshotFrame(step, atoms[:, 1:4], broken, fields)


def servo_parameters(servo, platen_z0: tuple[float, float]) -> list[tuple[str, str, str]]:
    """The decks' servo numbers (fix platens ... servo; case triaxial, demcross/loadcases/triaxial.py), as
    (name, value, what): its flag, then the Servo's fields and the platens' heights at step 0 (zeros
    without a servo)."""
    values = ([servo.stress_Pa, servo.consolidation_steps, servo.ramp_steps, servo.gain, servo.max_move_m,
               *platen_z0] if servo is not None else [0.0, 1, 0, 0.5, 0.0, 0.0, 0.0])
    names = (("servo_stress", "confining stress, Pa"), ("servo_consolidation", "consolidation, steps"),
             ("servo_ramp", "target's ramp, steps"), ("servo_gain", "gain"), ("servo_max_move", "largest move, m"),
             ("servo_bottom0", "bottom platen at step 0, m"), ("servo_top0", "top platen at step 0, m"))
    return [("servo", "1" if servo is not None else "0", "servo walls (case triaxial)"),
            *[(name, str(int(v)) if isinstance(v, int) else _number(v), what) for (name, what), v in zip(names, values)]]


def gauge_numbers(specimen, boundary) -> dict | None:
    """The mid-height gauge as the decks take it (their `gauge` lines): its band, the mean x0, y0 of
    its spheres and the sum of their squared offsets from it (demcross.laws.shared.radial_strain's
    denominator); None without a gauge."""
    if boundary.gauge is None:
        return None
    start = specimen.positions[boundary.gauge, :2]
    centre = start.mean(axis=0)
    rho = start - centre
    return {"z_low": boundary.gauge_z[0], "z_high": boundary.gauge_z[1], "cx": float(centre[0]), "cy": float(centre[1]),
            "spread": float(np.sum(rho * rho))}


def _dump_table(path: Path, section: str, columns: int, engine: str = "liggghts") -> np.ndarray:
    """The numbers after 'ITEM: <section>' in a LAMMPS text dump, as an (n, columns) array."""
    if not path.is_file():
        raise EngineFailure(f"{engine} wrote no {path.name}")
    lines = path.read_text().splitlines()
    try:
        count = int(lines[lines.index(next(x for x in lines if x.startswith("ITEM: NUMBER OF"))) + 1])
        start = next(k for k, x in enumerate(lines) if x.startswith(f"ITEM: {section}")) + 1
        table = np.array([[float(w) for w in x.split()] for x in lines[start:start + count]], dtype=float)
    except (StopIteration, ValueError, IndexError):
        raise EngineFailure(f"{engine} {path.name}: malformed dump") from None
    table = table.reshape(-1, columns) if table.size or count == 0 else table
    if table.shape != (count, columns):
        raise EngineFailure(f"{engine} {path.name}: truncated dump ({table.shape[0]} of {count} rows)")
    return table
