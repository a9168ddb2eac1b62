"""Policy files load without running code (agents/policy_file.py); train.py's zips open with
PPO.load; converted statistics act as before (agents/convert_policy.py); zips stripped by 1.0.0
get their entries back (agents/restore_policy.py). Every algorithm and activation:
tests/test_policy_file_algorithms.py."""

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

import lg_env  # noqa: F401  (registers the environments)
from freepistonstart.agents.convert_policy import main as convert_main
from freepistonstart.agents.policy_file import (pickled_vecnormalize_path, read_policy,
                                                read_state_dict, save_policy, vecnormalize_path)
from freepistonstart.agents.ppo import PolicyLoadError, PPOStarter
from freepistonstart.agents.restore_policy import main as restore_main
from freepistonstart.agents.restore_policy import stripped_keys

pytest.importorskip("stable_baselines3")
ROOT = Path(__file__).resolve().parents[1]
SHIPPED = sorted([*ROOT.glob("agents/policies/*.zip"), *ROOT.glob("docs/policies/*.zip")])


class CreatesMarker:
    """Unpickling this creates the file ``path``: the stand-in for a payload that runs code."""

    def __init__(self, path: Path) -> None:
        self.path = str(path)

    def __reduce__(self):
        return builtins.open, (self.path, "w")


def sb3_zip(tmp_path: Path, name: str = "sb3.zip", **ppo_kwargs) -> Path:
    """A policy saved by stable-baselines3 itself (cloudpickled entries in its data)."""
    from stable_baselines3 import PPO
    path = tmp_path / name
    PPO("MlpPolicy", gym.make("FreePistonStart-v0"), n_steps=64, batch_size=64, seed=0,
        device="cpu", policy_kwargs={"net_arch": [16, 16]}, **ppo_kwargs).save(path)
    return path


def rewrite_member(path: Path, member: str, content: bytes) -> None:
    with zipfile.ZipFile(path) as z:
        members = {name: z.read(name) for name in z.namelist()}
    members[member] = content
    with zipfile.ZipFile(path, "w") as z:
        for name, blob in members.items():
            z.writestr(name, blob)


# --- malicious files -----------------------------------------------------------------------------
def test_a_pickled_statistics_file_is_not_opened(tmp_path):
    policy = sb3_zip(tmp_path)
    marker = tmp_path / "marker"
    pickled_vecnormalize_path(policy).write_bytes(pickle.dumps(CreatesMarker(marker)))
    with pytest.raises(PolicyLoadError, match=r"_vecnormalize\.pkl is a pickle and is not loaded"):
        PPOStarter(policy)
    assert not marker.exists()


def test_a_pickled_entry_of_the_zip_is_not_decoded(tmp_path):
    """The payload is real (stable-baselines3's PPO.load runs it); the starter ignores it."""
    from stable_baselines3 import PPO
    policy = sb3_zip(tmp_path)
    marker = tmp_path / "marker"
    with zipfile.ZipFile(policy) as z:
        data = json.loads(z.read("data"))
    payload = base64.b64encode(pickle.dumps(CreatesMarker(marker))).decode()
    data["lr_schedule"] = {":type:": "<class 'function'>", ":serialized:": payload}
    rewrite_member(policy, "data", json.dumps(data).encode())

    PPOStarter(policy)
    assert not marker.exists()
    try:
        PPO.load(policy, device="cpu")               # unpickles the payload
    except Exception:                                # what follows it does not matter here
        pass
    assert marker.exists()


def test_weights_that_are_not_plain_tensors_are_refused(tmp_path):
    import torch
    policy = sb3_zip(tmp_path)
    marker = tmp_path / "marker"
    blob = io.BytesIO()
    torch.save({"action_net.weight": CreatesMarker(marker)}, blob)
    rewrite_member(policy, "policy.pth", blob.getvalue())
    with pytest.raises(PolicyLoadError, match="policy.pth is not a plain file of tensors"):
        PPOStarter(policy)
    assert not marker.exists()


