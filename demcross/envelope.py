"""Strength envelopes (issue 27): peak strength against confinement, the Mohr-Coulomb and Hoek-Brown fits.

`demcross envelope CAMPAIGN.toml --out DIR` runs a triaxial scenario at each confining stress of a small
campaign file, as one pipeline (workflows/envelope.smk: runs.smk's rule, one `demcross run` per
confinement x realisation), and fits the envelope to the peaks:

    scenario = "pbm-envelope-smoke"       # a preset, or a scenario TOML, with loading.case = "triaxial"
    confining_stress_Pa = [5e6, 2e7, 4e7] # one run (per realisation) at each; at least 2, all different
    realisations = 2                      # runs per confinement: 0 as written, 1.. with perturbed centres
    perturbation = 1e-9                   # m, the centres' displacement of realisations 1.. (runs.smk's)
    set = ["law.bond_friction_angle=30.0"]  # optional: overrides of every run (`demcross run --set`)
    unconfined = true                     # optional: also the point sigma_3 = 0, the scenario as a UCS test

Each run gives one point (sigma_3, sigma_1): sigma_3 the confining stress the servo walls actually held
(run.json["response"]["confining_stress_held_Pa"], the mean lateral stress up to the peak), sigma_1 the
axial stress at the peak of the deviatoric stress (`peak_stress_Pa`). A run that failed or did not reach
its peak gives no point and is listed.

The fits, in principal stresses (compression positive), both linear least squares, no starting guess:

* Mohr-Coulomb: sigma_1 = sigma_c + q sigma_3 with q = (1 + sin phi) / (1 - sin phi); hence
  sin phi = (q - 1) / (q + 1) and the cohesion c = sigma_c / (2 sqrt q) (= sigma_c (1 - sin phi) / (2 cos phi)).
* Hoek-Brown for intact rock (s = 1, a = 1/2): sigma_1 = sigma_3 + sigma_ci sqrt(m_i sigma_3 / sigma_ci + 1).
  Hoek & Brown's linearisation, (sigma_1 - sigma_3)^2 = sigma_ci^2 + m_i sigma_ci sigma_3 (intercept
  sigma_ci^2, slope m_i sigma_ci), gives the start; the fit then minimises the residuals in sigma_1, as the
  Mohr-Coulomb one does (scipy's least_squares), so that its covariance is the peaks' scatter.

Their uncertainty, two ways: the **ensemble spread**, the sample standard deviation of the parameters fitted
to each realisation's points alone (realisation r at every confinement: what another specimen of the same
packing law would give); and the **standard error** of the fit to all points (the least-squares covariance
s^2 (X^T X)^-1, carried to c, phi, sigma_ci, m_i by their derivatives), which needs more points than two (the Hoek-Brown one: the Gauss-Newton covariance s^2 (J^T J)^-1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, Strict, field_validator

from .rundir import RunDir

Float = Annotated[float, Strict()]
Int = Annotated[int, Strict()]
Str = Annotated[str, Strict()]


class CampaignSpec(BaseModel):
    """The campaign file of `demcross envelope`."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    scenario: Str = Field(..., min_length=1, description="a preset name or a scenario TOML file, "
                                                         "loading.case = 'triaxial'")
    confining_stress_Pa: list[Float] = Field(..., min_length=2, max_length=50,
                                             description="Pa, the confinements: at least 2, each > 0, all different")
    realisations: Int = Field(1, ge=1, le=100, description="runs per confinement")
    perturbation: Float = Field(1e-9, gt=0, description="m, the centres' displacement of realisations 1..")
    unconfined: Annotated[bool, Strict()] = Field(False, description="also the unconfined point (sigma_3 = 0): the scenario run as a UCS "
                                                "test, loading.case = 'platens' without the servo's fields")
    set: list[Str] = Field([], max_length=50, description="scenario overrides for every run, as `demcross run "
                                                      "--set` takes them (e.g. 'law.bond_friction_angle=30.0')")

    @field_validator("confining_stress_Pa")
    @classmethod
    def _positive_and_distinct(cls, values):
        return checked_confinements(values)


