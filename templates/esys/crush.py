"""demcross's ESyS-Particle driver: the paper's cube crush as ESyS-Particle 2.3.5 can express it.

A static file: the adapter (adapters/esys.py) copies it unchanged into the run's inputs/, with
driver_files.py, contracts.py (and demcross's law.py) beside it, and everything it runs comes from data files
there: params.json (numbers, flags, the radius classes and bond groups of adapters/esys.py's binning rule;
read through its declaration, contracts.EsysNowickiParams),
esys_particles.csv (with each sphere's mass and class tag), esys_bonds.csv (with each bond's group tag)
and platen_path.csv. Rerun by hand from the run directory: sh inputs/rerun.sh
(mpirun -np WORKERS+1 esysparticle inputs/crush.py).

The law as ESyS can express it (adapters/esys.py says how and how closely):
  bonds: NRotShortBondPrms, rest length = initial distance, one stiffness and one relative break
    ratio per bond group, groups = radius class of the smaller sphere x rest-length bin;
  repulsion: NRotElasticPrms (scaling off, F = K*overlap), one group per radius class of the
    smaller sphere, selected by particle tags; an exclusion per bond group keeps it off bonded pairs;
  platens: walls with NRotElasticWallPrms (ESyS applies pi*r*K), one group per wall and radius class;
  side walls (confined, boundary.json): four more fixed walls, grouped alike;
  servo walls (triaxial, boundary.json["servo"]): the same four and the platens, moved before every call by
    shared.ServoWalls (the servo's one home, demcross/laws/shared.py) from the last call's getWallForce, the
    spheres' positions that call's forces saw and each sphere's wall stiffness as ESyS applies it
    (esys_particles.csv wall_k, the emulation's numbers); after the consolidation the platens follow
    servo_path.csv's travel;
  grips (tension): the gripped spheres are non-dynamic (the integrator leaves them where they are) and
    moveTaggedParticlesBy puts them, before each step, at the grip's height for that step; their tags
    carry a grip bit, and a tagged force saver sums the specimen's force on each grip.
Every value comes from demcross's binning, never computed here.

Run by esysparticle, this file is __main__ and main() runs the crush on the master. Imported as a
module (tests/test_drivers.py, on Debian's python3 without ESyS), only the pure parts below main()
are used: reading the parameters, the saver and wall schedules, the writers.
"""

import json
import os
import sys
import time
import traceback

# Paths are relative to the run directory, the working directory mpirun is started in. esysparticle
# puts this file's folder (inputs/) first on sys.path, so driver_files.py beside it imports.
INPUTS = "inputs"
RAW = "raw"


def fail(kind, value, tb):
    # An exception on the master would leave the workers waiting for its next command for ever: print
    # it and end this process, which makes mpirun stop the whole job with a non-zero exit code.
    traceback.print_exception(kind, value, tb)
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(3)


if __name__ == "__main__":
    sys.excepthook = fail

import contracts  # noqa: E402  params.json's declaration, shared with adapters/esys.py
from driver_files import read_declared, read_rows, write_break_log, write_csv, write_json, write_progress  # noqa: E402
import shared  # noqa: E402  demcross/laws/shared.py, beside this driver (the gauge's radial strain)

FORCES_HEADER = ["step", "top_wall_fz", "bottom_wall_fz", "top_wall_z", "bottom_wall_z"]
# raw/servo_walls.csv with servo walls (triaxial): the servo's wall columns of each output step
SERVO_HEADER = ["step", "side_force_x_N", "side_force_y_N", "side_gap_x_m", "side_gap_y_m"]
SERVO_PATH = contracts.SERVO_PATH
SNAPSHOT_HEADER = ["id", "x", "y", "z", "vx", "vy", "vz"]
# Savers append to existing files: a rerun starts from empty ones.
APPENDING_SAVERS = ("bonds_intact_", "kinetic_energy", "rotational_kinetic_energy", "grip_force_", "break_check_")
# Truncating a file took 4-8 ms on the project's machine: progress is written at most twice a second.
PROGRESS_INTERVAL_S = 0.5


# ----------------------------------------------------------------------------- pure parts


