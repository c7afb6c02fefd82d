"""Frozen, validated parameter sets with units, loaded from TOML.

A parameter set is a tree of frozen dataclasses. Every leaf field is declared
with :func:`param`, which records its unit and its bounds::

    @dataclass(frozen=True)
    class Cylinder:
        bore: float = param("m", 0.005, 1.0, doc="piston diameter")

Loading checks the whole tree once: an unknown key, a missing key, a value of
the wrong type or out of range raises :class:`~eha_ctrl.errors.ParamError`
with one line that names the file, the dotted key, its unit and its bound.
There are no silent defaults: a key is optional only if its field has a
default in the dataclass, and the default is documented there.

>>> from dataclasses import dataclass
>>> @dataclass(frozen=True)
... class Pipe:
...     length: float = param("m", 0.0, 100.0)
>>> load(Pipe, {"length": 2.0}).length
2.0
>>> load(Pipe, {"length": -1.0}, source="rig.toml")
Traceback (most recent call last):
...
eha_ctrl.errors.ParamError: rig.toml: key 'length' [m]: expected 0.0 <= value <= 100.0, but got -1.0
"""

from __future__ import annotations

import dataclasses
import math
import os
import tempfile
import tomllib
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypeVar

from eha_ctrl.errors import ParamError

T = TypeVar("T")

_NUMBER = (int, float)


def param(
    unit: str,
    lo: float | None = None,
    hi: float | None = None,
    *,
    doc: str = "",
    default: Any = dataclasses.MISSING,
) -> Any:
    """Declare a leaf parameter with its unit ("-" if dimensionless) and closed bounds."""
    meta = {"unit": unit, "lo": lo, "hi": hi, "doc": doc}
    if default is dataclasses.MISSING:
        return dataclasses.field(metadata=meta)
    if isinstance(default, (list, dict)):
        raise TypeError("mutable defaults are not allowed; use a tuple")
    return dataclasses.field(default=default, metadata=meta)


def section(cls: type, *, doc: str = "") -> Any:
    """Declare a nested section whose every field has a default (so it may be omitted)."""
    return dataclasses.field(default_factory=cls, metadata={"doc": doc})


_HINTS: dict[type, dict[str, Any]] = {}


def _hints(cls: type) -> dict[str, Any]:
    """The resolved field types of a parameter class (resolved once: a fit builds
    thousands of parameter trees, and resolving the annotations was half of each)."""
    got = _HINTS.get(cls)
    if got is None:
        got = _HINTS[cls] = typing.get_type_hints(cls)
    return got


def _describe(value: Any) -> str:
    if isinstance(value, str):
        return repr(value)
    if isinstance(value, Mapping):
        return "a table"
    return repr(value)


def _bound_text(lo: float | None, hi: float | None) -> str:
    if lo is not None and hi is not None:
        return f"{lo} <= value <= {hi}"
    if lo is not None:
        return f"value >= {lo}"
    if hi is not None:
        return f"value <= {hi}"
    return "a finite number"


