"""Pack a :class:`~hil.plant.params.RigParams` into the flat array the compiled core reads."""

from __future__ import annotations

import math

import numpy as np

from firmware_model import slots as L
from hil.plant.params import RigParams

_NAMES = """
AP AA STROKE V0 MPIST CYL_LEAK KSTOP CSTOP
FCP FCN FS VS FV VEPS
DISP PLI PLE TC TV TP VPORT
J KP KI TTAU TPEAK PMAX WMAX LCU LW LIDLE UDC TIMEOUT
KLH ICR IFULL IMAX TLH TCOIL LHLEAK
KD TSW DLEAK
KCV CVCR CVFULL KPCV PCVCR PCVFULL
RVSET RVG
VGAS P0 NGAS VLINE
B AIR NAIR PREF PVAP PCAV DPLAM
MRIG ALP ALA LSTROKE VL0 FCL FVL PS PT KSV WSV ZSV KSVL
FKP FKI FKD FTAU FFF
SPR SPN SPQ SXR SXN SXQ SFR SFN SFQ SWQ STQ
NSUB NSLOT NTOL NMAX MODE JREUSE
F0 HC1 HC2 VDEAD WLAG COMP SPB
""".split()

#: name -> index into the packed parameter array
IDX: dict[str, int] = {n: i for i, n in enumerate(_NAMES)}
SCALE0 = len(_NAMES)  # Newton scales for each implicit state follow
ISCALE0 = SCALE0 + L.NY  # then their reciprocals (the Newton norm multiplies)
NP = ISCALE0 + L.NY

# compile-time constants for the core (checked against _NAMES below)
K_AP = 0
K_AA = 1
K_STROKE = 2
K_V0 = 3
K_MPIST = 4
K_CYL_LEAK = 5
K_KSTOP = 6
K_CSTOP = 7
K_FCP = 8
K_FCN = 9
K_FS = 10
K_VS = 11
K_FV = 12
K_VEPS = 13
K_DISP = 14
K_PLI = 15
K_PLE = 16
K_TC = 17
K_TV = 18
K_TP = 19
K_VPORT = 20
K_J = 21
K_KP = 22
K_KI = 23
K_TTAU = 24
K_TPEAK = 25
K_PMAX = 26
K_WMAX = 27
K_LCU = 28
K_LW = 29
K_LIDLE = 30
K_UDC = 31
K_TIMEOUT = 32
K_KLH = 33
K_ICR = 34
K_IFULL = 35
K_IMAX = 36
K_TLH = 37
K_TCOIL = 38
K_LHLEAK = 39
K_KD = 40
K_TSW = 41
K_DLEAK = 42
K_KCV = 43
K_CVCR = 44
K_CVFULL = 45
K_KPCV = 46
K_PCVCR = 47
K_PCVFULL = 48
K_RVSET = 49
K_RVG = 50
K_VGAS = 51
K_P0 = 52
K_NGAS = 53
K_VLINE = 54
K_B = 55
K_AIR = 56
K_NAIR = 57
K_PREF = 58
K_PVAP = 59
K_PCAV = 60
K_DPLAM = 61
K_MRIG = 62
K_ALP = 63
K_ALA = 64
K_LSTROKE = 65
K_VL0 = 66
K_FCL = 67
K_FVL = 68
K_PS = 69
K_PT = 70
K_KSV = 71
K_WSV = 72
K_ZSV = 73
K_KSVL = 74
K_FKP = 75
K_FKI = 76
K_FKD = 77
K_FTAU = 78
K_FFF = 79
K_SPR = 80
K_SPN = 81
K_SPQ = 82
K_SXR = 83
K_SXN = 84
K_SXQ = 85
K_SFR = 86
K_SFN = 87
K_SFQ = 88
K_SWQ = 89
K_STQ = 90
K_NSUB = 91
K_NSLOT = 92
K_NTOL = 93
K_NMAX = 94
K_MODE = 95
K_JREUSE = 96
K_F0 = 97
K_HC1 = 98
K_HC2 = 99
K_VDEAD = 100
K_WLAG = 101
K_COMP = 102
K_SPB = 103

