"""Fuzz targets: bad input must end in a documented error, never in anything else.

Each target takes one generated input and either returns normally or raises an
:class:`~eha_ctrl.errors.EhaError` subclass; any other exception escaping is a finding.
Errors about malformed files must say where (line or frame); the targets check that too.
Strategies are built with hypothesis; ``tests/fuzz`` runs them small with a fixed seed,
``bench/fuzz.py`` runs them at ≥ 10⁵ cases each.

Targets: ``decode`` (codec + receive path on arbitrary frames), ``e2e`` (counter/CRC check
on arbitrary and on bit-flipped frames), ``rig_toml`` / ``ctrl_toml`` (parameter files
mutated from the shipped ones), ``daemon_cfg`` (daemon config tables), ``read_log`` /
``can_recording`` (CAN logs mutated from a valid one), ``recording`` (CSV/MF4/MAT files).
"""

from __future__ import annotations

import math
import os
import re
import tempfile
import tomllib
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import can
from hypothesis import strategies as st

from can_db.canimport import mf4_ready
from eha_ctrl.errors import EhaError, ParamError, ProtocolError, RecordingError
from eha_ctrl.io.codec import Codec
from eha_ctrl.io.e2e import COUNTER_MODULO, E2E, Verdict
from eha_ctrl.io.rx import Receiver

_WHERE = re.compile(r"line \d+|frame \d+|key '|column \d+|field '|byte \d+|unknown key|"
                    r"missing key|expected|cannot open|cannot read")


@dataclass(frozen=True)
class Target:
    name: str
    strategy: st.SearchStrategy[Any]
    run: Callable[[Any], None]


@lru_cache(maxsize=1)
def _codec() -> Codec:
    return Codec()


@lru_cache(maxsize=1)
def _e2e() -> E2E:
    return E2E(_codec())


def _scratch() -> Path:
    base = Path("/dev/shm") if Path("/dev/shm").is_dir() else Path(tempfile.gettempdir())
    d = base / f"eha-fuzz-{os.getpid()}"
    d.mkdir(exist_ok=True)
    return d


# ---------------------------------------------------------------------- frames
def _ids() -> st.SearchStrategy[int]:
    known = sorted(m.frame_id for m in _codec().db.messages)
    return st.one_of(st.sampled_from(known), st.integers(0, 0x7FF))


def _frame_strategy() -> st.SearchStrategy[tuple[int, bytes, bool, bool]]:
    return st.tuples(_ids(), st.binary(min_size=0, max_size=64), st.booleans(),
                     st.booleans())


def run_decode(arg: tuple[int, bytes, bool, bool]) -> None:
    """Codec.decode raises only ProtocolError; the receive path never raises and counts."""
    fid, data, err, remote = arg
    codec = _codec()
    try:
        name, values = codec.decode(fid, data)
        assert all(math.isfinite(float(v)) for v in values.values()), values
    except ProtocolError as exc:
        assert f"0x{fid:03X}" in str(exc), exc  # the frame ID is named
    rx = Receiver(codec, _e2e())
    msg = can.Message(arbitration_id=fid, data=data, is_fd=len(data) > 8,
                      is_error_frame=err, is_remote_frame=remote and not err and len(data) <= 8)
    got = rx.on_frame(msg, 1.0)
    assert (got is None) == (sum(rx.drops.values()) > 0 and not rx.accepted), (got, rx.drops)


def _e2e_strategy() -> st.SearchStrategy[tuple[int, bytes, int | None, int, int]]:
    lay_ids = sorted(_e2e().layouts)
    return st.tuples(st.sampled_from(lay_ids), st.binary(min_size=0, max_size=20),
                     st.one_of(st.none(), st.integers(0, 15)), st.integers(0, 15),
                     st.integers(0, 8 * 20 - 1))


