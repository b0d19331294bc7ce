"""The laws written out exactly in vectorised numpy: the oracle every engine is checked against. This
module holds the paper's law (`nowicki`); the parallel bond is adapters/reference_parallel_bond.py, to
which run() hands a run of that law.

Run as a child process, like every engine:  python -m demcross.adapters.reference_solver inputs/reference.json

Per step, all forces first, then all positions (paper 2.1):
  * intact bonds: l is measured; a bond whose l - l0 reaches its tension break distance, or whose
    l0 - l reaches its compression break distance, is destroyed for good before it acts; the others
    pull or push with kA * (l - l0) along the centre line (kA per bond, from inputs/bond_law.csv);
  * every pair without an intact bond that overlaps repels with k_r * pi*min(ri,rj)^2 * overlap,
    found through a cKDTree neighbour list with a skin, rebuilt when a sphere has moved skin/2;
  * platens are planes normal to z that only push: k_w * pi * r^2 * penetration, where
    penetration = r - (distance of the centre inside the platen), so a centre that passes a platen is
    still pushed back;
  * velocity Verlet (or, to emulate ESyS-Particle, symplectic Euler).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.spatial import cKDTree

from demcross.events import BREAK_LOG, BreakLog
from demcross.laws.shared import overlap, platen_heights, platen_penetration, sphere_mass, sphere_wall_stiffness
from demcross.laws.nowicki import bond_breaks, central_force, pair_stiffness
from demcross.loadcases.base import radial_strain, read_gauge
from demcross.loadcases.confined import wall_forces
from demcross.loadcases.tension import ReferenceGrips
from demcross.loadcases.triaxial import ReferenceServo

INTACT, BROKEN_TENSION, BROKEN_COMPRESSION = 0, 1, 2


class BlowUp(Exception):
    pass


class BondedSpheres:
    def __init__(self, cfg: dict, root: Path):
        p = pd.read_csv(root / cfg["particles"])
        b = pd.read_csv(root / cfg["bonds"])
        bl = pd.read_csv(root / cfg["bond_law"])
        law = cfg["law"]
        self.x = p[["x", "y", "z"]].to_numpy(float).copy()
        self.x0 = self.x.copy()
        self.r = p["r"].to_numpy(float)
        self.n = len(self.r)
        self.m = sphere_mass(self.r, law["density"])
        moving = {"vx", "vy", "vz"} <= set(p.columns)
        self.v = p[["vx", "vy", "vz"]].to_numpy(float).copy() if moving else np.zeros_like(self.x)
        self.bi = b["i"].to_numpy(np.int64)
        self.bj = b["j"].to_numpy(np.int64)
        self.l0 = b["l0"].to_numpy(float)
        self.kA = bl["kA"].to_numpy(float)
        self.break_t = bl["break_tension"].to_numpy(float)
        self.break_c = bl["break_compression"].to_numpy(float)
        self.state = np.full(len(self.l0), INTACT, dtype=np.int8)
        self.k_r = law["repulsion_stiffness"]
        self.wall_k = sphere_wall_stiffness(law["wall_stiffness"], self.r)
        # An emulated engine's per-sphere stiffnesses: a pair repels with the smaller of its two values.
        self.pair_k = None
        if cfg.get("particle_law"):
            pl = pd.read_csv(root / cfg["particle_law"])
            self.pair_k = pl["repulsion_k"].to_numpy(float)
            self.wall_k = pl["wall_k"].to_numpy(float)
        # An emulated engine that still applies a bond in the step it breaks (ESyS-Particle).
        self.break_after_acting = bool(cfg.get("break_after_acting", False))
        self.platen = cfg["platens"]
        # the load case's parts beyond the platens (demcross/loadcases/): fixed side walls, grips
        case = cfg.get("boundary") or {}
        self.side_walls = case.get("side_walls") or []
        self.grips = ReferenceGrips(case["grips"], root, self.x0, self.platen) if case.get("grips") else None
        self.side_force = 0.0 if self.side_walls else float("nan")
        self.gauge = read_gauge(case, root)
        self.servo = (ReferenceServo(case["servo"], self.side_walls, self.platen, cfg["dt"]) if case.get("servo")
                      else None)
        self.wall_columns: dict = {}
        self.skin = cfg["skin"]
        self.max_radius = float(self.r.max()) if self.n else 0.0
        extent = float(np.ptp(self.x, axis=0).max()) + 2 * self.max_radius if self.n else 1.0
        self.escape_distance = 10.0 * extent
        self._build_neighbours()
        self.step = 0  # the step whose forces are being computed: the break log's step
        self.breaks = BreakLog()
        self.top_force = self.bottom_force = 0.0
        self.potential = 0.0
        self.max_penetration_ratio = 0.0

    # ------------------------------------------------------------------ neighbour list
    def _build_neighbours(self):
        pairs = cKDTree(self.x).query_pairs(2 * self.max_radius + self.skin, output_type="ndarray")
        if len(pairs):
            d = np.linalg.norm(self.x[pairs[:, 1]] - self.x[pairs[:, 0]], axis=1)
            pairs = pairs[d < self.r[pairs[:, 0]] + self.r[pairs[:, 1]] + self.skin]
        self.pairs = pairs.reshape(-1, 2).astype(np.int64)
        self.x_at_build = self.x.copy()

    def _neighbours_valid(self) -> bool:
        moved = np.max(np.sum((self.x - self.x_at_build) ** 2, axis=1)) if self.n else 0.0
        return moved < (0.5 * self.skin) ** 2

    # ------------------------------------------------------------------ forces
    def platen_z(self, t: float) -> tuple[float, float]:
        if self.grips is not None:
            return self.grips.faces(t)
        if self.servo is not None:  # where the last forces saw them (the servo has moved them on since)
            return self.servo.at_forces["bottom"], self.servo.at_forces["top"]
        p = self.platen
        bottom, top = platen_heights(t, p["bottom_z0"], p["top_z0"], p["motion"], p["acceleration"], p["velocity"])
        return float(bottom), float(top)

    def forces(self, t: float) -> np.ndarray:
        if not np.isfinite(self.x).all():
            raise BlowUp("positions are not finite")
        if self.grips is not None:
            self.grips.impose(self.x, self.v, t)
        escaped = np.flatnonzero(np.abs(self.x - self.x0).max(axis=1) > self.escape_distance)
        if len(escaped):
            raise BlowUp(f"sphere {escaped[0]} moved more than {self.escape_distance:.3g} m, ten specimen sizes")
        f = np.zeros_like(self.x)
        potential = 0.0

        # bonds: break first, then the survivors act
        live = np.flatnonzero(self.state == INTACT)
        d = self.x[self.bj[live]] - self.x[self.bi[live]]
        length = np.linalg.norm(d, axis=1)
        ext = length - self.l0[live]
        tension, compression = bond_breaks(ext, self.break_t[live], self.break_c[live])
        self.state[live[tension]] = BROKEN_TENSION
        self.state[live[compression]] = BROKEN_COMPRESSION
        keep = ~(tension | compression)
        if not keep.all():
            broken = ~keep
            rows = live[broken]
            self.breaks.record(self.step, rows, self.bi, self.bj, self.x,
                               np.where(tension[broken], "tension", "compression"),
                               extension_m=ext[broken], normal_force_N=self.kA[rows] * ext[broken])
        if not self.break_after_acting:
            live, d, length, ext = live[keep], d[keep], length[keep], ext[keep]
        fb = central_force(self.kA[live], ext, d, length)  # on i, toward j when stretched
        np.add.at(f, self.bi[live], fb)
        np.add.at(f, self.bj[live], -fb)
        potential += 0.5 * float(np.sum(self.kA[live] * ext**2))

        # repulsion between spheres without an intact bond
        if not self._neighbours_valid():
            self._build_neighbours()
        if len(self.pairs):
            i, j = self.pairs[:, 0], self.pairs[:, 1]
            d = self.x[j] - self.x[i]
            length = np.linalg.norm(d, axis=1)
            depth = overlap(self.r[i], self.r[j], length)
            touching = np.flatnonzero(depth > 0)
            if len(touching) and len(live):
                bonded = np.isin(
                    i[touching] * self.n + j[touching], self.bi[live] * self.n + self.bj[live]
                )
                touching = touching[~bonded]
            if len(touching):
                i, j, d, length, depth = i[touching], j[touching], d[touching], length[touching], depth[touching]
                stiff = (pair_stiffness(self.k_r, self.r[i], self.r[j]) if self.pair_k is None
                         else np.minimum(self.pair_k[i], self.pair_k[j]))
                fr = central_force(stiff, depth, d, length)
                np.add.at(f, i, -fr)
                np.add.at(f, j, fr)
                potential += 0.5 * float(np.sum(stiff * depth**2))

        # platens, pushing only
        zb, zt = self.platen_z(t) if self.servo is None else self.servo.z
        self.bottom_force = self.top_force = 0.0
        self.max_penetration_ratio = 0.0
        if self.platen["enabled"]:
            z = self.x[:, 2]
            pen_b, pen_t = platen_penetration(z, self.r, zb, zt)
            fz_b, fz_t = self.wall_k * pen_b, self.wall_k * pen_t
            f[:, 2] += fz_b - fz_t
            self.bottom_force, self.top_force = float(fz_b.sum()), float(fz_t.sum())
            # above 1 a platen has passed a sphere's centre: the calibrated preset must stay below
            if self.n:
                self.max_penetration_ratio = float(np.max(np.maximum(pen_b, pen_t) / self.r))
            potential += 0.5 * float(np.sum(self.wall_k * (pen_b**2 + pen_t**2)))
        side_walls = self.side_walls if self.servo is None else self.servo.walls
        if side_walls:
            each, wall_potential = wall_forces(self.x, self.r, self.wall_k, side_walls, f)
            self.side_force, potential = float(np.mean(each)), potential + wall_potential
        if self.servo is not None:  # the servo walls move on for the next step (loadcases/triaxial.py)
            pushes = {w["name"]: push for w, push in zip(side_walls, each)}
            pushes.update(bottom=self.bottom_force, top=self.top_force)
            self.wall_columns = self.servo.after_forces(pushes, self.x, self.r, self.wall_k)
        if self.grips is not None:
            self.top_force, self.bottom_force = self.grips.react(f)
        self.potential = potential
        return f

    def radial_strain(self) -> float:
        """The mid-height gauge's radial strain (demcross.loadcases.base); NaN without a gauge (null)."""
        if self.gauge is None:
            return float("nan")
        return radial_strain(self.x0[self.gauge, :2], self.x[self.gauge, :2])

    def kinetic_energy(self) -> float:
        free = slice(None) if self.grips is None else self.grips.free  # gripped spheres move as prescribed
        return 0.5 * float(np.sum(self.m[free, None] * self.v[free] ** 2))


