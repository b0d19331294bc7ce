"""How long an engine takes to stop once demcross is signalled (SIGTERM) or killed (SIGKILL).

For each engine: a long `smoke` run is started, and once the engine has run for a few seconds demcross
gets the signal; the time is measured until no process of the engine's session (mpirun and its ranks
included) is alive. Run from the repository: `.venv/bin/python benchmarks/stop_times.py [REPEATS]`.
Prints one line per run and the machine load (`uptime`) before and after.
"""

from __future__ import annotations

import glob
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

from test_processes import engine_session, in_session, start  # noqa: E402  (the tests' own helpers)

LAUNCHES = [("reference", ()), ("liggghts", ("--ranks", "2")), ("esys", ())]


def stop_time(engine: str, extra: tuple, sig: int) -> tuple[float, int, int]:
    """Seconds until the engine's session is empty, its processes, and how many of mpirun's session
    folders under /tmp were left behind."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run"
        proc = start(out, engine, *extra)
        leader, members = engine_session(proc, out)
        mpi_files = glob.glob(f"{tempfile.gettempdir()}/ompi.*/pid.{leader}")
        t0 = time.perf_counter()
        proc.send_signal(sig)
        while in_session(leader):
            time.sleep(0.02)
        elapsed = time.perf_counter() - t0
        proc.communicate(timeout=60)
        time.sleep(0.5)
        return elapsed, len(members), sum(os.path.exists(p) for p in mpi_files)


def main() -> None:
    repeats = int(sys.argv[1]) if len(sys.argv) > 1 else 1
    print("uptime before:", subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip())
    for engine, extra in LAUNCHES:
        for sig in (signal.SIGTERM, signal.SIGKILL):
            for _ in range(repeats):
                seconds, processes, left = stop_time(engine, extra, sig)
                print(f"{engine:9s} {' '.join(extra):10s} {sig.name:8s} {processes} processes stopped in "
                      f"{seconds:.2f} s, mpirun session folders left: {left}", flush=True)
    print("uptime after:", subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip())


if __name__ == "__main__":
    main()
