"""The full load-case presets (ucs, brazilian, confined, tension) on every engine, as ensembles.

Each (preset, engine) is run as realisations the way workflows/runs.smk makes them: realisation 0 is the
preset as written, realisation r > 0 displaces every centre by `specimen.perturbation` = 1e-9 m, seeded
by `specimen.seed` = r. Every run goes through the real runner (benchmarks/common.run_case), one rank,
one thread. Per run: the macro properties of run.json["response"], the runner's solve time (the engine's
child process, start-up included) and the engine's own stepping time where it reports one, the wall
time and the machine load (`uptime`) before and after. Per (preset, engine): the ensemble mean and
sample standard deviation of each property and of the solve time, and the mean's difference from the
reference's mean.

Runs go realisation by realisation (every preset and engine once, then the second realisation, ...),
so an interrupted benchmark still has one of each; a run whose run.json says ok is not run again.

    nice -n 10 .venv/bin/python benchmarks/load_cases.py --out results/bench/load_cases \
        [--presets ucs,brazilian,confined,tension] [--realisations reference=3,liggghts=3,yade=2,esys=2] [--first 1]

Writes OUT/runs.csv (one row per run), OUT/summary.csv and OUT/table.md (printed too).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from common import engine_solve_seconds, host_record, run_case, uptime  # noqa: E402
from demcross.runs import read_run_meta  # noqa: E402

PRESETS = ("ucs", "brazilian", "confined", "tension")
REALISATIONS = {"reference": 3, "liggghts": 3, "yade": 2, "esys": 2}
ORDER = {name: k for k, name in enumerate(PRESETS + tuple(REALISATIONS) + ("reference~esys",))}
PERTURBATION = 1e-9  # m, as workflows/runs.smk
# the property each preset is run for, besides the peak
MAIN_PROPERTY = {"ucs": "youngs_modulus_Pa", "brazilian": "tensile_strength_Pa", "confined": "constrained_modulus_Pa",
                 "tension": "youngs_modulus_Pa"}
PROPERTIES = ("peak_stress_Pa", "strain_at_peak", "youngs_modulus_Pa", "tensile_strength_Pa", "constrained_modulus_Pa",
              "first_break_stress_Pa")


# realisation 0 of the Brazilian disc keeps these snapshots, for where its bonds broke (split_profile)
SPLIT_STEPS = {"brazilian": (3000, 3500, 4500, 6000)}
SPLIT_BAND = 0.1  # of the diameter, each side of the loaded diameter


def overrides(preset: str, realisation: int) -> list[str]:
    steps = SPLIT_STEPS.get(preset, ()) if realisation == 0 else ()
    sets = [f"output.snapshots=[{', '.join(map(str, steps))}]"]
    if realisation > 0:
        sets += [f"specimen.perturbation={PERTURBATION}", f"specimen.seed={realisation}"]
    return sets


def parse_realisations(text: str) -> dict[str, int]:
    out = {}
    for item in filter(None, text.split(",")):
        engine, _, count = item.partition("=")
        out[engine.strip()] = int(count)
    return out


# a run label -> (engine, the --set overrides of its law): the reference emulating ESyS-Particle's law is the
# oracle ESyS is held to (docs/esys.md)
EMULATING = "reference~esys"


def run_path(out: Path, preset: str, label: str, realisation: int) -> Path:
    return out / "runs" / preset / label.replace("~", "-emulating-") / f"r{realisation}"


def engine_of(label: str) -> tuple[str, list[str]]:
    if label == EMULATING:
        from demcross.adapters import emulation_overrides

        return "reference", emulation_overrides("esys")
    return label, []


def one_run(preset: str, label: str, realisation: int, out: Path) -> dict:
    engine, law = engine_of(label)
    run_dir = run_path(out, preset, label, realisation)
    before = uptime()
    done = run_dir / "run.json"
    if done.is_file() and read_run_meta(run_dir).get("status") == "ok":
        meta, wall, status, error, stepping = read_run_meta(run_dir), None, "ok", "", None
        reused = True
    else:
        res = run_case(engine, run_dir, law + overrides(preset, realisation), base=preset, ranks=1, threads=1,
                       timeout_s=3600)
        meta, wall, status, error, stepping = res.meta, res.wall_s, res.status, res.error, engine_solve_seconds(res)
        reused = False
    response = meta.get("response") or {}
    timings = meta.get("timings_s") or {}
    row = {"preset": preset, "engine": label, "realisation": realisation, "status": status, "error": error[:200],
           "reused": reused, "peak_reached": response.get("peak_reached"), "peak_step": response.get("peak_step"),
           "bonds_initial": (meta.get("specimen") or {}).get("bonds"),
           "bonds_intact_end": (meta.get("summary") or {}).get("bonds_intact_last"),
           "solve_s": timings.get("solve"), "engine_stepping_s": stepping, "total_s": timings.get("total"),
           "wall_s": wall, "uptime_before": before, "uptime_after": uptime()}
    row.update({name: response.get(name) for name in PROPERTIES})
    return row


def split_profile(run_dir: Path) -> list[dict]:
    """Where a disc's bonds broke, from its snapshots (engine-neutral: broken bonds per sphere): per snapshot,
    the share of the broken bonds' ends whose sphere started within SPLIT_BAND x D of the loaded diameter
    (the plane y = centre), against the share of all bonds' ends there (what bonds broken anywhere alike
    would give), and how far along the diameter (z) they reach."""
    from demcross.snapshots import read_particles_vtu

    meta = read_run_meta(run_dir)
    geometry = meta["response"]["geometry"]
    centre = 0.5 * (np.asarray(geometry["region_lo"]) + np.asarray(geometry["region_hi"]))
    diameter = geometry["diameter_m"]
    particles = pd.read_csv(run_dir / "inputs" / "particles.csv")
    bonds = pd.read_csv(run_dir / "inputs" / "bonds.csv")
    y0 = particles["y"].to_numpy(float)
    in_band = np.abs(y0 - centre[1]) < SPLIT_BAND * diameter
    ends = np.bincount(np.r_[bonds["i"], bonds["j"]], minlength=len(y0))
    response = pd.read_parquet(run_dir / "response.parquet")
    rows = []
    for vtu in sorted((run_dir / "snapshots").glob("step_*.vtu")):
        step = int(vtu.stem.split("_")[1])
        points, data = read_particles_vtu(vtu)
        broken = data["broken_bonds"].astype(float)
        z0 = points[:, 2] - data["displacement"][:, 2]
        hit = broken > 0
        at = response[response.step <= step].iloc[-1]
        rows.append({"step": step, "axial_strain": float(at.axial_strain), "axial_stress_Pa": float(at.axial_stress_Pa),
                     "broken_bonds": int(broken.sum() / 2),
                     "share_in_band": float(broken[in_band].sum() / broken.sum()) if broken.sum() else np.nan,
                     "share_of_all_bonds_in_band": float(ends[in_band].sum() / ends.sum()),
                     "band_z_reach": float((np.ptp(z0[hit & in_band]) / diameter) if np.any(hit & in_band) else 0.0)})
    return rows


def split_figure(run_dir: Path, target: Path, title: str) -> Path:
    """The disc's stress-strain curve and, per snapshot, its spheres at their starting place in the
    diametral plane (y, z), coloured by how many of their bonds have broken."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from demcross.snapshots import read_particles_vtu

    response = pd.read_parquet(run_dir / "response.parquet")
    frames = sorted((run_dir / "snapshots").glob("step_*.vtu"))
    fig, axes = plt.subplots(1, len(frames) + 1, figsize=(3.6 * (len(frames) + 1), 3.6))
    axes[0].plot(response.axial_strain, response.axial_stress_Pa, color="k", lw=1)
    axes[0].set(xlabel="axial strain", ylabel="axial stress F/(D t) [Pa]", title=title)
    for ax, vtu in zip(axes[1:], frames):
        step = int(vtu.stem.split("_")[1])
        points, data = read_particles_vtu(vtu)
        start = points - data["displacement"]
        broken = data["broken_bonds"]
        intact, hit = broken == 0, np.flatnonzero(broken > 0)
        ax.scatter(start[intact, 1] * 100, start[intact, 2] * 100, s=4, color="0.85")
        shown = ax.scatter(start[hit, 1] * 100, start[hit, 2] * 100, c=broken[hit], s=7, cmap="inferno_r",
                           vmin=0, vmax=4)
        at = response[response.step <= step].iloc[-1]
        axes[0].plot(at.axial_strain, at.axial_stress_Pa, "o", color="tab:red")
        ax.set(aspect="equal", xlabel="y at the start [cm]", ylabel="z at the start [cm]",
               title=f"step {step}, strain {at.axial_strain:.3f}\n{int(broken.sum() / 2)} bonds broken")
    fig.colorbar(shown, ax=axes[1:], label="bonds broken per sphere", shrink=0.8)
    target.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(target, dpi=90, bbox_inches="tight")
    plt.close(fig)
    return target


