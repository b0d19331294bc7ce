"""dt from an accuracy target: fit the pre-break platen-force error law, then check dt = "auto" against it.

The error is demcross.stability.prebreak_force_error: the relative L1 distance of the mean platen force,
over the output rows before the first bond break, from a converged run of the same scenario at
X_CONVERGED x the stability limit, both with a row every step (the converged one is interpolated onto
the run's times). All runs are on the reference engine (LIGGGHTS and YADE give its numbers to
round-off: docs/benchmarks.md section 1), through demcross.runner.execute like `demcross run`.

fit     FIT cases (specimens and laws that are none of the presets): dt = x * limit for x in X_SWEEP;
        one exponent for all cases (least squares on log error, one intercept per case); then, at
        exponent 2, the largest error / x^2 and error / (omega_platen dt)^2 over the fit points: the two
        constants of the law in demcross/stability.py (an upper envelope).
verify  VERIFY cases (the smoke, paper, paper-literal and quasistatic families, shortened): for each
        target in TARGETS a run with dt = "auto" and time.accuracy = target, and one run with
        time.safety = 0.05 (the old "auto"); measured against predicted error, and the speed-up
        (steps and wall time) against safety 0.05.

fit-damped, verify-damped   the same for the law's local-damping term (parallel bond): FIT_DAMPED gives
        its constant (damped_law), VERIFY_DAMPED checks dt = "auto" with it (docs/benchmarks.md 2b).

    .venv/bin/python benchmarks/accuracy.py --out results/bench/accuracy [--stage fit|verify|both|fit-damped|verify-damped]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from common import host_record, markdown_table, run_case, write_table  # noqa: E402
from demcross.runner import resolve_dt  # noqa: E402
from demcross.scenario import load_scenario  # noqa: E402
from demcross.specimen import build_specimen  # noqa: E402
from demcross.stability import (COHERENT_IMPACT_PLATEN_ERROR_CONSTANT, DAMPING_ERROR_CONSTANT,  # noqa: E402
                                DAMPING_ERROR_EXPONENT, ERROR_CONSTANT, ERROR_EXPONENT, IMPACT_PLATEN_ERROR_CONSTANT,
                                PLATEN_ERROR_CONSTANT, prebreak_force_error)
from demcross.runs import read_run_meta  # noqa: E402

X_SWEEP = [0.05, 0.1, 0.2, 0.4]
X_CONVERGED = 0.01
TARGETS = [1e-3, 1e-4, 1e-5]

# name: (base preset, overrides, simulated time in s: past the first break)
FIT = {
    "fast-small (12 mm, r 0.8-2 mm, k 2000, bt 0.2 mm, 5 mm/s)": (
        "quasistatic", ["specimen.box=[0.012, 0.012, 0.012]", "specimen.radius=[0.0008, 0.002]",
                        "law.bond_stiffness=2000.0", "law.repulsion_stiffness=2000.0", "law.wall_stiffness=2000.0",
                        "law.density=800.0", "law.break_tension=2e-4", "law.break_compression=2e-4",
                        "loading.velocity=0.005"], 0.25),
    "accelerating (20 mm, r 1-3 mm, paper law, 0.05 m/s^2)": (
        "quasistatic", ["specimen.box=[0.02, 0.02, 0.02]", "specimen.radius=[0.001, 0.003]",
                        'loading.motion="accelerate"', "loading.acceleration=0.05"], 0.8),
    "stiff contacts (15 mm, r 1-2.5 mm, k_r = k_w = 10 k, 2 mm/s)": (
        "quasistatic", ["specimen.box=[0.015, 0.015, 0.015]", "specimen.radius=[0.001, 0.0025]",
                        "law.repulsion_stiffness=10000.0", "law.wall_stiffness=10000.0",
                        "law.break_tension=3e-4", "law.break_compression=3e-4", "loading.velocity=0.002"], 0.5),
}
# Simple-cubic lattices (their own scenario files, written under OUT/scenarios; base "lattice:NXxNYxNZ"):
# r = 2 mm, the paper's law with k = 1000, walls k_w, platens starting at speed (an impact that rings the
# platen layer in phase: the finding), or accelerating from rest.
IMPACT = ['loading.motion="velocity"', "loading.velocity=1e-4"]
FIT_IMPACT = {
    "lattice 4x4x6, walls 10 k, velocity start": ("lattice:4x4x6", IMPACT + ["law.wall_stiffness=10000.0"], 3.0),
    "lattice 3x3x8, walls 10 k, velocity start": ("lattice:3x3x8", IMPACT + ["law.wall_stiffness=10000.0"], 3.0),
    "lattice 4x4x6, walls 30 k, velocity start": ("lattice:4x4x6", IMPACT + ["law.wall_stiffness=30000.0"], 3.0),
    "lattice 4x4x6, walls 1 k, velocity start": ("lattice:4x4x6", IMPACT + ["law.wall_stiffness=1000.0"], 3.0),
    "smoke, walls 10 k (velocity start)": ("smoke", ["law.wall_stiffness=10000.0"], 0.3),
}
# Polydisperse packings struck at speed by stiff platens (docs/benchmarks.md 2b: the law still misses
# "quasistatic 20 mm, walls 30 k"): the data a refit of the strike term needs, over stiffness ratio and speed.
STRIKE_STUDY = {
    "strike: quasistatic 20 mm, walls 10 k": ("quasistatic", ["specimen.box=[0.02, 0.02, 0.02]", "law.wall_stiffness=10000.0"], 1.0),
    "strike: quasistatic 20 mm, walls 30 k": ("quasistatic", ["specimen.box=[0.02, 0.02, 0.02]", "law.wall_stiffness=30000.0"], 1.0),
    "strike: quasistatic 20 mm, walls 30 k, 4x the speed": (
        "quasistatic", ["specimen.box=[0.02, 0.02, 0.02]", "law.wall_stiffness=30000.0", "loading.velocity=0.002"], 0.25),
    "strike: smoke, walls 30 k": ("smoke", ["law.wall_stiffness=30000.0"], 0.3),
}
VERIFY = {
    "lattice 5x5x5, walls 10 k, velocity start": ("lattice:5x5x5", IMPACT + ["law.wall_stiffness=10000.0"], 3.0),
    "lattice 4x4x6, walls 20 k, half the speed": ("lattice:4x4x6", ['loading.motion="velocity"', "loading.velocity=5e-5",
                                                                   "law.wall_stiffness=20000.0"], 6.0),
    "lattice 4x4x6, walls 10 k, accelerating from rest": ("lattice:4x4x6", ["law.wall_stiffness=10000.0"], 10.0),
    "quasistatic 20 mm, walls 30 k": ("quasistatic", ["specimen.box=[0.02, 0.02, 0.02]", "law.wall_stiffness=30000.0"], 1.0),
    "smoke (preset)": ("smoke", [], 0.3),
    "paper (preset, 3348 spheres)": ("paper", [], 0.1),
    "paper-literal (preset, nothing breaks)": ("paper-literal", [], 0.1),
    "quasistatic (law and loading; 20 mm cube)": ("quasistatic", ["specimen.box=[0.02, 0.02, 0.02]"], 4.0),
}

# Local damping (parallel bond) switches its force's sign with each velocity component's sign, so its error
# does not fall as dt^2 (pbm-smoke, damping 0.7: 4.5e-4 at 0.154 x limit, 1.07e-4 at 0.0488: dt^1.25, and
# 1.07 x a target of 1e-4): the law's damping term, fitted on these (none of them a preset) and checked on
# VERIFY_DAMPED. The parallel bond's stiffnesses of pbm-smoke throughout, platens striking at 1 m/s.
FIT_DAMPED = {
    "pb damped 0.7, 12 mm, r 0.8-2 mm": (
        "pbm-smoke", ["specimen.box=[0.012, 0.012, 0.012]", "specimen.radius=[0.0008, 0.002]"], 3.2e-5),
    "pb damped 0.3, r 1.2-3 mm, wall friction 0.3": (
        "pbm-smoke", ["specimen.radius=[0.0012, 0.003]", "law.local_damping=0.3", "law.wall_friction=0.3"], 3.2e-5),
}
VERIFY_DAMPED = {
    "pbm-smoke (preset: damped 0.7)": ("pbm-smoke", [], 3.2e-5),
    "pb damped 0.5, 20 mm, r 1.5-3.5 mm, 0.5 m/s": (
        "pbm-smoke", ["specimen.box=[0.02, 0.02, 0.02]", "specimen.radius=[0.0015, 0.0035]", "law.local_damping=0.5",
                      "loading.velocity=0.5"], 6e-5),
    "pbm-smoke undamped": ("pbm-smoke", ["law.local_damping=0.0"], 3.2e-5),
}


def lattice_base(out: Path, base: str) -> str:
    """A preset name as it is, or "lattice:NXxNYxNZ" as the path of that lattice's scenario (written once)."""
    if not base.startswith("lattice:"):
        return base
    nx, ny, nz = (int(v) for v in base.split(":")[1].split("x"))
    folder = out / "scenarios" / f"lattice_{nx}x{ny}x{nz}"
    if not (folder / "scenario.toml").is_file():
        sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
        from helpers import write_scenario

        r = 0.002
        spheres = [{"x": r + 2 * r * i, "y": r + 2 * r * j, "z": r + 2 * r * k, "r": r}
                   for k in range(nz) for j in range(ny) for i in range(nx)]
        write_scenario(folder, spheres, name=f"lattice-{nx}x{ny}x{nz}", specimen={"bond_tolerance": 1e-6},
                       law={"bond_stiffness": 1000.0, "repulsion_stiffness": 1000.0, "wall_stiffness": 1000.0,
                            "density": 1000.0, "break_tension": 1e-4, "break_compression": 1e-4},
                       loading={"motion": "accelerate", "acceleration": 5e-6}, time={"dt": "auto", "steps": 100})
    return str(folder / "scenario.toml")


