"""The parallel-bond law (`law.model = "parallel-bond"`) written out exactly in vectorised numpy.

docs/laws.md "The discrete algorithm" is this module in words; every formula is a function of
demcross/laws/parallel_bond.py, and this module only orders them, one row per bond, contact, wall
contact or sphere. Run through adapters/reference_solver.py (it dispatches on the law), as a child
process like every engine.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.spatial import cKDTree

from demcross.events import BREAK_LOG, BreakLog
from demcross.laws import parallel_bond as pb
from demcross.laws import parallel_bond_variants as pbv
from demcross.laws.shared import contact_area, platen_heights, platen_travel, sphere_mass, wall_area
from demcross.loadcases.base import radial_strain, read_gauge
from demcross.loadcases.tension import ReferenceGrips
from demcross.loadcases.triaxial import ReferenceServo

INTACT, BROKEN_TENSION, BROKEN_SHEAR = 0, 1, 3
Z = np.array([0.0, 0.0, 1.0])


class BlowUp(Exception):
    pass


def add_rows(target: np.ndarray, rows: np.ndarray, values: np.ndarray) -> None:
    """target[rows] += values with repeated rows summed (np.add.at's result, by bincount per column)."""
    for k in range(target.shape[1]):
        target[:, k] += np.bincount(rows, values[:, k], minlength=len(target))


class WallContacts:
    """One plane wall (a platen or a fixed side wall) and its per-sphere shear history F_ws (N, 3)."""

    def __init__(self, name: str, axis: int, inward: int, n: int):
        self.name, self.axis, self.inward = name, axis, inward
        self.normal = np.zeros(3)
        self.normal[axis] = float(inward)
        self.shear = np.zeros((n, 3))
        self.force = 0.0  # sum of the normal forces on the spheres, N (compression positive)


class ParallelBondSpheres:
    """The specimen under the parallel-bond law: the state of docs/laws.md and one force evaluation."""

    def __init__(self, cfg: dict, root: Path):
        p = pd.read_csv(root / cfg["particles"])
        b = pd.read_csv(root / cfg["bonds"])
        law = cfg["law"]
        # an emulated engine's own choice per part (pbv.VARIANTS; EmulatedLaw.variants), else the law's
        self.variants = {part: cfg.get("variants", {}).get(part, next(iter(choices)))
                         for part, choices in pbv.VARIANTS.items()}
        self.follow = pbv.rotate_first_order if self.variants["rotation"] == "first-order" else pb.follow_contact_plane
        self.x = p[["x", "y", "z"]].to_numpy(float).copy()
        self.x0 = self.x.copy()
        self.r = p["r"].to_numpy(float)
        self.n = len(self.r)
        self.m = sphere_mass(self.r, law["density"])
        self.inertia = pb.sphere_inertia(self.m, self.r)
        self.v = p[["vx", "vy", "vz"]].to_numpy(float).copy() if {"vx", "vy", "vz"} <= set(p) else np.zeros_like(self.x)
        self.w = p[["wx", "wy", "wz"]].to_numpy(float).copy() if {"wx", "wy", "wz"} <= set(p) else np.zeros_like(self.x)
        # an emulated engine's own numbers per bond and per sphere (EmulatedLaw.bond_data, sphere_data)
        self.bond_data = pd.read_csv(root / cfg["bond_data"]) if cfg.get("bond_data") else None
        self.sphere_data = pd.read_csv(root / cfg["sphere_data"]) if cfg.get("sphere_data") else None
        if self.sphere_data is not None and "inertia" in self.sphere_data:
            self.inertia = self.sphere_data["inertia"].to_numpy(float)
        self.q = np.tile([1.0, 0.0, 0.0, 0.0], (self.n, 1))  # orientations (variant integrator symplectic-euler)
        self.break_step = None  # the step each bond broke at (variant break_timing after-acting)

        # bonds: section and state (stress-free at the specimen's geometry)
        self.bi = b["i"].to_numpy(np.int64)
        self.bj = b["j"].to_numpy(np.int64)
        ri, rj = self.r[self.bi], self.r[self.bj]
        self.bond_r = pb.bond_radius(ri, rj, law["bond_radius_ratio"])
        self.area, self.second, self.polar = pb.bond_section(self.bond_r)
        self.kn, self.ks = law["bond_normal_stiffness"], law["bond_shear_stiffness"]
        self.tensile, self.cohesion = law["bond_tensile_strength"], law["bond_cohesion"]
        self.friction_angle = law["bond_friction_angle"]
        m = len(self.bi)
        self.fn = np.zeros(m)
        self.fs = np.zeros((m, 3))
        self.mt = np.zeros(m)
        self.mb = np.zeros((m, 3))
        self.bond_normal, d0, _ = pb.contact_geometry(self.x[self.bi], self.x[self.bj], ri, rj) if m else (
            np.zeros((0, 3)), np.zeros(0), None)
        self.initial_penetration = ri + rj - d0  # the "total" normal force's reference (variant bond_normal)
        self.mt_vector = np.zeros((m, 3))  # the twisting moment as a vector (variant twist = "vector")
        self.state = np.full(m, INTACT, dtype=np.int8)
        self.initial_line = self.x[self.bj] - self.x[self.bi]  # the Wang bond's reference (variant bond_law)
        self.break_step = np.full(m, np.iinfo(np.int64).max, dtype=np.int64)
        self.step = 0
        self.breaks = BreakLog()  # raw/breaks.txt, the break log of demcross/events.py

        # contacts: k per unit area, friction; history keyed by pair i * n + j (i < j), sorted
        self.k_cn, self.k_cs, self.mu = law["contact_normal_stiffness"], law["contact_shear_stiffness"], law["friction"]
        self.contact_keys = np.zeros(0, dtype=np.int64)
        self.contact_shear = np.zeros((0, 3))
        self.contact_normal = np.zeros((0, 3))

        # walls
        self.k_w = law["wall_stiffness"] * wall_area(self.r)
        self.k_ws = law["wall_shear_stiffness"] * wall_area(self.r)
        self.mu_w = law["wall_friction"]
        if self.sphere_data is not None:  # an emulated engine's own wall springs
            self.k_w = self.sphere_data["wall_kn"].to_numpy(float) if "wall_kn" in self.sphere_data else self.k_w
            self.k_ws = self.sphere_data["wall_ks"].to_numpy(float) if "wall_ks" in self.sphere_data else self.k_ws
        self.alpha = law["local_damping"]
        self.platen = cfg["platens"]
        case = cfg.get("boundary") or {}
        self.side_walls = case.get("side_walls") or []
        self.grips = ReferenceGrips(case["grips"], root, self.x0, self.platen) if case.get("grips") else None
        self.free = np.ones(self.n, bool) if self.grips is None else self.grips.free
        self.gauge = read_gauge(case, root)
        self.servo = (ReferenceServo(case["servo"], self.side_walls, self.platen, cfg["dt"]) if case.get("servo")
                      else None)
        self.wall_columns: dict = {}
        self.walls: list[WallContacts] = []
        if self.platen["enabled"]:
            self.walls += [WallContacts("bottom", 2, +1, self.n), WallContacts("top", 2, -1, self.n)]
        self.walls += [WallContacts(wall["name"], wall["axis"], wall["inward"], self.n) for wall in self.side_walls]
        if self.grips is not None:
            self.w[~self.free] = 0.0  # a grip holds its spheres without rotation

        self.skin = cfg["skin"]
        self.max_radius = float(self.r.max()) if self.n else 0.0
        extent = float(np.ptp(self.x, axis=0).max()) + 2 * self.max_radius if self.n else 1.0
        self.escape_distance = 10.0 * extent
        self._build_neighbours()
        self.top_force = self.bottom_force = 0.0
        self.side_force = float(np.mean([0.0])) if self.side_walls else float("nan")
        self.potential = 0.0
        self.max_penetration_ratio = 0.0

    # ------------------------------------------------------------------ neighbour list
    def _build_neighbours(self):
        pairs = cKDTree(self.x).query_pairs(2 * self.max_radius + self.skin, output_type="ndarray")
        pairs = np.sort(pairs.reshape(-1, 2).astype(np.int64), axis=1)
        if len(pairs):  # only pairs within a skin of touching can touch before the next rebuild
            d = np.linalg.norm(self.x[pairs[:, 1]] - self.x[pairs[:, 0]], axis=1)
            pairs = pairs[d < self.r[pairs[:, 0]] + self.r[pairs[:, 1]] + self.skin]
        self.pairs = pairs
        self.x_at_build = self.x.copy()

    def _neighbours_valid(self) -> bool:
        moved = np.max(np.sum((self.x - self.x_at_build) ** 2, axis=1)) if self.n else 0.0
        return moved < (0.5 * self.skin) ** 2

    # ------------------------------------------------------------------ boundary
    def platen_z(self, t: float) -> tuple[float, float]:
        if self.grips is not None:
            return self.grips.faces(t)
        if self.servo is not None:  # where the last forces saw them (the servo has moved them on since)
            return self.servo.at_forces["bottom"], self.servo.at_forces["top"]
        p = self.platen
        bottom, top = platen_heights(t, p["bottom_z0"], p["top_z0"], p["motion"], p["acceleration"], p["velocity"])
        return float(bottom), float(top)

    def wall_position(self, wall: WallContacts, t: float) -> float:
        if self.servo is not None:  # the servo walls' positions for this step's forces (loadcases/triaxial.py)
            if wall.name in ("bottom", "top"):
                return self.servo.z[0 if wall.name == "bottom" else 1]
            return self.servo.position(wall.name)
        if wall.name in ("bottom", "top"):
            bottom, top = self.platen_z(t)
            return bottom if wall.name == "bottom" else top
        return next(s["position_m"] for s in self.side_walls if s["name"] == wall.name)

    def hold_grips(self, t: float, dt: float) -> None:
        """Gripped spheres at x0 +- s(t), moving with their displacement over the step / dt, not rotating."""
        if self.grips is None:
            return
        self.grips.impose(self.x, self.v, t)
        if dt > 0:
            motion = self.grips.motion
            speed = (float(platen_travel(t, *motion)) - float(platen_travel(t - dt, *motion))) / dt
            self.v[self.grips.top] = (0.0, 0.0, speed)
            self.v[self.grips.bottom] = (0.0, 0.0, -speed)
        self.w[~self.free] = 0.0

    # ------------------------------------------------------------------ one force evaluation
    def forces(self, t: float, dt: float, step: int) -> tuple[np.ndarray, np.ndarray]:
        """Force and moment on every sphere at time t from the positions now and the velocities the force
        step sees (docs/laws.md step 3); dt = 0 at step 0 (no increment)."""
        if not np.isfinite(self.x).all():
            raise BlowUp("positions are not finite")
        escaped = np.flatnonzero(np.abs(self.x - self.x0).max(axis=1) > self.escape_distance)
        if len(escaped):
            raise BlowUp(f"sphere {escaped[0]} moved more than {self.escape_distance:.3g} m, ten specimen sizes")
        f = np.zeros_like(self.x)
        torque = np.zeros_like(self.x)
        potential = self._bonds(f, torque, dt, step) + self._contacts(f, torque, dt) + self._walls(f, torque, t, dt)
        if self.grips is not None:
            self.top_force, self.bottom_force = self.grips.react(f)
            torque[~self.free] = 0.0
        self.potential = potential
        return f, torque

    def _add(self, f, torque, i, j, force_on_j, shear_on_j, moment_on_j, normal, distance):
        arm_i, arm_j = pb.contact_arms(self.r[i], self.r[j], distance)
        fi, ti, fj, tj = pb.pair_loads(force_on_j, shear_on_j, moment_on_j, normal, arm_i, arm_j)
        for target, rows, values in ((f, i, fi), (torque, i, ti), (f, j, fj), (torque, j, tj)):
            add_rows(target, rows, values)

    def _bonds(self, f, torque, dt, step) -> float:
        self.step = step
        live = np.flatnonzero(self.state == INTACT)
        if not len(live):
            return 0.0
        if self.variants["bond_law"] == "esys-wang":
            return self._esys_bonds(f, torque, step, live)
        i, j = self.bi[live], self.bj[live]
        normal, distance, point = pb.contact_geometry(self.x[i], self.x[j], self.r[i], self.r[j])
        wi, wj = self.w[i], self.w[j]
        old_normal = self.bond_normal[live]
        fs = self.follow(self.fs[live], old_normal, normal, wi, wj, dt)
        mb = self.follow(self.mb[live], old_normal, normal, wi, wj, dt)
        du_n, du_s, dth_t, dth_b = pb.relative_motion(normal, point, self.x[i], self.x[j], self.v[i], self.v[j],
                                                      wi, wj, dt)
        area, second, polar = self.area[live], self.second[live], self.polar[live]
        fn, fs, mt, mb = pb.bond_update(self.fn[live], fs, self.mt[live], mb, du_n, du_s, dth_t, dth_b,
                                        self.kn, self.ks, area, second, polar)
        v = self.variants
        if v["bond_normal"] == "total":
            fn = pbv.bond_normal_total(self.r[i], self.r[j], distance, self.initial_penetration[live], self.kn, area)
        twist = mt[:, None] * normal  # the twisting moment on j
        if v["twist"] == "vector":
            twist = self.follow(self.mt_vector[live], old_normal, normal, wi, wj, dt) - (
                self.ks * polar * dth_t)[:, None] * normal
            mt = pb.norm(twist)
        if v["break_stress"] == "force-only":
            sigma, tau = fn / area, pb.norm(fs) / area
        else:
            sigma, tau = pb.bond_stresses(fn, fs, mt, mb, self.bond_r[live], area, second, polar)
        if v["break_stress"] == "esys-coupled":  # ESyS's criterion on the law's own forces and moments
            radius = self.bond_r[live]
            tension, shear = pbv.esys_bond_breaks(fn, pb.norm(fs), np.abs(mt), pb.norm(mb), self.tensile * area,
                                                  self.cohesion * area, self.cohesion * polar / radius,
                                                  self.tensile * second / radius)
        else:
            strength = pb.shear_strength(fn, area, self.cohesion, self.friction_angle)
            tension, shear = pb.bond_breaks(sigma, tau, strength, self.tensile)
        broken = tension | shear
        if broken.any():
            self.breaks.record(step, live[broken], self.bi, self.bj, self.x, np.where(tension[broken], "tension", "shear"),
                               normal_force_N=fn[broken], shear_force_N=np.linalg.norm(fs[broken], axis=1),
                               normal_stress_Pa=sigma[broken], shear_stress_Pa=tau[broken])
        self.state[live[tension]] = BROKEN_TENSION
        self.state[live[shear]] = BROKEN_SHEAR
        fn[broken], fs[broken], mt[broken], mb[broken], twist[broken] = 0.0, 0.0, 0.0, 0.0, 0.0
        self.fn[live], self.fs[live], self.mt[live], self.mb[live] = fn, fs, mt, mb
        self.mt_vector[live] = twist
        self.bond_normal[live] = normal
        keep = ~broken
        force = -fn[keep, None] * normal[keep] + fs[keep]
        moment = twist[keep] + mb[keep]
        self._add(f, torque, i[keep], j[keep], force, fs[keep], moment, normal[keep], distance[keep])
        return float(np.sum(pb.bond_energy(fn[keep], fs[keep], mt[keep], mb[keep], self.kn, self.ks, area[keep],
                                           second[keep], polar[keep])))

    def _esys_bonds(self, f, torque, step, live) -> float:
        """ESyS-Particle's rotational bond (pbv.esys_rotational_bond) and its break test; a bond that breaks
        acts in that step (ESyS removes it at the start of the next)."""
        i, j = self.bi[live], self.bj[live]
        d = self.bond_data.iloc[live]
        col = {c: d[c].to_numpy(float) for c in ("kr", "ks", "kt", "kb", "n_max", "s_max", "t_max", "b_max")}
        force, moment_i, moment_j, fn, fs, mt, mb = pbv.esys_rotational_bond(
            self.x[i], self.x[j], self.r[i], self.r[j], self.q[i], self.q[j], self.initial_line[live],
            col["kr"], col["ks"], col["kt"], col["kb"])
        tension, shear = pbv.esys_bond_breaks(fn, fs, mt, mb, col["n_max"], col["s_max"], col["t_max"], col["b_max"])
        broken = tension | shear
        if broken.any():  # ESyS's test compares forces and moments, not the law's two stresses: those stay null
            self.breaks.record(step, live[broken], self.bi, self.bj, self.x, np.where(tension[broken], "tension", "shear"))
        self.state[live[tension]] = BROKEN_TENSION
        self.state[live[shear]] = BROKEN_SHEAR
        self.break_step[live[tension | shear]] = step
        for target, rows, values in ((f, i, force), (f, j, -force), (torque, i, moment_i), (torque, j, moment_j)):
            add_rows(target, rows, values)
        energy = 0.5 * fn**2 / col["kr"] + 0.5 * fs**2 / col["ks"] + 0.5 * mt**2 / col["kt"] + 0.5 * mb**2 / col["kb"]
        return float(np.sum(energy))

    def _contacts(self, f, torque, dt) -> float:
        if not self._neighbours_valid():
            self._build_neighbours()
        if not len(self.pairs):
            self.contact_keys, self.contact_shear, self.contact_normal = self.contact_keys[:0], self.contact_shear[:0], \
                self.contact_normal[:0]
            return 0.0
        i, j = self.pairs[:, 0], self.pairs[:, 1]
        separation = self.x[j] - self.x[i]
        depth = self.r[i] + self.r[j] - np.sqrt(np.einsum("pk,pk->p", separation, separation))
        touching = np.flatnonzero(depth > 0)
        i, j, depth = i[touching], j[touching], depth[touching]
        keys = i * self.n + j
        order = np.argsort(keys)
        i, j, depth, keys = i[order], j[order], depth[order], keys[order]
        if self.variants["bonded_contact"] == "after-break":  # an intact bond's pair has no contact
            held = self.state == INTACT
            if self.variants["break_timing"] == "after-acting":  # its contact from two steps after the break
                held |= self.break_step >= self.step - 1
            alone = ~np.isin(keys, self.bi[held] * self.n + self.bj[held])
            i, j, depth, keys = i[alone], j[alone], depth[alone], keys[alone]
        if self.variants["contact_law"] == "esys-simple":
            return self._esys_contacts(f, torque, dt, i, j, depth, keys)
        normal, distance, point = pb.contact_geometry(self.x[i], self.x[j], self.r[i], self.r[j])
        # the history of the contacts that touched at the last evaluation; new ones start from zero
        shear, old_normal = np.zeros((len(keys), 3)), normal.copy()
        if len(self.contact_keys):
            at = np.minimum(np.searchsorted(self.contact_keys, keys), len(self.contact_keys) - 1)
            known = self.contact_keys[at] == keys
            shear[known], old_normal[known] = self.contact_shear[at[known]], self.contact_normal[at[known]]
        wi, wj = self.w[i], self.w[j]
        shear = self.follow(shear, old_normal, normal, wi, wj, dt)
        _, du_s, _, _ = pb.relative_motion(normal, point, self.x[i], self.x[j], self.v[i], self.v[j], wi, wj, dt)
        area = contact_area(self.r[i], self.r[j])
        k_n, k_s = self.k_cn * area, self.k_cs * area
        normal_force = k_n * depth
        shear, _ = pb.contact_shear(shear, du_s, k_s, normal_force, self.mu)
        self.contact_keys, self.contact_shear, self.contact_normal = keys, shear, normal
        self._add(f, torque, i, j, normal_force[:, None] * normal + shear, shear, np.zeros_like(shear), normal,
                  distance)
        return float(np.sum(pb.spring_energy(k_n, depth, shear, k_s)))

    def _esys_contacts(self, f, torque, dt, i, j, depth, keys) -> float:
        """ESyS-Particle's frictional contact (pbv.esys_friction) of the touching pairs, with its history."""
        shear = np.zeros((len(keys), 3))
        if len(self.contact_keys):
            at = np.minimum(np.searchsorted(self.contact_keys, keys), len(self.contact_keys) - 1)
            known = self.contact_keys[at] == keys
            shear[known] = self.contact_shear[at[known]]
        sd = self.sphere_data
        kn, ks = sd["contact_kn"].to_numpy(float), sd["contact_ks"].to_numpy(float)
        k_n, k_s = np.minimum(kn[i], kn[j]), np.minimum(ks[i], ks[j])  # the smaller sphere's class
        force, friction, moment_i, moment_j = pbv.esys_friction(
            self.x[i], self.x[j], self.r[i], self.r[j], self.v[i], self.v[j], self.w[i], self.w[j], shear, k_n, k_s,
            self.mu, dt)
        self.contact_keys, self.contact_shear, self.contact_normal = keys, friction, np.zeros_like(friction)
        for target, rows, values in ((f, j, force), (f, i, -force), (torque, i, moment_i), (torque, j, moment_j),
                                     (f, i, friction), (f, j, -friction)):
            add_rows(target, rows, values)
        return float(np.sum(0.5 * k_n * depth**2 + np.where(k_s > 0, pb.norm(friction) ** 2 / (2 * np.where(
            k_s > 0, k_s, 1.0)), 0.0)))

    def _walls(self, f, torque, t, dt) -> float:
        potential = 0.0
        self.max_penetration_ratio = 0.0
        side_forces = []
        for wall in self.walls:
            depth = pb.wall_penetration(self.x, self.r, wall.axis, wall.inward, self.wall_position(wall, t))
            touching = np.flatnonzero(depth > 0)
            wall.shear[depth <= 0] = 0.0  # a wall contact ends: its history is forgotten
            normal = np.broadcast_to(wall.normal, (len(touching), 3))
            d = depth[touching]
            x, point = self.x[touching], pb.wall_contact_point(self.x[touching], self.r[touching], d, normal)
            du_s = pb.wall_slip(normal, point, x, self.v[touching], self.w[touching], dt)
            push = self.k_w[touching] * d
            shear = wall.shear[touching]
            if self.variants["wall_twirl"] == "half-spin":
                shear = pbv.rotate_first_order(shear, normal, normal, np.zeros_like(shear), self.w[touching], dt)
            shear, _ = pb.contact_shear(shear, du_s, self.k_ws[touching], push, self.mu_w)
            wall.shear[touching] = shear
            add_rows(f, touching, push[:, None] * normal + shear)
            # x_c - x = -(r - p/2) n_w: the moment of the shear part only, as pair_loads
            add_rows(torque, touching, -(self.r[touching] - 0.5 * d)[:, None] * np.cross(normal, shear))
            wall.force = float(push.sum())
            potential += float(np.sum(pb.spring_energy(self.k_w[touching], d, shear, self.k_ws[touching])))
            if wall.name in ("bottom", "top") and len(touching):
                self.max_penetration_ratio = max(self.max_penetration_ratio, float(np.max(d / self.r[touching])))
            if wall.name not in ("bottom", "top"):
                side_forces.append(wall.force)
        forces = {wall.name: wall.force for wall in self.walls}
        self.bottom_force, self.top_force = forces.get("bottom", 0.0), forces.get("top", 0.0)
        if self.side_walls:
            self.side_force = float(np.mean(side_forces))
        if self.servo is not None:  # the servo walls move on for the next step
            self.wall_columns = self.servo.after_forces(forces, self.x, self.r, self.k_w)
        return potential

    # ------------------------------------------------------------------ integration
    def damped(self, f: np.ndarray, torque: np.ndarray, dt: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """docs/laws.md step 4: local damping of the free spheres with the velocities the force step saw
        (dt = 0 at step 0, where an engine's variant of steps n >= 1 does not apply)."""
        if self.alpha == 0.0:
            return f, torque
        f, torque = f.copy(), torque.copy()
        free = self.free
        if self.variants["local_damping"] == "yade" and dt > 0:
            f[free] = pbv.local_damping_yade(f[free], self.v[free], self.m[free], dt, self.alpha)
            torque[free] = pbv.local_damping_yade(torque[free], self.w[free], self.inertia[free], dt, self.alpha)
            return f, torque
        f[free] = pb.local_damping(f[free], self.v[free], self.alpha)
        torque[free] = pb.local_damping(torque[free], self.w[free], self.alpha)
        return f, torque

    def integrate_esys(self, f: np.ndarray, torque: np.ndarray, dt: float) -> None:
        """ESyS-Particle's step for the free spheres (pbv.esys_integrate): spins, orientations, velocities,
        positions, in its order."""
        free = self.free
        self.x[free], self.v[free], self.w[free], self.q[free] = pbv.esys_integrate(
            self.x[free], self.v[free], self.w[free], self.q[free], f[free], torque[free], self.m[free],
            self.inertia[free], dt)

    def kick(self, f: np.ndarray, torque: np.ndarray, dt: float) -> None:
        free = self.free
        self.v[free] += (0.5 * dt / self.m[free])[:, None] * f[free]
        self.w[free] += (0.5 * dt / self.inertia[free])[:, None] * torque[free]

    def drift(self, dt: float) -> None:
        free = self.free
        self.x[free] += dt * self.v[free]

    def kinetic_energy(self) -> tuple[float, float]:
        free = self.free
        return (0.5 * float(np.sum(self.m[free, None] * self.v[free] ** 2)),
                0.5 * float(np.sum(self.inertia[free, None] * self.w[free] ** 2)))


def run(cfg: dict, root: Path, raw: Path, write_series) -> int:
    """The whole run of a parallel-bond reference (docs/laws.md): steps, dataset rows, snapshots, breaks."""
    sim = ParallelBondSpheres(cfg, root)
    if cfg.get("initial_velocity_std", 0.0):
        rng = np.random.default_rng(cfg.get("seed", 0))
        sim.v = rng.normal(scale=cfg["initial_velocity_std"], size=sim.x.shape)
        sim.v -= np.average(sim.v, axis=0, weights=sim.m)  # no drift of the centre of mass
    dt, steps, every = cfg["dt"], cfg["steps"], cfg["every"]
    snapshots = set(cfg["snapshots"])
    rows: list[dict] = []
    progress_every = max(1, steps // 100)

    def record(step: int, t: float):
        zb, zt = sim.platen_z(t)
        counts = np.bincount(sim.state, minlength=4)
        translational, rotational = sim.kinetic_energy()
        rows.append({"step": step, "time_s": t, "top_force_N": sim.top_force, "bottom_force_N": sim.bottom_force,
                     "platen_gap_m": zt - zb, "bonds_intact": counts[INTACT],
                     "bonds_broken_tension": counts[BROKEN_TENSION], "bonds_broken_shear": counts[BROKEN_SHEAR],
                     "kinetic_energy_J": translational, "rotational_kinetic_energy_J": rotational,
                     "side_force_N": sim.side_force, "potential_energy_J": sim.potential,
                     "max_platen_penetration_ratio": sim.max_penetration_ratio,
                     "radial_strain": (float("nan") if sim.gauge is None else
                                       radial_strain(sim.x0[sim.gauge, :2], sim.x[sim.gauge, :2])),
                     **sim.wall_columns})

    def snapshot(step: int):
        broken = sim.state != INTACT
        per_particle = np.bincount(np.concatenate([sim.bi[broken], sim.bj[broken]]), minlength=sim.n)
        np.savez(raw / f"snapshot_{step:06d}.npz", positions=sim.x, broken_bonds=per_particle, velocity=sim.v,
                 angular_velocity=sim.w)

    def finish():
        write_series(rows, raw)
        sim.breaks.write(raw / BREAK_LOG)

    if sim.variants["integrator"] == "symplectic-euler":
        return run_symplectic_euler(sim, cfg, raw, record, snapshot, finish)
    sim.hold_grips(0.0, 0.0)
    f, torque = sim.damped(*sim.forces(0.0, 0.0, 0))
    for step in range(0, steps + 1):
        t = step * dt
        if step > 0:
            try:
                sim.kick(f, torque, dt)
                sim.drift(dt)
                sim.hold_grips(t, dt)
                f, torque = sim.damped(*sim.forces(t, dt, step), dt)
                sim.kick(f, torque, dt)
            except BlowUp as exc:
                print(f"reference: blew up at step {step}: {exc}", file=sys.stderr)
                finish()
                return 3
        if step % every == 0 or step == steps:
            record(step, t)
        if step in snapshots:
            snapshot(step)
        if step % progress_every == 0:
            (raw / "progress").write_text(str(step))
    finish()
    print(f"reference: {steps} steps done, {int(np.sum(sim.state == INTACT))} bonds intact")
    return 0


def run_symplectic_euler(sim: ParallelBondSpheres, cfg: dict, raw: Path, record, snapshot, finish) -> int:
    """The run as ESyS-Particle steps it (variant integrator = symplectic-euler): at every step the forces of
    the positions now with the velocities now (the half-step ones, the specimen's own at step 0, with their
    increments), the dataset row and snapshot, then one integration. Gripped spheres are moved to their
    height of the step and neither move by velocity nor rotate (ESyS's non-dynamic, non-rotational spheres)."""
    dt, steps, every = cfg["dt"], cfg["steps"], cfg["every"]
    snapshots = set(cfg["snapshots"])
    progress_every = max(1, steps // 100)
    for step in range(0, steps + 1):
        t = step * dt
        try:
            if sim.grips is not None:
                sim.grips.impose(sim.x, sim.v, t)
                sim.v[~sim.free] = 0.0
                sim.w[~sim.free] = 0.0
            f, torque = sim.damped(*sim.forces(t, dt, step))
        except BlowUp as exc:
            print(f"reference: blew up at step {step}: {exc}", file=sys.stderr)
            finish()
            return 3
        if step % every == 0 or step == steps:
            record(step, t)
        if step in snapshots:
            snapshot(step)
        if step % progress_every == 0:
            (raw / "progress").write_text(str(step))
        sim.integrate_esys(f, torque, dt)
    finish()
    print(f"reference: {steps} steps done, {int(np.sum(sim.state == INTACT))} bonds intact")
    return 0
