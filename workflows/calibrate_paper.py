"""Calibrate the `paper` preset: search the smallest change to `paper-literal` that follows the narrative.

    .venv/bin/python workflows/calibrate_paper.py OUT_DIR [--stage motion|scale|fine|focus|all] [--jobs N]
    .venv/bin/python workflows/calibrate_paper.py OUT_DIR --check-preset

Every candidate is the `paper-literal` preset plus a few `--set` overrides, run on the reference engine
through demcross.runner.execute into OUT_DIR/runs/<tag> (a finished run is reused, so an interrupted
search resumes), then checked against the milestones of validation/milestones.py, against the deepest
platen penetration relative to the sphere's radius (raw/series.csv of the reference solver) and against
dt / stability limit. OUT_DIR/results-<stage>.csv and .md hold one row per candidate (the table is also
printed); the chosen candidate and its perturbed realisations go to ensemble-<stage>.csv/.md and
chosen.json. docs/calibration.md quotes these tables.

Stages (each an explicit grid, so the search is reproducible):
  motion  the paper's law untouched; only the platen motion (acceleration or constant velocity);
  scale   a lighter material (the dynamics depend on k/rho only, so this is one scale factor on all
          stiffnesses with the forces kept at the paper's scale) times a stiffer wall, over the
          accelerations that leave the platens apart at step 100;
  fine, focus  finer grids where `scale` came closest to the narrative.
The initial gap is not searched: it makes the platens touch the specimen half-way between steps 9 and 10.

--check-preset reruns the shipped `paper` preset from its TOML, with symplectic Euler and with dt / 2.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

from demcross.errors import DemcrossError
from demcross.law import platen_travel
from demcross.runner import RunRequest, execute
from demcross.scenario import load_scenario
from demcross.validation.milestones import MILESTONES, evaluate_run

BASE_PRESET = "paper-literal"
PAPER_DENSITY = 1000.0
PAPER_STIFFNESS = 1000.0
DT = 0.001
CONTACT_STEP = 10
# Engines differ in how they treat a sphere whose centre a platen passes (LIGGGHTS' two-sided mesh pulls
# it back): the preset keeps a margin below that point.
PENETRATION_LIMIT = 0.8
# A stiffer wall or a lighter sphere shortens the stability limit; beyond half of it a contact is
# resolved by fewer than ~6 steps per period and the engines' integrators part ways.
DT_OVER_LIMIT_MAX = 0.5


@dataclass(frozen=True)
class Candidate:
    stage: str
    motion: str = "accelerate"
    rate: float = 0.001  # acceleration (m/s^2) or velocity (m/s)
    density: float = PAPER_DENSITY  # kg/m^3; the dynamics depend on k/rho only
    wall_stiffness: float = PAPER_STIFFNESS  # N/m^3
    perturbation: float = 0.0  # m, ensemble members only
    seed: int = 0

    @property
    def gap(self) -> float:
        """Initial gap so that the platens first touch the specimen half-way between steps 9 and 10."""
        t_touch = (CONTACT_STEP - 0.5) * DT
        travel = float(platen_travel(t_touch, self.motion, self.rate, self.rate))
        return float(f"{travel:.3g}")

    @property
    def density_scale(self) -> float:
        """S: the same dynamics as every stiffness times S at the paper's density."""
        return PAPER_DENSITY / self.density

    @property
    def wall_factor(self) -> float:
        return self.wall_stiffness / PAPER_STIFFNESS

    @property
    def tag(self) -> str:
        rate = "a" if self.motion == "accelerate" else "v"
        tag = f"{rate}{self.rate:g}_rho{self.density:g}_kw{self.wall_stiffness:g}"
        return tag + (f"_seed{self.seed}" if self.perturbation else "")

    def settings(self) -> list[str]:
        sets = [f'loading.motion="{self.motion}"', f"loading.platen_gap={self.gap!r}"]
        sets.append(f"loading.acceleration={self.rate!r}" if self.motion == "accelerate"
                    else f"loading.velocity={self.rate!r}")
        if self.density != PAPER_DENSITY:
            sets.append(f"law.density={self.density!r}")
        if self.wall_stiffness != PAPER_STIFFNESS:
            sets.append(f"law.wall_stiffness={self.wall_stiffness!r}")
        if self.perturbation:
            sets += [f"specimen.perturbation={self.perturbation!r}", f"specimen.seed={self.seed}"]
        return sets


