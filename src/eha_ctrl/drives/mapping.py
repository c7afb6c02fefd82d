"""TOML mapping of the controller's logical valve signals onto a vendor valve-driver DBC.

A user integrates a new valve driver by writing one file (example:
``can_db/vendor/valve_j1939.toml``)::

    dbc = "valve_j1939.dbc"                  # the vendor's DBC, relative to this file

    [messages.VD_Command]                    # every message used, with direction and cycle
    direction = "command"                    # controller -> driver
    cycle_time = 0.001                       # [s], a multiple of the control period
    counter = "VD_CmdCounter"                # optional alive counter (+1 mod range per frame)

    [messages.VD_Status]
    direction = "feedback"                   # driver -> controller
    cycle_time = 0.001

    [command]                                # logical command -> vendor signal
    i_lh_pist = { message = "VD_Command", signal = "VD_Out1CurrentCmd", unit = "mA" }
    diff_pist = { message = "VD_Command", signal = "VD_Out3State", on = 1, off = 0 }
    ...
    [[command.fixed]]                        # other command signals: constant raw values
    message = "VD_Command"
    signal = "VD_Enable"
    value = 1

    [feedback]
    i_lh_pist = { message = "VD_Status", signal = "VD_Out1Current", unit = "mA" }
    diff_pist = { message = "VD_Status", signal = "VD_Out3Feedback", on = 1 }
    ...
    [[feedback.fault]]                       # any value but ``ok`` is a fault
    message = "VD_Diag"
    signal = "VD_Out1Fault"
    ok = 0

Logical signals: currents ``i_lh_pist``, ``i_lh_rod`` [A] (command and feedback), Diff
valves ``diff_pist``, ``diff_rod`` (on/off), faults (a list). Currents accept the units
``A`` and ``mA``; the mapping's ``unit`` must equal the DBC signal's unit. A command current
signal must carry 0..1.5 A with steps of at most 10 mA. Every signal of a command message
must be mapped, be the counter or be fixed (nothing is sent by accident as 0).

Errors name the file and the entry: ``ValveMapping: m.toml [command.i_lh_pist]: expected a
signal of message VD_Command, but got 'VD_Out1Cmd'``.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cantools
import cantools.database

from eha_ctrl.errors import ParamError

#: unit of a current signal -> factor to A
CURRENT_UNITS = {"A": 1.0, "mA": 1e-3}
#: the controller commands up to this current [A] (peak phase)
I_MAX = 1.5
#: coarsest accepted command current step [A]
I_STEP_MAX = 0.01
COMMAND_KEYS = ("i_lh_pist", "i_lh_rod", "diff_pist", "diff_rod")
FEEDBACK_KEYS = ("i_lh_pist", "i_lh_rod", "diff_pist", "diff_rod")
CURRENTS = ("i_lh_pist", "i_lh_rod")


@dataclass(frozen=True)
class MessageSpec:
    name: str
    frame_id: int
    is_extended: bool
    direction: str  #: "command" or "feedback"
    cycle_time: float  #: [s]
    counter: str  #: alive-counter signal ('' = none)


@dataclass(frozen=True)
class SignalMap:
    """One logical signal on one vendor signal."""

    key: str  #: logical name
    message: str
    signal: str
    factor: float = 1.0  #: currents: value [A] = value_dbc * factor
    on: int = 1  #: on/off signals: raw value meaning "on"
    off: int = 0


@dataclass(frozen=True)
class FaultMap:
    message: str
    signal: str
    ok: int


@dataclass(frozen=True)
class ValveMapping:
    """A validated mapping (see module doc) with its vendor database."""

    source: str
    db: cantools.database.Database
    messages: dict[str, MessageSpec]
    command: dict[str, SignalMap]
    feedback: dict[str, SignalMap]
    fixed: dict[tuple[str, str], float]
    faults: tuple[FaultMap, ...]

    @property
    def completes_period(self) -> str:
        """The feedback message that completes a period in lockstep (shortest cycle, last)."""
        fb = [m for m in self.messages.values() if m.direction == "feedback"]
        best = min(m.cycle_time for m in fb)
        return [m.name for m in fb if m.cycle_time == best][-1]

    def frame_ids(self) -> dict[int, str]:
        return {m.frame_id: m.name for m in self.messages.values()}


def _err(source: str, entry: str, msg: str) -> ParamError:
    return ParamError(f"ValveMapping: {source} [{entry}]: {msg}")


def _table(source: str, entry: str, v: Any, allowed: set[str], required: set[str]) -> dict:
    if not isinstance(v, dict):
        raise _err(source, entry, f"expected a table, but got {type(v).__name__}")
    unknown = set(v) - allowed
    if unknown:
        raise _err(source, entry, f"expected keys {sorted(allowed)}, but got unknown "
                                  f"{sorted(unknown)}")
    missing = required - set(v)
    if missing:
        raise _err(source, entry, f"expected key(s) {sorted(missing)}, but got none")
    return v


@dataclass(frozen=True)
class _Ctx:
    """What the checks of one mapping file share: its name, the vendor DBC's messages by
    name, the messages listed under [messages]."""

    src: str
    names: dict[str, Any]
    messages: dict[str, MessageSpec]


def _read(p: Path) -> dict[str, Any]:
    src = str(p)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ParamError(f"ValveMapping: {src}: expected a readable file, but got "
                         f"{exc.strerror}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ParamError(f"ValveMapping: {src}: expected TOML, but got {exc}") from None
    return _table(src, "<top>", data, {"dbc", "messages", "command", "feedback"},
                  {"dbc", "messages", "command", "feedback"})


def _load_dbc(src: str, dbc_path: Path) -> cantools.database.Database:
    try:
        db = cantools.database.load_file(str(dbc_path), database_format="dbc", strict=True)
    except (OSError, cantools.database.UnsupportedDatabaseFormatError, ValueError) as exc:
        raise _err(src, "dbc", f"expected a readable DBC, but got {dbc_path}: {exc}") from None
    assert isinstance(db, cantools.database.Database)
    return db


def _messages(src: str, top: dict[str, Any], names: dict[str, Any], dbc_name: str,
              period: float) -> dict[str, MessageSpec]:
    """The [messages] entries, each checked against the vendor DBC."""
    messages: dict[str, MessageSpec] = {}
    for name, spec in _table(src, "messages", top["messages"], set(top["messages"]),
                             set()).items():
        e = f"messages.{name}"
        spec = _table(src, e, spec, {"direction", "cycle_time", "counter"},
                      {"direction", "cycle_time"})
        if name not in names:
            raise _err(src, e, f"expected a message of {dbc_name}, but got {name!r}")
        if spec["direction"] not in ("command", "feedback"):
            raise _err(src, e + ".direction", f"expected 'command' or 'feedback', but got "
                                              f"{spec['direction']!r}")
        ct = spec["cycle_time"]
        if not isinstance(ct, int | float) or not period <= ct <= 1.0 or \
                abs(ct / period - round(ct / period)) > 1e-6:
            raise _err(src, e + ".cycle_time", f"expected a multiple of the period {period} s "
                                               f"up to 1 s, but got {ct!r}")
        msg = names[name]
        counter = str(spec.get("counter", ""))
        if counter and counter not in {s.name for s in msg.signals}:
            raise _err(src, e + ".counter", f"expected a signal of message {name}, but got "
                                            f"{counter!r}")
        messages[name] = MessageSpec(name, msg.frame_id, msg.is_extended_frame,
                                     spec["direction"], float(ct), counter)
    if not any(m.direction == "feedback" for m in messages.values()):
        raise _err(src, "messages", "expected at least one feedback message, but got none")
    return messages


def _current_map(c: _Ctx, e: str, key: str, v: dict[str, Any], s: Any,
                 direction: str) -> SignalMap:
    """A current signal: its unit, and for a command its range and resolution."""
    src, mname, sname = c.src, str(v["message"]), str(v["signal"])
    unit = str(v["unit"])
    if unit not in CURRENT_UNITS:
        raise _err(src, e + ".unit", f"expected one of {sorted(CURRENT_UNITS)}, but "
                                     f"got {unit!r}")
    if (s.unit or "") != unit:
        raise _err(src, e + ".unit", f"expected the unit of {mname}.{sname} in the DBC "
                                     f"({s.unit!r}), but got {unit!r}")
    f = CURRENT_UNITS[unit]
    lo = (s.minimum if s.minimum is not None else -math.inf) * f
    hi = (s.maximum if s.maximum is not None else math.inf) * f
    if direction == "command":
        if lo > 0.0 or hi < I_MAX:
            raise _err(src, e, f"expected a range that carries 0..{I_MAX} A, but got "
                               f"{lo:g}..{hi:g} A ({mname}.{sname})")
        if float(s.scale) * f > I_STEP_MAX:
            raise _err(src, e, f"expected a resolution of at most {I_STEP_MAX} A, but "
                               f"got {float(s.scale) * f:g} A ({mname}.{sname})")
    return SignalMap(key, mname, sname, factor=f)


def _signal_map(c: _Ctx, section: str, key: str, v: Any, direction: str) -> SignalMap:
    """One logical signal of [command] or [feedback] on its vendor signal."""
    src, messages = c.src, c.messages
    e = f"{section}.{key}"
    is_cur = key in CURRENTS
    allowed = {"message", "signal"} | ({"unit"} if is_cur else {"on", "off"})
    v = _table(src, e, v, allowed, {"message", "signal"} | ({"unit"} if is_cur else set()))
    mname, sname = str(v["message"]), str(v["signal"])
    if mname not in messages:
        raise _err(src, e, f"expected a message listed under [messages], but got {mname!r}")
    if messages[mname].direction != direction:
        raise _err(src, e, f"expected a {direction} message, but got {mname!r} "
                           f"({messages[mname].direction})")
    sigs = {s.name: s for s in c.names[mname].signals}
    if sname not in sigs:
        raise _err(src, e, f"expected a signal of message {mname}, but got {sname!r}")
    s = sigs[sname]
    if is_cur:
        return _current_map(c, e, key, v, s, direction)
    on, off = int(v.get("on", 1)), int(v.get("off", 0))
    raw_max = (1 << s.length) - 1
    for what, val in (("on", on), ("off", off)):
        if not 0 <= val <= raw_max:
            raise _err(src, f"{e}.{what}", f"expected a raw value 0..{raw_max} of "
                                           f"{mname}.{sname}, but got {val}")
    if on == off:
        raise _err(src, e, f"expected on != off, but got both {on}")
    return SignalMap(key, mname, sname, on=on, off=off)


def _section(c: _Ctx, top: dict[str, Any], name: str, keys: tuple[str, ...], direction: str,
             extra: set[str]) -> tuple[dict[str, SignalMap], dict[str, Any]]:
    """The logical signals of section ``name`` (all of ``keys``, besides ``extra`` keys)."""
    src = c.src
    sec = top[name]
    if not isinstance(sec, dict):
        raise _err(src, name, f"expected a table, but got {type(sec).__name__}")
    unknown = set(sec) - set(keys) - extra
    if unknown:
        raise _err(src, name, f"expected logical signals {list(keys)}, but got unknown "
                              f"{sorted(unknown)}")
    missing = [k for k in keys if k not in sec]
    if missing:
        raise _err(src, name, f"expected logical signal(s) {missing}, but got none")
    return {k: _signal_map(c, name, k, sec[k], direction) for k in keys}, sec


def _fixed(c: _Ctx, csec: dict[str, Any]) -> dict[tuple[str, str], float]:
    """The [[command.fixed]] signals: constant raw values."""
    fixed: dict[tuple[str, str], float] = {}
    for i, fx in enumerate(csec.get("fixed", [])):
        e = f"command.fixed[{i}]"
        fx = _table(c.src, e, fx, {"message", "signal", "value"}, {"message", "signal", "value"})
        m, s = str(fx["message"]), str(fx["signal"])
        if m not in c.messages or c.messages[m].direction != "command":
            raise _err(c.src, e, f"expected a command message, but got {m!r}")
        if s not in {x.name for x in c.names[m].signals}:
            raise _err(c.src, e, f"expected a signal of message {m}, but got {s!r}")
        fixed[(m, s)] = float(fx["value"])
    return fixed


def _faults(c: _Ctx, fsec: dict[str, Any]) -> tuple[FaultMap, ...]:
    """The [[feedback.fault]] signals: any value but ``ok`` is a fault."""
    faults = []
    for i, ft in enumerate(fsec.get("fault", [])):
        e = f"feedback.fault[{i}]"
        ft = _table(c.src, e, ft, {"message", "signal", "ok"}, {"message", "signal"})
        m, s = str(ft["message"]), str(ft["signal"])
        if m not in c.messages or c.messages[m].direction != "feedback":
            raise _err(c.src, e, f"expected a feedback message, but got {m!r}")
        if s not in {x.name for x in c.names[m].signals}:
            raise _err(c.src, e, f"expected a signal of message {m}, but got {s!r}")
        faults.append(FaultMap(m, s, int(ft.get("ok", 0))))
    return tuple(faults)


def _check_covered(c: _Ctx, command: dict[str, SignalMap],
                   fixed: dict[tuple[str, str], float]) -> None:
    """Every signal of a command message is mapped, the counter, or fixed."""
    for cm in [x for x in c.messages.values() if x.direction == "command"]:
        covered = {sm.signal for sm in command.values() if sm.message == cm.name}
        covered |= {s for (mm, s) in fixed if mm == cm.name}
        if cm.counter:
            covered.add(cm.counter)
        left = [s.name for s in c.names[cm.name].signals if s.name not in covered]
        if left:
            raise _err(c.src, f"messages.{cm.name}", f"expected every signal mapped, counter "
                                                    f"or fixed, but got unmapped {left}")
        used = {sm.message for sm in command.values()}
        if cm.name not in used:
            raise _err(c.src, f"messages.{cm.name}", "expected a command message that "
                                                    "carries a logical signal, but got none "
                                                    "mapped to it")


def load_mapping(path: str | Path, *, period: float = 1e-3) -> ValveMapping:
    """Load and validate a mapping file; ``period`` [s] is the controller's period."""
    p = Path(path)
    src = str(p)
    top = _read(p)
    dbc_path = (p.parent / str(top["dbc"])).resolve()
    db = _load_dbc(src, dbc_path)
    names = {m.name: m for m in db.messages}
    c = _Ctx(src, names, _messages(src, top, names, dbc_path.name, period))
    command, csec = _section(c, top, "command", COMMAND_KEYS, "command", {"fixed"})
    feedback, fsec = _section(c, top, "feedback", FEEDBACK_KEYS, "feedback", {"fault"})
    fixed = _fixed(c, csec)
    faults = _faults(c, fsec)
    _check_covered(c, command, fixed)
    return ValveMapping(src, db, c.messages, command, feedback, fixed, faults)
