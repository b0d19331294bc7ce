"""The paper's law, stated once (Nowicki, section 2.1; see shared notes/paper.md).

Every adapter takes its numbers from here, and the reference solver and the stability limit compute
with these functions, so that the physics is written in one place. Importable with numpy alone: engine
drivers run under Debian's python may copy this file next to them and import it.
  bond       F = k   * A_ij * (l - l0),   A_ij = pi * min(r_i, r_j)^2, broken for good when
             l - l0 >= break_tension or l0 - l >= break_compression;
  repulsion  F = k_r * A_ij * overlap     for pairs without an intact bond;
  wall       F = k_w * pi * r^2 * penetration, one-sided (a platen only pushes);
  platens    move toward the centre along z, exactly s(t) at step boundaries.
"""

from __future__ import annotations

import numpy as np

# ---------------------------------------------------------------------------------- areas and masses


def contact_area(ri, rj):
    """Great-circle area of the smaller sphere."""
    return np.pi * np.minimum(ri, rj) ** 2


def wall_area(r):
    return np.pi * np.asarray(r) ** 2


def sphere_mass(r, density):
    return density * 4.0 / 3.0 * np.pi * np.asarray(r) ** 3


# ---------------------------------------------------------------------------------- forces


def pair_stiffness(k, ri, rj):
    """kA of a sphere pair, N/m: the bond's with k = bond stiffness, the repulsion's with k = k_r."""
    return k * contact_area(ri, rj)


def sphere_wall_stiffness(k_w, r):
    """k_w*pi*r^2 of a sphere against a platen, N/m."""
    return k_w * wall_area(r)


def overlap(ri, rj, distance):
    """How far two spheres interpenetrate (negative when apart), m."""
    return ri + rj - distance


def central_force(stiffness, amount, separation, distance):
    """Per pair, the force on its first sphere, N: stiffness*amount along the centre line, toward the
    second sphere when amount > 0 (a bond's extension l - l0; minus the overlap for repulsion).
    separation is x_j - x_i (P, 3), distance its length (P,)."""
    return (stiffness * amount / distance)[:, None] * separation


def bond_breaks(extension, break_tension, break_compression):
    """Which bonds break now, (in tension, in compression): l - l0 >= break_tension or l0 - l >=
    break_compression (inf: never). A bond breaks before it acts, for good."""
    return extension >= break_tension, -extension >= break_compression


def platen_penetration(z, r, bottom_z, top_z):
    """How far each sphere reaches into the bottom and into the top platen, m, >= 0: r minus the centre's
    distance inside the platen, so a centre that has passed a platen is still pushed back."""
    return np.maximum(r - (z - bottom_z), 0.0), np.maximum(r - (top_z - z), 0.0)


# ---------------------------------------------------------------------------------- platens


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


def platen_heights(t, bottom_z0: float, top_z0: float, motion: str, acceleration: float, velocity: float):
    """Bottom and top platen faces at time t: each moves platen_travel(t) toward the centre."""
    s = platen_travel(t, motion, acceleration, velocity)
    return bottom_z0 + s, top_z0 - s


def initial_platen_z(z, r, gap: float) -> tuple[float, float]:
    """Bottom and top platen heights at t = 0: `gap` below the lowest and above the highest sphere."""
    return float(np.min(z - r) - gap), float(np.max(z + r) + gap)


def platen_faces(steps, dt: float, z0: tuple[float, float], motion: str, acceleration: float, velocity: float):
    """Bottom and top platen heights at the given step numbers (t = step * dt): each platen has moved
    platen_travel toward the centre from its height z0 = (bottom, top) at t = 0."""
    travel = platen_travel(np.asarray(steps) * dt, motion, acceleration, velocity)
    return z0[0] + travel, z0[1] - travel
