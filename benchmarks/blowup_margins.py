"""How close finished, healthy runs come to demcross/blowup.py's thresholds (false-alarm margin).

Walks the given folders for run directories (dataset.parquet + run.json + inputs/), recomputes the
blow-up check's two ratios for each, and prints, per engine, the largest kinetic energy / threshold and
tension-break energy / threshold seen (1 would be a false alarm), plus any run it flags.

    .venv/bin/python benchmarks/blowup_margins.py --out results/bench/blowup_margins /tmp /work
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402

from common import host_record  # noqa: E402
from demcross import blowup, dataset  # noqa: E402
from demcross.scenario import validate  # noqa: E402
from demcross.specimen import read_specimen_folder  # noqa: E402
from demcross.runs import read_run_meta  # noqa: E402


def ratios(run: Path) -> tuple[str, float | None, float | None, str | None]:
    meta = read_run_meta(run)
    sc = validate(meta["scenario"])
    sp = read_specimen_folder(run / "inputs")
    df = dataset.read(run)
    law = sc.law
    ke = df["kinetic_energy_J"].astype("Float64")
    has_ke = bool(ke.notna().all())
    e0 = blowup.initial_energy(sp, law, float(ke.iloc[0]) if has_ke else float("nan"))
    budget = e0 + blowup.platen_work_bound(df, sc.loading) + blowup.compression_break_gain(df, sp, law)
    floor = blowup.FLOOR_FRACTION * blowup.characteristic_energy(sp, law)
    ke_ratio = float(np.max(ke.to_numpy(float) / (blowup.ENERGY_FACTOR * budget + floor))) if has_ke else None
    energies = blowup.break_energies(sp, law)
    tension = df["bonds_broken_tension"]
    br_ratio = None
    if len(energies) and tension.notna().all():
        count = np.minimum(tension.to_numpy(np.int64), len(energies))
        dissipated = np.where(count > 0, np.cumsum(energies)[np.maximum(count - 1, 0)], 0.0)
        br_ratio = float(np.max(dissipated / (blowup.SPURIOUS_FACTOR * budget + floor)))
    return meta["engine"]["name"], ke_ratio, br_ratio, blowup.detect_blowup(df, sc, sp)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("roots", nargs="+", type=Path)
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    per_engine: dict[str, dict] = {}
    flagged = []
    for root in args.roots:
        for parquet in root.rglob("dataset.parquet"):
            run = parquet.parent
            if not (run / "run.json").is_file() or not (run / "inputs" / "particles.csv").is_file():
                continue
            try:
                engine, ke_r, br_r, reason = ratios(run)
            except Exception:  # an old run directory from an earlier schema: not this check's business
                continue
            e = per_engine.setdefault(engine, {"runs": 0, "max_ke_ratio": 0.0, "max_break_ratio": 0.0})
            e["runs"] += 1
            e["max_ke_ratio"] = max(e["max_ke_ratio"], ke_r or 0.0)
            e["max_break_ratio"] = max(e["max_break_ratio"], br_r or 0.0)
            if reason:
                flagged.append({"run": str(run), "engine": engine, "reason": reason})
    result = {"host": host_record(), "per_engine": per_engine, "flagged": flagged}
    (args.out / "blowup_margins.json").write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps({k: v for k, v in result.items() if k != "host"}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
