# ESyS-Particle script written by demcross from templates/esys/crush.py for scenario "$scenario_name".
# Rerun by hand from the run directory:  sh inputs/rerun.sh   (mpirun -np WORKERS+1 esysparticle inputs/crush.py)
#
# The paper's law as ESyS-Particle 2.3.5 can express it (adapters/esys.py says how and how closely):
#   bonds: NRotShortBondPrms, rest length = initial distance, one stiffness and one relative break
#     ratio per bond group, groups = radius class of the smaller sphere x rest-length bin;
#   repulsion: NRotElasticPrms (scaling off, F = K*overlap), one group per radius class of the
#     smaller sphere, selected by particle tags; an exclusion per bond group keeps it off bonded pairs;
#   platens: walls with NRotElasticWallPrms (ESyS applies pi*r*K), one group per wall and radius class.
# Particles, bonds and the platen path are read from files next to this script; the numbers below come
# from the scenario and from demcross's binning (adapters/esys.py), never computed here.

import csv
import json
import math
import os
import sys
import time
import traceback

wall_clock_start = time.perf_counter()


def fail(kind, value, tb):
    # An exception on the master would leave the workers waiting for its next command for ever: print
    # it and end this process, which makes mpirun stop the whole job with a non-zero exit code.
    traceback.print_exception(kind, value, tb)
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(3)


sys.excepthook = fail

from esys.lsm import (LsmMpi, NRotElasticPrms, NRotElasticWallPrms, NRotShortBondPrms, NRotSphere,
                      InteractionScalarFieldSaverPrms, ParticleScalarFieldSaverPrms)
from esys.lsm.geometry import TaggedIdConnection
from esys.lsm.util import BoundingBox, Vec3

WORKERS = $workers
DT = $dt  # s
STEPS = $steps  # the scenario's steps; the loop runs two more (see CALLS)
EVERY = $every  # dataset row every EVERY steps, and at the last step
OUTPUT_STEPS = $output_steps
SNAPSHOTS = $snapshots
GRID_SPACING = $grid_spacing  # m, ESyS's neighbour cell; also how far from a wall particles are listed
VERLET_DISTANCE = $verlet_distance  # m, a rebuild happens when a particle has moved half of it
DOMAIN_MIN = $domain_min  # m
DOMAIN_MAX = $domain_max  # m
PLATENS = $platens
# A wall only sees the particles listed near it at the last neighbour rebuild, and ESyS does not rebuild
# when a wall moves: the loop forces a rebuild once a wall has moved this far since the last forced one.
WALL_TRAVEL_BEFORE_REBUILD = $wall_travel_before_rebuild  # m
# After a bond breaks, ESyS 2.3.5 hands every neighbour pair of two spheres flagged by breaks to the first
# dynamic group it updates (groups go in name order), which adds them again if they are already there
# (such a pair then repels twice until the next rebuild); the list is then used up, other groups get none.
# True: an empty group named to come first takes that list, so nothing is duplicated; a broken pair joins
# its repulsion group at the next neighbour rebuild, which the Verlet distance makes come before it can
# touch again (adapters/esys.py).
SINK_BREAK_PAIRS = $sink_break_pairs

# Radius classes: (particle tag, mask matching this class only, mask matching this class and larger,
#   repulsion normalK in N/m for pairs whose smaller sphere is in the class,
#   wall normalK: ESyS multiplies it by pi*r of each sphere).
# Tags are thermometer codes (class c sets bits 0..c), so "this class or larger" is a single bit.
CLASSES = $classes
# Bond groups: (connection tag, radius class of the smaller sphere, normalK in N/m,
#   breakDistance: ESyS breaks a bond when l - l0 > breakDistance * l0).
BOND_GROUPS = $bond_groups

# ESyS's console lines go to the engine log; ours are prefixed "demcross:".
HERE = "inputs"
RAW = "raw"


def say(text):
    print("demcross: " + text)
    sys.stdout.flush()


def read_rows(name):
    with open(os.path.join(HERE, name), newline="") as f:
        return list(csv.DictReader(f))


def write_csv(name, header, rows):
    tmp = os.path.join(RAW, name + ".tmp")
    with open(tmp, "w") as f:
        f.write(",".join(header) + "\n")
        for row in rows:
            f.write(",".join(repr(v) for v in row) + "\n")
    os.replace(tmp, os.path.join(RAW, name))


particles = read_rows("esys_particles.csv")
bonds = read_rows("esys_bonds.csv")
platen_path = [(float(p["bottom_z"]), float(p["top_z"])) for p in read_rows("platen_path.csv")]

# Savers append to existing files: a rerun starts from empty ones.
for name in os.listdir(RAW):
    if name.startswith(("bonds_intact_", "kinetic_energy")):
        os.remove(os.path.join(RAW, name))

