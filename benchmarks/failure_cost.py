"""What break events and fragments cost a 1e5-sphere LIGGGHTS run (issue 26: less than 5 %).

The run: the `paper` preset (the calibrated crush, its platens, 100 steps, a row every step, snapshots at
the paper's images 10, 50, 75, 100) on `specimen.tiles = [4, 4, 2]` of the paper's packing (107136
spheres), so that tens of thousands of bonds break. Its cost of events and fragments has two parts:

* demcross's part, measured inside one run: the runner's parse stages `events` (the check against the
  dataset and writing events.parquet/csv) and `fragments` (the dataset columns, each snapshot's
  components, fragments.parquet/csv), plus reading the break logs (timed here on the run's own raw/,
  right after it), over the run's total time (run.json timings_s.total): a ratio of one run.
* the engine's part: the bond style's `log` (one fprintf per break). It cannot be switched off inside one
  run, so the same inputs run again by hand (inputs/rerun.sh) with and without `log raw/breaks` in the
  deck, alternately, `--pairs` times; each pair's ratio of LIGGGHTS' Loop time and of the CPU time
  (user + sys of mpirun and its children), with the load before each run.

    .venv/bin/python benchmarks/failure_cost.py --out results/bench/failure_cost [--pairs 3] [--ranks 1]

Writes failure_cost.json and prints a Markdown summary (docs/benchmarks.md, section "Break events and
fragments").
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import host_record, loop_seconds, run_case  # noqa: E402
from demcross import events  # noqa: E402

OVERRIDES = ["specimen.tiles=[4, 4, 2]", "output.snapshots=[10, 50, 75, 100]"]
LOG_WORDS = " log raw/breaks"


def children_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def engine_run(run: Path, with_log: bool) -> dict:
    """The run's engine again from its inputs/ (rerun.sh), its deck with or without the break log."""
    deck = run / "inputs" / "deck.in"
    text = deck.read_text()
    logged = text if LOG_WORDS in text else None
    if not with_log:
        deck.write_text(text.replace(LOG_WORDS, ""))
    for old in (run / "raw").glob("breaks.*.txt"):
        old.unlink()
    load = os.getloadavg()[0]
    cpu0, t0 = children_cpu(), time.perf_counter()
    proc = subprocess.run(["sh", str(run / "inputs" / "rerun.sh")], capture_output=True, text=True)
    wall, cpu = time.perf_counter() - t0, children_cpu() - cpu0
    if logged is not None:
        deck.write_text(logged)
    if proc.returncode != 0:
        raise SystemExit(f"liggghts failed: {proc.stderr[-2000:]}")
    return {"with_log": with_log, "load_before": load, "wall_s": wall, "cpu_s": cpu,
            "loop_s": loop_seconds(run / "raw" / "log.liggghts"),
            "log_lines": sum(len(p.read_text().splitlines()) - 1 for p in (run / "raw").glob("breaks.*.txt"))}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--pairs", type=int, default=3, help="engine runs with and without the log, alternately")
    ap.add_argument("--ranks", type=int, default=1)
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    run = args.out / "run"
    host = host_record()
    res = run_case("liggghts", run, OVERRIDES, base="paper", ranks=args.ranks if args.ranks > 1 else None,
                   timeout_s=3600)
    if not res.ok:
        raise SystemExit(f"the run failed: {res.error}")
    meta = res.meta
    parse = meta["timings_breakdown_s"]["parse"]
    logs = sorted((run / "raw").glob("breaks.*.txt"))
    t0 = time.perf_counter()
    ev = events.read_break_logs("liggghts", logs, _bonds(run), meta["stability"]["dt_used"],
                                first_id=1)
    read_s = time.perf_counter() - t0
    total = float(meta["timings_s"]["total"])
    demcross_part = parse["events"] + parse["fragments"] + read_s
    in_run = {"spheres": meta["specimen"]["particles"], "bonds": meta["specimen"]["bonds"], "breaks": int(len(ev)),
              "fragments_at_end": meta["fragments"]["fragments_at_end"], "total_s": total,
              "parse_events_s": parse["events"], "parse_fragments_s": parse["fragments"], "read_break_logs_s": read_s,
              "demcross_share": demcross_part / total, "run_load": meta["host"]["loadavg"]}
    pairs = []
    for _ in range(args.pairs):
        a, b = engine_run(run, True), engine_run(run, False)
        pairs.append({"with": a, "without": b, "loop_ratio": a["loop_s"] / b["loop_s"], "cpu_ratio": a["cpu_s"] / b["cpu_s"]})
    out = {"host": host, "overrides": OVERRIDES, "ranks": args.ranks, "in_run": in_run, "engine_pairs": pairs}
    (args.out / "failure_cost.json").write_text(json.dumps(out, indent=2) + "\n")
    print(f"host: {host['uptime']}")
    print(f"{in_run['spheres']} spheres, {in_run['bonds']} bonds, {in_run['breaks']} breaks, "
          f"{in_run['fragments_at_end']} fragments at the end; run total {total:.1f} s (load {in_run['run_load']})")
    print(f"demcross's part in that run: events {parse['events']:.3f} s + fragments {parse['fragments']:.3f} s + "
          f"reading the logs {read_s:.3f} s = {100 * in_run['demcross_share']:.2f} % of the total")
    for k, p in enumerate(pairs):
        print(f"engine pair {k + 1}: Loop with/without log {p['with']['loop_s']:.2f}/{p['without']['loop_s']:.2f} s "
              f"= {p['loop_ratio']:.4f}; CPU {p['with']['cpu_s']:.2f}/{p['without']['cpu_s']:.2f} s = "
              f"{p['cpu_ratio']:.4f} (loads {p['with']['load_before']:.2f}, {p['without']['load_before']:.2f}; "
              f"{p['with']['log_lines']} lines logged)")
    shutil.rmtree(run / "snapshots", ignore_errors=True)  # hundreds of MB; the numbers are in the json
    return 0


def _bonds(run: Path):
    from demcross.specimen import read_specimen_folder

    return read_specimen_folder(run / "inputs").bonds


if __name__ == "__main__":
    sys.exit(main())
