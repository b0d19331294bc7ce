"""The engine-neutral specimen: spheres and the bond list, made once by the project.

Bonds are found here, never by an engine (paper 2.1: every pair whose gap lies in [-d0, d0] is bonded
at the start, with l0 = the centre distance then), so every engine starts from the identical state.
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.spatial import cKDTree

from .errors import EngineFailure, InputError
from .formats import read_particles
from .scenario import Scenario, SpecimenSpec
from .shapes import carve

DEBIAN_PYTHON = "/usr/bin/python3"
SHIPPED = "demcross.specimens"


@dataclass
class Specimen:
    ids: np.ndarray  # (N,) int, the user's ids (row index when the file had none)
    positions: np.ndarray  # (N, 3) m
    radii: np.ndarray  # (N,) m
    bonds: np.ndarray  # (M, 2) int row indices, i < j
    rest_lengths: np.ndarray  # (M,) m, l0
    velocities: np.ndarray | None = None  # (N, 3) m/s initial velocities; None = at rest
    box: tuple[float, float, float] | None = None  # the packing box, for porosity
    origin: str = ""
    extra: dict = field(default_factory=dict)

    @property
    def n(self) -> int:
        return len(self.radii)

    @property
    def hash(self) -> str:
        h = hashlib.sha256()
        arrays = [
            self.positions.astype("<f8"),
            self.radii.astype("<f8"),
            self.bonds.astype("<i8"),
            self.rest_lengths.astype("<f8"),
        ]
        if self.velocities is not None:
            arrays.append(self.velocities.astype("<f8"))
        for a in arrays:
            h.update(np.ascontiguousarray(a).tobytes())
        return h.hexdigest()

    def statistics(self) -> dict:
        r = self.radii
        volume = float(np.sum(4.0 / 3.0 * np.pi * r**3))
        lo = (self.positions - r[:, None]).min(axis=0)
        hi = (self.positions + r[:, None]).max(axis=0)
        box = np.array(self.box) if self.box else hi - lo
        carved = self.extra.get("geometry")  # demcross.shapes.ShapeGeometry
        shape = getattr(carved, "shape", None)
        counts, edges = np.histogram(2 * r * 1000, bins=8)
        return {
            "particles": self.n,
            "bonds": int(len(self.bonds)),
            "mean_coordination": 2.0 * len(self.bonds) / self.n,
            "porosity": 1.0 - volume / (float(np.prod(box)) if shape in (None, "box") else carved.volume_m3),
            "porosity_reference": (f"carved {shape}" if shape not in (None, "box")
                                   else "packing box" if self.box else "bounding box"),
            "box_m": [float(x) for x in box],
            "radius_m": {
                "min": float(r.min()),
                "max": float(r.max()),
                "mean": float(r.mean()),
                "median": float(np.median(r)),
            },
            "diameter_histogram_mm": {
                "edges": [round(float(e), 4) for e in edges],
                "counts": [int(c) for c in counts],
            },
            "hash": self.hash,
        }

    # ------------------------------------------------------------------ files engines read
    def write_csv(self, folder: Path) -> tuple[Path, Path]:
        """particles.csv (id,x,y,z,r[,vx,vy,vz]) and bonds.csv (i,j,l0): what every adapter starts from."""
        folder.mkdir(parents=True, exist_ok=True)
        particles = folder / "particles.csv"
        bonds = folder / "bonds.csv"
        with open(particles, "w") as f:
            moving = self.velocities is not None
            f.write("id,x,y,z,r,vx,vy,vz\n" if moving else "id,x,y,z,r\n")
            for k in range(self.n):
                x, y, z = self.positions[k].tolist()
                row = f"{self.ids[k]},{x!r},{y!r},{z!r},{float(self.radii[k])!r}"
                if moving:
                    vx, vy, vz = self.velocities[k].tolist()
                    row += f",{vx!r},{vy!r},{vz!r}"
                f.write(row + "\n")
        with open(bonds, "w") as f:
            f.write("i,j,l0\n")
            for (i, j), l0 in zip(self.bonds.tolist(), self.rest_lengths.tolist()):
                f.write(f"{i},{j},{l0!r}\n")
        return particles, bonds

    def write_vtu(self, path: Path) -> Path:
        from .snapshots import write_particles_vtu

        coordination = np.bincount(self.bonds.ravel(), minlength=self.n)
        return write_particles_vtu(
            path, self.positions, self.radii, {"id": self.ids, "coordination": coordination}
        )


# ----------------------------------------------------------------------------- bonds


def pairs_within(positions: np.ndarray, radii: np.ndarray, tolerance: float):
    """All pairs (i<j) with gap <= tolerance, and their gaps (negative = overlap)."""
    tree = cKDTree(positions)
    cutoff = 2.0 * float(radii.max()) + tolerance
    pairs = tree.query_pairs(cutoff, output_type="ndarray")
    if len(pairs) == 0:
        return np.zeros((0, 2), dtype=np.int64), np.zeros(0)
    d = np.linalg.norm(positions[pairs[:, 0]] - positions[pairs[:, 1]], axis=1)
    gap = d - radii[pairs[:, 0]] - radii[pairs[:, 1]]
    keep = gap <= tolerance
    pairs, gap = pairs[keep], gap[keep]
    order = np.lexsort((pairs[:, 1], pairs[:, 0]))
    return pairs[order].astype(np.int64), gap[order]


def check_penetration(positions, radii, tolerance: float, label: str, ids=None):
    """The paper's validity rule: no pair may penetrate by more than d0."""
    pairs, gap = pairs_within(positions, radii, tolerance)
    bad = gap < -tolerance * (1 + 1e-9) - 1e-15
    if bad.any():
        worst = np.argsort(gap[bad])[:5]
        ids = np.arange(len(radii)) if ids is None else ids
        listed = "; ".join(
            f"rows {pairs[bad][k, 0]} and {pairs[bad][k, 1]} (ids {ids[pairs[bad][k, 0]]}, "
            f"{ids[pairs[bad][k, 1]]}) overlap {-gap[bad][k]:.3g} m"
            for k in worst
        )
        raise InputError(
            f"{label}: {int(bad.sum())} pair(s) penetrate deeper than bond_tolerance "
            f"d0 = {tolerance:g} m (an invalid model, paper 2.1); worst: {listed}"
        )
    return pairs, gap


