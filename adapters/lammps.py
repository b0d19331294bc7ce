"""The LAMMPS adapter: the paper's exact law through the project's plugin styles, in LAMMPS from PyPI.

LAMMPS (22 Jul 2025, update 4) comes as the pinned `lammps` wheel with the `mpich` wheel, in a virtual
environment of its own under the cache (adapters/lammps_build.py: never the project's .venv, whose bin/
would then put MPICH's mpirun before Debian's Open MPI one that LIGGGHTS and ESyS-Particle use). Its stock
BPM styles are not the paper's law (bpm/spring breaks on a strain, pair granular has no area-scaled
stiffness per pair), so `demcross build lammps` compiles the project's styles in styles/lammps/ (one style
per file, the physics of styles/liggghts/) into a plugin against the wheel's headers; the deck loads it with
`plugin load`:

  pair_style linear/area K_R          repulsion k_r*pi*min(ri,rj)^2*overlap on a size neighbour list
  bond_style linear/breakable K T C   k*pi*min(ri,rj)^2*(l-l0); broken for good (type 0, LAMMPS' partial
                                      bond topology skips it) when l-l0 >= T or l0-l >= C, checked before
                                      the bond acts; bonded pairs are out of the contact list (special_bonds
                                      1-2 weight 0), and the pairs of broken bonds repel through this style
  fix bond/rest_lengths               each bond's l0 from inputs/bond_rest_lengths.bin (the file LIGGGHTS
                                      reads), by the bond's slot in its first atom's bond table; the broken
                                      bonds' pairs that may touch
  fix platens [sides ...]             platens (and the side walls of case confined), the wall law
  fix grips                           case tension: atom types 2, 3 moved rigidly on inputs/grip_path.bin
  compute bond/counts                 intact, broken in tension, broken in compression

The deck, templates/lammps/deck.in, is static: copied byte for byte, it reads every number from data files
in inputs/ (inputs/parameters/NAME.txt, the segment files), so no scenario string can become a LAMMPS
command. The specimen, the platen and grip paths, the rest lengths and the thermo and dump formats are the
LIGGGHTS adapter's (this class extends it for them): LAMMPS and LIGGGHTS read the same data file, the same
binary paths, and write the same thermo rows and dumps.

Ranks: MPICH's `mpiexec.gforker` from the same environment (MpichMpiexec), inside SLURM jobs too.
"""

from __future__ import annotations

import math
import shutil
from dataclasses import dataclass

from demcross.loadcases import boundary as load_case_boundary
from demcross.scenario import Scenario

from . import lammps_build
from .base import TEMPLATES, EngineInfo, FidelityItem, Job, Level, Mpirun, Profile
from .liggghts import (
    GRIP_PATH,
    PLATEN_PATH,
    SERVO_TRAVEL,
    LiggghtsAdapter,
    LiggghtsOptions,
    gauge_numbers,
    run_segments,
    servo_parameters,
    write_grip_faces_binary,
    write_grip_path_binary,
    write_platen_path_binary,
    write_servo_travel_binary,
)

DECK = "deck.in"
# the deck of each law, templates/lammps/: copied as inputs/deck.in
DECKS = {"nowicki": "deck.in", "parallel-bond": "parallel_bond.in"}
LOG = "log.lammps"
PARAMETERS = "parameters"  # inputs/parameters/NAME.txt: one number (or the word none) each
SEGMENT_LENGTHS = "segment_lengths.txt"
SEGMENT_DUMP_EVERY = "segment_dump_every.txt"
# the mid-height gauge's flag, band and centre (adapters/liggghts.py gauge_numbers), in both decks
GAUGE_PARAMETERS = ("gauge", "gauge_z_low", "gauge_z_high", "gauge_cx", "gauge_cy")
# the servo walls' flag and numbers (adapters/liggghts.py servo_parameters; case triaxial), in both decks
SERVO_PARAMETERS = ("servo", "servo_stress", "servo_consolidation", "servo_ramp", "servo_gain", "servo_max_move",
                    "servo_bottom0", "servo_top0")
