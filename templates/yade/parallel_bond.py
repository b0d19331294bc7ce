"""demcross's YADE driver for the parallel-bond law: CohFrictMat with Law2_ScGeom6D_CohFrictPhys_CohesionMoment.

A static file, copied unchanged into the run's inputs/ by adapters/yade.py beside crush.py (the paper's
driver, whose boundaries, outputs and main() this one reuses), law.py (demcross/laws/parallel_bond.py,
whose formulas give every stiffness, section and strength here), shared.py, driver_files.py and contracts.py
(params.json's declaration, YadeParallelBondParams). Everything it runs comes from data files there, as for
crush.py. Rerun by hand: sh inputs/rerun.sh.

What YADE's classes compute (read in YADE's source, pinned by two-particle runs in tests/test_yade_pb.py;
the adapter's fidelity table and docs/yade.md say which parts are the reference's exactly):
  geometry: Ig2_Sphere_Sphere_ScGeom6D(avoidGranularRatcheting=False): the contact point is the middle of
    the gap and the shear increment the relative velocity there times dt, as the reference's;
  bond: one CohFrictPhys per bond with kn = k_n A, ks = k_s A, kr = k_n I, ktw = k_s J (the law's sections),
    unp = the initial penetration (stress-free at the specimen's geometry), normalAdhesion = sigma_c A,
    shearAdhesion = c A, tan(phi) of the bond's friction angle; the normal force is kn (d - d0) (total), the
    shear force and both moments incremental, turned with the contact plane by YADE's first-order rotation;
  breaks: in tension when F_n > sigma_c A (normal force only), in shear when |F_s| > c A + F_c tan(phi)
    (shear force only; F_c the compressive normal force);
  integrator: NewtonIntegrator, a leapfrog whose velocities are the half-step ones, with Cundall's
    damping in YADE's form (the sign of a (v + dt/2 a) per component).
What this driver adds, in a PyRunner between the interaction loop and the integrator (the fix pass):
  * every new contact (sphere-sphere or sphere-wall) gets the law's stiffnesses k pi min(r)^2, k pi r^2 and
    friction, and the force YADE's Ip2 stiffness gave it in its first step is replaced by the law's;
  * a bond broken in tension or in shear carries nothing in that step; its pair gets the law's contact from
    that step on if its spheres overlap (a shear-broken bond would otherwise go on pushing from the bond's
    rest length with the bond's stiffness, and a tension-broken one would wait a step);
  * breaks are counted by mode in the step they happen and logged (raw/breaks.txt);
  * step 0 computes the forces of the specimen at rest (no increment: velocities zero), then starts the
    leapfrog at v(1/2) = v(0) + dt/2 F~(0)/m (and the same for spins) with the reference's damping.
"""

import math
import os
import sys
import time

INPUTS = "inputs"
RAW = "raw"

if __name__ == "__main__":
    # yade -x puts /usr/bin first on sys.path, not this file's folder: crush.py, law.py, ... are beside it.
    sys.path.insert(0, os.path.abspath(INPUTS))

import numpy as np  # noqa: E402  (Debian's, beside YADE)

import contracts  # noqa: E402  params.json's declaration and series.csv's columns, shared with adapters/yade.py
import crush  # noqa: E402  the paper's driver: boundaries, outputs, main()
import law  # noqa: E402  demcross/laws/parallel_bond.py
from driver_files import read_rows, write_csv  # noqa: E402

SERIES_HEADER = contracts.YADE_PB_SERIES_COLUMNS
SNAPSHOT_HEADER = ["x", "y", "z", "vx", "vy", "vz", "wx", "wy", "wz", "broken_bonds"]
BREAKS_HEADER = ["step", "i", "j", "mode", "x", "y", "z", "bond"]
NAMES = ("CohFrictMat", "Ig2_Sphere_Sphere_ScGeom6D", "Ig2_Box_Sphere_ScGeom6D",
         "Ip2_CohFrictMat_CohFrictMat_CohFrictPhys", "Law2_ScGeom6D_CohFrictPhys_CohesionMoment")


# ----------------------------------------------------------------------------- pure parts


def angular_velocities(folder):
    """Each sphere's initial angular velocity from particles.csv (zero without wx, wy, wz columns)."""
    rows = read_rows(os.path.join(folder, "particles.csv"))
    return [(float(p["wx"]), float(p["wy"]), float(p["wz"])) if "wx" in p else (0.0, 0.0, 0.0) for p in rows]