def rest_lengths(positions, bonds):
    if len(bonds) == 0:
        return np.zeros(0)
    return np.linalg.norm(positions[bonds[:, 1]] - positions[bonds[:, 0]], axis=1)


# ----------------------------------------------------------------------------- readers


def _read_csv(path: Path, label: str) -> pd.DataFrame:
    if not path.is_file():
        raise InputError(f"{label}: file {str(path)!r} does not exist")
    try:
        return pd.read_csv(path, skipinitialspace=True)
    except Exception as exc:  # pandas raises many types for broken CSV
        raise InputError(f"{label}: cannot read {path.name} as CSV: {exc}") from None


def _numeric_column(df: pd.DataFrame, col: str, path: Path, label: str) -> np.ndarray:
    values = pd.to_numeric(df[col], errors="coerce")
    bad = values.isna() | ~np.isfinite(values.fillna(0.0))
    if bad.any():
        row = int(np.flatnonzero(bad.to_numpy())[0])
        raise InputError(
            f"{label}: {path.name} row {row + 2} column {col} = {df[col].iloc[row]!r}: not a finite number"
        )
    return values.to_numpy(dtype=float)


def read_particle_file(path: Path, label: str = "specimen.file"):
    df = _read_csv(path, label)
    cols = [str(c).strip() for c in df.columns]
    df.columns = cols
    missing = [c for c in ("x", "y", "z", "r") if c not in cols]
    if missing:
        raise InputError(
            f"{label}: {path.name} lacks column(s) {', '.join(missing)} "
            f"(needs a header row with x,y,z,r in metres; id optional); found {cols}"
        )
    allowed = ("id", "x", "y", "z", "r", "vx", "vy", "vz")
    unknown = [c for c in cols if c not in allowed]
    if unknown:
        raise InputError(f"{label}: {path.name} has unknown column(s) {unknown}; allowed: {','.join(allowed)}")
    given_v = [c for c in ("vx", "vy", "vz") if c in cols]
    if given_v and len(given_v) != 3:
        raise InputError(f"{label}: {path.name} has {given_v} but initial velocities need all of vx,vy,vz")
    if len(df) == 0:
        raise InputError(f"{label}: {path.name} has no particle rows")
    xyz = np.column_stack([_numeric_column(df, c, path, label) for c in ("x", "y", "z")])
    r = _numeric_column(df, "r", path, label)
    if (r <= 0).any():
        row = int(np.flatnonzero(r <= 0)[0])
        raise InputError(f"{label}: {path.name} row {row + 2} r = {float(r[row]):g}: radius must be > 0")
    if "id" in cols:
        raw = _numeric_column(df, "id", path, label)
        if not np.all(raw == np.round(raw)):
            row = int(np.flatnonzero(raw != np.round(raw))[0])
            raise InputError(f"{label}: {path.name} row {row + 2} id = {float(raw[row]):g}: ids must be integers")
        ids = raw.astype(np.int64)
        uniq, counts = np.unique(ids, return_counts=True)
        if (counts > 1).any():
            dup = uniq[counts > 1][0]
            rows = (np.flatnonzero(ids == dup) + 2).tolist()
            raise InputError(f"{label}: {path.name} duplicate id {dup} on rows {rows}")
    else:
        ids = np.arange(len(r), dtype=np.int64)
    v = np.column_stack([_numeric_column(df, c, path, label) for c in ("vx", "vy", "vz")]) if given_v else None
    return ids, xyz, r, v