def summarise(runs: pd.DataFrame) -> pd.DataFrame:
    rows = []
    ok = runs[runs.status == "ok"]
    for (preset, engine), group in ok.groupby(["preset", "engine"], sort=False):
        row = {"preset": preset, "engine": engine, "runs": len(group),
               "peaks": int(group.peak_reached.fillna(False).astype(bool).sum())}
        for name in PROPERTIES + ("solve_s",):
            values = pd.to_numeric(group[name], errors="coerce").dropna().to_numpy(float)
            row[f"{name}_mean"] = float(values.mean()) if len(values) else np.nan
            row[f"{name}_sd"] = float(values.std(ddof=1)) if len(values) > 1 else np.nan
        rows.append(row)
    summary = pd.DataFrame(rows)
    # each engine against its oracle: ESyS against the reference emulating its law where that was run
    summary["oracle"] = [EMULATING if r.engine == "esys" and ((summary.preset == r.preset) & (summary.engine == EMULATING)).any()
                         else "reference" for _, r in summary.iterrows()]
    # the mean over the realisations both have (realisation r is the same specimen on every engine)
    for name in PROPERTIES:
        values = []
        for _, r in summary.iterrows():
            mine = ok[(ok.preset == r.preset) & (ok.engine == r.engine)].set_index("realisation")[name]
            theirs = ok[(ok.preset == r.preset) & (ok.engine == r.oracle)].set_index("realisation")[name]
            both = pd.concat([mine, theirs], axis=1, join="inner").apply(pd.to_numeric, errors="coerce").dropna()
            a, b = (both.iloc[:, k].mean() if len(both) else np.nan for k in (0, 1))
            values.append(a / b - 1.0 if np.isfinite(b) and b else np.nan)
        summary[f"{name}_vs_reference"] = values
    return summary


