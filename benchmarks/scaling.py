"""Cost against specimen size: time per particle-step and peak memory per engine, serial and 2 ranks/threads.

Specimens: ~1e3 spheres from the ESyS packer on a 33.5 mm box, the paper's 50 mm packing (3348), and
tiles of that packing (3x1x1 = 10044, 3x3x1 = 30132, 4x4x2 = 107136 spheres) side by side; the bonds
are found by gap over the whole tiled set (bonds across tile faces included), exactly as for any file
specimen. Law and loading are the `quasistatic` preset's (dt 0.002, platens at 0.5 mm/s), a fixed number
of steps per size (the platens barely touch: this measures the stepping cost of the bonded solid).

Time per particle-step = the engine's own stepping time / (N x steps): LIGGGHTS' "Loop time", YADE's
and ESyS's timers (yade_solve_s / esys_solve_s), the reference's whole child process. Peak memory =
the largest summed RSS of the engine's process tree (all ranks), sampled every 0.1 s. The wrapper's
share: the runner's set-up (specimen, stability limit, rendering the inputs) and parse (reading the
output, dataset) against the engine's time. An engine stops at the first size whose run exceeds
MAX_RUN_S (said so in the table); only LIGGGHTS goes to 1e5.

    .venv/bin/python benchmarks/scaling.py --out results/bench/scaling [--engines ...] [--sizes 1e3,3e3,...]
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

from common import engine_solve_seconds, host_record, markdown_table, run_case, write_table  # noqa: E402
from demcross.scenario import load_scenario  # noqa: E402
from demcross.specimen import build_specimen  # noqa: E402

SIZES = {"1e3": ("pack", 0.0335), "3e3": ("pack", 0.05), "1e4": ("tile", (3, 1, 1)), "3e4": ("tile", (3, 3, 1)),
         "1e5": ("tile", (4, 4, 2)), "1e6": ("tile", (10, 10, 3))}
MAX_RUN_S = 240.0
LARGEST = {"liggghts": "1e5", "reference": "3e4", "yade": "3e4", "esys": "1e4"}


# Enough steps for a measurable engine time at small sizes, few enough for minutes at 1e5.
SMALL_STEPS, LARGE_STEPS = 500, 200


def specimen_scenario(size: str, folder: Path) -> Path:
    """A scenario file: the quasistatic preset's law and loading on the specimen of this size (the packer
    on a smaller box, or `specimen.tiles` of the paper's packing)."""
    kind, arg = SIZES[size]
    folder.mkdir(parents=True, exist_ok=True)
    qs = load_scenario("quasistatic")
    spec = qs.specimen
    lines = [f'name = "scaling-{size}"', "", "[specimen]", f'generator = "{spec.generator}"',
             f"box = {list(spec.box) if kind == 'tile' else [arg] * 3}", f"radius = {list(spec.radius)}",
             f"bond_tolerance = {spec.bond_tolerance!r}"]
    if kind == "tile":
        lines.append(f"tiles = {list(arg)}")
    lines += ["", "[law]"]
    lines += [f"{k} = {v!r}" for k, v in qs.law.model_dump().items()]
    lines += ["", "[loading]", f'motion = "{qs.loading.motion}"', f"velocity = {qs.loading.velocity!r}",
              "platen_gap = 0.0"]
    path = folder / f"scenario_{size}.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--engines", default="liggghts,reference,yade,esys")
    ap.add_argument("--sizes", default=",".join(SIZES))
    ap.add_argument("--parallel", default="1,2", help="ranks/threads to try")
    ap.add_argument("--all-sizes", action="store_true", help="ignore the per-engine largest size")
    args = ap.parse_args(argv)
    out = args.out.resolve()
    runs = out / "runs"
    host = {"start": host_record()}
    print(f"load at start: {host['start']['uptime']}", flush=True)
    scenarios = {}
    rows = []
    stopped = {}
    for size in args.sizes.split(","):
        t0 = time.perf_counter()
        scenarios[size] = specimen_scenario(size, out / "specimens")
        print(f"specimen {size}: written in {time.perf_counter() - t0:.1f} s", flush=True)
        for engine in args.engines.split(","):
            too_big = list(SIZES).index(size) > list(SIZES).index(LARGEST.get(engine, "1e5"))
            if engine in stopped or (too_big and not args.all_sizes):
                continue
            for par in (int(p) for p in args.parallel.split(",")):
                if engine == "reference" and par > 1:
                    continue
                kw = {"threads": par} if engine == "yade" else ({"ranks": par} if par > 1 else {})
                steps = SMALL_STEPS if size in ("1e3", "3e3") else LARGE_STEPS
                ov = [f"time.steps={steps}", f"output.every={steps // 4}", "time.dt=0.002"]
                res = run_case(engine, runs / f"{engine}__{size}__x{par}", ov, base=str(scenarios[size]),
                               measure_memory=True, timeout_s=3 * MAX_RUN_S, **kw)
                n = res.meta.get("specimen", {}).get("particles")
                bonds = res.meta.get("specimen", {}).get("bonds")
                solve = engine_solve_seconds(res)
                if solve is None and res.ok:
                    solve = res.timings.get("solve")
                row = {"engine": engine, "size": size, "particles": n, "bonds": bonds, "parallel": par,
                       "steps": steps, "status": res.status, "wall_s": res.wall_s,
                       "setup_s": res.timings.get("setup"), "child_s": res.timings.get("solve"),
                       "engine_solve_s": solve, "parse_s": res.timings.get("parse"),
                       "s_per_particle_step": solve / (n * steps) if (solve and n) else None,
                       "peak_rss_mb": res.peak_rss_mb, "load1": host_record()["loadavg"][0],
                       "error": res.error[:200]}
                if row["setup_s"] is not None and solve:
                    row["wrapper_share"] = (row["setup_s"] + (row["parse_s"] or 0.0)) / res.wall_s
                rows.append(row)
                print(f"{engine:9s} {size} N={n} x{par}: {res.status} wall {res.wall_s:.1f} s, engine {solve} s, "
                      f"{row['s_per_particle_step']} s/particle-step, peak {res.peak_rss_mb:.0f} MB {res.error[:120]}",
                      flush=True)
                if res.wall_s > MAX_RUN_S:
                    stopped[engine] = f"stopped after {size}: a run took {res.wall_s:.0f} s"
    df = write_table(rows, out, "scaling", ["engine", "size", "particles", "parallel", "status", "wall_s", "setup_s",
                                            "engine_solve_s", "parse_s", "s_per_particle_step", "peak_rss_mb",
                                            "wrapper_share"])
    fits = fit_growth(df)
    host["end"] = host_record()
    (out / "summary.json").write_text(json.dumps({"host": host, "fits": fits, "stopped": stopped}, indent=2,
                                                 default=float) + "\n")
    (out / "scaling.md").write_text(markdown_table(df, ["engine", "size", "particles", "bonds", "parallel", "status",
                                                        "wall_s", "setup_s", "engine_solve_s", "parse_s",
                                                        "s_per_particle_step", "peak_rss_mb", "wrapper_share"]) + "\n")
    plot(df, out)
    print(json.dumps(fits, indent=1), f"\nload at end: {host['end']['uptime']}")
    return 0