def _coerce(tp: Any, value: Any, where: str, meta: Mapping[str, Any]) -> Any:
    unit = meta.get("unit", "-")
    head = f"{where} [{unit}]"
    origin = typing.get_origin(tp)
    if tp is bool:
        if not isinstance(value, bool):
            raise ParamError(f"{head}: expected true or false, but got {_describe(value)}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ParamError(f"{head}: expected an integer, but got {_describe(value)}")
        _check_bounds(float(value), head, meta)
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, _NUMBER):
            raise ParamError(f"{head}: expected a number, but got {_describe(value)}")
        value = float(value)
        if not math.isfinite(value):
            raise ParamError(f"{head}: expected a finite number, but got {value!r}")
        _check_bounds(value, head, meta)
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ParamError(f"{head}: expected a string, but got {_describe(value)}")
        choices = meta.get("choices")
        if choices and value not in choices:
            raise ParamError(f"{head}: expected one of {sorted(choices)}, but got {value!r}")
        return value
    if origin is tuple:
        args = typing.get_args(tp)
        if not isinstance(value, (list, tuple)):
            raise ParamError(f"{head}: expected an array, but got {_describe(value)}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(args[0], v, f"{where}[{i}]", meta) for i, v in enumerate(value))
        if len(args) != len(value):
            raise ParamError(f"{head}: expected an array of {len(args)}, but got {len(value)}")
        pairs = enumerate(zip(args, value, strict=True))
        return tuple(_coerce(a, v, f"{where}[{i}]", meta) for i, (a, v) in pairs)
    raise TypeError(f"unsupported parameter type {tp!r} at {where}")


def _check_bounds(value: float, head: str, meta: Mapping[str, Any]) -> None:
    lo, hi = meta.get("lo"), meta.get("hi")
    if (lo is not None and value < lo) or (hi is not None and value > hi):
        raise ParamError(f"{head}: expected {_bound_text(lo, hi)}, but got {value!r}")


def load(
    cls: type[T], data: Mapping[str, Any], *, source: str = "<parameters>", _prefix: str = ""
) -> T:
    """Build the dataclass tree ``cls`` from a mapping, validating every key."""
    if not isinstance(data, Mapping):
        where = f"key '{_prefix.rstrip('.')}'" if _prefix else "top level"
        raise ParamError(f"{source}: {where}: expected a table, but got {_describe(data)}")
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    hints = _hints(cls)
    for key in data:
        if key not in fields:
            known = ", ".join(sorted(fields))
            raise ParamError(
                f"{source}: unknown key '{_prefix}{key}' (expected one of: {known})"
            )
    kwargs: dict[str, Any] = {}
    for name, f in fields.items():
        dotted = f"{_prefix}{name}"
        tp = hints[name]
        if name not in data:
            has_default = (
                f.default is not dataclasses.MISSING or f.default_factory is not dataclasses.MISSING
            )
            if has_default:
                continue
            unit = f.metadata.get("unit")
            unit_txt = f" [{unit}]" if unit else ""
            raise ParamError(f"{source}: missing key '{dotted}'{unit_txt}")
        value = data[name]
        if dataclasses.is_dataclass(tp):
            kwargs[name] = load(tp, value, source=source, _prefix=dotted + ".")  # type: ignore[arg-type]
        else:
            kwargs[name] = _coerce(tp, value, f"{source}: key '{dotted}'", f.metadata)
    obj = cls(**kwargs)
    check = getattr(obj, "validate", None)
    if callable(check):
        try:
            check()
        except ParamError as exc:
            raise ParamError(f"{source}: {exc}") from None
    return obj


def load_toml(cls: type[T], path: str | os.PathLike[str]) -> T:
    """Load and validate a TOML parameter file."""
    p = Path(path)
    try:
        text = p.read_bytes()
    except OSError as exc:
        raise ParamError(f"{p}: cannot read parameter file: {exc.strerror}") from None
    try:
        data = tomllib.loads(text.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise ParamError(f"{p}: expected UTF-8 text, but got byte {exc.start}") from None
    except tomllib.TOMLDecodeError as exc:
        msg = str(exc)
        if "(at end of document)" in msg:  # tomllib names no line there: the last one
            last = text.decode("utf-8").count("\n") + (0 if text.endswith(b"\n") else 1)
            msg = msg.replace("(at end of document)", f"(at line {max(last, 1)}, end of file)")
        raise ParamError(f"{p}: invalid TOML: {msg}") from None
    return load(cls, data, source=str(p))


def to_dict(obj: Any) -> dict[str, Any]:
    """The nested mapping of a parameter tree (inverse of :func:`load`)."""
    out: dict[str, Any] = {}
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        out[f.name] = to_dict(v) if dataclasses.is_dataclass(v) else v
    return out


def flatten(obj: Any, prefix: str = "") -> dict[str, Any]:
    """Dotted keys to leaf values: ``{"cylinder.bore": 0.063, ...}``."""
    out: dict[str, Any] = {}
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        if dataclasses.is_dataclass(v):
            out.update(flatten(v, prefix + f.name + "."))
        else:
            out[prefix + f.name] = v
    return out


def unit_of(cls_or_obj: Any, dotted: str) -> str:
    """The unit declared for a dotted key."""
    cls = cls_or_obj if isinstance(cls_or_obj, type) else type(cls_or_obj)
    *heads, last = dotted.split(".")
    for h in heads:
        cls = _hints(cls)[h]
    for f in dataclasses.fields(cls):
        if f.name == last:
            return str(f.metadata.get("unit", "-"))
    raise ParamError(f"unknown key '{dotted}'")


def replace(obj: T, changes: Mapping[str, Any], *, source: str = "<changes>") -> T:
    """A validated copy of ``obj`` with dotted keys replaced."""
    tree = to_dict(obj)
    for dotted, value in changes.items():
        node = tree
        *heads, last = dotted.split(".")
        for h in heads:
            if h not in node or not isinstance(node[h], dict):
                raise ParamError(f"{source}: unknown key '{dotted}'")
            node = node[h]
        if last not in node:
            raise ParamError(f"{source}: unknown key '{dotted}'")
        node[last] = value
    return load(type(obj), tree, source=source)


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (tuple, list)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {v!r} to TOML")


def dumps(obj: Any, header: str = "") -> str:
    """TOML text of a parameter tree, each leaf commented with its unit and doc."""
    lines: list[str] = [f"# {h}" for h in header.splitlines()]

    def emit(node: Any, name: str) -> None:
        leaves: list[tuple[Any, Any]] = []
        subs: list[tuple[Any, Any]] = []
        for f in dataclasses.fields(node):
            v = getattr(node, f.name)
            (subs if dataclasses.is_dataclass(v) else leaves).append((f, v))
        if name and leaves:
            lines.append("")
            lines.append(f"[{name}]")
        for f, v in leaves:
            unit = f.metadata.get("unit", "-")
            doc = f.metadata.get("doc", "")
            comment = f"[{unit}]" + (f" {doc}" if doc else "")
            lines.append(f"{f.name} = {_toml_value(v)}  # {comment}")
        for f, v in subs:
            emit(v, f"{name}.{f.name}" if name else f.name)

    emit(obj, "")
    return "\n".join(lines).lstrip("\n") + "\n"


def write_atomic(path: str | os.PathLike[str], text: str) -> None:
    """Write text to ``path`` atomically: a crash leaves the old file or the new one."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=p.name + ".", suffix=".tmp", dir=p.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, p)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
