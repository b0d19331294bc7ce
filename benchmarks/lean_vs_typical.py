"""The adapters' lean inputs against what a user would typically write: same scenario, result, speed.

Each engine runs the same workload twice or more: once through its adapter (lean), then from a copy of
that run directory whose rendered deck/script is edited by text substitution (the adapter is not
touched) into what a typical user's input adds: rotations integrated, a zero gravity fix or engine,
zero damping set up as a damping engine, per-step dumps. Each variant is rerun by hand with the run's
own inputs/rerun.sh and read back with the adapter's own read_outputs, then compared with the lean run
(platen force before the first break, intact bonds, peak force over the run) and timed (wall time of
the rerun and the engine's own stepping time). YADE's default damping 0.2 (left on by a user who does
not know it) is run as well: it is not the paper's law and the table says how far off it is.

Workload: the time_vs_error study's 30 mm quasi-static crush (653 spheres), dt 0.002, 3000 steps (to
just after the first breaks at ~2800), output every 100 steps.

    .venv/bin/python benchmarks/lean_vs_typical.py --out results/bench/lean_vs_typical [--engines ...]
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402

from common import engine_solve_seconds, host_record, markdown_table, mean_force, run_case, write_table  # noqa: E402
from common import RunResult  # noqa: E402
from demcross.adapters import get_adapter  # noqa: E402
from demcross.adapters.base import Job  # noqa: E402
from demcross.scenario import validate  # noqa: E402
from demcross.specimen import read_specimen_folder  # noqa: E402
from demcross.runs import read_run_meta  # noqa: E402

WORKLOAD = ["specimen.box=[0.03, 0.03, 0.03]", "time.dt=0.002", "time.steps=3000", "output.every=100"]

# (variant, file under inputs/, [(pattern, replacement)]): each pattern must match exactly once.
VARIANTS = {
    "liggghts": [
        ("rotations (nve/sphere)", "deck.in", [(r"fix\s+integrate \$\{integrated\} nve\n",
                                                "fix             integrate ${integrated} nve/sphere\n")]),
        ("zero gravity fix", "deck.in", [(r"(fix\s+integrate \$\{integrated\} nve(?:/sphere)?\n)",
                                          r"\1fix             gravi all gravity 0.0 vector 0.0 0.0 -1.0\n")]),
        ("per-step dump", "deck.in", [(r"(compute\s+intact all property/local batom1 batom2\n)",
                                       r"\1dump            typical all custom 1 raw/typical.dump id x y z vx vy vz fx fy fz\n")]),
    ],
    "yade": [
        ("rotations integrated", "crush.py", [(r'    b\.state\.blockedDOFs = "XYZ"  # translations only\n', "")]),
        ("per-step dump", "crush.py", [(r"(    NewtonIntegrator\(damping=0\.0, gravity=\(0\.0, 0\.0, 0\.0\)\),\n)",
                                        r'\1    PyRunner(iterPeriod=1, command="typical_dump()"),\n'),
                                       (r"(O\.dt = DT\n)", r"\1" + (
                                           "_typical = open(os.path.join(RAW, 'typical.dump'), 'w')\n"
                                           "def typical_dump():\n"
                                           "    for b in O.bodies:\n"
                                           "        _typical.write('%d %d %r %r %r\\\\n' % ((O.iter, b.id) + tuple(b.state.pos)))\n"))]),
        ("damping 0.2 (YADE's default)", "crush.py", [(r"NewtonIntegrator\(damping=0\.0,", "NewtonIntegrator(damping=0.2,")]),
    ],
    "esys": [
        ("zero gravity + zero damping groups", "crush.py", [
            (r"(\noutput = set\(OUTPUT_STEPS\)\n)",
             "\nfrom esys.lsm import GravityPrms, LinDampingPrms\n"
             "sim.createInteractionGroup(GravityPrms(name='typical-gravity', acceleration=Vec3(0.0, 0.0, 0.0)))\n"
             "sim.createInteractionGroup(LinDampingPrms(name='typical-damping', viscosity=0.0, maxIterations=100))\n"
             r"\1")]),
        ("checkpoint every 10 steps", "crush.py", [
            (r"(\noutput = set\(OUTPUT_STEPS\)\n)",
             "\nfrom esys.lsm import CheckPointPrms\n"
             "sim.createCheckPointer(CheckPointPrms(fileNamePrefix=os.path.join(RAW, 'typical_cpt'), "
             "beginTimeStep=0, endTimeStep=CALLS, timeStepIncr=10))\n"
             r"\1")]),
    ],
}


def substitute(text: str, edits) -> str:
    for pattern, repl in edits:
        text, n = re.subn(pattern, repl, text)
        if n != 1:
            raise SystemExit(f"substitution {pattern!r} matched {n} times: the rendered input changed, fix this script")
    return text


def rerun_variant(lean_dir: Path, target: Path, engine: str, filename: str, edits) -> dict:
    if target.exists():
        shutil.rmtree(target)
    shutil.copytree(lean_dir / "inputs", target / "inputs")
    (target / "raw").mkdir(parents=True)
    path = target / "inputs" / filename
    path.write_text(substitute(path.read_text(), edits))
    t0 = time.perf_counter()
    with open(target / "raw" / "engine.log", "wb") as log:
        proc = subprocess.run(["sh", "inputs/rerun.sh"], cwd=target, stdout=log, stderr=subprocess.STDOUT)
    wall = time.perf_counter() - t0
    meta = read_run_meta(lean_dir)
    scenario = validate(meta["scenario"])
    adapter = get_adapter(engine)
    job = Job(scenario=scenario, specimen=read_specimen_folder(target / "inputs"), run_dir=target,
              profile=adapter.default_profile(), options=adapter.parse_options(scenario),
              platen_z0=(meta["platen_z0_m"]["bottom"], meta["platen_z0_m"]["top"]))
    results = adapter.read_outputs(job) if proc.returncode == 0 else None
    df = results.dataset if results is not None else None
    res = RunResult(engine, target, "ok" if df is not None else f"exit {proc.returncode}",
                    timings=dict(results.engine_timings) if results is not None else {})
    return {"wall_s": wall, "df": df, "engine_solve_s": engine_solve_seconds(res), "status": res.status}


def compare(df, lean) -> dict:
    f, f0 = mean_force(df), mean_force(lean)
    b, b0 = df["bonds_intact"].to_numpy(float), lean["bonds_intact"].to_numpy(float)
    first = int(np.argmax(b0 < b0[0])) if np.any(b0 < b0[0]) else len(b0)
    return {"prebreak_force_l1": float(np.sum(np.abs(f[:first] - f0[:first])) / np.sum(np.abs(f0[:first]))),
            "peak_force_rel": float(abs(f.max() - f0.max()) / f0.max()),
            "bonds_intact_diff_end": int(b[-1] - b0[-1])}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--engines", default="liggghts,yade,esys")
    args = ap.parse_args(argv)
    out = args.out.resolve()
    runs = out / "runs"
    host = {"start": host_record()}
    print(f"load at start: {host['start']['uptime']}", flush=True)
    rows = []
    for engine in args.engines.split(","):
        lean = run_case(engine, runs / f"{engine}__lean", WORKLOAD)
        if not lean.ok:
            print(f"{engine}: lean run failed: {lean.error}")
            continue
        lean_solve = engine_solve_seconds(lean)
        rows.append({"engine": engine, "variant": "lean (adapter)", "status": "ok", "wall_s": lean.timings.get("solve"),
                     "engine_solve_s": lean_solve, "slowdown": 1.0, "prebreak_force_l1": 0.0, "peak_force_rel": 0.0,
                     "bonds_intact_diff_end": 0})
        print(f"{engine:9s} lean: child {lean.timings.get('solve'):.2f} s, engine {lean_solve}", flush=True)
        variants = VARIANTS.get(engine, [])
        combined = [(v[0], v[1], v[2]) for v in variants if "damping 0.2" not in v[0]]
        if len(combined) > 1:
            variants = variants + [("all of the above (same physics)", combined[0][1],
                                    [e for v in combined for e in v[2]])]
        for label, filename, edits in variants:
            name = re.sub(r"[^A-Za-z0-9]+", "_", label).strip("_")
            r = rerun_variant(lean.out, runs / f"{engine}__{name}", engine, filename, edits)
            row = {"engine": engine, "variant": label, "status": r["status"], "wall_s": r["wall_s"],
                   "engine_solve_s": r["engine_solve_s"]}
            if r["df"] is not None:
                row.update(compare(r["df"], lean.df))
                if r["engine_solve_s"] and lean_solve:
                    row["slowdown"] = r["engine_solve_s"] / lean_solve
            rows.append(row)
            print(f"{engine:9s} {label}: {row}", flush=True)
    df = write_table(rows, out, "lean_vs_typical")
    host["end"] = host_record()
    (out / "summary.json").write_text(json.dumps({"host": host, "workload": WORKLOAD}, indent=2) + "\n")
    (out / "lean_vs_typical.md").write_text(markdown_table(df, [
        "engine", "variant", "status", "wall_s", "engine_solve_s", "slowdown", "prebreak_force_l1", "peak_force_rel",
        "bonds_intact_diff_end"]) + "\n")
    print(f"load at end: {host['end']['uptime']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