def fit_growth(df) -> dict:
    """engine time per step ~ c * N^b (least squares in log-log), per engine and parallelism."""
    fits = {}
    ok = df[(df["status"] == "ok") & df["engine_solve_s"].notna()]
    for (engine, par), g in ok.groupby(["engine", "parallel"]):
        if len(g) < 2:
            continue
        x = np.log(g["particles"].to_numpy(float))
        y = np.log(g["engine_solve_s"].to_numpy(float) / g["steps"].to_numpy(float))
        b, a = np.polyfit(x, y, 1)
        mem = g[g["peak_rss_mb"].notna()]
        mb = np.polyfit(np.log(mem["particles"].to_numpy(float)), np.log(mem["peak_rss_mb"].to_numpy(float)), 1)[0] \
            if len(mem) >= 2 else None
        fits[f"{engine} x{par}"] = {"exponent": float(b), "seconds_per_step_at_1e4": float(np.exp(a) * 1e4**b),
                                    "memory_exponent": None if mb is None else float(mb), "points": int(len(g))}
    return fits


def plot(df, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ok = df[(df["status"] == "ok") & df["s_per_particle_step"].notna()]
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5))
    for (engine, par), g in ok.groupby(["engine", "parallel"]):
        style = "-" if par == 1 else "--"
        axes[0].plot(g["particles"], g["s_per_particle_step"], "o" + style, label=f"{engine} x{par}")
        axes[1].plot(g["particles"], g["peak_rss_mb"], "o" + style, label=f"{engine} x{par}")
    for ax, label in zip(axes, ("engine time per particle-step, s", "peak RSS of the engine processes, MB")):
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("particles")
        ax.set_ylabel(label)
        ax.legend(fontsize=7)
    fig.suptitle("Scaling (quasistatic law, dt 0.002; loaded 2-core machine: see the load column)", fontsize=10)
    fig.tight_layout()
    fig.savefig(out / "scaling.png", dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
