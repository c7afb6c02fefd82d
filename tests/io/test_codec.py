"""Codec: SI conversion in one place, strict encoding, errors naming the frame."""

from __future__ import annotations

import math

import pytest

from eha_ctrl.errors import ProtocolError
from eha_ctrl.io.codec import SI, si_unit


def inv_cmd(**over):
    base = {"InvCmd_Crc": 0, "InvCmd_Counter": 0, "InvCmd_Enable": 1,
            "InvCmd_SpeedReq": 100.0, "InvCmd_TorqueLimit": 20.0}
    base.update(over)
    return base


def test_units_convert_to_si(codec):
    assert si_unit("rpm") == ("rad/s", pytest.approx(2 * math.pi / 60))
    assert si_unit("bar") == ("Pa", 1e5)
    assert si_unit("mm") == ("m", 1e-3)
    assert si_unit("N*m") == ("N*m", 1.0)
    info = codec.signals["Press_Pist"]
    assert info.unit == "Pa" and info.maximum == pytest.approx(400e5)
    assert codec.signals["Motion_RodPosition"].maximum == pytest.approx(1.0)
    assert set(SI) == {"rpm", "bar", "mm"}


def test_speed_round_trip_in_rad_per_s(codec):
    w = 3000 * 2 * math.pi / 60  # 3000 rpm in rad/s
    data = codec.encode("CTRL_InverterCmd", inv_cmd(InvCmd_SpeedReq=w))
    _, out = codec.decode(0x100, data)
    assert out["InvCmd_SpeedReq"] == pytest.approx(w)


def test_range_bounds_in_si_encode_exactly(codec):
    data = codec.encode("SENS_Motion", {"Motion_Crc": 0, "Motion_Counter": 0,
                                        "Motion_RodPosition": 1.0, "Motion_Force": -50000.0})
    _, out = codec.decode(0x230, data)
    assert out["Motion_RodPosition"] == pytest.approx(1.0)


@pytest.mark.parametrize(
    "signals, match",
    [
        (inv_cmd(InvCmd_SpeedReq=1e6), "0x100"),
        (inv_cmd(Bogus=1.0), "unknown \\['Bogus'\\]"),
        (
            {k: v for k, v in inv_cmd().items() if k != "InvCmd_Enable"},
            "missing \\['InvCmd_Enable'\\]",
        ),
    ],
)
def test_strict_encode_errors_name_the_frame(codec, signals, match):
    with pytest.raises(ProtocolError, match=match):
        codec.encode("CTRL_InverterCmd", signals)


def test_decode_rejects_unknown_id_and_wrong_length(codec):
    with pytest.raises(ProtocolError, match="0x7FF"):
        codec.decode(0x7FF, bytes(8))
    with pytest.raises(ProtocolError, match="0x100.*expected 8 data bytes, but got 7"):
        codec.decode(0x100, bytes(7))


def test_in_range(codec):
    assert codec.in_range("Press_Pist", 400e5)
    assert not codec.in_range("Press_Pist", 655.35e5)