def bond_table(radius, bonds, p):
    """Per bond (i, j, l0) the CohFrictPhys values: kn, ks, kr, ktw (N/m, N m/rad), normalAdhesion and
    shearAdhesion (N), from the law's bond radius and section."""
    if not bonds:
        return []
    r = np.asarray(radius, dtype=float)
    i = np.array([b[0] for b in bonds])
    j = np.array([b[1] for b in bonds])
    area, second, polar = law.bond_section(law.bond_radius(r[i], r[j], p["bond_radius_ratio"]))
    kn, ks = p["bond_normal_stiffness"], p["bond_shear_stiffness"]
    return [{"kn": float(kn * a), "ks": float(ks * a), "kr": float(kn * s), "ktw": float(ks * q),
             "normalAdhesion": float(p["bond_tensile_strength"] * a), "shearAdhesion": float(p["bond_cohesion"] * a)}
            for a, s, q in zip(area, second, polar)]


def stiffness_tables(radius, p):
    """Per sphere: contact normal and shear stiffness with a sphere at least as large (k pi r^2: a pair
    takes the smaller of its two spheres' values, which is k pi min(r)^2 to the bit) and wall normal and
    shear stiffness k_w pi r^2, N/m."""
    r = np.asarray(radius, dtype=float)
    area = law.contact_area(r, r)
    wall = law.wall_area(r)
    return ((p["contact_normal_stiffness"] * area).tolist(), (p["contact_shear_stiffness"] * area).tolist(),
            (p["wall_stiffness"] * wall).tolist(), (p["wall_shear_stiffness"] * wall).tolist())


def new_contact_force(penetration, increment, kn, ks, friction):
    """The law's contact in its first step (docs/laws.md 3b/3c): normal force kn x overlap (pushing only),
    shear force from zero, -ks du_s, slipping at friction x the normal force. (normal force, shear force)."""
    normal = kn * penetration if penetration > 0.0 else 0.0
    shear, _ = law.contact_shear(np.zeros((1, 3)), np.asarray(increment, dtype=float).reshape(1, 3),
                                 np.array([ks]), np.array([normal]), friction)
    return normal, shear[0]


def yade_damped(acceleration, velocity, dt, alpha):
    """NewtonIntegrator's Cundall damping of one body's acceleration, per component:
    a (1 - alpha sign(a (v + dt/2 a))), v the half-step velocity."""
    out = []
    for a, v in zip(acceleration, velocity):
        s = a * (v + 0.5 * dt * a)
        out.append(a * (1.0 - alpha * ((s > 0) - (s < 0))))
    return out


def reference_damped(load, velocity, alpha):
    """docs/laws.md's damping of one load at step 0: load - alpha |load| sign(velocity), per component."""
    return [f - alpha * abs(f) * ((v > 0) - (v < 0)) for f, v in zip(load, velocity)]


def write_snapshot(folder, step, positions, velocities, spins, broken_per_particle):
    rows = [(x[0], x[1], x[2], v[0], v[1], v[2], w[0], w[1], w[2], b)
            for x, v, w, b in zip(positions, velocities, spins, broken_per_particle)]
    write_csv(os.path.join(folder, "snapshot_%06d.csv" % step), SNAPSHOT_HEADER, rows)


class BreakLog:
    """raw/breaks.txt (the events record's break log): one line per broken bond, written when it breaks."""

    def __init__(self, folder):
        self.path = os.path.join(folder, "breaks.txt")
        with open(self.path, "w") as f:
            f.write(" ".join(BREAKS_HEADER) + "\n")

    def record(self, step, i, j, mode, midpoint, row):
        with open(self.path, "a") as f:
            f.write("%d %d %d %s %.17g %.17g %.17g %d\n" % (step, i, j, mode, midpoint[0], midpoint[1], midpoint[2], row))


# ----------------------------------------------------------------------------- the engine side


class Bond:
    """One bond the driver still believes intact: its row, spheres and YADE interaction."""

    __slots__ = ("row", "i", "j", "inter", "phys")

    def __init__(self, row, i, j, inter):
        self.row, self.i, self.j, self.inter, self.phys = row, i, j, inter, inter.phys