def checked_confinements(values: list[float]) -> list[float]:
    """An envelope's confinements, sorted; ValueError (a pydantic validator's message) unless each is > 0 and
    none is given twice (a campaign's and a calibration's envelope alike)."""
    for v in values:
        if not v > 0:
            raise ValueError(f"{v!r}: every confining stress must be > 0 (a triaxial run's servo walls hold it)")
    if len(set(values)) != len(values):
        raise ValueError(f"{values!r}: a confining stress is given twice")
    return sorted(values)


@dataclass(frozen=True)
class Point:
    """One run's peak: sigma_3 held, sigma_1 at the peak, and which run."""

    confining_stress_Pa: float  # the campaign's target
    sigma3_Pa: float  # held by the servo walls
    sigma1_Pa: float
    realisation: int


def _line(x: np.ndarray, y: np.ndarray) -> tuple[float, float, np.ndarray | None]:
    """Least-squares y = a + b x: (a, b, covariance of (a, b), None when there are only 2 points)."""
    if len(x) < 2 or np.ptp(x) == 0:
        raise ValueError("a fit needs points at two different confinements at least")
    design = np.column_stack([np.ones_like(x), x])
    (a, b), *_ = np.linalg.lstsq(design, y, rcond=None)
    dof = len(x) - 2
    if dof == 0:
        return float(a), float(b), None
    residual = y - (a + b * x)
    s2 = float(residual @ residual) / dof
    return float(a), float(b), s2 * np.linalg.inv(design.T @ design)


def _carried(gradient: list[tuple[float, float]], cov: np.ndarray | None) -> list[float | None]:
    """Standard errors of functions of (a, b) from their gradients and the covariance of (a, b)."""
    if cov is None:
        return [None] * len(gradient)
    return [float(math.sqrt(max(float(np.array(g) @ cov @ np.array(g)), 0.0))) for g in gradient]


def mohr_coulomb(sigma3, sigma1) -> dict:
    """Mohr-Coulomb fit of peaks: {ucs_Pa (sigma_c), slope (q), friction_angle_deg, cohesion_Pa} with the
    standard error of each (None with two points). A slope below 1 is a negative friction angle; a slope <= 0
    has no angle (None)."""
    x, y = np.asarray(sigma3, float), np.asarray(sigma1, float)
    a, q, cov = _line(x, y)
    fit = {"ucs_Pa": a, "slope": q, "friction_angle_deg": None, "cohesion_Pa": None}
    errors = _carried([(1.0, 0.0), (0.0, 1.0)], cov)
    err = {"ucs_Pa": errors[0], "slope": errors[1], "friction_angle_deg": None, "cohesion_Pa": None}
    if q > 0:
        fit["friction_angle_deg"] = math.degrees(math.asin((q - 1) / (q + 1)))
        fit["cohesion_Pa"] = a / (2 * math.sqrt(q))
        # d phi / d q = 1 / ((q + 1) sqrt q); d c / d a = 1 / (2 sqrt q), d c / d q = -a / (4 q^1.5)
        dphi, dc = _carried([(0.0, 1 / ((q + 1) * math.sqrt(q))), (1 / (2 * math.sqrt(q)), -a / (4 * q ** 1.5))], cov)
        err["friction_angle_deg"] = None if dphi is None else math.degrees(dphi)
        err["cohesion_Pa"] = dc
    return {**fit, "standard_error": err, "points": len(x)}


