"""The run directory: its layout, the marker that makes a folder one, and how it reaches its `--out`.

A run is written into a hidden partial folder beside its target (`.NAME.partial-PID`) and renamed into
place when it is finished, failed or interrupted, so a crash never leaves a half-written dataset.
Beside the target there may also be `.NAME.lock` (held with flock while a run writes there; the kernel
releases it when that run ends, however it ends) and, for a moment during `--force`,
`.NAME.replaced-PID` (the old run on its way out). Nothing else in demcross knows these names.
"""

from __future__ import annotations

import errno
import fcntl
import os
import shutil
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from .errors import InputError

MARKER = ".demcross-run"
MARKER_TEXT = "demcross run directory (--force may replace this folder, and only because of this file)\n"


@dataclass(frozen=True)
class RunDir:
    """One run directory and the names of everything in it (reading one back: demcross/runs.py)."""

    path: Path

    @property
    def marker(self) -> Path:
        return self.path / MARKER

    @property
    def inputs(self) -> Path:
        """The engine-neutral specimen, the engine's script or deck and what it reads, rerun.sh."""
        return self.path / "inputs"

    @property
    def rerun_script(self) -> Path:
        return self.inputs / "rerun.sh"

    @property
    def raw(self) -> Path:
        """The engine's own output."""
        return self.path / "raw"

    @property
    def engine_log(self) -> Path:
        return self.raw / "engine.log"

    @property
    def snapshots(self) -> Path:
        return self.path / "snapshots"

    @property
    def dataset_parquet(self) -> Path:
        return self.path / "dataset.parquet"

    @property
    def dataset_csv(self) -> Path:
        return self.path / "dataset.csv"

    @property
    def response_parquet(self) -> Path:
        """The macro response (demcross/response.py), one row per dataset row."""
        return self.path / "response.parquet"

    @property
    def response_csv(self) -> Path:
        return self.path / "response.csv"

    @property
    def events_parquet(self) -> Path:
        """The break events (demcross/events.py), one row per broken bond."""
        return self.path / "events.parquet"

    @property
    def events_csv(self) -> Path:
        return self.path / "events.csv"

    @property
    def fragments_parquet(self) -> Path:
        """The fragments at each snapshot (demcross/fragments.py), one row per fragment."""
        return self.path / "fragments.parquet"

    @property
    def fragments_csv(self) -> Path:
        return self.path / "fragments.csv"

    @property
    def run_json(self) -> Path:
        return self.path / "run.json"

    @property
    def log(self) -> Path:
        return self.path / "log"

    @property
    def is_marked(self) -> bool:
        """Made by demcross: the marker is a regular file (not a link) holding demcross's own text."""
        try:
            return self.marker.is_file() and not self.marker.is_symlink() and self.marker.read_text() == MARKER_TEXT
        except (OSError, UnicodeDecodeError):
            return False

    @classmethod
    def open(cls, path) -> "RunDir":
        """An existing run directory to read (show, rerun, compare). Runs made before the marker
        existed are read too: reading needs only run.json; only replacing needs the marker."""
        run = cls(Path(path))
        if not run.run_json.is_file():
            raise InputError(f"{path}: not a run directory (no run.json)")
        return run

    @classmethod
    def create(cls, path: Path) -> "RunDir":
        """A new, empty run directory, marked as demcross's before anything else goes in."""
        run = cls(Path(path))
        run.path.mkdir()
        run.marker.write_text(MARKER_TEXT)
        run.inputs.mkdir()
        run.raw.mkdir()
        return run


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


