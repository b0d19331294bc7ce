"""The macro response of a run: stress against strain and the properties a lab test reports.

Every run, every case: `response.parquet` and `response.csv` beside the dataset (one row per dataset
row) and `run.json["response"]`, a `Response`. Pure functions of a dataset, the scenario and the
specimen's ShapeGeometry (demcross/shapes.py). The load case's module (demcross/loadcases/) says how it
measures strain and stress (`axial`, `lateral`, `lateral_strain`), which properties it produces on which
shape (`produced_properties`) and their values (`properties`, with demcross/loadcases/measures.py); this
module knows no case by name.

Columns: step, time_s, axial_strain, axial_stress_Pa; lateral_stress_Pa where the case measures one
(`confined`); lateral_strain where the case has a mid-height gauge the engine reports (the dataset's
radial_strain), in the axial strain's sign convention, so that Poisson's ratio is minus the slope of one
against the other.

Properties: the fields of `Response` declared with `Property` (each its label, unit and meaning; a new
property is one line there and its value in the case that produces it). None where undefined, with
peak_reached = False when the run ends before the peak. Every case's: the failure peak (peak_stress_Pa,
strain_at_peak, peak_step) at the end of the loading branch. The cases' (their modules say how):
  youngs_modulus_Pa, poissons_ratio   `platens` (not on a disc) and `tension`
  constrained_modulus_Pa, lateral_stress_ratio, first_break_stress_Pa   `confined`
  tensile_strength_Pa   a disc under `platens` (the Brazilian test)
  fit_window, fit_rows  the rows up to the window's reference row whose stress lies within FIT_WINDOW = 10 %
                     to 50 % of the reference stress (measures.elastic_window): the peak, the first break under
                     `confined`, or, for a run that ends before either (an elastic test), the largest stress
                     of the loading so far; fit_window says which (basis) and over which strains

How the loading branch is found: an undamped specimen whose bonds fail together rebounds, and the
rebound's force can exceed the failure stress (a simple-cubic lattice with k_r = 0.01 k measured 208 Pa
after failing at 157 Pa), so the peak is not the maximum of the whole run. The branch ends at the first
row where the stress has fallen below (1 - PEAK_DROP) of its running maximum while bonds have broken
since that maximum (bonds_intact below its value at the maximum's row; where an engine does not count
bonds, the drop alone); the peak is that running maximum's row. Breaks before the maximum do not count: a
bond that breaks in the first steps (ESyS's bonds made across a gap start stretched by it) is not the
failure of the specimen, and the wobble of the first rows after it is not a peak. A run whose stress never drops so is still loading: peak_reached = False.
An oscillation without breaking, however large, does not end the branch. PEAK_DROP is 10 % because a
quasi-static random packing softens gradually after its peak (`ucs` on LIGGGHTS, run for 9000 steps:
only 8 % below its peak at the end), while a rebound follows a fall of most of the stress.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from pydantic import BaseModel, ConfigDict, Field

from . import atomic
from .errors import InputError
from .loadcases import case_module
from .loadcases.measures import Curve
from .rundir import RunDir

class PropertyInfo(BaseModel):
    """What a macro property is: its label in reports, its unit ("Pa" scales with the stiffness, "1" does
    not: demcross calibrate's scaling) and whether it is an elastic modulus (a scaling target)."""

    model_config = ConfigDict(frozen=True)
    label: str
    unit: str
    modulus: bool = False


def Property(label: str, unit: str, meaning: str, modulus: bool = False) -> Any:
    """A Response field that is a macro property: None unless the case produces it."""
    info = PropertyInfo(label=label, unit=unit, modulus=modulus)
    return Field(None, description=meaning, json_schema_extra={"property": info.model_dump()})


class Response(BaseModel):
    """run.json["response"]: the macro properties of one run and what they were measured on."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    case: str = Field(description="loading.case")
    shape: str = Field(description="the specimen's shape (box, cylinder, disc)")
    peak_reached: bool = Field(False, description="false: the run ended before the failure peak")
    peak_step: int | None = Field(None, description="the step of the failure peak")
    peak_stress_Pa: float | None = Property("peak stress", "Pa", "the failure peak at the end of the loading branch")
    strain_at_peak: float | None = Property("strain at peak", "1", "axial strain at the failure peak")
    youngs_modulus_Pa: float | None = Property("Young's modulus", "Pa", "stress over strain in the elastic window",
                                               modulus=True)
    poissons_ratio: float | None = Property("Poisson's ratio", "1",
                                            "minus lateral over axial strain in the elastic window")
    constrained_modulus_Pa: float | None = Property(
        "constrained modulus", "Pa", "stress over strain with lateral strain prevented, in the elastic window",
        modulus=True)
    lateral_stress_ratio: float | None = Property("lateral / axial stress (confined)", "1",
                                                  "slope of lateral against axial stress in the elastic window (K0)")
    first_break_stress_Pa: float | None = Property("first-break stress", "Pa",
                                                   "axial stress at the last row with every bond intact")
    tensile_strength_Pa: float | None = Property("tensile strength 2F/(pi D t)", "Pa",
                                                 "a disc between platens (the Brazilian test): 2 F_peak / (pi D t)")
    deviatoric_peak_Pa: float | None = Property("deviatoric stress at peak", "Pa",
                                                "triaxial: axial minus lateral stress at the failure peak")
    confining_stress_Pa: float | None = Field(None, description="triaxial: the confining stress the servo aimed at")
    confining_stress_held_Pa: float | None = Field(
        None, description="triaxial: the mean lateral stress over the axial loading, to the peak or the run's end")
    confining_stress_deviation: float | None = Field(
        None, description="triaxial: the lateral stress's largest relative departure from the confining stress there")
    consolidated_axial_stress_Pa: float | None = Field(
        None, description="triaxial: the axial stress when the axial loading starts (hydrostatic: the confining stress)")
    consolidation_steps: int | None = Field(None, description="triaxial: steps before the axial loading")
    fit_rows: int | None = Field(None, description="rows the moduli were fitted over")
    fit_window: dict[str, Any] | None = Field(None, description="the elastic window: basis, stress, fractions, "
                                              "rows, strain range (loadcases/measures.py elastic_fit)")
    geometry: dict[str, Any] = Field(description="the carved shape the stress is divided by (ShapeGeometry)")


#: every macro property, in Response's order: name -> label, unit, modulus
PROPERTIES: dict[str, PropertyInfo] = {
    name: PropertyInfo(**field.json_schema_extra["property"]) for name, field in Response.model_fields.items()
    if isinstance(field.json_schema_extra, dict) and "property" in field.json_schema_extra}


def response_table(df: pd.DataFrame, scenario, geometry) -> pd.DataFrame:
    """The stress-strain table (response.parquet): one row per dataset row, as the case measures it."""
    module = case_module(scenario.loading.case)
    strain, stress = module.axial(df, geometry, scenario)
    out = pd.DataFrame({"step": df["step"].to_numpy(np.int64), "time_s": df["time_s"].to_numpy(float),
                        "axial_strain": strain, "axial_stress_Pa": stress})
    lateral = module.lateral(df, geometry, scenario)
    if lateral is not None:
        out["lateral_stress_Pa"] = lateral
    lateral_strain = module.lateral_strain(df, geometry, scenario)
    if lateral_strain is not None:
        out["lateral_strain"] = lateral_strain
    # a case's own columns (optional: triaxial's deviatoric stress, volumetric strain, stage)
    for name, values in getattr(module, "extra_columns", lambda *_: {})(df, geometry, scenario).items():
        out[name] = values
    return out


def produced_properties(case: str, shape: str) -> tuple[str, ...]:
    """The properties `properties` gives a value for under this load case and shape (None only when a fit
    has too few rows, the run ends before a peak property exists, or the engine does not report the
    gauge's radial strain): what `demcross calibrate` may take as a target."""
    return tuple(case_module(case).produced_properties(shape))


def curve(table: pd.DataFrame, df: pd.DataFrame) -> Curve:
    """The response table as the cases measure it, with the intact-bond counts where every row has one."""
    intact = df["bonds_intact"] if "bonds_intact" in df else None
    intact = None if intact is None or intact.isna().any() else intact.to_numpy(float)
    optional = {name: table[column].to_numpy(float) if column in table else None
                for name, column in (("lateral_stress", "lateral_stress_Pa"), ("lateral_strain", "lateral_strain"))}
    return Curve.of(table["step"].to_numpy(), table["axial_strain"].to_numpy(float),
                    table["axial_stress_Pa"].to_numpy(float), intact, **optional)


def properties(table: pd.DataFrame, df: pd.DataFrame, scenario, geometry) -> dict:
    """run.json["response"] (a Response, as JSON-ready data): the peak, then the case's own properties."""
    measured = curve(table, df)
    row = measured.peak_row
    peak = {} if row is None else {"peak_reached": True, "peak_step": int(measured.steps[row]),
                                   "peak_stress_Pa": measured.peak_stress,
                                   "strain_at_peak": float(measured.strain[row])}
    own = case_module(scenario.loading.case).properties(measured, geometry, scenario)
    # a case may define its peak otherwise (triaxial: of the deviatoric stress, over the axial stage)
    return Response(case=scenario.loading.case, shape=geometry.shape, geometry=geometry.as_dict(),
                    **{**peak, **own}).model_dump(mode="json")


def specimen_geometry(specimen):
    """The specimen's ShapeGeometry (demcross.shapes), measured as a box where the build did not record one."""
    geometry = (specimen.extra or {}).get("geometry")
    if geometry is not None:
        return geometry
    from .shapes import geometry as measure, region

    lo, hi = region(specimen.positions, specimen.radii, specimen.box)
    return measure("box", specimen.positions, specimen.radii, lo, hi)


def write(df: pd.DataFrame, scenario, specimen, run_dir: Path) -> dict:
    """response.parquet and response.csv (each whole or not at all); returns run.json's "response"."""
    geometry = specimen_geometry(specimen)
    table = response_table(df, scenario, geometry)
    run = RunDir(Path(run_dir))
    with atomic.replacing(run.response_parquet) as f:
        table.to_parquet(f, index=False)
    with atomic.replacing(run.response_csv, text=True) as f:
        table.to_csv(f, index=False, float_format="%.17g")
    return properties(table, df, scenario, geometry)


def summary_lines(props) -> list[str]:
    """run.json["response"] as `demcross show` prints it (every value with 4 significant digits): the
    properties the case produces, and those of the others that hold a value; fit_window by its basis."""
    if not isinstance(props, dict) or not props:
        return []
    case, shape = props.get("case"), props.get("shape")
    try:
        produced = produced_properties(case, shape) if isinstance(case, str) else PROPERTIES
    except InputError:  # a run.json of a case this demcross does not know: every property it holds
        produced = PROPERTIES
    shown = {k: v for k, v in props.items() if k not in ("case", "shape", "geometry", "fit_window")
             and (k not in PROPERTIES or k in produced or v is not None)}
    if isinstance(props.get("fit_window"), dict):
        shown["fit_window"] = props["fit_window"].get("basis")
    values = ", ".join(f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}" for k, v in shown.items())
    return [f"response   {case} on a {shape}: {values}"]
