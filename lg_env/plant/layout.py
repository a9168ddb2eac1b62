"""Array layouts shared by the Python side and the compiled (numba) core.

The core works on two flat float64 arrays, so that one environment and a batch of them (one row
each) run the same compiled code: ``P`` holds the plant parameters in SI plus constants derived
from them once; ``S`` holds the state. Integer indices below are compile-time constants for numba.
"""

from __future__ import annotations

import math
from typing import Mapping

import numpy as np

# --- parameters, in the order of configs/plant/paper.yaml -------------------------------------
PARAMETER_NAMES: tuple[str, ...] = (
    "bore", "tdc_amplitude", "clearance_length", "head_gap", "exhaust_port_from_bdc",
    "translator_mass", "polytropic_index", "flow_gamma", "ambient_pressure",
    "ambient_temperature", "gas_constant", "leak_area", "discharge_coefficient",
    "coulomb_friction", "static_friction_ratio", "viscous_friction", "cogging_peak",
    "cogging_period", "force_constant", "pole_pitch", "phase_resistance", "phase_inductance",
    "current_limit", "bus_voltage", "current_loop_time_constant", "substep",
)
(P_BORE, P_XTDC, P_CLEAR, P_HEADGAP, P_PORT_FROM_BDC, P_MASS, P_K, P_GAMMA, P_PA, P_TA, P_RGAS,
 P_LEAK, P_CD, P_COULOMB, P_STATIC_RATIO, P_VISC, P_COG, P_COG_PERIOD, P_FORCE_CONST, P_POLE,
 P_R, P_L, P_IMAX, P_VBUS, P_TAU_I, P_H) = range(len(PARAMETER_NAMES))

# --- derived constants (filled by pack_parameters) --------------------------------------------
P_AREA = 26          # piston area, m^2
P_RHO_A = 27         # ambient density, kg/m^3
P_CDA = 28           # Cd * leak area, m^2
P_PSI_CHOKED = 29    # choked orifice flow function
P_LOG_PR_CRIT = 30   # log of the critical pressure ratio
P_XPORT = 31         # cylinder 1 is closed for x > P_XPORT, cylinder 2 for x < -P_XPORT, m
P_XHEAD = 32         # |x| of head contact, m
P_BREAKAWAY = 33     # static (breakaway) friction force, N
P_MODE = 34          # drive mode (DRIVE_*), set by the environment
P_COMM = 35          # commutation (COMM_*), set by the environment
P_KPH = 36           # per-phase back-EMF constant K_ph = K_f / sqrt(3), V s/m (= N/A)
P_KP = 37            # current regulator's proportional gain L / tau_i, V/A
P_KI = 38            # current regulator's integral gain R / tau_i, V/(A s)
P_FF = 39            # 1: back-EMF (and R i*) feed-forward in the regulator, 0: plain PI
P_NSPLIT = 40        # RK4 steps per substep (>= 1): keeps h * (1/tau_i + R/L) <= STIFF_HL
P_PRESCRIBED = 41    # 1: prescribed constant speed (force-speed curves): no mechanics, no gas
N_PARAMS = 42

# Largest h * (fastest electrical rate) an RK4 step is allowed: RK4 is stable up to 2.78 and
# its amplification error at 0.5 is 4e-4 of the step's change (exact steady states either way).
STIFF_HL = 0.5

# The drive's energy balance (bus energy = motor work + copper loss + magnetic energy) is kept
# within ENERGY_TOL of the bus energy drawn so far (at least ENERGY_FLOOR_J, the spec's own
# floor) at the end of every substep: half the drive's 1e-3 spec, the other half a margin for
# substeps refined to the limit. A substep that misses it is redone with 2, 4, ...
# ENERGY_REFINE_MAX times the RK4 steps (RK4's miss falls 16x per halving of its step).
ENERGY_TOL = 5e-4
ENERGY_FLOOR_J = 1e-3
ENERGY_REFINE_MAX = 16

# Drive modes: what the command means.
DRIVE_CURRENT = 0    # command = phase-current set point, A (regulated, |i| <= current_limit)
DRIVE_VOLTAGE = 1    # command = bridge duty in [-1, 1]; overcurrent trip at current_limit
DRIVE_FORCE = 2      # command = force, N (ideal force source, no electrics: the paper's Fig. 13)
DRIVE_NAMES = {"current": DRIVE_CURRENT, "voltage": DRIVE_VOLTAGE, "force": DRIVE_FORCE}

# Rectangular commutation variants (paper sec. III-C).
COMM_SIX_STEP = 0    # 120-degree: two phases conduct
COMM_SQUARE = 1      # 180-degree square wave: three phases conduct (i, -i/2, -i/2)
COMM_NAMES = {"six_step": COMM_SIX_STEP, "square_wave": COMM_SQUARE}

