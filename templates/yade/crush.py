# YADE script written by demcross from templates/yade/crush.py for scenario "$scenario_name".
# Rerun by hand from the run directory:  sh inputs/rerun.sh   (yade -n -x inputs/crush.py)
#
# The paper's law through YADE's JCFpm (JointedCohesiveFrictionalPM), as adapters/yade.py explains:
#   every body is "on a joint", so kn = jointNormalStiffness * pi*min(r1,r2)^2 and ks = 0;
#   the law's force is kn*(penetration - initD): for a bond initD = r1 + r2 - l0;
#   tension break: l - l0 > FnMax/kn;  compression break: its shear criterion 0 > FsMax + Fn*tan(phi)
#   with tan(phi) = -1 and FsMax = kn*d_cmax fires at l0 - l > d_cmax.
# Everything is read from files next to this script; the numbers below come from the scenario.

import csv
import json
import math
import os
import sys
import time

DT = $dt  # s
STEPS = $steps
EVERY = $every
SNAPSHOTS = set($snapshots)
DENSITY = $density  # kg/m^3
BOND_STIFFNESS = $bond_stiffness  # k, N/m^3
REPULSION_STIFFNESS = $repulsion_stiffness  # k_r, N/m^3
WALL_STIFFNESS = $wall_stiffness  # k_w, N/m^3
BREAK_TENSION = $break_tension  # m
BREAK_COMPRESSION = $break_compression  # m
CONTACT_FIX = $contact_fix  # True: new contacts and broken bonds repel from true contact
PLATENS = $platens
# A platen is a box 100 specimen sizes wide and 2 thick: a sphere whose centre passes the
# working face stays nearest to that face, so the box keeps pushing it out (never pulls it through).
PLATEN_HALF_WIDTH = $platen_half_width  # m
PLATEN_HALF_THICKNESS = $platen_half_thickness  # m
PLATEN_CENTRE_XY = $platen_centre_xy  # m
# A sphere farther than this from where it started means the run blew up (the reference's criterion).
ESCAPE_DISTANCE = $escape_distance  # m

# Paths are relative to the run directory, the working directory yade is started in.
HERE = "inputs"
RAW = "raw"
wall_clock_start = time.perf_counter()


def read_rows(name):
    with open(os.path.join(HERE, name), newline="") as f:
        return list(csv.DictReader(f))


particles = read_rows("particles.csv")
bonds = [(int(b["i"]), int(b["j"]), float(b["l0"])) for b in read_rows("bonds.csv")]
# Platen faces at every step boundary, computed by demcross from the scenario's motion law.
platen_path = [(float(p["bottom_z"]), float(p["top_z"])) for p in read_rows("platen_path.csv")]

sphere_mat = O.materials.append(JCFpmMat(
    density=DENSITY, young=1.0, poisson=0.0, frictionAngle=0.0, tensileStrength=0.0, cohesion=0.0,
    jointNormalStiffness=BOND_STIFFNESS, jointShearStiffness=0.0, jointFrictionAngle=0.0,
    jointTensileStrength=0.0, jointCohesion=0.0, label="spheres"))
# A sphere-platen pair gets the mean of both joint stiffnesses times pi*r^2: this makes it k_w*pi*r^2.
platen_mat = O.materials.append(JCFpmMat(
    density=DENSITY, young=1.0, poisson=0.0, frictionAngle=0.0, tensileStrength=0.0, cohesion=0.0,
    jointNormalStiffness=2.0 * WALL_STIFFNESS - BOND_STIFFNESS, jointShearStiffness=0.0,
    jointFrictionAngle=0.0, jointTensileStrength=0.0, jointCohesion=0.0, label="platens"))


def on_joint(body):
    # JCFpm treats a pair as jointed when the two states carry opposite joint normals; giving every
    # body both +z and -z makes every pair jointed, which is what selects the pi*min(r)^2 stiffness.
    body.state.onJoint = True
    body.state.joint = 2
    body.state.jointNormal1 = (0.0, 0.0, 1.0)
    body.state.jointNormal2 = (0.0, 0.0, -1.0)