# Each deck's parameter files, in the order it reads them.
PARAMETER_NAMES = {
    "nowicki": ("comm_cutoff", "bond_stiffness", "break_tension", "break_compression", "repulsion_stiffness",
                "wall_stiffness", "skin", "dt", "every", "sides", "x_low", "x_high", "y_low", "y_high", "gripped",
                *GAUGE_PARAMETERS, *SERVO_PARAMETERS),
    "parallel-bond": ("comm_cutoff", "skin", "dt", "every", "bond_kn", "bond_ks", "bond_radius_ratio", "bond_tensile",
                      "bond_cohesion", "bond_tan_phi", "contact_kn", "contact_ks", "friction", "wall_kn", "wall_ks",
                      "wall_friction", "damping", "sides", "x_low", "x_high", "y_low", "y_high", "gripped",
                      *GAUGE_PARAMETERS, *SERVO_PARAMETERS),
}


# MPICH (ch4) throttles its progress polling: usleep(1) after every poll that found nothing to do
IDLE_RANKS_SLEEP = {"MPIR_CVAR_CH4_PROGRESS_THROTTLE": "1", "MPIR_CVAR_CH4_PROGRESS_THROTTLE_NO_PROGRESS_COUNT": "1"}


@dataclass(frozen=True)
class MpichMpiexec(Mpirun):
    """MPICH's `mpiexec.gforker` from the LAMMPS environment: the lammps wheel links MPICH's libmpi.so.12,
    which Debian's Open MPI mpirun cannot start. gforker forks the ranks itself, on this node, in its own
    process group and session, so demcross stops them with it on any signal (docs/lammps.md). MPICH's default
    `mpiexec` (hydra) puts its proxy and every rank in a session of its own instead, out of reach of the
    engine's session, and inside a SLURM job would start them through a nested srun. gforker runs any
    number of processes on any number of cores, and as root, without options."""

    program: str = "mpiexec.gforker"

    def argv(self, processes: int) -> list[str]:
        return [self.program, "-n", str(processes)]

    def env(self) -> dict[str, str]:
        """A rank that finds nothing to receive sleeps (usleep(1)) after each poll that found nothing, instead of
        polling on: MPICH's answer to Open MPI's mpi_yield_when_idle (demcross.engine.mpirun_env). MPICH's default
        (no throttle; sched_yield every 1000 polls) made 2 ranks 38-134 times one rank's wall time on this loaded
        2-core machine, this 3.0-6.3 times (benchmarks/mpich_idle_ranks.py, docs/lammps.md "Ranks"). A profile's
        own env overrides it (on a node of one's own, polling may be faster)."""
        return dict(IDLE_RANKS_SLEEP)


def _number(x: float) -> str:
    return repr(float(x))


def _break_word(x: float) -> str:
    return "none" if math.isinf(x) else _number(x)


