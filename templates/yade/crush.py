"""demcross's YADE driver: the paper's cube crush through YADE's JCFpm (JointedCohesiveFrictionalPM).

A static file: the adapter (adapters/yade.py) copies it unchanged into the run's inputs/, with
demcross's law (law.py, from demcross/laws/nowicki.py), driver_files.py and contracts.py beside it, and everything
it runs comes from data files there: params.json (numbers and flags, read through its declaration in
contracts.py, which also holds series.csv's columns), particles.csv, bonds.csv,
platen_path.csv, and the load case's boundary.json (with grips.csv and grip_path.csv for grips). Rerun by hand from the run directory: sh inputs/rerun.sh (yade -n -x inputs/crush.py).

How JCFpm becomes the paper's law (adapters/yade.py explains each point and tests/test_yade.py pins it):
  every body is "on a joint", so kn = jointNormalStiffness * pi*min(r1,r2)^2 and ks = 0;
  the law's force is kn*(penetration - initD): for a bond initD = r1 + r2 - l0;
  tension break: l - l0 > FnMax/kn;  compression break: its shear criterion 0 > FsMax + Fn*tan(phi)
  with tan(phi) = -1 and FsMax = kn*d_cmax fires at l0 - l > d_cmax;
  the contact fix gives every pair without an intact bond the law's repulsion (or wall) stiffness from
  true contact (law.contact_area, law.wall_area).
Load cases (boundary.json): side walls are fixed boxes like the platens, so the same wall law and contact
fix hold; gripped spheres have every DOF blocked and are aimed by state.vel at z0 +- s(t) each step.
Servo walls (`triaxial`, boundary.json["servo"]): the same six boxes, moved by shared.ServoWalls (the servo's
one home, demcross/laws/shared.py) from each step's wall forces, every box aimed by state.vel at the position
the servo gives it for the next step; after the consolidation the platens follow servo_path.csv's travel.

Under `yade -x` this file runs as __main__ with YADE's names imported, and main() runs the crush.
Imported as a module (tests/test_drivers.py, on Debian's python3 without YADE), only the pure parts
below main() are used: reading the parameters, the stiffness tables, the output rules and writers.
"""

import math
import os
import sys
import time

# Paths are relative to the run directory, the working directory yade is started in.
INPUTS = "inputs"
RAW = "raw"

if __name__ == "__main__":
    # yade -x puts /usr/bin first on sys.path, not this file's folder: law.py and driver_files.py
    # are beside this driver in inputs/.
    sys.path.insert(0, os.path.abspath(INPUTS))

import law  # noqa: E402  demcross/laws/nowicki.py, copied beside this driver
import shared  # noqa: E402  demcross/laws/shared.py (the gauge's radial strain)
import contracts  # noqa: E402  params.json's declaration and series.csv's columns, shared with adapters/yade.py
from driver_files import read_declared, read_params, read_rows, write_break_log, write_csv, write_json, write_progress  # noqa: E402

SERIES_HEADER = contracts.YADE_SERIES_COLUMNS
# the last columns of series.csv when the load case has side walls (confined) and a mid-height gauge
SIDE_FORCE_HEADER = contracts.SIDE_FORCE_COLUMN
RADIAL_STRAIN_HEADER = contracts.RADIAL_STRAIN_COLUMN
# and, with servo walls (triaxial), after side_force_N: each pair's mean push and the distance between its planes
SERVO_HEADER = contracts.YADE_SERVO_COLUMNS
# the platens' travel k steps after the consolidation (demcross.laws.shared.platen_travel), with servo walls
SERVO_PATH = contracts.SERVO_PATH
SNAPSHOT_HEADER = ["x", "y", "z", "vx", "vy", "vz", "broken_bonds"]
# the break log's columns: the required ones of demcross/events.py, the bond's row, what it carried
BREAK_LOG_HEADER = ["step", "i", "j", "mode", "x", "y", "z", "bond", "extension_m", "normal_force_N"]
# tan(-45 deg), exactly: JCFpm's shear criterion with Fs = 0 becomes l0 - l > FsMax/kn.
TAN_COMPRESSION_BREAK = -1.0


# ----------------------------------------------------------------------------- pure parts


def read_inputs(folder, declaration=contracts.YadeNowickiParams):
    """params.json as `declaration` declares it (the law's null distances or strengths as inf), the
    specimen's spheres and bonds, the platen path."""
    params = read_declared(os.path.join(folder, "params.json"), declaration)
    particles = read_rows(os.path.join(folder, "particles.csv"))
    spheres = [{"position": (float(p["x"]), float(p["y"]), float(p["z"])), "radius": float(p["r"]),
                "velocity": (float(p["vx"]), float(p["vy"]), float(p["vz"])) if "vx" in p else None}
               for p in particles]
    bonds = [(int(b["i"]), int(b["j"]), float(b["l0"])) for b in read_rows(os.path.join(folder, "bonds.csv"))]
    # Platen faces at every step boundary, computed by demcross from the scenario's motion law.
    platen_path = [(float(p["bottom_z"]), float(p["top_z"]))
                   for p in read_rows(os.path.join(folder, "platen_path.csv"))]
    return params, spheres, bonds, platen_path