def dense(base: str, overrides: list[str], dt, steps: int) -> list[str]:
    return overrides + [f"time.dt={json.dumps(dt) if isinstance(dt, str) else repr(dt)}", f"time.steps={steps}",
                        "output.every=1", "output.snapshots=[]"]


def limit_for(base: str, overrides: list[str], duration: float) -> float:
    """The limit the runner uses for a run of this length (its platen reach depends on the length)."""
    sc = load_scenario(base, overrides)
    sp = build_specimen(sc)
    guess = 0.01
    for _ in range(3):
        _, step = resolve_dt(load_scenario(base, dense(base, overrides, guess, max(1, math.ceil(duration / guess)))),
                             sp, allow_unstable=True, solve=True)
        guess = 0.1 * step.dt_limit
    return step.dt_limit


def auto_steps(base: str, overrides: list[str], duration: float, extra: list[str]) -> tuple[int, float]:
    """steps so that a dt = "auto" run covers `duration` (its dt depends on the steps through the reach)."""
    sc = load_scenario(base, overrides)
    sp = build_specimen(sc)
    steps = 100
    for _ in range(4):
        resolved, _ = resolve_dt(load_scenario(base, dense(base, overrides + extra, "auto", steps)), sp, False)
        new = max(1, math.ceil(duration / resolved.numeric_dt))
        if new == steps:
            break
        steps = new
    return steps, resolved.numeric_dt