sim = LsmMpi(numWorkerProcesses=WORKERS, mpiDimList=[WORKERS, 1, 1])
sim.initNeighbourSearch(particleType="NRotSphere", gridSpacing=GRID_SPACING, verletDist=VERLET_DISTANCE)
sim.setSpatialDomain(BoundingBox(Vec3(*DOMAIN_MIN), Vec3(*DOMAIN_MAX)))
sim.setTimeStepSize(DT)
# runTimeStep is driven by the loop below; the count only has to cover it.
CALLS = STEPS + 2
sim.setNumTimeSteps(CALLS)

# One batched call: measured 70x faster than createParticle per sphere and exact in mass, where a
# geometry file would leave the mass to setParticleDensity's pi = 3.141592654 (docs/esys.md).
spheres = []
for p in particles:
    sphere = NRotSphere(id=int(p["id"]), posn=Vec3(float(p["x"]), float(p["y"]), float(p["z"])),
                        radius=float(p["r"]), mass=float(p["mass"]))
    sphere.setTag(int(p["tag"]))
    if "vx" in p:
        sphere.setVelocity(Vec3(float(p["vx"]), float(p["vy"]), float(p["vz"])))
    spheres.append(sphere)
sim.createParticles(spheres)
sim.createConnections([TaggedIdConnection(int(b["i"]), int(b["j"]), int(b["tag"])) for b in bonds])

if SINK_BREAK_PAIRS:
    # "broken..." sorts before "repulsion_..."; tag 0 with every bit masked matches no sphere.
    sim.createInteractionGroupTagged(
        NRotElasticPrms(name="broken_bond_pairs_sink", normalK=0.0, scaling=False), 0, -1, 0, -1)
for c, (tag, exact_mask, at_least_mask, repulsion_k, wall_k) in enumerate(CLASSES):
    sim.createInteractionGroupTagged(
        NRotElasticPrms(name="repulsion_%d" % c, normalK=repulsion_k, scaling=False),
        tag, exact_mask, tag, at_least_mask)
for g, (tag, c, k, ratio) in enumerate(BOND_GROUPS):
    sim.createInteractionGroup(NRotShortBondPrms(name="bond_%d" % g, normalK=k, breakDistance=ratio, tag=tag))
    sim.createExclusion("bond_%d" % g, "repulsion_%d" % c)

if PLATENS:
    sim.createWall(name="bottom", posn=Vec3(0.0, 0.0, platen_path[0][0]), normal=Vec3(0.0, 0.0, 1.0))
    sim.createWall(name="top", posn=Vec3(0.0, 0.0, platen_path[0][1]), normal=Vec3(0.0, 0.0, -1.0))
    for c, (tag, exact_mask, at_least_mask, repulsion_k, wall_k) in enumerate(CLASSES):
        for wall in ("bottom", "top"):
            sim.createInteractionGroupTagged(
                NRotElasticWallPrms(name="%s_wall_%d" % (wall, c), wallName=wall, normalK=wall_k),
                tag, exact_mask)

# Timing of ESyS's step m: its updateInteractions removes the bonds whose extension passed the break in
# step m-1, its forces use the positions of step m-1 and the walls as placed before it, then it moves
# everything to step m. So dataset step n takes positions after call n, platen forces from call n+1
# (walls placed at step n's heights) and intact bonds after call n+2.
# A saver costs a gather and a file write per group each time it saves: only at output steps.
for g in range(len(BOND_GROUPS)):
    sim.createFieldSaver(InteractionScalarFieldSaverPrms(
        interactionName="bond_%d" % g, fieldName="count", fileName=os.path.join(RAW, "bonds_intact_%d.dat" % g),
        fileFormat="SUM", beginTimeStep=2, endTimeStep=CALLS, timeStepIncr=EVERY))
    if STEPS % EVERY:
        sim.createFieldSaver(InteractionScalarFieldSaverPrms(
            interactionName="bond_%d" % g, fieldName="count",
            fileName=os.path.join(RAW, "bonds_intact_%d_last.dat" % g),
            fileFormat="SUM", beginTimeStep=CALLS, endTimeStep=CALLS, timeStepIncr=1))
for n in SNAPSHOTS:
    for g in range(len(BOND_GROUPS)):
        sim.createFieldSaver(InteractionScalarFieldSaverPrms(
            interactionName="bond_%d" % g, fieldName="count",
            fileName=os.path.join(RAW, "bonds_intact_snapshot_%06d_%d.dat" % (n, g)),
            fileFormat="RAW_WITH_ID", beginTimeStep=n + 2, endTimeStep=n + 2, timeStepIncr=1))


