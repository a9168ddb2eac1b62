"""FreePistonStartShaped-v0, the training variant: FreePistonStart-v0's physics and success rule
with the potential-based energy shaping and the 0.6 s limit that train.py trains with."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import lg_env
from lg_env import scenarios
from lg_env.envs import TRAINING_VARIANTS, task
from lg_env.envs.fields import INFO_FIELDS
from freepistonstart.agents.training import load_config
from lg_env.config import configs_dir

SHAPED, NOMINAL = "FreePistonStartShaped-v0", "FreePistonStart-v0"
STEPS = 400                      # inside both limits, long enough for the energy to move


def test_registered_with_train_pys_shaping_and_limit():
    assert SHAPED in lg_env.ENV_IDS
    variant = TRAINING_VARIANTS[SHAPED]
    assert variant.report_on == NOMINAL
    assert gym.spec(SHAPED).kwargs == dict(variant.env_kwargs)
    # what configs/train/ppo.yaml (train.py's default) trains with
    assert dict(variant.env_kwargs) == load_config(configs_dir() / "train" / "ppo.yaml", {})["env_kwargs"]
    # a training variant is no scenario: nothing is reported on it
    assert SHAPED not in {sc.env_id for sc in scenarios.SCENARIOS.values()}
    u = gym.make(SHAPED).unwrapped
    assert (u.task.shaping, u.task.shaping_gamma, u.time_limit_s) == (1.0, 1.0, 0.6)


def _pumping_actions(n: int) -> np.ndarray:
    """A sequence that moves the translator: +-1 half periods of 10 steps with noise."""
    rng = np.random.default_rng(3)
    square = np.where((np.arange(n) // 10) % 2 == 0, 1.0, -1.0)
    return np.clip(square + rng.normal(0.0, 0.3, n), -1.0, 1.0)


def _run(env_id: str, seed: int, actions: np.ndarray):
    env = gym.make(env_id)
    obs, info = env.reset(seed=seed)
    u = env.unwrapped
    observations, infos, rewards, potentials = [obs], [info], [], [task.potential(u.S, u.P, u.T)]
    for a in actions:
        obs, r, terminated, truncated, info = env.step(np.array([a], dtype=np.float32))
        observations.append(obs), infos.append(info), rewards.append(r)
        potentials.append(task.potential(u.S, u.P, u.T))
        if terminated or truncated:
            break
    return np.array(observations), infos, np.array(rewards), np.array(potentials)


@pytest.mark.parametrize("seed", [0, 7])
def test_same_trajectory_and_reward_differs_only_by_the_shaping_term(seed):
    actions = _pumping_actions(STEPS)
    obs_s, info_s, r_s, phi = _run(SHAPED, seed, actions)
    obs_n, info_n, r_n, _ = _run(NOMINAL, seed, actions)
    assert len(r_s) == len(r_n) == STEPS
    # the same plant, start and trajectory, bit for bit
    np.testing.assert_array_equal(obs_s, obs_n)
    for a, b in zip(info_s, info_n):
        for f in INFO_FIELDS:
            if f.key != "reward_shaping":
                assert a[f.key] == b[f.key], f.key
    # the task part is v0's reward; the rest is w (gamma_s Phi(s') - Phi(s)), w = gamma_s = 1
    np.testing.assert_array_equal([i["reward_task"] for i in info_s[1:]], r_n)
    shaping = r_s - r_n
    np.testing.assert_allclose(shaping, np.diff(phi), rtol=0, atol=1e-12)
    assert np.ptp(shaping) > 1e-3                 # the term is there, and moves
    # potential-based: the sum telescopes to Phi(end) - Phi(start)
    assert shaping.sum() == pytest.approx(phi[-1] - phi[0], abs=1e-9)


def test_truncated_at_0_6_s_where_v0_goes_on():
    idle = np.zeros(700)
    _, info_s, r_s, _ = _run(SHAPED, 0, idle)
    assert len(r_s) == 600
    assert info_s[-1]["sim_time_s"] == pytest.approx(0.6, abs=1e-9)
    env = gym.make(SHAPED)
    env.reset(seed=0)
    for k in range(600):
        _, _, terminated, truncated, _ = env.step(np.zeros(1, dtype=np.float32))
        assert not terminated
        assert truncated == (k == 599)
    _, _, r_n, _ = _run(NOMINAL, 0, idle)
    assert len(r_n) == 700                        # v0's limit is 2 s
