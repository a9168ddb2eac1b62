"""Checks of the drive shared by its tests and the studies of its energy balance and trip.

The energy balance (bus energy = motor work + copper loss + magnetic energy), the command rules
the balance is checked under, the parameter sets where it once missed, and the peak phase
current under random actions. tests/test_drive.py and tests/test_env.py assert on them;
``python -m research.energy_balance_control``, ``research.energy_balance_regimes``,
``research.clip_jump_trace`` and ``research.trip_overshoot`` measure with the same definitions,
so a study's number and a test's bound are about the same quantity.
"""

from __future__ import annotations

from typing import Callable

import gymnasium as gym
import numpy as np

from lg_env.plant import layout
from lg_env.plant.model import Plant

CURRENT_RATING_A = 34.0          # the shipped plant's phase current limit
COMMAND_KINDS = ("bang_bang", "random", "random_with_motion")

# Parameter sets that missed the property test's energy balance with the fixed split rule alone
# (P_NSPLIT RK4 steps per substep; docs/guide/limitations.md): RK4's truncation error at
# h (1/tau_i + R/L) near STIFF_HL, converging as h^4. The first is the corner the property test
# drew (500 us substep, h lambda = 0.5: 1.01e-3); the second is at the shipped 200 us substep
# (square wave, h lambda = 0.44, 0.04 ohm, a 2.3 J net bus energy: 4.1e-2), found by
# ``python -m research.energy_balance_search`` ("log_boundary", values rounded). The integrator
# redoes a substep that misses the balance with more steps (substep()), so both pass.
MISSES_ENERGY_BALANCE: dict[str, tuple[str, dict[str, float]]] = {
    "coarsest_corner": ("six_step", dict(
        phase_inductance=12.0, phase_resistance=9.0, current_loop_time_constant=4.0,
        bus_voltage=12.0, force_constant=42.0, pole_pitch=5.0, current_limit=1.0,
        substep=500.0, translator_mass=1.0, coulomb_friction=0.0)),
    "shipped_substep": ("square_wave", dict(
        phase_inductance=0.973, phase_resistance=0.0404, current_loop_time_constant=0.468,
        bus_voltage=105.0, force_constant=13.4, pole_pitch=15.3, current_limit=76.6,
        substep=200.0, translator_mass=3.51, coulomb_friction=301.0)),
}

# A bang-bang start at 200 us whose two switched legs both clip during commutation intervals
# (``python -m research.energy_balance_search`` "boundary"; values rounded). Where both legs
# clip, a law whose leg voltages jump inside an RK4 step loses RK4's order (a miss of 3.3e-3
# converging as h^2); the blended law converges at fourth order here (tests/test_drive.py).
BOTH_LEGS_CLIP: dict[str, float] = dict(
    phase_inductance=32.2, phase_resistance=0.298, current_loop_time_constant=0.404,
    bus_voltage=589.0, force_constant=56.2, pole_pitch=29.5, current_limit=13.4, substep=200.0,
    translator_mass=19.5, coulomb_friction=278.0)


def command_rule(kind: str, rng: np.random.Generator | None,
                 amplitude_a: float = CURRENT_RATING_A) -> Callable[[Plant], float]:
    """A (plant -> current command, A) rule: ``bang_bang`` pushes with the motion at full
    amplitude (reversing at each turning point), ``random`` draws a uniform set point each call
    (as pre-sampled actions and PPO's exploration send), ``random_with_motion`` a random
    amplitude with the motion. ``rng`` may be None for ``bang_bang`` only."""
    if kind not in COMMAND_KINDS:
        raise ValueError(f"kind must be one of {', '.join(COMMAND_KINDS)}, got {kind!r}")
    if kind != "bang_bang" and rng is None:
        raise ValueError(f"kind {kind!r} draws its commands: give it an rng")
    state = {"d": 1.0, "moved": False}

    def rule(plant: Plant) -> float:
        v = plant.velocity_m_s
        if v != 0.0:
            state["d"], state["moved"] = float(np.sign(v)), True
        elif state["moved"]:
            state["d"] = -state["d"]
        if kind == "bang_bang":
            return amplitude_a * state["d"]
        if kind == "random":
            return rng.uniform(-amplitude_a, amplitude_a)
        return state["d"] * rng.uniform(0.5, 1.0) * amplitude_a    # random, mostly with the motion
    return rule


def energy_residual(plant: Plant, e_mag0: float = 0.0) -> tuple[float, float]:
    """(bus energy - (motor work + copper loss + magnetic energy change), bus energy), J."""
    S, P = plant.S, plant.P
    magnetic = 0.5 * P[layout.P_L] * (S[layout.S_IA] ** 2 + S[layout.S_IB] ** 2
                                      + S[layout.S_IC] ** 2)
    rhs = S[layout.S_WMOT] + P[layout.P_R] * S[layout.S_I2] + magnetic - e_mag0
    return S[layout.S_EBUS] - rhs, S[layout.S_EBUS]


def peak_current_under_random_actions(env: gym.Env, action_seed: int, steps: int = 500) -> float:
    """The largest phase current (A) over ``steps`` random actions from reset seed 1, the action
    space seeded with ``action_seed`` (unseeded, every run would differ); resets on an end."""
    env.reset(seed=1)
    env.action_space.seed(action_seed)
    peak = 0.0
    for _ in range(steps):
        _, _, te, tr, info = env.step(env.action_space.sample())
        peak = max(peak, info["peak_current_a"])
        if te or tr:
            env.reset()
    return peak
