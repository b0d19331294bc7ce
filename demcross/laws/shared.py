"""What every law shares: the spheres' masses and areas, how far a sphere reaches into a wall, and how
the platens move (paper 2.1, the same under every law of demcross/laws/).

Importable with numpy alone: an engine driver under Debian's python gets this file beside its law
module (adapters/drivers.py copy_driver).
  masses     m = density * 4/3 pi r^3
  areas      A_ij = pi * min(r_i, r_j)^2 of a sphere pair, pi r^2 of a sphere against a wall;
  wall       F = k_w * pi * r^2 * penetration, one-sided (a platen only pushes);
  platens    move toward the centre along z, exactly s(t) at step boundaries;
  gauge      the mid-height gauge's radial strain (demcross/loadcases/base.py says which spheres), here so
             that a driver computes it as the reference does;
  servo      the servo-controlled walls of `triaxial` (demcross/loadcases/triaxial.py): the two formulas
             and ServoWalls, their per-step update, which the reference and the YADE and ESyS drivers run.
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


# ---------------------------------------------------------------------------------- contacts


def sphere_wall_stiffness(k_w, r):
    """k_w*pi*r^2 of a sphere against a platen, N/m."""
    return k_w * wall_area(r)


def overlap(ri, rj, distance):
    """How far two spheres interpenetrate (negative when apart), m."""
    return ri + rj - distance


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


# ---------------------------------------------------------------------------------- the lateral gauge


def radial_strain(start_xy, now_xy) -> float:
    """Least-squares isotropic lateral strain (extension positive) of spheres at x, y = start_xy at step 0
    and now_xy now: u = eps * rho + drift with rho = start_xy minus its mean, so eps = sum(u . rho) /
    sum(rho . rho); NaN without lateral extent (fewer than two distinct centres)."""
    start_xy = np.asarray(start_xy, dtype=float)
    rho = start_xy - start_xy.mean(axis=0)
    spread = float(np.sum(rho * rho))
    if spread == 0.0:
        return float("nan")
    return float(np.sum((np.asarray(now_xy, dtype=float) - start_xy) * rho) / spread)


# ---------------------------------------------------------------------------------- servo-controlled walls


def servo_target(stress: float, step: int, ramp_steps: int) -> float:
    """The stress a servo wall aims at in step `step`: `stress`, ramped linearly from 0 over the first
    `ramp_steps` steps (step 0 aims at 0), so that the confinement starts without a shock."""
    if ramp_steps <= 0 or step >= ramp_steps:
        return float(stress)
    return float(stress) * step / ramp_steps


def servo_move(force: float, stiffness: float, target_force: float, gain: float, max_move: float) -> float:
    """How far a servo wall moves toward the specimen after a step's forces (negative: away from it).

    force: the wall's push on the spheres (compression positive); stiffness: the sum of the normal
    stiffnesses k_w pi r^2 of the spheres within max_move of touching it or pushed by it (penetration
    > -max_move: the contacts a move can make, so that a wall that only touches its spheres, as at step 0,
    does not rush into them); target_force: the stress aimed at times the wall's area now. The move is
    `gain` (0 < gain <= 1) of the one that would null the error if the specimen were rigid,
    (target - force) / stiffness, never more than max_move either way; a wall with no sphere that near moves
    max_move toward the specimen while its target is positive. With the specimen's own compliance in series
    (and the near spheres counted before they touch) the error shrinks by a factor within [1 - gain, 1) per
    step: the servo is stable, and overshoots nothing, by construction (PFC's servo gain
    alpha A / (k_n N_c dt), written as a displacement per step)."""
    if stiffness > 0.0:
        move = gain * (target_force - force) / stiffness
    elif target_force > force:
        move = max_move
    else:
        move = 0.0
    return min(max(move, -max_move), max_move)


def servo_contacts(penetration, max_move: float):
    """Which spheres count in a servo wall's stiffness (servo_move): penetration > -max_move."""
    return np.asarray(penetration) > -max_move