def read_inputs(folder):
    """params.json as contracts.EsysNowickiParams declares it (null break ratios as inf), the spheres, the
    bonds and the platen path."""
    params = read_declared(os.path.join(folder, "params.json"), contracts.EsysNowickiParams)
    particles = [{"id": int(p["id"]), "position": (float(p["x"]), float(p["y"]), float(p["z"])),
                  "radius": float(p["r"]), "mass": float(p["mass"]), "tag": int(p["tag"]),
                  "velocity": (float(p["vx"]), float(p["vy"]), float(p["vz"])) if "vx" in p else None}
                 for p in read_rows(os.path.join(folder, "esys_particles.csv"))]
    bonds = [(int(b["i"]), int(b["j"]), int(b["tag"])) for b in read_rows(os.path.join(folder, "esys_bonds.csv"))]
    platen_path = [(float(p["bottom_z"]), float(p["top_z"]))
                   for p in read_rows(os.path.join(folder, "platen_path.csv"))]
    return params, particles, bonds, platen_path


def read_gauge(folder, boundary):
    """The mid-height gauge's sphere rows (= ESyS ids; inputs/gauge.csv, demcross/loadcases/base.py), or None."""
    gauge = boundary.get("gauge")
    if not gauge:
        return None
    return [int(row["row"]) for row in read_rows(os.path.join(folder, gauge["file"]))]


def gauge_strain(sim, gauge, start):
    """The gauge's radial strain (shared.radial_strain) at the positions the next call's forces see."""
    return shared.radial_strain(start, [(x[0], x[1]) for x in (sim.getParticlePosn(k) for k in gauge)])


def read_boundary(folder):
    """boundary.json (demcross/loadcases/base.py): the side walls; with grips, grip_path.csv (the grips'
    faces at each step) and the distinct particle tags of each grip (params.json)."""
    with open(os.path.join(folder, "boundary.json")) as f:
        boundary = json.load(f)
    path = None
    if boundary.get("grips"):
        path = [(float(p["bottom_z"]), float(p["top_z"])) for p in read_rows(os.path.join(folder, "grip_path.csv"))]
    return boundary, path


def read_servo(folder, boundary):
    """With servo walls: the platens' travel k = 0, 1, ... steps after the consolidation (servo_path.csv) and
    each sphere's wall stiffness in id order (esys_particles.csv wall_k); None without."""
    if not boundary.get("servo"):
        return None
    travel = [float(row["travel_m"]) for row in read_rows(os.path.join(folder, SERVO_PATH))]
    rows = sorted(read_rows(os.path.join(folder, "esys_particles.csv")), key=lambda p: int(p["id"]))
    return travel, [float(p["wall_k"]) for p in rows], [float(p["r"]) for p in rows]


def servo_pushes(wall_forces, walls, bottom_force, top_force):
    """Each servo wall's push by name, compression positive (shared.ServoWalls.after_forces): wall_forces,
    getWallForce of each side wall; bottom_force, top_force, the platens' (forces on the spheres)."""
    pushes = {w["name"]: side_wall_push(w, f) for f, w in zip(wall_forces, walls)}
    pushes.update(bottom=bottom_force[2], top=-top_force[2])
    return pushes


class ServoMoves:
    """Where ESyS has each servo wall (the sum of the moves it was given) and the moves that put it where
    shared.ServoWalls wants it next."""

    def __init__(self, servo):
        self.at = {name: position for name, _, position in servo_targets_with_axes(servo)}

    def moves(self, servo):
        """(name, axis, displacement) of every wall toward the servo's next positions; the ESyS positions
        are advanced by them."""
        out = []
        for name, axis, target in servo_targets_with_axes(servo):
            move = target - self.at[name]
            self.at[name] += move
            out.append((name, axis, move))
        return out


def servo_targets_with_axes(servo):
    """(name, axis, position) of every servo wall: the side walls' planes and the platens' heights."""
    return ([(w["name"], w["axis"], w["position_m"]) for w in servo.walls]
            + [("bottom", 2, servo.z[0]), ("top", 2, servo.z[1])])


def side_wall_geometry(wall):
    """(position, inward normal) of a side wall of boundary.json: a plane normal to x or y."""
    posn, normal = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]
    posn[wall["axis"]] = wall["position_m"]
    normal[wall["axis"]] = float(wall["inward"])
    return tuple(posn), tuple(normal)