def hoek_brown(sigma3, sigma1) -> dict:
    """Hoek-Brown fit (intact: s = 1, a = 1/2) of peaks: {sigma_ci_Pa, m_i} with their standard errors (None
    with two points). No fit (both None) when the linearised intercept sigma_ci^2 comes out <= 0, or m_i
    sigma_3 / sigma_ci + 1 would be negative at a point."""
    from scipy.optimize import least_squares

    x, y1 = np.asarray(sigma3, float), np.asarray(sigma1, float)
    a, b, _ = _line(x, (y1 - x) ** 2)
    none = {"sigma_ci_Pa": None, "m_i": None, "standard_error": {"sigma_ci_Pa": None, "m_i": None}, "points": len(x)}
    if a <= 0:
        return {**none, "why_none": f"the linearised intercept sigma_ci^2 = {a:.4g} Pa^2 is not positive"}
    start = (math.sqrt(a), b / math.sqrt(a))
    if len(x) == 2:  # the envelope through both points: the linearised fit is exact
        return {**none, "sigma_ci_Pa": start[0], "m_i": start[1]}
    # Residuals in sigma_1, as the Mohr-Coulomb fit's (the linearised fit weighs the high confinements by
    # (sigma_1 - sigma_3)^2, so its covariance is not sigma_1's scatter); in units of the starting sigma_ci.
    scale = start[0]

    def residual(p):
        return (hoek_brown_sigma1(x, p[0] * scale, p[1]) - y1) / scale

    sol = least_squares(residual, [1.0, start[1]], bounds=([1e-12, -np.inf], [np.inf, np.inf]), x_scale="jac")
    sci, m = float(sol.x[0] * scale), float(sol.x[1])
    if np.any(m * x / sci + 1 < 0):
        return {**none, "why_none": f"m_i = {m:.4g}: m_i sigma_3 / sigma_ci + 1 < 0 at a confinement"}
    dof = len(x) - 2
    s2 = float(sol.fun @ sol.fun) / dof
    cov = s2 * np.linalg.inv(sol.jac.T @ sol.jac)
    err = {"sigma_ci_Pa": float(math.sqrt(cov[0, 0])) * scale, "m_i": float(math.sqrt(cov[1, 1]))}
    return {"sigma_ci_Pa": sci, "m_i": m, "standard_error": err, "points": len(x)}


def mohr_coulomb_sigma1(sigma3, cohesion: float, friction_angle_deg: float):
    """sigma_1 at failure on the Mohr-Coulomb envelope of cohesion c and friction angle phi: 2 c cos(phi) /
    (1 - sin(phi)) + sigma_3 (1 + sin(phi)) / (1 - sin(phi)). The peaks a calibration targets, one triaxial
    experiment per confinement, to calibrate to c and phi (docs/calibration.md)."""
    phi = math.radians(friction_angle_deg)
    s3 = np.asarray(sigma3, float)
    return (2 * cohesion * math.cos(phi) + s3 * (1 + math.sin(phi))) / (1 - math.sin(phi))


def hoek_brown_sigma1(sigma3, sigma_ci: float, m_i: float):
    """sigma_1 on the intact Hoek-Brown envelope."""
    s3 = np.asarray(sigma3, float)
    return s3 + sigma_ci * np.sqrt(np.maximum(m_i * s3 / sigma_ci + 1, 0.0))


FITTED = {"mohr_coulomb": ("ucs_Pa", "friction_angle_deg", "cohesion_Pa"), "hoek_brown": ("sigma_ci_Pa", "m_i")}


def _spread(values: list) -> float | None:
    """Sample standard deviation over realisations; None with fewer than two or a missing value."""
    if len(values) < 2 or any(v is None for v in values):
        return None
    return float(np.std(values, ddof=1))


def fit_envelope(points: list[Point]) -> dict:
    """Both fits to every point, and each parameter's ensemble spread over the realisations' own fits (those
    with points at two confinements at least)."""
    x = [p.sigma3_Pa for p in points]
    y = [p.sigma1_Pa for p in points]
    result = {"mohr_coulomb": mohr_coulomb(x, y), "hoek_brown": hoek_brown(x, y)}
    per_real = {}
    for real in sorted({p.realisation for p in points}):
        own = [p for p in points if p.realisation == real]
        if len({p.confining_stress_Pa for p in own}) >= 2:
            per_real[real] = {"mohr_coulomb": mohr_coulomb([p.sigma3_Pa for p in own], [p.sigma1_Pa for p in own]),
                              "hoek_brown": hoek_brown([p.sigma3_Pa for p in own], [p.sigma1_Pa for p in own])}
    for fit, names in FITTED.items():
        result[fit]["ensemble_spread"] = {n: _spread([r[fit][n] for r in per_real.values()]) for n in names}
        result[fit]["per_realisation"] = {str(real): {n: r[fit][n] for n in names} for real, r in per_real.items()}
    return result


