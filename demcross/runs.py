"""A finished run, read back: its run.json checked, its dataset, the inputs edited since it ran.

show, rerun and compare read run directories a user hands them, which may be damaged or not demcross's
at all: every problem is an InputError (exit 2) naming the file and what is wrong, never a traceback.
The layout they read is demcross/rundir.py's.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

from . import dataset
from .errors import InputError, os_error_text
from .records import RunRecord
from .rundir import RunDir
from .scenario import validate
from .specimen import read_specimen_folder


def meta_value(meta, dotted: str):
    """meta["a"]["b"] for dotted "a.b", None where a part is missing or not a table."""
    node = meta
    for part in dotted.split("."):
        if not isinstance(node, dict) or part not in node:
            return None
        node = node[part]
    return node


def read_run_meta(run_dir: Path) -> dict:
    """A run directory's run.json as data, read through RunRecord (demcross/records.py): every field
    present (None where the run has none), or an InputError saying what is wrong with the folder or file."""
    return read_record(run_dir).model_dump(mode="json")


def read_record(run_dir: Path) -> RunRecord:
    """A run directory's RunRecord, or an InputError saying what is wrong with the folder or the file."""
    return RunRecord.read(run_dir)


def refuse_stand_in(meta: dict, meta_path) -> None:
    """An InputError for a pipeline's stand-in of a refused run (RunRecord.is_stand_in): nothing ran, so
    there is no scenario to rerun or dataset to compare."""
    if meta.get("scenario") is None:
        why = f": {meta['error']}" if meta.get("error") else ""
        raise InputError(f"{meta_path}: status {meta.get('status')}: the stand-in of a run that demcross run "
                         f"refused{why}; there is no run to read")


def read_run_dataset(run_dir: Path):
    """The run's dataset, or an InputError naming the damaged file."""
    path = RunDir(run_dir).dataset_parquet
    try:
        df = dataset.read(run_dir)
    except OSError as exc:
        raise InputError(f"{path}: cannot be read: {os_error_text(exc)}") from None
    except Exception as exc:  # pyarrow's errors for a truncated or foreign file have no common base
        raise InputError(f"{path}: is damaged or not a dataset ({type(exc).__name__}); rerun the run") from None
    missing = [c for c in dataset.COLUMNS if c not in df.columns]
    if missing:
        raise InputError(f"{path}: lacks the column(s) {', '.join(missing)}: not a demcross dataset")
    if not df["step"].is_monotonic_increasing or df["step"].duplicated().any():
        raise InputError(f"{path}: its steps are not strictly increasing: the file was edited or damaged")
    return df


def read_run(run_dir: Path, need_dataset: bool):
    """run.json (its scenario validated: rerun and compare use it) and, for a finished run, the dataset."""
    meta = read_run_meta(run_dir)
    meta_path = RunDir(run_dir).run_json
    refuse_stand_in(meta, meta_path)
    validate(meta["scenario"], f"{meta_path}: scenario")
    df = None
    if need_dataset and meta["status"] == "ok":
        if not RunDir(run_dir).dataset_parquet.is_file():
            raise InputError(f"{run_dir}: status ok, but dataset.parquet is missing")
        df = read_run_dataset(run_dir)
    return meta, df


def _sha256(path: Path) -> str | None:
    try:
        with open(path, "rb") as f:
            return hashlib.file_digest(f, "sha256").hexdigest()
    except OSError:
        return None


def edited_inputs(run_dir: Path, meta: dict) -> list[str]:
    """The specimen files under inputs/ that differ from what the run recorded (a rerun reads these)."""
    inputs = RunDir(run_dir).inputs
    recorded = meta.get("inputs_sha256")
    if isinstance(recorded, dict) and {"particles.csv", "bonds.csv"} <= set(recorded):
        return [f"inputs/{name}" for name in ("particles.csv", "bonds.csv")
                if _sha256(inputs / name) != recorded[name]]
    # run.json from before file hashes were recorded: the specimen hash covers both files' numbers
    if read_specimen_folder(inputs).hash != meta["specimen"]["hash"]:
        return ["inputs/particles.csv or inputs/bonds.csv (the specimen hash differs from run.json's)"]
    return []
