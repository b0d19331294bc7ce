"""demcross's ESyS-Particle driver for the parallel-bond law: RotSpheres, RotBondPrms, RotFrictionPrms.

A static file, copied unchanged into the run's inputs/ by adapters/esys.py beside crush.py (the paper's
driver, whose walls, grips, savers, schedule and main loop this one reuses), driver_files.py and contracts.py
(params.json's declaration, EsysParallelBondParams). Everything it
runs comes from data files there: params.json (numbers and flags, the radius classes and bond groups of
adapters/esys_pb.py's binning rule), esys_particles.csv (mass, class tag, initial velocity and spin),
esys_bonds.csv (each bond's group tag), platen_path.csv. Rerun by hand: sh inputs/rerun.sh.

What ESyS is given (adapters/esys_pb.py says how it differs from the parallel bond, and the reference
emulating ESyS runs the same):
  spheres: RotSphere with demcross's mass (ESyS's inertia 0.4 m r^2);
  bonds: one RotBondPrms group per bond group (scaling on, mean-radius scaling off: ESyS gives each bond
    k R^2/L and strengths sigma R^2, sigma R^3), tension and shear break forces and moments from the law;
  contacts: one RotFrictionPrms group per radius class of the smaller sphere (scaling off, static = dynamic
    friction), an exclusion per bond group keeps it off bonded pairs while they hold;
  walls: NRotElasticWallPrms per wall and class (frictionless, as ESyS's walls for rotating spheres are);
  damping: LocalDampingPrms and RotLocalDampingPrms (ESyS computes them after every other interaction);
  a neighbour rebuild before every step, so that a pair whose bond broke gets its contact two steps after
  its bond's last step (the sink group of crush.py takes ESyS's after-break pair list, which duplicates
  contacts).
Run by esysparticle, this file is __main__ and crush.main runs the loop; imported as a module (tests), only
its pure parts are used.
"""

import os
import sys

INPUTS = "inputs"
RAW = "raw"

if __name__ == "__main__":
    sys.path.insert(0, os.path.abspath(INPUTS))

import crush  # noqa: E402  the paper's driver, beside this one
import contracts  # noqa: E402  params.json's declaration, shared with adapters/esys.py
from driver_files import read_declared, read_rows, write_csv  # noqa: E402

if __name__ == "__main__":
    sys.excepthook = crush.fail

SNAPSHOT_HEADER = ["id", "x", "y", "z", "vx", "vy", "vz", "wx", "wy", "wz"]


# ----------------------------------------------------------------------------- pure parts


def read_inputs(folder):
    """params.json, the spheres (with their initial spin), the bonds and the platen path."""
    params = read_declared(os.path.join(folder, "params.json"), contracts.EsysParallelBondParams)
    particles = []
    for p in read_rows(os.path.join(folder, "esys_particles.csv")):
        particles.append({"id": int(p["id"]), "position": (float(p["x"]), float(p["y"]), float(p["z"])),
                          "radius": float(p["r"]), "mass": float(p["mass"]), "tag": int(p["tag"]),
                          "velocity": (float(p["vx"]), float(p["vy"]), float(p["vz"])) if "vx" in p else None,
                          "spin": (float(p["wx"]), float(p["wy"]), float(p["wz"])) if "wx" in p else None})
    bonds = [(int(b["i"]), int(b["j"]), int(b["tag"])) for b in read_rows(os.path.join(folder, "esys_bonds.csv"))]
    platen_path = [(float(p["bottom_z"]), float(p["top_z"]))
                   for p in read_rows(os.path.join(folder, "platen_path.csv"))]
    return params, particles, bonds, platen_path


def friction_groups(params):
    """RotFrictionPrms arguments and tag selection (tag1, mask1, tag2, mask2) of each contact group, after
    the sink that takes ESyS's after-break pair list (crush.repulsion_groups says why)."""
    mu = params["friction"]
    out = [(dict(name="broken_bond_pairs_sink", normalK=0.0, dynamicMu=0.0, staticMu=0.0, shearK=0.0, scaling=False),
            (0, -1, 0, -1))]
    for c, cls in enumerate(params["classes"]):
        out.append((dict(name="friction_%d" % c, normalK=cls["contact_kn"], dynamicMu=mu, staticMu=mu,
                         shearK=cls["contact_ks"], scaling=False),
                    (cls["tag"], cls["exact_mask"], cls["tag"], cls["at_least_mask"])))
    return out


def bond_groups(params):
    """RotBondPrms arguments of each bond group, and the contact groups its bonds keep off their pairs."""
    out = []
    for g, group in enumerate(params["bond_groups"]):
        prms = dict(name="bond_%d" % g, normalK=group["kr"], shearK=group["ks"], torsionK=group["kt"],
                    bendingK=group["kb"], normalBrkForce=group["n_max"], shearBrkForce=group["s_max"],
                    torsionBrkForce=group["t_max"], bendingBrkForce=group["b_max"], tag=group["tag"],
                    scaling=True, meanR_scaling=False)
        out.append((prms, ["friction_%d" % c for c in range(len(params["classes"]))]))
    return out