def side_wall_groups(params, walls):
    """NRotElasticWallPrms arguments and tag selection per side wall and radius class, as the platens'."""
    return [(dict(name="%s_wall_%d" % (w["name"], c), wallName=w["name"], normalK=cls["wall_k"]),
             (cls["tag"], cls["exact_mask"]))
            for c, cls in enumerate(params["classes"]) for w in walls]


def side_wall_push(wall, force):
    """A side wall's force on the spheres (getWallForce) as compression positive."""
    return wall["inward"] * force[wall["axis"]]


def grip_force_savers(grips, steps, every, raw=RAW):
    """TaggedParticleVectorFieldSaverPrms arguments: the summed force on each grip's spheres. Saver step
    T holds the forces of call T, computed at step T-1's positions: dataset step n is saver step n+1."""
    last = steps + 1
    out = []
    for name in ("top", "bottom"):
        bit = grips["%s_bit" % name]
        out.append(dict(fieldName="force", fileName=os.path.join(raw, "grip_force_%s.dat" % name),
                        fileFormat="SUM", beginTimeStep=1, endTimeStep=last, timeStepIncr=every, tag=bit, mask=bit))
        if steps % every:
            out.append(dict(fieldName="force", fileName=os.path.join(raw, "grip_force_%s_last.dat" % name),
                            fileFormat="SUM", beginTimeStep=last, endTimeStep=last, timeStepIncr=1, tag=bit,
                            mask=bit))
    return out


def repulsion_groups(params):
    """NRotElasticPrms arguments and tag selection (tag1, mask1, tag2, mask2) of each repulsion group.

    After a bond breaks, ESyS 2.3.5 hands every neighbour pair of two spheres flagged by breaks to the
    first dynamic group it updates (groups go in name order), which adds them again if they are already
    there (such a pair then repels twice until the next rebuild); the list is then used up, other groups
    get none. sink_break_pairs: an empty group named to come first takes that list, so nothing is
    duplicated; a broken pair joins its repulsion group at the next neighbour rebuild, which the Verlet
    distance makes come before it can touch again (adapters/esys.py).
    Radius classes: tags are thermometer codes (class c sets bits 0..c), so "this class or larger" is a
    single bit; a pair repels with the class of its smaller sphere.
    """
    out = []
    if params["sink_break_pairs"]:
        # "broken..." sorts before "repulsion_..."; tag 0 with every bit masked matches no sphere.
        out.append((dict(name="broken_bond_pairs_sink", normalK=0.0, scaling=False), (0, -1, 0, -1)))
    for c, cls in enumerate(params["classes"]):
        out.append((dict(name="repulsion_%d" % c, normalK=cls["repulsion_k"], scaling=False),
                    (cls["tag"], cls["exact_mask"], cls["tag"], cls["at_least_mask"])))
    return out


def bond_groups(params):
    """NRotShortBondPrms arguments of each bond group (ESyS breaks a bond when l - l0 > breakDistance *
    l0), and the repulsion group its bonds keep off their pairs while they hold."""
    return [(dict(name="bond_%d" % g, normalK=group["normal_k"], breakDistance=group["break_ratio"], tag=group["tag"]),
             "repulsion_%d" % group["radius_class"])
            for g, group in enumerate(params["bond_groups"])]


def wall_groups(params):
    """NRotElasticWallPrms arguments and tag selection (tag, mask) per wall and radius class; ESyS
    multiplies normalK by pi*r of each sphere."""
    return [(dict(name="%s_wall_%d" % (wall, c), wallName=wall, normalK=cls["wall_k"]), (cls["tag"], cls["exact_mask"]))
            for c, cls in enumerate(params["classes"]) for wall in ("bottom", "top")]


def calls(steps):
    """runTimeStep calls: dataset step n takes positions after call n, platen forces from call n+1 and
    intact bonds after call n+2 (the timing of ESyS's step, adapters/esys.py)."""
    return steps + 2


def stale_saver_files(names):
    return [name for name in names if name.startswith(APPENDING_SAVERS)]


