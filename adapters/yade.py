"""YADE 2023.02a: the paper's law through YADE's JCFpm (JointedCohesiveFrictionalPM) law.

YADE has no law named after the paper's, but JCFpm, configured as below, is the paper's law. These are
implementation details of JCFpm in this YADE version, not documented API, so each one is pinned by a
two-particle test in tests/test_yade.py that fails loudly if a YADE upgrade changes it:

* stiffness: with every body "on a joint" (opposite joint normals on every state) a pair's normal
  stiffness is the mean jointNormalStiffness of the two materials times pi*min(r1,r2)^2 (pi*r^2 against
  a box); shear stiffness is jointShearStiffness * the same area, set to 0. Spheres get k, platens
  2*k_w - k, so sphere-sphere pairs get k*A and sphere-platen pairs k_w*pi*r^2.
* bond force: the law pushes with kn*(penetration - initD); a bond gets initD = r1 + r2 - l0 from
  inputs/bonds.csv (so F = kA*(l - l0) pulling, whatever the initial distance: pre-stretched bonds
  work), and its interaction is marked as made before step 0, else the law resets initD to the
  penetration it sees at its first step.
* bonds only for the listed pairs: the interaction physics functor runs with
  cohesiveTresholdIteration=0 (it bonds nothing by itself); the script creates one interaction per row
  of bonds.csv and sets isCohesive, FnMax = kA*break_tension, FsMax = kA*break_compression.
* tension break: the law breaks a cohesive pair when l - l0 > FnMax/kn (and erases it, unless
  neverErase: then it stays without force).
* compression break: its shear criterion |Fs| > FsMax + Fn*tan(phi) with Fs = 0 (no shear stiffness)
  and tan(phi) = -1 set on each bond fires exactly when l0 - l > FsMax/kn; the pair stays, no longer
  cohesive.
* new contacts: the law gives a pair it meets for the first time initD = its first penetration, and a
  bond broken in compression keeps l0 as reference. The contact fix (option `contact_fix`, on by
  default) runs in a PyRunner between the interaction loop and the integrator: for every pair without
  an intact bond whose reference is not true contact it replaces the force the law applied this step
  by k_r*A*overlap (or the wall law) through O.forces.addF, sets initD = 0 and kn to the repulsion (or
  wall) stiffness; from then on the law is exact for that pair by itself. The law runs with
  neverErase, so only the pass removes interactions (pairs it finds apart): it runs only on steps where
  the count of real interactions (a new contact) or the law's crack counters (a break) changed, which
  made the fix free on paper-literal and 2.2x JCFpm alone on a fast crush (measured in docs/yade.md). Early contact detection cannot replace it: a pair detected
  before it touches still needs its reference reset.
* platens: fixed boxes 100 specimen sizes wide and 2 thick, moved by setting state.vel so that
  NewtonIntegrator lands each face exactly on the position demcross computed for the next step
  (inputs/platen_path.csv, from demcross.laws.shared.platen_travel). A sphere whose centre passes the face is
  still nearest to that face and is pushed out with r + depth, as the reference's plane does.
* load cases (demcross/loadcases/, inputs/boundary.json): `confined`'s side walls are fixed boxes of the
  platens' material and size whose faces are the walls' planes, so the wall law, the contact fix and the
  push-out of a centre past the face are the platens'; series.csv then ends with side_force_N (minus
  each wall body's force along its inward normal, mean of four). `tension`'s gripped spheres have every
  DOF blocked (blockedDOFs 'xyzXYZ': NewtonIntegrator keeps state.vel and moves them by it), their
  state.vel aimed each step at z0 +- s(t) of the next step (inputs/grip_path.csv, demcross.laws.shared's
  platen travel); a grip's force is the sum of the forces on its spheres, and its spheres are left out
  of the kinetic energy, as the reference does. With a mid-height gauge (inputs/gauge.csv) series.csv ends
  with radial_strain: the driver's demcross.laws.shared.radial_strain of the gauge spheres' x, y at the row.
* servo walls (`triaxial`): the six boxes above, moved by demcross.laws.shared.ServoWalls (copied beside the
  driver as shared.py, the reference's own ServoWalls) from each step's box forces (read after the contact fix),
  each box aimed by state.vel at the servo's next position; series.csv then has the servo's columns
  (SERVO_COLUMNS) after side_force_N, and the platen gap is where the servo put the platens.
* integrator: NewtonIntegrator (damping 0, gravity 0, rotations blocked) is a leapfrog; at step 0 the
  script takes half a kick back (v(-1/2) = v0 - dt/2*F0/m), which makes it velocity Verlet exactly,
  positions and all. Kinetic energy is reported at step boundaries from v(n) = v(n-1/2) + dt/2*F(n)/m,
  the full-step velocity velocity Verlet has, so it compares with the reference directly.

The script is the static driver templates/yade/crush.py, copied unchanged into inputs/ (with law.py,
driver_files.py and contracts.py, adapters/drivers.py); write_inputs gives it its numbers in inputs/params.json,
declared in templates/contracts.py (YadeNowickiParams, YadeParallelBondParams) with series.csv's columns.
Run headless as `yade -jN -n -x inputs/crush.py` under Debian's Python (never imported here);
OMP_WAIT_POLICY=passive because spinning OpenMP threads made -j2 several times slower than -j1 on a
loaded 2-core machine. YADE exits 1 on an uncaught exception (mapped to an engine failure by the runner)
and the script exits 3 when the run blows up. YADE has no guard against an unstable dt: the runner's
stability check applies.
"""

