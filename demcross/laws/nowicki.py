"""The paper's law, `law.model = "nowicki"` (Nowicki, section 2.1; see shared notes/paper.md).

Every adapter takes its numbers from here, and the reference solver and the stability limit compute
with these functions, so that the physics is written in one place. Importable with numpy alone: an
engine driver under Debian's python gets this file beside it as law.py, with shared.py (what every law
shares: masses, areas, the wall law, the platens' motion), whose names it also offers (law.contact_area).
  bond       F = k   * A_ij * (l - l0),   A_ij = pi * min(r_i, r_j)^2, broken for good when
             l - l0 >= break_tension or l0 - l >= break_compression;
  repulsion  F = k_r * A_ij * overlap     for pairs without an intact bond;
  wall       F = k_w * pi * r^2 * penetration, one-sided (a platen only pushes);
  platens    move toward the centre along z, exactly s(t) at step boundaries.
Spheres only translate: no rotation, no friction, no damping.
"""

from __future__ import annotations

import numpy as np

try:
    from .shared import (contact_area, initial_platen_z, overlap, platen_faces, platen_heights,  # noqa: F401
                         platen_penetration, platen_speed, platen_travel, sphere_mass, sphere_wall_stiffness,
                         wall_area)
except ImportError:  # copied beside an engine driver as law.py, with shared.py (adapters/drivers.py)
    from shared import (contact_area, initial_platen_z, overlap, platen_faces, platen_heights,  # noqa: F401
                        platen_penetration, platen_speed, platen_travel, sphere_mass, sphere_wall_stiffness,
                        wall_area)

NAME = "nowicki"
#: how a bond of this law breaks (dataset columns bonds_broken_MODE; the others are null)
BREAK_MODES = ("tension", "compression")
#: the spheres have no rotational degrees of freedom: rotational kinetic energy is 0 by the law
ROTATES = False
#: the preset `demcross engines` shows this law's fidelity on
EXAMPLE = "paper-literal"
#: the presets `demcross reproduce --law` runs for this law: the paper's cube crush, literal and as the paper ran it
REPRODUCTION = ("paper-literal", "paper")
#: the law's scaling (demcross/calibrate.py's docstring): the fields that are x c when every force is x c
#: (every stiffness; the break distances are lengths and stay), and the one whose ratio to the scenario's
#: is c in a calibration
SCALED_FIELDS = ("bond_stiffness", "repulsion_stiffness", "wall_stiffness")
SCALING_STIFFNESS = "bond_stiffness"
#: the strength parameters of the scaling method's 1-D search (one common factor on them)
STRENGTH_FIELDS = ("break_tension", "break_compression")

# The parts of the law every fidelity table covers, in this order.
PARTS = {
    "bond_force": "F = k*pi*min(ri,rj)^2*(l-l0), central, equal and opposite",
    "bond_rest_length": "l0 = the centre distance when the bond is made",
    "break_tension": "broken for good when l-l0 reaches break_tension",
    "break_compression": "broken for good when l0-l reaches break_compression",
    "repulsion": "unbonded overlapping pairs: F = k_r*pi*min(ri,rj)^2*overlap, from true contact",
    "repulsion_after_break": "a broken bond's pair repels like any unbonded pair",
    "bonded_pair_no_repulsion": "an intact bond is the only force between its two spheres",
    "wall_law": "sphere-platen: F = k_w*pi*r^2*penetration, pushing only",
    "platen_motion": "platens at exactly s(t) at every step boundary",
    "translations_only": "no rotation, no friction, no gravity, no damping",
    "integrator": "all forces first, then all positions",
}

# ---------------------------------------------------------------------------------- forces


def pair_stiffness(k, ri, rj):
    """kA of a sphere pair, N/m: the bond's with k = bond stiffness, the repulsion's with k = k_r."""
    return k * contact_area(ri, rj)


def central_force(stiffness, amount, separation, distance):
    """Per pair, the force on its first sphere, N: stiffness*amount along the centre line, toward the
    second sphere when amount > 0 (a bond's extension l - l0; minus the overlap for repulsion).
    separation is x_j - x_i (P, 3), distance its length (P,)."""
    return (stiffness * amount / distance)[:, None] * separation


def bond_breaks(extension, break_tension, break_compression):
    """Which bonds break now, (in tension, in compression): l - l0 >= break_tension or l0 - l >=
    break_compression (inf: never). A bond breaks before it acts, for good."""
    return extension >= break_tension, -extension >= break_compression