def bond_count_savers(n_groups, steps, every, snapshots, raw=RAW):
    """InteractionScalarFieldSaverPrms arguments for the intact-bond counts: a SUM per group every
    `every` steps (and one at the last step), and the intact pairs at each snapshot.

    A saver costs a gather and a file write per group each time it saves: only at output steps.
    """
    last = calls(steps)
    out = []
    for g in range(n_groups):
        out.append(dict(interactionName="bond_%d" % g, fieldName="count", fileFormat="SUM",
                        fileName=os.path.join(raw, "bonds_intact_%d.dat" % g),
                        beginTimeStep=2, endTimeStep=last, timeStepIncr=every))
        if steps % every:
            out.append(dict(interactionName="bond_%d" % g, fieldName="count", fileFormat="SUM",
                            fileName=os.path.join(raw, "bonds_intact_%d_last.dat" % g),
                            beginTimeStep=last, endTimeStep=last, timeStepIncr=1))
    for n in snapshots:
        for g in range(n_groups):
            out.append(dict(interactionName="bond_%d" % g, fieldName="count", fileFormat="RAW_WITH_ID",
                            fileName=os.path.join(raw, "bonds_intact_snapshot_%06d_%d.dat" % (n, g)),
                            beginTimeStep=n + 2, endTimeStep=n + 2, timeStepIncr=1))
    return out


def kinetic_energy_savers(steps, every, raw=RAW, free_mask=None, field="e_kin", stem="kinetic_energy"):
    """ParticleScalarFieldSaverPrms arguments for the kinetic energy after call n (= step n; the saver's
    own step 0 is the initial state). The SUM saver writes 6 significant digits; gathering the
    particle table instead cost 10x more per output step. free_mask (grips): only the spheres with
    none of these tag bits (TaggedParticleScalarFieldSaverPrms)."""
    tagged = {} if free_mask is None else dict(tag=0, mask=free_mask)
    out = [dict(fieldName=field, fileName=os.path.join(raw, stem + ".dat"), fileFormat="SUM",
                beginTimeStep=0, endTimeStep=steps, timeStepIncr=every, **tagged)]
    if steps % every:
        out.append(dict(fieldName=field, fileName=os.path.join(raw, stem + "_last.dat"), fileFormat="SUM",
                        beginTimeStep=steps, endTimeStep=steps, timeStepIncr=1, **tagged))
    return out


# the break log's columns (demcross/events.py): the required ones, then the extension ESyS's strain gives
BREAK_LOG_HEADER = ["step", "i", "j", "mode", "x", "y", "z", "extension_m"]


def break_check_calls(steps, every, exact):
    """The calls after which the driver looks for broken bonds: every call from 2 on (exact: a bond that
    step n's positions break is gone after call n+2, so each break is found at its step), or else the
    calls of the output steps (a break is then known to the output step that first lacks it)."""
    last = calls(steps)
    if exact:
        return list(range(2, last + 1))
    return sorted(set(range(2, last + 1, every)) | {last})


def break_check_savers(n_groups, steps, every, exact, raw=RAW):
    """InteractionScalarFieldSaverPrms arguments of the bond lists the driver reads for broken bonds: each
    group's intact bonds with their strain (RAW_WITH_ID: id1 id2 position strain, one line per bond), at
    the calls of break_check_calls, and the file each call's save goes to per group ({call: [paths]}).
    ESyS names the k-th save of a saver NAME.k.dat."""
    checks = break_check_calls(steps, every, exact)
    regular = checks if exact else [c for c in checks if (c - 2) % every == 0]
    incr = 1 if exact else every
    savers, files = [], {}
    for g in range(n_groups):
        name = os.path.join(raw, "break_check_%d" % g)
        savers.append(dict(interactionName="bond_%d" % g, fieldName="strain", fileFormat="RAW_WITH_ID",
                           fileName=name, beginTimeStep=2, endTimeStep=regular[-1], timeStepIncr=incr))
        for k, call in enumerate(regular):
            files.setdefault(call, []).append("%s.%d.dat" % (name, k))
        for call in checks:
            if call not in regular:  # the last call, off the output schedule
                savers.append(dict(interactionName="bond_%d" % g, fieldName="strain", fileFormat="RAW_WITH_ID",
                                   fileName=name + "_last", beginTimeStep=call, endTimeStep=call, timeStepIncr=1))
                files.setdefault(call, []).append("%s_last.0.dat" % name)
    return savers, files


def read_bond_list(path):
    """{(smaller id, larger id): strain} of a RAW_WITH_ID bond list."""
    out = {}
    with open(path) as f:
        for line in f:
            words = line.split()
            if words:
                a, b = int(words[0]), int(words[1])
                out[(a, b) if a < b else (b, a)] = float(words[-1])
    return out