assert all(globals()[f"K_{n}"] == i for n, i in IDX.items())


MODE_RIG = 0.0
MODE_REPLAY = 1.0
MODE_DRIVES = 2.0

RPM = 2.0 * math.pi / 60.0  # [rad/s] per rpm


def _cylinder(rig: RigParams) -> dict[str, float]:
    """The EHA cylinder and its seal friction."""
    c, fr = rig.cylinder, rig.friction
    return {
        "AP": c.area_piston,
        "AA": c.area_annulus,
        "STROKE": c.stroke,
        "V0": c.dead_volume,
        "MPIST": c.piston_mass,
        "CYL_LEAK": c.leakage,
        "KSTOP": c.stop_stiffness,
        "CSTOP": c.stop_damping,
        "F0": c.force_offset,
        "HC1": c.hose_c1,
        "HC2": c.hose_c2,
        "FCP": fr.coulomb_pos,
        "FCN": fr.coulomb_neg,
        "FS": fr.stribeck,
        "VS": fr.stribeck_velocity,
        "FV": fr.viscous,
        "VEPS": fr.smoothing_velocity,
    }


def _drive(rig: RigParams) -> dict[str, float]:
    """The pump (displacement per radian) and the inverter with its motor."""
    pu, inv = rig.pump, rig.inverter
    return {
        "DISP": pu.displacement / (2.0 * math.pi),
        "PLI": pu.leakage,
        "PLE": pu.leakage_external,
        "TC": pu.friction_torque,
        "TV": pu.viscous_torque,
        "TP": pu.pressure_torque,
        "VPORT": pu.port_volume,
        "J": inv.inertia,
        "KP": inv.speed_kp,
        "KI": inv.speed_ki,
        "TTAU": inv.torque_time_constant,
        "TPEAK": inv.peak_torque,
        "PMAX": inv.power_limit,
        "WMAX": min(inv.max_speed, pu.max_speed) * RPM,
        "LCU": inv.loss_copper,
        "LW": inv.loss_speed,
        "LIDLE": inv.loss_idle,
        "UDC": inv.dc_voltage,
        "TIMEOUT": inv.command_timeout,
        "WLAG": inv.speed_lag,
    }


def _valves(rig: RigParams) -> dict[str, float]:
    """Load-holding, differential, check and pump-inlet check valves, relief valves."""
    lh, dv, cv, pcv = rig.lh_valve, rig.diff_valve, rig.check_valve, rig.pump_check_valve
    return {
        "KLH": lh.k_flow,
        "ICR": lh.current_crack,
        "IFULL": lh.current_full,
        "IMAX": lh.current_max,
        "TLH": lh.time_constant,
        "TCOIL": lh.coil_time_constant,
        "LHLEAK": lh.leakage,
        "VDEAD": lh.dead_time,
        "KD": dv.k_flow,
        "TSW": dv.switch_time,
        "DLEAK": dv.leakage,
        "KCV": cv.k_flow,
        "CVCR": cv.cracking,
        "CVFULL": cv.full_open_dp,
        "KPCV": pcv.k_flow,
        "PCVCR": pcv.cracking,
        "PCVFULL": pcv.full_open_dp,
        "RVSET": rig.relief.setting,
        "RVG": rig.relief.gradient,
    }


def _oil(rig: RigParams) -> dict[str, float]:
    """The oil and the accumulator (precharge at the oil temperature)."""
    acc, oil = rig.accumulator, rig.oil
    return {
        "VGAS": acc.gas_volume,
        "P0": rig.gas_precharge,
        "NGAS": acc.polytropic,
        "VLINE": acc.line_volume,
        "B": oil.bulk_modulus,
        "AIR": oil.air_fraction,
        "NAIR": oil.air_polytropic,
        "PREF": oil.reference_pressure,
        "PVAP": oil.vapour_pressure,
        "PCAV": oil.cavitation_pressure,
        "DPLAM": oil.laminar_dp,
    }