# ----------------------------------------------------------------------------- the campaign as a pipeline

# The campaign's runs: runs.smk's layout runs/{scenario}/{label}/r{real}, one label per confinement.
# A scenario file's copy in the pipeline folder (its paths made absolute) is named by its content too: an edited
# file is a new folder of runs, never the old runs reused (the file is not a job parameter Snakemake checks).
SCENARIO_FILE = "scenario-{stem}-{digest}.toml"
UNCONFINED_LABEL = "unconfined"  # the run label of the unconfined point's runs
# what a case must produce for its runs to be points: sigma_1 at the peak of the deviatoric stress (a case
# with a deviatoric peak holds a confining stress, which its response records as confining_stress_held_Pa)
POINT_PROPERTIES = ("peak_stress_Pa", "deviatoric_peak_Pa")  # a scenario file's copy in the pipeline folder (its paths made absolute)


@dataclass
class Campaign:
    """A read and checked campaign: the spec, the scenario the pipeline runs (a preset name or its copy's
    file name in the pipeline folder) and the raw TOML of a scenario file (None for a preset)."""

    spec: CampaignSpec
    source: str  # what the user gave: preset name or the absolute path of the TOML
    scenario: str  # the pipeline's scenario name: the preset, or SCENARIO_FILE
    raw: dict | None
    engine: str
    unconfined: str | None = None  # the unconfined scenario's file name in the pipeline folder (spec.unconfined)
    unconfined_raw: dict | None = None

    def label(self, confining_stress: float) -> str:
        """The run folder's name of a confinement: its exact value (a rounded one could put two confinements
        in one folder)."""
        return f"sigma3-{float(confining_stress)!r}Pa"

    def overrides(self, confining_stress: float) -> dict[str, str]:
        """A run's overrides: the campaign's `set`, then its confining stress."""
        sets = (a.split("=", 1) for a in self.spec.set)
        return {**{k.strip(): v.strip() for k, v in sets}, "loading.confining_stress": repr(float(confining_stress))}

    def run_table(self) -> dict:
        """runs.smk's run table: a label per confinement, its overrides the campaign's and the confining stress
        (Snakemake reruns a finished run whose overrides changed: they are the job's parameters)."""
        return {self.label(s): {"engine": self.engine, "emulates": None, "overrides": self.overrides(s)}
                for s in self.spec.confining_stress_Pa}

    def config(self) -> dict:
        runs = self.run_table()
        confinements = list(runs)
        if self.unconfined:
            runs[UNCONFINED_LABEL] = {"engine": self.engine, "emulates": None, "scenario": self.unconfined,
                                      "overrides": {k: v for k, v in self.overrides(0.0).items()
                                                    if k != "loading.confining_stress"}}
        return {"runs": runs, "presets": [self.scenario], "realisations": self.spec.realisations,
                "perturbation": self.spec.perturbation, "confinements": confinements,
                "unconfined": self.unconfined}

    def run_folders(self) -> list[tuple[float, int, str]]:
        """(sigma_3 target, realisation, run folder) of every run: the unconfined one first."""
        from .pipeline import run_dir

        folders = [(0.0, real, run_dir(self.unconfined, UNCONFINED_LABEL, real))
                   for real in range(self.spec.realisations)] if self.unconfined else []
        return folders + [(s, real, run_dir(self.scenario, self.label(s), real))
                          for s in self.spec.confining_stress_Pa for real in range(self.spec.realisations)]