def converged_run(out: Path, name: str, base: str, overrides: list[str], duration: float,
                  finest: float | None = None):
    """The run the errors are measured against: at X_CONVERGED x the limit, or a tenth of `finest` (the
    smallest dt measured against it) when that is smaller (dt = "auto" goes below 0.01 x the limit on
    a lattice struck by its platens, where a reference at 0.01 would be the less accurate of the two)."""
    limit = limit_for(base, overrides, duration)
    dt = X_CONVERGED * limit if finest is None else min(X_CONVERGED * limit, 0.1 * finest)
    folder = out / "runs" / f"{slug(name)}__converged"
    ov = dense(base, overrides, dt, math.ceil(duration / dt))
    try:  # the converged run of an earlier stage, if it is the same run
        meta = read_run_meta(folder)
        if meta["overrides"] == ov and meta["status"] == "ok":
            from common import RunResult
            from demcross import dataset

            return limit, RunResult("reference", folder, "ok", meta=meta, df=dataset.read(folder))
    except (OSError, KeyError, ValueError):
        pass
    res = run_case("reference", folder, ov, base=base, timeout_s=1800)
    if not res.ok:
        raise SystemExit(f"{name}: the converged run failed: {res.error}")
    bonds = res.df["bonds_intact"].to_numpy(float)
    if not (bonds < bonds[0]).any() and "nothing breaks" not in name:
        print(f"warning: {name}: no bond broke within {duration} s; the whole run is the window", flush=True)
    return limit, res