class BreakWatch:
    """Finds the bonds ESyS broke from its bond lists, without parsing a list that did not change.

    ESyS 2.3.5 removes a broken bond silently (CBondedInteraction::broken() only flags the two particles),
    its Python API lists no bonds (getBondGroupIdPairs is not bound) and savers run on a schedule fixed
    before the run: so each group's list is saved at every check (break_check_savers) and read here right
    after the call; a group whose list has as many lines as before lost nothing. A bond missing from the
    list saved after call c broke at step c-2 (on the positions after call c-2). Its strain at the break
    is in the list saved after call c-1, which is kept until the next check for that reason.
    """

    def __init__(self, bonds, files, exact):
        self.files = files  # {call: [path per group]}
        self.exact = exact
        self.known = {}  # group -> {pair: None}: the bonds the driver believes intact
        for i, j, tag in bonds:
            self.known.setdefault(tag, {})[(i, j) if i < j else (j, i)] = None
        self.lines = {g: len(pairs) for g, pairs in self.known.items()}
        self.previous = {}  # group -> the path of its last list, kept for the strains
        self.rows = []

    def check(self, call, position, l0_of):
        """After call `call`: the bonds that vanished, logged with the midpoint of position(id) (the
        positions after this call) and, when the previous list is the previous call's, the extension
        -strain * l0 that ESyS's break test saw (6 significant digits: ESyS writes its savers so)."""
        step = call - 2
        for g, path in enumerate(self.files.get(call, [])):
            with open(path, "rb") as f:
                lines = f.read().count(b"\n")
            if lines != self.lines.get(g, 0):
                now = read_bond_list(path)
                gone = sorted(set(self.known.get(g, {})) - set(now))
                strains = read_bond_list(self.previous[g]) if self.exact and g in self.previous else {}
                for a, b in gone:
                    pa, pb = position(a), position(b)
                    strain = strains.get((a, b))
                    extension = -strain * l0_of[(a, b)] if strain is not None else float("nan")
                    self.rows.append((step, a, b, "tension", 0.5 * (pa[0] + pb[0]), 0.5 * (pa[1] + pb[1]),
                                      0.5 * (pa[2] + pb[2]), extension))
                self.known[g] = dict.fromkeys(now)
                self.lines[g] = lines
            old = self.previous.get(g)
            if old is not None and old != path:
                os.remove(old)
            self.previous[g] = path

    def finish(self):
        for path in self.previous.values():
            if os.path.exists(path):
                os.remove(path)


class WallSchedule:
    """Where the walls go before each call, and when ESyS must rebuild its neighbour table for them.

    Call `call` computes the forces of step call-1: the walls go to that step's heights (platen_path
    row call-1). A wall only sees the particles listed near it at the last neighbour rebuild, and ESyS
    does not rebuild when a wall moves: a rebuild is due once a wall has moved `travel_before_rebuild`
    since the last forced one.
    """

    def __init__(self, platen_path, travel_before_rebuild):
        self.platen_path = platen_path
        self.travel_before_rebuild = travel_before_rebuild
        self.wall_z = list(platen_path[0])
        self.travel_since_rebuild = 0.0

    def moves(self, call):
        """(bottom, top) displacement before call `call`; (0, 0) for the first call."""
        if call < 2:
            return (0.0, 0.0)
        target = self.platen_path[call - 1]
        moves = [target[0] - self.wall_z[0], target[1] - self.wall_z[1]]
        self.wall_z = [self.wall_z[0] + moves[0], self.wall_z[1] + moves[1]]
        self.travel_since_rebuild += max(abs(moves[0]), abs(moves[1]))
        return tuple(moves)

    def rebuild_due(self):
        if self.travel_since_rebuild > self.travel_before_rebuild:
            self.travel_since_rebuild = 0.0
            return True
        return False


def snapshot_rows(particles):
    """(id, x, y, z, vx, vy, vz) per particle, in id order, from (id, position, velocity) triples."""
    return sorted((i, x[0], x[1], x[2], v[0], v[1], v[2]) for i, x, v in particles)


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


def say(text):
    # ESyS's console lines go to the engine log; ours are prefixed "demcross:".
    print("demcross: " + text)
    sys.stdout.flush()


# ----------------------------------------------------------------------------- the engine side


