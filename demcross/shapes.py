"""Specimen shapes, carved from a packing: `specimen.shape = "box" | "cylinder" | "disc"`.

The region a shape is carved from is the packing box: [0, box] for a generator (the packer fills
exactly that box), the spheres' bounding box (min(c - r) .. max(c + r) per axis) for a file. A sphere is
kept when its centre lies inside the shape; a bond is kept when both of its spheres are.

  box       the region itself (nothing is carved)
  cylinder  axis z through the region's centre: diameter = the region's x edge, height = its z edge
            (needs the y edge >= the x edge, so that the circle fits)
  disc      a Brazilian disc, axis x through the region's centre: diameter = the region's z edge,
            thickness = its x edge (needs the y edge >= the z edge); the platens load it along a
            diameter (z)

ShapeGeometry is what the macro response (demcross/response.py) divides by: the initial height
(the distance the platens see, max(z + r) - min(z - r) of the kept spheres) and the nominal
cross-section normal to z (box: x edge x y edge; cylinder: pi D^2 / 4; disc: D x t, its
diametral plane).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields

import numpy as np

from .errors import InputError

SHAPES = ("box", "cylinder", "disc")
# A file's bounding box is measured, so a lattice whose x and y edges are equal may differ in the last bits.
FIT_TOLERANCE = 1e-9


@dataclass(frozen=True)
class ShapeGeometry:
    shape: str
    region_lo: tuple[float, float, float]  # m, the box the shape was carved from
    region_hi: tuple[float, float, float]
    height_m: float  # initial specimen height along z (sphere surfaces)
    cross_section_m2: float  # nominal section normal to z
    diameter_m: float | None = None  # cylinder and disc
    thickness_m: float | None = None  # disc
    volume_m3: float | None = None  # of the nominal shape, for the porosity


    def as_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, data, label: str) -> "ShapeGeometry":
        """The inverse of as_dict, for a geometry read back from a run.json (a rerun carries its source run's
        carved shape); anything else is refused (InputError) naming label's field, its value and why."""
        if not isinstance(data, dict) or set(data) != {f.name for f in fields(cls)}:
            raise InputError(f"{label}: expected the fields {', '.join(f.name for f in fields(cls))}")
        if data["shape"] not in SHAPES:
            raise InputError(f"{label}.shape = {data['shape']!r}: unknown shape; known: {', '.join(SHAPES)}")
        out = {"shape": data["shape"]}
        for name in ("region_lo", "region_hi"):
            value = data[name]
            if not (isinstance(value, list) and len(value) == 3 and all(_finite(x) for x in value)):
                raise InputError(f"{label}.{name} = {value!r}: expected three finite numbers (m)")
            out[name] = tuple(float(x) for x in value)
        optional = ("diameter_m", "thickness_m", "volume_m3")
        for name in ("height_m", "cross_section_m2") + optional:
            value = data[name]
            if value is None and name in optional:
                out[name] = None
                continue
            if not (_finite(value) and value > 0):
                raise InputError(f"{label}.{name} = {value!r}: expected a finite number > 0")
            out[name] = float(value)
        return cls(**out)


def _finite(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def region(positions: np.ndarray, radii: np.ndarray, box: tuple[float, float, float] | None):
    """The packing box: [0, box] for a generator, the spheres' bounding box for a file."""
    if box is not None:
        return np.zeros(3), np.asarray(box, dtype=float)
    return (positions - radii[:, None]).min(axis=0), (positions + radii[:, None]).max(axis=0)


def inside(shape: str, positions: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Which centres lie inside the shape carved from the box [lo, hi] (boundary included)."""
    edge, centre = hi - lo, 0.5 * (lo + hi)
    in_box = np.all((positions >= lo) & (positions <= hi), axis=1)
    if shape == "box":
        return in_box
    if shape == "cylinder":
        rho2 = (positions[:, 0] - centre[0]) ** 2 + (positions[:, 1] - centre[1]) ** 2
        return in_box & (rho2 <= (0.5 * edge[0]) ** 2)
    if shape == "disc":
        rho2 = (positions[:, 1] - centre[1]) ** 2 + (positions[:, 2] - centre[2]) ** 2
        return in_box & (rho2 <= (0.5 * edge[2]) ** 2)
    raise InputError(f"specimen.shape = {shape!r}: unknown shape; known: {', '.join(SHAPES)}")


def _check_fits(shape: str, edge: np.ndarray) -> None:
    need = {"cylinder": (0, "x", "diameter"), "disc": (2, "z", "diameter")}.get(shape)
    if need is None:
        return
    axis, name, what = need
    if edge[1] < edge[axis] * (1 - FIT_TOLERANCE):
        raise InputError(
            f"specimen.shape = {shape!r}: its {what} is the packing box's {name} edge ({edge[axis]:g} m), "
            f"which does not fit in the y edge ({edge[1]:g} m); use a box with y >= {name}"
        )


def carve(shape: str, ids, positions, radii, velocities, bonds, rest_lengths, box, label: str = "specimen"):
    """Keep the spheres whose centre lies inside `shape`, and the bonds between kept spheres.

    bonds are row indices (M, 2); rest_lengths (M,) or None. Returns the same tuple, re-indexed, and the
    kept specimen's ShapeGeometry. A box keeps every sphere (all centres lie in their packing box), so
    a box specimen is the packing itself, bit for bit.
    """
    lo, hi = region(positions, radii, box)
    if shape == "box":
        return ids, positions, radii, velocities, bonds, rest_lengths, geometry(shape, positions, radii, lo, hi)
    _check_fits(shape, hi - lo)
    keep = inside(shape, positions, lo, hi)
    kept = int(keep.sum())
    if kept < 2:
        raise InputError(
            f"{label}: specimen.shape = {shape!r}: carving it from the packing ({len(radii)} spheres, box "
            f"{[round(float(x), 9) for x in hi - lo]} m) leaves {kept} sphere(s); a specimen needs at least 2"
        )
    new_index = np.full(len(radii), -1, dtype=np.int64)
    new_index[keep] = np.arange(kept)
    both = keep[bonds[:, 0]] & keep[bonds[:, 1]] if len(bonds) else np.zeros(0, dtype=bool)
    bonds = new_index[bonds[both]].reshape(-1, 2)
    if rest_lengths is not None:
        rest_lengths = rest_lengths[both]
    return (ids[keep], positions[keep], radii[keep], None if velocities is None else velocities[keep],
            bonds, rest_lengths, geometry(shape, positions[keep], radii[keep], lo, hi))


def geometry(shape: str, positions: np.ndarray, radii: np.ndarray, lo, hi) -> ShapeGeometry:
    """The shape's nominal dimensions (from the region) and the kept spheres' initial height."""
    lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    edge = hi - lo
    height = float(np.max(positions[:, 2] + radii) - np.min(positions[:, 2] - radii))
    common = dict(shape=shape, region_lo=tuple(map(float, lo)), region_hi=tuple(map(float, hi)), height_m=height)
    if shape == "cylinder":
        d = float(edge[0])
        return ShapeGeometry(**common, cross_section_m2=math.pi * d * d / 4.0, diameter_m=d,
                             volume_m3=math.pi * d * d / 4.0 * float(edge[2]))
    if shape == "disc":
        d, t = float(edge[2]), float(edge[0])
        return ShapeGeometry(**common, cross_section_m2=d * t, diameter_m=d, thickness_m=t,
                             volume_m3=math.pi * d * d / 4.0 * t)
    return ShapeGeometry(**common, cross_section_m2=float(edge[0] * edge[1]), volume_m3=float(np.prod(edge)))
