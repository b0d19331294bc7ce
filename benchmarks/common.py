"""What every benchmark script shares: one run through the real runner, its timings, the host's load.

Runs go through demcross.runner.execute exactly as `demcross run` does (same specimen, dt check,
adapter, dataset), so a benchmark measures what a user gets. The engine itself always runs in a child
process; the peak memory of that process tree (all ranks summed) is sampled with psutil.
"""

from __future__ import annotations

import os
import platform
import re
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from demcross import dataset  # noqa: E402
from demcross.errors import EngineFailure, InputError  # noqa: E402
from demcross.runner import RunRequest, execute  # noqa: E402
from demcross.scenario import load_scenario  # noqa: E402
from demcross.runs import read_run_meta  # noqa: E402

ENGINES = ("reference", "liggghts", "yade", "esys", "lammps")
# the engines whose log holds LAMMPS' "Loop time of" lines, and its name under raw/
LOOP_TIME_LOGS = {"liggghts": "log.liggghts", "lammps": "log.lammps"}


def uptime() -> str:
    try:
        return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    except OSError:
        return ""


def host_record() -> dict:
    return {"node": platform.node(), "cpus": os.cpu_count(), "uptime": uptime(), "loadavg": list(os.getloadavg()),
            "time_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}


class TreeMemory:
    """Peak resident memory of this process's descendants (summed over ranks), sampled every 0.1 s."""

    def __init__(self):
        import psutil

        self._me = psutil.Process()
        self.peak = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._sample, daemon=True)

    def _sample(self):
        while not self._stop.is_set():
            total = 0
            for child in self._me.children(recursive=True):
                try:
                    total += child.memory_info().rss
                except Exception:  # a child that ended between listing and reading
                    pass
            self.peak = max(self.peak, total)
            self._stop.wait(0.1)

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join()


@dataclass
class RunResult:
    engine: str
    out: Path
    status: str
    error: str = ""
    timings: dict = field(default_factory=dict)
    meta: dict = field(default_factory=dict)
    df: pd.DataFrame | None = None
    peak_rss_mb: float | None = None
    wall_s: float = 0.0

    @property
    def ok(self) -> bool:
        return self.status == "ok"


def engine_solve_seconds(res: RunResult) -> float | None:
    """The engine's own time stepping time: what it reports, without start-up and set-up."""
    t = res.timings
    if res.engine in LOOP_TIME_LOGS:
        return loop_seconds(res.out / "raw" / LOOP_TIME_LOGS[res.engine])
    for key in ("yade_solve_s", "esys_solve_s"):
        if key in t:
            return float(t[key])
    return None


def loop_seconds(log: Path) -> float | None:
    """The sum of the "Loop time of" lines of a LAMMPS or LIGGGHTS log (one per `run`), None without any."""
    if not log.is_file():
        return None
    loops = [float(m) for m in re.findall(r"^Loop time of ([0-9.eE+-]+)", log.read_text(errors="replace"), re.M)]
    return sum(loops) if loops else None


def run_case(engine: str, out: Path, overrides: list[str], base: str = "quasistatic", ranks: int | None = None,
             threads: int | None = None, allow_unstable: bool = False, timeout_s: float | None = 900,
             measure_memory: bool = False) -> RunResult:
    """One run; an engine failure or a refused input is a result (status), never an exception."""
    out = Path(out)
    scenario = load_scenario(base, overrides)
    req = RunRequest(scenario=scenario, engine=engine, out=out, force=True, ranks=ranks, threads=threads,
                     timeout_s=timeout_s, allow_unstable=allow_unstable, scenario_source=base,
                     overrides=overrides, quiet=True)
    t0 = time.perf_counter()
    status, error = "ok", ""
    mem = TreeMemory() if measure_memory else None
    try:
        if mem:
            with mem:
                execute(req)
        else:
            execute(req)
    except EngineFailure as exc:
        status, error = "engine-failure", " | ".join(line.strip() for line in str(exc).splitlines() if line.strip())
    except InputError as exc:
        status, error = "refused", str(exc)
    wall = time.perf_counter() - t0
    res = RunResult(engine, out, status, error, wall_s=wall, peak_rss_mb=(mem.peak / 2**20 if mem else None))
    meta_path = out / "run.json"
    if meta_path.is_file() and status != "refused":
        res.meta = read_run_meta(out)
        res.timings = res.meta.get("timings_s", {})
        if res.ok:
            res.df = dataset.read(out)
    return res