def load_campaign(path: Path, engine: str = "reference") -> Campaign:
    """Read a campaign file; every confinement's scenario is validated here (exit 2 before any run)."""
    import re

    from pydantic import ValidationError

    from .errors import InputError
    from .inputfile import MAX_TOML_BYTES, describe_path, read_text_file
    from .registry import engine_names
    from .scenario import (_read_toml, apply_overrides, format_validation_error, load_scenario, parse_override,
                           parse_toml, preset_names, resolve_paths, validate)

    label = str(path)
    if describe_path(Path(path)) == "does not exist":
        raise InputError(f"{label}: no such file")
    raw = parse_toml(read_text_file(Path(path), "campaign file", MAX_TOML_BYTES), label)
    try:
        spec = CampaignSpec.model_validate(raw)
    except ValidationError as exc:
        raise InputError(format_validation_error(label, exc)) from None
    if engine not in engine_names():
        raise InputError(f"--engine {engine!r}: unknown engine; known: {', '.join(engine_names())}")
    for item in spec.set:
        try:
            parse_override(item)
        except InputError as exc:
            raise InputError(f"{label}: set = {item!r}: {exc}") from None
    as_file = Path(path).resolve().parent / spec.scenario  # a file beside the campaign's, else a preset
    is_file = as_file.is_file() or spec.scenario not in preset_names()
    source = str(as_file) if is_file else spec.scenario
    where = f"{label}: scenario = {spec.scenario!r}"
    try:
        data, base, _ = _read_toml(source)
        for s in spec.confining_stress_Pa:
            sc = load_scenario(source, [*spec.set, f"loading.confining_stress={s!r}"])
    except InputError as exc:
        raise InputError(f"{where}: {exc}") from None
    from .loadcases import missing_parts, supported_cases
    from .registry import get_adapter
    from .response import produced_properties

    # a case that holds a confining stress and peaks: asked of the case's properties, not its name
    case, shape = sc.loading.case, sc.specimen.shape
    lacking = [p for p in POINT_PROPERTIES if p not in produced_properties(case, shape)]
    if lacking:
        raise InputError(f"{where}: loading.case = {case!r} on a {shape} does not give {', '.join(lacking)}: an "
                         "envelope is made of runs at a held confining stress (loading.case = 'triaxial', e.g. "
                         "the preset pbm-envelope-smoke)")
    adapter = get_adapter(engine)
    if missing_parts(adapter, case):
        raise InputError(f"--engine {engine!r}: it cannot run loading.case = {case!r} yet: its part for the "
                         f"{', '.join(missing_parts(adapter, case))} is not written (it runs: "
                         f"{', '.join(supported_cases(adapter))}; the reference engine runs every case)")
    import hashlib

    from .scenario import toml_text

    def file_name(raw: dict, stem: str) -> str:
        digest = hashlib.sha256(toml_text(raw).encode()).hexdigest()[:10]
        return SCENARIO_FILE.format(stem=re.sub(r"[^A-Za-z0-9_.-]", "_", stem)[:60], digest=digest)

    raw = resolve_paths(data, base)
    stem = Path(source).stem if is_file else source
    campaign = Campaign(spec, source, file_name(raw, stem), raw, engine) if is_file else \
        Campaign(spec, source, source, None, engine)
    if spec.unconfined:
        from .loadcases import case_module
        from .loadcases.platens import NAME as UNCONFINED_CASE

        ucs = dict(raw)
        # the scenario as a UCS test: the platens alone, the servo's fields (its case's FIELDS) gone
        ucs["loading"] = {k: v for k, v in (raw.get("loading") or {}).items()
                          if k not in getattr(case_module(case), "FIELDS", ())} | {"case": UNCONFINED_CASE}
        try:
            validate(apply_overrides(ucs, list(spec.set)), f"{where} as a UCS test (unconfined = true)")
        except InputError as exc:
            raise InputError(str(exc)) from None
        campaign.unconfined, campaign.unconfined_raw = file_name(ucs, f"{stem}-unconfined"), ucs
    return campaign


def highest_after_peak(run_dir: Path, response: dict) -> float | None:
    """The deviatoric stress after a run's peak where it exceeds the peak (None where it does not, or the
    run has no response table). The response's peak ends the loading branch at the first fall of 10 % below
    the running maximum (demcross/loadcases/measures.py): the failure of a bonded specimen, which softens
    after it; a packing that hardens again (bonds gone, friction taking the load) would give an envelope
    of its first wiggle instead of its strength."""
    import pandas as pd

    try:
        table = pd.read_csv(RunDir(run_dir).response_csv, usecols=["step", "deviatoric_stress_Pa"])
    except (OSError, ValueError):
        return None
    peak, step = response.get("deviatoric_peak_Pa"), response.get("peak_step")
    after = table.loc[table["step"] > step, "deviatoric_stress_Pa"].dropna()
    if peak is None or after.empty or not after.max() > peak:
        return None
    return float(after.max())


