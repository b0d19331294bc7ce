"""`loading.case = "tension"`: direct tension by two grips; the platens are not used.

Boundary: the spheres whose centre lies within `loading.grip_depth` (default: the largest radius) of
the specimen's top face max(z + r) form the top grip, those within it of the bottom face min(z - r) the
bottom grip. Each grip moves rigidly: its spheres keep their x and y and move along z with it, apart,
by demcross.laws.shared.platen_travel (`velocity`, or `acceleration` from rest), exactly at every step; the
other spheres are free. Refused: a grip holding more than MAX_GRIP_FRACTION of the spheres or none, grips
that share a sphere, a platen_gap (the grips hold the specimen from the start), grip_depth with another
case.

Dataset: top_force_N and bottom_force_N are the forces the specimen exerts on each grip along z, with the
platens' sign convention (compression positive: up on the top grip, down on the bottom grip), so a
specimen in tension gives negative values; platen_gap_m is the distance between the grips' faces,
H0 + 2 x travel; kinetic_energy_J is that of the free spheres (the gripped ones move as prescribed).
Response: axial strain = grip travel (both grips) over the initial height H0, extension positive;
axial stress = minus the mean of the two grip forces over the initial cross-section, tension positive;
lateral strain = the mid-height gauge's radial strain (loadcases/base.py), extension positive as the axial
strain, so Poisson's ratio is minus the slope of lateral against axial strain. Properties: Young's modulus
and Poisson's ratio over the elastic window below the peak (measures.uniaxial_fit), on every shape.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from demcross.errors import InputError
from demcross.laws.shared import platen_speed, platen_travel

from . import platens
from .base import BOTTOM_GRIP, FREE, TOP_GRIP, Boundary, gauge_of
from .measures import Curve, uniaxial_fit

NAME = "tension"
SUMMARY = "grips pull the specimen apart, no platens"
PARTS = {"grips": "the spheres within grip_depth of the top and bottom faces move rigidly with their grip, "
                  "apart, exactly by the platen travel s(t) at every step"}
MAX_GRIP_FRACTION = 0.40
# a centre exactly grip_depth from the face (a lattice layer) is in the grip whatever the last bit says
DEPTH_TOLERANCE = 1e-9
BOTH_GRIPS = 2  # a sphere within grip_depth of both faces: refused by check


def grip_depth(scenario, specimen) -> float:
    depth = scenario.loading.grip_depth
    return float(specimen.radii.max()) if depth is None else float(depth)


def faces(positions: np.ndarray, radii: np.ndarray) -> tuple[float, float]:
    return float(np.min(positions[:, 2] - radii)), float(np.max(positions[:, 2] + radii))


def grip_membership(positions: np.ndarray, radii: np.ndarray, depth: float) -> np.ndarray:
    bottom, top = faces(positions, radii)
    z = positions[:, 2]
    reach = depth * (1 + DEPTH_TOLERANCE)
    grip = np.full(len(radii), FREE, dtype=np.int8)
    in_top, in_bottom = top - z <= reach, z - bottom <= reach
    grip[in_top] = TOP_GRIP
    grip[in_bottom] = BOTTOM_GRIP
    grip[in_top & in_bottom] = BOTH_GRIPS
    return grip


def boundary(scenario, specimen) -> Boundary:
    grip = grip_membership(specimen.positions, specimen.radii, grip_depth(scenario, specimen))
    return Boundary(case=NAME, platens=False, grip=grip, grip_faces_z0=faces(specimen.positions, specimen.radii),
                    **gauge_of(specimen.positions, specimen.radii))


def check(scenario, specimen) -> None:
    if scenario.loading.platen_gap != 0:
        raise InputError(
            f"loading.platen_gap = {scenario.loading.platen_gap:g}: with case = 'tension' the grips hold the "
            "specimen from the start; there are no platens and no gap (leave platen_gap at 0)"
        )
    depth = grip_depth(scenario, specimen)
    shown = f"loading.grip_depth = {depth:g} m" + (" (the default: the largest radius)"
                                                   if scenario.loading.grip_depth is None else "")
    grip = grip_membership(specimen.positions, specimen.radii, depth)
    n = len(grip)
    if np.any(grip == BOTH_GRIPS):
        raise InputError(f"{shown}: the two grips would share {int(np.sum(grip == BOTH_GRIPS))} of the {n} spheres; "
                         "use a smaller grip_depth")
    for name, value in (("top", TOP_GRIP), ("bottom", BOTTOM_GRIP)):
        held = int(np.sum(grip == value))
        if held == 0:
            raise InputError(f"{shown}: the {name} grip holds no sphere (no centre within grip_depth of the "
                             f"{name} face); use a larger grip_depth")
        if held > MAX_GRIP_FRACTION * n:
            raise InputError(
                f"{shown}: the {name} grip takes {held} of the {n} spheres ({100 * held / n:.0f} %), more than "
                f"{100 * MAX_GRIP_FRACTION:.0f} %; use a smaller grip_depth or a taller specimen"
            )


def refuse_fields_of_other_cases(scenario) -> None:
    if scenario.loading.case != NAME and scenario.loading.grip_depth is not None:
        raise InputError(
            f"loading.grip_depth = {scenario.loading.grip_depth:g}: grips exist only with case = 'tension' "
            f"(this scenario has case = {scenario.loading.case!r})"
        )


def axial(df, geometry, scenario=None):
    """(axial strain, axial stress in Pa) per row, extension and tension positive."""
    h0 = geometry.height_m
    gap = df["platen_gap_m"].to_numpy(float)
    strain = np.maximum(gap - h0, 0.0) / h0
    force = 0.5 * (df["top_force_N"].to_numpy(float) + df["bottom_force_N"].to_numpy(float))
    return strain, -force / geometry.cross_section_m2


def lateral(df, geometry, scenario=None):
    return None


def lateral_strain(df, geometry, scenario=None):
    """Lateral strain per row, extension positive (as the axial strain): the gauge's radial strain."""
    return platens.gauge_strain(df)


