"""What YADE's and ESyS-Particle's own laws change against the parallel bond, on the lab-test presets.

Every run is the reference (one process, the definition): the parallel bond itself (`law`), the reference
emulating YADE's CohFrict law (`yade`: every variant of adapters/yade_pb.py) and ESyS-Particle's rotational
bond (`esys`: adapters/esys_pb.py), each over REALISATIONS realisations, and, on realisation 0, the parallel
bond with one of the engines' differences at a time (`engines.reference.variants`, the parts of
demcross/laws/parallel_bond_variants.py that can run alone: YADE's seven, ESyS's break criterion). The
engines themselves equal these emulations to round-off (tests/test_yade_pb.py, tests/test_esys_pb.py), so
the emulation is what each engine's law does to the test, without the engine's cost.

Realisation r > 0 displaces every centre by `specimen.perturbation` = 1e-9 m, seeded by r, as
workflows/runs.smk. Per run: the Young's modulus, peak stress and (Brazilian) tensile strength of its
response, measured again from its dataset with this demcross's rules (as run.json["response"] for a new
run), the solve time and the machine's load before and after. Runs go realisation by realisation and a
finished run is not run again.

    nice -n 10 .venv/bin/python benchmarks/engine_laws.py --out results/bench/engine_laws \\
        [--presets pbm-ucs,pbm-brazilian,pbm-tension] [--realisations 3] [--laws law,yade,esys]
        [--no-single | --single LABEL,...] [--table-only]

Writes OUT/runs.csv (one row per run; several invocations on one OUT, e.g. one per preset at once, add to
it) and OUT/table.md: per preset and law, the mean (and sample standard deviation) of each property and its
difference from the parallel bond's mean over the same realisations; a run without a peak says so, and
the largest stress it reached is beside.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from common import host_record, run_case, uptime  # noqa: E402
from demcross.runs import read_run_meta  # noqa: E402

PRESETS = ("pbm-ucs", "pbm-brazilian", "pbm-tension")
PERTURBATION = 1e-9  # m, as workflows/runs.smk
# whole laws: run on every realisation
LAWS = {
    "law": [],
    "yade": ['engines.reference.emulate="yade"'],
    "esys": ['engines.reference.emulate="esys"'],
}
# one difference at a time: realisation 0 only
ONE_DIFFERENCE = {
    "yade: rotation first-order": ['engines.reference.variants.rotation="first-order"'],
    "yade: twist as a vector": ['engines.reference.variants.twist="vector"'],
    "yade: total bond normal force": ['engines.reference.variants.bond_normal="total"'],
    "yade: no contact beside a bond": ['engines.reference.variants.bonded_contact="after-break"'],
    "yade: force-only break stresses": ['engines.reference.variants.break_stress="force-only"'],
    "yade: NewtonIntegrator's damping": ['engines.reference.variants.local_damping="yade"'],
    "yade: wall shear twirled": ['engines.reference.variants.wall_twirl="half-spin"'],
    "esys: coupled break criterion": ['engines.reference.variants.break_stress="esys-coupled"'],
}
PROPERTIES = ("youngs_modulus_Pa", "peak_stress_Pa", "tensile_strength_Pa", "strain_at_peak")


def run_path(out: Path, preset: str, label: str, realisation: int) -> Path:
    safe = "".join(c if c.isalnum() else "-" for c in label).strip("-")
    return out / "runs" / preset / safe / f"r{realisation}"


def one_run(preset: str, label: str, sets: list[str], realisation: int, out: Path) -> dict:
    run_dir = run_path(out, preset, label, realisation)
    before = uptime()
    done = run_dir / "run.json"
    if done.is_file() and read_run_meta(run_dir).get("status") == "ok":
        meta, status, error, wall, reused = read_run_meta(run_dir), "ok", "", None, True
    else:
        extra = [f"specimen.perturbation={PERTURBATION}", f"specimen.seed={realisation}"] if realisation else []
        res = run_case("reference", run_dir, sets + extra + ["output.snapshots=[]"], base=preset, timeout_s=6 * 3600)
        meta, status, error, wall, reused = res.meta, res.status, res.error, res.wall_s, False
    response = remeasured(run_dir, meta) if status == "ok" else {}
    row = {"preset": preset, "law": label, "realisation": realisation, "status": status, "error": error[:200],
           "reused": reused, "solve_s": (meta.get("timings_s") or {}).get("solve"), "wall_s": wall,
           "uptime_before": before, "uptime_after": uptime()}
    row.update({name: response.get(name) for name in PROPERTIES})
    row.update(loading_end(run_dir) if status == "ok" else {})
    print(f"{preset} {label} r{realisation}: {status} " + " ".join(f"{k}={row[k]}" for k in PROPERTIES), flush=True)
    return row


def remeasured(run_dir: Path, meta: dict) -> dict:
    """run.json's response measured again from the run's dataset with this demcross's rules (a reused run
    was measured by the code of its day: the failure-peak rule changed in 6ff2add), the frozen scenario and
    the specimen geometry recorded in run.json."""
    from demcross import response
    from demcross.scenario import validate
    from demcross.shapes import ShapeGeometry

    scenario = validate(meta["scenario"], f"{run_dir}/run.json scenario")
    geometry = ShapeGeometry.from_dict(meta["response"]["geometry"], f"{run_dir}/run.json response.geometry")
    df = pd.read_parquet(run_dir / "dataset.parquet")
    return response.properties(response.response_table(df, scenario, geometry), df, scenario, geometry)


def loading_end(run_dir: Path) -> dict:
    """The largest axial stress of the run (response.parquet) and the strain it ended at: what a run without
    a peak reached."""
    curve = pd.read_parquet(run_dir / "response.parquet", columns=["axial_strain", "axial_stress_Pa"])
    stress = curve["axial_stress_Pa"].abs()
    return {"largest_stress_Pa": float(stress.max()), "final_strain": float(curve["axial_strain"].abs().iloc[-1])}


def table(runs: pd.DataFrame) -> str:
    """Per preset and law: mean (sd) of each property, and the mean's difference from the law's."""
    lines = []
    ok = runs[runs["status"] == "ok"]
    for preset, rows in ok.groupby("preset", sort=False):
        props = [p for p in PROPERTIES[:3] if rows[p].notna().any()] + ["largest_stress_Pa"]
        lines += [f"### {preset}", "", "| law | n | " + " | ".join(props) + " |",
                  "| --- | --- | " + " | ".join("---" for _ in props) + " |"]
        base = rows[rows["law"] == "law"]
        for label, group in rows.groupby("law", sort=False):
            cells = []
            for p in props:
                values = group[p].astype(float).dropna()
                if not len(values):
                    cells.append("no peak" if p == "peak_stress_Pa" else "-")
                    continue
                mean = values.mean()
                sd = f" (sd {values.std(ddof=1):.3g})" if len(values) > 1 else ""
                ref = base[p].astype(float).dropna()
                same = base[base["realisation"].isin(group["realisation"])][p].astype(float).dropna()
                diff = ""
                if label != "law" and len(same):
                    diff = f", {100 * (mean / same.mean() - 1):+.2f} %"
                elif label != "law" and len(ref):
                    diff = f", {100 * (mean / ref.mean() - 1):+.2f} %"
                cells.append(f"{mean:.4g}{sd}{diff}")
            lines.append(f"| {label} | {len(group)} | " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


def merged_runs(out: Path, rows: list[dict]) -> pd.DataFrame:
    """OUT/runs.csv's earlier rows (other invocations, other presets) with this invocation's replacing theirs."""
    new = pd.DataFrame(rows)
    path = out / "runs.csv"
    if not path.is_file():
        return new
    old = pd.read_csv(path)
    key = ["preset", "law", "realisation"]
    if not len(new):
        return old
    # a reused run keeps the wall time and the load recorded when it ran
    ran = old.set_index(key)
    for i, row in new.iterrows():
        at = (row["preset"], row["law"], row["realisation"])
        if row["reused"] and at in ran.index:
            for column in ("wall_s", "uptime_before", "uptime_after"):
                new.at[i, column] = ran.loc[at, column]
    old = old[~old.set_index(key).index.isin(new.set_index(key).index)]
    return pd.concat([old, new], ignore_index=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--presets", default=",".join(PRESETS))
    parser.add_argument("--realisations", type=int, default=3)
    parser.add_argument("--no-single", action="store_true", help="only the whole laws")
    parser.add_argument("--laws", default=",".join(LAWS), help="the whole laws to run (labels of LAWS)")
    parser.add_argument("--single", default=None,
                        help="the single differences to run, comma-separated labels of ONE_DIFFERENCE (default all)")
    parser.add_argument("--table-only", action="store_true", help="only the table of OUT/runs.csv")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "host.json").write_text(json.dumps(host_record(), indent=2))
    presets = [p for p in args.presets.split(",") if p]
    whole = {label: LAWS[label] for label in args.laws.split(",") if label}
    single = {} if args.no_single else (ONE_DIFFERENCE if args.single is None else
                                        {label: ONE_DIFFERENCE[label] for label in args.single.split(",") if label})
    rows = []
    for realisation in range(0 if args.table_only else args.realisations):
        for preset in presets:
            for label, sets in whole.items():
                rows.append(one_run(preset, label, sets, realisation, args.out))
            if realisation == 0:
                for label, sets in single.items():
                    rows.append(one_run(preset, label, sets, realisation, args.out))
            merged_runs(args.out, rows).to_csv(args.out / "runs.csv", index=False)
    runs = pd.read_csv(args.out / "runs.csv")
    text = table(runs)
    (args.out / "table.md").write_text(text + "\n")
    print(text)


if __name__ == "__main__":
    main()