def build(esys, params, particles, bonds, platen_path, boundary):
    """The ESyS simulation with its particles, bonds, interaction groups, walls and savers."""
    lsm, Vec3 = esys.lsm, esys.lsm.util.Vec3
    workers = params["workers"]
    sim = lsm.LsmMpi(numWorkerProcesses=workers, mpiDimList=[workers, 1, 1])
    sim.initNeighbourSearch(particleType="NRotSphere", gridSpacing=params["grid_spacing"],
                            verletDist=params["verlet_distance"])
    sim.setSpatialDomain(esys.lsm.util.BoundingBox(Vec3(*params["domain_min"]), Vec3(*params["domain_max"])))
    sim.setTimeStepSize(params["dt"])
    # runTimeStep is driven by the loop in main(); the count only has to cover it.
    sim.setNumTimeSteps(calls(params["steps"]))

    # One batched call: measured 70x faster than createParticle per sphere and exact in mass, where a
    # geometry file would leave the mass to setParticleDensity's pi = 3.141592654 (docs/esys.md).
    spheres = []
    for p in particles:
        sphere = lsm.NRotSphere(id=p["id"], posn=Vec3(*p["position"]), radius=p["radius"], mass=p["mass"])
        sphere.setTag(p["tag"])
        if p["velocity"] is not None:
            sphere.setVelocity(Vec3(*p["velocity"]))
        spheres.append(sphere)
    sim.createParticles(spheres)
    sim.createConnections([esys.lsm.geometry.TaggedIdConnection(i, j, tag) for i, j, tag in bonds])

    for prms, tags in repulsion_groups(params):
        sim.createInteractionGroupTagged(lsm.NRotElasticPrms(**prms), *tags)
    for prms, excluded in bond_groups(params):
        sim.createInteractionGroup(lsm.NRotShortBondPrms(**prms))
        sim.createExclusion(prms["name"], excluded)
    if params["platens"]:
        sim.createWall(name="bottom", posn=Vec3(0.0, 0.0, platen_path[0][0]), normal=Vec3(0.0, 0.0, 1.0))
        sim.createWall(name="top", posn=Vec3(0.0, 0.0, platen_path[0][1]), normal=Vec3(0.0, 0.0, -1.0))
        for prms, tags in wall_groups(params):
            sim.createInteractionGroupTagged(lsm.NRotElasticWallPrms(**prms), *tags)
    walls = boundary["side_walls"]
    for wall in walls:
        posn, normal = side_wall_geometry(wall)
        sim.createWall(name=wall["name"], posn=Vec3(*posn), normal=Vec3(*normal))
    for prms, tags in side_wall_groups(params, walls):
        sim.createInteractionGroupTagged(lsm.NRotElasticWallPrms(**prms), *tags)
    grips = params["grips"]
    if grips:
        # measured (docs/esys.md): a non-dynamic sphere stays where it is through runTimeStep, whatever
        # its velocity, and moveTaggedParticlesBy (exact tag match) moves it by exactly the displacement
        for tag in grips["top_tags"] + grips["bottom_tags"]:
            sim.setParticleNonDynamic(tag)
        for saver in grip_force_savers(grips, params["steps"], params["every"]):
            sim.createFieldSaver(lsm.TaggedParticleVectorFieldSaverPrms(**saver))

    for saver in bond_count_savers(len(params["bond_groups"]), params["steps"], params["every"], params["snapshots"]):
        sim.createFieldSaver(lsm.InteractionScalarFieldSaverPrms(**saver))
    savers, _ = break_check_savers(len(params["bond_groups"]), params["steps"], params["every"],
                                   params["break_steps_exact"])
    for saver in savers:
        sim.createFieldSaver(lsm.InteractionScalarFieldSaverPrms(**saver))
    free_mask = (grips["top_bit"] | grips["bottom_bit"]) if grips else None
    for saver in kinetic_energy_savers(params["steps"], params["every"], free_mask=free_mask):
        sim.createFieldSaver((lsm.TaggedParticleScalarFieldSaverPrms if grips else lsm.ParticleScalarFieldSaverPrms)(**saver))
    return sim


def snapshot(sim, n):
    """Positions and velocities after call n (= step n), at full precision."""
    rows = snapshot_rows((p.getId(), p.getPosn(), p.getVelocity()) for p in sim.getParticleList())
    write_csv(os.path.join(RAW, "snapshot_%06d.csv" % n), SNAPSHOT_HEADER, rows)