def read_gauge(folder, boundary):
    """The mid-height gauge's sphere rows (inputs/gauge.csv, demcross/loadcases/base.py), or None."""
    gauge = boundary.get("gauge")
    if not gauge:
        return None
    return [int(row["row"]) for row in read_rows(os.path.join(folder, gauge["file"]))]


def read_servo_travel(folder, boundary):
    """The platens' travel k = 0, 1, ... steps after the consolidation (inputs/servo_path.csv, the travel
    column), or None without servo walls."""
    if not boundary.get("servo"):
        return None
    return [float(row["travel_m"]) for row in read_rows(os.path.join(folder, SERVO_PATH))]


def servo_pushes(wall_forces, walls, platen_forces):
    """Each servo wall's push by name (compression positive, what shared.ServoWalls.after_forces takes):
    wall_forces, the force vector on each side wall's body; platen_forces, the bottom's and the top's."""
    pushes = {w["name"]: -w["inward"] * f[w["axis"]] for f, w in zip(wall_forces, walls)}
    pushes.update(bottom=-platen_forces[0][2], top=platen_forces[1][2])
    return pushes


def servo_row(columns):
    """series.csv's servo columns (SERVO_HEADER) from the servo's wall columns of the step."""
    return tuple(columns[name] for name in SERVO_HEADER)


def read_boundary(folder):
    """The load case's boundary.json (demcross.loadcases.base.Boundary), with, when there are grips, each
    sphere's grip (+1 top, -1 bottom, 0 free, grips.csv) and the grips' travel and speed at every step
    (grip_path.csv, from demcross.laws.shared.platen_travel). A run directory without boundary.json is a crush
    between platens."""
    path = os.path.join(folder, "boundary.json")
    if not os.path.isfile(path):
        return {"platens": True, "side_walls": [], "grips": None}, None, None
    boundary = read_params(path)
    if not boundary.get("grips"):
        return boundary, None, None
    grip = [int(row["grip"]) for row in read_rows(os.path.join(folder, boundary["grips"]["file"]))]
    grip_path = [(float(row["travel_m"]), float(row["speed_m_s"]))
                 for row in read_rows(os.path.join(folder, "grip_path.csv"))]
    return boundary, grip, grip_path


def side_wall_box(wall, half_width, half_thickness, centre):
    """(centre, half extents) of the fixed box whose working face is the side wall's plane: thick and
    wide like a platen, on the outer side of the plane (inward = +1: the wall at the low face)."""
    axis, inward = wall["axis"], wall["inward"]
    box_centre = [centre[0], centre[1], centre[2]]
    box_centre[axis] = wall["position_m"] - inward * half_thickness
    extents = [half_width, half_width, half_width]
    extents[axis] = half_thickness
    return tuple(box_centre), tuple(extents)


def side_force(wall_forces, walls):
    """The mean push of the side walls, compression positive: the spheres push a wall outward, against
    its inward normal. wall_forces: the force vector on each wall's body. NaN without side walls."""
    if not walls:
        return float("nan")
    pushes = [-w["inward"] * f[w["axis"]] for f, w in zip(wall_forces, walls)]
    return sum(pushes) / len(pushes)


def grip_faces(boundary, travel):
    """(bottom, top) faces of the grips after the given travel: each moves it away from the centre."""
    grips = boundary["grips"]
    return grips["bottom_z0"] - travel, grips["top_z0"] + travel


def joint_stiffnesses(bond_stiffness, wall_stiffness):
    """jointNormalStiffness of the sphere material and of the platen material.

    JCFpm gives a jointed pair the mean of its two materials' values times pi*min(r1,r2)^2: spheres get
    k, so a sphere pair gets k*A, and platens 2*k_w - k, so a sphere-platen pair gets k_w*pi*r^2.
    """
    return bond_stiffness, 2.0 * wall_stiffness - bond_stiffness


def bond_strengths(kn, break_tension, break_compression):
    """FnMax and FsMax of a bond of normal stiffness kn: JCFpm breaks it at l - l0 > FnMax/kn, and its
    shear criterion with tan(phi) = -1 (TAN_COMPRESSION_BREAK) at l0 - l > FsMax/kn. An infinite
    distance (never breaks) gives an infinite strength."""
    return kn * break_tension, kn * break_compression


