"""What sending the smoke reproduction to SLURM costs, on the local single-node cluster.

    .venv/bin/python benchmarks/cluster_overhead.py [--out results/cluster_overhead] [--poll 20]

Starts the local cluster (workflows/localcluster.py), runs
`demcross reproduce --engine reference --engine liggghts --preset smoke --realisations 2` once locally and
once with `--profile slurm`, then stops the cluster. Per SLURM run it reports, from sacct and the
pipeline's own log:
  queue wait      submit -> start (sacct)
  job overhead    job elapsed (sacct) - the run's own wall time (run.json timings_s.total): the srun step,
                  the Snakemake instance inside the job, the demcross start-up
  poll latency    job end (sacct) -> the pipeline logging the job finished
and the wall time of both reproductions, with `uptime` before and after. Results: OUT/overhead.json.
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
import time
from datetime import datetime
from pathlib import Path

from demcross.workflows.localcluster import ACCOUNT, PARTITION, TAG, LocalCluster
from demcross.runs import read_run_meta

ARGS = ["reproduce", "--engine", "reference", "--engine", "liggghts", "--preset", "smoke", "--realisations", "2"]


def timed(argv: list[str], env: dict | None = None) -> float:
    t0 = time.monotonic()
    subprocess.run(argv, check=True, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.monotonic() - t0


def sacct_times(env: dict) -> dict[str, dict[str, datetime]]:
    out = subprocess.run(["sacct", "-n", "-X", "-P", "-o", "JobID,Submit,Start,End,Comment"], env=env,
                         capture_output=True, text=True, check=True).stdout
    jobs = {}
    for line in out.splitlines():
        job, submit, start, end, comment = line.split("|")
        jobs[job] = {"submit": datetime.fromisoformat(submit), "start": datetime.fromisoformat(start),
                     "end": datetime.fromisoformat(end), "comment": comment}
    return jobs


def finished_at(log: Path) -> dict[str, datetime]:
    """SLURM job id -> when the pipeline logged its job finished."""
    text = log.read_text()
    slurm_of = dict(re.findall(r"Job (\d+) has been submitted with SLURM jobid (\d+)", text))
    done = {}
    stamp = None
    for line in text.splitlines():
        m = re.match(r"\[(\w{3} \w{3} +\d+ [\d:]+ \d{4})\]", line)
        if m:
            stamp = datetime.strptime(m.group(1), "%a %b %d %H:%M:%S %Y")
        m = re.match(r"Finished jobid: (\d+)", line)
        if m and m.group(1) in slurm_of and stamp:
            done[slurm_of[m.group(1)]] = stamp
    return done


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--out", type=Path, default=Path("results/cluster_overhead"))
    parser.add_argument("--poll", type=int, default=None, help="--slurm-poll (default: the profile's)")
    args = parser.parse_args()
    out = args.out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    demcross = [sys.executable, "-m", "demcross.cli"]
    result = {"uptime_before": subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()}
    result["local_s"] = timed(demcross + ARGS + ["--out", str(out / "local"), "--force"])
    cluster = LocalCluster.start(die_with_parent=True)
    try:
        env = {**cluster.env(), TAG: str(cluster.root)}
        slurm = demcross + ARGS + ["--out", str(out / "slurm"), "--force", "--profile", "slurm",
                                   "--slurm-account", ACCOUNT, "--slurm-partition", PARTITION]
        if args.poll:
            slurm += ["--slurm-poll", str(args.poll)]
        result["slurm_s"] = timed(slurm, env)
        jobs = sacct_times(env)
    finally:
        cluster.stop()
    result["uptime_after"] = subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    log = max((out / "slurm" / ".snakemake" / "log").glob("*.log"), key=lambda p: p.stat().st_mtime)
    done = finished_at(log)
    runs = []
    for job, t in jobs.items():
        label = t["comment"].removeprefix("rule_run_wildcards_")
        scenario, rest = label.split("_", 1)
        name, real = rest.rsplit("_", 1)
        meta = read_run_meta(out / "slurm" / "runs" / scenario / name / f"r{real}")
        elapsed = (t["end"] - t["start"]).total_seconds()
        runs.append({"run": label, "job": job, "queue_wait_s": (t["start"] - t["submit"]).total_seconds(),
                     "job_elapsed_s": elapsed, "run_total_s": meta["timings_s"]["total"],
                     "job_overhead_s": elapsed - meta["timings_s"]["total"],
                     "poll_latency_s": (done[job] - t["end"]).total_seconds() if job in done else None})
    result["runs"] = runs
    (out / "overhead.json").write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