def run_points(out: Path, campaign: Campaign) -> tuple[list[dict], list[Point]]:
    """Every run of the campaign as a row (its status and peak), and the points of those that peaked. The
    unconfined run's sigma_3 is 0 (no walls) and its deviatoric peak its peak stress."""
    from .errors import InputError
    from .pipeline import PipelineDir
    from .records import RunRecord

    layout = PipelineDir(out)
    rows, points = [], []
    for s, real, rel in campaign.run_folders():
        run = RunDir(layout.path / rel)
        if not run.run_json.is_file():
            meta = {"status": "missing"}
        else:
            try:
                record = RunRecord.read(run.path)
            except InputError as exc:  # a damaged or foreign run.json: no point, said why
                meta = {"status": "unreadable", "error": str(exc)}
            else:
                meta = record.model_dump(mode="json")
        resp = {k: v for k, v in (meta.get("response") or {}).items() if v is not None}
        if s == 0.0 and resp.get("peak_stress_Pa") is not None:  # the unconfined run (confinements are > 0)
            resp.update(confining_stress_held_Pa=0.0, deviatoric_peak_Pa=resp["peak_stress_Pa"])
        row = {"confining_stress_Pa": s, "realisation": real, "run": rel, "status": meta.get("status"),
               **{k: resp.get(k) for k in ("confining_stress_held_Pa", "peak_stress_Pa", "deviatoric_peak_Pa",
                                           "strain_at_peak", "confining_stress_deviation", "youngs_modulus_Pa",
                                           "poissons_ratio")}}
        if meta.get("status") != "ok":
            row["why_no_point"] = f"the run's status is {meta.get('status')!r}" + (
                f": {meta['error']}" if meta.get("error") else "")
        elif not resp.get("peak_reached") or resp.get("peak_stress_Pa") is None:
            row["why_no_point"] = "the run ended before its peak (give the scenario more time.steps)"
        elif resp.get("confining_stress_held_Pa") is None:
            row["why_no_point"] = "the run reports no confining stress held"
        elif (later := highest_after_peak(run.path, resp)) is not None:
            row["why_no_point"] = (
                f"the deviatoric stress rose past the peak found at step {resp.get('peak_step')} "
                f"({resp.get('deviatoric_peak_Pa'):.4g} Pa) to {later:.4g} Pa: not yet the strength "
                "(a first fall of 10 % ended the loading branch, then it hardened); give it more time.steps")
        else:
            points.append(Point(s, float(resp["confining_stress_held_Pa"]), float(resp["peak_stress_Pa"]), real))
        rows.append(row)
    return rows, points


def envelope(path: Path, out: Path, engine: str = "reference", cores: int = 2, profile: str | None = None,
             slurm=None) -> dict:
    """Run the campaign (finished runs are reused) and write OUT/envelope.json, envelope.csv, report.html."""
    from .outdir import OutputFolder
    from .reproduce import checked_profile, open_pipeline

    campaign = load_campaign(Path(path), engine)
    OutputFolder.of(out, "envelope").check()  # before the controller is asked: nothing written on a refusal
    checked_profile(profile)
    with open_pipeline(out, "envelope") as layout:  # claimed (.demcross-output) and locked while it runs
        return _envelope(campaign, path, layout, engine, cores, profile, slurm)