radius = []
start = []
for p in particles:  # bodies in the specimen's order: body id == row index
    b = utils.sphere((float(p["x"]), float(p["y"]), float(p["z"])), float(p["r"]), material=sphere_mat)
    on_joint(b)
    b.state.blockedDOFs = "XYZ"  # translations only
    if "vx" in p:
        b.state.vel = (float(p["vx"]), float(p["vy"]), float(p["vz"]))
    radius.append(float(p["r"]))
    start.append(Vector3(b.state.pos))
    O.bodies.append(b)
n_spheres = len(radius)
# Looked up once: the per-output-step loop over the spheres is the dearest part of the script.
sphere_states = [O.bodies[k].state for k in range(n_spheres)]
half_kick = [0.5 * DT / st.mass for st in sphere_states]
half_mass = [0.5 * st.mass for st in sphere_states]

platen_ids = []
if PLATENS:
    (zb, zt) = platen_path[0]
    for face, sign in ((zb, -1.0), (zt, 1.0)):
        centre = (PLATEN_CENTRE_XY[0], PLATEN_CENTRE_XY[1], face + sign * PLATEN_HALF_THICKNESS)
        b = utils.box(centre, (PLATEN_HALF_WIDTH, PLATEN_HALF_WIDTH, PLATEN_HALF_THICKNESS), fixed=True,
                      material=platen_mat)
        on_joint(b)
        platen_ids.append(O.bodies.append(b))

# With the contact fix the law never erases a pair (neverErase): a pair that parts keeps its interaction,
# with no force while apart, so the only new interactions are new contacts and the number of real
# interactions tells, at no cost, whether a step made any (see after_forces).
law = Law2_ScGeom_JCFpmPhys_JointedCohesiveFrictionalPM(neverErase=CONTACT_FIX)
O.engines = [
    ForceResetter(),
    InsertionSortCollider([Bo1_Sphere_Aabb(), Bo1_Box_Aabb()]),
    InteractionLoop(
        [Ig2_Sphere_Sphere_ScGeom(), Ig2_Box_Sphere_ScGeom()],
        # cohesiveTresholdIteration=0: the law never bonds a pair by itself; bonds are made below.
        [Ip2_JCFpmMat_JCFpmMat_JCFpmPhys(cohesiveTresholdIteration=0)],
        [law],
    ),
    # Between the forces and the move: every force of step n is known, positions are still x_n.
    PyRunner(iterPeriod=1, initRun=True, command="after_forces()"),
    NewtonIntegrator(damping=0.0, gravity=(0.0, 0.0, 0.0)),
]
O.dt = DT

TAN_COMPRESSION_BREAK = -1.0  # tan(-45 deg), exactly: the shear criterion becomes l0 - l > FsMax/kn
intact_bonds = {}  # (id1, id2) -> bond row, for bonds the script still believes intact
for row, (i, j, l0) in enumerate(bonds):
    inter = utils.createInteraction(i, j)
    phys = inter.phys
    # The law takes the rest length from the first step it sees an interaction ("fresh"); marking the
    # bond as made before step 0 keeps the specimen's l0 instead (pre-stretched bonds included).
    inter.iterMadeReal = -1
    phys.initD = radius[i] + radius[j] - l0
    phys.isCohesive = True
    phys.FnMax = phys.kn * BREAK_TENSION
    phys.FsMax = phys.kn * BREAK_COMPRESSION
    phys.tanFrictionAngle = TAN_COMPRESSION_BREAK
    intact_bonds[(inter.id1, inter.id2)] = row
n_bonds = len(bonds)

