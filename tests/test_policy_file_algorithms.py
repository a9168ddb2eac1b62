"""Every stable-baselines3 policy that --model reads (agents/policy_file.py, agents/sb3_policies.py,
agents/actor_network.py) acts as SB3's own ``predict(obs, deterministic=True)`` of the loaded
model, without anything in the file being unpickled; files with a pickle payload run nothing."""

from __future__ import annotations

import base64
import builtins
import io
import json
import pickle
import zipfile
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
torch = pytest.importorskip("torch")
sb3_contrib = pytest.importorskip("sb3_contrib")

import torch.nn as nn  # noqa: E402
from gymnasium import spaces  # noqa: E402

from freepistonstart.agents.actor_network import ACTIVATIONS, apply  # noqa: E402
from freepistonstart.agents.catalogue import make_model_starter  # noqa: E402
from freepistonstart.agents.policy_file import (ObsNormalizer, PolicyLoadError,  # noqa: E402
                                                pickled_vecnormalize_path, read_policy,
                                                vecnormalize_path)
from freepistonstart.agents.ppo import PPOStarter  # noqa: E402

ATOL = 1e-6
WIDE = (np.array([-2.0], np.float32), np.array([0.5], np.float32))   # rescaled, not [-1, 1]


class SpacesOnly(gym.Env):
    """An environment with FreePistonStart's observation (6 values) and a chosen action space:
    what an algorithm needs to build its policy."""

    def __init__(self, action_space: spaces.Space, obs_size: int = 6) -> None:
        self.observation_space = spaces.Box(-10.0, 10.0, (obs_size,), np.float32)
        self.action_space = action_space

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return np.zeros(self.observation_space.shape, np.float32), {}

    def step(self, action):
        return np.zeros(self.observation_space.shape, np.float32), 0.0, False, False, {}


def box(low=-1.0, high=1.0) -> spaces.Box:
    return spaces.Box(np.atleast_1d(np.float32(low)), np.atleast_1d(np.float32(high)),
                      dtype=np.float32)


def _algorithm(name: str):
    from stable_baselines3 import A2C, DDPG, DQN, PPO, SAC, TD3
    return {"PPO": PPO, "A2C": A2C, "SAC": SAC, "TD3": TD3, "DDPG": DDPG, "DQN": DQN,
            "TQC": sb3_contrib.TQC, "QRDQN": sb3_contrib.QRDQN,
            "RecurrentPPO": sb3_contrib.RecurrentPPO}[name]


OFF_POLICY = {"buffer_size": 100, "learning_starts": 0}
# id -> (algorithm, policy, action space, constructor arguments). Each activation SB3 users
# pick is in at least one, and the default of every policy class.
CASES = {
    "ppo_tanh": ("PPO", "MlpPolicy", box(), {"policy_kwargs": {"net_arch": [16, 16]}}),
    "ppo_relu_wide": ("PPO", "MlpPolicy", box(*WIDE), {"policy_kwargs": {
        "activation_fn": nn.ReLU, "net_arch": {"pi": [16, 8], "vf": [8]}}}),
    "ppo_gsde_squashed_gelu": ("PPO", "MlpPolicy", box(*WIDE), {"use_sde": True, "policy_kwargs": {
        "activation_fn": nn.GELU, "squash_output": True, "net_arch": [16]}}),
    "ppo_discrete_silu": ("PPO", "MlpPolicy", spaces.Discrete(3), {"policy_kwargs": {
        "activation_fn": nn.SiLU, "net_arch": [16]}}),
    "a2c_elu": ("A2C", "MlpPolicy", box(), {"policy_kwargs": {"activation_fn": nn.ELU,
                                                               "net_arch": [16, 16]}}),
    "sac_relu_wide": ("SAC", "MlpPolicy", box(*WIDE), {**OFF_POLICY,
                                                        "policy_kwargs": {"net_arch": [16, 16]}}),
    "sac_gsde": ("SAC", "MlpPolicy", box(), {**OFF_POLICY, "use_sde": True,
                                             "policy_kwargs": {"net_arch": [16]}}),
    "td3_silu_wide": ("TD3", "MlpPolicy", box(*WIDE), {**OFF_POLICY, "policy_kwargs": {
        "activation_fn": nn.SiLU, "net_arch": [16, 16]}}),
    "ddpg_leaky_relu": ("DDPG", "MlpPolicy", box(), {**OFF_POLICY, "policy_kwargs": {
        "activation_fn": nn.LeakyReLU, "net_arch": [16, 16]}}),
    "tqc": ("TQC", "MlpPolicy", box(*WIDE), {**OFF_POLICY, "policy_kwargs": {
        "net_arch": [16, 16], "n_quantiles": 5}}),
    "dqn_tanh": ("DQN", "MlpPolicy", spaces.Discrete(3), {**OFF_POLICY, "policy_kwargs": {
        "activation_fn": nn.Tanh, "net_arch": [16, 16]}}),
    "qrdqn": ("QRDQN", "MlpPolicy", spaces.Discrete(3), {**OFF_POLICY, "policy_kwargs": {
        "net_arch": [16], "n_quantiles": 7}}),
    "recurrent_ppo_mish": ("RecurrentPPO", "MlpLstmPolicy", box(), {"n_steps": 32, "batch_size": 32,
                           "policy_kwargs": {"activation_fn": nn.Mish, "net_arch": [16],
                                             "lstm_hidden_size": 8, "n_lstm_layers": 2}}),
}
# One of each algorithm, for the malicious files.
KINDS = ("ppo_tanh", "a2c_elu", "sac_relu_wide", "td3_silu_wide", "ddpg_leaky_relu", "dqn_tanh",
         "tqc", "qrdqn", "recurrent_ppo_mish")


