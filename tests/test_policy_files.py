"""Policy files load without running code (agents/policy_file.py), and converted files act as
before (agents/convert_policy.py)."""

from __future__ import annotations

import base64
import builtins
import io
import json
import pickle
import shutil
import zipfile
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import lg_env  # noqa: F401  (registers the environments)
from freepistonstart.agents.convert_policy import main as convert_main
from freepistonstart.agents.policy_file import (pickled_vecnormalize_path, read_policy, read_state_dict,
                                save_policy, vecnormalize_path)
from freepistonstart.agents.ppo import PolicyLoadError, PPOStarter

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


def test_a_policy_with_code_in_its_kwargs_is_refused(tmp_path):
    import torch.nn as nn
    from stable_baselines3 import PPO
    path = tmp_path / "relu.zip"
    PPO("MlpPolicy", gym.make("FreePistonStart-v0"), n_steps=64, batch_size=64, device="cpu",
        policy_kwargs={"net_arch": [8], "activation_fn": nn.ReLU}).save(path)
    with pytest.raises(PolicyLoadError, match="policy_kwargs hold Python objects"):
        PPOStarter(path)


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


def test_save_policy_writes_no_pickles_and_the_statistics_as_json(tmp_path):
    model, venv = _vecnormalized_model(tmp_path)
    path = tmp_path / "safe.zip"
    save_policy(model, path)
    with zipfile.ZipFile(path) as z:
        assert ":serialized:" not in z.read("data").decode()
    _assert_acts_like_sb3(PPOStarter(path), model, venv)


def _assert_acts_like_sb3(starter, model, venv) -> None:
    """Same normalisation and (to 1e-5) the same deterministic actions as SB3's own model."""
    rng = np.random.default_rng(1)
    for o in rng.uniform(-1.5, 1.5, (100, 6)).astype(np.float32):
        np.testing.assert_array_equal(starter.normalizer(o), venv.normalize_obs(o))
        ref, _ = model.predict(venv.normalize_obs(o), deterministic=True)
        np.testing.assert_allclose(starter.act(o), np.clip(ref, -1, 1), rtol=0, atol=1e-5)


def test_conversion_keeps_the_policy(tmp_path):
    """An old-style pair (SB3 zip + pickled VecNormalize) converted in place: the same weights
    bit for bit, the same normalisation, the actions of stable-baselines3's own loading."""
    model, venv = _vecnormalized_model(tmp_path)
    path = tmp_path / "old.zip"
    model.save(path)
    venv.save(str(pickled_vecnormalize_path(path)))
    weights = read_state_dict(path)

    assert convert_main(["--trust", str(path)]) == 0
    assert convert_main(["--trust", str(path)]) == 0               # again: nothing to do
    converted = read_state_dict(path)
    assert converted.keys() == weights.keys()
    assert all(np.array_equal(converted[k], weights[k]) for k in weights)
    # the .pkl is still there: the .json is read instead
    _assert_acts_like_sb3(PPOStarter(path), model, venv)


def test_a_converted_zip_keeps_its_other_members(tmp_path):
    path = sb3_zip(tmp_path)
    original = tmp_path / "original.zip"
    shutil.copyfile(path, original)
    assert convert_main(["--trust", str(path)]) == 0
    with zipfile.ZipFile(original) as a, zipfile.ZipFile(path) as b:
        assert a.namelist() == b.namelist()
        for name in a.namelist():
            if name != "data":
                assert a.read(name) == b.read(name), name


@pytest.mark.parametrize("path", SHIPPED, ids=[p.name for p in SHIPPED])
def test_shipped_policies_hold_no_pickles_and_load(path):
    with zipfile.ZipFile(path) as z:
        data = json.loads(z.read("data"))
    assert not [k for k, v in data.items() if isinstance(v, dict) and ":serialized:" in v]
    assert not pickled_vecnormalize_path(path).exists()
    policy = read_policy(path)
    assert data["observation_space"]["shape"] == [policy.input_size]
    assert not policy.discrete and policy.n_outputs == 1