def read_bond_file(path: Path, n: int, label: str = "specimen.bonds_file"):
    """Bonds (i<j, sorted) and their l0 when the file has an l0 column (else None: measured)."""
    df = _read_csv(path, label)
    df.columns = [str(c).strip() for c in df.columns]
    if not {"i", "j"} <= set(df.columns):
        raise InputError(f"{label}: {path.name} needs columns i,j (row indices); found {list(df.columns)}")
    ij = np.column_stack([_numeric_column(df, c, path, label) for c in ("i", "j")])
    for k, (i, j) in enumerate(ij):
        if i != int(i) or j != int(j) or not (0 <= i < n and 0 <= j < n):
            raise InputError(
                f"{label}: {path.name} row {k + 2} (i={i:g}, j={j:g}): indices must be integers in 0..{n - 1}"
            )
        if i == j:
            raise InputError(f"{label}: {path.name} row {k + 2}: a particle cannot bond to itself ({int(i)})")
    l0 = None
    if "l0" in df.columns:
        l0 = _numeric_column(df, "l0", path, label)
        if (l0 <= 0).any():
            k = int(np.flatnonzero(l0 <= 0)[0])
            raise InputError(f"{label}: {path.name} row {k + 2} l0 = {float(l0[k]):g}: must be > 0")
    bonds = np.sort(ij.astype(np.int64), axis=1)
    uniq, inverse, counts = np.unique(bonds, axis=0, return_inverse=True, return_counts=True)
    if (counts > 1).any():
        k = int(np.flatnonzero(counts[inverse.ravel()] > 1)[1])
        raise InputError(f"{label}: {path.name} row {k + 2}: bond {tuple(bonds[k])} is listed twice")
    order = np.lexsort((bonds[:, 1], bonds[:, 0]))
    return bonds[order], (None if l0 is None else l0[order])


# ----------------------------------------------------------------------------- generators


def cache_dir() -> Path:
    root = os.environ.get("DEMCROSS_CACHE") or Path.home() / ".cache" / "demcross"
    return Path(root)


def generator_key(spec: SpecimenSpec) -> str:
    recipe = {"generator": spec.generator, "box": list(spec.box), "radius": list(spec.radius)}
    return hashlib.sha256(json.dumps(recipe, sort_keys=True).encode()).hexdigest()[:16]


