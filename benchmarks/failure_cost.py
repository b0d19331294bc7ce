"""What break events and fragments cost a 1e5-sphere LIGGGHTS run (issue 26: less than 5 %).

The run: the `paper` preset (the calibrated crush, its platens, 100 steps, a row every step, snapshots at
the paper's images 10, 50, 75, 100) on `specimen.tiles = [4, 4, 2]` of the paper's packing (107136
spheres), so that tens of thousands of bonds break. Its cost of events and fragments has two parts:

* demcross's part, measured inside one run (the run is executed in this process): the CPU time
  (process_time, every thread of this process) of reading the break logs (events.read_break_logs, called
  by the adapter), of the runner's events step (events.publish: the check against the dataset, writing
  events.parquet/csv) and of its fragments step (fragments.publish: the dataset columns, each snapshot's
  components, fragments.parquet/csv), over the CPU time of the whole run (this process's and its
  children's, the engine's: getrusage). CPU, not wall: on a shared machine the wall time of a stage
  depends on who else runs; the run.json wall stages are kept beside.
* the engine's part: the bond style's `log` (one fprintf per break). It cannot be switched off inside one
  run, so the same inputs run again by hand (inputs/rerun.sh) without and with `log raw/breaks` in the
  deck, alternately, `--pairs` times (the logged run last, so raw/ ends with the run's logs); each pair's
  ratio of the CPU time (user + sys of mpirun and its children) and of LIGGGHTS' Loop time, with the load
  before each run.

    .venv/bin/python benchmarks/failure_cost.py --out results/bench/failure_cost [--pairs 3] [--ranks 1]

Writes failure_cost.json and prints a Markdown summary (docs/benchmarks.md, section "Break events and
fragments").
"""

from __future__ import annotations

import argparse
import contextlib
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
from demcross import events, fragments  # noqa: E402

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
    cpu = {"read_break_logs": 0.0, "events_publish": 0.0, "fragments_publish": 0.0}
    with cpu_timed(events, "read_break_logs", cpu), cpu_timed(events, "publish", cpu, "events_publish"), \
            cpu_timed(fragments, "publish", cpu, "fragments_publish"):
        own0, children0 = resource.getrusage(resource.RUSAGE_SELF), children_cpu()
        res = run_case("liggghts", run, OVERRIDES, base="paper", ranks=args.ranks if args.ranks > 1 else None,
                       timeout_s=3600)
        own1 = resource.getrusage(resource.RUSAGE_SELF)
        run_cpu = (own1.ru_utime + own1.ru_stime - own0.ru_utime - own0.ru_stime) + (children_cpu() - children0)
    if not res.ok:
        raise SystemExit(f"the run failed: {res.error}")
    meta = res.meta
    parse = meta["timings_breakdown_s"]["parse"]
    demcross_cpu = sum(cpu.values())
    in_run = {"spheres": meta["specimen"]["particles"], "bonds": meta["specimen"]["bonds"],
              "breaks": int(meta["events"]["count"]), "fragments_at_end": meta["fragments"]["fragments_at_end"],
              "run_cpu_s": run_cpu, "cpu_s": cpu, "demcross_cpu_share": demcross_cpu / run_cpu,
              "wall_total_s": float(meta["timings_s"]["total"]),
              "wall_parse_s": {k: parse[k] for k in ("read_outputs", "events", "fragments") if k in parse},
              "run_load": meta["host"]["loadavg"]}
    pairs = []
    for _ in range(args.pairs):
        b, a = engine_run(run, False), engine_run(run, True)
        pairs.append({"with": a, "without": b, "loop_ratio": a["loop_s"] / b["loop_s"], "cpu_ratio": a["cpu_s"] / b["cpu_s"],
                      "added_cpu_s": a["cpu_s"] - b["cpu_s"]})
    engine_added = sum(p["added_cpu_s"] for p in pairs) / len(pairs) if pairs else None
    total_share = (demcross_cpu + engine_added) / run_cpu if pairs else None
    out = {"host": host, "overrides": OVERRIDES, "ranks": args.ranks, "in_run": in_run, "engine_pairs": pairs,
           "engine_added_cpu_s": engine_added, "added_share": total_share}
    (args.out / "failure_cost.json").write_text(json.dumps(out, indent=2) + "\n")
    print(f"host: {host['uptime']}")
    print(f"{in_run['spheres']} spheres, {in_run['bonds']} bonds, {in_run['breaks']} breaks, "
          f"{in_run['fragments_at_end']} fragments at the end; the run's CPU {run_cpu:.1f} s "
          f"(wall {in_run['wall_total_s']:.1f} s, load {in_run['run_load']})")
    print(f"demcross's part in that run, CPU: reading the logs {cpu['read_break_logs']:.3f} s + events "
          f"{cpu['events_publish']:.3f} s + fragments {cpu['fragments_publish']:.3f} s = "
          f"{100 * in_run['demcross_cpu_share']:.2f} % of the run's CPU")
    for k, p in enumerate(pairs):
        print(f"engine pair {k + 1}: CPU with/without log {p['with']['cpu_s']:.2f}/{p['without']['cpu_s']:.2f} s "
              f"= {p['cpu_ratio']:.4f}; Loop {p['with']['loop_s']:.2f}/{p['without']['loop_s']:.2f} s = "
              f"{p['loop_ratio']:.4f} (loads {p['with']['load_before']:.2f}, {p['without']['load_before']:.2f}; "
              f"{p['with']['log_lines']} lines logged)")
    if pairs:
        print(f"added in all: ({demcross_cpu:.2f} s + the log's {engine_added:.2f} s) / {run_cpu:.1f} s = "
              f"{100 * total_share:.2f} % of the run's CPU")
    shutil.rmtree(run / "snapshots", ignore_errors=True)  # hundreds of MB; the numbers are in the json
    return 0


@contextlib.contextmanager
def cpu_timed(module, name: str, into: dict, key: str | None = None):
    """module.name, while the block runs, adds its CPU time (process_time) to into[key or name]."""
    original = getattr(module, name)

    def timed(*args, **kwargs):
        t0 = time.process_time()
        try:
            return original(*args, **kwargs)
        finally:
            into[key or name] += time.process_time() - t0

    setattr(module, name, timed)
    try:
        yield
    finally:
        setattr(module, name, original)


if __name__ == "__main__":
    sys.exit(main())