class ParallelBondCrush(crush.Crush):
    """crush.Crush with the parallel-bond law: CohFrict bodies and bonds, and the fix pass."""

    series_header = SERIES_HEADER

    def __init__(self, yade, params, spheres, bonds, platen_path, boundary=None, grip=None, grip_path=None):
        self.spin0 = angular_velocities(INPUTS)
        self.alpha = params["local_damping"]
        self.broken_shear = 0
        self.fix_cpu_s = 0.0
        self.breaks = BreakLog(RAW)
        super().__init__(yade, params, spheres, bonds, platen_path, boundary, grip, grip_path)
        self.velocity0 = [s["velocity"] or (0.0, 0.0, 0.0) for s in spheres]
        self.half_inertia = [0.5 * st.inertia[0] for st in self.sphere_states]
        for k in self.top_grip + self.bottom_grip:  # a gripped sphere's motion is not kinetic energy
            self.half_inertia[k] = 0.0
        self.free_spheres = [k for k in range(self.n_spheres) if self.grip is None or self.grip[k] == 0]

    # ------------------------------------------------------------------ set-up
    def _materials(self):
        y, p = self.y, self.p
        # Ip2's own stiffness (harmonic means of young x radius) is replaced by the fix pass in the first step
        # of every contact; young only has to be positive, poisson gives ks/kn.
        ratio = p["contact_shear_stiffness"] / p["contact_normal_stiffness"] if p["contact_normal_stiffness"] else 0.0
        common = dict(density=p["density"], young=1.0, poisson=ratio, isCohesive=False, momentRotationLaw=True,
                      fragile=True, normalCohesion=0.0, shearCohesion=0.0, alphaKr=0.0, alphaKtw=0.0)
        self.sphere_mat = self.O.materials.append(
            y.CohFrictMat(frictionAngle=math.atan(p["friction"]), label="spheres", **common))
        self.platen_mat = self.O.materials.append(
            y.CohFrictMat(frictionAngle=math.atan(p["wall_friction"]), label="platens", **common))

    def _sphere(self, s):
        b = self.y.utils.sphere(s["position"], s["radius"], material=self.sphere_mat)
        # the law's mass and inertia (the reference's products), not YADE's own
        mass = float(law.sphere_mass(s["radius"], self.p["density"]))
        inertia = float(law.sphere_inertia(mass, s["radius"]))
        b.state.mass = mass
        b.state.inertia = (inertia, inertia, inertia)
        # at rest in step 0: its forces take no increment (docs/laws.md, step 0); start_leapfrog sets the motion
        return b

    def _stiffness_tables(self):
        self.contact_kn, self.contact_ks, self.wall_kn, self.wall_ks = stiffness_tables(self.radius, self.p)

    def _fixed_box(self, centre, extents):
        b = self.y.utils.box(centre, extents, fixed=True, material=self.platen_mat)
        return self.O.bodies.append(b)

    def servo_wall_stiffness(self):
        return self.wall_kn

    def _engines(self):
        y, O = self.y, self.O
        self.law = y.Law2_ScGeom6D_CohFrictPhys_CohesionMoment(useIncrementalForm=True, always_use_moment_law=False)
        O.engines = [
            y.ForceResetter(),
            y.InsertionSortCollider([y.Bo1_Sphere_Aabb(), y.Bo1_Box_Aabb()]),
            y.InteractionLoop(
                # the contact point and the shear increment of the law (not YADE's default ratcheting-free
                # increment); the total rotations are not used (incremental moments)
                [y.Ig2_Sphere_Sphere_ScGeom6D(avoidGranularRatcheting=False, updateRotations=False),
                 y.Ig2_Box_Sphere_ScGeom6D()],
                [y.Ip2_CohFrictMat_CohFrictMat_CohFrictPhys()],
                [self.law],
            ),
            y.PyRunner(iterPeriod=1, initRun=True, command="demcross_crush.after_forces()"),
            y.NewtonIntegrator(damping=self.alpha, gravity=(0.0, 0.0, 0.0)),
        ]
        O.dt = self.dt

    def _bonds(self):
        p = self.p
        table = bond_table(self.radius, self.bonds, p)
        tan_phi = math.tan(math.radians(p["bond_friction_angle"]))
        self.intact = []
        for row, ((i, j, _l0), values) in enumerate(zip(self.bonds, table)):
            inter = self.y.utils.createInteraction(i, j)
            inter.iterMadeReal = -1  # made before step 0: never taken for a new contact by the fix pass
            phys = inter.phys
            for name, value in values.items():
                setattr(phys, name, value)
            phys.unp = inter.geom.penetrationDepth  # stress-free where the specimen puts it
            phys.tangensOfFrictionAngle = tan_phi
            phys.cohesionDisablesFriction = False
            phys.cohesionBroken = False
            phys.fragile = True
            phys.momentRotationLaw = True
            phys.maxRollPl = -1.0  # elastic moments
            phys.maxTwistPl = -1.0
            self.intact.append(Bond(row, i, j, inter))
        self.n_bonds = len(self.bonds)

    # ------------------------------------------------------------------ the fix pass
    def contact_law(self, id1, id2):
        """(kn, ks, friction) of the law for a contact of these two bodies (ids from n_spheres on are boxes)."""
        n = self.n_spheres
        if id1 >= n or id2 >= n:
            k = id2 if id1 >= n else id1
            return self.wall_kn[k], self.wall_ks[k], self.p["wall_friction"]
        a, b = (id1, id2) if self.contact_kn[id1] < self.contact_kn[id2] else (id2, id1)
        return self.contact_kn[a], self.contact_ks[a], self.p["friction"]

    def replace_force(self, inter, applied_normal, applied_shear, normal, shear):
        """Add to both bodies what turns the force YADE applied this step at the contact point (normal and
        shear vectors, on id2) into the law's, with its moments about each centre."""
        O, V = self.O, self.y.Vector3
        geom = inter.geom
        # YADE applies `force` = -(normal + shear) to id1 and its opposite to id2, both at the contact point
        delta = (applied_normal + applied_shear) - (geom.normal * normal + V(*shear))
        id1, id2 = inter.id1, inter.id2
        cp = geom.contactPoint
        O.forces.addF(id1, delta)
        O.forces.addF(id2, -delta)
        O.forces.addT(id1, (cp - O.bodies[id1].state.pos).cross(delta))
        O.forces.addT(id2, -(cp - O.bodies[id2].state.pos).cross(delta))

    def make_contact(self, inter, applied_normal, applied_shear):
        """The law's contact from this step on (docs/laws.md 3b/3c, the first step of a contact)."""
        phys, geom = inter.phys, inter.geom
        kn, ks, friction = self.contact_law(inter.id1, inter.id2)
        normal, shear = new_contact_force(geom.penetrationDepth, geom.shearInc, kn, ks, friction)
        self.replace_force(inter, applied_normal, applied_shear, normal, shear)
        phys.kn, phys.ks, phys.tangensOfFrictionAngle = kn, ks, friction
        phys.unp = 0.0
        phys.normalForce = geom.normal * normal
        phys.shearForce = self.y.Vector3(*shear)

    def fix_pass(self, step):
        """New contacts get the law's contact; bonds that broke this step are counted, logged and replaced
        by the law's contact where their spheres overlap."""
        O, V = self.O, self.y.Vector3
        for inter in [i for i in O.interactions if i.iterMadeReal == step]:
            self.make_contact(inter, inter.phys.normalForce, inter.phys.shearForce)
        broken = [b for b in self.intact if not b.inter.isReal or b.phys.cohesionBroken]
        if not broken:
            return
        self.intact = [b for b in self.intact if b.inter.isReal and not b.phys.cohesionBroken]
        zero = V(0.0, 0.0, 0.0)
        for b in broken:
            xi, xj = O.bodies[b.i].state.pos, O.bodies[b.j].state.pos
            self.breaks.record(step, b.i, b.j, "tension" if not b.inter.isReal else "shear", (xi + xj) * 0.5, b.row)
            self.broken_rows.add(b.row)
            if b.inter.isReal:  # shear: YADE applied the clipped shear force and the normal force this step
                self.broken_shear += 1
                if b.inter.geom.penetrationDepth > 0.0:
                    self.make_contact(b.inter, b.phys.normalForce, b.phys.shearForce)
                else:
                    self.replace_force(b.inter, b.phys.normalForce, b.phys.shearForce, 0.0, (0.0, 0.0, 0.0))
                    O.interactions.erase(b.i, b.j)
            else:  # tension: YADE erased the pair before it acted; it keeps a contact if its spheres overlap
                self.broken_tension += 1
                if self.radius[b.i] + self.radius[b.j] - (xj - xi).norm() > 0.0:
                    inter = self.y.utils.createInteraction(b.i, b.j)
                    self.make_contact(inter, zero, zero)

    # ------------------------------------------------------------------ per step
    def start_leapfrog(self):
        """After step 0's forces (the specimen at rest: no increment), v(1/2) = v(0) + dt/2 F~(0)/m and
        w(1/2) likewise, F~ damped with the sign of v(0) (docs/laws.md step 0); the force is then taken off,
        so that NewtonIntegrator's kick leaves v(1/2) exactly and its drift gives x(1)."""
        O, V, dt = self.O, self.y.Vector3, self.dt
        for k in self.free_spheres:
            st = self.sphere_states[k]
            f, t = O.forces.f(k), O.forces.t(k)
            v0, w0 = self.velocity0[k], self.spin0[k]
            fd = reference_damped(f, v0, self.alpha)
            td = reference_damped(t, w0, self.alpha)
            st.vel = V(*v0) + V(*fd) * (0.5 * dt / st.mass)
            st.angVel = V(*w0) + V(*td) * (0.5 * dt / st.inertia[0])
            O.forces.addF(k, -f)
            O.forces.addT(k, -t)

    def full_step_velocities(self):
        """v(n) and w(n) of every sphere and both kinetic energies: the half-step velocities plus half of the
        kick NewtonIntegrator will give them (its damping included); at step 0 the specimen's own."""
        O, V, dt = self.O, self.y.Vector3, self.dt
        velocities, spins, kinetic, rotational = [], [], 0.0, 0.0
        start, escape = self.start, self.escape_distance
        for k, st in enumerate(self.sphere_states):
            if O.iter == 0:
                v, w = V(*self.velocity0[k]), V(*self.spin0[k])
            else:
                m, inertia = st.mass, st.inertia[0]
                a = O.forces.f(k) / m
                b = O.forces.t(k) / inertia
                v = st.vel + V(*yade_damped(a, st.vel, dt, self.alpha)) * (0.5 * dt)
                w = st.angVel + V(*yade_damped(b, st.angVel, dt, self.alpha)) * (0.5 * dt)
            kinetic += self.half_mass[k] * v.squaredNorm()
            rotational += self.half_inertia[k] * w.squaredNorm()
            velocities.append(v)
            spins.append(w)
            if not (st.pos - start[k]).maxAbsCoeff() <= escape:  # also catches NaN
                self.blew_up("sphere %d moved more than %.3g m, ten specimen sizes" % (k, escape))
        return velocities, spins, kinetic, rotational

    def after_forces(self):
        O, dt = self.O, self.dt
        step = O.iter
        started = time.process_time()
        self.fix_pass(step)
        self.fix_cpu_s += time.process_time() - started
        self.move_servo_walls()
        series_step = crush.is_series_step(step, self.every, self.steps)
        if series_step or step in self.snapshots:
            velocities, spins, kinetic, rotational = self.full_step_velocities()
            if not (math.isfinite(kinetic) and math.isfinite(rotational)):
                self.blew_up("the kinetic energy is not finite")
            if self.blow_up:
                return
            top, bottom, side = self.boundary_forces(step, velocities)
            zb, zt = self.platen_faces()
            if series_step:
                intact = self.n_bonds - self.broken_tension - self.broken_shear
                self.series.append((step, step * dt, top, bottom, self.platen_gap(zb, zt), intact,
                                    self.broken_tension, self.broken_shear, kinetic, rotational)
                                   + side + self.servo_row() + self.radial_strain())
            if step in self.snapshots:
                positions = [O.bodies[k].state.pos for k in range(self.n_spheres)]
                for k in self.top_grip + self.bottom_grip:
                    spins[k] = self.y.Vector3(0.0, 0.0, 0.0)
                write_snapshot(RAW, step, positions, velocities, spins,
                               crush.broken_bonds_per_particle(self.n_spheres, self.bonds, self.broken_rows))
        if step == 0:
            self.start_leapfrog()
        self.aim_boundaries(step)
        if step % self.progress_every == 0:
            crush.write_progress(os.path.join(RAW, "progress"), step)

    def info(self):
        # the fix pass's share of the solve (CPU time): what exactness costs in Python
        return {**super().info(), "yade_fix_pass_cpu_s": self.fix_cpu_s}

    def write_breaks(self):
        """Nothing left to write: BreakLog wrote each break as it happened."""

    def summary(self):
        intact = self.n_bonds - self.broken_tension - self.broken_shear
        return "%d bonds intact (%d broken in tension, %d in shear)" % (intact, self.broken_tension, self.broken_shear)


def read_inputs(folder):
    """crush.read_inputs with the parallel bond's params.json (its "none" strengths as infinity)."""
    return crush.read_inputs(folder, contracts.YadeParallelBondParams)


if __name__ == "__main__":
    crush.main(ParallelBondCrush, NAMES, read_inputs)