from __future__ import annotations

import json
import re
from typing import Literal

import numpy as np
import pandas as pd
from pydantic import BaseModel, ConfigDict, Field

from demcross import dataset, events
from demcross.errors import EngineFailure, InputError
from demcross.laws.shared import platen_speed, platen_travel
from demcross.loadcases import boundary as load_case_boundary
from demcross.scenario import Scenario
from demcross.snapshots import SnapshotFrame
from demcross.templates import contracts

from .base import BINARY, Adapter, EmulatedLaw, EngineInfo, FidelityItem, Job, Level, Profile, Results, read_raw_table
from . import yade_pb
from .drivers import SERVO_PATH, copy_driver, finite_or_null, write_params, write_servo_path  # noqa: F401

SCRIPT = "crush.py"
# the parallel bond's driver (CohFrict), which imports crush.py beside it for the boundaries and outputs
PB_SCRIPT = "parallel_bond.py"
GRIP_PATH = "grip_path.csv"
# what the driver writes to raw/series.csv, declared once beside params.json's keys (the driver's copy of
# templates/contracts.py gives it the same lists)
SERIES_COLUMNS = contracts.YADE_SERIES_COLUMNS
PB_SERIES_COLUMNS = contracts.YADE_PB_SERIES_COLUMNS
SIDE_FORCE_COLUMN = contracts.SIDE_FORCE_COLUMN  # series.csv's last column when the load case has side walls
RADIAL_STRAIN_COLUMN = contracts.RADIAL_STRAIN_COLUMN  # and after it, with a mid-height gauge (loadcases/base.py)
# with servo walls (triaxial), between the side force and the gauge
SERVO_COLUMNS = contracts.YADE_SERVO_COLUMNS
# YADE's own start-up lines, on stdout and stderr, which cannot be switched off.
BANNER = re.compile(
    r"^(Welcome to Yade .*|Using python version: .*|XMLRPC info provider on .*|TCP python prompt on .*"
    r"|Running script .*)$"
)


def write_grip_path(job: Job, count: int) -> None:
    """inputs/grip_path.csv: each grip's travel s(t) away from the centre and its speed at steps 0..count-1,
    the platens' travel law (demcross.laws.shared.platen_travel) that the reference's grips follow."""
    ld = job.scenario.loading
    t = np.arange(count) * job.dt
    motion = (ld.motion, ld.acceleration, ld.velocity)
    pd.DataFrame({"step": np.arange(count), "travel_m": platen_travel(t, *motion),
                  "speed_m_s": platen_speed(t, *motion)}).to_csv(job.inputs / GRIP_PATH, index=False,
                                                                  float_format="%.17g")


class YadeOptions(BaseModel):
    model_config = ConfigDict(extra="forbid")
    contact_fix: Literal["exact", "none"] = Field(
        "exact",
        description="exact: new contacts and bonds broken in compression repel from true contact; "
        "none: JCFpm as is (a new contact repels from its first penetration), to measure what the fix does",
    )
    platens: bool = Field(True, description="false: no platens at all (energy tests)")