def stiffness_tables(radius, repulsion_stiffness, wall_stiffness):
    """Per sphere: its repulsion stiffness k_r*pi*r^2 and its wall stiffness k_w*pi*r^2, N/m (the law's).

    A pair's repulsion stiffness k_r*pi*min(ri,rj)^2 is the smaller of its two spheres' values, to the
    bit (rounding is monotonic): looked up, not recomputed, in the per-pair pass.
    """
    r = [float(x) for x in radius]
    repulsion = (repulsion_stiffness * law.contact_area(r, r)).tolist() if r else []
    wall = (wall_stiffness * law.wall_area(r)).tolist() if r else []
    return repulsion, wall


def pair_stiffness(i, j, n_spheres, repulsion_k, wall_k):
    """The stiffness a pair without an intact bond should have: repulsion, or the wall law (ids from
    n_spheres on are platens)."""
    if i >= n_spheres or j >= n_spheres:
        return wall_k[j if i >= n_spheres else i]
    a, b = repulsion_k[i], repulsion_k[j]
    return a if a < b else b


def stretched_when_broken(penetration, init_d):
    """A bond the law broke was stretched apart (tension) rather than pushed together (compression)."""
    return penetration - init_d < 0.0


def is_series_step(step, every, steps):
    """A dataset row every `every` steps and at the last step."""
    return step % every == 0 or step == steps


def broken_bonds_per_particle(n_spheres, bonds, broken_rows):
    counts = [0] * n_spheres
    for row in broken_rows:
        i, j, _ = bonds[row]
        counts[i] += 1
        counts[j] += 1
    return counts


def platen_boxes(platen_faces, half_width, half_thickness, centre_xy):
    """(centre, half extents) of the bottom and the top platen box, whose working faces are the given
    heights: boxes 100 specimen sizes wide and 2 thick, so a sphere whose centre passes a face stays
    nearest to that face and is pushed out (never pulled through)."""
    bottom, top = platen_faces
    extents = (half_width, half_width, half_thickness)
    return [((centre_xy[0], centre_xy[1], face + sign * half_thickness), extents)
            for face, sign in ((bottom, -1.0), (top, 1.0))]


def write_series(folder, rows, side_walls=False, header=SERIES_HEADER, gauge=False, servo=False):
    header = header + [SIDE_FORCE_HEADER] if side_walls else header
    header = header + SERVO_HEADER if servo else header
    header = header + [RADIAL_STRAIN_HEADER] if gauge else header
    write_csv(os.path.join(folder, "series.csv"), header, rows)


def write_snapshot(folder, step, positions, velocities, broken_per_particle):
    rows = [(x[0], x[1], x[2], v[0], v[1], v[2], b) for x, v, b in zip(positions, velocities, broken_per_particle)]
    write_csv(os.path.join(folder, "snapshot_%06d.csv" % step), SNAPSHOT_HEADER, rows)


# ----------------------------------------------------------------------------- the engine side


