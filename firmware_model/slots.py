"""Index layout of the plant's flat arrays (state, auxiliary state, command, outputs).

The compiled core works on flat float64 arrays; this module names every slot.
Module-level integers are compile-time constants for numba.
"""

from __future__ import annotations

# --- implicit state y (integrated by SDIRK2) ------------------------------------------------
X = 0  # rod position [m], 0 = fully retracted
V = 1  # rod velocity [m/s], + = extending
OIL_PIST = 2  # oil in the piston chamber [m^3 at reference pressure]
OIL_ROD = 3  # oil in the rod chamber
OIL_A = 4  # oil in pump port A (piston side)
OIL_B = 5  # oil in pump port B (rod side)
OIL_LP = 6  # oil stored in the accumulator above precharge [m^3]
OMEGA = 7  # motor/pump speed [rad/s], + = pumping B -> A (extending)
OIL_L1 = 8  # oil in the load-cylinder chambers that extend with the rod
OIL_L2 = 9  # oil in the load-cylinder chambers that retract
XSV = 10  # servovalve spool, normalised [-1, 1]
VSV = 11  # servovalve spool velocity [1/s]
NY = 12

# --- auxiliary (explicitly updated) state ---------------------------------------------------
S_LHP = 0  # LH_pist opening [0, 1]
S_LHR = 1  # LH_rod opening
S_DP = 2  # Diff_pist opening
S_DR = 3  # Diff_rod opening
I_LHP = 4  # LH_pist coil current [A]
I_LHR = 5  # LH_rod coil current [A]
T_MOTOR = 6  # motor air-gap torque [N*m]
T_INT = 7  # inverter speed-loop integrator [N*m]
FC_INT = 8  # rig force-PID integrator [-]
FC_DF = 9  # rig force-PID filtered derivative [-/s]
FC_EPREV = 10  # rig force error of the previous substep [N]
U_SV = 11  # servovalve command [-]
TIME = 12  # simulated time [s]
F_LC = 13  # last load-cell force (true) [N]
EN = 14  # inverter enabled (0/1, after its own checks)
CMD_AGE = 15  # time since the inverter saw a valid command [s]
REPLAY_SLOT = 16  # replay mode: fraction of the period done
REPLAY_W_PREV = 17  # replay mode: speed input of the previous period [rad/s]
REPLAY_F_PREV = 18  # replay mode: load-cell force input of the previous period [N]
CMD_AGE_VALVES = 19  # time since the valve driver saw a valid command [s]
W_FILT = 20  # speed request after the drive's request filter [rad/s]
DELAY_IDX = 21  # write index of the valve-command delay line
REPLAY_ILHP_PREV = 22  # replay mode: LH_pist coil-current input of the previous period [A]
REPLAY_ILHR_PREV = 23  # replay mode: LH_rod coil-current input of the previous period [A]
P_SENSED0 = 24  # the five pressure sensors' filtered readings (M_P_PIST order) [Pa]
P_TRUE_PREV0 = 29  # the five true pressures at the previous sample [Pa]
P_SENSOR_READY = 34  # 1 once the pressure sensors' filters hold a sample
NAUX = 35

# --- command, zero-order hold over one control period --------------------------------------
C_SPEED = 0  # motor speed request [rad/s]
C_ENABLE = 1  # inverter enable (0/1)
C_TORQUE_LIMIT = 2  # torque limit [N*m]
C_I_LHP = 3  # LH_pist current set-point [A]
C_I_LHR = 4  # LH_rod current set-point [A]
C_DIFF_PIST = 5  # Diff_pist (0/1)
C_DIFF_ROD = 6  # Diff_rod (0/1)
C_FORCE = 7  # rig force set-point [N], + = pulling the rod out
C_VALID = 8  # 1 = a fresh inverter command arrived this period, 0 = none
C_VALID_VALVES = 9  # 1 = a fresh valve-driver command arrived this period
C_FAULT = 10  # injected device faults, a bit set of the FAULT_* below (0 = none)
NC = 11

# --- injectable device faults (bits of C_FAULT) ---------------------------------------------
FAULT_INVERTER = 1  # the inverter trips: torque off (the motor coasts), state 3
FAULT_LHP_OPEN = 2  # LH_pist coil open circuit: no current, the valve closes
FAULT_LHR_OPEN = 4  # LH_rod coil open circuit
FAULT_DP_OPEN = 8  # Diff_pist coil open circuit
FAULT_DR_OPEN = 16  # Diff_rod coil open circuit
FAULT_LP_LEAK = 32  # external leak of the low-pressure circuit (the accumulator drains)

