"""Potyondy & Cundall's parallel bond, `law.model = "parallel-bond"`, in parallel with the linear contact
with Coulomb friction, on spheres with six degrees of freedom (docs/laws.md is this module in words,
with the per-step order every engine follows).

As Itasca documents `linearpbond` with inactive dashpots and a reference gap of zero (its statement:
Potyondy & Cundall 2004's model). Each function below is one formula of docs/laws.md; the reference
solver (adapters/reference_solver.py) runs them vectorised, one row per bond, contact or sphere.
Importable with numpy alone, like the other laws: an engine driver gets it beside itself as law.py.

Conventions (per pair i < j as the bond list or the contact search gives it; docs/laws.md "Geometry"):
  n      = (x_j - x_i) / d, the contact normal, from i to j;
  x_c    = x_i + (r_i + g/2) n with the gap g = d - r_i - r_j: the middle of the gap (or overlap);
  forces and moments are those acting ON j; i gets the opposite force and moment, and each sphere the
  moment (x_c - x) x force of the force at x_c;
  F_n    the bond's normal force, tension positive (on j: -F_n n); F_s, M_b vectors in the contact plane;
  M_t    the twisting moment about n.
"""

from __future__ import annotations

import numpy as np

try:
    from .shared import (contact_area, initial_platen_z, platen_faces, platen_heights,  # noqa: F401
                         platen_penetration, platen_speed, platen_travel, sphere_mass, sphere_wall_stiffness,
                         wall_area)
except ImportError:  # copied beside an engine driver as law.py, with shared.py (adapters/drivers.py)
    from shared import (contact_area, initial_platen_z, platen_faces, platen_heights,  # noqa: F401
                        platen_penetration, platen_speed, platen_travel, sphere_mass, sphere_wall_stiffness,
                        wall_area)

NAME = "parallel-bond"
#: how a bond of this law breaks (dataset columns bonds_broken_MODE; the others are null)
BREAK_MODES = ("tension", "shear")
#: the spheres rotate: rotational kinetic energy is a quantity of this law
ROTATES = True
#: the preset `demcross engines` shows this law's fidelity on
EXAMPLE = "pbm-smoke"
#: the presets `demcross reproduce --law` runs for this law: the lab tests practitioners calibrate the parallel bond on
REPRODUCTION = ("pbm-ucs", "pbm-brazilian", "pbm-tension")
#: the law's scaling (demcross/calibrate.py's docstring; tests/test_parallel_bond_scaling.py): every stiffness
#: and both bond strengths x c give every force and moment x c (the bond breaks on stresses, so its strengths
#: are stiffness-like; friction, local damping and the radius ratio are ratios and stay); the stiffness whose
#: ratio to the scenario's is c in a calibration
SCALED_FIELDS = ("bond_normal_stiffness", "bond_shear_stiffness", "contact_normal_stiffness",
                 "contact_shear_stiffness", "wall_stiffness", "wall_shear_stiffness", "bond_tensile_strength",
                 "bond_cohesion")
SCALING_STIFFNESS = "bond_normal_stiffness"
#: the strength parameters of the scaling method's 1-D search (one common factor on them, at a given c)
STRENGTH_FIELDS = ("bond_tensile_strength", "bond_cohesion")

# The parts of the law every fidelity table covers, in this order.
PARTS = {
    "bond_normal": "F_n += k_n A du_n, A = pi R^2, R = bond_radius_ratio*min(ri,rj), tension positive",
    "bond_shear": "F_s -= k_s A du_s, incremental, rotated with the contact plane",
    "bond_twist": "M_t -= k_s J dtheta_t, J = pi R^4/2",
    "bond_bending": "M_b -= k_n I dtheta_b, I = pi R^4/4, rotated with the contact plane",
    "bond_stress_free_at_creation": "every bond starts with zero force and moment at the specimen's geometry",
    "break_tension": "broken for good when F_n/A + |M_b| R/I > bond_tensile_strength",
    "break_shear": "else broken when |F_s|/A + |M_t| R/J > bond_cohesion - (F_n/A) tan(bond_friction_angle)",
    "contact_normal": "any overlapping pair, bonded or not: F = k_cn pi min(ri,rj)^2 overlap, pushing only",
    "contact_friction": "incremental shear k_cs pi min(ri,rj)^2 du_s, rotated with the contact plane, "
                        "slipping at friction x normal force",
    "wall_law": "sphere-platen and sphere-wall: F = k_w pi r^2 penetration, pushing only",
    "wall_friction": "incremental shear k_ws pi r^2 du_s against platens and walls, slipping at "
                     "wall_friction x normal force",
    "platen_motion": "platens at exactly s(t) at every step boundary",
    "rotation": "six degrees of freedom, solid-sphere inertia 2/5 m r^2, no gravity",
    "local_damping": "per degree of freedom F -= local_damping |F| sign(v), on the free spheres",
    "integrator": "velocity Verlet in v and omega; the force step sees the half-step velocities",
}

#: a solid sphere's moment of inertia is this times m r^2
INERTIA_FACTOR = 0.4