def produced_properties(shape: str) -> tuple[str, ...]:
    """The properties (demcross.response.Response fields) this case gives a value for, on any shape."""
    return ("youngs_modulus_Pa", "poissons_ratio", "peak_stress_Pa", "strain_at_peak")


def strength(shape: str) -> tuple[str, str]:
    """Which strength this case measures and the property holding it: the direct tensile strength, the peak
    (tension positive), on every shape."""
    return ("tensile", "peak_stress_Pa")


def properties(curve: Curve, geometry, scenario=None) -> dict:
    """This case's own properties (the peak is every case's, demcross/response.py)."""
    return uniaxial_fit(curve)


# ----------------------------------------------------------------------------- the reference engine's part


class ReferenceGrips:
    """Rigid prescribed motion of the gripped spheres inside the reference solver.

    At every force evaluation (time t) the gripped spheres are put exactly at x0 +- travel(t) along z with
    velocity +-speed(t); their force rows are then read as the grips' reaction and zeroed, so that the
    integrator's kicks leave the prescribed velocities alone.
    """

    def __init__(self, params: dict, root: Path, x0: np.ndarray, loading: dict):
        grip = pd.read_csv(Path(root) / params["file"])["grip"].to_numpy()
        self.top, self.bottom = np.flatnonzero(grip == TOP_GRIP), np.flatnonzero(grip == BOTTOM_GRIP)
        self.free = grip == FREE
        self.x0_top_z, self.x0_bottom_z = x0[self.top, 2].copy(), x0[self.bottom, 2].copy()
        self.faces_z0 = (params["bottom_z0"], params["top_z0"])
        self.motion = (loading["motion"], loading["acceleration"], loading["velocity"])

    def travel(self, t: float) -> float:
        return float(platen_travel(t, *self.motion))

    def impose(self, x: np.ndarray, v: np.ndarray, t: float) -> None:
        s, speed = self.travel(t), float(platen_speed(t, *self.motion))
        x[self.top, 2], x[self.bottom, 2] = self.x0_top_z + s, self.x0_bottom_z - s
        v[self.top] = (0.0, 0.0, speed)
        v[self.bottom] = (0.0, 0.0, -speed)

    def react(self, f: np.ndarray) -> tuple[float, float]:
        """(top, bottom) force of the specimen on each grip, compression positive; zeroes the grips' rows."""
        top, bottom = float(f[self.top, 2].sum()), -float(f[self.bottom, 2].sum())
        f[self.top] = 0.0
        f[self.bottom] = 0.0
        return top, bottom

    def faces(self, t: float) -> tuple[float, float]:
        s = self.travel(t)
        return self.faces_z0[0] - s, self.faces_z0[1] + s