def _envelope(campaign: Campaign, path: Path, layout, engine: str, cores: int, profile: str | None, slurm) -> dict:
    from . import atomic
    from .errors import EngineFailure
    from .scenario import toml_text
    from .reproduce import run_workflow

    out = layout.path
    if campaign.raw is not None:
        atomic.write_text(out / campaign.scenario, toml_text(campaign.raw))
    if campaign.unconfined_raw is not None:
        atomic.write_text(out / campaign.unconfined, toml_text(campaign.unconfined_raw))
    try:
        run_workflow("envelope.smk", layout, campaign.config(), cores=cores, profile=profile, slurm=slurm)
    except EngineFailure as exc:  # a lost job has its stand-in: it is a run without a point, listed
        import sys

        print(f"demcross: {exc}", file=sys.stderr)
    rows, points = run_points(out, campaign)
    peaked = sorted({p.confining_stress_Pa for p in points})
    if len(peaked) < 2:
        raise EngineFailure(f"{path}: {len(peaked)} confinement(s) gave a peak, an envelope needs 2; see the runs "
                            f"under {layout.runs_of()}: " + "; ".join(f"{r['run']}: {r['why_no_point']}" for r in rows
                                                                if "why_no_point" in r))
    result = {"scenario": campaign.spec.scenario, "engine": engine, "set": list(campaign.spec.set),
              "perturbation": campaign.spec.perturbation, "realisations": campaign.spec.realisations,
              "confining_stress_Pa": list(campaign.spec.confining_stress_Pa), "runs": rows,
              "points": len(points), **fit_envelope(points)}
    atomic.write_json(out / "envelope.json", result)
    atomic.write_text(out / "envelope.csv", csv_text(rows))
    atomic.write_text(out / "report.html", report_html(result, out))
    return result


CSV_COLUMNS = ("confining_stress_Pa", "realisation", "status", "confining_stress_held_Pa", "peak_stress_Pa",
               "deviatoric_peak_Pa", "strain_at_peak", "confining_stress_deviation", "youngs_modulus_Pa",
               "poissons_ratio", "run", "why_no_point")


def csv_text(rows: list[dict]) -> str:
    import csv
    import io

    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(CSV_COLUMNS)
    for r in rows:
        w.writerow(["" if r.get(c) is None else (repr(r[c]) if isinstance(r[c], float) else r[c]) for c in CSV_COLUMNS])
    return buf.getvalue()


def _fmt(value, scale: float = 1.0, digits: str = ".4g") -> str:
    return "" if value is None else format(value / scale, digits)