broken_tension = 0
broken_compression = 0
broken_rows = set()  # bond rows broken so far
series = []
progress_every = max(1, STEPS // 100)


def pair_stiffness(inter):
    """The stiffness a pair without an intact bond should have: repulsion, or the wall law."""
    i, j = inter.id1, inter.id2
    if i >= n_spheres or j >= n_spheres:
        r = radius[j] if i >= n_spheres else radius[i]
        return WALL_STIFFNESS * math.pi * r * r
    r = min(radius[i], radius[j])
    return REPULSION_STIFFNESS * math.pi * r * r


def pass_over_unbonded_pairs():
    """Find the bonds the law broke, and (contact fix) repel every unbonded pair from true contact.

    The law gives a new contact initD = its first penetration (so its first force is 0 instead of
    k_r*A*overlap) and keeps l0 as the reference of a bond broken in either way (a bond broken in
    compression pushes with the bond's kA*(l0 - l)). Here the force the law applied this step is
    replaced by the paper's and the reference set to true contact, after which the law itself is exact
    for that pair. Returns the number of intact bonds and the bond rows broken in tension and in
    compression since the last pass.
    """
    # Iterating O.interactions yields the real ones only; bonds are most of them, so skip them fast.
    loose = [inter for inter in O.interactions if not inter.phys.isCohesive]
    intact = O.interactions.countReal() - len(loose)
    tension_rows, compression_rows = [], []
    for inter in loose:
        phys = inter.phys
        key = (inter.id1, inter.id2)
        row = intact_bonds.pop(key, None)
        if row is not None:  # broken since the last pass: stretched apart, or pushed together
            stretched = inter.geom.penetrationDepth - phys.initD < 0.0
            (tension_rows if stretched else compression_rows).append(row)
        if not CONTACT_FIX:
            continue
        geom = inter.geom
        penetration = geom.penetrationDepth
        if phys.initD == 0.0 and row is None:
            # Fixed by an earlier pass. A new contact starts with initD = its penetration > 0 (a platen
            # contact met at exactly 0 keeps the platen material's stiffness, k_w to round-off); a bond
            # whose l0 was exactly r1 + r2 breaks with initD = 0, but it has a row.
            if penetration < 0.0:
                forget_parted_pair(inter)
            continue
        wanted_kn = pair_stiffness(inter)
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
            forget_parted_pair(inter)
    return intact, tension_rows, compression_rows


def forget_parted_pair(inter):
    # neverErase keeps the interaction of a pair that parted: left alone, such pairs pile up and cost
    # geometry every step. Erasing it makes it a potential interaction again (the collider keeps it
    # while the bounds overlap), so touching again is a new contact that raises the real count.
    O.interactions.erase(inter.id1, inter.id2)


def forget_bonds_broken_in_tension():
    # Without the contact fix the law erases a bond broken in tension; find which, so that the pair
    # meeting again later is seen as a new contact and not as a bond breaking in compression.
    rows = []
    for key in list(intact_bonds):
        i, j = key
        inter = O.interactions[i, j] if O.interactions.has(i, j) else None
        if inter is None or not inter.isReal or not inter.phys.isCohesive:
            rows.append(intact_bonds.pop(key))
    return rows


def full_step_velocities():
    """v(n) of every sphere and the kinetic energy with it.

    NewtonIntegrator is a leapfrog: state.vel is v(n - 1/2) here. Half a kick with this step's force
    gives v(n), the velocity velocity Verlet has at the step boundary.
    """
    out = []
    kinetic = 0.0
    force = O.forces.f
    for k, st in enumerate(sphere_states):
        v = st.vel + force(k) * half_kick[k]
        kinetic += half_mass[k] * v.squaredNorm()
        out.append(v)
        if not (st.pos - start[k]).maxAbsCoeff() <= ESCAPE_DISTANCE:  # also catches NaN
            blew_up("sphere %d moved more than %.3g m, ten specimen sizes" % (k, ESCAPE_DISTANCE))
    return out, kinetic


blow_up = []


def blew_up(reason):
    # sys.exit inside a PyRunner hangs YADE: stop the loop here and exit from the main script.
    if not blow_up:
        blow_up.append("yade: blew up at step %d: %s" % (O.iter, reason))
    O.pause()


def write_snapshot(step, velocities):
    broken_per_particle = [0] * n_spheres
    for row in broken_rows:
        i, j, _ = bonds[row]
        broken_per_particle[i] += 1
        broken_per_particle[j] += 1
    path = os.path.join(RAW, "snapshot_%06d.csv" % step)
    with open(path + ".tmp", "w") as f:
        f.write("x,y,z,vx,vy,vz,broken_bonds\n")
        for k in range(n_spheres):
            x = O.bodies[k].state.pos
            v = velocities[k]
            f.write("%r,%r,%r,%r,%r,%r,%d\n" % (x[0], x[1], x[2], v[0], v[1], v[2], broken_per_particle[k]))
    os.replace(path + ".tmp", path)


def platen_faces():
    if not PLATENS:
        return platen_path[min(O.iter, len(platen_path) - 1)]
    zb = O.bodies[platen_ids[0]].state.pos[2] + PLATEN_HALF_THICKNESS
    zt = O.bodies[platen_ids[1]].state.pos[2] - PLATEN_HALF_THICKNESS
    return (zb, zt)


last_seen = [-1, -1]  # real interactions and cracks the law had counted at the last pass
passes = [0]


def pass_needed(step):
    if not CONTACT_FIX:  # only to count bonds
        return step % EVERY == 0 or step == STEPS or step in SNAPSHOTS
    # Nothing erases an interaction (neverErase), so a new contact raises the count of real ones; a
    # break raises the law's crack counters (unsynchronised between threads, but a break always
    # changes them). Steps with neither need no pass: every pair already repels from true contact.
    return step == 0 or [O.interactions.countReal(), law.nbTensCracks + law.nbShearCracks] != last_seen


def after_forces():
    global broken_tension, broken_compression
    step = O.iter
    if pass_needed(step):
        intact, tension_rows, compression_rows = pass_over_unbonded_pairs()
        passes[0] += 1
        last_seen[:] = [O.interactions.countReal(), law.nbTensCracks + law.nbShearCracks]
        if n_bonds - intact - broken_compression - len(compression_rows) > broken_tension + len(tension_rows):
            tension_rows += forget_bonds_broken_in_tension()
        broken_tension += len(tension_rows)
        broken_compression += len(compression_rows)
        broken_rows.update(tension_rows + compression_rows)
    if step == 0:
        # Leapfrog starts from v(-1/2): half a kick back makes the run velocity Verlet's from any start.
        for k in range(n_spheres):
            st = O.bodies[k].state
            st.vel = st.vel - O.forces.f(k) * (0.5 * DT / st.mass)
    if step % EVERY == 0 or step == STEPS or step in SNAPSHOTS:
        velocities, kinetic = full_step_velocities()
        if not math.isfinite(kinetic):
            blew_up("the kinetic energy is not finite")
        if blow_up:
            return
        top = O.forces.f(platen_ids[1])[2] if PLATENS else 0.0
        bottom = -O.forces.f(platen_ids[0])[2] if PLATENS else 0.0
        zb, zt = platen_faces()
        if step % EVERY == 0 or step == STEPS:
            series.append((step, step * DT, top, bottom, zt - zb, n_bonds - broken_tension - broken_compression,
                           broken_tension, broken_compression, kinetic))
        if step in SNAPSHOTS:
            write_snapshot(step, velocities)
    if PLATENS and step < len(platen_path) - 1:
        # Fixed bodies move by state.vel * dt in NewtonIntegrator: aim each platen exactly at its next face.
        zb, zt = platen_faces()
        next_zb, next_zt = platen_path[step + 1]
        O.bodies[platen_ids[0]].state.vel = (0.0, 0.0, (next_zb - zb) / DT)
        O.bodies[platen_ids[1]].state.vel = (0.0, 0.0, (next_zt - zt) / DT)
    if step % progress_every == 0:
        with open(os.path.join(RAW, "progress"), "w") as f:
            f.write(str(step))


def write_series():
    path = os.path.join(RAW, "series.csv")
    with open(path + ".tmp", "w") as f:
        f.write("step,time_s,top_force_N,bottom_force_N,platen_gap_m,bonds_intact,bonds_broken_tension,"
                "bonds_broken_compression,kinetic_energy_J\n")
        for row in series:
            f.write("%d,%r,%r,%r,%r,%d,%d,%d,%r\n" % row)
    os.replace(path + ".tmp", path)


setup_s = time.perf_counter() - wall_clock_start
solve_start, solve_cpu_start = time.perf_counter(), time.process_time()
O.run(STEPS + 1, True)  # steps 0..STEPS: the last move is never recorded
solve_s, solve_cpu_s = time.perf_counter() - solve_start, time.process_time() - solve_cpu_start
write_series()
if blow_up:
    print(blow_up[0], file=sys.stderr)
    sys.exit(3)
with open(os.path.join(RAW, "yade_info.json"), "w") as f:
    # CPU time (all threads) as well as wall time: on a shared machine the wall time says little.
    json.dump({"yade_setup_s": setup_s, "yade_solve_s": solve_s, "yade_solve_cpu_s": solve_cpu_s,
               "threads": O.numThreads, "steps_with_a_pass": passes[0],
               "interactions_at_end": O.interactions.countReal(), "steps_run": O.iter}, f)
print("yade: %d steps done, %d bonds intact (%d broken in tension, %d in compression)"
      % (STEPS, n_bonds - broken_tension - broken_compression, broken_tension, broken_compression))
