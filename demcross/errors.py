"""Errors a user can act on, each with the process exit code the CLI returns for it."""

EXIT_OK = 0
EXIT_INVALID_INPUT = 2
EXIT_ENGINE_FAILURE = 3
EXIT_INTERRUPTED = 130


class DemcrossError(Exception):
    exit_code = 1


class InputError(DemcrossError):
    """Bad scenario, specimen file or command-line value. The message names the field or row."""

    exit_code = EXIT_INVALID_INPUT


class EngineFailure(DemcrossError):
    """The engine was missing, crashed, hung, blew up or wrote output we cannot read."""

    exit_code = EXIT_ENGINE_FAILURE


class Interrupted(DemcrossError):
    exit_code = EXIT_INTERRUPTED


def os_error_text(exc: OSError) -> str:
    """`No space left on device: 'runs/a/dataset.csv'`, never an empty `()` when the OS names no file."""
    where = [str(f) for f in (exc.filename, getattr(exc, "filename2", None)) if f]
    return (exc.strerror or str(exc) or type(exc).__name__) + (f": {', '.join(map(repr, where))}" if where else "")
