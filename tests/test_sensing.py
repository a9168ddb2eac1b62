"""Realistic sensing (lg_env/envs/sensing.py): encoder quantisation, measurement delay, current
noise and offset, the "rig" observation; single and batched envs alike; the rig observer."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from freepistonstart.agents.catalogue import HAND_DESIGNED, DriveSettings, make_starter
from freepistonstart.agents.encoder_observer import RigObserver
from freepistonstart.agents.episode import play_episode
from lg_env.scenarios import RIG_SENSING

X_TDC, I_MAX = 34.5e-3, 34.0


def actions(n=120, seed=3):
    """Full current along a slow square wave: the translator swings and the current switches."""
    rng = np.random.default_rng(seed)
    return [np.array([1.0 if (k // 15) % 2 == 0 else -1.0], np.float32) * rng.uniform(0.5, 1.0)
            for k in range(n)]


def run(env, acts, seed=0):
    obs, info = env.reset(seed=seed)
    out, infos = [obs], [info]
    for a in acts:
        obs, _, te, tr, info = env.step(a)
        out.append(obs)
        infos.append(info)
        assert not (te or tr)
    return np.array(out), infos


def test_ideal_sensing_is_the_unchanged_fast_path():
    env = gym.make("FreePistonStart-v0").unwrapped
    assert env._sensors is None and env._obs is env._raw
    assert env.sensing == {"observation": "full", "encoder_resolution_um": 0.0,
                           "measurement_delay_periods": 0, "current_noise_a": 0.0,
                           "current_offset_a": 0.0}


def test_sensing_moves_no_plant_state():
    ideal, _ = run(gym.make("FreePistonStart-v0"), actions())
    _, infos = run(gym.make("FreePistonStart-v0", **RIG_SENSING), actions())
    _, infos0 = run(gym.make("FreePistonStart-v0"), actions())
    assert [i["position_mm"] for i in infos] == [i["position_mm"] for i in infos0]
    assert [i["current_a"] for i in infos] == [i["current_a"] for i in infos0]


@pytest.mark.parametrize("resolution_um", [1.0, 5.0, 10.0])
def test_encoder_quantisation_is_applied(resolution_um):
    obs, infos = run(gym.make("FreePistonStart-v0", observation="encoder",
                              encoder_resolution_um=resolution_um), actions())
    x_um = obs[:, 0].astype(np.float64) * X_TDC * 1e6
    steps = x_um / resolution_um
    assert np.abs(steps - np.round(steps)).max() < 1e-3 * 40 / resolution_um   # float32 obs
    true_um = np.array([i["position_mm"] for i in infos]) * 1e3
    err = x_um - true_um
    assert np.abs(err).max() <= 0.5 * resolution_um + 1e-2
    assert np.abs(err).max() > 0.2 * resolution_um          # really rounded, not passed on
    assert len(np.unique(np.round(steps))) > 50              # still a moving position


@pytest.mark.parametrize("delay", [1, 2])
@pytest.mark.parametrize("observation", ["full", "rig"])
def test_delay_is_exactly_k_periods(delay, observation):
    kw = {"observation": observation, "encoder_resolution_um": 5.0, "current_offset_a": 0.3}
    now, _ = run(gym.make("FreePistonStart-v0", **kw), actions())
    late, _ = run(gym.make("FreePistonStart-v0", measurement_delay_periods=delay, **kw),
                  actions())
    measured = slice(0, 6) if observation == "full" else slice(0, 2)
    np.testing.assert_array_equal(late[delay:, measured], now[:-delay, measured])
    for k in range(delay):                      # the reset's measurement fills the pipeline
        np.testing.assert_array_equal(late[k, measured], now[0, measured])
    if observation == "rig":                    # the last command is the controller's own
        np.testing.assert_array_equal(late[:, 2], now[:, 2])
        np.testing.assert_allclose(now[1:, 2], np.clip([a[0] for a in actions()], -1, 1))
        assert now[0, 2] == 0.0


def test_current_noise_and_offset_statistics():
    noise, offset = 0.5, 0.3
    env = gym.make("FreePistonStart-v0", observation="rig", current_noise_a=noise,
                   current_offset_a=offset)
    obs, infos = run(env, actions(n=1500), seed=1)
    err = obs[:, 1].astype(np.float64) * I_MAX - np.array([i["current_a"] for i in infos])
    n = len(err)
    assert abs(err.mean() - offset) < 4 * noise / np.sqrt(n)
    assert abs(err.std() - noise) < 0.06 * noise
    assert abs(np.corrcoef(err[:-1], err[1:])[0, 1]) < 0.1          # white
    # offset alone: exact, no noise, and no random numbers drawn
    env0 = gym.make("FreePistonStart-v0", observation="rig", current_offset_a=offset)
    obs0, infos0 = run(env0, actions(n=50))
    err0 = obs0[:, 1].astype(np.float64) * I_MAX - np.array([i["current_a"] for i in infos0])
    np.testing.assert_allclose(err0, offset, atol=2e-5)


def test_reset_seed_reproduces_the_noise_and_the_plant():
    env = gym.make("FreePistonStartRig-v0")
    a, _ = run(env, actions())
    b, _ = run(env, actions())
    c, _ = run(env, actions(), seed=1)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a[:, 1], c[:, 1])
    # the noise comes after the plant and start draws: same plant, same start as without it
    ideal = gym.make("FreePistonStartRandomized-v0")
    ideal.reset(seed=0)
    env.reset(seed=0)
    np.testing.assert_array_equal(env.unwrapped.P, ideal.unwrapped.P)
    np.testing.assert_array_equal(env.unwrapped.S, ideal.unwrapped.S)


def test_rig_observation_space_holds_position_current_and_last_command_only():
    env = gym.make("FreePistonStartRig-v0")
    space = env.observation_space
    assert space.shape == (3,) and space.dtype == np.float32
    assert space.low[2] == -1.0 and space.high[2] == 1.0
    obs, info = env.reset(seed=0)
    assert space.contains(obs)
    for a in actions(40):
        obs, _, _, _, info = env.step(a)
        assert space.contains(obs)
    # delayed by one period and quantised to 5 um: within 5 um + one period's travel
    assert abs(obs[0] * X_TDC * 1e3 - info["position_mm"]) < 0.0025 + abs(
        info["velocity_m_s"]) * 1e-3 * 1e3 + 0.5
    assert obs[2] == pytest.approx(float(a[0]))


def test_batched_env_matches_the_single_env_with_sensing():
    kw = dict(RIG_SENSING, measurement_delay_periods=2, time_limit_s=0.06)
    n = 3
    venv = gym.make_vec("FreePistonStartRandomized-v0", num_envs=n,
                        vectorization_mode="vector_entry_point", **kw)
    singles = [gym.make("FreePistonStartRandomized-v0", **kw) for _ in range(n)]
    vobs, _ = venv.reset(seed=5)
    sobs = [e.reset(seed=5 + i)[0] for i, e in enumerate(singles)]
    np.testing.assert_array_equal(vobs, np.array(sobs))
    rng = np.random.default_rng(0)
    done = [False] * n
    for _ in range(150):                       # past the 60-step limit: autoreset included
        a = rng.uniform(-1, 1, (n, 1)).astype(np.float32)
        vobs, vr, vte, vtr, _ = venv.step(a)
        for i, e in enumerate(singles):
            if done[i]:                        # NEXT_STEP: this step resets sub-env i
                o, _ = e.reset()
                done[i] = False
            else:
                o, r, te, tr, _ = e.step(a[i])
                assert r == vr[i] and te == vte[i] and tr == vtr[i]
                done[i] = te or tr
            np.testing.assert_array_equal(vobs[i], o)


@pytest.mark.parametrize("kwargs, field", [
    ({"encoder_resolution_um": -1.0}, "encoder_resolution_um"),
    ({"encoder_resolution_um": 500.0}, r"encoder_resolution_um.*\[0.0, 100.0\] um"),
    ({"encoder_resolution_um": "fine"}, "encoder_resolution_um"),
    ({"measurement_delay_periods": 3}, r"measurement_delay_periods.*\[0, 2\]"),
    ({"measurement_delay_periods": 1.5}, "measurement_delay_periods"),
    ({"measurement_delay_periods": True}, "measurement_delay_periods"),
    ({"current_noise_a": -0.1}, r"current_noise_a.*\[0.0, 10.0\] A"),
    ({"current_noise_a": float("nan")}, "current_noise_a"),
    ({"current_offset_a": 20.0}, r"current_offset_a.*\[-10.0, 10.0\] A"),
    ({"observation": "camera"}, "observation"),
])
def test_invalid_sensing_is_rejected_naming_the_field(kwargs, field):
    with pytest.raises(ValueError, match=field):
        gym.make("FreePistonStart-v0", **kwargs)
    with pytest.raises(ValueError, match=field):
        gym.make_vec("FreePistonStart-v0", num_envs=2, vectorization_mode="vector_entry_point",
                     **kwargs)


def test_hand_designed_starters_run_on_the_rig_observation():
    env = gym.make("FreePistonStartRig-v0")
    u = env.unwrapped
    drive = DriveSettings(u.commutation, u.control_period_s, (34.0, 35.5), "rig", 1)
    for name in HAND_DESIGNED:
        agent = make_starter(name, u.base_config, drive)
        assert agent.name == name
        obs, info = env.reset(seed=0)
        agent.reset()
        for _ in range(30):
            obs, *_ = env.step(agent.act(obs, info))
    es = make_starter("energy_shaping", u.base_config, drive)
    assert isinstance(es, RigObserver) and es.delay == 1
    # energy shaping through the rig observer starts the nominal plant with rig sensing
    env = gym.make("FreePistonStart-v0", **RIG_SENSING)
    for seed in range(3):
        info = play_episode(env, es, seed)
        assert info["is_success"], (seed, info["failure"])