# ---------------------------------------------------------------------------------- spheres


def sphere_inertia(mass, r):
    """Moment of inertia of a solid sphere, kg m^2: 2/5 m r^2."""
    return INERTIA_FACTOR * np.asarray(mass) * np.asarray(r) ** 2


# ---------------------------------------------------------------------------------- bond geometry


def bond_radius(ri, rj, ratio):
    """R = ratio * min(r_i, r_j), m."""
    return ratio * np.minimum(ri, rj)


def bond_section(radius):
    """Area A = pi R^2, second moment I = pi R^4/4 and polar moment J = pi R^4/2 of the bond's disc."""
    radius = np.asarray(radius, dtype=float)
    area = np.pi * radius**2
    second = 0.25 * np.pi * radius**4
    return area, second, 2.0 * second


def contact_geometry(xi, xj, ri, rj):
    """Per pair (P rows): unit normal n from i to j (P, 3), centre distance d (P,), contact point x_c,
    the middle of the gap or overlap, x_i + (r_i + g/2) n with g = d - r_i - r_j (P, 3)."""
    separation = xj - xi
    distance = np.sqrt(np.einsum("pk,pk->p", separation, separation))
    normal = separation / distance[:, None]
    gap = distance - ri - rj
    point = xi + (ri + 0.5 * gap)[:, None] * normal
    return normal, distance, point


# ---------------------------------------------------------------------------------- rotation of the contact plane


def rotate_onto_plane(vectors, old_normal, new_normal):
    """Vectors of the old contact plane (P, 3) turned by the smallest rotation that takes the old unit
    normal onto the new one: v' = c v + k x v + k (k.v)/(1 + c), k = n_old x n_new, c = n_old.n_new
    (Rodrigues' formula without its sine: exact, and no division by a vanishing angle)."""
    k = np.cross(old_normal, new_normal)
    c = np.einsum("pk,pk->p", old_normal, new_normal)
    kv = np.einsum("pk,pk->p", k, vectors)
    return c[:, None] * vectors + np.cross(k, vectors) + (kv / (1.0 + c))[:, None] * k


def twirl(vectors, normal, angle):
    """Vectors turned about the unit normal by angle (P,): the pair's mean spin about its normal over
    the step, 1/2 (omega_i + omega_j).n dt. v' = v cos a + (n x v) sin a + n (n.v)(1 - cos a)."""
    cos, sin = np.cos(angle), np.sin(angle)
    nv = np.einsum("pk,pk->p", normal, vectors)
    return cos[:, None] * vectors + sin[:, None] * np.cross(normal, vectors) + (nv * (1.0 - cos))[:, None] * normal


def follow_contact_plane(vectors, old_normal, new_normal, spin_i, spin_j, dt):
    """A contact's stored in-plane vectors (shear force, bending moment) carried into the new contact
    plane: rotate_onto_plane, then twirl by the pair's mean spin about the new normal."""
    turned = rotate_onto_plane(vectors, old_normal, new_normal)
    angle = 0.5 * np.einsum("pk,pk->p", spin_i + spin_j, new_normal) * dt
    return twirl(turned, new_normal, angle)


# ---------------------------------------------------------------------------------- relative motion


def relative_motion(normal, point, xi, xj, vi, vj, wi, wj, dt):
    """The step's increments at the contact point, from the velocities the force step sees:
    du = [(v_j + w_j x (x_c - x_j)) - (v_i + w_i x (x_c - x_i))] dt, split into du_n = du.n (opening
    positive) and du_s = du - du_n n; dtheta = (w_j - w_i) dt, split into dtheta_t = dtheta.n and
    dtheta_b = dtheta - dtheta_t n."""
    velocity = (vj + np.cross(wj, point - xj)) - (vi + np.cross(wi, point - xi))
    du = velocity * dt
    du_n = np.einsum("pk,pk->p", du, normal)
    du_s = du - du_n[:, None] * normal
    dtheta = (wj - wi) * dt
    dtheta_t = np.einsum("pk,pk->p", dtheta, normal)
    dtheta_b = dtheta - dtheta_t[:, None] * normal
    return du_n, du_s, dtheta_t, dtheta_b


# ---------------------------------------------------------------------------------- the parallel bond


def bond_update(normal_force, shear_force, twist, bending, du_n, du_s, dtheta_t, dtheta_b,
                k_n, k_s, area, second, polar):
    """The bond's force and moment after the step (its shear force and bending moment already in the
    new contact plane): F_n + k_n A du_n, F_s - k_s A du_s, M_t - k_s J dtheta_t, M_b - k_n I dtheta_b."""
    return (normal_force + k_n * area * du_n,
            shear_force - (k_s * area)[:, None] * du_s,
            twist - k_s * polar * dtheta_t,
            bending - (k_n * second)[:, None] * dtheta_b)


def bond_stresses(normal_force, shear_force, twist, bending, radius, area, second, polar):
    """Largest tensile and shear stress on the bond's periphery, Pa:
    sigma = F_n/A + |M_b| R/I, tau = |F_s|/A + |M_t| R/J."""
    sigma = normal_force / area + norm(bending) * radius / second
    tau = norm(shear_force) / area + np.abs(twist) * radius / polar
    return sigma, tau