# Kinetic energy after call n (= step n, the saver's own step 0 is the initial state). The SUM saver
# writes 6 significant digits; gathering the particle table instead cost 10x more per output step.
sim.createFieldSaver(ParticleScalarFieldSaverPrms(
    fieldName="e_kin", fileName=os.path.join(RAW, "kinetic_energy.dat"), fileFormat="SUM",
    beginTimeStep=0, endTimeStep=STEPS, timeStepIncr=EVERY))
if STEPS % EVERY:
    sim.createFieldSaver(ParticleScalarFieldSaverPrms(
        fieldName="e_kin", fileName=os.path.join(RAW, "kinetic_energy_last.dat"), fileFormat="SUM",
        beginTimeStep=STEPS, endTimeStep=STEPS, timeStepIncr=1))


def snapshot(n):
    """Positions and velocities after call n (= step n), at full precision."""
    rows = []
    for p in sim.getParticleList():
        x, v = p.getPosn(), p.getVelocity()
        rows.append((p.getId(), x[0], x[1], x[2], v[0], v[1], v[2]))
    rows.sort()
    write_csv("snapshot_%06d.csv" % n, ["id", "x", "y", "z", "vx", "vy", "vz"], rows)


output = set(OUTPUT_STEPS)
forces = []
wall_z = list(platen_path[0])
travel_since_rebuild = 0.0
# Truncating a file took 4-8 ms on the project's machine: progress is written at most twice a second.
last_progress = 0.0
setup_s = time.perf_counter() - wall_clock_start
say("set up %d particles, %d bonds, %d bond groups, %d radius classes in %.3f s"
    % (len(particles), len(bonds), len(BOND_GROUPS), len(CLASSES), setup_s))
if 0 in SNAPSHOTS:
    snapshot(0)
solve_start = time.perf_counter()
for call in range(1, CALLS + 1):
    if PLATENS and call >= 2:
        # Call `call` computes the forces of step call-1: the walls go to that step's heights.
        target = platen_path[call - 1]
        moves = [target[0] - wall_z[0], target[1] - wall_z[1]]
        sim.moveWallBy("bottom", Vec3(0.0, 0.0, moves[0]))
        sim.moveWallBy("top", Vec3(0.0, 0.0, moves[1]))
        wall_z = [wall_z[0] + moves[0], wall_z[1] + moves[1]]
        travel_since_rebuild += max(abs(moves[0]), abs(moves[1]))
    if travel_since_rebuild > WALL_TRAVEL_BEFORE_REBUILD:
        # Moving no particle (tag 0 is no particle's) still makes ESyS rebuild its neighbour table.
        sim.moveTaggedParticlesBy(0, Vec3(0.0, 0.0, 0.0))
        travel_since_rebuild = 0.0
    sim.runTimeStep()
    step = call - 1
    if step in output:
        if PLATENS:
            top, bottom = sim.getWallForce("top"), sim.getWallForce("bottom")
            forces.append((step, top[2], bottom[2], wall_z[1], wall_z[0]))
        else:
            forces.append((step, 0.0, 0.0, wall_z[1], wall_z[0]))
    if call in SNAPSHOTS:
        snapshot(call)
    if time.perf_counter() - last_progress > 0.5:
        last_progress = time.perf_counter()
        with open(os.path.join(RAW, "progress"), "w") as f:
            f.write(str(min(call, STEPS)))
solve_s = time.perf_counter() - solve_start



def worker_cpu_seconds():
    """CPU time of the ESyS workers (mpirun's other children): a cost measure the machine's load hardly
    changes, where wall time does. None where /proc does not tell."""
    try:
        parent = os.getppid()
        with open("/proc/%d/task/%d/children" % (parent, parent)) as f:
            pids = [int(p) for p in f.read().split() if int(p) != os.getpid()]
        total = 0.0
        for pid in pids:
            with open("/proc/%d/stat" % pid) as f:
                fields = f.read().rsplit(")", 1)[1].split()
            total += (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
        return total if pids else None
    except (OSError, ValueError):
        return None


write_csv("platen_forces.csv", ["step", "top_wall_fz", "bottom_wall_fz", "top_wall_z", "bottom_wall_z"], forces)
with open(os.path.join(RAW, "esys_info.json"), "w") as f:
    json.dump({"esys_setup_s": setup_s, "esys_solve_s": solve_s, "esys_worker_cpu_s": worker_cpu_seconds(),
               "esys_calls": CALLS,
               "particles_at_end": sim.getNumParticles(), "particles_at_start": len(particles)}, f, indent=2)
say("%d time steps in %.3f s" % (CALLS, solve_s))
# A runTimeStep loop ends with exit(); run() followed by exit() would hang.
sim.exit()