def run_e2e(arg: tuple[int, bytes, int | None, int, int]) -> None:
    """check() never raises; a protected frame passes with the next counter, fails with
    any other, and fails after any single bit flip (CRC-8 catches every 1-bit error)."""
    fid, data, last, ctr, bit = arg
    e2e = _e2e()
    verdict, ref = e2e.check(fid, data, last)
    assert isinstance(verdict, Verdict)
    lay = e2e.layouts[fid]
    if len(data) != lay.length:
        assert verdict == Verdict.LENGTH
        return
    sealed = e2e.seal(fid, data, ctr)
    v, ref = e2e.check(fid, sealed, (ctr - 1) % COUNTER_MODULO)
    assert v == Verdict.OK and ref == ctr, (v, ref)
    v, _ = e2e.check(fid, sealed, ctr)
    assert v == Verdict.REPEAT
    b = bit % (8 * lay.length)
    flipped = bytearray(sealed)
    flipped[b // 8] ^= 1 << (b % 8)
    v, _ = e2e.check(fid, bytes(flipped), (ctr - 1) % COUNTER_MODULO)
    assert v == Verdict.CRC, (v, b)


# ---------------------------------------------------------------------- parameter files
def _toml_values() -> st.SearchStrategy[str]:
    return st.one_of(
        st.floats(allow_nan=True, allow_infinity=True).map(
            lambda x: "nan" if math.isnan(x) else ("inf" if x == math.inf else
                                                   "-inf" if x == -math.inf else repr(x))),
        st.integers(-10**20, 10**20).map(str), st.booleans().map(lambda b: str(b).lower()),
        st.text(max_size=8).map(lambda s: '"' + s.replace("\\", "").replace('"', "") + '"'),
        st.just("[1, 2]"), st.just("{a = 1}"), st.just(""), st.just("1e999"),
    )


def _mutated_toml(path: Path) -> st.SearchStrategy[str]:
    lines = path.read_text().splitlines()
    keyed = [i for i, ln in enumerate(lines) if "=" in ln and not ln.lstrip().startswith("#")]

    def apply(op: tuple[int, int, str, bytes]) -> str:
        kind, pick, value, junk = op
        out = list(lines)
        i = keyed[pick % len(keyed)]
        key = out[i].split("=", 1)[0].strip()
        if kind == 0:  # new value
            out[i] = f"{key} = {value}"
        elif kind == 1:  # key removed
            del out[i]
        elif kind == 2:  # unknown key
            out.insert(i, f"{key}_x = {value}")
        elif kind == 3:  # key repeated
            out.insert(i, out[i])
        elif kind == 4:  # a broken line
            out.insert(pick % (len(out) + 1), junk.decode("latin-1"))
        else:  # section renamed
            j = next((k for k in range(i, -1, -1) if out[k].startswith("[")), 0)
            out[j] = out[j].replace("]", "_y]") if out[j].startswith("[") else out[j]
        return "\n".join(out) + "\n"

    return st.tuples(st.integers(0, 5), st.integers(0, 10**6), _toml_values(),
                     st.binary(max_size=12)).map(apply)


def _run_param_file(text: str, loader: Callable[[Path], Any], suffix: str) -> None:
    p = _scratch() / f"p{suffix}.toml"
    p.write_text(text, encoding="utf-8", errors="surrogateescape")
    try:
        loader(p)
    except ParamError as exc:
        msg = str(exc)
        assert _WHERE.search(msg), msg
        if "invalid TOML" in msg:
            assert "line" in msg, msg  # a syntax error names its line


def run_rig_toml(text: str) -> None:
    from hil.plant.params import load_rig

    _run_param_file(text, load_rig, "rig")


def run_ctrl_toml(text: str) -> None:
    from eha_ctrl.params import load_params

    _run_param_file(text, load_params, "ctrl")


def _daemon_tables() -> st.SearchStrategy[dict[str, Any]]:
    keys = st.sampled_from(["interface", "channel", "period", "lockstep", "params", "cpu",
                            "priority", "log_format", "bogus"])
    scalars = st.one_of(st.none(), st.booleans(), st.integers(-2**63, 2**63),
                        st.floats(allow_nan=True), st.text(max_size=6),
                        st.lists(st.integers(), max_size=2),
                        st.dictionaries(st.text(max_size=3), st.integers(), max_size=2))
    return st.dictionaries(keys, scalars, max_size=9)


def run_daemon_cfg(table: dict[str, Any]) -> None:
    """paramfile.load on a daemon table: a DaemonConfig or ParamError naming the key."""
    from eha_ctrl.cli import DaemonConfig
    from eha_ctrl.paramfile import load

    table = {k: v for k, v in table.items() if v is not None}
    try:
        cfg = load(DaemonConfig, table, source="daemon.toml")
        assert isinstance(cfg, DaemonConfig)
    except ParamError as exc:
        assert "daemon.toml" in str(exc) and _WHERE.search(str(exc)), exc
    text = "\n".join(f"{k} = {_toml_literal(v)}" for k, v in table.items())
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError:
        return
    try:
        load(DaemonConfig, data, source="daemon.toml")
    except ParamError:
        pass


def _toml_literal(v: Any) -> str:
    if isinstance(v, bool):
        return str(v).lower()
    if isinstance(v, str):
        return '"' + v.encode("unicode_escape").decode("ascii").replace('"', "") + '"'
    if isinstance(v, float) and not math.isfinite(v):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf")
    if isinstance(v, dict):
        return "{" + ", ".join(f'"{k}" = {x}' for k, x in v.items()) + "}"
    return repr(v)


# ---------------------------------------------------------------------- recordings
@lru_cache(maxsize=8)
def _valid_log(suffix: str) -> bytes:
    """A small valid CAN log (the rig's sensor frames) in the given format."""
    from eha_ctrl.io.tx import Transmitter

    frames: list[can.Message] = []

    class _Keep:
        def send(self, m: can.Message, timeout: float | None = None) -> None:
            frames.append(m)

    tx = Transmitter(_Keep(), _codec())
    for k in range(6):
        tx.send("SENS_Pressures", {"Press_Pist": 100e5 + k, "Press_Rod": 30e5,
                                   "Press_A": 100e5, "Press_B": 5e5, "Press_Acc": 3e5})
        tx.send("SENS_Motion", {"Motion_RodPosition": 0.1 + k * 1e-4, "Motion_Force": -1e3})
    for k, m in enumerate(frames):
        m.timestamp = 1000.0 + k * 5e-4
        m.channel = "vcan0"
    p = _scratch() / f"valid{suffix}"
    if suffix == ".mf4":
        mf4_ready()
    with can.Logger(str(p)) as w:
        for m in frames:
            w.on_message_received(m)
    return p.read_bytes()


def _mutated_bytes(base: bytes) -> st.SearchStrategy[bytes]:
    def apply(op: tuple[int, int, int, bytes]) -> bytes:
        kind, pos, n, junk = op
        b = bytearray(base)
        i = pos % (len(b) + 1)
        if kind == 0:
            return bytes(b[:i])  # truncated (a killed writer)
        if kind == 1:
            b[i:i] = junk  # inserted
        elif kind == 2:
            b[i:i + len(junk)] = junk  # overwritten
        elif kind == 3:
            del b[i:i + 1 + n % 16]  # deleted
        else:
            return junk  # arbitrary
        return bytes(b)

    return st.tuples(st.integers(0, 4), st.integers(0, 10**6), st.integers(0, 255),
                     st.binary(min_size=1, max_size=24)).map(apply)


LOG_FORMATS = (".log", ".asc", ".csv", ".blf")


def _log_strategy(formats: tuple[str, ...] = LOG_FORMATS) -> st.SearchStrategy[tuple[str, bytes]]:
    return st.sampled_from(formats).flatmap(
        lambda sfx: st.tuples(st.just(sfx), _mutated_bytes(_valid_log(sfx))))


def _load_file(stem: str, arg: tuple[str, bytes], load: Callable[[Path], object]) -> str:
    """Write ``arg``'s bytes to a scratch file ``stem + suffix`` and ``load`` it: "" if it
    loads, else the RecordingError's message, which must name the file."""
    sfx, data = arg
    p = _scratch() / f"{stem}{sfx}"
    p.write_bytes(data)
    try:
        load(p)
    except RecordingError as exc:
        msg = str(exc)
        assert str(p) in msg, msg
        return msg
    return ""


def run_read_log(arg: tuple[str, bytes]) -> None:
    """read_log: frames or RecordingError naming the file (and the frame if malformed)."""
    from recordings.recorder import read_log

    msg = _load_file("r", arg, read_log)
    assert "malformed" not in msg or re.search(r"frame \d+", msg), msg


def run_can_recording(arg: tuple[str, bytes]) -> None:
    """load_can_recording: a Recording or RecordingError naming the file."""
    from recordings.drives import load_can_recording

    _load_file("c", arg, load_can_recording)


@lru_cache(maxsize=1)
def _valid_csv() -> bytes:
    return (b"# constant kp = 160.18 [1/s]\n"
            b"t [s],x [m],p_pist [Pa]\n0.000,0.0500,3.1e5\n0.001,0.0501,3.2e5\n"
            b"0.002,0.0502,3.3e5\n")


def _recording_strategy() -> st.SearchStrategy[tuple[str, bytes]]:
    return st.one_of(
        st.tuples(st.just(".csv"), _mutated_bytes(_valid_csv())),
        st.tuples(st.sampled_from([".mf4", ".mat", ".csv", ".txt"]),
                  st.binary(max_size=256)),
    )


def run_recording(arg: tuple[str, bytes]) -> None:
    """recordings.load: a Recording or RecordingError; CSV errors name the line."""
    from recordings.load import load

    msg = _load_file("rec", arg, load)
    if msg and arg[0] == ".csv" and "UTF-8" not in msg and "samples" not in msg:
        assert _WHERE.search(msg), msg


def targets(log_formats: tuple[str, ...] = LOG_FORMATS) -> dict[str, Target]:
    """Every fuzz target by name (CAN logs in ``log_formats``)."""
    from eha_ctrl.params import default_params_path
    from hil.plant.params import default_rig_path

    return {
        "decode": Target("decode", _frame_strategy(), run_decode),
        "e2e": Target("e2e", _e2e_strategy(), run_e2e),
        "rig_toml": Target("rig_toml", _mutated_toml(default_rig_path()), run_rig_toml),
        "ctrl_toml": Target("ctrl_toml", _mutated_toml(default_params_path()), run_ctrl_toml),
        "daemon_cfg": Target("daemon_cfg", _daemon_tables(), run_daemon_cfg),
        "read_log": Target("read_log", _log_strategy(log_formats), run_read_log),
        "can_recording": Target("can_recording", _log_strategy(log_formats),
                                run_can_recording),
        "recording": Target("recording", _recording_strategy(), run_recording),
    }


ALLOWED: tuple[type[BaseException], ...] = (EhaError,)
"""Exception types a target may raise (the project's documented hierarchy)."""
