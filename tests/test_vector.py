"""The batched FreePistonStart env: every sub-env must follow the single env's trajectory.

The reference is Gymnasium's SyncVectorEnv over gym.make'd single environments (a Python loop over
the single env, with Gymnasium's seeding and autoreset rules), plus one hand-written loop.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

import lg_env  # noqa: F401  (registers the environments)
from lg_env.envs.vector import FreePistonStartVectorEnv
from lg_env.plant import layout

RTOL = 1e-9
N_ENVS = 5
N_STEPS = 300
# Short time limits so that every run crosses several truncations and terminations.
VARIANTS = {
    "nominal": ("FreePistonStart-v0", {"time_limit_s": 0.1}),
    "randomized": ("FreePistonStartRandomized-v0", {"time_limit_s": 0.1}),
    "square_wave": ("FreePistonStartSquareWave-v0", {"time_limit_s": 0.1}),
    "60V": ("FreePistonStart60V-v0", {"time_limit_s": 0.1}),
    "force": ("FreePistonStart-v0", {"drive": "force", "time_limit_s": 0.1}),
    "encoder": ("FreePistonStart-v0", {"observation": "encoder", "time_limit_s": 0.1}),
    "voltage": ("FreePistonStart-v0", {"drive": "voltage", "time_limit_s": 0.1}),
    "discrete": ("FreePistonStart-v0", {"action_type": "discrete", "time_limit_s": 0.1}),
    "shaped": ("FreePistonStart-v0", {"shaping": 1.0, "shaping_gamma": 0.99,
                                      "time_limit_s": 0.07, "control_period_ms": 2.0}),
}


def policy(rng: np.random.Generator, velocity: np.ndarray, discrete: bool) -> np.ndarray:
    """Even sub-envs: bang-bang on the velocity sign (ends episodes early); odd: random."""
    d = np.where(velocity >= 0.0, 1.0, -1.0)
    d[1::2] = rng.uniform(-1.2, 1.2, size=d[1::2].shape)   # also exercises the clipping
    if discrete:
        return np.rint(np.clip(d, -1, 1) + 1).astype(np.int64)
    return d.astype(np.float32).reshape(-1, 1)


def assert_close(a, b, what: str) -> None:
    a, b = np.asarray(a), np.asarray(b)
    if a.dtype == object or b.dtype == object or a.dtype == bool:
        assert a.tolist() == b.tolist(), what
    else:
        np.testing.assert_allclose(a, b, rtol=RTOL, atol=0.0, err_msg=what)


def assert_infos_equal(ours: dict, ref: dict, what: str) -> None:
    """Gymnasium vector infos: same keys, same masks, same values where the mask is set."""
    assert set(ours) == set(ref), f"{what}: keys differ {set(ours) ^ set(ref)}"
    for key, value in ref.items():
        if key.startswith("_"):
            np.testing.assert_array_equal(ours[key], value, err_msg=f"{what}: mask {key}")
            continue
        mask = ref["_" + key]
        if isinstance(value, dict):
            assert_infos_equal(ours[key], value, f"{what}/{key}")
        elif key in ("pressure_bar", "final_obs"):
            for i in np.flatnonzero(mask):
                assert_close(ours[key][i], np.asarray(value[i]), f"{what}: {key}[{i}]")
        else:
            assert_close(ours[key][mask], value[mask], f"{what}: {key}")


def run_pair(env_id: str, kwargs: dict, mode: AutoresetMode, seed: int = 7):
    ours = gym.make_vec(env_id, num_envs=N_ENVS, autoreset_mode=mode, **kwargs)
    ref = gym.make_vec(env_id, num_envs=N_ENVS, vectorization_mode="sync",
                       vector_kwargs={"autoreset_mode": mode}, **kwargs)
    assert isinstance(ours.unwrapped, FreePistonStartVectorEnv)
    assert ours.metadata["autoreset_mode"] == mode
    discrete = kwargs.get("action_type") == "discrete"
    rng = np.random.default_rng(seed)
    o1, i1 = ours.reset(seed=seed)
    o2, i2 = ref.reset(seed=seed)
    assert_close(o1, o2, "reset obs")
    assert_infos_equal(i1, i2, "reset")
    ends = 0
    for t in range(N_STEPS):
        actions = policy(rng, i2["velocity_m_s"], discrete)
        r1, r2 = ours.step(actions), ref.step(actions)
        for name, a, b in zip(("obs", "reward", "terminated", "truncated"), r1[:4], r2[:4]):
            assert_close(a, b, f"step {t}: {name}")
        assert_infos_equal(r1[4], r2[4], f"step {t}")
        i2 = r2[4]
        ends += int(np.sum(r2[2] | r2[3]))
    ours.close()
    ref.close()
    return ends


@pytest.mark.parametrize("variant", sorted(VARIANTS))
def test_matches_sync_vector_env_next_step(variant):
    env_id, kwargs = VARIANTS[variant]
    ends = run_pair(env_id, kwargs, AutoresetMode.NEXT_STEP)
    assert ends >= N_ENVS, "the run should cross at least one autoreset per sub-env"


@pytest.mark.parametrize("variant", ["nominal", "randomized", "voltage", "discrete"])
def test_matches_sync_vector_env_same_step(variant):
    env_id, kwargs = VARIANTS[variant]
    assert run_pair(env_id, kwargs, AutoresetMode.SAME_STEP) >= N_ENVS


def test_each_sub_env_equals_a_single_env_by_hand():
    """Sub-env i == gym.make(id) reset with seed + i, reset without seed after each episode end."""
    kwargs = {"time_limit_s": 0.05, "randomize": {"translator_mass": (4.5, 5.5)}}
    n, seed = 3, 11
    vec = gym.make_vec("FreePistonStart-v0", num_envs=n, **kwargs)
    singles = [gym.make("FreePistonStart-v0", **kwargs) for _ in range(n)]
    obs, _ = vec.reset(seed=seed)
    for i, env in enumerate(singles):
        o, _ = env.reset(seed=seed + i)
        np.testing.assert_array_equal(obs[i], o)
        assert vec.unwrapped.configs[i].values == env.unwrapped.config.values
    pending = [False] * n
    actions = np.random.default_rng(0).uniform(-1, 1, (150, n, 1)).astype(np.float32)
    for t in range(150):
        obs, rew, term, trunc, info = vec.step(actions[t])
        for i, env in enumerate(singles):
            if pending[i]:   # NEXT_STEP: this step resets sub-env i and ignores its action
                o, inf = env.reset()
                r, te, tr = 0.0, False, False
            else:
                o, r, te, tr, inf = env.step(actions[t, i])
            pending[i] = te or tr
            np.testing.assert_array_equal(obs[i], o)
            assert (rew[i], term[i], trunc[i]) == (r, te, tr)
            for key, value in inf.items():
                got = info[key][i]
                assert (tuple(got) if key == "pressure_bar" else got) == value, (t, i, key)


def test_spaces_and_registration():
    vec = gym.make_vec("FreePistonStart-v0", num_envs=4)
    single = gym.make("FreePistonStart-v0")
    assert vec.single_observation_space == single.observation_space
    assert vec.observation_space == batch_space(single.observation_space, 4)
    assert vec.action_space == batch_space(single.action_space, 4)
    discrete = gym.make_vec("FreePistonStart-v0", num_envs=4, action_type="discrete")
    assert discrete.action_space == gym.spaces.MultiDiscrete([3] * 4)
    encoder = gym.make_vec("FreePistonStart-v0", num_envs=2, observation="encoder")
    assert encoder.observation_space.shape == (2, 1)
    obs, _ = vec.reset(seed=0)
    assert obs.dtype == np.float32 and vec.observation_space.contains(obs)


def test_same_validation_errors_as_single_env():
    for bad in ({"drive": "torque"}, {"control_period_ms": 0.0}, {"tdc_window_mm": (36, 30)},
                {"randomize": {"translator_mass": (1.0, 1e9)}}, {"plant": {"bore": -1.0}},
                {"not_an_argument": 1}):
        with pytest.raises(ValueError) as single_error:
            gym.make("FreePistonStart-v0", **bad)
        with pytest.raises(ValueError) as vector_error:
            gym.make_vec("FreePistonStart-v0", num_envs=2, **bad)
        assert str(vector_error.value) == str(single_error.value)
    for bad in ({"num_envs": 0}, {"autoreset_mode": "sometimes"}, {"max_episode_steps": 10},
                {"render_mode": "human"}):
        with pytest.raises(ValueError):
            FreePistonStartVectorEnv(**{"num_envs": 2, **bad})


def test_bad_actions_raise_value_errors():
    vec = FreePistonStartVectorEnv(3)
    vec.reset(seed=0)
    with pytest.raises(ValueError, match="sub-env 1 must be finite"):
        vec.step(np.array([[0.0], [np.nan], [0.0]]))
    with pytest.raises(ValueError, match="shape"):
        vec.step(np.zeros((2, 1)))
    disc = FreePistonStartVectorEnv(2, action_type="discrete")
    disc.reset(seed=0)
    with pytest.raises(ValueError, match="must be 0, 1 or 2"):
        disc.step(np.array([1, 3]))
    with pytest.raises(ValueError, match="must be 0, 1 or 2"):
        disc.step(np.array([1.5, 1.0]))


def test_seeding_is_reproducible_and_per_env():
    a, b = FreePistonStartVectorEnv(4), FreePistonStartVectorEnv(4)
    oa, _ = a.reset(seed=123)
    ob, _ = b.reset(seed=[123, 124, 125, 126])
    np.testing.assert_array_equal(oa, ob)
    assert a.np_random_seed == (123, 124, 125, 126)
    assert len({tuple(row) for row in oa.tolist()}) == 4, "sub-envs must draw different starts"
    oc, _ = a.reset()   # unseeded: continues each sub-env's generator, so different starts again
    assert not np.array_equal(oa, oc)
    with pytest.raises(ValueError, match="list of num_envs=4"):
        a.reset(seed=[1, 2])


def test_x0_option_and_disabled_autoreset():
    vec = FreePistonStartVectorEnv(3, autoreset_mode="Disabled", time_limit_s=0.01)
    obs, _ = vec.reset(seed=0, options={"x0_mm": [5.0, None, -5.0]})
    xs = obs[:, 0] * 34.5
    assert xs[0] == pytest.approx(5.0, rel=1e-6) and xs[2] == pytest.approx(-5.0, rel=1e-6)
    for _ in range(10):
        _, _, term, trunc, _ = vec.step(np.zeros((3, 1)))
    assert (term | trunc).all()
    with pytest.raises(RuntimeError, match="reset_mask"):
        vec.step(np.zeros((3, 1)))
    mask = np.array([True, False, True])
    _, info = vec.reset(options={"reset_mask": mask})
    np.testing.assert_array_equal(info["_sim_time_s"], mask)
    times = [S[layout.S_T] for S in vec.get_attr("S")]
    assert times[0] == times[2] == info["sim_time_s"][0] == 0.0 and times[1] > 0.0


def test_render_and_per_env_attributes():
    vec = FreePistonStartVectorEnv(2, render_mode="rgb_array", randomize={"bus_voltage": (130, 170)})
    vec.reset(seed=1)
    frames = vec.render()
    assert len(frames) == 2 and frames[0].ndim == 3 and frames[0].dtype == np.uint8
    configs = vec.get_attr("config")
    assert configs[0].values["bus_voltage"] != configs[1].values["bus_voltage"]
    assert vec.get_attr("drive") == ("current", "current")
    vec.set_attr("stage", [1, 2])
    assert vec.get_attr("stage") == (1, 2)
    with pytest.raises(AttributeError, match="create the environment"):
        vec.set_attr("drive", "force")


# --- the stable-baselines3 adapter --------------------------------------------------------------
def _dummy_vec_env(env_id: str, n: int, **kwargs):
    from stable_baselines3.common.vec_env import DummyVecEnv
    return DummyVecEnv([lambda: gym.make(env_id, **kwargs) for _ in range(n)])


@pytest.mark.parametrize("variant", ["randomized", "discrete"])
def test_sb3_adapter_matches_dummy_vec_env(variant):
    from lg_env.envs.sb3_vec import make_sb3_vec_env
    env_id, kwargs = VARIANTS[variant]
    ours = make_sb3_vec_env(env_id, N_ENVS, seed=3, monitor=False, **kwargs)
    ref = _dummy_vec_env(env_id, N_ENVS, **kwargs)
    ref.seed(3)
    o1, o2 = ours.reset(), ref.reset()
    np.testing.assert_array_equal(o1, o2)
    assert ours.reset_infos == ref.reset_infos
    rng = np.random.default_rng(0)
    velocity = np.zeros(N_ENVS)
    ends = time_limits = 0
    for t in range(N_STEPS):
        actions = policy(rng, velocity, variant == "discrete")
        (o1, r1, d1, i1), (o2, r2, d2, i2) = ours.step(actions), ref.step(actions)
        np.testing.assert_array_equal(o1, o2)
        assert r1.dtype == r2.dtype == np.float32 and d1.dtype == d2.dtype == bool
        np.testing.assert_array_equal(r1, r2)
        np.testing.assert_array_equal(d1, d2)
        for a, b in zip(i1, i2):
            assert set(a) == set(b)
            for key in b:
                if key == "terminal_observation":
                    np.testing.assert_array_equal(a[key], b[key])
                else:
                    assert a[key] == b[key], (t, key)
        assert ours.reset_infos == ref.reset_infos
        velocity = np.array([info["velocity_m_s"] for info in i2])
        ends += int(d2.sum())
        time_limits += sum(info["TimeLimit.truncated"] for info in i2)
    assert ends > time_limits > 0, "the run should cross both terminations and truncations"


def test_sb3_adapter_attributes_and_seeding():
    from lg_env.envs.sb3_vec import make_sb3_vec_env
    env = make_sb3_vec_env("FreePistonStartRandomized-v0", 3, seed=5, monitor=False)
    assert env.seed(5) == [5, 6, 7]
    env.reset()
    assert env.get_attr("np_random_seed") == [5, 6, 7]
    assert env.get_attr("drive", indices=[0, 2]) == ["current", "current"]
    masses = [c.values["translator_mass"] for c in env.get_attr("config")]
    assert len(set(masses)) == 3
    env.set_attr("stage", 2, indices=1)
    assert env.get_attr("stage", indices=1) == [2]
    assert env.env_method("get_wrapper_attr", "action_type") == ["continuous"] * 3
    assert env.env_is_wrapped(gym.Wrapper) == [False] * 3
    with pytest.raises(AttributeError):
        env.env_method("step", 0)
    env.set_options({"x0_mm": 3.0})
    obs = env.reset()
    np.testing.assert_allclose(obs[:, 0] * 34.5, 3.0, rtol=1e-6)
    with pytest.raises(ValueError, match="not a FreePistonStart"):
        make_sb3_vec_env("CartPole-v1", 2)


def test_ppo_on_the_adapter_equals_ppo_on_dummy_vec_env():
    """PPO + VecNormalize, a few thousand steps: same seed -> the very same learned weights."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    from lg_env.envs.sb3_vec import make_sb3_vec_env

    def train(venv):
        venv = VecNormalize(venv, gamma=0.99)
        model = PPO("MlpPolicy", venv, n_steps=128, batch_size=128, n_epochs=2, seed=1,
                    policy_kwargs={"net_arch": [16, 16]}, device="cpu")
        model.learn(2048)
        return model, venv

    torch.set_num_threads(1)
    kwargs = {"time_limit_s": 0.1}
    m1, v1 = train(make_sb3_vec_env("FreePistonStart-v0", 4, seed=1, **kwargs))
    from stable_baselines3.common.vec_env import VecMonitor
    m2, v2 = train(VecMonitor(_dummy_vec_env("FreePistonStart-v0", 4, **kwargs)))
    assert m1.num_timesteps == m2.num_timesteps == 2048
    for (name, a), b in zip(m1.policy.state_dict().items(), m2.policy.state_dict().values()):
        torch.testing.assert_close(a, b, rtol=0, atol=0, msg=name)
    np.testing.assert_array_equal(v1.obs_rms.mean, v2.obs_rms.mean)
    assert len(m1.ep_info_buffer) == len(m2.ep_info_buffer) > 0
    assert [e["r"] for e in m1.ep_info_buffer] == [e["r"] for e in m2.ep_info_buffer]


def test_parallel_stepping_gives_the_same_numbers():
    """parallel=True steps the rows on numba's threads; every array must be identical."""
    kw = {"time_limit_s": 0.1}
    envs = [gym.make_vec("FreePistonStartRandomized-v0", num_envs=16, parallel=p, **kw)
            for p in (False, True)]
    rng = np.random.default_rng(5)
    outs = [e.reset(seed=3) for e in envs]
    for _ in range(150):
        a = rng.uniform(-1.2, 1.2, (16, 1)).astype(np.float32)
        outs = [e.step(a) for e in envs]
        for x, y in zip(outs[0][:4], outs[1][:4]):
            np.testing.assert_array_equal(x, y)
        assert_infos_equal(outs[1][4], outs[0][4], "parallel")
    np.testing.assert_array_equal(envs[0].unwrapped.S, envs[1].unwrapped.S)
    with pytest.raises(ValueError, match="parallel must be True or False"):
        gym.make_vec("FreePistonStart-v0", num_envs=2, parallel="yes")
