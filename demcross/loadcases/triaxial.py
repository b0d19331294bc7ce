"""`loading.case = "triaxial"`: a box held at a confining stress by servo-controlled walls, loaded axially.

Boundary: the platens of `platens` (no gap) and four side walls at the specimen's x and y faces at t = 0, as
`confined`'s, with the wall law (frictionless under the paper's law, `law.wall_friction` under the parallel
bond, as the platens); every one of the six walls is a servo wall while the
specimen consolidates (steps 0 .. consolidation_steps - 1), then the platens move toward each other by the
loading's travel s(t - t_c) from where the consolidation left them, t_c = consolidation_steps * dt, and the
side walls keep holding the confining stress. Refused: a shape other than a box (the walls are planes), a
platen gap, a consolidation that is not a multiple of output.every or leaves no step to load.

The servo, step by step (every engine does exactly this; the formulas are demcross.laws.shared's
servo_target and servo_move, and the steps below are its ServoWalls, which the drivers get a copy of):
  1. the forces of step n are computed with every wall at its step-n position;
  2. each servo wall's push F (sum of k_w pi r^2 p over the spheres it penetrates by p > 0) and the sum K
     of those spheres' k_w pi r^2 are summed over the spheres;
  3. its target force is servo_target(confining_stress, n, ramp_steps) times its area at step n: a side
     wall normal to x, (platen gap) x (distance between the y walls); normal to y, the same with the x
     walls; a platen, (distance between the x walls) x (distance between the y walls);
  4. every servo wall moves toward the specimen by servo_move(F, K, target, gain, max_move) (all moves
     from the step-n positions, then all applied): its step-(n+1) position. From step consolidation_steps
     on the platens are no servo walls: bottom = z_b(t_c) + s, top = z_t(t_c) - s.
The gain `loading.servo_gain` (default 0.5) is a share of the correction that would null the error were
the specimen rigid (its contacts' stiffness K alone): with the specimen's compliance in series the error
shrinks every step and never changes sign, whatever dt and the stiffnesses are (PFC's servo gain
alpha A / (k_n N_c dt) as a displacement per step). max_move, MAX_MOVE_FRACTION of the smallest radius
per step, bounds a wall that touches nothing yet; the ramp over the first RAMP_FRACTION of the
consolidation starts it without a shock.

Dataset: side_force_x_N, side_force_y_N (mean push of the two walls normal to x, to y), side_gap_x_m,
side_gap_y_m (distance between their planes), side_force_N (mean of the four), platen_gap_m.
Response (the axial stage: the rows from step consolidation_steps on; the consolidated state is that row's):
axial strain (H_c - gap) / H_c, compression positive; axial stress the mean platen force over the current
section (side gaps x by y); lateral stress the mean of the x walls' force over (gap x y gap) and the y
walls' over (gap x x gap); lateral strain the mean of the side gaps' shortening over their consolidated
values; deviatoric stress axial - lateral; volumetric strain 1 - V / V_c of the walls' box.
Properties: the peak of the deviatoric stress (peak_stress_Pa is the axial stress there, sigma_1; and
deviatoric_peak_Pa), Young's modulus (deviatoric stress against axial strain) and Poisson's ratio (minus
lateral against axial strain) over the fit window, and what the servo held: confining_stress_held_Pa, the
mean lateral stress over the axial stage up to the peak (or the run's end), and
confining_stress_deviation, its largest relative departure from the confining stress there.
"""

from __future__ import annotations

import numpy as np

from demcross.errors import InputError
from demcross.laws.shared import ServoWalls, platen_travel

from . import confined
from .base import Boundary, Servo
from .measures import Curve, uniaxial_fit

NAME = "triaxial"
SUMMARY = "servo walls hold confining_stress on a box while the platens load it axially"
PARTS = {"servo_walls": "four side walls (with the law's wall friction, as the platens) at the specimen's x and y faces at t = 0 and the two "
                        "platens, servo-controlled to the confining stress (servo_target, servo_move of "
                        "demcross.laws.shared, in the order of demcross/loadcases/triaxial.py), the platens "
                        "until consolidation_steps, then moving by the loading's travel from there"}
