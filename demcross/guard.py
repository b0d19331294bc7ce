"""Ends an engine's whole session when demcross dies, whatever killed it (SIGKILL included).

An engine runs as the leader of its own session, and everything it starts stays in that session:
mpirun gives each rank a process group of its own, so a process group does not reach the ranks,
but no process can leave its session except by starting a new one. The kernel's parent-death
signal reaches only the engine's first process; this guard reaches the rest.

demcross starts this file with a pipe as its standard input and keeps the pipe's only write end.
When demcross ends the run itself it writes RELEASE and the guard exits; when demcross dies, the
kernel closes the pipe, the guard reads end-of-file and ends the session. Standard library only,
and run as a script (`python -I guard.py SESSION`), so it starts in milliseconds.
"""

from __future__ import annotations

import os
import signal
import sys
import time

RELEASE = b"release"


def session_members(session: int) -> list[int]:
    """Live (not zombie) processes of a session, from /proc."""
    members = []
    for entry in os.scandir("/proc"):
        if not entry.name.isdigit():
            continue
        try:
            with open(f"/proc/{entry.name}/stat", "rb") as f:
                fields = f.read().rsplit(b")", 1)[1].split()
        except (OSError, IndexError):
            continue
        # after the command name: state, ppid, pgrp, session
        if int(fields[3]) == session and fields[0] not in (b"Z", b"X"):
            members.append(int(entry.name))
    return members


def _signal_all(pids: list[int], sig: int) -> None:
    for pid in pids:
        try:
            os.kill(pid, sig)
        except (ProcessLookupError, PermissionError):
            pass


def _wait_empty(session: int, seconds: float) -> bool:
    deadline = time.monotonic() + seconds
    while True:
        if not session_members(session):
            return True
        if time.monotonic() >= deadline:
            return False
        time.sleep(0.05)


def end_session(session: int, grace_s: float = 3.0, terminate_leader: bool = True) -> None:
    """SIGTERM to the session's leader (mpirun then stops its ranks and removes its session files),
    then SIGKILL to every process still in the session after grace_s."""
    if session in session_members(session):
        if terminate_leader:
            _signal_all([session], signal.SIGTERM)
        if _wait_empty(session, grace_s):
            return
    for _ in range(50):  # a process may fork while we kill; a few rounds catch its children
        members = session_members(session)
        if not members:
            return
        _signal_all(members, signal.SIGKILL)
        _wait_empty(session, 0.1)


def main(argv: list[str]) -> int:
    session = int(argv[1])
    # Only demcross's end (or its RELEASE) ends the guard: a terminal's Ctrl-C or hangup, or a
    # scheduler's SIGTERM to every process of a job, must not end it before it has done its work.
    for sig in (signal.SIGINT, signal.SIGHUP, signal.SIGTERM):
        signal.signal(sig, signal.SIG_IGN)
    received = b""
    while True:
        chunk = os.read(0, 64)
        if not chunk:
            break
        received += chunk
    if received != RELEASE:
        # The kernel has sent the leader its parent-death SIGTERM already. A second one at once makes
        # mpirun quit on the spot, leaving its ranks and its session files in /tmp behind.
        end_session(session, grace_s=10.0, terminate_leader=False)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