def test_a_policy_with_an_activation_class_in_its_kwargs_is_read(tmp_path):
    """policy_kwargs holding a class are pickled by SB3; the class's name is read from the text
    next to the pickle."""
    import torch.nn as nn
    from stable_baselines3 import PPO
    path = tmp_path / "relu.zip"
    model = PPO("MlpPolicy", gym.make("FreePistonStart-v0"), n_steps=64, batch_size=64,
                device="cpu", policy_kwargs={"net_arch": [8], "activation_fn": nn.ReLU})
    model.save(path)
    assert PPOStarter(path).layers[0][2] == "ReLU"
    for o in np.random.default_rng(0).uniform(-1.5, 1.5, (50, 6)).astype(np.float32):
        ref, _ = model.predict(o, deterministic=True)
        np.testing.assert_allclose(PPOStarter(path).act(o), ref, rtol=0, atol=1e-6)


def test_statistics_announced_but_missing_are_an_error(tmp_path):
    policy = sb3_zip(tmp_path)
    with zipfile.ZipFile(policy) as z:
        data = json.loads(z.read("data"))
    rewrite_member(policy, "data", json.dumps({**data, "vecnormalize": True}).encode())
    with pytest.raises(PolicyLoadError, match="trained with VecNormalize but .*json is missing"):
        PPOStarter(policy)
    vecnormalize_path(policy).write_text("{not json")
    with pytest.raises(PolicyLoadError, match="cannot read normalisation statistics"):
        PPOStarter(policy)