def shipped_particle_file(spec: SpecimenSpec) -> Path | None:
    res = resources.files(SHIPPED) / f"{spec.generator}-{generator_key(spec)}.csv"
    return Path(str(res)) if res.is_file() else None


def run_esys_packer(spec: SpecimenSpec, out: Path) -> Path:
    """Run the paper's packer in ESyS-Particle's own Python (never in this process)."""
    if not Path(DEBIAN_PYTHON).exists():
        raise EngineFailure(f"specimen.generator = 'esys-random-box' needs {DEBIAN_PYTHON} with ESyS-Particle")
    script = Path(str(resources.files("demcross.recipes") / "esys_random_box.py"))
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(f".tmp{os.getpid()}")
    args = [DEBIAN_PYTHON, str(script), *map(repr, spec.box), *map(repr, spec.radius), str(tmp)]
    proc = subprocess.run(args, capture_output=True, text=True)
    if proc.returncode != 0:
        tail = (proc.stderr or proc.stdout).strip().splitlines()[-5:]
        raise EngineFailure(
            "specimen.generator = 'esys-random-box': the ESyS-Particle packer failed "
            f"(is the esys-particle package installed?): {' | '.join(tail)}"
        )
    os.replace(tmp, out)
    return out


def generated_particle_file(spec: SpecimenSpec) -> Path:
    shipped = shipped_particle_file(spec)
    if shipped is not None:
        return shipped
    cached = cache_dir() / "specimens" / f"{spec.generator}-{generator_key(spec)}.csv"
    if not cached.is_file():
        run_esys_packer(spec, cached)
    return cached


# ----------------------------------------------------------------------------- build


def perturb(positions: np.ndarray, amount: float, seed: int) -> np.ndarray:
    if amount == 0:
        return positions
    rng = np.random.default_rng(seed)
    return positions + rng.normal(scale=amount, size=positions.shape)


def build_specimen(scenario: Scenario) -> Specimen:
    spec = scenario.specimen
    tol = spec.bond_tolerance
    if spec.file is not None:
        ids, xyz, r, v = read_particles(Path(spec.file), spec.format)
        box, origin = None, str(spec.file)
    else:
        path = generated_particle_file(spec)
        ids, xyz, r, v = read_particle_file(path, label=f"generated specimen {path.name}")
        box, origin = tuple(spec.box), f"{spec.generator} {list(spec.box)} {list(spec.radius)}"
    label = f"specimen ({origin})"
    pairs, _ = check_penetration(xyz, r, tol, label, ids)
    bonds, l0 = read_bond_file(Path(spec.bonds_file), len(r)) if spec.bonds_file else (pairs, None)
    ids, xyz, r, v, bonds, l0, geometry = carve(spec.shape, ids, xyz, r, v, bonds, l0, box, label)
    # The bond topology is that of the stated packing; a perturbation (ensembles) moves the centres
    # afterwards and l0 follows, so every realisation starts stress-free with the same bonds.
    xyz = perturb(xyz, spec.perturbation, spec.seed)
    return Specimen(
        ids=ids,
        positions=xyz,
        radii=r,
        bonds=bonds,
        rest_lengths=rest_lengths(xyz, bonds) if l0 is None else l0,
        velocities=v,
        box=box,
        origin=origin,
        extra={"geometry": geometry},
    )


def read_specimen_folder(folder: Path) -> Specimen:
    """Read back the particles.csv / bonds.csv pair a run directory holds under inputs/."""
    p = pd.read_csv(folder / "particles.csv")
    b = pd.read_csv(folder / "bonds.csv")
    moving = {"vx", "vy", "vz"} <= set(p.columns)
    return Specimen(
        velocities=p[["vx", "vy", "vz"]].to_numpy(float) if moving else None,
        ids=p["id"].to_numpy(np.int64),
        positions=p[["x", "y", "z"]].to_numpy(float),
        radii=p["r"].to_numpy(float),
        bonds=b[["i", "j"]].to_numpy(np.int64).reshape(-1, 2),
        rest_lengths=b["l0"].to_numpy(float),
        origin=str(folder),
    )