def main(read=read_inputs, make=None, take_snapshot=None):
    """Run the crush: the law's reader of the inputs, builder of the simulation and snapshot writer
    (this file's for the paper's law, templates/esys/parallel_bond.py's for the parallel bond)."""
    wall_clock_start = time.perf_counter()
    import esys.lsm
    import esys.lsm.geometry
    import esys.lsm.util

    make = make or build
    snapshot = take_snapshot or globals()["snapshot"]
    params, particles, bonds, platen_path = read(INPUTS)
    boundary, grip_path = read_boundary(INPUTS)
    for name in stale_saver_files(os.listdir(RAW)):
        os.remove(os.path.join(RAW, name))
    sim = make(esys, params, particles, bonds, platen_path, boundary)
    side_walls, grips = boundary["side_walls"], params["grips"]
    side_forces = []
    servo_inputs = read_servo(INPUTS, boundary)
    servo = servo_at = None
    servo_rows = []
    servo_s = 0.0  # wall time of the servo's part of the loop (the positions' gather and the wall moves)
    if servo_inputs is not None:
        travel, servo_wall_k, radii = servo_inputs
        servo = shared.ServoWalls(boundary["servo"], side_walls, platen_path[0][0], platen_path[0][1],
                                  travel.__getitem__)
        servo_at = ServoMoves(servo)
    gauge = read_gauge(INPUTS, boundary)
    gauge_start = None if gauge is None else [particles[k]["position"][:2] for k in gauge]
    radial = []
    # the grips follow their path as the walls do theirs (call m: step m-1's heights); moving particles
    # makes ESyS rebuild its neighbour table, so no forced rebuild is needed for them
    grip_schedule = WallSchedule(grip_path, float("inf")) if grips else None
    Vec3 = esys.lsm.util.Vec3
    # the parallel-bond driver's params have no break_steps_exact: it saves no bond lists, logs no breaks (yet)
    logs_breaks = "break_steps_exact" in params
    _, check_files = break_check_savers(len(params["bond_groups"]), params["steps"], params["every"],
                                        params["break_steps_exact"]) if logs_breaks else (None, {})
    watch = BreakWatch(bonds if logs_breaks else [], check_files, logs_breaks and params["break_steps_exact"])
    l0_of = {}
    for i, j, _ in (bonds if logs_breaks else []):
        a, b = particles[i]["position"], particles[j]["position"]
        l0_of[(i, j) if i < j else (j, i)] = sum((a[k] - b[k]) ** 2 for k in range(3)) ** 0.5

    def position(particle_id):
        # measured: ESyS 2.3.5's getParticlePosn(0) gives (0, 0, 0) wherever particle 0 is; for it alone the
        # whole particle list is gathered (once per break of one of its bonds)
        p = sim.getParticlePosn(particle_id) if particle_id else next(
            q.getPosn() for q in sim.getParticleList() if q.getId() == 0)
        return (p[0], p[1], p[2])

    steps, snapshots, platens = params["steps"], params["snapshots"], params["platens"]
    n_calls = calls(steps)
    output = set(params["output_steps"])
    forces = []
    walls = WallSchedule(platen_path, params["wall_travel_before_rebuild"])
    last_progress = 0.0
    setup_s = time.perf_counter() - wall_clock_start
    say("set up %d particles, %d bonds, %d bond groups, %d radius classes in %.3f s"
        % (len(particles), len(bonds), len(params["bond_groups"]), len(params["classes"]), setup_s))
    if 0 in snapshots:
        snapshot(sim, 0)
    solve_start = time.perf_counter()
    for call in range(1, n_calls + 1):
        if platens and servo is None:
            bottom_move, top_move = walls.moves(call)
            if call >= 2:
                sim.moveWallBy("bottom", Vec3(0.0, 0.0, bottom_move))
                sim.moveWallBy("top", Vec3(0.0, 0.0, top_move))
        if grips and call >= 2:
            bottom_move, top_move = grip_schedule.moves(call)
            for tag in grips["bottom_tags"]:
                sim.moveTaggedParticlesBy(tag, Vec3(0.0, 0.0, bottom_move))
            for tag in grips["top_tags"]:
                sim.moveTaggedParticlesBy(tag, Vec3(0.0, 0.0, top_move))
            # the free spheres are at step call-1 since the last call, the grips only now
            if call - 1 in snapshots and call > 1:
                snapshot(sim, call - 1)
        if walls.rebuild_due() or params["rebuild_every_step"]:
            # Moving no particle (tag 0 is no particle's) still makes ESyS rebuild its neighbour table.
            sim.moveTaggedParticlesBy(0, Vec3(0.0, 0.0, 0.0))
        if gauge is not None and call - 1 in output:  # positions of step call-1, which this call's forces see
            radial.append((call - 1, gauge_strain(sim, gauge, gauge_start)))
        if servo is not None:  # the positions this call's forces see, for the servo's stiffnesses
            started = time.perf_counter()
            seen = [x for _, x in sorted((p.getId(), p.getPosn()) for p in sim.getParticleList())]
            seen = [(x[0], x[1], x[2]) for x in seen]
            servo_s += time.perf_counter() - started
        sim.runTimeStep()
        if call in check_files:
            watch.check(call, position, l0_of)
        step = call - 1
        if servo is not None:
            # this call's forces were step call-1's: the servo moves every wall on to step call's position
            started = time.perf_counter()
            pushes = servo_pushes([sim.getWallForce(w["name"]) for w in side_walls], side_walls,
                                  sim.getWallForce("bottom"), sim.getWallForce("top"))
            columns = servo.after_forces(pushes, seen, radii, servo_wall_k)
            at_forces = servo.at_forces
            largest = 0.0
            for name, axis, move in servo_at.moves(servo):
                displacement = [0.0, 0.0, 0.0]
                displacement[axis] = move
                sim.moveWallBy(name, Vec3(*displacement))
                largest = max(largest, abs(move))
            walls.travel_since_rebuild += largest
            servo_s += time.perf_counter() - started
            if step in output:
                top, bottom = sim.getWallForce("top"), sim.getWallForce("bottom")
                forces.append((step, top[2], bottom[2], at_forces["top"], at_forces["bottom"]))
                servo_rows.append((step,) + tuple(columns[name] for name in SERVO_HEADER[1:]))
        if step in output:
            wall_z = walls.wall_z
            if servo is not None:
                pass  # the platens' row is the servo's, above
            elif platens:
                top, bottom = sim.getWallForce("top"), sim.getWallForce("bottom")
                forces.append((step, top[2], bottom[2], wall_z[1], wall_z[0]))
            elif grips:
                forces.append((step, 0.0, 0.0, grip_schedule.wall_z[1], grip_schedule.wall_z[0]))
            else:
                forces.append((step, 0.0, 0.0, wall_z[1], wall_z[0]))
            if side_walls:
                side_forces.append((step,) + tuple(side_wall_push(w, sim.getWallForce(w["name"])) for w in side_walls))
        if call in snapshots and not grips:
            snapshot(sim, call)
        if time.perf_counter() - last_progress > PROGRESS_INTERVAL_S:
            last_progress = time.perf_counter()
            write_progress(os.path.join(RAW, "progress"), min(call, steps))
    solve_s = time.perf_counter() - solve_start

    if logs_breaks:
        watch.finish()
        write_break_log(os.path.join(RAW, "breaks.txt"), BREAK_LOG_HEADER, watch.rows)
    write_csv(os.path.join(RAW, "platen_forces.csv"), FORCES_HEADER, forces)
    if side_walls:
        write_csv(os.path.join(RAW, "side_wall_forces.csv"), ["step"] + [w["name"] for w in side_walls], side_forces)
    if gauge is not None:
        write_csv(os.path.join(RAW, "gauge.csv"), ["step", "radial_strain"], radial)
    if servo is not None:
        write_csv(os.path.join(RAW, "servo_walls.csv"), SERVO_HEADER, servo_rows)
    write_json(os.path.join(RAW, "esys_info.json"), {
        "esys_setup_s": setup_s, "esys_solve_s": solve_s, "esys_worker_cpu_s": worker_cpu_seconds(),
        "esys_calls": n_calls, "esys_servo_s": servo_s if servo is not None else None, "particles_at_end": sim.getNumParticles(), "particles_at_start": len(particles)})
    say("%d time steps in %.3f s" % (n_calls, solve_s))
    # A runTimeStep loop ends with exit(); run() followed by exit() would hang.
    sim.exit()


if __name__ == "__main__":
    main()