class LammpsAdapter(LiggghtsAdapter):
    name = "lammps"
    title = "LAMMPS"
    log_name = LOG
    turns_bonds = False  # LIGGGHTS' bond_owners, not measured against the plugin's history
    supports = {"ranks": True, "threads": False}
    # declared here, not inherited: the plugin's own styles for each (docs/lammps.md)
    laws = ("nowicki", "parallel-bond")
    Options = LiggghtsOptions
    boundary_parts = {  # demcross/loadcases/: it runs every case made of these parts
        "side_walls": ("exact", "fix platens ... sides (plugin): the platens' wall law k_w*pi*r^2*penetration, "
                                "pushing only, on the four planes of inputs/boundary.json (tests/test_lammps.py: a "
                                "sphere bouncing between them and confined-smoke match the reference to round-off)"),
        "grips": ("exact", "fix grips (plugin): each gripped atom put at z0 +- s(t) with velocity +-s'(t) before "
                           "every step's forces (inputs/grip_path.bin, the reference's numbers); the sum of its "
                           "atoms' z forces after all forces is the grip's reaction, then zeroed; fix nve "
                           "integrates only the free atoms (tension-smoke matches the reference to round-off)"),
        "servo_walls": ("exact", "fix platens ... servo (plugin; the LIGGGHTS styles' styles/liggghts/servo_walls.h "
                                 "file): after each step's forces every wall's push and stiffness k_w pi r^2 "
                                 "(penetration > -max_move) summed over the ranks, then servo_target, servo_move of "
                                 "demcross.laws.shared operation for operation, the platens from the consolidation "
                                 "on by the travel of inputs/servo_travel.bin (tests/test_triaxial_lammps.py, 1 and "
                                 "2 ranks: pbm-triaxial-smoke without local damping within 2.1e-12 of the "
                                 "reference's forces, confined-smoke made triaxial 9.4e-15; with damping 0.7, "
                                 "1.9e-4, its sign(v) of round-off velocities)"),
    }

    # ------------------------------------------------------------------ profile side
    def default_profile(self) -> Profile:
        engine = lammps_build.installed()
        program = str(engine.mpiexec) if engine else MpichMpiexec.program
        return Profile(binary=str(engine.lmp) if engine else None, launcher=MpichMpiexec(program=program))

    @staticmethod
    def binary(profile: Profile) -> str | None:
        if profile.binary:
            return shutil.which(profile.binary) or profile.binary
        engine = lammps_build.installed()
        return str(engine.lmp) if engine else None

    def probe(self, profile: Profile) -> EngineInfo:
        engine = lammps_build.installed()
        if engine is None:
            return EngineInfo(self.name, False, detail=(
                f"no LAMMPS environment and plugin for the current pins and styles in {lammps_build.install_dir()}: "
                "run `demcross build lammps`"))
        version = f"LAMMPS {engine.version} ({', '.join(engine.pins)}) + demcross plugin"
        return EngineInfo(self.name, True, version=version,
                          binary=str(engine.lmp), detail=f"plugin build {engine.key}, MPI: {engine.mpiexec}",
                          packages=list(engine.packages))

    def check(self, job: Job) -> list[str]:
        """Nothing to refuse: the plugin is built with every style (the LIGGGHTS check probes a user's binary)."""
        return []

    def build(self, force: bool = False) -> str:
        return lammps_build.build(force)

    # ------------------------------------------------------------------ template side
    def fidelity(self, scenario: Scenario, options: LiggghtsOptions | None = None) -> list[FidelityItem]:
        if scenario.law.model == "parallel-bond":
            return self._parallel_bond_fidelity()
        exact = Level.EXACT
        return [
            FidelityItem("bond_force", exact, "bond_style linear/breakable (plugin): k*pi*min(ri,rj)^2*(l-l0) along "
                         "the centre line, equal and opposite (two-particle test: formula to 1e-12, serial and 2 "
                         "ranks)"),
            FidelityItem("bond_rest_length", exact, "l0 from the specimen, the same doubles bit for bit (fix "
                         "bond/rest_lengths reads inputs/bond_rest_lengths.bin, by each bond's slot)"),
            FidelityItem("break_tension", exact, "broken for good (bond type 0) when l-l0 >= break_tension, "
                         "checked before the bond acts; 'none' = never"),
            FidelityItem("break_compression", exact, "broken for good when l0-l >= break_compression, checked "
                         "before the bond acts; 'none' = never"),
            FidelityItem("repulsion", exact, "pair_style linear/area (plugin): k_r*pi*min(ri,rj)^2*overlap from true "
                         "contact, no tangential force, no history"),
            FidelityItem("repulsion_after_break", exact, "the bond style applies linear/area's repulsion to the "
                         "pairs of broken bonds (fix bond/rest_lengths lists them), from the step of the break on"),
            FidelityItem("bonded_pair_no_repulsion", exact, "bonded pairs are not in the contact neighbour list "
                         "(special_bonds 1-2 weight 0): an intact bond is the only force between its spheres"),
            FidelityItem("wall_law", exact, "fix platens (plugin): k_w*pi*r^2*penetration along z, pushing only, also "
                         "for a sphere whose centre has passed the platen"),
            FidelityItem("platen_motion", exact, "fix platens places each platen, when forces are computed at "
                         "step n, at row n of inputs/platen_path.bin: the path every engine is given"),
            FidelityItem("translations_only", exact, "fix nve integrates translations only; no friction, "
                         "gravity or damping is defined"),
            FidelityItem("integrator", exact, "velocity Verlet (fix nve): all forces, then all positions"),
        ]

    @staticmethod
    def _parallel_bond_fidelity() -> list[FidelityItem]:
        exact = Level.EXACT
        test = "tests/test_lammps_parallel_bond.py"
        return [
            FidelityItem("bond_normal", exact, "bond_style parallel (plugin): F_n += k_n A du_n from the half-step "
                         "velocities at the contact point, its history in fix bond/rest_lengths ... history 11 (dimer "
                         "axial frequency, " + test + ")"),
            FidelityItem("bond_shear", exact, "bond_style parallel: F_s -= k_s A du_s, carried into the new contact "
                         "plane by docs/laws.md's exact rotation and twirl (dimer shear mode 7kA/m)"),
            FidelityItem("bond_twist", exact, "bond_style parallel: M_t -= k_s J dtheta_t (dimer twisting frequency)"),
            FidelityItem("bond_bending", exact, "bond_style parallel: M_b -= k_n I dtheta_b, carried with the plane "
                         "(dimer bending frequency)"),
            FidelityItem("bond_stress_free_at_creation", exact, "every bond's history starts at zero (fix "
                         "bond/rest_lengths), whatever the pair's gap or overlap"),
            FidelityItem("break_tension", exact, "sigma = F_n/A + |M_b|R/I > tensile strength, tested after the "
                         "update; the bond no longer acts from that step (dimer pulled apart)"),
            FidelityItem("break_shear", exact, "else tau = |F_s|/A + |M_t|R/J > cohesion - (F_n/A) tan(phi) "
                         "(dimer sheared apart)"),
            FidelityItem("contact_normal", exact, "pair_style linear/friction (plugin): k_cn pi min(ri,rj)^2 overlap, "
                         "pushing only, on any overlapping pair, bonded or not (special_bonds 1-2 weight 1)"),
            FidelityItem("contact_friction", exact, "pair_style linear/friction: incremental shear with the plane's "
                         "rotation, slipping at mu F_n; the history (fix pair/history) follows neighbour builds, "
                         "sorting, moves between processes and the cuts of the run (sliding contact at the friction "
                         "limit, oblique impact)"),
            FidelityItem("wall_law", exact, "fix platens (plugin): k_w pi r^2 penetration, pushing only, as under "
                         "nowicki"),
            FidelityItem("wall_friction", exact, "fix platens ... friction: incremental shear k_ws pi r^2 du_s at "
                         "x - (r - p/2) n_w, slipping at mu_w times the wall's push, unrotated"),
            FidelityItem("platen_motion", exact, "fix platens at row n of inputs/platen_path.bin, as under nowicki"),
            FidelityItem("rotation", exact, "fix nve/sphere: six degrees of freedom, I = 0.4 m r^2 (round-off against "
                         "the reference's division by I), no gravity; gripped spheres held without spin"),
            FidelityItem("local_damping", exact, "fix damping/local (plugin) on the free spheres after every other "
                         "force, with sign(v(n-1/2)); the signs of the last step are kept for a run's set-up"),
            FidelityItem("integrator", exact, "velocity Verlet in v and omega (nve/sphere); the force step sees "
                         "v(n-1/2), omega(n-1/2), ghosts too (comm_modify vel yes); no increment in a run's set-up, "
                         "so the run cut at its snapshots equals an uncut one"),
        ]

    def write_inputs(self, job: Job) -> None:
        """inputs/deck.in (the law's deck of templates/lammps/, unchanged), the plugin beside it, its numbers as
        data files (inputs/parameters/NAME.txt, the segment files), the specimen's data file, the rest lengths
        and the platen (and grip) path."""
        sc, sp, opt = job.scenario, job.specimen, job.options
        model = sc.law.model
        engine = lammps_build.installed()
        r = sp.radii
        rmax = float(r.max())
        skin = opt.skin or float(r.min())  # the smallest radius, as for LIGGGHTS (docs/benchmarks.md)
        longest_bond = float(sp.rest_lengths.max()) if len(sp.rest_lengths) else 0.0
        # the longest stretch a bond can hold: under parallel-bond F_n/A alone breaks it beyond tensile/k_n
        break_t = (sc.law.strength("tensile") / sc.law.bond_normal_stiffness if model == "parallel-bond"
                   else sc.law.break_distance("tension"))
        reach = max(2.0 * rmax, longest_bond + min(break_t, 2.0 * rmax))
        case = load_case_boundary(sc, sp)
        case.write(job.inputs)  # boundary.json (and grips.csv): the case as data, as every engine gets it
        self._write_data(job, case.grip)
        if case.servo is not None:  # the servo moves the walls on after the last step's forces too: steps + 1
            write_servo_travel_binary(job, case.servo.consolidation_steps, job.inputs / SERVO_TRAVEL,
                                      sc.time.steps + 2)
        elif case.grip is None:
            write_platen_path_binary(job, job.inputs / PLATEN_PATH, sc.time.steps + 1)
        else:
            write_grip_faces_binary(job, case.grip_faces_z0, job.inputs / PLATEN_PATH, sc.time.steps + 1)
            write_grip_path_binary(job, job.inputs / GRIP_PATH, sc.time.steps + 1)
        walls = {w.name: w.position_m for w in case.side_walls}
        gauge = gauge_numbers(sp, case)
        wall_stiffness = sc.law.wall_stiffness if opt.platens and case.platens else 0.0
        values = {
            "comm_cutoff": _number(reach + skin),
            "skin": _number(skin),
            "dt": _number(job.dt),
            "every": str(int(sc.output.every)),
            "sides": "1" if walls else "0",
            **{n: _number(walls.get(n, 0.0)) for n in ("x_low", "x_high", "y_low", "y_high")},
            "gripped": "1" if case.grip is not None else "0",
            "gauge": "1" if gauge else "0",
            **{f"gauge_{k}": _number(gauge[k] if gauge else 0.0) for k in ("z_low", "z_high", "cx", "cy")},
            **{name: value for name, value, _ in servo_parameters(case.servo, job.platen_z0)},
            **(self._parallel_bond_values(sc.law, wall_stiffness) if model == "parallel-bond" else {
                "bond_stiffness": _number(sc.law.bond_stiffness),
                "break_tension": _break_word(break_t),
                "break_compression": _break_word(sc.law.break_distance("compression")),
                "repulsion_stiffness": _number(sc.law.repulsion_stiffness),
                "wall_stiffness": _number(wall_stiffness),
            }),
        }
        folder = job.inputs / PARAMETERS
        folder.mkdir(exist_ok=True)
        for name in PARAMETER_NAMES[model]:
            (folder / f"{name}.txt").write_text(values[name] + "\n")
        segments = run_segments(sc.time.steps, sc.output.snapshots)
        (job.inputs / SEGMENT_LENGTHS).write_text("".join(f"{int(n)}\n" for n, _ in segments))
        (job.inputs / SEGMENT_DUMP_EVERY).write_text(
            "".join(f"{0 if s is None else max(int(s), 1)}\n" for _, s in segments))
        shutil.copyfile(TEMPLATES / "lammps" / DECKS[model], job.inputs / DECK)
        if engine is not None:
            shutil.copyfile(engine.plugin, job.inputs / lammps_build.PLUGIN)

    @staticmethod
    def _parallel_bond_values(law, wall_stiffness: float) -> dict[str, str]:
        """The parallel-bond deck's numbers of the law (a strength "none" is the word none: never breaks)."""
        return {
            "bond_kn": _number(law.bond_normal_stiffness), "bond_ks": _number(law.bond_shear_stiffness),
            "bond_radius_ratio": _number(law.bond_radius_ratio),
            "bond_tensile": _break_word(law.strength("tensile")), "bond_cohesion": _break_word(law.strength("cohesion")),
            "bond_tan_phi": _number(math.tan(math.radians(law.bond_friction_angle))),
            "contact_kn": _number(law.contact_normal_stiffness), "contact_ks": _number(law.contact_shear_stiffness),
            "friction": _number(law.friction), "wall_kn": _number(wall_stiffness), "wall_ks": _number(law.wall_shear),
            "wall_friction": _number(law.wall_friction), "damping": _number(law.local_damping),
        }

    def command(self, job: Job):
        engine = lammps_build.installed()
        argv = [self.binary(job.profile), "-in", f"inputs/{DECK}", "-log", f"raw/{LOG}", "-echo", "none",
                "-nocite"]
        return job.profile.launch(argv, env=engine.env() if engine else None, processes=job.profile.ranks)
