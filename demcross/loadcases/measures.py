"""The stress-strain curve of a run and the measures every load case takes its properties from.

Pure functions of the curve (demcross/response.py builds it; each case module's `properties` reads it):
where the loading branch ends (the failure peak), the last row before the first bond breaks, and a
least-squares slope within a window of a stress. Why the peak is found this way is response.py's
docstring.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

FIT_WINDOW = (0.10, 0.50)  # fractions of the peak stress between which the modulus is fitted
PEAK_DROP = 0.10  # fall below the running maximum, with bonds broken since it, that ends the loading branch
MIN_FIT_ROWS = 2


@dataclass(frozen=True)
class Curve:
    """A run's macro response, one entry per dataset row: axial strain and stress (the case's `axial`),
    the lateral stress and strain where the case measures them (None otherwise), the intact-bond count
    (None where the engine does not count bonds on every row) and the row of the failure peak (None while
    the run is still loading)."""

    steps: np.ndarray
    strain: np.ndarray
    stress: np.ndarray
    intact: np.ndarray | None
    peak_row: int | None
    lateral_stress: np.ndarray | None = None
    lateral_strain: np.ndarray | None = None

    @classmethod
    def of(cls, steps, strain, stress, intact, lateral_stress=None, lateral_strain=None) -> "Curve":
        """The curve with its peak row found (loading_branch_end)."""
        stress = np.asarray(stress, dtype=float)
        return cls(np.asarray(steps), np.asarray(strain, dtype=float), stress, intact,
                   loading_branch_end(stress, intact), lateral_stress, lateral_strain)

    @property
    def peak_stress(self) -> float | None:
        return None if self.peak_row is None else float(self.stress[self.peak_row])


def loading_branch_end(stress: np.ndarray, intact: np.ndarray | None = None) -> int | None:
    """Row of the failure peak (demcross/response.py's docstring says why), or None while the run is still
    loading: the first row whose stress is below (1 - PEAK_DROP) of the running maximum with bonds broken since
    the row before that maximum's. Since, not since the start: breaks before the maximum are not its failure
    (ESyS's gapped bonds break in the first steps, and the wobble of the first rows then ended the branch at
    4 MPa on pbm-ucs, whose stress went on to 120 MPa). From the row before, not the maximum's own: an engine
    whose row holds the forces of the step and the bond count after it (ESyS's savers) shows the breaks of the
    failure in the maximum's row itself (a lattice's layers, all at once)."""
    stress = np.asarray(stress, dtype=float)
    if intact is not None:
        intact = np.asarray(intact, dtype=float)
    best = 0
    for k in range(len(stress)):
        if not np.isfinite(stress[k]):
            return None
        if stress[k] > stress[best]:
            best = k
        peak = stress[best]
        broken = intact is None or intact[k] < intact[max(best - 1, 0)]
        if peak > 0 and stress[k] < (1.0 - PEAK_DROP) * peak and broken:
            return best
    return None


def last_intact_row(intact: np.ndarray | None) -> int | None:
    """The last row before the first bond breaks; None without counts or while every bond holds."""
    if intact is None:
        return None
    broken = np.flatnonzero(np.asarray(intact) < intact[0])
    return int(broken[0]) - 1 if len(broken) and broken[0] > 0 else None


def fitted_slope(strain: np.ndarray, stress: np.ndarray, peak_row: int, peak: float) -> tuple[float | None, int]:
    """Least-squares slope of stress against strain over the rows before the peak within FIT_WINDOW."""
    rows = window_rows(stress, peak_row, peak)
    return slope_over(strain, stress, rows), int(rows.sum())


def window_rows(stress: np.ndarray, last_row: int, reference: float) -> np.ndarray:
    """Mask of the rows up to last_row whose stress lies within FIT_WINDOW of the reference stress."""
    s = np.asarray(stress, float)
    rows = np.zeros(len(s), dtype=bool)
    rows[:last_row + 1] = (s[:last_row + 1] >= FIT_WINDOW[0] * reference) & (s[:last_row + 1] <= FIT_WINDOW[1] * reference)
    return rows


def slope_over(x: np.ndarray, y: np.ndarray, rows: np.ndarray) -> float | None:
    """Least-squares slope (with intercept) of y against x over the rows (a mask); None with fewer than
    MIN_FIT_ROWS finite rows or no spread in x."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    rows = rows & np.isfinite(x) & np.isfinite(y)
    if rows.sum() < MIN_FIT_ROWS or np.ptp(x[rows]) == 0:
        return None
    return float(np.polyfit(x[rows], y[rows], 1)[0])


def elastic_window(stress: np.ndarray, peak_row: int | None, first_break_row: int | None, confined: bool):
    """(basis, last row, reference stress) of the window the moduli are fitted over (FIT_WINDOW of the
    reference stress, rows up to the last row): under confinement the stress before the first break
    ("first_break"), otherwise the peak ("peak"); where there is none (a run that ends before its peak or
    breaks no bond: an elastic test) the largest stress of the loading so far ("loading")."""
    stress = np.asarray(stress, float)
    if confined and first_break_row is not None and stress[first_break_row] > 0:
        return "first_break", first_break_row, float(stress[first_break_row])
    if not confined and peak_row is not None:
        return "peak", peak_row, float(stress[peak_row])
    finite = np.isfinite(stress)
    if not finite.any() or np.nanmax(stress) <= 0:
        return None
    last = int(np.nanargmax(np.where(finite, stress, -np.inf)))
    return "loading", last, float(stress[last])


def elastic_fit(curve: Curve, window) -> tuple[dict, np.ndarray]:
    """fit_rows and fit_window (which basis, its stress, the fractions, rows and strain range) of an
    elastic_window, and the mask of its rows, for the case's slopes (slope_over)."""
    basis, last, reference = window
    rows = window_rows(curve.stress, last, reference)
    fitted = rows & np.isfinite(curve.strain) & np.isfinite(curve.stress)
    info = {"fit_rows": int(fitted.sum()),
            "fit_window": {"basis": basis, "stress_Pa": reference, "fractions": list(FIT_WINDOW),
                           "rows": int(fitted.sum()),
                           "strain_from": float(curve.strain[fitted].min()) if fitted.any() else None,
                           "strain_to": float(curve.strain[fitted].max()) if fitted.any() else None}}
    return info, rows


def uniaxial_fit(curve: Curve) -> dict:
    """Young's modulus and Poisson's ratio (minus the slope of lateral against axial strain, where the
    curve has a lateral strain) over the elastic window below the peak (or of the loading so far)."""
    window = elastic_window(curve.stress, curve.peak_row, None, confined=False)
    if window is None:
        return {}
    out, rows = elastic_fit(curve, window)
    out["youngs_modulus_Pa"] = slope_over(curve.strain, curve.stress, rows)
    if curve.lateral_strain is not None:
        slope = slope_over(curve.strain, curve.lateral_strain, rows)
        out["poissons_ratio"] = None if slope is None else -slope
    return out