STAGES = ("motion", "scale", "fine", "focus")
# The chosen candidate rerun with every centre moved at random by this much (0.1 % of the smallest
# radius): how robust its milestones are to round-off-sized differences, as between engines.
ENSEMBLE_PERTURBATION = 1e-6
ENSEMBLE_SEEDS = (1, 2, 3, 4, 5)


def grid(stage: str) -> list[Candidate]:
    if stage == "motion":
        accel = [Candidate("motion", "accelerate", a) for a in (0.001, 0.01, 0.1, 0.5, 1.0, 2.0, 3.0, 4.0)]
        veloc = [Candidate("motion", "velocity", v) for v in (0.01, 0.03, 0.1, 0.2, 0.3)]
        return accel + veloc
    if stage == "scale":
        return [Candidate("scale", "accelerate", a, rho, kw)
                for rho in (1000.0, 100.0, 30.0, 10.0) for kw in (1e3, 1e4, 3e4) for a in (2.0, 3.0, 4.0)]
    if stage == "fine":
        return [Candidate("fine", "accelerate", a, rho, kw)
                for rho in (30.0, 20.0, 15.0, 10.0) for kw in (1e4, 2e4) for a in (3.5, 3.75, 4.0)]
    if stage == "focus":
        return [Candidate("focus", "accelerate", a, rho, kw)
                for rho in (50.0, 30.0, 25.0) for kw in (3e4, 4e4) for a in (3.6, 3.7, 3.8)]
    raise SystemExit(f"unknown stage {stage!r}")


def run_candidate(c: Candidate, out: Path) -> dict:
    run_dir = out / "runs" / c.tag
    meta_path = run_dir / "run.json"
    reused = False
    if meta_path.is_file() and json.loads(meta_path.read_text()).get("status") == "ok" and \
            json.loads(meta_path.read_text()).get("overrides") == c.settings():
        reused = True
    else:
        scenario = load_scenario(BASE_PRESET, c.settings())
        try:
            execute(RunRequest(scenario=scenario, engine="reference", out=run_dir, force=True, quiet=True,
                               scenario_source=BASE_PRESET, overrides=c.settings()))
        except DemcrossError as exc:  # e.g. dt above the stability limit: a row that says so
            return {**describe(c), "error": str(exc).splitlines()[0][:160]}
    meta = json.loads(meta_path.read_text())
    result = evaluate_run(run_dir)
    row = describe(c)
    for m in MILESTONES:
        row[m.name] = result["milestones"][m.name]["step"]
    row.update({
        "first_break": result["first_break_step"],
        **{f"broken_{s}": round(v, 4) for s, v in result["broken_fraction_at"].items() if s in (50, 75, 100)},
        "max_pen_ratio": round(result["max_penetration_ratio"], 3),
        "milestones_ok": result["all_ok"],
        "meets": bool(result["all_ok"] and result["max_penetration_ratio"] < PENETRATION_LIMIT
                      and meta["stability"]["dt_over_limit"] <= DT_OVER_LIMIT_MAX),
        "milestone_error": sum(abs(result["milestones"][m.name]["step"] - m.target_step)
                               if result["milestones"][m.name]["step"] is not None else 100
                               for m in MILESTONES),
        "dt_over_limit": round(meta["stability"]["dt_over_limit"], 3),
        "solve_s": round(meta["timings_s"]["solve"], 2),
        "reused": reused,
        "error": "",
    })
    return row


def describe(c: Candidate) -> dict:
    return {"stage": c.stage, "tag": c.tag, "motion": c.motion, "rate": c.rate, "gap_m": c.gap,
            "density_scale": c.density_scale, "density": c.density, "wall_factor": c.wall_factor,
            "wall_stiffness": c.wall_stiffness}


COLUMNS = ["stage", "tag", "motion", "rate", "gap_m", "density_scale", "density", "wall_factor",
           "wall_stiffness", *[m.name for m in MILESTONES], "first_break", "broken_50", "broken_75",
           "broken_100", "max_pen_ratio", "milestones_ok", "meets", "milestone_error", "dt_over_limit",
           "solve_s", "reused", "error"]


def choose(rows: list[dict]) -> dict | None:
    """Among the candidates that meet every criterion: milestones closest to their target steps, then
    the smallest departure from the paper's density and wall stiffness."""
    ok = [r for r in rows if r.get("meets")]
    if not ok:
        return None
    return min(ok, key=lambda r: (r["milestone_error"],
                                  math.log(r["density_scale"]) + math.log(r["wall_factor"])))