def slug(name: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in name.split(" (")[0])


def chosen(cases: dict, only: list[str] | None) -> dict:
    """The cases whose name contains one of `only` (all without it)."""
    return {k: v for k, v in cases.items() if not only or any(word in k for word in only)}


def fit(out: Path, only: list[str] | None = None) -> dict:
    rows = []
    for name, (base, overrides, duration) in chosen({**FIT, **FIT_IMPACT, **STRIKE_STUDY}, only).items():
        base = lattice_base(out, base)
        limit, conv = converged_run(out, name, base, overrides, duration)
        for x in X_SWEEP:
            dt = x * limit
            res = run_case("reference", out / "runs" / f"{slug(name)}__{x}", dense(base, overrides, dt, math.ceil(duration / dt)),
                           base=base, allow_unstable=True)
            err = prebreak_force_error(res.df, conv.df) if res.ok else float("nan")
            rows.append({"case": name, "impact": name in FIT_IMPACT or name in STRIKE_STUDY, "limit_s": limit,
                         "dt_over_limit": x, "dt_s": dt,
                         "error": err,
                         "omega_platen": res.meta.get("stability", {}).get("omega_platen"),
                         "particles": res.meta.get("specimen", {}).get("particles"), "wall_s": res.wall_s})
            print(f"fit {name[:40]:40s} x {x:5.3f} error {err:.3g}", flush=True)
    df = write_table(rows, out, "accuracy_fit")
    ok = df[np.isfinite(df["error"]) & (df["error"] > 0)]
    cases = sorted(ok["case"].unique())
    # log e = log C_case + p log x: one exponent, one intercept per case
    design = np.column_stack([np.log(ok["dt_over_limit"])] + [(ok["case"] == c).astype(float) for c in cases])
    coef, *_ = np.linalg.lstsq(design, np.log(ok["error"]), rcond=None)
    exponent = float(coef[0])
    constants = {c: float(math.exp(v)) for c, v in zip(cases, coef[1:])}
    # per-point constant at the fitted exponent, to see the envelope is not set by one point
    ok = ok.assign(constant_at_fit=ok["error"] / ok["dt_over_limit"] ** exponent,
                   constant_at_2=ok["error"] / ok["dt_over_limit"] ** 2,
                   platen_constant_at_2=ok["error"] / (ok["omega_platen"] * ok["dt_s"]) ** 2)
    ok.to_csv(out / "accuracy_fit_points.csv", index=False)
    per_case = ok.groupby("case")[["constant_at_2", "platen_constant_at_2"]].max()
    smooth = ok[~ok["impact"]]
    result = {"exponent": exponent, "constants_at_fitted_exponent": constants,
              "largest_constant_at_2": float(smooth["constant_at_2"].max()),
              "largest_platen_constant_at_2": float(smooth["platen_constant_at_2"].max()),
              "largest_impact_platen_constant_at_2": float(ok[ok["impact"]]["platen_constant_at_2"].max()),
              "per_case_largest": per_case.to_dict(orient="index")}
    print(json.dumps(result, indent=1), flush=True)
    return result