DEFAULT_GAIN = 0.5
MAX_MOVE_FRACTION = 1e-3  # of the smallest radius, per step
RAMP_FRACTION = 0.5  # of the consolidation, over which the target rises from 0
FIELDS = ("confining_stress", "consolidation_steps", "servo_gain")
AXIAL, CONSOLIDATION = "axial", "consolidation"


def consolidation_steps(scenario) -> int:
    """The consolidation's length: loading.consolidation_steps, or a quarter of time.steps rounded down to
    a multiple of output.every (at least one output interval)."""
    given = scenario.loading.consolidation_steps
    if given is not None:
        return int(given)
    every = scenario.output.every
    return max(every, (scenario.time.steps // 4) // every * every)


def servo(scenario, specimen) -> Servo:
    steps = consolidation_steps(scenario)
    gain = scenario.loading.servo_gain
    return Servo(stress_Pa=float(scenario.loading.confining_stress), consolidation_steps=steps,
                 ramp_steps=max(1, int(RAMP_FRACTION * steps)), gain=DEFAULT_GAIN if gain is None else float(gain),
                 max_move_m=MAX_MOVE_FRACTION * float(specimen.radii.min()))


def boundary(scenario, specimen) -> Boundary:
    return Boundary(case=NAME, platens=True, side_walls=confined.side_walls(specimen.positions, specimen.radii),
                    servo=servo(scenario, specimen))


def check(scenario, specimen) -> None:
    loading = scenario.loading
    if scenario.specimen.shape != "box":
        raise InputError(
            f"loading.case = 'triaxial' with specimen.shape = {scenario.specimen.shape!r}: the servo walls are "
            "four planes, which confine a box; use shape = 'box' (a cylinder's radial confinement needs a "
            "cylindrical wall no engine here has)")
    if loading.confining_stress is None:
        raise InputError("loading.confining_stress is missing: case = 'triaxial' needs the stress (Pa) its servo "
                         "walls hold, e.g. confining_stress = 1e6")
    if loading.platen_gap != 0:
        raise InputError(f"loading.platen_gap = {loading.platen_gap:g}: with case = 'triaxial' the platens start "
                         "on the specimen, as its servo walls; leave platen_gap at 0")
    steps, every = consolidation_steps(scenario), scenario.output.every
    shown = f"loading.consolidation_steps = {steps}" + ("" if loading.consolidation_steps is not None else
                                                        " (the default: a quarter of time.steps)")
    if steps % every:
        raise InputError(f"{shown}: not a multiple of output.every = {every}; the response needs the row where "
                         "the axial loading starts")
    if steps >= scenario.time.steps:
        raise InputError(f"{shown}: not below time.steps = {scenario.time.steps}; no step would load the specimen "
                         "axially")


def refuse_fields_of_other_cases(scenario) -> None:
    if scenario.loading.case == NAME:
        return
    for field in FIELDS:
        value = getattr(scenario.loading, field)
        if value is not None:
            raise InputError(f"loading.{field} = {value:g}: servo walls exist only with case = 'triaxial' "
                             f"(this scenario has case = {scenario.loading.case!r})")


# ----------------------------------------------------------------------------- the response


def _column(df, name) -> np.ndarray:
    if name not in df:
        return np.full(len(df), np.nan)
    return df[name].astype("Float64").to_numpy(dtype=float, na_value=np.nan)


def consolidated_row(df, scenario) -> int | None:
    """The dataset row of step consolidation_steps (where the axial stage starts), None if it is missing."""
    rows = np.flatnonzero(df["step"].to_numpy() == consolidation_steps(scenario))
    return int(rows[0]) if len(rows) else None


def stage(df, scenario) -> np.ndarray:
    return np.where(df["step"].to_numpy() >= consolidation_steps(scenario), AXIAL, CONSOLIDATION)


def axial(df, geometry, scenario):
    """(axial strain since the consolidation, axial stress on the current section), compression positive."""
    gap = df["platen_gap_m"].to_numpy(float)
    row = consolidated_row(df, scenario)
    height = gap[row] if row is not None else np.nan
    section = _column(df, "side_gap_x_m") * _column(df, "side_gap_y_m")
    force = 0.5 * (df["top_force_N"].to_numpy(float) + df["bottom_force_N"].to_numpy(float))
    return (height - gap) / height, force / section


def lateral(df, geometry, scenario):
    """The mean stress of the side walls on their current areas, compression positive."""
    gap = df["platen_gap_m"].to_numpy(float)
    gx, gy = _column(df, "side_gap_x_m"), _column(df, "side_gap_y_m")
    return 0.5 * (_column(df, "side_force_x_N") / (gap * gy) + _column(df, "side_force_y_N") / (gap * gx))


def lateral_strain(df, geometry, scenario):
    """The mean shortening of the side gaps since the consolidation over their consolidated values."""
    row = consolidated_row(df, scenario)
    gx, gy = _column(df, "side_gap_x_m"), _column(df, "side_gap_y_m")
    if row is None:
        return np.full(len(df), np.nan)
    return 0.5 * ((gx[row] - gx) / gx[row] + (gy[row] - gy) / gy[row])


def extra_columns(df, geometry, scenario) -> dict:
    """The response table's triaxial columns beyond the axial and lateral ones."""
    strain, stress = axial(df, geometry, scenario)
    volume = df["platen_gap_m"].to_numpy(float) * _column(df, "side_gap_x_m") * _column(df, "side_gap_y_m")
    row = consolidated_row(df, scenario)
    return {"deviatoric_stress_Pa": stress - lateral(df, geometry, scenario),
            "volumetric_strain": 1.0 - volume / volume[row] if row is not None else np.full(len(df), np.nan),
            "stage": stage(df, scenario)}


def produced_properties(shape: str) -> tuple[str, ...]:
    """The properties this case gives a value for (a box; other shapes are refused)."""
    return ("youngs_modulus_Pa", "poissons_ratio", "peak_stress_Pa", "deviatoric_peak_Pa", "strain_at_peak")


def properties(curve: Curve, geometry, scenario) -> dict:
    """The triaxial test's properties (the module's docstring), over the axial stage; its peak replaces the
    response's (which is of the axial stress over every row)."""
    sigma = float(scenario.loading.confining_stress)
    start = int(np.searchsorted(curve.steps, consolidation_steps(scenario)))
    out = {"peak_reached": False, "peak_step": None, "peak_stress_Pa": None, "strain_at_peak": None,
           "confining_stress_Pa": sigma, "consolidation_steps": consolidation_steps(scenario)}
    if start >= len(curve.steps) or curve.steps[start] != consolidation_steps(scenario):
        return out
    out["consolidated_axial_stress_Pa"] = float(curve.stress[start])
    q = curve.stress[start:] - curve.lateral_stress[start:]
    intact = None if curve.intact is None else curve.intact[start:]
    stage = Curve.of(curve.steps[start:], curve.strain[start:], q, intact,
                     lateral_strain=None if curve.lateral_strain is None else curve.lateral_strain[start:])
    row = stage.peak_row
    if row is not None:
        out.update(peak_reached=True, peak_step=int(stage.steps[row]), peak_stress_Pa=float(curve.stress[start + row]),
                   deviatoric_peak_Pa=float(q[row]), strain_at_peak=float(stage.strain[row]))
    held = curve.lateral_stress[start:start + (len(q) if row is None else row + 1)]
    if len(held) and np.isfinite(held).all():
        out["confining_stress_held_Pa"] = float(np.mean(held))
        out["confining_stress_deviation"] = float(np.max(np.abs(held / sigma - 1.0)))
    out.update(uniaxial_fit(stage))  # E of the deviatoric stress, nu of the walls' spacing
    return out


# ----------------------------------------------------------------------------- the reference engine's part


class ReferenceServo(ServoWalls):
    """The servo walls inside the reference solvers: demcross.laws.shared.ServoWalls (the module's
    docstring, steps 1-4, in its one home, which the YADE and ESyS drivers run too) with the platens'
    travel of the scenario's motion law."""

    def __init__(self, servo_params: dict, side_walls: list[dict], platens: dict, dt: float):
        motion = (platens["motion"], platens["acceleration"], platens["velocity"])
        super().__init__(servo_params, side_walls, platens["bottom_z0"], platens["top_z0"],
                         lambda k: platen_travel(k * dt, *motion))
