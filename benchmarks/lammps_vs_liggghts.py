"""LAMMPS against LIGGGHTS per particle-step, side by side in one run: the paper's law through each engine's
project styles (LAMMPS: the plugin; LIGGGHTS: the project's build), and LAMMPS' stock `bpm/spring` bonds with
`pair_style granular` (hooke) on the same specimen, the speed a LAMMPS user gets without the project's styles.

    .venv/bin/python benchmarks/lammps_vs_liggghts.py --out results/bench/lammps_vs_liggghts \
        [--sizes 3e3,1e5,1e6] [--repeats 3] [--steps 3e3=5000,1e5=500,1e6=50] [--ranks 1]

Specimens and law: benchmarks/scaling.py's (the paper's packing, 3348 spheres, and its tiles: 107136 and
1004400 spheres; the quasistatic preset's law, dt 0.002 s, the platens' stiffness 0 (`engines.NAME.platens =
false`): the stepping cost of the bonded solid at rest, as the stock deck has no platens). Per size the three variants run in turn, `--repeats` times (alternating, so that a
change of the machine's load falls on all of them): "liggghts" and "lammps" are `demcross run`s (through the
runner, as a user gets them), "lammps bpm/spring" reruns the LAMMPS run's own inputs with the static deck
benchmarks/lammps_bpm_spring.in (its numbers given as `-var`: the mean bond stiffness k*pi*r^2, a critical
strain that is never reached, no damping), without platens. Time per particle-step = the engine's "Loop
time" / (spheres x steps); peak memory = the largest summed RSS of the engine's processes (all ranks),
sampled every 0.1 s, also per sphere. The load (`uptime`) is written before every run.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from common import (  # noqa: E402
    TreeMemory,
    engine_solve_seconds,
    host_record,
    loop_seconds,
    markdown_table,
    run_case,
    write_table,
)
from scaling import specimen_scenario  # noqa: E402
from demcross.runs import read_run_meta  # noqa: E402

STOCK_DECK = Path(__file__).resolve().parent / "lammps_bpm_spring.in"
STEPS = {"3e3": 5000, "1e5": 500, "1e6": 50}
VARIANTS = ("liggghts", "lammps", "lammps bpm/spring")


def stock_inputs(lammps_run: Path, folder: Path) -> Path:
    """The LAMMPS run's data file for bpm/spring: without its coefficient-less Bond Coeffs section (bpm/spring
    takes its coefficients from the deck)."""
    folder.mkdir(parents=True, exist_ok=True)
    text = (lammps_run / "inputs" / "specimen.data").read_text()
    text = re.sub(r"\nBond Coeffs\n\n1\n", "\n", text, count=1)
    (folder / "specimen.data").write_text(text)
    return folder


def run_stock(lammps_run: Path, folder: Path, steps: int, ranks: int) -> dict:
    """LAMMPS' stock bpm/spring + pair granular (hooke) on the LAMMPS run's specimen, its loop time and memory."""
    from demcross.adapters import lammps_build

    engine = lammps_build.installed()
    meta = read_run_meta(lammps_run)
    law = meta["scenario"]["law"]
    params = {p.stem: p.read_text().strip() for p in (lammps_run / "inputs" / "parameters").iterdir()}
    radii = pd.read_csv(lammps_run / "inputs" / "particles.csv")["r"].to_numpy()
    k_bond = float(law["bond_stiffness"]) * np.pi * float(np.mean(radii)) ** 2  # N/m, one type for all bonds
    k_contact = float(law["repulsion_stiffness"]) * np.pi * float(np.mean(radii)) ** 2
    variables = {"cutoff": params["comm_cutoff"], "skin": params["skin"], "dt": params["dt"], "steps": str(steps),
                 "k_bond": repr(k_bond), "k_contact": repr(k_contact)}
    argv = [str(engine.lmp), "-in", str(STOCK_DECK), "-log", "log.lammps", "-echo", "none", "-screen", "none",
            "-nocite", *[w for k, v in variables.items() for w in ("-var", k, v)]]
    if ranks > 1:
        argv = [str(engine.mpiexec), "-n", str(ranks), *argv]
    t0 = time.perf_counter()
    with TreeMemory() as mem:
        proc = subprocess.run(argv, cwd=folder, env={**os.environ, **engine.env()}, capture_output=True, text=True,
                              errors="replace", stdin=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    loop = loop_seconds(folder / "log.lammps")
    error = "" if proc.returncode == 0 else (proc.stdout + proc.stderr)[-300:]
    return {"status": "ok" if proc.returncode == 0 and loop else "engine-failure", "wall_s": wall,
            "engine_solve_s": loop, "peak_rss_mb": mem.peak / 2**20, "error": error}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--sizes", default="3e3,1e5,1e6")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--steps", default="", help="SIZE=STEPS,... (default " +
                    ",".join(f"{k}={v}" for k, v in STEPS.items()) + ")")
    ap.add_argument("--ranks", type=int, default=1)
    args = ap.parse_args(argv)
    steps_of = {**STEPS, **{k: int(float(v)) for k, v in (kv.split("=") for kv in args.steps.split(",") if kv)}}
    out = args.out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    host = {"start": host_record()}
    print(f"load at start: {host['start']['uptime']}", flush=True)
    rows = []
    for size in args.sizes.split(","):
        scenario = specimen_scenario(size, out / "specimens")
        steps = steps_of[size]
        # at rest: the platens push with zero stiffness on both engines, so that nothing moves
        overrides = [f"time.steps={steps}", f"output.every={steps}", "time.dt=0.002", "output.snapshots=[]",
                     "engines.liggghts.platens=false", "engines.lammps.platens=false"]
        kw = {"ranks": args.ranks} if args.ranks > 1 else {}
        for repeat in range(args.repeats):
            lammps_run = None
            for variant in VARIANTS:
                load = host_record()["uptime"]
                folder = out / "runs" / f"{variant.replace(' ', '_').replace('/', '-')}__{size}__{repeat}"
                if variant == "lammps bpm/spring":
                    res = run_stock(lammps_run, stock_inputs(lammps_run, folder), steps, args.ranks)
                    n = read_run_meta(lammps_run)["specimen"]["particles"]
                else:
                    run = run_case(variant, folder, overrides, base=str(scenario), measure_memory=True, timeout_s=None,
                                   **kw)
                    res = {"status": run.status, "wall_s": run.wall_s, "engine_solve_s": engine_solve_seconds(run),
                           "peak_rss_mb": run.peak_rss_mb, "error": run.error[:300]}
                    n = run.meta.get("specimen", {}).get("particles")
                    if variant == "lammps":
                        lammps_run = folder
                solve = res["engine_solve_s"]
                row = {"size": size, "particles": n, "variant": variant, "repeat": repeat, "ranks": args.ranks,
                       "steps": steps, **res,
                       "s_per_particle_step": solve / (n * steps) if (solve and n) else None,
                       "kb_per_sphere": res["peak_rss_mb"] * 1024 / n if (res["peak_rss_mb"] and n) else None,
                       "load_before": load}
                rows.append(row)
                print(f"{size} N={n} {variant:18s} #{repeat}: {res['status']} loop {solve} s, "
                      f"{row['s_per_particle_step']} s/particle-step, peak {res['peak_rss_mb']:.0f} MB; {load}",
                      flush=True)
                pd.DataFrame(rows).to_csv(out / "lammps_vs_liggghts.csv", index=False)
                if variant == "lammps bpm/spring":
                    (folder / "specimen.data").unlink()  # a copy: 150 MB at 1e6 spheres
    df = write_table(rows, out, "lammps_vs_liggghts", ["size", "particles", "variant", "repeat", "ranks", "steps",
                                                        "status", "engine_solve_s", "s_per_particle_step",
                                                        "peak_rss_mb", "kb_per_sphere", "load_before"])
    host["end"] = host_record()
    summary = summarise(df)
    (out / "summary.json").write_text(json.dumps({"host": host, "ratios": summary}, indent=2, default=float) + "\n")
    (out / "summary.md").write_text(markdown_table(pd.DataFrame(summary), list(summary[0]) if summary else []) + "\n")
    print(json.dumps(summary, indent=1), f"\nload at end: {host['end']['uptime']}")
    return 0


def summarise(df: pd.DataFrame) -> list[dict]:
    """Per size: each variant's time per particle-step (min and max over the repeats), and the ratios of the
    medians, LIGGGHTS and stock bpm/spring over the LAMMPS plugin."""
    out = []
    ok = df[df["status"] == "ok"]
    for size, g in ok.groupby("size", sort=False):
        med = g.groupby("variant")["s_per_particle_step"].median()
        row = {"size": size, "particles": int(g["particles"].iloc[0])}
        for v in VARIANTS:
            vals = g[g["variant"] == v]["s_per_particle_step"]
            row[f"{v} s/particle-step (min-max)"] = (f"{vals.min():.3g}-{vals.max():.3g}" if len(vals) else None)
            mem = g[g["variant"] == v]["kb_per_sphere"]
            row[f"{v} KiB/sphere"] = round(float(mem.median()), 2) if len(mem) else None
        if "lammps" in med:
            row["liggghts / lammps"] = round(float(med.get("liggghts", np.nan) / med["lammps"]), 3)
            row["bpm/spring / lammps"] = round(float(med.get("lammps bpm/spring", np.nan) / med["lammps"]), 3)
        out.append(row)
    return out


if __name__ == "__main__":
    raise SystemExit(main())
