"""The task's reward and cost (lg_env/envs/task.py): the terminal bonus and penalty with their
weights, potential-based shaping (it telescopes), and the two parts of ``info["cost"]``."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import lg_env  # noqa: F401  (registers the environments)
from lg_env.envs import task
from lg_env.plant import layout

TIME_PENALTY, BONUS, PENALTY = 3.0, 2.5, 4.0          # none of them the default 1


class AlongTheMotion:
    """A fraction of the full current in the direction of motion (reversing when it stops);
    with ``meter`` it eases off near the window, which starts the nominal plant."""

    def __init__(self, amp: float = 1.0, meter: bool = False) -> None:
        self.amp, self.meter, self.last = amp, meter, 1.0

    def __call__(self, obs, info) -> np.ndarray:
        v = float(obs[1])
        if v != 0.0:
            self.last = math.copysign(1.0, v)
        amp = self.amp
        tp = abs(info["last_turning_point_mm"])
        if self.meter and tp > 25.0:
            amp = float(np.clip(0.4 + 0.1 * (34.75 - tp), 0.0, 1.0))
        return np.array([amp * self.last], np.float32)


def episode(env, policy, seed: int = 0, **reset_options):
    """(rewards, infos, terminated) of one episode."""
    obs, info = env.reset(seed=seed, options=reset_options or None)
    rewards, infos = [], [info]
    for _ in range(5000):
        obs, reward, terminated, truncated, info = env.step(policy(obs, info))
        rewards.append(reward)
        infos.append(info)
        if terminated or truncated:
            return rewards, infos, terminated
    raise AssertionError("episode did not end")


# --- terminal bonus and penalty -------------------------------------------------------------------
@pytest.mark.parametrize("ending, kwargs, policy", [
    ("success", {}, AlongTheMotion(meter=True)),
    ("over_compression", {}, AlongTheMotion()),
    ("head_strike", {"plant": {"head_gap": 1.5}}, AlongTheMotion()),       # head at 36.0 mm
    ("overcurrent_trip", {"drive": "voltage"}, lambda obs, info: np.array([1.0], np.float32)),
    ("truncation", {"time_limit_s": 0.05}, lambda obs, info: np.array([0.0], np.float32)),
])
def test_terminal_bonus_and_penalty_with_their_weights(ending, kwargs, policy):
    env = gym.make("FreePistonStart-v0", time_penalty=TIME_PENALTY, success_bonus=BONUS,
                   failure_penalty=PENALTY, **kwargs)
    rewards, infos, terminated = episode(env, policy)
    last = infos[-1]
    assert (last["is_success"], last["failure"]) == (
        ending == "success", ending if ending not in ("success", "truncation") else None)
    assert terminated == (ending != "truncation")
    dt = np.diff([i["sim_time_s"] for i in infos])
    task_r = [i["reward_task"] for i in infos[1:]]
    np.testing.assert_allclose(task_r[:-1], -TIME_PENALTY * dt[:-1], rtol=1e-12)
    terminal = {"success": BONUS, "truncation": 0.0}.get(ending, -PENALTY)
    assert task_r[-1] == pytest.approx(-TIME_PENALTY * dt[-1] + terminal, rel=1e-12)
    assert sum(task_r) == pytest.approx(-TIME_PENALTY * last["sim_time_s"] + terminal, rel=1e-12)
    assert rewards == pytest.approx(task_r, rel=1e-12)                    # no shaping by default


# --- potential-based shaping ------------------------------------------------------------------------
@pytest.mark.parametrize("gamma", [1.0, 0.99])
@pytest.mark.parametrize("ending, time_limit_s, amp", [
    ("over_compression", 2.0, 1.0),     # terminal: Phi(s_T) = 0
    ("truncation", 0.04, 0.5),          # not terminal: Phi(s_T) is the last state's potential
])
def test_shaping_telescopes_to_the_potential_difference(gamma, ending, time_limit_s, amp):
    """sum_t gamma^t F_t = w (gamma^T Phi(s_T) - Phi(s_0)) for F_t = w (gamma Phi(s_t+1) -
    Phi(s_t)), with Phi = 0 at a terminal state: the shaping adds nothing a policy could exploit
    (Ng, Harada & Russell 1999)."""
    weight = 2.0
    env = gym.make("FreePistonStart-v0", shaping=weight, shaping_gamma=gamma,
                   time_limit_s=time_limit_s)
    u = env.unwrapped
    phis = []
    policy = AlongTheMotion(amp)

    def record_and_act(obs, info):
        phis.append(task.potential(u.S, u.P, u.T))
        return policy(obs, info)

    rewards, infos, terminated = episode(env, record_and_act)
    assert infos[-1]["failure"] == (ending if ending != "truncation" else None)
    assert terminated == (ending != "truncation")
    phi_end = 0.0 if terminated else task.potential(u.S, u.P, u.T)
    shaping = [i["reward_shaping"] for i in infos[1:]]
    assert -1.1 < phis[0] < 0.0 and (terminated or phi_end != 0.0)
    n = len(shaping)
    discounted = sum(gamma**t * f for t, f in enumerate(shaping))
    assert discounted == pytest.approx(weight * (gamma**n * phi_end - phis[0]), rel=1e-9, abs=1e-12)
    for t in range(n - 1):                                   # and step by step
        assert shaping[t] == pytest.approx(weight * (gamma * phis[t + 1] - phis[t]), rel=1e-12)
    task_r = [i["reward_task"] for i in infos[1:]]
    assert rewards == pytest.approx([a + b for a, b in zip(task_r, shaping)], rel=1e-12)


# --- cost -----------------------------------------------------------------------------------------
def _cost(peak_current_a: float, outcome: int, current_limit_a: float = 34.0) -> float:
    S, P = np.zeros(layout.N_STATE), np.zeros(layout.N_PARAMS)
    P[layout.P_IMAX], S[layout.S_PEAK_I] = current_limit_a, peak_current_a
    M = np.zeros((task.N_INFO, 1))
    task.write_info(S, P, outcome, 0.0, 0.0, M, 0)
    return float(M[task.I_COST, 0])


def test_cost_counts_a_step_above_the_current_limit_and_an_over_compression():
    assert _cost(34.0, task.RUNNING) == 0.0                 # at the limit is within it
    assert _cost(34.0 * (1 + 1e-6), task.RUNNING) == 1.0
    assert _cost(12.0, task.OVER_COMPRESSION) == 1.0
    assert _cost(50.0, task.OVER_COMPRESSION) == 2.0
    for outcome in (task.SUCCESS, task.HEAD_STRIKE, task.OVERCURRENT_TRIP, task.TRUNCATED):
        assert _cost(12.0, outcome) == 0.0
        assert _cost(50.0, outcome) == 1.0
    assert _cost(50.0, task.RUNNING, current_limit_a=60.0) == 0.0       # the plant's own limit


def test_cost_flags_the_steps_where_diode_braking_exceeds_the_limit():
    """A 12 V bus, strong long-period cogging and a 0.1-ohm winding: released at rest from
    20 mm with no current asked for, the cogging throws the translator to about 1.5 m/s; the
    back-EMF exceeds the bus and the freewheeling diodes brake with more than 34 A, which no
    drive can limit. Each such step costs 1, and only those."""
    plant = {"bus_voltage": 12.0, "cogging_peak": 1000.0, "cogging_period": 69.0,
             "phase_resistance": 0.1, "phase_inductance": 0.5}
    env = gym.make("FreePistonStart-v0", plant=plant, time_limit_s=0.1)
    _, infos, _ = episode(env, lambda obs, info: np.array([0.0], np.float32), x0_mm=20.0)
    over = [i["peak_current_a"] > 34.0 * (1 + 1e-9) for i in infos[1:]]
    assert sum(over) >= 3
    assert [i["cost"] for i in infos[1:]] == [float(o) for o in over]