class YadeAdapter(Adapter):
    name = "yade"
    supports = {"ranks": False, "threads": True}
    Options = YadeOptions
    laws = ("nowicki", "parallel-bond")
    boundary_parts = {  # demcross/loadcases/: it runs every case made of these parts
        "side_walls": ("exact", "four fixed boxes of the platens' material whose faces are the walls' planes: "
                                "k_w*pi*r^2*penetration from true contact by the contact fix, pushing only, a centre "
                                "past the face pushed back out (with contact_fix = 'none' a new wall contact starts "
                                "from its first penetration, as the wall_law row says)"),
        "grips": ("exact", "gripped spheres with every DOF blocked (blockedDOFs 'xyzXYZ'), state.vel aimed each step "
                           "at z0 +- s(t) of the next step (inputs/grip_path.csv); each grip's force is the sum of "
                           "the forces on its spheres"),
        "servo_walls": ("exact", "the side walls' and platens' boxes moved by demcross.laws.shared.ServoWalls (the "
                                 "servo's one home, copied beside the driver) from each step's box forces after the "
                                 "contact fix, each box aimed by state.vel at its next position (its face rounded to "
                                 "the ulp of its centre); after the consolidation the platens follow "
                                 "inputs/servo_path.csv's travel from where it left them. Measured (docs/yade.md): the "
                                 "paper's law equals the reference to 6e-14 through its breaks; the parallel bond its "
                                 "emulation to 3e-12 undamped, pbm-triaxial-smoke held within 0.18 %"),
    }

    # under the parallel bond YADE's CohFrict law is not the law's (yade_pb.VARIANTS): the reference runs it
    law_emulations = {"parallel-bond": {"engines.reference.emulate": '"yade"'}}

    def default_profile(self) -> Profile:
        return Profile(binary="yade", version_argv=(BINARY, "--version"), version_pattern=r"Yade version:\s*(\S+)")

    # ------------------------------------------------------------------ the engine's law
    def emulated_law(self, scenario: Scenario, specimen, options: YadeOptions | None = None) -> EmulatedLaw | None:
        """None under nowicki (JCFpm with the contact fix is the paper's law); under the parallel bond,
        CohFrict's own choices where they are not the law's (yade_pb.VARIANTS)."""
        if scenario.law.model != "parallel-bond":
            return None
        return EmulatedLaw(engine=self.name, variants=dict(yade_pb.VARIANTS))

    def emulated_law_notes(self, scenario: Scenario, options: YadeOptions | None = None) -> dict[str, str]:
        return yade_pb.emulated_law_notes() if scenario.law.model == "parallel-bond" else {}

    def probe(self, profile: Profile) -> EngineInfo:
        binary = profile.found_binary()
        if binary is None:
            return EngineInfo(self.name, False, detail="no `yade` on PATH (Debian package yade)")
        version = profile.version()
        if version is None:
            return EngineInfo(self.name, False, binary=binary, detail="`yade --version` failed or gave no version")
        return EngineInfo(self.name, True, version=version, binary=binary,
                          detail="JCFpm law, driven by the static inputs/crush.py reading inputs/params.json")

    # ------------------------------------------------------------------ what the engine does
    def fidelity(self, scenario: Scenario, options: YadeOptions | None = None) -> list[FidelityItem]:
        if scenario.law.model == "parallel-bond":
            return yade_pb.fidelity(scenario)
        options = options or YadeOptions()
        fixed = options.contact_fix == "exact"
        items = [
            FidelityItem("bond_force", Level.EXACT,
                         "JCFpm on joints: kn = k*pi*min(r)^2, force kn*(l - l0) along the centre line"),
            FidelityItem("bond_rest_length", Level.EXACT,
                         "initD = r1 + r2 - l0 from bonds.csv, kept (the interaction is marked as made before "
                         "step 0): pre-stretched bonds are stress-free at their l0"),
            FidelityItem("break_tension", Level.EXACT,
                         "JCFpm breaks at l - l0 > FnMax/kn with FnMax = kA*break_tension (strictly greater, "
                         "where the reference breaks at equality: differs only exactly at the threshold)"),
            FidelityItem("break_compression", Level.EXACT,
                         "JCFpm's shear criterion with Fs = 0, tan(phi) = -1, FsMax = kA*break_compression "
                         "fires at l0 - l > break_compression (strictly greater, as for tension)"),
            FidelityItem("bonded_pair_no_repulsion", Level.EXACT,
                         "one interaction per pair: an intact bond's pair has no second, repulsive one"),
            FidelityItem("platen_motion", Level.EXACT,
                         "fixed boxes aimed by state.vel at the faces demcross computes for every step"),
            FidelityItem("translations_only", Level.EXACT,
                         "rotations blocked (blockedDOFs XYZ), shear stiffness 0, gravity 0, damping 0"),
            FidelityItem("integrator", Level.EXACT,
                         "NewtonIntegrator's leapfrog started with half a kick back at step 0 = velocity "
                         "Verlet (all forces, then all positions); kinetic energy from full-step velocities"),
        ]
        if fixed:
            items += [
                FidelityItem("repulsion", Level.EXACT,
                             "contact fix: the first step's force of a new contact is replaced by "
                             "k_r*A*overlap and its reference set to true contact (initD = 0, kn = k_r*A)"),
                FidelityItem("repulsion_after_break", Level.EXACT,
                             "contact fix: in the step a bond breaks in compression its force becomes "
                             "k_r*A*overlap and its reference true contact"),
                FidelityItem("wall_law", Level.EXACT,
                             "kn = k_w*pi*r^2 (mean joint stiffness of sphere and platen materials, then set "
                             "exactly by the contact fix), one-sided: a centre past the face is pushed out"),
            ]
        else:
            lag = ("JCFpm as is: a new contact starts from its first penetration pen0, so it pushes "
                   "k_r*A*pen0 too little for as long as it lasts (one step's approach)")
            items += [
                FidelityItem("repulsion", Level.APPROXIMATED, lag + "; measured in docs/yade.md"),
                FidelityItem("repulsion_after_break", Level.APPROXIMATED,
                             "a bond broken in compression keeps l0 as reference: it pushes with kA*(l0 - l), "
                             "break_compression less than the paper's k_r*A*overlap"),
                FidelityItem("wall_law", Level.APPROXIMATED,
                             "kn = k_w*pi*r^2 (to round-off), but a new platen contact starts from its first "
                             "penetration like any new contact"),
            ]
        return items

    def check(self, job: Job) -> list[str]:
        law = job.scenario.law
        if not job.options.platens and not load_case_boundary(job.scenario, job.specimen).platens:
            raise InputError(f"engines.yade.platens = false with loading.case = {job.scenario.loading.case!r}: that "
                             "case has no platens to switch off (its grips load the specimen); leave "
                             "engines.yade.platens at true")
        if not job.options.platens and load_case_boundary(job.scenario, job.specimen).servo is not None:
            raise InputError(f"engines.yade.platens = false with loading.case = {job.scenario.loading.case!r}: its "
                             "platens are servo walls (they consolidate the specimen, then load it); leave "
                             "engines.yade.platens at true")
        if law.model == "parallel-bond":
            return yade_pb.check(job)
        if job.options.contact_fix == "none" and law.repulsion_stiffness != law.bond_stiffness:
            raise InputError(
                f"engines.yade.contact_fix = 'none' needs law.repulsion_stiffness = law.bond_stiffness "
                f"(got {law.repulsion_stiffness:g} and {law.bond_stiffness:g}): without the fix JCFpm gives "
                "every pair the bond stiffness"
            )
        return []

    # ------------------------------------------------------------------ inputs
    def write_inputs(self, job: Job) -> None:
        """inputs/crush.py (the static driver, copied), its helpers and the data it reads: params.json
        (numbers and flags only) beside the specimen's particles.csv and bonds.csv and platen_path.csv."""
        sc, sp = job.scenario, job.specimen
        steps = sc.time.steps
        # One more face than steps: the integrator's last move (never recorded) still needs a target.
        job.write_platen_path(job.inputs / "platen_path.csv", steps + 2)
        case = load_case_boundary(sc, sp)
        case.write(job.inputs)
        if case.grip is not None:
            write_grip_path(job, steps + 2)
        if case.servo is not None:
            write_servo_path(job, steps + 2)
        lo = (sp.positions - sp.radii[:, None]).min(axis=0)
        hi = (sp.positions + sp.radii[:, None]).max(axis=0)
        size = float(max(np.max(hi - lo), 2 * sp.radii.max()))
        centre = 0.5 * (lo + hi)
        params = {
            "dt": float(job.dt),
            "steps": int(steps),
            "every": int(sc.output.every),
            "snapshots": sorted(int(s) for s in sc.output.snapshots),
            "density": float(sc.law.density),
            "platens": bool(job.options.platens and case.platens),
            "platen_half_width": 50.0 * size,
            "platen_half_thickness": size,
            "platen_centre_xy": [float(centre[0]), float(centre[1])],
            "specimen_centre_z": float(centre[2]),  # side walls are centred on the specimen
            # the reference solver's blow-up criterion: a sphere ten specimen sizes from its start
            "escape_distance": 10.0 * (float(np.ptp(sp.positions, axis=0).max()) + 2 * float(sp.radii.max())),
            "contact_fix": job.options.contact_fix == "exact",
        }
        if sc.law.model == "parallel-bond":
            write_params(job.inputs, contracts.YadeParallelBondParams, {**params, **yade_pb.law_params(sc.law)})
            copy_driver(job.inputs, "yade/parallel_bond.py", PB_SCRIPT, sc.law.model, beside=("yade/crush.py",))
            return
        params.update({
            "bond_stiffness": float(sc.law.bond_stiffness),
            "repulsion_stiffness": float(sc.law.repulsion_stiffness),
            "wall_stiffness": float(sc.law.wall_stiffness),
            "break_tension": finite_or_null(sc.law.break_distance("tension")),
            "break_compression": finite_or_null(sc.law.break_distance("compression")),
        })
        write_params(job.inputs, contracts.YadeNowickiParams, params)
        copy_driver(job.inputs, "yade/crush.py", SCRIPT)

    def command(self, job: Job):
        profile = job.profile
        script = PB_SCRIPT if job.scenario.law.model == "parallel-bond" else SCRIPT
        argv = [profile.binary or "yade", f"-j{profile.threads}", "-n", "-x", f"inputs/{script}"]
        return profile.launch(argv, {"OMP_WAIT_POLICY": "passive", "OMP_NUM_THREADS": str(profile.threads)})

    def filter_log(self, text: str) -> str:
        return "\n".join(line for line in text.splitlines() if not BANNER.match(line.strip()))

    # ------------------------------------------------------------------ outputs
    def read_outputs(self, job: Job) -> Results:
        boundary = load_case_boundary(job.scenario, job.specimen)
        rotates = job.scenario.law.model == "parallel-bond"
        series = PB_SERIES_COLUMNS if rotates else SERIES_COLUMNS
        columns = series + [SIDE_FORCE_COLUMN] if boundary.side_walls else series
        columns = columns + SERVO_COLUMNS if boundary.servo is not None else columns
        columns = columns + [RADIAL_STRAIN_COLUMN] if boundary.gauge is not None else columns
        df = read_raw_table("yade", job.raw / "series.csv", columns, job.scenario.output_steps())
        if not job.options.platens:
            df["top_force_N"] = 0.0
            df["bottom_force_N"] = 0.0
        table = dataset.table(self.name, **{c: df[c] for c in columns})
        timings = {}
        info = job.raw / "yade_info.json"
        if info.is_file():
            meta = json.loads(info.read_text())
            timings = {k: v for k, v in meta.items() if k.startswith("yade_")}
        frames = []
        for step in job.scenario.output.snapshots:
            path = job.raw / f"snapshot_{step:06d}.csv"
            if not path.is_file():
                raise EngineFailure(f"yade wrote no snapshot for step {step} (raw/{path.name})")
            snap = pd.read_csv(path)
            if len(snap) != job.specimen.n:
                raise EngineFailure(f"yade's raw/{path.name} has {len(snap)} rows for {job.specimen.n} spheres")
            fields = {"velocity": snap[["vx", "vy", "vz"]].to_numpy(float)}
            if rotates:
                fields["angular_velocity"] = snap[["wx", "wy", "wz"]].to_numpy(float)
            frames.append(SnapshotFrame(step, snap[["x", "y", "z"]].to_numpy(float), snap["broken_bonds"].to_numpy(),
                                        fields))
        ev = events.read_break_logs(self.name, [job.raw / events.BREAK_LOG], job.specimen.bonds, job.dt)
        return Results(table, tuple(frames), timings, events=ev)

    def events_fidelity(self, scenario: Scenario, options: YadeOptions | None = None) -> dict[str, dict]:
        if scenario.law.model == "parallel-bond":
            return {"step": {"level": "exact", "how": "the driver's fix pass finds each bond CohFrict broke in the "
                             "step it broke it and logs it then (raw/breaks.txt)"},
                    "bond": {"level": "exact", "how": "its interaction's two body ids (body id = sphere row)"},
                    "position": {"level": "exact", "how": "(x_i + x_j)/2 of the bodies' positions the law saw"},
                    "mode": {"level": "exact", "how": "tension when the interaction is gone (CohFrict's normal "
                             "test), shear when its cohesion broke"},
                    "at_break": {"level": "unsupported", "how": "the driver logs no forces or stresses"}}
        found = ("the driver's pass between the forces and the move finds each bond JCFpm broke in the step it "
                 "broke it (it runs whenever JCFpm's crack counters move) and writes raw/breaks.txt")
        return {"step": {"level": "exact", "how": found},
                "bond": {"level": "exact", "how": "its interaction's two body ids (body id = sphere row)"},
                "position": {"level": "exact", "how": "(x_i + x_j)/2 of the bodies' positions the law saw"},
                "mode": {"level": "exact", "how": "stretched apart (JCFpm's tensile test) or pushed together (its "
                         "shear criterion with tan(phi) = -1, which is the compression test)"},
                "at_break": {"level": "exact", "how": "extension |x_j - x_i| - l0 and the law's kA (l - l0)"}}