def build(case: str, env: gym.Env | None = None):
    """The model of a case with random actor weights (an untrained actor's outputs are nearly
    zero: that would hide a wrong layer)."""
    algo, policy, action_space, kwargs = CASES[case]
    model = _algorithm(algo)(policy, env or SpacesOnly(action_space), seed=0, device="cpu",
                             **kwargs)
    randomise(model.policy)
    return model


def randomise(policy) -> None:
    """Random weights that keep each layer's outputs of order one, as in a trained policy (and
    float32 rounding near 1e-7: far larger sums round to more than the tolerance in torch)."""
    gen = torch.Generator().manual_seed(1)
    with torch.no_grad():
        for p in policy.parameters():
            scale = 1.5 / np.sqrt(p.shape[-1]) if p.ndim == 2 else 0.3
            p.copy_(torch.randn(p.shape, generator=gen) * scale)


@pytest.fixture(scope="module")
def saved(tmp_path_factory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("models")
    paths = {}
    for case in CASES:
        paths[case] = folder / f"{case}.zip"
        build(case).save(paths[case])
    return paths


@pytest.fixture
def no_unpickling(monkeypatch):
    """Any unpickling (pickle, cloudpickle, torch.load without weights_only) fails the test."""
    import cloudpickle

    def refuse(*args, **kwargs):
        raise AssertionError("something was unpickled")
    for module, names in ((pickle, ("load", "loads", "Unpickler")),
                          (cloudpickle, ("load", "loads"))):
        for name in names:
            monkeypatch.setattr(module, name, refuse)
    real_load = torch.load

    def weights_only_load(*args, **kwargs):
        assert kwargs.get("weights_only") is True, "torch.load without weights_only=True"
        return real_load(*args, **kwargs)
    monkeypatch.setattr(torch, "load", weights_only_load)


def observations(n: int = 300, size: int = 6) -> np.ndarray:
    """Of the order of normalised observations."""
    return np.random.default_rng(2).uniform(-2, 2, (n, size)).astype(np.float32)


def predict_all(model, obs: np.ndarray, recurrent: bool) -> list[np.ndarray]:
    """SB3's deterministic actions; a recurrent model carries its state, with episode starts
    at observation 0 and 150."""
    out, state = [], None
    for i, o in enumerate(obs):
        if recurrent:
            action, state = model.predict(o, state=state, episode_start=np.array([i % 150 == 0]),
                                          deterministic=True)
        else:
            action, _ = model.predict(o, deterministic=True)
        out.append(np.asarray(action))
    return out


def act_all(policy, obs: np.ndarray) -> list[np.ndarray]:
    out, state = [], policy.network.initial_state()
    for i, o in enumerate(obs):
        if i % 150 == 0:
            state = policy.network.initial_state()
        action, state = policy.network.act(o, state)
        out.append(action)
    return out


# --- every algorithm acts as SB3's predict -----------------------------------------------------
@pytest.mark.parametrize("case", list(CASES))
def test_read_policy_acts_as_predict(case, saved, no_unpickling, monkeypatch):
    policy = read_policy(saved[case])
    monkeypatch.undo()                         # SB3's own loading unpickles (this test's file)
    algo = CASES[case][0]
    model = _algorithm(algo).load(saved[case], device="cpu")
    obs = observations()
    ref, got = predict_all(model, obs, algo == "RecurrentPPO"), act_all(policy, obs)
    if policy.discrete:
        assert [int(a) for a in got] == [int(r) for r in ref]
        assert len(set(int(r) for r in ref)) > 1            # not one action everywhere
    else:
        np.testing.assert_allclose(np.array(got), np.array(ref), rtol=0, atol=ATOL)
        assert np.ptp(np.array(ref)) > 0.1
        low, high = CASES[case][2].low, CASES[case][2].high
        assert np.all(np.array(got) >= low) and np.all(np.array(got) <= high)


@pytest.mark.parametrize("name", sorted(ACTIVATIONS))
def test_each_activation_is_torch_s(name):
    x = np.concatenate([np.linspace(-30, 30, 601), np.random.default_rng(0).normal(0, 3, 400)]
                       ).astype(np.float32)
    module = getattr(nn, name)().eval()
    with torch.no_grad():
        ref = module(torch.from_numpy(x)).numpy()
    got = apply(name, x)
    assert got.dtype == np.float32
    np.testing.assert_allclose(got, ref, rtol=1e-6, atol=ATOL)


def test_the_starter_of_a_recurrent_policy_starts_each_episode_afresh(saved):
    model = sb3_contrib.RecurrentPPO.load(saved["recurrent_ppo_mish"], device="cpu")
    starter = PPOStarter(saved["recurrent_ppo_mish"])
    obs = observations(40)
    ref = np.array(predict_all(model, obs[:40], recurrent=True)).reshape(-1)
    for _ in range(2):                          # the second episode as the first
        starter.reset()
        got = np.array([starter.act(o) for o in obs]).reshape(-1)
        np.testing.assert_allclose(got, np.clip(ref, -1, 1), rtol=0, atol=ATOL)


def test_a_sac_policy_with_a_frame_stack_and_statistics_runs_as_model(tmp_path):
    """make_model_starter (--model) on a SAC policy over 2 stacked frames, normalised."""
    from stable_baselines3 import SAC
    model = SAC("MlpPolicy", SpacesOnly(box(), obs_size=12), seed=0, device="cpu",
                policy_kwargs={"net_arch": [16]}, **OFF_POLICY)
    randomise(model.policy)
    model.frame_stack = 2
    path = tmp_path / "sac_stacked.zip"
    model.save(path)
    rng = np.random.default_rng(3)
    stats = ObsNormalizer(rng.normal(0, 1, 6), rng.uniform(0.5, 2, 6), 1e-8, 10.0)
    stats.write(vecnormalize_path(path))
    starter = make_model_starter(path)
    assert starter.name == "model:sac_stacked" and starter.frame_stack == 2
    previous = np.zeros(6, np.float32)
    for o in observations(50):
        z = stats(o)
        ref, _ = model.predict(np.concatenate([previous, z]), deterministic=True)
        np.testing.assert_allclose(starter.act(o), ref, rtol=0, atol=ATOL)
        previous = z


def test_bounds_printed_with_all_digits_come_from_the_environment(tmp_path):
    """numpy prints 8 digits after the point: -0.123456789 (float32 -0.12345679) may have been
    cut, so the file's bound is not used; the environment's is, when given."""
    from stable_baselines3 import TD3
    space = box(-0.123456789, 0.5)
    model = TD3("MlpPolicy", SpacesOnly(space), seed=0, device="cpu",
                policy_kwargs={"net_arch": [8]}, **OFF_POLICY)
    path = tmp_path / "td3.zip"
    model.save(path)
    with pytest.raises(PolicyLoadError, match="bounds are not readable exactly") as err:
        read_policy(path)
    assert "\n" not in str(err.value)
    policy = read_policy(path, space)
    for o in observations(50):
        ref, _ = model.predict(o, deterministic=True)
        np.testing.assert_allclose(policy.network.act(o)[0], ref, rtol=0, atol=ATOL)


# --- what is refused, in one line ---------------------------------------------------------------
class Swish(nn.Module):
    def forward(self, x):
        return x * torch.sigmoid(x)


def _refusal(path: Path) -> str:
    with pytest.raises(PolicyLoadError) as err:
        read_policy(path)
    message = str(err.value)
    assert "\n" not in message and str(path) in message
    return message


def test_an_activation_of_one_s_own_is_refused(tmp_path, no_unpickling):
    from stable_baselines3 import PPO
    path = tmp_path / "swish.zip"
    PPO("MlpPolicy", SpacesOnly(box()), device="cpu",
        policy_kwargs={"net_arch": [8], "activation_fn": Swish}).save(path)
    assert "activation_fn <class 'test_policy_file_algorithms.Swish'> is not read" in _refusal(path)


def test_a_features_extractor_of_one_s_own_is_refused(tmp_path):
    from stable_baselines3 import PPO
    from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

    class Doubled(BaseFeaturesExtractor):
        def __init__(self, observation_space):
            super().__init__(observation_space, 6)

        def forward(self, obs):
            return 2 * obs
    path = tmp_path / "extractor.zip"
    PPO("MlpPolicy", SpacesOnly(box()), device="cpu",
        policy_kwargs={"net_arch": [8], "features_extractor_class": Doubled}).save(path)
    assert "features extractor" in _refusal(path)


def test_another_policy_class_is_refused_naming_the_supported(tmp_path):
    from stable_baselines3 import PPO
    path = tmp_path / "cnn.zip"
    image = spaces.Box(0, 255, (36, 36, 3), np.uint8)

    class Images(SpacesOnly):
        observation_space = image
    env = Images(box())
    env.observation_space = image
    PPO("CnnPolicy", env, device="cpu", n_steps=8, batch_size=8).save(path)
    message = _refusal(path)
    assert "policy class stable_baselines3.common.policies.ActorCriticCnnPolicy is not read" in message
    assert "SAC (SACPolicy)" in message and "RecurrentPPO" in message


# --- malicious files: nothing runs --------------------------------------------------------------
class CreatesMarker:
    """Unpickling this creates the file ``path``: the stand-in for a payload that runs code."""

    def __init__(self, path: Path) -> None:
        self.path = str(path)

    def __reduce__(self):
        return builtins.open, (self.path, "w")


def _members(path: Path) -> dict[str, bytes]:
    with zipfile.ZipFile(path) as z:
        return {name: z.read(name) for name in z.namelist()}


def _write(path: Path, members: dict[str, bytes]) -> None:
    with zipfile.ZipFile(path, "w") as z:
        for name, blob in members.items():
            z.writestr(name, blob)


def test_the_payload_is_live(tmp_path):
    """What the files below hold runs when unpickled (so their tests can fail)."""
    marker = tmp_path / "marker"
    pickle.loads(pickle.dumps(CreatesMarker(marker)))
    assert marker.exists()


@pytest.mark.parametrize("case", KINDS)
def test_a_payload_in_the_data_runs_nothing_and_the_weights_load(case, saved, tmp_path):
    marker = tmp_path / "marker"
    members = _members(saved[case])
    data = json.loads(members["data"])
    payload = base64.b64encode(pickle.dumps(CreatesMarker(marker))).decode()
    serialized = [k for k, v in data.items() if isinstance(v, dict) and ":serialized:" in v]
    assert "policy_class" in serialized and "action_space" in serialized
    for key in serialized:                     # each pickle, its readable text kept
        data[key][":serialized:"] = payload
    data["extra"] = {":type:": "<class 'function'>", ":serialized:": payload}
    members["data"] = json.dumps(data).encode()
    bad = tmp_path / saved[case].name
    _write(bad, members)
    policy, clean = read_policy(bad), read_policy(saved[case])
    assert not marker.exists()
    obs = observations(20)
    np.testing.assert_array_equal(np.array(act_all(policy, obs)), np.array(act_all(clean, obs)))


@pytest.mark.parametrize("case", KINDS)
def test_a_payload_in_the_weights_runs_nothing_and_is_one_line(case, saved, tmp_path):
    marker = tmp_path / "marker"
    members = _members(saved[case])
    state = torch.load(io.BytesIO(members["policy.pth"]), weights_only=True)
    blob = io.BytesIO()
    torch.save({**state, "bias_of_doom": CreatesMarker(marker)}, blob)
    members["policy.pth"] = blob.getvalue()
    bad = tmp_path / saved[case].name
    _write(bad, members)
    assert "policy.pth is not a plain file of tensors" in _refusal(bad)
    assert not marker.exists()


@pytest.mark.parametrize("case", KINDS)
def test_a_pickled_vecnormalize_file_is_not_opened(case, saved, tmp_path):
    marker = tmp_path / "marker"
    bad = tmp_path / saved[case].name
    bad.write_bytes(saved[case].read_bytes())
    pickled_vecnormalize_path(bad).write_bytes(pickle.dumps(CreatesMarker(marker)))
    message = _refusal(bad)
    assert "_vecnormalize.pkl is a pickle and is not loaded" in message
    assert "convert_policy --trust" in message
    assert not marker.exists()


# --- converting a pickled VecNormalize of one's own ---------------------------------------------
@pytest.mark.parametrize("case", ["sac_gsde", "recurrent_ppo_mish", "ddpg_leaky_relu"])
def test_conversion_of_the_statistics_checks_any_algorithm(case, saved, tmp_path):
    """convert_policy --trust loads the pair with the algorithm the policy class names, checks
    the actions read against its predict and writes the JSON."""
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    from freepistonstart.agents.convert_policy import main as convert_main
    path = tmp_path / saved[case].name
    path.write_bytes(saved[case].read_bytes())
    venv = VecNormalize(DummyVecEnv([lambda: SpacesOnly(CASES[case][2])]))
    rng = np.random.default_rng(4)
    venv.obs_rms.mean, venv.obs_rms.var = rng.normal(0, 1, 6), rng.uniform(0.5, 2, 6)
    venv.save(str(pickled_vecnormalize_path(path)))
    assert convert_main(["--trust", str(path)]) == 0
    normalizer = read_policy(path).normalizer
    for o in observations(20):
        np.testing.assert_array_equal(normalizer(o), venv.normalize_obs(o))
