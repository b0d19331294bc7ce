"""`loading.case = "platens"`: today's crush, and the default.

Boundary: two rigid platens normal to z, `platen_gap` below and above the specimen at t = 0, move toward
the centre at `velocity` or with `acceleration` from rest (demcross.laws.shared.platen_travel) and push the
spheres with the wall law. Nothing else is fixed; the side faces are free.

Response (demcross/response.py): axial strain = platen travel since first contact over the initial
height H0, compression positive: (H0 - gap)/H0, with gap the distance between the platens (they first
touch the specimen's extreme spheres when gap = H0); axial stress = the mean of the two platen forces
over the initial cross-section, compression positive; lateral strain = minus the mid-height gauge's
radial strain (loadcases/base.py; the dataset's radial_strain), compression positive as the axial strain,
so Poisson's ratio is minus the slope of lateral against axial strain (a disc has no gauge: its load is
not uniaxial). Properties: Young's modulus and Poisson's ratio over the elastic window below the peak
(measures.uniaxial_fit); on a disc (the Brazilian test) instead the tensile strength 2 F_peak / (pi D t),
F_peak the mean platen force at the peak, D and t the disc's diameter and thickness (F/(D t) is not a
uniaxial stress, so a disc has no Young's modulus).
"""

from __future__ import annotations

import math

import numpy as np

from .base import Boundary, gauge_of
from .measures import Curve, uniaxial_fit

NAME = "platens"
SUMMARY = "the crush between two platens"
PARTS: dict[str, str] = {}  # the platens are part of the law (LAW_PARTS wall_law, platen_motion)


def boundary(scenario, specimen) -> Boundary:
    if scenario.specimen.shape == "disc":
        return Boundary(case=NAME, platens=True)
    return Boundary(case=NAME, platens=True, **gauge_of(specimen.positions, specimen.radii))


def check(scenario, specimen) -> None:
    """Nothing beyond what the scenario already validates."""


def refuse_fields_of_other_cases(scenario) -> None:
    """No field belongs to this case alone."""


def axial(df, geometry, scenario=None):
    """(axial strain, axial stress in Pa) per row, compression positive."""
    h0 = geometry.height_m
    gap = df["platen_gap_m"].to_numpy(float)
    strain = np.maximum(h0 - gap, 0.0) / h0
    force = 0.5 * (df["top_force_N"].to_numpy(float) + df["bottom_force_N"].to_numpy(float))
    return strain, force / geometry.cross_section_m2


def lateral(df, geometry, scenario=None):
    return None


def gauge_strain(df) -> np.ndarray | None:
    """The dataset's radial_strain as floats (NaN where null); None when the dataset has none at all."""
    if "radial_strain" not in df or df["radial_strain"].isna().all():
        return None
    return df["radial_strain"].astype("Float64").to_numpy(dtype=float, na_value=np.nan)


def lateral_strain(df, geometry, scenario=None):
    """Lateral strain per row, compression positive (as the axial strain): minus the gauge's radial strain;
    None without one (a disc, or an engine that does not report it)."""
    radial = gauge_strain(df)
    return None if radial is None or geometry.shape == "disc" else -radial


def produced_properties(shape: str) -> tuple[str, ...]:
    """The properties (demcross.response.Response fields) this case gives a value for on this shape (None
    only when a fit has too few rows, the run ends before its peak, or the engine reports no gauge)."""
    if shape == "disc":
        return ("tensile_strength_Pa", "peak_stress_Pa", "strain_at_peak")
    return ("youngs_modulus_Pa", "poissons_ratio", "peak_stress_Pa", "strain_at_peak")


def strength(shape: str) -> tuple[str, str]:
    """Which strength this case measures on this shape, and the property holding it: the uniaxial
    compressive strength (the peak) on a box or cylinder, the Brazilian (indirect) tensile strength on a
    disc (`demcross calibrate`'s compressive-to-tensile ratio asks it)."""
    return ("tensile", "tensile_strength_Pa") if shape == "disc" else ("compressive", "peak_stress_Pa")


def properties(curve: Curve, geometry, scenario=None) -> dict:
    """This case's own properties (the peak is every case's, demcross/response.py)."""
    if geometry.shape != "disc":
        return uniaxial_fit(curve)
    if curve.peak_row is None:
        return {}
    force = curve.peak_stress * geometry.cross_section_m2
    return {"tensile_strength_Pa": 2.0 * force / (math.pi * geometry.diameter_m * geometry.thickness_m)}