def candidate_of(row: dict, **changes) -> Candidate:
    base = dict(stage=row["stage"], motion=row["motion"], rate=float(row["rate"]),
                density=float(row["density"]), wall_stiffness=float(row["wall_stiffness"]))
    return Candidate(**{**base, **changes})


def print_table(rows: list[dict]) -> None:
    head = ["tag", "gap_m", *[m.name for m in MILESTONES], "broken_75", "broken_100", "max_pen_ratio",
            "meets", "dt_over_limit", "solve_s"]
    short = {"breaking_starts": "start", "large_part_broken": "large", "max_pen_ratio": "pen/r",
             "broken_75": "br75", "broken_100": "br100", "dt_over_limit": "dt/lim", "solve_s": "solve_s"}
    names = [short.get(h, h) for h in head]
    print(" | ".join(f"{n:>9}" if i else f"{n:<18}" for i, n in enumerate(names)))
    for r in rows:
        if r.get("error"):
            print(f"{r['tag']:<18} | {r['error']}")
            continue
        cells = []
        for i, h in enumerate(head):
            v = r.get(h)
            cells.append(f"{str(v):<18}" if i == 0 else f"{v if v is not None else '-'!s:>9}")
        print(" | ".join(cells))


def markdown_table(rows: list[dict]) -> str:
    head = ["stage", "motion", "rate", "gap_m", "density", "wall_stiffness",
            *[m.name for m in MILESTONES], "broken_75", "broken_100", "max_pen_ratio", "dt_over_limit", "meets"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        if r.get("error"):
            lines.append(f"| {r['stage']} | {r['motion']} | {r['rate']} | {r['gap_m']} | {r['density']:g} | "
                         f"{r['wall_stiffness']:g} | {r['error']} |")
            continue
        cells = [r.get(h) for h in head]
        lines.append("| " + " | ".join("-" if c is None else (f"{c:g}" if isinstance(c, float) else str(c))
                                       for c in cells) + " |")
    return "\n".join(lines) + "\n"


def run_all(candidates: list[Candidate], out: Path, jobs: int) -> list[dict]:
    with ThreadPoolExecutor(max_workers=max(1, jobs)) as pool:
        return list(pool.map(lambda c: run_candidate(c, out), candidates))


def write_rows(rows: list[dict], out: Path, name: str) -> None:
    with open(out / f"{name}.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=COLUMNS, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
    (out / f"{name}.md").write_text(markdown_table(rows))


# The shipped preset, rerun from its TOML, and two variants that show how much the milestones depend on
# the integration: ESyS-Particle's symplectic Euler instead of velocity Verlet, and half the time step.
PRESET_CHECKS = {
    "paper preset": [],
    "symplectic Euler": ['engines.reference.integrator="symplectic-euler"'],
    "dt / 2": ["time.dt=0.0005", "time.steps=200", "output.snapshots=[20, 100, 150, 200]"],
}


def sphere_overlaps(run_dir: Path, step: int) -> tuple[int, float]:
    """Pairs of spheres overlapping by more than the smaller radius at a snapshot step, and the deepest
    overlap / smaller radius: the same pass-through as a platen's, between two spheres."""
    import numpy as np
    import pandas as pd
    from scipy.spatial import cKDTree

    r = pd.read_csv(run_dir / "inputs" / "particles.csv")["r"].to_numpy()
    x = np.load(run_dir / "raw" / f"snapshot_{step:06d}.npz")["positions"]
    pairs = cKDTree(x).query_pairs(2 * r.max(), output_type="ndarray")
    i, j = pairs[:, 0], pairs[:, 1]
    ratio = (r[i] + r[j] - np.linalg.norm(x[i] - x[j], axis=1)) / np.minimum(r[i], r[j])
    return int((ratio > 1).sum()), float(ratio.max())


def overlap_columns(run_dir: Path, stride: int) -> dict:
    cols = {}
    for step in (50, 75, 100):
        n, deepest = sphere_overlaps(run_dir, step * stride)
        cols[f"pairs_past_radius_{step}"] = n
        cols[f"max_overlap_ratio_{step}"] = round(deepest, 2)
    return cols


def check_preset(out: Path) -> list[dict]:
    import pandas as pd

    from demcross.validation.milestones import evaluate, max_penetration_ratio

    rows = []
    for label, sets in PRESET_CHECKS.items():
        run_dir = out / "preset" / label.replace(" ", "-").replace("/", "half")
        t0 = time.perf_counter()
        execute(RunRequest(scenario=load_scenario("paper", sets), engine="reference", out=run_dir,
                           force=True, quiet=True, scenario_source="paper", overrides=sets))
        wall = time.perf_counter() - t0
        meta = json.loads((run_dir / "run.json").read_text())
        df = pd.read_parquet(run_dir / "dataset.parquet")
        stride = round(DT / meta["scenario"]["time"]["dt"])  # steps per step of the paper
        if stride > 1:  # back to the paper's step numbers
            df = df[df["step"] % stride == 0].assign(step=lambda d: d["step"] // stride).reset_index(drop=True)
        result = evaluate(df, meta["specimen"]["bonds"])
        rows.append({"check": label, **{m.name: result["milestones"][m.name]["step"] for m in MILESTONES},
                     "broken_75": round(result["broken_fraction_at"][75], 4),
                     "broken_100": round(result["broken_fraction_at"][100], 4),
                     "max_pen_ratio": round(max_penetration_ratio(run_dir), 3),
                     "peak_top_force_N": float(f"{df['top_force_N'].max():.3g}"),
                     "peak_bottom_force_N": float(f"{df['bottom_force_N'].max():.3g}"),
                     **overlap_columns(run_dir, stride),
                     "all_ok": result["all_ok"], "dt_over_limit": round(meta["stability"]["dt_over_limit"], 3),
                     "solve_s": round(meta["timings_s"]["solve"], 2), "wall_s": round(wall, 2)})
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("out", type=Path, help="folder for the runs and the result tables")
    ap.add_argument("--stage", choices=[*STAGES, "all"], default="all")
    ap.add_argument("--jobs", type=int, default=1, help="runs at once (each is one process)")
    ap.add_argument("--check-preset", action="store_true",
                    help="only rerun the shipped `paper` preset and its integration variants")
    ap.add_argument("--list-candidates", action="store_true",
                    help="print the stage's candidates as JSON (tag, run folder, --set overrides) and stop: "
                         "workflows/calibrate.smk runs them as separate jobs")
    args = ap.parse_args(argv)
    if args.list_candidates:
        stages = list(STAGES) if args.stage == "all" else [args.stage]
        print(json.dumps([{"tag": c.tag, "settings": c.settings()} for st in stages for c in grid(st)]))
        return 0
    out = args.out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    if args.check_preset:
        checks = check_preset(out)
        head = list(checks[0])
        table = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        table += ["| " + " | ".join("-" if r[h] is None else str(r[h]) for h in head) + " |" for r in checks]
        (out / "preset-checks.md").write_text("\n".join(table) + "\n")
        print("\n".join(table))
        (out / "preset-checks.json").write_text(json.dumps(checks, indent=2) + "\n")
        return 0 if checks[0]["all_ok"] else 1
    stages = list(STAGES) if args.stage == "all" else [args.stage]
    t0 = time.perf_counter()
    rows = run_all([c for s in stages for c in grid(s)], out, args.jobs)
    write_rows(rows, out, f"results-{args.stage}")
    print_table(rows)
    print(f"\n{len(rows)} candidates, {sum(not r.get('reused', False) for r in rows)} run now, "
          f"{time.perf_counter() - t0:.0f} s wall time; tables in {out}/results-{args.stage}.csv/.md")
    best = choose(rows)
    if best is None:
        print(f"no candidate meets every milestone with penetration / radius < {PENETRATION_LIMIT} "
              f"and dt / stability limit <= {DT_OVER_LIMIT_MAX}")
        return 1
    chosen = candidate_of(best)
    print(f"\nchosen: {best['tag']}  = paper-literal with --set " + " --set ".join(chosen.settings()))
    members = [candidate_of(best, stage="ensemble", perturbation=ENSEMBLE_PERTURBATION, seed=k)
               for k in ENSEMBLE_SEEDS]
    ensemble = run_all(members, out, args.jobs)
    write_rows([best, *ensemble], out, f"ensemble-{args.stage}")
    print(f"\nits ensemble (centres moved at random by {ENSEMBLE_PERTURBATION:g} m):")
    print_table(ensemble)
    for key in [m.name for m in MILESTONES] + ["max_pen_ratio"]:
        values = [r[key] for r in [best, *ensemble]]
        shown = [v for v in values if v is not None]
        print(f"  {key:18s} {min(shown) if shown else '-'} .. {max(shown) if shown else '-'}"
              f"{'  (not reached in some)' if None in values else ''}")
    robust = all(r.get("meets") for r in ensemble)
    print(f"every ensemble member meets the criteria: {robust}")
    (out / "chosen.json").write_text(json.dumps({"chosen": best, "settings": chosen.settings(),
                                                 "ensemble": ensemble, "robust": robust}, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