def _load_rig(rig: RigParams) -> dict[str, float]:
    """The HiL load rig: crossbeam, load cylinders, servovalve, force controller."""
    r = rig.rig
    return {
        "MRIG": r.moving_mass,
        "ALP": r.area_piston,
        "ALA": r.area_annulus,
        "LSTROKE": r.load_stroke,
        "VL0": r.load_dead_volume,
        "FCL": r.load_coulomb,
        "FVL": r.load_viscous,
        "PS": r.supply_pressure,
        "PT": r.tank_pressure,
        "KSV": r.sv_k,
        "WSV": 2.0 * math.pi * r.sv_frequency,
        "ZSV": r.sv_damping,
        "KSVL": r.sv_leakage,
        "FKP": r.fc_kp,
        "FKI": r.fc_ki,
        "FKD": r.fc_kd,
        "FTAU": r.fc_derivative_tau,
        "FFF": r.fc_feedforward,
        "COMP": r.compliance,
    }


def _sensors(rig: RigParams) -> dict[str, float]:
    """Ranges, noise and resolutions of the sensor nodes and the drives' feedback."""
    s = rig.sensors
    return {
        "SPR": s.pressure_range,
        "SPN": s.pressure_noise,
        "SPQ": s.pressure_resolution,
        "SXR": s.position_range,
        "SXN": s.position_noise,
        "SXQ": s.position_resolution,
        "SFR": s.force_range,
        "SFN": s.force_noise,
        "SFQ": s.force_resolution,
        "SWQ": s.speed_resolution * RPM,
        "STQ": s.torque_resolution,
        "SPB": s.pressure_bandwidth,
    }


def _solver(rig: RigParams, mode: float) -> dict[str, float]:
    """Substeps, device slots, Newton settings and the plant's mode."""
    so = rig.solver
    return {
        "NSUB": float(so.substeps),
        "NSLOT": float(so.device_slots),
        "NTOL": so.newton_tol,
        "NMAX": float(so.newton_max_iter),
        "MODE": float(mode),
        "JREUSE": so.jacobian_reuse,
    }


def _newton_scales(rig: RigParams, sc: np.ndarray) -> None:
    """Newton scales of the implicit states into ``sc``: 10 Pa of pressure in each volume,
    10 nm, 0.1 um/s, 1e-4 rad/s; the servovalve spool 1e-7 and 1e-4 /s."""
    c, pu, acc, r = rig.cylinder, rig.pump, rig.accumulator, rig.rig
    b = rig.oil.bulk_modulus
    sc[L.X] = 1e-8
    sc[L.V] = 1e-7
    sc[L.OIL_PIST] = c.dead_volume * 10.0 / b
    sc[L.OIL_ROD] = c.dead_volume * 10.0 / b
    sc[L.OIL_A] = pu.port_volume * 10.0 / b
    sc[L.OIL_B] = pu.port_volume * 10.0 / b
    sc[L.OIL_LP] = acc.gas_volume * 10.0 / (acc.polytropic * rig.gas_precharge)
    sc[L.OMEGA] = 1e-4
    sc[L.OIL_L1] = r.load_dead_volume * 10.0 / b
    sc[L.OIL_L2] = r.load_dead_volume * 10.0 / b
    sc[L.XSV] = 1e-7
    sc[L.VSV] = 1e-4


def pack(rig: RigParams, mode: float = MODE_RIG) -> np.ndarray:
    """The flat parameter array for the compiled core (SI units).

    ``mode``: MODE_RIG simulates drives and the load rig; MODE_REPLAY takes the
    motor speed, valve currents and load-cell force as prescribed inputs; MODE_DRIVES
    simulates the drives from their commands and takes the load-cell force as input.
    """
    values = {**_cylinder(rig), **_drive(rig), **_valves(rig), **_oil(rig), **_load_rig(rig),
              **_sensors(rig), **_solver(rig, mode)}
    missing = set(_NAMES) - set(values)
    if missing:  # pragma: no cover - a programming error
        raise RuntimeError(f"pack: no value for {sorted(missing)}")
    arr = np.zeros(NP)
    for name, v in values.items():
        arr[IDX[name]] = v
    _newton_scales(rig, arr[SCALE0:ISCALE0])
    arr[ISCALE0:] = 1.0 / arr[SCALE0:ISCALE0]
    return arr