def mean_force(df: pd.DataFrame) -> np.ndarray:
    return 0.5 * (df["top_force_N"].to_numpy(float) + df["bottom_force_N"].to_numpy(float))


def curve_metrics(df: pd.DataFrame) -> dict:
    """Peak platen force, strain at peak, the intact-bond and kinetic-energy curves on time."""
    force = mean_force(df)
    gap = df["platen_gap_m"].to_numpy(float)
    k = int(np.argmax(force))
    return {
        "time": df["time_s"].to_numpy(float),
        "force": force,
        "peak_force_N": float(force[k]),
        "strain_at_peak": float(1.0 - gap[k] / gap[0]),
        "bonds": df["bonds_intact"].to_numpy(float),
        "ke": df["kinetic_energy_J"].astype("float64").to_numpy(float),
    }


def errors_against(run: dict, ref: dict) -> dict:
    """Relative errors of a run's metrics against a converged one, on the converged run's output times."""
    t = ref["time"]
    bonds = np.interp(t, run["time"], run["bonds"])
    broken_ref = ref["bonds"][0] - ref["bonds"]
    denom = float(np.sum(broken_ref)) or 1.0
    out = {
        "peak_force_rel": abs(run["peak_force_N"] - ref["peak_force_N"]) / ref["peak_force_N"],
        "strain_at_peak_rel": abs(run["strain_at_peak"] - ref["strain_at_peak"]) / ref["strain_at_peak"],
        # L1 distance of the intact-bond curves over the run, per bond the converged run broke
        "bond_curve_l1": float(np.sum(np.abs(bonds - ref["bonds"]))) / denom,
    }
    if np.isfinite(run["ke"]).all() and np.isfinite(ref["ke"]).all() and np.sum(ref["ke"]) > 0:
        ke = np.interp(t, run["time"], run["ke"])
        out["ke_curve_l1"] = float(np.sum(np.abs(ke - ref["ke"])) / np.sum(ref["ke"]))
    else:
        out["ke_curve_l1"] = float("nan")
    # Before the first bond breaks the response is smooth and converges with dt; after it, fracture
    # amplifies any difference (see the perturbed runs), so this part shows the integrator's own error.
    first_break = int(np.argmax(ref["bonds"] < ref["bonds"][0])) if np.any(ref["bonds"] < ref["bonds"][0]) else len(t)
    if first_break > 1:
        f_run = np.interp(t[:first_break], run["time"], run["force"])
        f_ref = ref["force"][:first_break]
        out["prebreak_force_l1"] = float(np.sum(np.abs(f_run - f_ref)) / np.sum(np.abs(f_ref)))
    else:
        out["prebreak_force_l1"] = float("nan")
    out["error"] = max(out["peak_force_rel"], out["strain_at_peak_rel"], out["bond_curve_l1"])
    return out


def pareto_front(times, errors) -> np.ndarray:
    """Indices of the points no other point beats on both time and error."""
    times, errors = np.asarray(times, float), np.asarray(errors, float)
    front = []
    for i in range(len(times)):
        beaten = np.any((times <= times[i]) & (errors <= errors[i]) & ((times < times[i]) | (errors < errors[i])))
        if not beaten:
            front.append(i)
    return np.array(sorted(front, key=lambda i: times[i]), dtype=int)


def write_table(rows: list[dict], out: Path, name: str, columns: list[str] | None = None) -> pd.DataFrame:
    df = pd.DataFrame(rows)
    df.to_csv(out / f"{name}.csv", index=False)
    shown = df[columns] if columns else df
    with pd.option_context("display.width", 200, "display.max_columns", 40, "display.float_format", "{:.4g}".format):
        print(shown.to_string(index=False))
    return df


def markdown_table(df: pd.DataFrame, columns: list[str], fmt: str = "{:.3g}") -> str:
    def cell(v):
        if isinstance(v, float):
            return "" if np.isnan(v) else fmt.format(v)
        return str(v)

    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    for _, row in df[columns].iterrows():
        lines.append("| " + " | ".join(cell(row[c]) for c in columns) + " |")
    return "\n".join(lines)