# ----------------------------------------------------------------------------- the engine side


def build(esys, params, particles, bonds, platen_path, boundary):
    """The ESyS simulation of the parallel bond: crush.build's domain, walls, grips and savers, with
    rotating spheres, rotational bonds, frictional contacts and local damping."""
    lsm, Vec3 = esys.lsm, esys.lsm.util.Vec3
    workers = params["workers"]
    sim = lsm.LsmMpi(numWorkerProcesses=workers, mpiDimList=[workers, 1, 1])
    sim.initNeighbourSearch(particleType="RotSphere", gridSpacing=params["grid_spacing"],
                            verletDist=params["verlet_distance"])
    sim.setSpatialDomain(esys.lsm.util.BoundingBox(Vec3(*params["domain_min"]), Vec3(*params["domain_max"])))
    sim.setTimeStepSize(params["dt"])
    sim.setNumTimeSteps(crush.calls(params["steps"]))
    spheres = []
    for p in particles:
        sphere = lsm.RotSphere(id=p["id"], posn=Vec3(*p["position"]), radius=p["radius"], mass=p["mass"])
        sphere.setTag(p["tag"])
        if p["velocity"] is not None:
            sphere.setLinearVelocity(Vec3(*p["velocity"]))
        if p["spin"] is not None:
            sphere.setAngularVelocity(Vec3(*p["spin"]))
        spheres.append(sphere)
    sim.createParticles(spheres)
    sim.createConnections([esys.lsm.geometry.TaggedIdConnection(i, j, tag) for i, j, tag in bonds])

    for prms, tags in friction_groups(params):
        sim.createInteractionGroupTagged(lsm.RotFrictionPrms(**prms), *tags)
    for prms, excluded in bond_groups(params):
        sim.createInteractionGroup(lsm.RotBondPrms(**prms))
        for group in excluded:
            sim.createExclusion(prms["name"], group)
    if params["platens"]:
        sim.createWall(name="bottom", posn=Vec3(0.0, 0.0, platen_path[0][0]), normal=Vec3(0.0, 0.0, 1.0))
        sim.createWall(name="top", posn=Vec3(0.0, 0.0, platen_path[0][1]), normal=Vec3(0.0, 0.0, -1.0))
        for prms, tags in crush.wall_groups(params):
            sim.createInteractionGroupTagged(lsm.NRotElasticWallPrms(**prms), *tags)
    walls = boundary["side_walls"]
    for wall in walls:
        posn, normal = crush.side_wall_geometry(wall)
        sim.createWall(name=wall["name"], posn=Vec3(*posn), normal=Vec3(*normal))
    for prms, tags in crush.side_wall_groups(params, walls):
        sim.createInteractionGroupTagged(lsm.NRotElasticWallPrms(**prms), *tags)
    if params["local_damping"] > 0:
        sim.createInteractionGroup(lsm.LocalDampingPrms(name="damping", viscosity=params["local_damping"]))
        sim.createInteractionGroup(lsm.RotLocalDampingPrms(name="rot_damping", viscosity=params["local_damping"]))
    grips = params["grips"]
    if grips:
        # non-dynamic and non-rotational: ESyS neither moves them by velocity nor turns them
        for tag in grips["top_tags"] + grips["bottom_tags"]:
            sim.setParticleNonDynamic(tag)
            sim.setParticleNonRotational(tag)
        for saver in crush.grip_force_savers(grips, params["steps"], params["every"]):
            sim.createFieldSaver(lsm.TaggedParticleVectorFieldSaverPrms(**saver))

    for saver in crush.bond_count_savers(len(params["bond_groups"]), params["steps"], params["every"],
                                         params["snapshots"]):
        sim.createFieldSaver(lsm.InteractionScalarFieldSaverPrms(**saver))
    free_mask = (grips["top_bit"] | grips["bottom_bit"]) if grips else None
    saver_class = lsm.TaggedParticleScalarFieldSaverPrms if grips else lsm.ParticleScalarFieldSaverPrms
    for field, stem in (("e_kin_linear", "kinetic_energy"), ("e_kin_rot", "rotational_kinetic_energy")):
        for saver in crush.kinetic_energy_savers(params["steps"], params["every"], free_mask=free_mask, field=field,
                                                 stem=stem):
            sim.createFieldSaver(saver_class(**saver))
    return sim


def snapshot(sim, n):
    """Positions, velocities and spins after call n (= step n), at full precision."""
    rows = sorted(tuple([p.getId()] + [vec[k] for vec in (p.getPosn(), p.getVelocity(), p.getAngularVelocity())
                              for k in range(3)]) for p in sim.getParticleList())
    write_csv(os.path.join(RAW, "snapshot_%06d.csv" % n), SNAPSHOT_HEADER, rows)


if __name__ == "__main__":
    import esys.lsm  # noqa: F401  (crush.main imports the rest)

    crush.main(read_inputs, build, snapshot)
