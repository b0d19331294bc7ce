"""What each adapter and its static engine driver agree on: params.json's keys and types, YADE's series.csv columns.

One declaration per engine and law, used on both sides: the adapter (adapters/yade.py, adapters/esys.py,
through adapters/drivers.write_params) checks what it writes against it, and the driver, which gets this
file copied beside it in the run's inputs/ (as law.py and driver_files.py), reads params.json through it
(driver_files.read_declared): a key missing, mistyped or not declared fails there, naming it. A user
rerunning a driver by hand gets the same check.

Plain dataclasses, not pydantic like the rest of demcross's records: the drivers run under the engines'
own Python (yade's /usr/bin/python3.11, esysparticle's embedded libpython3.11), which has the standard
library, numpy and boltons but no pydantic; Debian's python3-pydantic is 1.10, whose API is not the 2.x
demcross uses. So this module needs the standard library only, and the type check is driver_files.py's.

A field's annotation is its JSON type: int, float (an integer is taken as a float), bool, list[...],
Optional[...] (null allowed), or another declaration below (a JSON object). A field made with
null_is_infinite() is a float that JSON writes as null when infinite (a break that never happens) and
that the driver reads back as inf.
"""

from dataclasses import dataclass
from typing import List, Optional

try:
    from .driver_files import null_is_infinite
except ImportError:  # copied beside an engine driver, with driver_files.py (adapters/drivers.py)
    from driver_files import null_is_infinite

# ----------------------------------------------------------------------------- YADE (templates/yade/)

# raw/series.csv: what the driver writes and the adapter reads, the dataset columns a platen crush has
YADE_SERIES_COLUMNS = ["step", "time_s", "top_force_N", "bottom_force_N", "platen_gap_m", "bonds_intact",
                       "bonds_broken_tension", "bonds_broken_compression", "kinetic_energy_J"]
YADE_PB_SERIES_COLUMNS = ["step", "time_s", "top_force_N", "bottom_force_N", "platen_gap_m", "bonds_intact",
                          "bonds_broken_tension", "bonds_broken_shear", "kinetic_energy_J",
                          "rotational_kinetic_energy_J"]
# series.csv's last column when the load case has side walls, and after it, with a mid-height gauge
SIDE_FORCE_COLUMN = "side_force_N"
RADIAL_STRAIN_COLUMN = "radial_strain"
# with servo walls (triaxial), after side_force_N: each pair's mean push and the distance between its planes
YADE_SERVO_COLUMNS = ["side_force_x_N", "side_force_y_N", "side_gap_x_m", "side_gap_y_m"]
# with servo walls: the platens' travel k steps after the consolidation (inputs/)
SERVO_PATH = "servo_path.csv"


@dataclass(frozen=True)
class YadeParams:
    """The run's numbers every YADE driver reads (templates/yade/crush.py)."""

    dt: float
    steps: int
    every: int
    snapshots: List[int]
    density: float
    platens: bool  # false: no platen bodies (energy tests, or a case without platens)
    platen_half_width: float
    platen_half_thickness: float
    platen_centre_xy: List[float]
    specimen_centre_z: float  # side walls are centred on the specimen
    escape_distance: float  # a sphere this far from its start is a blow-up (the reference's criterion)
    contact_fix: bool  # the per-step pass giving new contacts the law's stiffness from true contact


@dataclass(frozen=True)
class YadeNowickiParams(YadeParams):
    """YADE under the paper's law (JCFpm): the law's stiffnesses and break distances."""

    bond_stiffness: float
    repulsion_stiffness: float
    wall_stiffness: float
    break_tension: Optional[float] = null_is_infinite()
    break_compression: Optional[float] = null_is_infinite()


@dataclass(frozen=True)
class YadeParallelBondParams(YadeParams):
    """YADE under the parallel bond (CohFrict, templates/yade/parallel_bond.py)."""

    bond_normal_stiffness: float
    bond_shear_stiffness: float
    bond_radius_ratio: float
    bond_friction_angle: float
    contact_normal_stiffness: float
    contact_shear_stiffness: float
    friction: float
    wall_stiffness: float
    wall_shear_stiffness: float
    wall_friction: float
    local_damping: float
    bond_tensile_strength: Optional[float] = null_is_infinite()
    bond_cohesion: Optional[float] = null_is_infinite()


# ----------------------------------------------------------------------------- ESyS-Particle (templates/esys/)


@dataclass(frozen=True)
class EsysGrips:
    """The grips of a gripped case: the tag bits that mark their spheres and the distinct tags of each."""

    top_bit: int
    bottom_bit: int
    top_tags: List[int]
    bottom_tags: List[int]


@dataclass(frozen=True)
class EsysParams:
    """The run's numbers every ESyS-Particle driver reads (templates/esys/crush.py)."""

    workers: int
    dt: float
    steps: int
    every: int
    output_steps: List[int]
    snapshots: List[int]
    grid_spacing: float
    verlet_distance: float
    domain_min: List[float]
    domain_max: List[float]
    platens: bool
    grips: Optional[EsysGrips]
    wall_travel_before_rebuild: float
    rebuild_every_step: bool  # a neighbour rebuild before every step (the parallel bond's after-break contacts)


@dataclass(frozen=True)
class EsysRadiusClass:
    """One radius class of adapters/esys.py's binning rule: its tag, tag masks and springs."""

    tag: int
    exact_mask: int
    at_least_mask: int
    repulsion_k: float
    wall_k: float


@dataclass(frozen=True)
class EsysBondGroup:
    """One bond group of the binning rule: its radius class, normal stiffness and break ratio."""

    tag: int
    radius_class: int
    normal_k: float
    break_ratio: Optional[float] = null_is_infinite()


@dataclass(frozen=True)
class EsysNowickiParams(EsysParams):
    """ESyS-Particle under the paper's law: the radius classes and bond groups, the after-break sink, and
    whether the break watch reads the bond lists after every step (crush.BreakWatch)."""

    sink_break_pairs: bool
    break_steps_exact: bool
    classes: List[EsysRadiusClass]
    bond_groups: List[EsysBondGroup]


@dataclass(frozen=True)
class EsysPbRadiusClass:
    """One radius class under the parallel bond (adapters/esys_pb.py): tag, masks, contact and wall springs."""

    tag: int
    exact_mask: int
    at_least_mask: int
    contact_kn: float
    contact_ks: float
    wall_k: float


@dataclass(frozen=True)
class EsysPbBondGroup:
    """One RotBondPrms group: stiffnesses and break forces and moments before ESyS's scaling ("none" as 1e300)."""

    tag: int
    kr: float
    ks: float
    kt: float
    kb: float
    n_max: float
    s_max: float
    t_max: float
    b_max: float


@dataclass(frozen=True)
class EsysParallelBondParams(EsysParams):
    """ESyS-Particle under the parallel bond (templates/esys/parallel_bond.py)."""

    friction: float
    local_damping: float
    classes: List[EsysPbRadiusClass]
    bond_groups: List[EsysPbBondGroup]