@dataclass(frozen=True)
class RunTarget:
    """The `--out` of a run: where its run directory goes, and the hidden names beside it."""

    path: Path  # absolute

    @classmethod
    def of(cls, out) -> "RunTarget":
        try:
            return cls(Path(out).resolve())
        except RuntimeError:  # what Python 3.11 raises for a symlink loop
            raise InputError(f"--out {str(out)!r} is, or goes through, a symbolic link that loops; "
                             "choose another --out") from None
        except OSError as exc:
            raise InputError(f"--out {str(out)!r}: {exc.strerror or exc}") from None

    @property
    def lock_file(self) -> Path:
        return self.path.parent / f".{self.path.name}.lock"

    def partial(self, pid: int | None = None) -> Path:
        return self.path.parent / f".{self.path.name}.partial-{pid or os.getpid()}"

    def _replaced(self) -> Path:
        return self.path.parent / f".{self.path.name}.replaced-{os.getpid()}"

    # ------------------------------------------------------------------ what may be written there
    def refusal(self, force: bool) -> str | None:
        """Why a run may not be published at the target now, or None. Absent or an empty folder: a new
        run goes there. A demcross run directory: only with force. Anything else: never."""
        where = f"--out {str(self.path)!r}"
        try:
            cwd = Path.cwd().resolve()
        except OSError:  # the working folder was deleted: nothing to protect
            cwd = None
        if cwd is not None and (cwd == self.path or self.path in cwd.parents):
            return (f"{where} is the working folder or contains it: a run never replaces the folder "
                    "demcross works in; choose a new folder")
        if not os.path.lexists(self.path):
            return None
        if self.path.is_symlink():  # resolve() followed every link it could
            return f"{where} is a symbolic link that cannot be followed; choose another --out"
        if not self.path.is_dir():
            return (f"{where} is an existing file, not a run directory; --force replaces only a demcross "
                    "run directory: choose another --out")
        try:
            empty = not any(os.scandir(self.path))
        except OSError as exc:
            return f"{where} cannot be read: {exc.strerror}"
        if empty:
            return None
        if not RunDir(self.path).is_marked:
            return (f"{where} already exists and is not a demcross run directory (it has no {MARKER}); "
                    "--force replaces only a demcross run directory, never another folder: choose another --out")
        if not force:
            return f"{where} already exists (use --force to replace it)"
        return None

    def check(self, force: bool) -> None:
        reason = self.refusal(force)
        if reason:
            raise InputError(reason)

    def prepare_parent(self) -> None:
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise InputError(f"--out {str(self.path)!r}: cannot create its parent folder: {exc.strerror}") from None
        if not os.access(self.path.parent, os.W_OK):
            raise InputError(f"--out {str(self.path)!r}: the folder {str(self.path.parent)!r} is not writable")

    # ------------------------------------------------------------------ the lock
    @contextmanager
    def lock(self):
        """Held for the whole run: a second run to this target refuses while the first is alive. The
        kernel drops an flock when its holder dies, so a killed run never blocks the next one."""
        fd = self._acquire()
        try:
            try:  # the pid only makes the refusal's message clearer: a full disk must not stop the run here
                os.ftruncate(fd, 0)
                os.write(fd, f"{os.getpid()}\n".encode())
            except OSError:
                pass
            self.remove_stale()
            yield
        finally:
            # unlinked while still held: whoever opened this file meanwhile sees it is gone, and retries
            self.lock_file.unlink(missing_ok=True)
            os.close(fd)

    def _acquire(self) -> int:
        while True:
            fd = os.open(self.lock_file, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = os.pread(fd, 32, 0).decode(errors="replace").strip()
                os.close(fd)
                raise InputError(
                    f"--out {str(self.path)!r}: another run is writing there"
                    + (f" (demcross, pid {holder})" if holder.isdigit() else "")
                    + "; wait for it to end or stop it, or choose another --out"
                ) from None
            try:
                same = os.stat(self.lock_file).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if same:
                return fd
            os.close(fd)

    def remove_stale(self) -> None:
        """With the lock held no other run writes here: partial folders left by runs that were killed,
        and an old run a killed --force was replacing, go. Only folders demcross made are touched."""
        prefix = f".{self.path.name}."
        for entry in os.scandir(self.path.parent):
            name = entry.name
            if not name.startswith(prefix):
                continue
            kind, _, pid = name[len(prefix):].partition("-")
            if kind not in ("partial", "replaced") or not pid.isdigit() or int(pid) == os.getpid():
                continue
            if not entry.is_dir(follow_symlinks=False):
                continue
            if RunDir(Path(entry.path)).is_marked or not _pid_alive(int(pid)):
                shutil.rmtree(entry.path, ignore_errors=True)

    # ------------------------------------------------------------------ publishing
    def start(self) -> RunDir:
        """The partial run directory this process writes; one left by an earlier run here is gone."""
        partial = self.partial()
        shutil.rmtree(partial, ignore_errors=True)
        try:
            return RunDir.create(partial)
        except BaseException:
            shutil.rmtree(partial, ignore_errors=True)
            raise

    def publish(self, partial: Path, force: bool) -> None:
        """Rename the finished partial folder onto the target; with force, the old run goes last.
        Checked again here: something may have appeared at the target while the engine ran."""
        self.check(force)
        if os.path.lexists(self.path) and any(os.scandir(self.path)):
            trash = self._replaced()
            os.rename(self.path, trash)
            try:
                os.rename(partial, self.path)
            except OSError:
                os.rename(trash, self.path)
                raise
            shutil.rmtree(trash, ignore_errors=True)
            return
        try:
            os.rename(partial, self.path)  # onto nothing, or onto an empty folder (rename replaces it)
        except OSError as exc:
            if exc.errno in (errno.ENOTEMPTY, errno.EEXIST):
                raise InputError(f"--out {str(self.path)!r}: files appeared in it during the run; "
                                 "nothing was replaced") from None
            raise
