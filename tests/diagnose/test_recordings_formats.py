"""Every recording the project writes diagnoses directly, with the answer its CSV gives.

``make-recording`` writes one closed-loop run of the truth rig (300 N more Coulomb friction
than the model) as CSV and as CAN logs (.blf, .asc, .log, bus-logging .mf4, and a python-can
.csv frame log of the same frames); ``replay --bus direct`` leaves its recordings (BLF) in
DIR/recordings. Each loads into the CSV's channels (names, units, values to the DBC's
resolution) on the same time base, and the diagnosis names the same effect with parameters
within 1 %. Bad files end with an error naming the file and the frame, ID or field.
"""

from __future__ import annotations

import json
from pathlib import Path

import can
import numpy as np
import pytest
import scipy.io

from can_db.canimport import mf4_ready
from eha_ctrl.errors import RecordingError
from hil.rigmodel.cli import diagnose_main
from hil.rigmodel.make_recording import make_recording
from recordings import load
from recordings.csvfile import to_csv_text
from recordings.recorder import read_log

CASE = "vr_F-30kN_v+100"
FC = 300.0  # [N]
CAN_SUFFIXES = (".blf", ".asc", ".log", ".mf4")
#: the effects offered in the library-level comparisons (the CLI offers every one)
CANDIDATES = ["coulomb_friction", "force_offset"]


