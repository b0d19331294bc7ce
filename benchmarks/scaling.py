"""Cost against specimen size: time per particle-step and peak memory per engine, serial and 2 ranks/threads.

Specimens: ~1e3 spheres from the ESyS packer on a 33.5 mm box, the paper's 50 mm packing (3348), and
`specimen.tiles` of that packing (3x1x1 = 10044, 3x3x1 = 30132, 4x4x2 = 107136, 10x10x3 = 1004400 spheres)
side by side; the bonds are found by gap over the whole tiled set (bonds across tile faces included),
exactly as for any specimen. Law and loading are the `quasistatic` preset's (dt 0.002, platens at
0.5 mm/s), a fixed number of steps per size (the platens barely touch: this measures the stepping cost of
the bonded solid).

Time per particle-step = the engine's own stepping time / (N x steps): LIGGGHTS' "Loop time", YADE's
and ESyS's timers (yade_solve_s / esys_solve_s), LAMMPS' "Loop time", the reference's whole child process. Peak memory =
the largest summed RSS of the engine's process tree (all ranks), sampled every 0.1 s, also per sphere.
The wrapper's share: the runner's set-up (specimen, stability limit, writing the inputs) plus parse
(reading the output, dataset) over the engine's time, with the runner's own breakdown of both
(run.json timings_breakdown_s). An engine stops at the first size whose run exceeds MAX_RUN_S (said so
in the table) unless --steps is given; only LIGGGHTS and LAMMPS go to 1e5 by default (--all-sizes: every engine).

    .venv/bin/python benchmarks/scaling.py --out results/bench/scaling [--engines ...] [--sizes 1e3,3e3,...]
    # peak memory only, few steps, every engine to 1e6:
    .venv/bin/python benchmarks/scaling.py --out results/bench/scaling_memory --sizes 1e4,1e5,1e6 --parallel 1 \
        --engines reference,yade,esys --steps 20 --all-sizes
    # one `demcross run` end to end, demcross's and the engine's memory apart (docs/benchmarks.md, the 1e6 run):
    .venv/bin/python benchmarks/scaling.py --out results/bench/scaling_1e6 --end-to-end benchmarks/scaling_1e6.toml \
        --engines liggghts --parallel 2 --steps 2000
    # the figure from several tables:
    .venv/bin/python benchmarks/scaling.py --out results/bench/scaling_all --replot A/scaling.csv B/scaling.csv
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from common import RunResult, engine_solve_seconds, host_record, markdown_table, run_case, write_table  # noqa: E402
from demcross.scenario import load_scenario  # noqa: E402
from demcross.specimen import build_specimen  # noqa: E402
from demcross.runs import read_run_meta  # noqa: E402

SIZES = {"1e3": ("pack", 0.0335), "3e3": ("pack", 0.05), "1e4": ("tile", (3, 1, 1)), "3e4": ("tile", (3, 3, 1)),
         "1e5": ("tile", (4, 4, 2)), "1e6": ("tile", (10, 10, 3))}
MAX_RUN_S = 240.0
LARGEST = {"liggghts": "1e5", "lammps": "1e5", "reference": "3e4", "yade": "3e4", "esys": "1e4"}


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
    ap.add_argument("--steps", type=int, help="steps of every run (default: 500 below 1e4 spheres, else 200); "
                    "20 suffice for the peak memory")
    ap.add_argument("--replot", type=Path, nargs="+", metavar="CSV",
                    help="only redo the table and figure from these scaling.csv files (merged)")
    ap.add_argument("--end-to-end", type=Path, metavar="SCENARIO",
                    help="one `demcross run` of SCENARIO in a child process (--engines: one engine, --parallel: "
                         "its ranks, --steps), memory of demcross and of the engine sampled apart")
    args = ap.parse_args(argv)
    out = args.out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    if args.replot:
        df = pd.concat([pd.read_csv(p, dtype={"size": str}) for p in args.replot], ignore_index=True)
        df.to_csv(out / "scaling.csv", index=False)
        finish(df, out, {"replot_of": [str(p) for p in args.replot]}, {})
        return 0
    if args.end_to_end:
        return end_to_end(args.end_to_end, args.engines.split(",")[0], int(args.parallel.split(",")[-1]),
                          args.steps or 2000, out)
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
                steps = args.steps or (SMALL_STEPS if size in ("1e3", "3e3") else LARGE_STEPS)
                ov = [f"time.steps={steps}", f"output.every={max(steps // 4, 1)}", "time.dt=0.002"]
                load_before = host_record()["uptime"]
                res = run_case(engine, runs / f"{engine}__{size}__x{par}", ov, base=str(scenarios[size]),
                               measure_memory=True, timeout_s=3 * MAX_RUN_S if args.steps is None else None, **kw)
                row = result_row(res, engine, size, par, steps, load_before)
                rows.append(row)
                print(f"{engine:9s} {size} N={row['particles']} x{par}: {res.status} wall {res.wall_s:.1f} s, engine "
                      f"{row['engine_solve_s']} s, {row['s_per_particle_step']} s/particle-step, peak "
                      f"{res.peak_rss_mb:.0f} MB {res.error[:120]}", flush=True)
                pd.DataFrame(rows).to_csv(out / "scaling.csv", index=False)  # kept as it grows
                if res.wall_s > MAX_RUN_S and args.steps is None:
                    stopped[engine] = f"stopped after {size}: a run took {res.wall_s:.0f} s"
    df = write_table(rows, out, "scaling", ["engine", "size", "particles", "parallel", "status", "wall_s", "setup_s",
                                            "engine_solve_s", "parse_s", "s_per_particle_step", "peak_rss_mb",
                                            "kb_per_sphere", "wrapper_over_engine"])
    host["end"] = host_record()
    finish(df, out, host, stopped)
    return 0


def result_row(res, engine: str, size: str, par: int, steps: int, load_before: str) -> dict:
    n = res.meta.get("specimen", {}).get("particles")
    solve = engine_solve_seconds(res)
    if solve is None and res.ok:
        solve = res.timings.get("solve")
    setup, parse = res.timings.get("setup"), res.timings.get("parse")
    row = {"engine": engine, "size": size, "particles": n, "bonds": res.meta.get("specimen", {}).get("bonds"),
           "parallel": par, "steps": steps, "status": res.status, "wall_s": res.wall_s, "setup_s": setup,
           "child_s": res.timings.get("solve"), "engine_solve_s": solve, "parse_s": parse,
           "s_per_particle_step": solve / (n * steps) if (solve and n) else None,
           "peak_rss_mb": res.peak_rss_mb,
           "kb_per_sphere": res.peak_rss_mb * 1024 / n if (res.peak_rss_mb and n) else None,
           # the measure: the wrapper's set-up and parse against the engine's own stepping time
           "wrapper_over_engine": (setup + parse) / solve if (setup is not None and parse is not None and solve) else None,
           "load_before": load_before, "load_after": host_record()["uptime"], "error": res.error[:200]}
    for phase, stages in res.meta.get("timings_breakdown_s", {}).items():
        row.update({f"{phase}.{k}": v for k, v in stages.items()})
    return row


def finish(df, out: Path, host: dict, stopped: dict) -> None:
    fits = fit_growth(df)
    (out / "summary.json").write_text(json.dumps({"host": host, "fits": fits, "stopped": stopped}, indent=2,
                                                 default=float) + "\n")
    (out / "scaling.md").write_text(markdown_table(df, ["engine", "size", "particles", "bonds", "parallel", "steps",
                                                        "status", "setup_s", "engine_solve_s", "parse_s",
                                                        "s_per_particle_step", "peak_rss_mb", "kb_per_sphere",
                                                        "wrapper_over_engine"]) + "\n")
    plot(df, out)
    print(json.dumps(fits, indent=1), f"\nload at end: {host.get('end', {}).get('uptime', '')}")


class SplitMemory:
    """Peak RSS of one child process (demcross) and, apart, of all its descendants summed (the engine:
    mpirun and every rank), sampled every 0.1 s."""

    def __init__(self, pid: int):
        import psutil

        self._proc = psutil.Process(pid)
        self.wrapper = self.engine = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._sample, daemon=True)
        self._thread.start()

    def _sample(self):
        while not self._stop.is_set():
            try:
                self.wrapper = max(self.wrapper, self._proc.memory_info().rss)
                total = 0
                for child in self._proc.children(recursive=True):
                    try:
                        total += child.memory_info().rss
                    except Exception:  # ended between listing and reading
                        pass
                self.engine = max(self.engine, total)
            except Exception:
                return
            self._stop.wait(0.1)

    def stop(self):
        self._stop.set()
        self._thread.join()


def end_to_end(scenario: Path, engine: str, ranks: int, steps: int, out: Path) -> int:
    """`demcross run` as a user types it, with the machine's load before and after."""
    run_dir = out / f"{engine}_{scenario.stem}_x{ranks}"
    argv = [str(Path(sys.executable).with_name("demcross")), "run", str(scenario), "--engine", engine,
            "--out", str(run_dir), "--force", "--quiet", "--set", f"time.steps={steps}",
            "--set", f"output.every={max(steps // 10, 1)}"]
    if ranks > 1:
        argv += ["--ranks", str(ranks)]
    before = host_record()
    print("load before:", before["uptime"], "\n$", " ".join(argv), flush=True)
    t0 = time.perf_counter()
    proc = subprocess.Popen(argv)
    memory = SplitMemory(proc.pid)
    rc = proc.wait()
    memory.stop()
    wall = time.perf_counter() - t0
    after = host_record()
    meta = read_run_meta(run_dir) if (run_dir / "run.json").is_file() else {}
    t = meta.get("timings_s", {})
    res = RunResult(engine, run_dir, meta.get("status", "missing"), timings=t, meta=meta)
    solve = engine_solve_seconds(res) or t.get("solve")
    record = {"command": argv, "exit_code": rc, "wall_s": wall, "timings_s": t,
              "timings_breakdown_s": meta.get("timings_breakdown_s"), "engine_solve_s": solve,
              "particles": meta.get("specimen", {}).get("particles"), "bonds": meta.get("specimen", {}).get("bonds"),
              "stability": meta.get("stability"), "summary": meta.get("summary"),
              "peak_rss_demcross_mb": memory.wrapper / 2**20, "peak_rss_engine_mb": memory.engine / 2**20,
              "load_before": before["uptime"], "load_after": after["uptime"], "time_utc": before["time_utc"]}
    if solve and "setup" in t and "parse" in t:
        record["setup_plus_parse_over_engine"] = (t["setup"] + t["parse"]) / solve
    (out / f"end_to_end_{engine}_{scenario.stem}_x{ranks}.json").write_text(json.dumps(record, indent=2) + "\n")
    print(json.dumps(record, indent=1))
    return rc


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
    """Engine time per particle-step, peak memory per sphere, and the wrapper's set-up + parse against the
    engine's time, on particles; one line per engine and parallelism."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ok = df[df["status"] == "ok"].sort_values("particles")
    fig, axes = plt.subplots(1, 3, figsize=(16, 4.5))
    if "measured" not in ok:
        ok = ok.assign(measured="")
    colours = {"liggghts": "C0", "reference": "C1", "yade": "C2", "esys": "C3", "lammps": "C4"}
    sessions = sorted(set(ok["measured"].fillna("")))
    for (engine, par, measured), g in ok.fillna({"measured": ""}).groupby(["engine", "parallel", "measured"]):
        first = len(sessions) > 1 and measured == sessions[0]  # the oldest series, faded
        style = dict(color=colours.get(engine, "k"), ls="-" if par == 1 else "--",
                     marker="xos^v"[sessions.index(measured) % 5], alpha=0.45 if first else 1.0)
        label = f"{engine} x{par}" + (f" ({measured})" if measured else "")
        timed = g[g["s_per_particle_step"].notna() & (g["steps"] >= 100)]  # a 20-step memory run times little
        memory = g[g["peak_rss_mb"].notna()]
        share = g[g["wrapper_over_engine"].notna() & (g["engine_solve_s"] > 10)]
        for ax, part, y in ((axes[0], timed, timed["s_per_particle_step"]),
                            (axes[1], memory, memory["peak_rss_mb"] * 1024 / memory["particles"]),
                            (axes[2], share, share["wrapper_over_engine"])):
            if len(part):
                ax.plot(part["particles"], y, label=label, **style)
    axes[2].axhline(0.05, color="grey", lw=0.8, ls=":")
    labels = ("engine time per particle-step, s", "peak RSS of the engine processes per sphere, KB",
              "(set-up + parse) / engine time, runs > 10 s")
    for ax, label in zip(axes, labels):
        if ax.get_lines():
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.legend(fontsize=7)
        ax.set_xlabel("particles")
        ax.set_ylabel(label)
    fig.suptitle("Scaling (quasistatic law, dt 0.002; loaded 2-core machine: see the load columns)", fontsize=10)
    fig.tight_layout()
    fig.savefig(out / "scaling.png", dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