def verify(out: Path, only: list[str] | None = None, cases: dict | None = None, stage: str = "verify") -> list[dict]:
    """dt = "auto" against its targets on `cases` (VERIFY), and the speed-up against time.safety = 0.05.
    The parallel bond's cases (VERIFY_DAMPED) take 1e-3 and 1e-4 only, against a converged run at
    X_CONVERGED x the limit (the reference's per-step cost: 40000 steps of pbm-smoke at a tenth of 1e-4's dt)."""
    rows = []
    damped = cases is VERIFY_DAMPED
    for name, (base, overrides, duration) in chosen(VERIFY if cases is None else cases, only).items():
        # 1e-5: 1e6 steps of a lattice's reference
        targets = TARGETS if not (base.startswith("lattice:") or damped) else TARGETS[:2]
        base = lattice_base(out, base)
        finest = None if damped else auto_steps(base, overrides, duration, [f"time.accuracy={min(targets)!r}"])[1]
        limit, conv = converged_run(out, name, base, overrides, duration, finest)
        safety_steps, safety_dt = auto_steps(base, overrides, duration, ["time.safety=0.05"])
        safe = run_case("reference", out / "runs" / f"{slug(name)}__safety0.05",
                        dense(base, overrides + ["time.safety=0.05"], "auto", safety_steps), base=base)
        safe_err = prebreak_force_error(safe.df, conv.df) if safe.ok else float("nan")
        for target in targets:
            steps, _ = auto_steps(base, overrides, duration, [f"time.accuracy={target!r}"])
            res = run_case("reference", out / "runs" / f"{slug(name)}__{target:g}",
                           dense(base, overrides + [f"time.accuracy={target!r}"], "auto", steps), base=base)
            st = res.meta.get("stability", {})
            err = prebreak_force_error(res.df, conv.df) if res.ok else float("nan")
            rows.append({"case": name, "target": target, "limit_s": st.get("dt_limit"), "dt_s": st.get("dt_used"),
                         "platen_constant": st.get("error_law", {}).get("platen_constant"),
                         "damping_term": st.get("error_law", {}).get("damping"),
                         "dt_over_limit": st.get("dt_over_limit"),
                         "predicted": st.get("predicted_prebreak_force_error"), "measured": err,
                         "measured_over_target": err / target, "steps": steps, "wall_s": res.wall_s,
                         "safety_0.05_steps": safety_steps, "safety_0.05_error": safe_err,
                         "safety_0.05_wall_s": safe.wall_s, "speedup_steps": safety_steps / steps,
                         "speedup_wall": safe.wall_s / res.wall_s, "status": res.status})
            print(f"verify {name[:40]:40s} target {target:g} dt/limit {st.get('dt_over_limit', float('nan')):.3f} "
                  f"measured {err:.3g} ({err / target:.2f} x target), {safety_steps / steps:.2f}x fewer steps", flush=True)
    df = write_table(rows, out, f"accuracy_{stage}")
    (out / f"accuracy_{stage}.md").write_text(markdown_table(df, [
        "case", "target", "dt_s", "dt_over_limit", "predicted", "measured", "measured_over_target",
        "speedup_steps", "speedup_wall"]) + "\n")
    return rows


def fit_damped(out: Path, only: list[str] | None = None) -> dict:
    """The damping term: FIT_DAMPED at X_SWEEP x the limit against X_CONVERGED x the limit; one exponent
    (least squares on log(error / damping), one intercept per case), then at that exponent rounded down to
    0.05 the largest error / (damping x^p) over the points, the constant (an upper envelope)."""
    rows = []
    for name, (base, overrides, duration) in chosen(FIT_DAMPED, only).items():
        limit, conv = converged_run(out, name, base, overrides, duration)
        alpha = load_scenario(base, overrides).law.local_damping
        for x in X_SWEEP:
            dt = x * limit
            res = run_case("reference", out / "runs" / f"{slug(name)}__{x}", dense(base, overrides, dt, math.ceil(duration / dt)),
                           base=base, allow_unstable=True)
            err = prebreak_force_error(res.df, conv.df) if res.ok else float("nan")
            rows.append({"case": name, "local_damping": alpha, "limit_s": limit, "dt_over_limit": x, "dt_s": dt,
                         "error": err, "omega_platen": res.meta.get("stability", {}).get("omega_platen"),
                         "particles": res.meta.get("specimen", {}).get("particles"), "wall_s": res.wall_s})
            print(f"fit-damped {name[:40]:40s} x {x:5.3f} error {err:.3g}", flush=True)
    return damped_law(write_table(rows, out, "accuracy_fit_damped"), out)