@pytest.fixture(scope="module")
def made(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """suffix -> the same run written by make-recording (and ``frames.csv``: its frames as a
    python-can CSV frame log)."""
    tmp = tmp_path_factory.mktemp("made")
    out = {}
    for suffix in (".csv", *CAN_SUFFIXES):
        out[suffix] = tmp / f"run{suffix}"
        make_recording(CASE, {"coulomb_friction": {"Fc": FC}}, 3, out[suffix])
    frames = tmp / "frames.csv"
    with can.Logger(str(frames)) as log:
        for m in read_log(out[".blf"]):
            log.on_message_received(m)
    out["frames.csv"] = frames
    return out


@pytest.mark.parametrize("kind", [*CAN_SUFFIXES, "frames.csv"])
def test_can_logs_load_as_the_csv_channels(made: dict[str, Path], kind: str) -> None:
    ref, rec = load(made[".csv"]), load(made[kind])
    assert rec.n == ref.n > 3000
    np.testing.assert_allclose(rec.t, ref.t, rtol=0, atol=1e-12)
    # the CSV's valve_fault bit field is in a CAN log as its bits (VALVE_Status.ValveSt_Flt*)
    common = [n for n in ref.names if n != "valve_fault"]
    assert set(common) <= set(rec.names)
    for name in common:
        assert rec.unit(name) == ref.unit(name), name
        # the DBC's resolution: 0.1 mA, 0.25 rpm, 0.01 mm, 0.01 bar, 1 N
        tol = 1e-3 * (np.ptp(ref[name]) + 1)
        np.testing.assert_allclose(rec[name], ref[name], rtol=0, atol=tol, err_msg=name)
    # every other signal of the DBC is a channel of its own, in SI units
    assert rec.unit("CTRL_InverterCmd.InvCmd_TorqueLimit") == "N*m"
    assert rec.unit("RIG_State.RigSt_SimTime") == "s"
    assert rec.constants["period"] == pytest.approx(1e-3)
    assert rec.constants["missing_periods"] == 0


def test_every_format_diagnoses_like_the_csv(made: dict[str, Path]) -> None:
    from diagnosis.diagnosis import diagnose
    from hil.rigmodel.model import load_rig_model

    model = load_rig_model(drives="measured")
    answers = {}
    for kind in (".csv", *CAN_SUFFIXES, "frames.csv"):
        d = diagnose(model, load(made[kind]), candidates=CANDIDATES, max_effects=1,
                     workers=1)
        answers[kind] = ([e["id"] for e in d.effects],
                         {e["id"]: {p: v["value"] for p, v in e["params"].items()}
                          for e in d.effects})
    ids, values = answers[".csv"]
    assert ids == ["coulomb_friction"]
    assert values["coulomb_friction"]["Fc"] == pytest.approx(FC, rel=0.15)
    for kind, (got_ids, got) in answers.items():
        assert got_ids == ids, kind
        for eid, params in values.items():
            for p, v in params.items():
                assert got[eid][p] == pytest.approx(v, rel=0.01), (kind, eid, p)


@pytest.mark.slow
def test_command_line_takes_a_blf_and_reports_unused_channels(made: dict[str, Path],
                                                              tmp_path: Path) -> None:
    """The whole library offered (the library-level test above compares the formats)."""
    out = tmp_path / "blf.json"
    assert diagnose_main([str(made[".blf"]), "--model", "rig", "--json", str(out),
                          "--workers", "2"]) == 0
    s = json.loads(out.read_text())
    assert [e["id"] for e in s["effects"]] == ["coulomb_friction"]
    assert s["effects"][0]["params"]["Fc"]["value"] == pytest.approx(FC, rel=0.15)
    unused = {u["name"]: u["unit"] for u in s["unused_channels"]}
    assert unused["cmd_speed"] == "rad/s" and unused["RIG_State.RigSt_SimTime"] == "s"
    assert "x" not in unused and "speed" not in unused and "p_pist" not in unused


def test_replay_bus_direct_recordings_diagnose_like_their_csv(tmp_path: Path) -> None:
    from diagnosis.diagnosis import diagnose
    from hil.harness.direct import DriveSetup
    from hil.rigmodel.model import load_rig_model
    from hil.suite.cases import load_suite
    from hil.suite.runner import run_case_direct

    case = load_suite().case(CASE)
    run_case_direct(case, tmp_path)
    blf = tmp_path / "recordings" / f"{CASE}.blf"
    rec = load(blf)
    assert rec.n == int(round(case.duration / 1e-3))
    assert "HOST_Sync.Sync_Counter" in rec.names  # the periods come from the SYNC counter
    csv = tmp_path / "run.csv"
    csv.write_text(to_csv_text(rec))
    model = load_rig_model(drives="measured")
    a = diagnose(model, load(csv), candidates=CANDIDATES, max_effects=1, workers=1)
    b = diagnose(model, rec, candidates=CANDIDATES, max_effects=1, workers=1)
    assert [e["id"] for e in a.effects] == [e["id"] for e in b.effects]
    for ea, eb in zip(a.effects, b.effects, strict=True):
        for p in ea["params"]:
            assert eb["params"][p]["value"] == pytest.approx(ea["params"][p]["value"],
                                                             rel=0.01)
    assert a.before.errors == pytest.approx(b.before.errors, rel=1e-6)
    # the same case with the CiA 402 inverter and the mapped valve driver: their frames are
    # decoded through their mappings into the same channels (a run of its own: the drives'
    # protocols differ in timing, so the values agree closely, not to the bit)
    real = tmp_path / "real"
    run_case_direct(case, real, DriveSetup(inverter="cia402", valves="mapped"))
    rec2 = load(real / "recordings" / f"{CASE}.blf")
    assert rec2.n == rec.n
    for name in (*model.inputs, *model.outputs, "cmd_speed", "cmd_i_lh_pist", "torque"):
        assert rec2.unit(name) == rec.unit(name), name
        rms = float(np.sqrt(np.mean((rec2[name] - rec[name]) ** 2)))
        assert rms <= 0.02 * np.ptp(rec[name]) + 1e-3 * np.max(np.abs(rec[name])), name
    for name in ("speed", "i_lh_pist", "cmd_speed", "cmd_i_lh_pist"):
        assert np.ptp(rec2[name]) > 0.5 * np.ptp(rec[name]) > 0, name


def test_gaps_and_sync_periods(tmp_path: Path) -> None:
    """Rows go to the period of the SYNC before them; a missing period holds the last one."""
    from eha_ctrl.io.tx import Transmitter
    from firmware_model import slots as L
    from firmware_model.nodes import RigNodes

    frames: list[can.Message] = []

    class Sink:
        def send(self, msg: can.Message, timeout: float | None = None) -> None:
            frames.append(msg)

    host, nodes = Transmitter(Sink()), RigNodes(Sink())
    meas = np.zeros(L.NM)
    meas[[L.M_P_PIST, L.M_P_ROD, L.M_P_A, L.M_P_B, L.M_P_ACC]] = 30e5
    for k in range(10):
        host.send("HOST_Sync", {"Sync_Counter": 7 + k})
        if k == 4:
            continue  # the sensors' frames of this period were lost
        meas[L.M_X] = 0.1 + 1e-3 * k
        frames.extend(nodes.frames(meas, (k + 1) * 1e-3))
    f = tmp_path / "gap.asc"
    with can.Logger(str(f)) as log:
        for i, m in enumerate(frames):
            m.timestamp = 1e-5 * i  # receive times say nothing about the periods
            log.on_message_received(m)
    rec = load(f)
    assert rec.n == 10 and rec.constants["missing_periods"] == 1
    np.testing.assert_allclose(rec.t, 1e-3 * np.arange(10), atol=1e-12)
    x = 0.1 + 1e-3 * np.array([0, 1, 2, 3, 3, 5, 6, 7, 8, 9])
    np.testing.assert_allclose(rec["x"], x, atol=1e-5)


def _write_frames(path: Path, msgs: list[can.Message]) -> None:
    mf4_ready()  # python-can writes .mf4 logs too (see can_db.canimport)
    with can.Logger(str(path)) as log:
        for m in msgs:
            log.on_message_received(m)


def test_bad_can_logs_name_the_file_and_the_frame(tmp_path: Path,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    # a frame of a DBC message with the wrong length
    bad = tmp_path / "short.blf"
    _write_frames(bad, [can.Message(timestamp=0.0, arbitration_id=0x230, data=b"\x01\x02",
                                    is_extended_id=False)])
    with pytest.raises(RecordingError) as exc:
        load(bad)
    assert str(bad) in str(exc.value) and "frame 1 (ID 0x230)" in str(exc.value)
    assert "expected 8 data bytes" in str(exc.value)
    # no frame of the rig's protocol at all
    other = tmp_path / "other.asc"
    _write_frames(other, [can.Message(timestamp=0.001 * k, arbitration_id=0x7FF,
                                      data=b"\x00", is_extended_id=False) for k in range(5)])
    with pytest.raises(RecordingError, match=r"other\.asc: expected SENS_Motion frames "
                                             r"\(ID 0x230\)"):
        load(other)
    # not a BLF at all
    junk = tmp_path / "junk.blf"
    junk.write_bytes(b"this is no BLF file" * 10)
    with pytest.raises(RecordingError, match=str(junk)):
        load(junk)
    # the command line: one line on stderr naming the file, exit status 2
    assert diagnose_main([str(bad), "--model", "rig"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(bad) in err[0] and "0x230" in err[0]
    missing = tmp_path / "nope.log"
    assert diagnose_main([str(missing), "--model", "rig"]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_a_bus_logging_mf4_and_a_channel_mf4_are_told_apart(made: dict[str, Path],
                                                            tmp_path: Path) -> None:
    from asammdf import MDF, Signal

    t = np.arange(100) * 1e-3
    mdf = MDF(version="4.10")
    mdf.append([Signal(np.cos(t), t, name="x", unit="m")])
    f = tmp_path / "channels.mf4"
    mdf.save(f, overwrite=True)
    assert load(f).names == ("x",)
    assert "p_pist" in load(made[".mf4"]).names


def test_python_can_csv_and_channel_csv_are_told_apart(made: dict[str, Path]) -> None:
    assert load(made[".csv"]).unit("x") == "m"  # channels with units in the header
    assert load(made["frames.csv"]).unit("x") == "m"  # frames decoded through the DBC


def test_mat_keeps_every_variable(tmp_path: Path) -> None:
    n = 50
    f = tmp_path / "e.mat"
    scipy.io.savemat(f, {"t": np.arange(n) * 1e-3, "qm": np.zeros(n), "qg": np.zeros(n),
                         "vir": np.ones(n), "kp": 160.18, "temp": 20.0 + np.arange(n),
                         "acc": np.ones((n, 2)), "label": "run 3", "gain": 2.5})
    rec = load(f)
    assert rec.unit("qm") == "m" and rec.unit("vir") == "V"  # the known ones as before
    assert rec.constant_units["kp"] == "1/s"
    assert rec.unit("temp") == "?" and rec.unit("acc.1") == "?" and rec.unit("acc.2") == "?"
    assert rec.constants["gain"] == 2.5 and rec.constant_units["gain"] == "?"
    np.testing.assert_array_equal(rec["temp"], 20.0 + np.arange(n))


def test_unused_channels_of_an_emps_diagnosis(tmp_path: Path) -> None:
    from diagnosis.diagnosis import diagnose
    from diagnosis.emps import load_model
    from diagnosis.report import summary
    from diagnosis.synth import MoveProfile, synthesise

    rec = synthesise({"coulomb_friction": {"Fc": 10.0}}, profile=MoveProfile(duration=3.0),
                     seed=2)
    rec = rec.with_channels({"temp": 20.0 + 0 * rec.t}, {"temp": "degC"})
    d = diagnose(load_model(), rec, candidates=["coulomb_friction"], max_effects=1, workers=1)
    s = summary(d)
    assert {"name": "temp", "unit": "degC", "response": False} in s["unused_channels"]
    assert all(u["name"] not in ("qm", "qg", "vir") for u in s["unused_channels"])