def shear_strength(normal_force, area, cohesion, friction_angle_deg):
    """cohesion - sigma_n tan(friction angle), sigma_n = F_n/A tensile positive, Pa."""
    return cohesion - normal_force / area * np.tan(np.radians(friction_angle_deg))


def bond_breaks(sigma, tau, strength_shear, tensile_strength):
    """Which bonds break now, (in tension, in shear): sigma > tensile strength; else tau > the shear
    strength. Tested after the step's update, before the bond acts: a broken bond carries nothing from
    that step on (inf: never)."""
    tension = sigma > tensile_strength
    return tension, ~tension & (tau > strength_shear)


# ---------------------------------------------------------------------------------- the linear contact


def contact_shear(shear_force, du_s, k_s, normal_force, friction):
    """The incremental Coulomb shear force of a contact after the step (stored force already in the new
    plane): F* = F_s - k_s du_s, scaled back to friction x normal force when it exceeds it. Returns the
    force and whether the contact slips."""
    trial = shear_force - np.asarray(k_s)[:, None] * du_s
    size = norm(trial)
    limit = friction * normal_force
    slipping = size > limit
    scale = np.where(slipping, limit / np.where(size > 0, size, 1.0), 1.0)
    return trial * scale[:, None], slipping


# ---------------------------------------------------------------------------------- walls


def wall_penetration(x, r, axis: int, inward: int, position: float):
    """How far each sphere reaches into a plane wall normal to `axis` at `position` that pushes toward
    inward x axis (+1 or -1): p = r - inward (x_axis - position), > 0 when touching (shared's
    platen_penetration for the platens)."""
    return r - inward * (x[:, axis] - position)


def wall_contact_point(x, r, penetration, normal):
    """x_c = x - (r - p/2) n_w: the middle of the penetration, n_w the wall's unit normal into the specimen."""
    return x - (r - 0.5 * penetration)[:, None] * normal


def wall_slip(normal, point, x, v, w, dt):
    """The tangential increment of a sphere's contact point against a wall that does not move
    tangentially: du = (v + w x (x_c - x)) dt, du_s = du - (du.n_w) n_w."""
    du = (v + np.cross(w, point - x)) * dt
    return du - np.einsum("pk,pk->p", du, normal)[:, None] * normal


# ---------------------------------------------------------------------------------- energies


def bond_energy(normal_force, shear_force, twist, bending, k_n, k_s, area, second, polar):
    """Strain energy of each bond, J: F_n^2/(2 k_n A) + |F_s|^2/(2 k_s A) + M_t^2/(2 k_s J) + |M_b|^2/(2 k_n I)."""
    return (normal_force**2 / (2 * k_n * area) + norm(shear_force) ** 2 / (2 * k_s * area)
            + twist**2 / (2 * k_s * polar) + norm(bending) ** 2 / (2 * k_n * second))


def spring_energy(k_normal, depth, shear_force, k_shear):
    """Strain energy of a contact or wall contact, J: k_n depth^2/2 + |F_s|^2/(2 k_s) (0 for k_s = 0)."""
    shear = norm(shear_force) ** 2
    with np.errstate(divide="ignore", invalid="ignore"):
        shear_part = np.where(k_shear > 0, shear / (2 * np.where(k_shear > 0, k_shear, 1.0)), 0.0)
    return 0.5 * k_normal * depth**2 + shear_part


# ---------------------------------------------------------------------------------- spheres' equations of motion


def local_damping(load, velocity, coefficient):
    """Cundall's local non-viscous damping, per degree of freedom: load - coefficient |load| sign(velocity)
    (the force or moment on each free sphere, with the velocities the force step sees)."""
    return load - coefficient * np.abs(load) * np.sign(velocity)


def contact_arms(ri, rj, distance):
    """Distances of x_c from each centre along n: r_i + g/2 and r_j + g/2 (g = d - r_i - r_j)."""
    half_gap = 0.5 * (distance - ri - rj)
    return ri + half_gap, rj + half_gap


def pair_loads(force_on_j, shear_on_j, moment_on_j, normal, arm_i, arm_j):
    """The force and moment each sphere of a pair gets from a contact's force F at x_c (its shear part
    F_s) and moment M: j: F, M + (x_c - x_j) x F = M - arm_j n x F_s; i: -F, -M - (x_c - x_i) x F =
    -M - arm_i n x F_s. x_c - x lies along n, so the normal part has no moment: written with the arms, a
    pure normal force gives exactly 0, not the round-off of (x_c - x) x F (which local damping's sign
    would turn into O(alpha |T|) differences between engines)."""
    lever = np.cross(normal, shear_on_j)
    return (-force_on_j, -moment_on_j - arm_i[:, None] * lever,
            force_on_j, moment_on_j - arm_j[:, None] * lever)


def norm(vectors):
    """Length of each row, (P, 3) -> (P,)."""
    return np.sqrt(np.einsum("pk,pk->p", vectors, vectors))