def run(cfg_path: Path) -> int:
    cfg = json.loads(cfg_path.read_text())
    root = cfg_path.parent
    raw = root.parent / "raw"
    raw.mkdir(exist_ok=True)
    if cfg["law"].get("model", "nowicki") == "parallel-bond":
        from .reference_parallel_bond import run as run_parallel_bond

        return run_parallel_bond(cfg, root, raw, _write_series)
    sim = BondedSpheres(cfg, root)
    if cfg.get("initial_velocity_std", 0.0):
        rng = np.random.default_rng(cfg.get("seed", 0))
        sim.v = rng.normal(scale=cfg["initial_velocity_std"], size=sim.x.shape)
        sim.v -= np.average(sim.v, axis=0, weights=sim.m)  # no drift of the centre of mass
    dt, steps, every = cfg["dt"], cfg["steps"], cfg["every"]
    snapshots = set(cfg["snapshots"])
    integrator = cfg["integrator"]
    rows = []
    progress_every = max(1, steps // 100)

    def record(step: int, t: float):
        zb, zt = sim.platen_z(t)
        counts = np.bincount(sim.state, minlength=3)
        rows.append({"step": step, "time_s": t, "top_force_N": sim.top_force, "bottom_force_N": sim.bottom_force,
                     "platen_gap_m": zt - zb, "bonds_intact": counts[INTACT],
                     "bonds_broken_tension": counts[BROKEN_TENSION],
                     "bonds_broken_compression": counts[BROKEN_COMPRESSION],
                     "kinetic_energy_J": sim.kinetic_energy(), "rotational_kinetic_energy_J": 0.0,
                     "side_force_N": sim.side_force, "potential_energy_J": sim.potential,
                     "max_platen_penetration_ratio": sim.max_penetration_ratio,
                     "radial_strain": sim.radial_strain(), **sim.wall_columns})

    def snapshot(step: int):
        broken = sim.state != INTACT
        per_particle = np.bincount(np.concatenate([sim.bi[broken], sim.bj[broken]]), minlength=sim.n)
        np.savez(raw / f"snapshot_{step:06d}.npz", positions=sim.x, broken_bonds=per_particle, velocity=sim.v)

    f = sim.forces(0.0)  # sim.step is 0
    for step in range(0, steps + 1):
        t = step * dt
        if step > 0:
            sim.step = step
            try:
                if integrator == "velocity-verlet":
                    sim.v += (0.5 * dt / sim.m)[:, None] * f
                    sim.x += dt * sim.v
                    f = sim.forces(t)
                    sim.v += (0.5 * dt / sim.m)[:, None] * f
                else:  # symplectic Euler as ESyS-Particle integrates: kick with the old force, then drift
                    sim.v += (dt / sim.m)[:, None] * f
                    sim.x += dt * sim.v
                    f = sim.forces(t)
            except BlowUp as exc:
                print(f"reference: blew up at step {step}: {exc}", file=sys.stderr)
                _write_series(rows, raw)
                sim.breaks.write(raw / BREAK_LOG)
                return 3
        if step % every == 0 or step == steps:
            record(step, t)
        if step in snapshots:
            snapshot(step)
        if step % progress_every == 0:
            (raw / "progress").write_text(str(step))
    _write_series(rows, raw)
    sim.breaks.write(raw / BREAK_LOG)
    print(f"reference: {steps} steps done, {int(np.sum(sim.state == INTACT))} bonds intact")
    return 0


# The reference's own quantities beyond the dataset's declared columns (dataset extras reference.NAME).
EXTRA_QUANTITIES = ["potential_energy_J", "max_platen_penetration_ratio"]


def _write_series(rows: list[dict], raw: Path):
    """raw/series.csv, one column per quantity by its name: the dataset's declared columns (those the
    solver has; the adapter hands them to dataset.table by name) and EXTRA_QUANTITIES."""
    pd.DataFrame(rows).to_csv(raw / "series.csv", index=False, float_format="%.17g")


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit("usage: python -m demcross.adapters.reference_solver inputs/reference.json")
    sys.exit(run(Path(sys.argv[1])))
