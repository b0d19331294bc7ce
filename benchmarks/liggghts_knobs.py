"""LIGGGHTS engine settings that might be free: neighbour skin and checks, atom sorting, thermo output.

One demcross run makes the inputs (the 1e5-sphere tiling of benchmarks/scaling.py, the quasistatic preset's
law and loading, 2 ranks by default); each variant then reruns LIGGGHTS on a copy of that run's inputs with
one line of its deck (or of the numbers the deck reads, inputs/parameters.txt) changed, and is compared
with the unchanged inputs: LIGGGHTS' own "Loop time", the peak summed RSS of the ranks, and the thermo rows
(forces, platen heights, bond counts, kinetic energy) against the baseline's on the steps both print. The baseline runs first, in the middle and last, to show the noise of
this shared machine; `uptime` is recorded before each run.

    .venv/bin/python benchmarks/liggghts_knobs.py --out results/bench/knobs [--size 1e5] [--ranks 2] [--steps 400]

Only a measurement: the variants' lines are edited here, on copies, never in a run demcross reports.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402

from common import TreeMemory, host_record, run_case  # noqa: E402
from scaling import specimen_scenario  # noqa: E402

from demcross.adapters import get_adapter  # noqa: E402
from demcross.runs import read_run_meta  # noqa: E402

# name -> (file under inputs/, line pattern, replacement); None: the inputs as demcross writes them. A callable
# replacement gets the number the pattern's group 1 matched (the skin in parameters.txt).
SKIN_LINE = r"^(\S+)  # skin: .*$"
VARIANTS = {
    "baseline": None,
    "skin x0.5": ("parameters.txt", SKIN_LINE, lambda skin: f"{skin * 0.5!r}  # skin: neighbour skin x0.5, m"),
    "skin x2": ("parameters.txt", SKIN_LINE, lambda skin: f"{skin * 2.0!r}  # skin: neighbour skin x2, m"),
    "neigh every 2": ("deck.in", r"^neigh_modify .*$", "neigh_modify    delay 0 every 2 check yes"),
    "neigh every 5": ("deck.in", r"^neigh_modify .*$", "neigh_modify    delay 0 every 5 check yes"),
    "sort off": ("deck.in", r"^neigh_modify .*$", "neigh_modify    delay 0 every 1 check yes\natom_modify     sort 0 0.0"),
    "sort every 100": ("deck.in", r"^neigh_modify .*$", "neigh_modify    delay 0 every 1 check yes\natom_modify     sort 100 0.0"),
    "thermo flush no": ("deck.in", r"^thermo_modify (.*) flush yes (.*)$", r"thermo_modify \1 flush no \2"),
    "thermo every step": ("parameters.txt", r"^\S+  # every: .*$", "1  # every: thermo every step"),
    # memory: LIGGGHTS' 1-3 and 1-4 special lists, built by read_data unless their weights are 1
    "special_bonds 0 1 1": ("deck.in", r"^read_data .*$", "special_bonds   lj/coul 0.0 1.0 1.0\n\\g<0>"),
    "special lists 1-3 1-4": ("deck.in", r"^special_bonds .*$", "# special_bonds removed"),
}
ORDER = ["baseline", "skin x0.5", "skin x2", "neigh every 2", "neigh every 5", "baseline", "sort off",
         "sort every 100", "thermo flush no", "thermo every step", "baseline"]


def variant_file(text: str, pattern: str, replacement, name: str) -> str:
    """text with the one line matching pattern replaced (a variant that matches no line or several stops)."""
    lines, hits = [], 0
    for line in text.splitlines():
        m = re.match(pattern, line)
        if m:
            hits += 1
            if callable(replacement):
                line = replacement(float(m.group(1)))
            else:
                line = m.expand(replacement)
        lines.append(line)
    if hits != 1:
        raise SystemExit(f"variant {name!r}: pattern {pattern!r} matched {hits} lines")
    return "\n".join(lines) + "\n"


def loop_time(log: Path) -> float:
    return sum(float(m.group(1)) for m in re.finditer(r"^Loop time of (\S+)", log.read_text(), re.M))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--size", default="1e5")
    ap.add_argument("--ranks", type=int, default=2)
    ap.add_argument("--steps", type=int, default=400)
    ap.add_argument("--every", type=int, default=20, help="thermo rows every N steps (output.every)")
    ap.add_argument("--only", default="", help="comma-separated variant names (default: ORDER)")
    ap.add_argument("--base-run", type=Path, default=None,
                    help="rerun this demcross run directory's inputs and command (e.g. an older build's run) "
                         "instead of making one")
    args = ap.parse_args(argv)
    out = args.out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    if args.base_run is None:
        scenario = specimen_scenario(args.size, out / "specimens")
        overrides = [f"time.steps={args.steps}", f"output.every={args.every}", "time.dt=0.002",
                     "output.snapshots=[]"]
        print(f"load before the base run: {host_record()['uptime']}", flush=True)
        base = run_case("liggghts", out / "base", overrides, base=str(scenario), ranks=args.ranks,
                        measure_memory=True, timeout_s=1800)
        if not base.ok:
            raise SystemExit(f"base run failed: {base.status} {base.error}")
        base_dir, base_record = base.out, {"peak_rss_mb": base.peak_rss_mb, "timings_s": base.timings}
    else:
        base_dir, base_record = args.base_run.resolve(), {"rerun_of": str(args.base_run.resolve())}
    meta = read_run_meta(base_dir)
    adapter = get_adapter("liggghts")
    rows, thermo = [], {}
    order = args.only.split(",") if args.only else ORDER
    for k, name in enumerate(order):
        folder = out / f"{k:02d}_{re.sub(r'[^a-z0-9]+', '_', name)}"
        shutil.rmtree(folder, ignore_errors=True)
        shutil.copytree(base_dir / "inputs", folder / "inputs")
        (folder / "raw").mkdir()
        if VARIANTS[name] is not None:
            target, pattern, replacement = VARIANTS[name]
            path = folder / "inputs" / target
            path.write_text(variant_file(path.read_text(), pattern, replacement, name))
        load = host_record()
        start = time.perf_counter()
        with TreeMemory() as mem:
            proc = subprocess.run(meta["command"], cwd=folder, env={**os.environ, **meta["command_env"]},
                                  capture_output=True, text=True, stdin=subprocess.DEVNULL)
        wall = time.perf_counter() - start
        log = folder / "raw" / "log.liggghts"
        if proc.returncode != 0:
            rows.append({"variant": name, "status": f"exit {proc.returncode}", "error": proc.stdout[-300:]})
            print(rows[-1], flush=True)
            continue
        t = adapter.read_thermo(log).set_index("step")
        thermo.setdefault(name, t)
        ref = thermo["baseline"] if "baseline" in thermo else t
        common = ref.index.intersection(t.index)
        diffs = {}
        for col in ("top_force_N", "bottom_force_N", "kinetic_energy_J"):
            a, b = t.loc[common, col].to_numpy(), ref.loc[common, col].to_numpy()
            diffs[col] = float(np.abs(a - b).max() / max(np.abs(b).max(), 1e-300))
        identical = bool((t.loc[common].to_numpy() == ref.loc[common].to_numpy()).all())
        counts = bool((t.loc[common, ["bonds_intact", "bonds_broken_tension", "bonds_broken_compression"]].to_numpy()
                       == ref.loc[common, ["bonds_intact", "bonds_broken_tension", "bonds_broken_compression"]]
                       .to_numpy()).all())
        memory_line = re.search(r"Memory usage per processor = (\S+) Mbytes", log.read_text())
        rows.append({"variant": name, "status": "ok", "loop_s": loop_time(log), "wall_s": wall,
                     "peak_rss_mb": mem.peak / 2**20,
                     "liggghts_mb_per_rank": float(memory_line.group(1)) if memory_line else None,
                     "identical_to_baseline": identical, "counts_identical": counts,
                     "max_rel_diff": max(diffs.values()), "rows_compared": len(common),
                     "load1_before": load["loadavg"][0], "uptime_before": load["uptime"]})
        print(json.dumps(rows[-1]), flush=True)
    summary = {"command": meta["command"], "steps": meta["scenario"]["time"]["steps"],
               "every": meta["scenario"]["output"]["every"],
               "particles": meta["specimen"]["particles"], "bonds": meta["specimen"]["bonds"],
               "base_run": base_record, "rows": rows,
               "end": host_record()}
    (out / "knobs.json").write_text(json.dumps(summary, indent=2) + "\n")
    lines = ["| variant | loop time s | wall s | peak RSS MB | identical | max rel diff | load1 before |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        if r["status"] != "ok":
            lines.append(f"| {r['variant']} | {r['status']} | | | | | |")
            continue
        lines.append(f"| {r['variant']} | {r['loop_s']:.2f} | {r['wall_s']:.1f} | {r['peak_rss_mb']:.0f} | "
                     f"{'yes' if r['identical_to_baseline'] else 'no'} | {r['max_rel_diff']:.1e} | "
                     f"{r['load1_before']:.1f} |")
    (out / "knobs.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
