"""The controller FMU against the plant FMU, co-simulated with fmpy (docs/fmu.md).

    eha-ctrl fmu out/EhaController.fmu
    python -m hil fmu out/EhaPlant.fmu
    python docs/examples/fmu_cosim.py out/EhaController.fmu out/EhaPlant.fmu \
        --case vr_F-30kN_v+100 --duration 2.0

Each 1 ms communication step: the plant's sensor outputs become the controller's inputs,
with the suite case's velocity request; the controller steps; its commands and the case's
rig force become the plant's inputs; the plant steps. This is the order of
``hil.harness.closed_loop.run`` (read -> step -> write), so the run is that one.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from eha_ctrl.fmi_host import FmuInstance
from hil.suite.cases import load_suite

#: plant output -> controller input (the same DBC signal on both sides)
SENSORS = ("Press_Pist", "Press_Rod", "Press_A", "Press_B", "Press_Acc", "Motion_RodPosition",
           "Motion_Force", "InvSt_Speed", "InvSt_Torque", "InvSt_State", "ValveSt_DiffPistFb",
           "ValveSt_DiffRodFb", "ValveSt_FltLhPistOpen", "ValveSt_FltLhRodOpen",
           "ValveSt_FltDiffPistOpen", "ValveSt_FltDiffRodOpen")
#: controller output -> plant input
COMMANDS = ("InvCmd_SpeedReq", "InvCmd_TorqueLimit", "InvCmd_Enable", "ValveCmd_LhPist",
            "ValveCmd_LhRod", "ValveCmd_DiffPist", "ValveCmd_DiffRod")
STATUS = ("CtrlSt_Quadrant", "CtrlSt_SyncPhase", "CtrlSt_Hold")


def cosimulate(controller: Path, plant: Path, case_name: str, duration: float,
               h: float = 1e-3) -> dict[str, np.ndarray]:
    """Run the two FMUs for ``duration`` [s] on a suite case; one row per step."""
    case = load_suite().case(case_name)
    n = int(round(duration / h))
    rows: dict[str, list[float]] = {k: [] for k in ("t", *SENSORS, *COMMANDS, *STATUS,
                                                    "true.v")}
    ctl = FmuInstance(controller, name="controller")
    rig = FmuInstance(plant, name="plant",
                      parameters={"initial.x0": case.spec.x0,
                                  "initial.force0": case.force(0.0)},
                      inputs={"RigForce_Force": case.force(0.0)})
    try:
        for k in range(n):
            t = k * h
            sens = rig.get(SENSORS)
            ctl.set({**sens, "MotReq_Velocity": case.velocity(t)})
            ctl.step(h)
            out = ctl.get((*COMMANDS, *STATUS))
            rig.set({**{c: out[c] for c in COMMANDS}, "RigForce_Force": case.force(t)})
            rig.step(h)
            rows["t"].append(t + h)
            for name, value in (*sens.items(), *out.items()):
                rows[name].append(float(value))
            rows["true.v"].append(rig.get(["true.v"])["true.v"])
    finally:
        ctl.close()
        rig.close()
    return {k: np.asarray(v) for k, v in rows.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("controller", type=Path, help="the controller FMU (eha-ctrl fmu)")
    ap.add_argument("plant", type=Path, help="the plant FMU (python -m hil fmu)")
    ap.add_argument("--case", default="vr_F-30kN_v+100", help="a case of the synthetic suite")
    ap.add_argument("--duration", type=float, default=2.0, help="simulated time [s]")
    ap.add_argument("--npz", type=Path, help="also write every step's values (numpy .npz)")
    args = ap.parse_args()
    res = cosimulate(args.controller, args.plant, args.case, args.duration)
    if args.npz is not None:
        np.savez(args.npz, **res)
    live = res["CtrlSt_Quadrant"].astype(int)
    seq = [int(q) for i, q in enumerate(live) if i == 0 or q != live[i - 1]]
    print(f"{args.case}: {len(res['t'])} steps, quadrants {seq}, "
          f"final velocity {res['true.v'][-1]:+.4f} m/s")


if __name__ == "__main__":
    main()