# --- the safe format and the conversion ---------------------------------------------------------
def _vecnormalized_model(tmp_path: Path):
    """An SB3 model on a VecNormalize env with statistics from a few hundred steps."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize
    venv = VecNormalize(DummyVecEnv([lambda: gym.make("FreePistonStart-v0")]))
    venv.reset()
    rng = np.random.default_rng(0)
    for _ in range(300):
        venv.step(rng.uniform(-1, 1, (1, 1)).astype(np.float32))
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=64, seed=0, device="cpu",
                policy_kwargs={"net_arch": [16, 16]})
    return model, venv


def test_save_policy_writes_sb3_s_zip_and_the_statistics_as_json(tmp_path):
    """What train.py writes: PPO.load opens it (the owner's habit), --model reads it."""
    from stable_baselines3 import PPO
    model, venv = _vecnormalized_model(tmp_path)
    path = tmp_path / "mine.zip"
    save_policy(model, path)
    with zipfile.ZipFile(path) as z:
        assert ":serialized:" in z.read("data").decode()
    loaded = PPO.load(path, device="cpu")
    assert all(np.array_equal(v.numpy(), read_state_dict(path)[k])
               for k, v in loaded.policy.state_dict().items())
    _assert_acts_like_sb3(PPOStarter(path), loaded, venv)


def _assert_acts_like_sb3(starter, model, venv) -> None:
    """Same normalisation and the same deterministic actions as SB3's own model."""
    rng = np.random.default_rng(1)
    for o in rng.uniform(-1.5, 1.5, (100, 6)).astype(np.float32):
        np.testing.assert_array_equal(starter.normalizer(o), venv.normalize_obs(o))
        ref, _ = model.predict(venv.normalize_obs(o), deterministic=True)
        np.testing.assert_allclose(starter.act(o), np.clip(ref, -1, 1), rtol=0, atol=1e-6)


def test_conversion_writes_the_statistics_and_leaves_the_zip(tmp_path):
    """An SB3 zip with a pickled VecNormalize: the statistics become JSON, the zip is left byte
    for byte, and the pair acts as stable-baselines3's own loading of it."""
    model, venv = _vecnormalized_model(tmp_path)
    path = tmp_path / "old.zip"
    model.save(path)
    venv.save(str(pickled_vecnormalize_path(path)))
    before = path.read_bytes()
    with pytest.raises(PolicyLoadError, match=r"_vecnormalize\.pkl is a pickle"):
        PPOStarter(path)

    assert convert_main(["--trust", str(path)]) == 0
    assert convert_main(["--trust", str(path)]) == 0               # again: nothing to do
    assert path.read_bytes() == before
    # the .pkl is still there: the .json is read instead
    _assert_acts_like_sb3(PPOStarter(path), model, venv)


def _strip_like_1_0(path: Path, model) -> None:
    """What 1.0.0's train.py wrote: every pickled entry of data replaced by a description."""
    with zipfile.ZipFile(path) as z:
        members = [(info, z.read(info)) for info in z.infolist()]
        data = json.loads(z.read("data"))
    for key, value in data.items():
        if isinstance(value, dict) and ":serialized:" in value:
            space = getattr(model, key, None) if key.endswith("_space") else None
            data[key] = ({"space": "Box", "shape": list(space.shape), "dtype": str(space.dtype),
                          "low": space.low.tolist(), "high": space.high.tolist()} if space
                         else {"class": "stable_baselines3.common.policies.ActorCriticPolicy"}
                         if key == "policy_class" else
                         {":type:": value[":type:"], ":removed:": "a pickled object"})
    with zipfile.ZipFile(path, "w") as out:
        for info, blob in members:
            out.writestr(info, json.dumps(data) if info.filename == "data" else blob)


def test_a_zip_stripped_by_1_0_is_restored_for_ppo_load(tmp_path):
    from stable_baselines3 import PPO
    path = sb3_zip(tmp_path)
    model = PPO.load(path, device="cpu")
    _strip_like_1_0(path, model)
    with pytest.raises(Exception):
        PPO.load(path, device="cpu")              # what the owner met
    members = {}
    with zipfile.ZipFile(path) as z:
        members = {n: z.read(n) for n in z.namelist()}
    actions = [PPOStarter(path).act(o) for o in np.eye(6, dtype=np.float32)]

    assert restore_main([str(path)]) == 0
    restored = PPO.load(path, device="cpu")
    assert restored.observation_space == model.observation_space
    with zipfile.ZipFile(path) as z:
        assert stripped_keys(json.loads(z.read("data"))) == []
        assert all(z.read(n) == blob for n, blob in members.items() if n != "data")
    assert [PPOStarter(path).act(o) for o in np.eye(6, dtype=np.float32)] == actions
    assert restore_main([str(path)]) == 0                           # again: nothing to do


DOCS_POLICIES = sorted(ROOT.glob("docs/policies/*.zip"))


@pytest.mark.parametrize("path", SHIPPED, ids=[p.name for p in SHIPPED])
def test_shipped_policies_load_without_pickles(path):
    policy = read_policy(path)
    assert not pickled_vecnormalize_path(path).exists()
    data = json.loads(zipfile.ZipFile(path).read("data"))
    shape = data["observation_space"].get("shape", data["observation_space"].get("_shape"))
    assert shape == [policy.input_size]
    assert not policy.discrete and policy.n_outputs == 1


@pytest.mark.parametrize("path", DOCS_POLICIES, ids=[p.name for p in DOCS_POLICIES])
def test_the_docs_policies_are_in_sb3_s_format(path):
    with zipfile.ZipFile(path) as z:
        data = json.loads(z.read("data"))
    assert stripped_keys(data) == []
    assert {"policy_class", "observation_space", "action_space"} <= {
        k for k, v in data.items() if isinstance(v, dict) and ":serialized:" in v}


@pytest.mark.parametrize("name", ["ppo_default_seed1.zip", "dagger_rig_annealed_seed0.zip",
                                  "finetune_tp_seed0.zip"])
def test_ppo_load_opens_the_docs_policies(name):
    from stable_baselines3 import PPO
    path = ROOT / "docs" / "policies" / name
    model = PPO.load(path, device="cpu")
    policy = read_policy(path)
    for o in np.random.default_rng(0).uniform(-1.5, 1.5, (20, policy.input_size)):
        ref, _ = model.predict(o.astype(np.float32), deterministic=True)
        np.testing.assert_allclose(policy.network.act(o.astype(np.float32))[0], ref,
                                   rtol=0, atol=1e-5)
