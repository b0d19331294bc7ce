"""Tiny scenarios written on the fly: two-particle law tests for every engine use these."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pandas as pd


def toml_value(v) -> str:
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    return repr(v)


def write_scenario(folder: Path, particles: list[dict], bonds: list[dict] | None = None, name="tiny",
                   **sections: dict) -> Path:
    """particles: dicts with x,y,z,r (and vx,vy,vz); bonds: dicts with i,j (and l0); sections: TOML tables.

    Without `bonds`, bonds are found by gap with the scenario's bond_tolerance.
    """
    folder.mkdir(parents=True, exist_ok=True)
    pd.DataFrame(particles).to_csv(folder / "particles.csv", index=False, float_format="%.17g")
    spec = {"file": "particles.csv", **sections.pop("specimen", {})}
    if bonds is not None:
        pd.DataFrame(bonds, columns=sorted({k for b in bonds for k in b}, key="ijl0".index) if bonds else ["i", "j"]
                     ).to_csv(folder / "bonds.csv", index=False, float_format="%.17g")
        spec["bonds_file"] = "bonds.csv"
    lines = [f"name = {toml_value(name)}", "", "[specimen]"]
    lines += [f"{k} = {toml_value(v)}" for k, v in spec.items()]
    for table, values in sections.items():
        lines += ["", f"[{table}]"]
        for k, v in values.items():
            if isinstance(v, dict):  # e.g. engines = {"esys": {...}}
                lines += ["", f"[{table}.{k}]"] + [f"{kk} = {toml_value(vv)}" for kk, vv in v.items()]
            else:
                lines.append(f"{k} = {toml_value(v)}")
    path = folder / "scenario.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def demcross(*args, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "demcross.cli", *map(str, args)], capture_output=True,
                          text=True, cwd=cwd)


def run_ok(scenario: Path | str, engine: str, out: Path, *extra) -> pd.DataFrame:
    """Run and return the dataset; fails the test with the engine's message otherwise."""
    proc = demcross("run", scenario, "--engine", engine, "--out", out, "--quiet", *extra)
    assert proc.returncode == 0, f"{engine} run failed ({proc.returncode}):\n{proc.stderr}"
    return pd.read_parquet(Path(out) / "dataset.parquet")


def engines_required() -> bool:
    """True where every engine must run (./run.sh test, CI): a missing one is a failure, never a skip."""
    return os.environ.get("DEMCROSS_REQUIRE_ENGINES") == "1" or os.environ.get("CI") == "true"
