"""The info and observation layouts (lg_env/envs/fields.py): every consumer agrees with the one
declaration, and every value is the state quantity its key names."""

import math

import gymnasium as gym
import numpy as np
import pytest

import lg_env  # noqa: F401
from lg_env.envs import fields
from lg_env.plant import layout


def _run(env, steps=40, amp=0.8):
    obs, info = env.reset(seed=3)
    for _ in range(steps):
        a = np.array([amp * (1.0 if info["velocity_m_s"] >= 0 else -1.0)], dtype=np.float32)
        obs, _, term, trunc, info = env.step(a)
        if term or trunc:
            break
    return obs, info


def test_single_env_info_is_the_declared_layout():
    env = gym.make("FreePistonStart-v0")
    _, info = _run(env)
    assert tuple(info) == fields.INFO_KEYS
    S = env.unwrapped.S
    # each key holds the quantity it names (a field moved in fields.py moves with its name)
    assert info["sim_time_s"] == S[layout.S_T]
    assert info["position_mm"] == S[layout.S_X] * 1e3
    assert info["velocity_m_s"] == S[layout.S_V]
    assert info["current_a"] == S[layout.S_I]
    assert info["peak_current_a"] == S[layout.S_PEAK_I]
    assert info["pressure_bar"] == (S[layout.S_P1] * 1e-5, S[layout.S_P2] * 1e-5)
    assert info["peak_pressure_bar"] == max(S[layout.S_PEAK_P1], S[layout.S_PEAK_P2]) * 1e-5
    assert info["turning_points"] == int(S[layout.S_TP_COUNT]) and info["turning_points"] > 0
    assert info["last_turning_point_mm"] == S[layout.S_TP_LAST] * 1e3
    assert info["bus_energy_j"] == S[layout.S_EBUS]
    assert info["rms_current_a"] == pytest.approx(math.sqrt(S[layout.S_I2] / (3.0 * S[layout.S_T])),
                                                  rel=1e-15)
    # the RMS of three phases carrying at most 0.8 x 34 A each
    assert 0.0 < info["rms_current_a"] <= 0.8 * 34.0 * (1 + 1e-9)


def test_reset_info_rms_is_zero():
    _, info = gym.make("FreePistonStart-v0").reset(seed=0)
    assert info["rms_current_a"] == 0.0 and info["sim_time_s"] == 0.0


def test_batched_info_has_the_declared_keys_and_shapes():
    from lg_env.envs.vector import FreePistonStartVectorEnv
    venv = FreePistonStartVectorEnv(num_envs=3)
    _, info = venv.reset(seed=0)
    assert tuple(k for k in info if not k.startswith("_")) == fields.INFO_KEYS
    for f in fields.INFO_FIELDS:
        assert info[f.key].shape == ((3,) if f.width == 1 else (3, f.width))
        assert info[f.key].dtype == (np.int64 if f.integer else np.float64)


def test_rows_cover_the_matrix_once():
    rows = sorted(r + k for f in fields.INFO_FIELDS for r in [fields.INFO_ROW[f.key]]
                  for k in range(f.width))
    assert rows == list(range(fields.N_INFO))
    assert len(set(fields.INFO_KEYS)) == len(fields.INFO_KEYS)


@pytest.mark.parametrize("observation", ["full", "encoder", "rig"])
def test_observation_space_is_the_declared_layout(observation):
    env = gym.make("FreePistonStart-v0", observation=observation)
    assert env.observation_space.shape == (fields.obs_size(observation),)
    obs, info = _run(env)
    si = env.unwrapped.config.si
    values = fields.decode(observation, obs, si)
    assert values["position"] == pytest.approx(info["position_mm"] * 1e-3, rel=1e-6)
    if observation != "encoder":
        assert values["current"] == pytest.approx(info["current_a"], rel=1e-5, abs=1e-5)
    if observation == "full":
        assert values["velocity"] == pytest.approx(info["velocity_m_s"], rel=1e-6)
        assert (values["p1"], values["p2"]) == pytest.approx(
            tuple(p * 1e5 for p in info["pressure_bar"]), rel=1e-6)
        assert values["last_turning_point"] == pytest.approx(
            info["last_turning_point_mm"] * 1e-3, rel=1e-6)
        np.testing.assert_array_equal(fields.encode(observation, values, si), obs)


def test_decode_names_the_observation_it_needs():
    with pytest.raises(ValueError, match="observation='full'"):
        fields.decode("full", np.zeros(3), {"tdc_amplitude": 1.0, "current_limit": 1.0})


def test_the_environment_page_lists_the_declared_info_keys_in_order():
    import re
    from pathlib import Path
    page = Path(__file__).resolve().parents[1] / "docs" / "envs" / "FreePistonStart-v0.md"
    text = page.read_text()
    block = text[text.index("## Info"):]
    block = block[:block.index("\n## ", 1)] if "\n## " in block[1:] else block
    listed = re.findall(r"^\| `([a-z_0-9]+)` \|", block, flags=re.M)
    assert tuple(listed) == fields.INFO_KEYS