def cell(mean: float, sd: float, diff: float | None = None, digits: int = 4) -> str:
    if not np.isfinite(mean):
        return "—"
    text = f"{mean:.{digits}g}"
    if np.isfinite(sd):
        text += f" ± {sd:.2g}"
    if diff is not None and np.isfinite(diff):
        text += f" ({100 * diff:+.2g} %)" if diff else " (0 %)"
    return text


def markdown(summary: pd.DataFrame, runs: pd.DataFrame) -> str:
    lines = ["| preset | engine | runs (peaked) | peak stress (Pa) | strain at peak | property (Pa) | solve time (s) | held to |",
             "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for _, r in summary.iterrows():
        prop = MAIN_PROPERTY.get(r.preset.removesuffix("-smoke"), "youngs_modulus_Pa")
        label = {"youngs_modulus_Pa": "E", "tensile_strength_Pa": "tensile strength",
                 "constrained_modulus_Pa": "constrained modulus"}[prop]
        lines.append(
            f"| `{r.preset}` | {r.engine} | {r.runs} ({r.peaks}) "
            f"| {cell(r.peak_stress_Pa_mean, r.peak_stress_Pa_sd, r.peak_stress_Pa_vs_reference)} "
            f"| {cell(r.strain_at_peak_mean, r.strain_at_peak_sd, r.strain_at_peak_vs_reference, 3)} "
            f"| {label} {cell(r[prop + '_mean'], r[prop + '_sd'], r[prop + '_vs_reference'])} "
            f"| {cell(r.solve_s_mean, r.solve_s_sd, None, 3)} | {'—' if r.engine == r.oracle else r.oracle} |")
    loads = [float(u.split("load average:")[1].split(",")[0]) for u in pd.concat([runs.uptime_before, runs.uptime_after])
             if isinstance(u, str) and "load average:" in u]
    if loads:
        lines.append("")
        lines.append(f"1-minute load average over the runs (`uptime` before and after each): {min(loads):.2f} - "
                     f"{max(loads):.2f}, median {float(np.median(loads)):.2f}.")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("results/bench/load_cases"))
    parser.add_argument("--presets", default=",".join(PRESETS))
    parser.add_argument("--realisations", default=",".join(f"{k}={v}" for k, v in REALISATIONS.items()))
    parser.add_argument("--figure", type=Path, default=None,
                        help="where to draw the Brazilian disc's split (its LIGGGHTS realisation 0's snapshots)")
    parser.add_argument("--table-only", action="store_true", help="run nothing: the table of the runs so far")
    parser.add_argument("--first", type=int, default=0, help="the first realisation to run (the earlier ones are "
                        "another invocation's, e.g. the other core's)")
    parser.add_argument("--tag", default="", help="rows go to OUT/runs-TAG.csv, so that two invocations can run "
                        "at once; the table is made from every OUT/runs*.csv")
    args = parser.parse_args()
    presets = [p for p in args.presets.split(",") if p]
    counts = parse_realisations(args.realisations)
    args.out.mkdir(parents=True, exist_ok=True)
    host = {"start": host_record()}
    print("uptime before:", host["start"]["uptime"], flush=True)
    runs_csv = args.out / (f"runs-{args.tag}.csv" if args.tag else "runs.csv")
    previous = pd.read_csv(runs_csv) if runs_csv.is_file() else pd.DataFrame()
    rows = []
    for realisation in range(args.first, args.first if args.table_only else max(counts.values())):
        for preset in presets:
            for engine, count in counts.items():
                if realisation >= count:
                    continue
                t0 = time.time()
                row = one_run(preset, engine, realisation, args.out)
                rows.append(row)
                print(f"{preset:10s} {engine:9s} r{realisation} {row['status']:8s} peak {row['peak_stress_Pa']} "
                      f"solve {row['solve_s']} s ({time.time() - t0:.0f} s) | {row['uptime_after']}", flush=True)
                done = pd.DataFrame(rows)
                if not previous.empty:  # rows of an earlier invocation that this one did not redo
                    key = ["preset", "engine", "realisation"]
                    keep = previous.merge(done[key], on=key, how="left", indicator=True)
                    done = pd.concat([previous[(keep["_merge"] == "left_only").to_numpy()], done], ignore_index=True)
                done.to_csv(runs_csv, index=False)
    runs = pd.concat([pd.read_csv(f) for f in sorted(args.out.glob("runs*.csv"))], ignore_index=True)
    runs = runs.drop_duplicates(["preset", "engine", "realisation"], keep="last")
    runs = runs.sort_values(["preset", "engine", "realisation"], key=lambda c: c.map(lambda v: ORDER.get(v, len(ORDER))) if c.name != "realisation" else c)
    summary = summarise(runs)
    summary.to_csv(args.out / "summary.csv", index=False)
    host["end"] = host_record()
    (args.out / "host.json").write_text(json.dumps(host, indent=2) + "\n")
    splits = []
    for preset in SPLIT_STEPS:
        for engine in counts:
            run_dir = run_path(args.out, preset, engine, 0)
            if (run_dir / "snapshots").is_dir():
                splits += [{"preset": preset, "engine": engine, **row} for row in split_profile(run_dir)]
    figure_run = args.out / "runs" / "brazilian" / "liggghts" / "r0"
    if args.figure is not None and (figure_run / "snapshots").is_dir():
        print("figure:", split_figure(figure_run, args.figure, "brazilian on LIGGGHTS (realisation 0)"))
    if splits:
        pd.DataFrame(splits).to_csv(args.out / "split.csv", index=False)
        print(pd.DataFrame(splits).to_string(index=False))
    table = markdown(summary, runs)
    (args.out / "table.md").write_text(table + "\n")
    print(table)
    print("uptime after:", host["end"]["uptime"], flush=True)


if __name__ == "__main__":
    main()