# --- state --------------------------------------------------------------------------------------
S_X = 0            # translator position, m (0 = mid-stroke, +x toward cylinder 1's head)
S_V = 1            # velocity, m/s
S_M1 = 2           # trapped gas mass, cylinder 1 (+x side), kg
S_M2 = 3           # trapped gas mass, cylinder 2 (-x side), kg
S_I = 4            # current along the sector's set-point pattern, A (+ gives +x force; = i*
                   # in steady state): sum_j w_j i_j / sum_j w_j^2 (see commutation.py)
S_EBUS = 5         # energy drawn from the DC bus, J (cumulative)
S_I2 = 6           # integral of (i_a^2 + i_b^2 + i_c^2) dt, A^2 s (copper loss = R S_I2)
S_WFRIC = 7        # work done by friction, J (cumulative, <= 0)
S_T = 8            # simulated time, s
S_STUCK = 9        # 1 while stiction holds the translator
S_DIR = 10         # slip direction (+1/-1) while sliding
S_TRIPPED = 11     # 1 after an overcurrent trip (voltage drive)
S_HEAD = 12        # 1 after a head strike
S_TP_LAST = 13     # position of the last turning point, m
S_TP_PREV = 14     # position of the turning point before it, m
S_TP_COUNT = 15    # number of turning points so far
S_PEAK_I = 16      # peak phase current max_j |i_j| during the last advance() call, A
S_PEAK_P1 = 17     # peak cylinder-1 pressure during the last advance() call, Pa
S_PEAK_P2 = 18     # peak cylinder-2 pressure during the last advance() call, Pa
S_P1 = 19          # cylinder-1 pressure at the end of the last advance() call, Pa
S_P2 = 20          # cylinder-2 pressure at the end of the last advance() call, Pa
S_UNRESOLVED = 21  # substeps whose events could not all be resolved (diagnostic, should stay 0)
S_RK4 = 22         # RK4 steps in the last advance() call (cost diagnostic; 4 RHS evaluations each)
S_IA = 23          # phase currents of the wye winding, A (into the motor from the leg);
S_IB = 24          #   i_a + i_b + i_c = 0 (two independent states; the integrator keeps the
S_IC = 25          #   sum at zero exactly, RK4 preserves linear invariants)
S_Z = 26           # current regulator's integral term, V (along the set-point pattern)
S_SECTOR = 27      # commutation sector index (integer; changes at sector-boundary events)
S_OFF = 28         # six-step off leg: 0 floating (i = 0), -1 clamped to the lower rail by its
                   #   diode (i > 0), +1 clamped to the upper rail (i < 0)
S_WMOT = 29        # work done by the motor force on the translator, J (cumulative)
S_FRESH1 = 30      # 1 once cylinder 1 has trapped a charge at port closing since reset: the
S_FRESH2 = 31      #   gas left in a cylinder at rest is not a charge (see S_TP_LAST_FRESH)
S_TP_LAST_FRESH = 32  # 1 if the cylinder the last turning point compressed (x > 0: cylinder 1)
S_TP_PREV_FRESH = 33  #   held a charge trapped at port closing; the same for the one before
N_STATE = 34


def pack_parameters(si: Mapping[str, float]) -> np.ndarray:
    """SI parameter dict -> packed array with derived constants (drive/commutation default 0)."""
    P = np.zeros(N_PARAMS)
    for i, name in enumerate(PARAMETER_NAMES):
        P[i] = si[name]
    g = si["flow_gamma"]
    P[P_AREA] = math.pi / 4.0 * si["bore"] ** 2
    P[P_RHO_A] = si["ambient_pressure"] / (si["gas_constant"] * si["ambient_temperature"])
    P[P_CDA] = si["discharge_coefficient"] * si["leak_area"]
    P[P_PSI_CHOKED] = math.sqrt(g) * (2.0 / (g + 1.0)) ** ((g + 1.0) / (2.0 * (g - 1.0)))
    P[P_LOG_PR_CRIT] = g / (g - 1.0) * math.log(2.0 / (g + 1.0))
    P[P_XPORT] = si["exhaust_port_from_bdc"] - si["tdc_amplitude"]
    P[P_XHEAD] = si["tdc_amplitude"] + si["head_gap"]
    P[P_BREAKAWAY] = si["coulomb_friction"] * si["static_friction_ratio"]
    P[P_KPH] = si["force_constant"] / math.sqrt(3.0)
    tau, r, ind = si["current_loop_time_constant"], si["phase_resistance"], si["phase_inductance"]
    P[P_KP] = ind / tau
    P[P_KI] = r / tau
    P[P_FF] = 1.0
    P[P_NSPLIT] = max(1.0, math.ceil(si["substep"] * (1.0 / tau + r / ind) / STIFF_HL - 1e-9))
    return P