class ServoWalls:
    """The six servo walls of `triaxial`, step by step (demcross/loadcases/triaxial.py, docs/load-cases.md
    "The servo walls"): where they are for the next force evaluation, and their update from its forces.

    One home for every engine that moves its walls from Python (the reference, the YADE and ESyS drivers,
    which get this file beside them). servo: boundary.json's "servo" (stress_Pa, consolidation_steps,
    ramp_steps, gain, max_move_m); side_walls: its "side_walls" (name, axis, inward, position_m at step 0);
    bottom_z0, top_z0: the platens at step 0; travel(k): the platens' travel k steps after the consolidation.
    """

    def __init__(self, servo: dict, side_walls, bottom_z0: float, top_z0: float, travel):
        self.stress, self.consolidation = servo["stress_Pa"], servo["consolidation_steps"]
        self.ramp, self.gain, self.max_move = servo["ramp_steps"], servo["gain"], servo["max_move_m"]
        self.walls = [dict(w) for w in side_walls]  # position_m is updated in place
        self.z = [float(bottom_z0), float(top_z0)]
        self.z_consolidated = None
        self.travel = travel
        self.step = 0  # the step whose forces are computed next
        self.at_forces = self.state()

    def position(self, name: str) -> float:
        return next(w["position_m"] for w in self.walls if w["name"] == name)

    def state(self) -> dict:
        """The walls where the last forces saw them: gaps and platen heights."""
        return {"bottom": self.z[0], "top": self.z[1],
                "gap_x": self.position("x_high") - self.position("x_low"),
                "gap_y": self.position("y_high") - self.position("y_low")}

    def wall_stiffness(self, x, r, wall_k) -> dict:
        """Each wall's K for servo_move: wall_k summed over the spheres servo_contacts counts."""
        x, r, wall_k = np.asarray(x, dtype=float), np.asarray(r, dtype=float), np.asarray(wall_k, dtype=float)
        planes = [("bottom", 2, +1, self.z[0]), ("top", 2, -1, self.z[1])]
        planes += [(w["name"], w["axis"], w["inward"], w["position_m"]) for w in self.walls]
        return {name: float(wall_k[servo_contacts(r - inward * (x[:, axis] - at), self.max_move)].sum())
                for name, axis, inward, at in planes}

    def after_forces(self, pushes: dict, x, r, wall_k) -> dict:
        """Move the walls on for the next step from this step's forces; pushes: each wall's push by name
        (bottom, top, x_low, ...); x, r, wall_k: the spheres now and their wall stiffnesses k_w pi r^2.
        Returns the dataset's wall columns of this step."""
        n = self.step
        self.at_forces = self.state()
        stiffness = self.wall_stiffness(x, r, wall_k)
        target = servo_target(self.stress, n, self.ramp)
        height, gap_x, gap_y = self.z[1] - self.z[0], self.at_forces["gap_x"], self.at_forces["gap_y"]
        area = {"x": height * gap_y, "y": height * gap_x, "bottom": gap_x * gap_y, "top": gap_x * gap_y}

        def move(name, area_key):
            return servo_move(pushes[name], stiffness[name], target * area[area_key], self.gain, self.max_move)

        moves = {w["name"]: move(w["name"], w["name"][0]) for w in self.walls}
        consolidating = n + 1 <= self.consolidation
        if consolidating:
            platen_moves = [move("bottom", "bottom"), move("top", "top")]
        for wall in self.walls:
            wall["position_m"] += wall["inward"] * moves[wall["name"]]
        if consolidating:
            self.z = [self.z[0] + platen_moves[0], self.z[1] - platen_moves[1]]
            if n + 1 == self.consolidation:
                self.z_consolidated = list(self.z)
        else:
            travel = float(self.travel(n + 1 - self.consolidation))
            self.z = [self.z_consolidated[0] + travel, self.z_consolidated[1] - travel]
        self.step = n + 1
        s = self.at_forces
        return {"side_force_x_N": 0.5 * (pushes["x_low"] + pushes["x_high"]),
                "side_force_y_N": 0.5 * (pushes["y_low"] + pushes["y_high"]),
                "side_gap_x_m": s["gap_x"], "side_gap_y_m": s["gap_y"], "platen_gap_m": s["top"] - s["bottom"]}
