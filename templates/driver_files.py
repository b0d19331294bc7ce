"""The files an engine driver (templates/yade/crush.py, templates/esys/crush.py) reads and writes.

The adapter copies this module into the run's inputs/ beside the driver. It needs the standard library
and boltons only (Debian's python3-boltons: /usr/bin/python3 runs the engines), so that the drivers' pure
parts import on any Python. Files are written whole or not at all by boltons' AtomicSaver, with a part
name unique to the write, as demcross/atomic.py writes demcross's own files.

Run parameters come in inputs/params.json, written by the adapter with json.dump: numbers, flags and
lists of numbers, never code. Their keys and types are declared once, in contracts.py (copied beside the
driver too): the driver reads params.json through its declaration (read_declared), which refuses a missing,
mistyped or undeclared key by name. JSON has no infinity, so a distance that is never reached (a break
distance of "none") is written as null and read back as inf (a field made with null_is_infinite()).
"""

import csv
import dataclasses
import json
import math
import os
import secrets
import typing

from boltons.fileutils import AtomicSaver


class ParamsError(ValueError):
    """A parameter file that does not hold what its declaration says; the message names the key, the value
    and why."""


# the field metadata that marks a float written as null when infinite
NULL_IS_INFINITE = "null_is_infinite"


def null_is_infinite():
    """A declaration's field (annotated Optional[float]) that JSON holds as null when infinite: read as inf."""
    return dataclasses.field(metadata={NULL_IS_INFINITE: True})


def read_params(path):
    """A JSON file as it stands (boundary.json: demcross.loadcases.base.Boundary's own data)."""
    with open(path) as f:
        return json.load(f)


def read_declared(path, declaration):
    """params.json as a dict of exactly the keys `declaration` (a dataclass of contracts.py) declares, each
    of its declared type, nested objects as dicts and null_is_infinite() fields' nulls as inf. Raises
    ParamsError naming the file, the key, the value and why."""
    with open(path) as f:
        try:
            data = json.load(f, parse_constant=_refuse_constant)
        except ValueError as e:
            raise ParamsError("%s is not JSON: %s" % (path, e)) from None
    return checked(declaration, data, os.path.basename(path))


def _refuse_constant(name):
    raise ValueError("%s is not a JSON number" % name)


def checked(declaration, data, where):
    """`data` (parsed JSON) as `declaration` declares it (read_declared), `where` naming it in errors."""
    name = declaration.__name__
    if not isinstance(data, dict):
        raise ParamsError("%s holds %s, not an object of %s's keys" % (where, _shown(data), name))
    fields = dataclasses.fields(declaration)
    types = typing.get_type_hints(declaration)
    declared = {f.name for f in fields}
    for key in data:
        if key not in declared:
            raise ParamsError("%s: key %r is not declared by %s (contracts.py)" % (where, key, name))
    out = {}
    for f in fields:
        if f.name not in data:
            raise ParamsError("%s: key %r is missing (%s declares it)" % (where, f.name, name))
        out[f.name] = _value(types[f.name], data[f.name], "%s: %r" % (where, f.name), f.metadata)
    return out


def _value(kind, value, where, metadata=None):
    origin, args = typing.get_origin(kind), typing.get_args(kind)
    if origin is typing.Union and type(None) in args:
        if value is None:
            return math.inf if metadata and metadata.get(NULL_IS_INFINITE) else None
        (kind,) = [a for a in args if a is not type(None)]
        return _value(kind, value, where)
    if origin is list:
        if not isinstance(value, list):
            raise ParamsError("%s is %s, not a list" % (where, _shown(value)))
        return [_value(args[0], v, "%s[%d]" % (where, k)) for k, v in enumerate(value)]
    if dataclasses.is_dataclass(kind):
        return checked(kind, value, where)
    if kind is bool:
        if not isinstance(value, bool):
            raise ParamsError("%s is %s, not true or false" % (where, _shown(value)))
        return value
    if kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ParamsError("%s is %s, not an integer" % (where, _shown(value)))
        return value
    if kind is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ParamsError("%s is %s, not a finite number" % (where, _shown(value)))
        return float(value)
    raise TypeError("%s: declared type %r is not one params.json can hold" % (where, kind))


def _shown(value):
    text = json.dumps(value)
    return text if len(text) <= 60 else text[:57] + "..."


def finite_or_null(value):
    """The writer's side of a null_is_infinite() field: inf as null (JSON cannot hold it)."""
    return None if math.isinf(value) else float(value)


def read_rows(path):
    """A CSV file with a header row, as a list of dicts of strings."""
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def csv_line(values):
    # repr keeps every float to the last bit (17 significant digits where needed), ints as digits.
    return ",".join(repr(v) for v in values) + "\n"


def replacing(path):
    """A text file object that becomes `path` when the block ends without an exception: a reader never
    sees half a file (the part file is .NAME.PID-RANDOM.part beside it, as demcross.atomic.part_name)."""
    part = ".%s.%d-%s.part" % (os.path.basename(path), os.getpid(), secrets.token_hex(6))
    return AtomicSaver(path, text_mode=True, part_file=part, overwrite=True)


def write_csv(path, header, rows):
    """A table with a header row, whole or not at all."""
    with replacing(path) as f:
        f.write(",".join(header) + "\n")
        for row in rows:
            f.write(csv_line(row))


def write_break_log(path, header, rows):
    """demcross's break log (demcross/events.py): the column names on the first line, then one broken bond
    per line, space-separated, floats as repr (each reads back to the same double); whole or not at all."""
    with replacing(path) as f:
        f.write(" ".join(header) + "\n")
        for row in rows:
            f.write(" ".join(repr(v) if isinstance(v, float) else str(v) for v in row) + "\n")


def write_json(path, data):
    """JSON, whole or not at all."""
    with replacing(path) as f:
        json.dump(data, f, indent=2)


def write_progress(path, step):
    """The step reached, for demcross's progress bar (adapters/base.py, Adapter.progress)."""
    with open(path, "w") as f:
        f.write(str(step))
