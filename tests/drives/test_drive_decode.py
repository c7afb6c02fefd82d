"""Recordings with the real-drive protocols decode into the same channels as the own one.

The CiA 402 TPDOs and RPDO, the vendor valve frames (recordings.drives.DriveChannels) against
INV_Status / CTRL_InverterCmd / VALVE_Status / CTRL_ValveCmd of the same lockstep run.
"""

from __future__ import annotations

import numpy as np

from eha_ctrl.cli import make_step
from hil.harness.bus_runner import HostProfile
from hil.harness.direct import DriveSetup, run_direct
from hil.plant import Plant
from recordings.drives import decode_frames

N = 300


def channels(drives: DriveSetup) -> dict[str, np.ndarray]:
    t = np.arange(N) * 1e-3
    prof = HostProfile(v=np.where(t > 0.05, 0.05, 0.0), x=np.full(N, np.nan),
                       force=np.full(N, -20e3))
    return decode_frames(run_direct(prof, Plant(x0=0.1, force0=-20e3), make_step(),
                                    drives=drives))


def test_drive_frames_fill_the_own_channels() -> None:
    own = channels(DriveSetup())
    drv = channels(DriveSetup("cia402", "mapped"))
    late = slice(20, N)  # after the power state machine's first periods
    assert np.isfinite(drv["speed"][late]).all() and np.abs(drv["speed"][late]).max() > 10
    np.testing.assert_allclose(drv["speed"][late], own["speed"][late], atol=0.5)
    np.testing.assert_allclose(drv["u_dc"][late], own["u_dc"][late], atol=1.0)
    assert np.isfinite(drv["i_dc"][late]).all()
    for ch in ("i_lh_pist", "i_lh_rod", "cmd_i_lh_pist", "cmd_i_lh_rod"):
        np.testing.assert_allclose(drv[ch][late], own[ch][late], atol=2e-3, err_msg=ch)
    for ch in ("diff_pist", "diff_rod", "cmd_diff_pist", "cmd_diff_rod", "cmd_enable",
               "inverter_state"):
        assert (drv[ch][late] == own[ch][late]).mean() > 0.97, ch
