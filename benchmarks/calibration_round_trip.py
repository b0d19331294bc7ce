"""The calibration round trip and the cross-engine check of docs/calibration.md, measured.

    .venv/bin/python benchmarks/calibration_round_trip.py OUT [--engine reference|liggghts] [--realisations N]
                                                              [--grid N] [--across]

1. Runs examples/calibration/tension-quasistatic.toml as written (the known parameters: k = 1000 N/m^3,
   break distances 0.3 mm) on --engine and takes its E, tensile peak and strain at peak as targets.
2. Writes OUT/round-trip-ENGINE.toml: examples/calibration/round-trip.toml (its bounds, so its starting
   point, and method) with those targets and --realisations, and runs `demcross calibrate` on it:
   recovered parameters against the known ones, engine runs, wall time, exit status.
3. --grid N: the same targets with method = "grid", N points per axis (N^3 candidates): the best grid
   point's misfit and parameter errors, the grid's runs and wall time.
4. --across: the calibrated scenario (OUT/cal-ENGINE/calibrated/...) run as written on every other engine
   and on the reference emulating ESyS-Particle (the oracle of ESyS's fidelity table): its properties
   against the calibrating engine's.
Every line printed is a measurement; `uptime` is printed before and after each step.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import time
import tomllib
from pathlib import Path
from demcross.runs import read_run_meta

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "examples" / "calibration"
SCENARIO = EXAMPLES / "tension-quasistatic.toml"
TARGETS = ("youngs_modulus_Pa", "peak_stress_Pa", "strain_at_peak")
KNOWN = {"law.bond_stiffness": 1000.0, "law.break_tension": 3e-4, "law.break_compression": 3e-4}
DEMCROSS = str(Path(sys.executable).parent / "demcross")
EMULATE_ESYS = ['engines.reference.emulate="esys"', 'engines.reference.integrator="symplectic-euler"']


def uptime() -> str:
    return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()


def run(scenario: Path, engine: str, out: Path, sets=(), reuse=False) -> tuple[dict, float]:
    started = time.monotonic()
    if reuse and (out / "run.json").is_file():
        meta = read_run_meta(out)
        if meta.get("status") == "ok" and meta.get("overrides", []) == list(sets):
            return meta["response"], float("nan")
    proc = subprocess.run([DEMCROSS, "run", str(scenario), "--engine", engine, "--out", str(out), "--force",
                           "--quiet", *(a for s in sets for a in ("--set", s))], capture_output=True, text=True)
    if proc.returncode != 0:
        raise SystemExit(f"{engine} run of {scenario} failed ({proc.returncode}): {proc.stderr[-2000:]}")
    return read_run_meta(out)["response"], time.monotonic() - started


def calibration_toml(targets: dict, method: dict) -> str:
    spec = tomllib.loads((EXAMPLES / "round-trip.toml").read_text())
    lines = ["[[experiment]]", f"scenario = {json.dumps(str(SCENARIO))}",
             "targets = { " + ", ".join(f"{k} = {v!r}" for k, v in targets.items()) + " }", "", "[parameters]"]
    lines += [f'"{k}" = [{lo!r}, {hi!r}]' for k, (lo, hi) in spec["parameters"].items()]
    lines += ["", "[method]"] + [f"{k} = {json.dumps(v)}" for k, v in {**spec["method"], **method}.items()]
    return "\n".join(lines) + "\n"


def calibrate(toml: Path, engine: str, out: Path) -> tuple[dict, int, float]:
    started = time.monotonic()
    proc = subprocess.run([DEMCROSS, "calibrate", str(toml), "--out", str(out), "--engine", engine, "--cores", "2"],
                          capture_output=True, text=True)
    wall = time.monotonic() - started
    if proc.returncode not in (0, 4):
        raise SystemExit(f"calibrate failed ({proc.returncode}): {proc.stderr[-3000:]}")
    return json.loads((out / "calibration.json").read_text()), proc.returncode, wall


def describe(result: dict, status: int, wall: float, label: str) -> None:
    print(f"{label}: exit {status}, met {result['met']}, {result['runs']} engine runs, {wall:.1f} s wall")
    for name, value in result["parameters"].items():
        print(f"  {name} = {value:.6g} (known {KNOWN[name]:g}: {100 * (value / KNOWN[name] - 1):+.2f} %)")
    for exp, per in result["targets"].items():
        for p, v in per.items():
            spread = "" if v["spread"] is None else f", spread {v['spread']:.3g}"
            print(f"  {exp} {p}: target {v['target']:.6g}, achieved {v['achieved']:.6g}, misfit "
                  f"{v['relative_misfit']:.3g}{spread}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("out", type=Path)
    ap.add_argument("--engine", default="reference")
    ap.add_argument("--realisations", type=int, default=1)
    ap.add_argument("--grid", type=int, default=0, help="also a grid of N points per axis")
    ap.add_argument("--across", action="store_true", help="rerun the calibrated scenario on the other engines")
    ap.add_argument("--reuse", action="store_true", help="reuse the --across runs already in OUT (same overrides)")
    args = ap.parse_args(argv)
    out = args.out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    engine = args.engine

    print(uptime())
    known, wall = run(SCENARIO, engine, out / f"known-{engine}")
    targets = {p: known[p] for p in TARGETS}
    print(f"known parameters on {engine} ({wall:.1f} s): " + ", ".join(f"{p} = {v!r}" for p, v in targets.items()))

    toml = out / f"round-trip-{engine}.toml"
    toml.write_text(calibration_toml(targets, {"realisations": args.realisations}))
    print(uptime())
    result, status, wall = calibrate(toml, engine, out / f"cal-{engine}")
    describe(result, status, wall, f"scaling on {engine}, {args.realisations} realisation(s)")
    print(uptime())

    if args.grid:
        n = args.grid
        grid = out / f"grid-{engine}.toml"
        grid.write_text(calibration_toml(targets, {"name": "grid", "realisations": args.realisations,
                                                   "budget": n ** 3 * args.realisations}))
        result_g, status_g, wall_g = calibrate(grid, engine, out / f"grid-{engine}")
        describe(result_g, status_g, wall_g, f"grid {n}x{n}x{n} on {engine}")
        print(uptime())

    if args.across:
        calibrated = out / f"cal-{engine}" / "calibrated" / f"{next(iter(result['experiments']))}.toml"
        achieved = {p: v["achieved"] for per in result["targets"].values() for p, v in per.items()}
        spread = {p: v["spread"] for per in result["targets"].values() for p, v in per.items()}
        print(f"calibrated scenario: {calibrated} (best candidate {result['best_candidate']})")
        rows = [(engine, []), *((e, []) for e in ("reference", "liggghts", "yade", "esys") if e != engine),
                ("reference~esys", EMULATE_ESYS)]
        got = {}
        for label, sets in rows:
            props, wall = run(calibrated, label.split("~")[0], out / f"across-{label.replace('~', '-')}", sets,
                              reuse=args.reuse)
            got[label] = props
            diffs = ", ".join(
                f"{p} {props[p]:.9g} ({props[p] / got[engine][p] - 1:+.1e} vs {engine} as written, "
                f"{props[p] / achieved[p] - 1:+.1e} vs its mean"
                + (f", spread {spread[p] / achieved[p]:.1e}" if spread[p] is not None else "") + ")"
                for p in TARGETS)
            print(f"  {label:15s} {wall:6.1f} s  {diffs}")
        print("  esys against its oracle (reference~esys): " + ", ".join(
            f"{p} {(got['esys'][p] / got['reference~esys'][p] - 1):+.2e}" for p in TARGETS))
        print(uptime())
    return 0


if __name__ == "__main__":
    sys.exit(main())
