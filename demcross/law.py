"""The paper's law, stated once (Nowicki, section 2.1; see shared notes/paper.md).

Every adapter takes its numbers from here so that the physics is written in one place:
  bond       F = k   * A_ij * (l - l0),   A_ij = pi * min(r_i, r_j)^2, broken for good when
             l - l0 >= break_tension or l0 - l >= break_compression;
  repulsion  F = k_r * A_ij * overlap     for pairs without an intact bond;
  wall       F = k_w * pi * r^2 * penetration, one-sided (a platen only pushes);
  platens    move toward the centre along z, exactly s(t) at step boundaries.
"""

from __future__ import annotations

import numpy as np


def contact_area(ri, rj):
    """Great-circle area of the smaller sphere."""
    return np.pi * np.minimum(ri, rj) ** 2


def wall_area(r):
    return np.pi * np.asarray(r) ** 2


def sphere_mass(r, density):
    return density * 4.0 / 3.0 * np.pi * np.asarray(r) ** 3


def platen_travel(t, motion: str, acceleration: float, velocity: float):
    """Distance each platen has moved toward the centre at time t (from rest for 'accelerate')."""
    t = np.asarray(t, dtype=float)
    if motion == "accelerate":
        return 0.5 * acceleration * t**2
    if motion == "velocity":
        return velocity * t
    raise ValueError(f"unknown platen motion {motion!r}")


def platen_speed(t, motion: str, acceleration: float, velocity: float):
    t = np.asarray(t, dtype=float)
    if motion == "accelerate":
        return acceleration * t
    return np.full_like(t, velocity)


def initial_platen_z(z, r, gap: float) -> tuple[float, float]:
    """Bottom and top platen heights at t = 0: `gap` below the lowest and above the highest sphere."""
    return float(np.min(z - r) - gap), float(np.max(z + r) + gap)


def platen_faces(steps, dt: float, z0: tuple[float, float], motion: str, acceleration: float, velocity: float):
    """Bottom and top platen heights at the given step numbers (t = step * dt): each platen has moved
    platen_travel toward the centre from its height z0 = (bottom, top) at t = 0."""
    travel = platen_travel(np.asarray(steps) * dt, motion, acceleration, velocity)
    return z0[0] + travel, z0[1] - travel