def damped_law(df: pd.DataFrame, out: Path) -> dict:
    """The damping term from fit_damped's points (several runs' accuracy_fit_damped.csv may be joined)."""
    ok = df[np.isfinite(df["error"]) & (df["error"] > 0)]
    cases = sorted(ok["case"].unique())
    design = np.column_stack([np.log(ok["dt_over_limit"])] + [(ok["case"] == c).astype(float) for c in cases])
    coef, *_ = np.linalg.lstsq(design, np.log(ok["error"] / ok["local_damping"]), rcond=None)
    exponent = float(coef[0])
    rounded = math.floor(exponent * 20) / 20
    ok = ok.assign(constant=ok["error"] / (ok["local_damping"] * ok["dt_over_limit"] ** rounded),
                   constant_at_law=ok["error"] / (ok["local_damping"] * ok["dt_over_limit"] ** DAMPING_ERROR_EXPONENT),
                   law_term=ERROR_CONSTANT * ok["dt_over_limit"] ** 2)
    ok.to_csv(out / "accuracy_fit_damped_points.csv", index=False)
    per_case_exponent = {}
    for case, group in ok.groupby("case"):
        per_case_exponent[case] = float(np.polyfit(np.log(group["dt_over_limit"]), np.log(group["error"]), 1)[0])
    result = {"exponent": exponent, "exponent_rounded_down": rounded, "per_case_exponent": per_case_exponent,
              "largest_constant": float(ok["constant"].max()),
              "largest_constant_at_law_exponent": float(ok["constant_at_law"].max()),
              "per_case_largest": ok.groupby("case")["constant"].max().to_dict(),
              "per_case_largest_at_law_exponent": ok.groupby("case")["constant_at_law"].max().to_dict()}
    print(json.dumps(result, indent=1), flush=True)
    return result


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--stage", choices=["fit", "verify", "both", "fit-damped", "verify-damped"], default="both")
    ap.add_argument("--only", action="append", help="run only the cases whose name contains this (repeatable)")
    args = ap.parse_args(argv)
    out = args.out.resolve()
    (out / "runs").mkdir(parents=True, exist_ok=True)
    summary = {"host": {"start": host_record()}, "x_sweep": X_SWEEP, "x_converged": X_CONVERGED,
               "law_in_use": {"constant": ERROR_CONSTANT, "platen_constant": PLATEN_ERROR_CONSTANT,
                              "impact_platen_constant": IMPACT_PLATEN_ERROR_CONSTANT,
                              "coherent_impact_platen_constant": COHERENT_IMPACT_PLATEN_ERROR_CONSTANT,
                              "exponent": ERROR_EXPONENT, "damping_constant": DAMPING_ERROR_CONSTANT,
                              "damping_exponent": DAMPING_ERROR_EXPONENT}}
    print(f"load at start: {summary['host']['start']['uptime']}", flush=True)
    if args.stage in ("fit", "both"):
        summary["fit"] = fit(out, args.only)
    if args.stage in ("verify", "both"):
        rows = verify(out, args.only)
        summary["worst_measured_over_target"] = max(r["measured_over_target"] for r in rows)
    if args.stage == "fit-damped":
        summary["fit_damped"] = fit_damped(out, args.only)
    if args.stage == "verify-damped":
        rows = verify(out, args.only, VERIFY_DAMPED, "verify_damped")
        summary["worst_measured_over_target"] = max(r["measured_over_target"] for r in rows)
    summary["host"]["end"] = host_record()
    print(f"load at end: {summary['host']['end']['uptime']}")
    (out / f"summary_{args.stage}.json").write_text(json.dumps(summary, indent=2, default=float) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
