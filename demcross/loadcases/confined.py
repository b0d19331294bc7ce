"""`loading.case = "confined"`: confined (oedometric) compression.

Boundary: the platens exactly as in `platens`, plus four fixed side walls (frictionless under the paper's
law, with `law.wall_friction` under the parallel bond, as the platens), planes at the
specimen's x and y faces at t = 0 (min(x - r), max(x + r), min(y - r), max(y + r) of its spheres, so
they touch the outermost spheres without pushing). A side wall pushes only, with the wall law
(k_w*pi*r^2*penetration, penetration = r minus the centre's distance inside the wall, as the platens).
A disc is refused (it is loaded by platens alone).

Dataset: side_force_N, the mean of the four side-wall forces, compression positive.
Response: axial strain and stress as for `platens`; lateral stress = side_force_N over the mean side-wall
area at t = 0, H0*(Lx + Ly)/2 (= the sum of the four forces over the total side area); the slope of
axial stress against strain is the constrained modulus, not a Young's modulus: lateral strain is
prevented (the oedometric modulus). It is fitted between 10 % and 50 % (measures.FIT_WINDOW) of the stress
at the last row with every bond intact (first_break_stress_Pa), because confined compression of a random
packing has no peak (the paper's cube under `confined` on the reference: the stress still rising at 36 %
strain with 5 % of the bonds broken); a run that breaks no bond (or has no bond counts) is fitted over
its loading so far (fit_window.basis = loading). The lateral stress ratio (K0) is the slope of lateral
against axial stress over the same rows.
"""

from __future__ import annotations

import numpy as np

from demcross.errors import InputError

from . import platens
from .base import Boundary, SideWall
from .measures import Curve, elastic_fit, elastic_window, last_intact_row, slope_over

NAME = "confined"
SUMMARY = "platens plus four fixed side walls"
# the parts an engine must implement for this case, and what each must do (fidelity tables)
PARTS = {"side_walls": "four fixed, frictionless planes at the specimen's x and y faces at t = 0 that push "
                       "with the wall law k_w*pi*r^2*penetration only"}


def side_walls(positions: np.ndarray, radii: np.ndarray) -> tuple[SideWall, ...]:
    lo = (positions - radii[:, None]).min(axis=0)
    hi = (positions + radii[:, None]).max(axis=0)
    return tuple(
        SideWall(f"{name}_{end}", axis, float(at), inward)
        for axis, name in ((0, "x"), (1, "y"))
        for end, at, inward in (("low", lo[axis], +1), ("high", hi[axis], -1))
    )


def boundary(scenario, specimen) -> Boundary:
    return Boundary(case=NAME, platens=True, side_walls=side_walls(specimen.positions, specimen.radii))


def check(scenario, specimen) -> None:
    if scenario.specimen.shape == "disc":
        raise InputError(
            "loading.case = 'confined' with specimen.shape = 'disc': a Brazilian disc is loaded by the platens "
            "alone; use case = 'platens' (or a box or cylinder for confined compression)"
        )


def refuse_fields_of_other_cases(scenario) -> None:
    """No field belongs to this case alone."""


axial = platens.axial


def lateral_strain(df, geometry, scenario=None):
    """None: the fixed side walls prevent it (the response reports the lateral stress ratio instead)."""
    return None


def lateral(df, geometry, scenario=None):
    """Lateral stress, Pa, compression positive: mean side-wall force over the mean side-wall area."""
    if "side_force_N" not in df:
        return None
    lx = geometry.region_hi[0] - geometry.region_lo[0]
    ly = geometry.region_hi[1] - geometry.region_lo[1]
    force = df["side_force_N"].astype("Float64").to_numpy(dtype=float, na_value=np.nan)
    return force / (geometry.height_m * 0.5 * (lx + ly))


def produced_properties(shape: str) -> tuple[str, ...]:
    """The properties (demcross.response.Response fields) this case gives a value for (a disc is refused)."""
    return ("constrained_modulus_Pa", "lateral_stress_ratio", "first_break_stress_Pa", "peak_stress_Pa",
            "strain_at_peak")


def properties(curve: Curve, geometry, scenario=None) -> dict:
    """This case's own properties (the peak is every case's, demcross/response.py): the first-break stress,
    and over the elastic window below it the constrained modulus and the lateral stress ratio (K0)."""
    out = {}
    first_break = last_intact_row(curve.intact)
    if first_break is not None and curve.stress[first_break] > 0:
        out["first_break_stress_Pa"] = float(curve.stress[first_break])
    window = elastic_window(curve.stress, curve.peak_row, first_break, confined=True)
    if window is None:
        return out
    fit, rows = elastic_fit(curve, window)
    out.update(fit)
    out["constrained_modulus_Pa"] = slope_over(curve.strain, curve.stress, rows)
    if curve.lateral_stress is not None:
        out["lateral_stress_ratio"] = slope_over(curve.stress, curve.lateral_stress, rows)
    return out


# ----------------------------------------------------------------------------- the reference engine's part


def wall_forces(x: np.ndarray, r: np.ndarray, wall_k: np.ndarray, walls: list[dict], f: np.ndarray):
    """Add the side walls' pushes to f (N, 3); returns (each wall's force, compression positive; potential).

    The wall law of the platens (demcross.laws.shared: pushing only, penetration = r minus the centre's distance
    inside the wall) on planes normal to x or y. walls: SideWall.as_dict() items.
    """
    forces, potential = [], 0.0
    for wall in walls:
        axis, inward = wall["axis"], wall["inward"]
        penetration = np.maximum(r - inward * (x[:, axis] - wall["position_m"]), 0.0)
        push = wall_k * penetration
        f[:, axis] += inward * push
        forces.append(float(push.sum()))
        potential += 0.5 * float(np.sum(wall_k * penetration**2))
    return forces, potential