class Crush:
    """One run in YADE: bodies, bonds, engines, and the per-step hook between forces and move."""

    series_header = SERIES_HEADER

    def __init__(self, yade, params, spheres, bonds, platen_path, boundary=None, grip=None, grip_path=None):
        self.y = yade
        self.O = yade.O
        self.p = params
        self.bonds = bonds
        self.platen_path = platen_path
        self.dt = params["dt"]
        self.steps = params["steps"]
        self.every = params["every"]
        self.snapshots = set(params["snapshots"])
        self.contact_fix = params["contact_fix"]
        self.platens = params["platens"]
        self.boundary = boundary or {"platens": True, "side_walls": [], "grips": None}
        self.walls = list(self.boundary.get("side_walls") or [])
        self.gauge = read_gauge(INPUTS, self.boundary)
        travel = read_servo_travel(INPUTS, self.boundary)
        # servo walls: where every wall is (exactly, as the reference has it) and goes next
        self.servo = None if travel is None else shared.ServoWalls(
            self.boundary["servo"], self.walls, platen_path[0][0], platen_path[0][1], travel.__getitem__)
        self.servo_columns = None
        self.servo_cpu_s = 0.0
        self.grip = grip  # per sphere +1 top, -1 bottom, 0 free; None without grips
        self.grip_path = grip_path  # (travel, speed) at steps 0..steps+1
        self.half_thickness = params["platen_half_thickness"]
        self.escape_distance = params["escape_distance"]
        self.broken_tension = 0
        self.broken_compression = 0
        self.broken_rows = set()  # bond rows broken so far
        self.break_rows = []  # the break log's rows (BREAK_LOG_HEADER), in the order the passes found them
        self.series = []
        self.progress_every = max(1, self.steps // 100)
        self.blow_up = []
        self.last_seen = [-1, -1]  # real interactions and cracks the law had counted at the last pass
        self.passes = 0
        self._materials()
        self._bodies(spheres)
        self._engines()
        self._bonds()

    def _materials(self):
        y, p = self.y, self.p
        common = dict(density=p["density"], young=1.0, poisson=0.0, frictionAngle=0.0, tensileStrength=0.0,
                      cohesion=0.0, jointShearStiffness=0.0, jointFrictionAngle=0.0, jointTensileStrength=0.0,
                      jointCohesion=0.0)
        sphere_k, platen_k = joint_stiffnesses(p["bond_stiffness"], p["wall_stiffness"])
        self.sphere_mat = self.O.materials.append(y.JCFpmMat(jointNormalStiffness=sphere_k, label="spheres", **common))
        self.platen_mat = self.O.materials.append(y.JCFpmMat(jointNormalStiffness=platen_k, label="platens", **common))

    @staticmethod
    def _on_joint(body):
        # JCFpm treats a pair as jointed when the two states carry opposite joint normals; giving every
        # body both +z and -z makes every pair jointed, which is what selects the pi*min(r)^2 stiffness.
        body.state.onJoint = True
        body.state.joint = 2
        body.state.jointNormal1 = (0.0, 0.0, 1.0)
        body.state.jointNormal2 = (0.0, 0.0, -1.0)

    def _bodies(self, spheres):
        y, O = self.y, self.O
        self.radius = []
        self.start = []
        for s in spheres:  # bodies in the specimen's order: body id == row index
            b = self._sphere(s)
            self.radius.append(s["radius"])
            self.start.append(y.Vector3(b.state.pos))
            O.bodies.append(b)
        self.n_spheres = len(self.radius)
        self._stiffness_tables()
        # Looked up once: the per-output-step loop over the spheres is the dearest part of the script.
        self.sphere_states = [O.bodies[k].state for k in range(self.n_spheres)]
        if self.gauge is not None:
            self.gauge_start = [(self.start[k][0], self.start[k][1]) for k in self.gauge]
        self.half_kick = [0.5 * self.dt / st.mass for st in self.sphere_states]
        self.half_mass = [0.5 * st.mass for st in self.sphere_states]
        self.platen_ids = []
        if self.platens:
            for centre, extents in platen_boxes(self.platen_path[0], self.p["platen_half_width"],
                                                self.half_thickness, self.p["platen_centre_xy"]):
                self.platen_ids.append(self._fixed_box(centre, extents))
        # Side walls: fixed boxes of the platens' material, never moved; the contact fix gives each
        # contact k_w*pi*r^2 from true contact, and a centre past the face is pushed back out.
        centre = self.p["platen_centre_xy"] + [self.p["specimen_centre_z"]]
        self.wall_ids = [self._fixed_box(*side_wall_box(w, self.p["platen_half_width"], self.half_thickness, centre))
                         for w in self.walls]
        self.top_grip, self.bottom_grip, self.free = [], [], list(range(self.n_spheres))
        if self.grip is not None:
            self.top_grip = [k for k, g in enumerate(self.grip) if g == 1]
            self.bottom_grip = [k for k, g in enumerate(self.grip) if g == -1]
            self.free = [k for k, g in enumerate(self.grip) if g == 0]
            self.grip_z0 = [(k, 1.0, self.start[k][2]) for k in self.top_grip] + \
                           [(k, -1.0, self.start[k][2]) for k in self.bottom_grip]
            for k, _, _ in self.grip_z0:
                # every DOF blocked: the integrator leaves state.vel as set, and moves the sphere by it
                self.sphere_states[k].blockedDOFs = "xyzXYZ"
            for k in self.top_grip + self.bottom_grip:  # a gripped sphere's motion is not kinetic energy
                self.half_mass[k] = 0.0

    def _sphere(self, s):
        """The body of one sphere of the specimen (the law's material and degrees of freedom)."""
        b = self.y.utils.sphere(s["position"], s["radius"], material=self.sphere_mat)
        self._on_joint(b)
        b.state.blockedDOFs = "XYZ"  # translations only
        if s["velocity"] is not None:
            b.state.vel = s["velocity"]
        return b

    def _stiffness_tables(self):
        self.repulsion_k, self.wall_k = stiffness_tables(self.radius, self.p["repulsion_stiffness"],
                                                         self.p["wall_stiffness"])

    def _fixed_box(self, centre, extents):
        b = self.y.utils.box(centre, extents, fixed=True, material=self.platen_mat)
        self._on_joint(b)
        return self.O.bodies.append(b)

    def _engines(self):
        y, O = self.y, self.O
        # With the contact fix the law never erases a pair (neverErase): a pair that parts keeps its
        # interaction, with no force while apart, so the only new interactions are new contacts and the
        # number of real interactions tells, at no cost, whether a step made any (see after_forces).
        self.law = y.Law2_ScGeom_JCFpmPhys_JointedCohesiveFrictionalPM(neverErase=self.contact_fix)
        O.engines = [
            y.ForceResetter(),
            y.InsertionSortCollider([y.Bo1_Sphere_Aabb(), y.Bo1_Box_Aabb()]),
            y.InteractionLoop(
                [y.Ig2_Sphere_Sphere_ScGeom(), y.Ig2_Box_Sphere_ScGeom()],
                # cohesiveTresholdIteration=0: the law never bonds a pair by itself; bonds are made below.
                [y.Ip2_JCFpmMat_JCFpmMat_JCFpmPhys(cohesiveTresholdIteration=0)],
                [self.law],
            ),
            # Between the forces and the move: every force of step n is known, positions are still x_n.
            # The command runs in YADE's __main__, where main() put this object.
            y.PyRunner(iterPeriod=1, initRun=True, command="demcross_crush.after_forces()"),
            y.NewtonIntegrator(damping=0.0, gravity=(0.0, 0.0, 0.0)),
        ]
        O.dt = self.dt

    def _bonds(self):
        p = self.p
        self.intact_bonds = {}  # (id1, id2) -> bond row, for bonds the script still believes intact
        for row, (i, j, l0) in enumerate(self.bonds):
            inter = self.y.utils.createInteraction(i, j)
            phys = inter.phys
            # The law takes the rest length from the first step it sees an interaction ("fresh"); marking
            # the bond as made before step 0 keeps the specimen's l0 instead (pre-stretched bonds included).
            inter.iterMadeReal = -1
            phys.initD = self.radius[i] + self.radius[j] - l0
            phys.isCohesive = True
            phys.FnMax, phys.FsMax = bond_strengths(phys.kn, p["break_tension"], p["break_compression"])
            phys.tanFrictionAngle = TAN_COMPRESSION_BREAK
            self.intact_bonds[(inter.id1, inter.id2)] = row
        self.n_bonds = len(self.bonds)

    # ------------------------------------------------------------------ per step
    def pass_over_unbonded_pairs(self):
        """Find the bonds the law broke, and (contact fix) repel every unbonded pair from true contact.

        The law gives a new contact initD = its first penetration (so its first force is 0 instead of
        k_r*A*overlap) and keeps l0 as the reference of a bond broken in either way (a bond broken in
        compression pushes with the bond's kA*(l0 - l)). Here the force the law applied this step is
        replaced by the paper's and the reference set to true contact, after which the law itself is exact
        for that pair. Returns the number of intact bonds and the bond rows broken in tension and in
        compression since the last pass.
        """
        O = self.O
        # Iterating O.interactions yields the real ones only; bonds are most of them, so skip them fast.
        loose = [inter for inter in O.interactions if not inter.phys.isCohesive]
        intact = O.interactions.countReal() - len(loose)
        tension_rows, compression_rows = [], []
        n, repulsion_k, wall_k = self.n_spheres, self.repulsion_k, self.wall_k
        for inter in loose:
            phys = inter.phys
            key = (inter.id1, inter.id2)
            row = self.intact_bonds.pop(key, None)
            if row is not None:  # broken since the last pass: stretched apart, or pushed together
                stretched = stretched_when_broken(inter.geom.penetrationDepth, phys.initD)
                (tension_rows if stretched else compression_rows).append(row)
            if not self.contact_fix:
                continue
            geom = inter.geom
            penetration = geom.penetrationDepth
            if phys.initD == 0.0 and row is None:
                # Fixed by an earlier pass. A new contact starts with initD = its penetration > 0 (a platen
                # contact met at exactly 0 keeps the platen material's stiffness, k_w to round-off); a bond
                # whose l0 was exactly r1 + r2 breaks with initD = 0, but it has a row.
                if penetration < 0.0:
                    self.forget_parted_pair(inter)
                continue
            wanted_kn = pair_stiffness(inter.id1, inter.id2, n, repulsion_k, wall_k)
            applied = phys.kn * (penetration - phys.initD)
            if applied < 0.0:
                applied = 0.0
            wanted = wanted_kn * penetration if penetration > 0.0 else 0.0
            delta = wanted - applied
            if delta != 0.0:
                O.forces.addF(inter.id2, geom.normal * delta)
                O.forces.addF(inter.id1, geom.normal * (-delta))
            phys.initD = 0.0
            phys.kn = wanted_kn
            if penetration < 0.0:
                self.forget_parted_pair(inter)
        return intact, tension_rows, compression_rows

    def info(self):
        """The law's and the load case's own figures for raw/yade_info.json: the servo's share of the solve
        (CPU time), with servo walls."""
        return {} if self.servo is None else {"yade_servo_cpu_s": self.servo_cpu_s}

    def summary(self):
        """What the run ends with, for the log."""
        intact = self.n_bonds - self.broken_tension - self.broken_compression
        return "%d bonds intact (%d broken in tension, %d in compression)" % (
            intact, self.broken_tension, self.broken_compression)

    def break_row(self, step, row, mode):
        """One line of the break log for bond `row`, broken at `step` (the positions now are the ones
        the law's test saw: this runs between the forces and the move)."""
        i, j, l0 = self.bonds[row]
        pi, pj = self.sphere_states[i].pos, self.sphere_states[j].pos
        extension = (pj - pi).norm() - l0
        kn = self.p["bond_stiffness"] * float(law.contact_area(self.radius[i], self.radius[j]))
        return (step, i, j, mode, 0.5 * (pi[0] + pj[0]), 0.5 * (pi[1] + pj[1]), 0.5 * (pi[2] + pj[2]), row,
                extension, kn * extension)

    def write_breaks(self):
        """raw/breaks.txt at the end of the run (a law that logs each break as it happens writes nothing here)."""
        write_break_log(os.path.join(RAW, "breaks.txt"), BREAK_LOG_HEADER, self.break_rows)

    def forget_parted_pair(self, inter):
        # neverErase keeps the interaction of a pair that parted: left alone, such pairs pile up and cost
        # geometry every step. Erasing it makes it a potential interaction again (the collider keeps it
        # while the bounds overlap), so touching again is a new contact that raises the real count.
        self.O.interactions.erase(inter.id1, inter.id2)

    def forget_bonds_broken_in_tension(self):
        # Without the contact fix the law erases a bond broken in tension; find which, so that the pair
        # meeting again later is seen as a new contact and not as a bond breaking in compression.
        O = self.O
        rows = []
        for key in list(self.intact_bonds):
            i, j = key
            inter = O.interactions[i, j] if O.interactions.has(i, j) else None
            if inter is None or not inter.isReal or not inter.phys.isCohesive:
                rows.append(self.intact_bonds.pop(key))
        return rows

    def full_step_velocities(self):
        """v(n) of every sphere and the kinetic energy with it.

        NewtonIntegrator is a leapfrog: state.vel is v(n - 1/2) here. Half a kick with this step's force
        gives v(n), the velocity velocity Verlet has at the step boundary.
        """
        out = []
        kinetic = 0.0
        force = self.O.forces.f
        half_kick, half_mass, start, escape = self.half_kick, self.half_mass, self.start, self.escape_distance
        for k, st in enumerate(self.sphere_states):
            v = st.vel + force(k) * half_kick[k]
            kinetic += half_mass[k] * v.squaredNorm()
            out.append(v)
            if not (st.pos - start[k]).maxAbsCoeff() <= escape:  # also catches NaN
                self.blew_up("sphere %d moved more than %.3g m, ten specimen sizes" % (k, escape))
        return out, kinetic

    def blew_up(self, reason):
        # sys.exit inside a PyRunner hangs YADE: stop the loop here and exit from main().
        if not self.blow_up:
            self.blow_up.append("yade: blew up at step %d: %s" % (self.O.iter, reason))
        self.O.pause()

    def platen_faces(self):
        O = self.O
        if self.grip is not None:
            return grip_faces(self.boundary, self.grip_path[min(O.iter, len(self.grip_path) - 1)][0])
        if not self.platens:
            return self.platen_path[min(O.iter, len(self.platen_path) - 1)]
        zb = O.bodies[self.platen_ids[0]].state.pos[2] + self.half_thickness
        zt = O.bodies[self.platen_ids[1]].state.pos[2] - self.half_thickness
        return (zb, zt)

    def pass_needed(self, step):
        if not self.contact_fix:  # only to find the bonds that broke, in the step they broke
            return step == 0 or self.law.nbTensCracks + self.law.nbShearCracks != self.last_seen[1]
        # Nothing erases an interaction (neverErase), so a new contact raises the count of real ones; a
        # break raises the law's crack counters (unsynchronised between threads, but a break always
        # changes them). Steps with neither need no pass: every pair already repels from true contact.
        return step == 0 or [self.O.interactions.countReal(),
                             self.law.nbTensCracks + self.law.nbShearCracks] != self.last_seen

    def after_forces(self):
        O, dt = self.O, self.dt
        step = O.iter
        if self.pass_needed(step):
            intact, tension_rows, compression_rows = self.pass_over_unbonded_pairs()
            self.passes += 1
            self.last_seen[:] = [O.interactions.countReal(), self.law.nbTensCracks + self.law.nbShearCracks]
            if (self.n_bonds - intact - self.broken_compression - len(compression_rows)
                    > self.broken_tension + len(tension_rows)):
                tension_rows += self.forget_bonds_broken_in_tension()
            self.broken_tension += len(tension_rows)
            self.broken_compression += len(compression_rows)
            self.broken_rows.update(tension_rows + compression_rows)
            for rows, mode in ((tension_rows, "tension"), (compression_rows, "compression")):
                for row in rows:
                    self.break_rows.append(self.break_row(step, row, mode))
        self.move_servo_walls()
        if step == 0:
            # Leapfrog starts from v(-1/2): half a kick back makes the run velocity Verlet's from any start.
            for k in range(self.n_spheres):
                st = O.bodies[k].state
                st.vel = st.vel - O.forces.f(k) * (0.5 * dt / st.mass)
        series_step = is_series_step(step, self.every, self.steps)
        if series_step or step in self.snapshots:
            velocities, kinetic = self.full_step_velocities()
            if not math.isfinite(kinetic):
                self.blew_up("the kinetic energy is not finite")
            if self.blow_up:
                return
            top, bottom, side = self.boundary_forces(step, velocities)
            zb, zt = self.platen_faces()
            if series_step:
                intact = self.n_bonds - self.broken_tension - self.broken_compression
                self.series.append((step, step * dt, top, bottom, self.platen_gap(zb, zt), intact,
                                    self.broken_tension, self.broken_compression, kinetic)
                                   + side + self.servo_row() + self.radial_strain())
            if step in self.snapshots:
                positions = [O.bodies[k].state.pos for k in range(self.n_spheres)]
                write_snapshot(RAW, step, positions, velocities,
                               broken_bonds_per_particle(self.n_spheres, self.bonds, self.broken_rows))
        self.aim_boundaries(step)
        if step % self.progress_every == 0:
            write_progress(os.path.join(RAW, "progress"), step)

    def servo_wall_stiffness(self):
        """Each sphere's wall stiffness k_w pi r^2 (the servo's K counts them)."""
        return self.wall_k

    def move_servo_walls(self):
        """The servo's steps 2-4 (shared.ServoWalls) from this step's wall forces, read after the contact fix
        made them the law's; aim_boundaries then aims the boxes at the walls' next positions."""
        if self.servo is None:
            return
        started = time.process_time()
        O = self.O
        states = self.sphere_states
        positions = [(st.pos[0], st.pos[1], st.pos[2]) for st in states]
        pushes = servo_pushes([O.forces.f(b) for b in self.wall_ids], self.walls,
                              [O.forces.f(b) for b in self.platen_ids])
        self.servo_columns = self.servo.after_forces(pushes, positions, self.radius, self.servo_wall_stiffness())
        self.servo_cpu_s += time.process_time() - started

    def servo_row(self):
        """The step's servo columns (SERVO_HEADER) as a tuple; empty without servo walls."""
        return () if self.servo is None else servo_row(self.servo_columns)

    def platen_gap(self, zb, zt):
        """The platen gap of the row: the boxes' faces, or with servo walls where the servo put them."""
        return zt - zb if self.servo is None else self.servo_columns["platen_gap_m"]

    def radial_strain(self):
        """The gauge's radial strain now (shared.radial_strain) as a 1-tuple; empty without a gauge."""
        if self.gauge is None:
            return ()
        states = self.sphere_states
        return (shared.radial_strain(self.gauge_start, [(states[k].pos[0], states[k].pos[1]) for k in self.gauge]),)

    def boundary_forces(self, step, velocities):
        """(top, bottom, side) forces of the step, compression positive (side: a 1-tuple with side walls,
        else empty); with grips, the gripped spheres' entries of `velocities` become the grips' speed."""
        O = self.O
        if self.grip is not None:
            # the force of the specimen on each grip: what acts on its spheres (their own bonds cancel)
            top = sum(O.forces.f(k)[2] for k in self.top_grip)
            bottom = -sum(O.forces.f(k)[2] for k in self.bottom_grip)
            speed = self.grip_path[step][1]
            for k in self.top_grip:
                velocities[k] = self.y.Vector3(0.0, 0.0, speed)
            for k in self.bottom_grip:
                velocities[k] = self.y.Vector3(0.0, 0.0, -speed)
        else:
            top = O.forces.f(self.platen_ids[1])[2] if self.platens else 0.0
            bottom = -O.forces.f(self.platen_ids[0])[2] if self.platens else 0.0
        side = (side_force([O.forces.f(b) for b in self.wall_ids], self.walls),) if self.walls else ()
        return top, bottom, side

    def aim_boundaries(self, step):
        """Fixed bodies move by state.vel * dt in NewtonIntegrator: aim each platen, and each gripped sphere
        (x and y kept), exactly at its position of the next step."""
        O, dt = self.O, self.dt
        if self.servo is not None:
            self.aim_servo_walls()
            return
        if self.platens and step < len(self.platen_path) - 1:
            zb, zt = self.platen_faces()
            next_zb, next_zt = self.platen_path[step + 1]
            O.bodies[self.platen_ids[0]].state.vel = (0.0, 0.0, (next_zb - zb) / dt)
            O.bodies[self.platen_ids[1]].state.vel = (0.0, 0.0, (next_zt - zt) / dt)
        if self.grip is not None and step < len(self.grip_path) - 1:
            travel = self.grip_path[step + 1][0]
            states = self.sphere_states
            for k, sign, z0 in self.grip_z0:
                st = states[k]
                st.vel = (0.0, 0.0, (z0 + sign * travel - st.pos[2]) / dt)


    def aim_servo_walls(self):
        """Aim every servo wall's box, by state.vel, at the wall's next position (the servo's, exact; the
        box's face rounds it to the ulp of its centre)."""
        O, dt, half = self.O, self.dt, self.half_thickness
        for wall, body in zip(self.servo.walls, self.wall_ids):
            st = O.bodies[body].state
            axis, inward = wall["axis"], wall["inward"]
            vel = [0.0, 0.0, 0.0]
            vel[axis] = (wall["position_m"] - (st.pos[axis] + inward * half)) / dt
            st.vel = tuple(vel)
        zb, zt = self.platen_faces()
        next_zb, next_zt = self.servo.z
        O.bodies[self.platen_ids[0]].state.vel = (0.0, 0.0, (next_zb - zb) / dt)
        O.bodies[self.platen_ids[1]].state.vel = (0.0, 0.0, (next_zt - zt) / dt)


# the YADE classes the paper's law needs (JCFpm), and those every law needs
JCFPM_NAMES = ("JCFpmMat", "Ig2_Sphere_Sphere_ScGeom", "Ig2_Box_Sphere_ScGeom", "Ip2_JCFpmMat_JCFpmMat_JCFpmPhys",
               "Law2_ScGeom_JCFpmPhys_JointedCohesiveFrictionalPM")
COMMON_NAMES = ("ForceResetter", "InsertionSortCollider", "Bo1_Sphere_Aabb", "Bo1_Box_Aabb", "InteractionLoop",
                "PyRunner", "NewtonIntegrator")


class YadeNames:
    """The YADE names the driver uses, imported from YADE's own modules (under `yade -x` only)."""

    def __init__(self, names=JCFPM_NAMES):
        import yade
        from yade import wrapper
        from yade.minieigenHP import Vector3

        self.O = yade.O
        self.utils = yade.utils
        self.Vector3 = Vector3
        for name in COMMON_NAMES + tuple(names):
            setattr(self, name, getattr(wrapper, name))


def main(crush_class=Crush, names=JCFPM_NAMES, read=read_inputs):
    """Run the crush with the law's Crush class (this file's, or the parallel bond's), its YADE names and
    its reader of the inputs."""
    wall_clock_start = time.perf_counter()
    params, spheres, bonds, platen_path = read(INPUTS)
    boundary, grip, grip_path = read_boundary(INPUTS)
    yade = YadeNames(names)
    crush = crush_class(yade, params, spheres, bonds, platen_path, boundary, grip, grip_path)
    # PyRunner commands are evaluated in YADE's __main__ namespace.
    import __main__

    __main__.demcross_crush = crush
    O = yade.O
    setup_s = time.perf_counter() - wall_clock_start
    solve_start, solve_cpu_start = time.perf_counter(), time.process_time()
    O.run(crush.steps + 1, True)  # steps 0..STEPS: the last move is never recorded
    solve_s, solve_cpu_s = time.perf_counter() - solve_start, time.process_time() - solve_cpu_start
    write_series(RAW, crush.series, bool(crush.walls), crush.series_header, crush.gauge is not None,
                 crush.servo is not None)
    crush.write_breaks()
    if crush.blow_up:
        print(crush.blow_up[0], file=sys.stderr)
        sys.exit(3)
    # CPU time (all threads) as well as wall time: on a shared machine the wall time says little.
    write_json(os.path.join(RAW, "yade_info.json"), {
        "yade_setup_s": setup_s, "yade_solve_s": solve_s, "yade_solve_cpu_s": solve_cpu_s,
        "threads": O.numThreads, "steps_with_a_pass": crush.passes,
        "interactions_at_end": O.interactions.countReal(), "steps_run": O.iter, **crush.info()})
    print("yade: %d steps done, %s" % (crush.steps, crush.summary()))


if __name__ == "__main__":
    main()