def report_html(result: dict, out: Path) -> str:
    """The envelope's report: the peaks with both fits, the Mohr circles with the Mohr-Coulomb line, each
    run's deviatoric stress against axial strain, and the tables."""
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pandas as pd

    MPa = 1e6
    ok = [r for r in result["runs"] if "why_no_point" not in r]
    s3 = np.array([r["confining_stress_held_Pa"] for r in ok])
    s1 = np.array([r["peak_stress_Pa"] for r in ok])
    mc, hb = result["mohr_coulomb"], result["hoek_brown"]
    fig, axes = plt.subplots(1, 3, figsize=(13.5, 4.0))
    ax = axes[0]
    ax.plot(s3 / MPa, s1 / MPa, "ko", label="peaks (sigma_3 held)")
    grid = np.linspace(0, s3.max() * 1.1, 100)
    ax.plot(grid / MPa, (mc["ucs_Pa"] + mc["slope"] * grid) / MPa, "C0-", label="Mohr-Coulomb")
    if hb["sigma_ci_Pa"] is not None:
        ax.plot(grid / MPa, hoek_brown_sigma1(grid, hb["sigma_ci_Pa"], hb["m_i"]) / MPa, "C1--", label="Hoek-Brown")
    ax.set(xlabel="sigma_3 (MPa)", ylabel="sigma_1 at the peak (MPa)", title="strength envelope")
    ax.legend(fontsize=8)
    ax = axes[1]
    theta = np.linspace(0, np.pi, 100)
    for a, b in zip(s3, s1):
        centre, radius = (a + b) / 2, (b - a) / 2
        ax.plot((centre + radius * np.cos(theta)) / MPa, radius * np.sin(theta) / MPa, "k-", lw=0.7)
    if mc["friction_angle_deg"] is not None:
        sigma = np.linspace(0, s1.max(), 50)
        ax.plot(sigma / MPa, (mc["cohesion_Pa"] + sigma * math.tan(math.radians(mc["friction_angle_deg"]))) / MPa,
                "C0-", label=f"c = {mc['cohesion_Pa'] / MPa:.3g} MPa, phi = {mc['friction_angle_deg']:.3g} deg")
        ax.legend(fontsize=8)
    ax.set(xlabel="normal stress (MPa)", ylabel="shear stress (MPa)", title="Mohr circles at the peaks")
    ax.set_aspect("equal")  # circles as circles: the line's tangency is what the eye checks
    ax.set_ylim(0, max((s1 - s3).max() / 2 * 1.4, 1e-12) / MPa)
    ax = axes[2]
    for r in ok:
        try:  # a run's table that is missing or unreadable leaves its curve out, not the report
            t = pd.read_csv(RunDir(out / r["run"]).response_csv)
        except (OSError, ValueError):
            continue
        stress = next((c for c in ("deviatoric_stress_Pa", "axial_stress_Pa") if c in t), None)
        if "axial_strain" in t and stress:  # the unconfined run's axial stress is its deviator
            if "stage" in t:  # a triaxial run: its axial stage
                t = t[t["stage"] == "axial"]
            deviator = t[stress]
            ax.plot(t["axial_strain"], deviator / MPa, lw=1,
                    label=f"{r['confining_stress_Pa'] / MPa:.3g} MPa r{r['realisation']}")
    ax.set(xlabel="axial strain (axial stage)", ylabel="sigma_1 - sigma_3 (MPa)", title="the runs")
    if ax.get_legend_handles_labels()[0]:  # no curve where no run left a response table
        ax.legend(fontsize=6)
    fig.tight_layout()
    png = io.BytesIO()
    fig.savefig(png, format="png", dpi=80)
    plt.close(fig)

    from .validation.report import table
    from .validation.templating import environment, png_data_uri

    def param_rows(fit: dict, names: dict[str, tuple[str, float]]) -> list[list[str]]:
        return [[label, _fmt(fit[n], scale), _fmt(fit["standard_error"].get(n), scale),
                 _fmt(fit["ensemble_spread"].get(n), scale)] for n, (label, scale) in names.items()]

    fits = table(["parameter", "fit", "standard error", "ensemble spread"],
                 param_rows(mc, {"cohesion_Pa": ("Mohr-Coulomb cohesion c (MPa)", MPa),
                                 "friction_angle_deg": ("Mohr-Coulomb friction angle phi (deg)", 1.0),
                                 "ucs_Pa": ("Mohr-Coulomb unconfined strength sigma_c (MPa)", MPa)})
                 + param_rows(hb, {"sigma_ci_Pa": ("Hoek-Brown sigma_ci (MPa)", MPa), "m_i": ("Hoek-Brown m_i", 1.0)}))
    runs = table(["sigma_3 target (MPa)", "realisation", "status", "sigma_3 held (MPa)", "largest departure (%)",
                  "sigma_1 peak (MPa)", "sigma_1 - sigma_3 peak (MPa)", "strain at peak (%)", "E (GPa)", "nu",
                  "no point because"],
                 [[_fmt(r["confining_stress_Pa"], MPa), str(r["realisation"]), str(r["status"]),
                   _fmt(r["confining_stress_held_Pa"], MPa), _fmt(r["confining_stress_deviation"], 0.01, ".3g"),
                   _fmt(r["peak_stress_Pa"], MPa), _fmt(r["deviatoric_peak_Pa"], MPa),
                   _fmt(r["strain_at_peak"], 0.01, ".3g"), _fmt(r["youngs_modulus_Pa"], 1e9),
                   _fmt(r["poissons_ratio"]), r.get("why_no_point", "")] for r in result["runs"]])
    return environment().get_template("envelope.html.j2").render(
        scenario=result["scenario"], engine=result["engine"], points=result["points"], runs=len(result["runs"]),
        confinements=len(result["confining_stress_Pa"]), realisations=result["realisations"],
        perturbation=f"{result.get('perturbation', 1e-9):g}", overrides=result.get("set", []), fits=fits,
        run_table=runs, figure_png=png_data_uri(png.getvalue()))