# --- algebraic outputs (true values, no sensor model) ---------------------------------------
A_P_PIST = 0
A_P_ROD = 1
A_P_A = 2
A_P_B = 3
A_P_LP = 4
A_P_L1 = 5
A_P_L2 = 6
A_F_LC = 7  # load-cell force [N], + = rig pulls the rod out
A_ACC = 8  # acceleration [m/s^2]
A_Q_ACC = 9  # net flow into the accumulator [m^3/s]
A_T_PUMP = 10  # pump load torque (hydraulic + friction) [N*m]
A_Q_PUMP = 11  # geometric pump flow B -> A [m^3/s]
A_F_FRIC = 12  # cylinder friction force [N]
A_F_CYL = 13  # hydraulic force p_pist*A_pist - p_rod*A_ann [N]
NALG = 14

# --- powers [W] integrated to energies [J]; losses are >= 0 --------------------------------
P_SHAFT = 0  # motor shaft power into the pump (input)
P_PUMP_FRICTION = 1
P_PUMP_LEAKAGE = 2
P_LH_PIST = 3
P_LH_ROD = 4
P_CV_PIST = 5
P_CV_ROD = 6
P_DIFF_PIST = 7
P_DIFF_ROD = 8
P_CV_ACC_A = 9
P_CV_ACC_B = 10
P_RELIEF = 11
P_CYL_LEAKAGE = 12
P_CYL_FRICTION = 13
P_STOP = 14
P_RIG_FRICTION = 15
P_SERVOVALVE = 16
P_SUPPLY = 17  # rig supply hydraulic power (input)
P_LOAD = 18  # power the rig delivers into the EHA rod (F_lc * v)
P_MOTOR_LOSS = 19  # inverter + motor losses
P_ELEC = 20  # DC electrical power (input)
P_ACC = 21  # hydraulic power into the accumulator p_lp * q_acc
NPOW = 22

LOSS_SLOTS = (
    P_PUMP_FRICTION,
    P_PUMP_LEAKAGE,
    P_LH_PIST,
    P_LH_ROD,
    P_CV_PIST,
    P_CV_ROD,
    P_DIFF_PIST,
    P_DIFF_ROD,
    P_CV_ACC_A,
    P_CV_ACC_B,
    P_RELIEF,
    P_CYL_LEAKAGE,
    P_CYL_FRICTION,
    P_STOP,
    P_RIG_FRICTION,
    P_SERVOVALVE,
)

POWER_NAMES = (
    "shaft",
    "pump_friction",
    "pump_leakage",
    "lh_pist",
    "lh_rod",
    "cv_pist",
    "cv_rod",
    "diff_pist",
    "diff_rod",
    "cv_acc_a",
    "cv_acc_b",
    "relief",
    "cyl_leakage",
    "cyl_friction",
    "end_stop",
    "rig_friction",
    "servovalve",
    "supply",
    "load",
    "motor_loss",
    "electric",
    "accumulator",
)

# --- sensor outputs (what the sensor nodes and drives publish) -------------------------------
M_P_PIST = 0  # [Pa]
M_P_ROD = 1
M_P_A = 2
M_P_B = 3
M_P_ACC = 4
M_X = 5  # [m]
M_F_LC = 6  # [N]
M_SPEED = 7  # motor speed [rad/s]
M_TORQUE = 8  # motor torque [N*m]
M_U_DC = 9  # [V]
M_I_DC = 10  # [A]
M_I_LHP = 11  # actual LH coil currents [A]
M_I_LHR = 12
M_DIFF_PIST = 13  # Diff valve feedback (0/1, energised)
M_DIFF_ROD = 14
M_INV_STATE = 15  # 0 disabled, 1 enabled, 2 timeout stop, 3 fault
M_VALVE_FAULT = 16  # valve-driver fault bits: the FAULT_*_OPEN bits it detects
NM = 17

MEAS_NAMES = (
    "p_pist",
    "p_rod",
    "p_A",
    "p_B",
    "p_acc",
    "x",
    "f_lc",
    "speed",
    "torque",
    "u_dc",
    "i_dc",
    "i_lh_pist",
    "i_lh_rod",
    "diff_pist",
    "diff_rod",
    "inverter_state",
    "valve_fault",
)
