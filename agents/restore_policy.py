"""Restore the stable-baselines3 entries that version 1.0.0 took out of policy zips (PPO.load).

A zip that freepistonstart 1.0.0 wrote opens with stable-baselines3's ``PPO.load`` again after

    python -m freepistonstart.agents.restore_policy runs/ppo_seed0/final_model.zip [more.zip ...]

Version 1.0.0's train.py (and convert_policy) replaced each pickled entry of a zip's ``data`` by a
plain description (the spaces, the policy class) or by a ``:removed:`` marker (schedules,
buffers, the last observations), which ``PPO.load`` cannot open. Restoring builds those objects
again with stable-baselines3 from what the file and its training config say and writes them as
SB3 does (``data_to_json``); every other member (the weights ``policy.pth``, the optimiser
state) is copied byte for byte, and every plain entry of ``data`` is kept. Nothing is unpickled:
``data`` is read as JSON, and a file that still holds a pickled entry is left alone.

Rebuilt:

* ``policy_class``: SB3's ActorCriticPolicy (the only class such files name);
* ``observation_space``, ``action_space``: gymnasium spaces from the exact bounds described;
* a removed ``learning_rate`` (a schedule), ``lr_schedule`` and ``clip_range``, from the run's
  config (``config.yaml`` in its run folder, or the record ``<stem>.json`` next to the zip): a
  linear schedule as SB3's ``LinearSchedule(lr, 0, 1)``; ``clip_range`` the config's, or PPO's
  default 0.2 when no config is found;
* ``rollout_buffer_class``: ``RolloutBuffer``, which SB3 picks for these observations;
* ``_last_obs``, ``_last_episode_starts``: None, ``ep_info_buffer``, ``ep_success_buffer``: empty
  (the last rollout and its episode statistics were not kept; a further ``learn`` resets the
  environment as at a start).

The restored file is then loaded with ``PPO.load`` (which unpickles only what was just written)
and checked: identical weights, and the actions read without pickles equal to its ``predict``.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
import zipfile
from collections import deque
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from freepistonstart.agents.policy_file import (PolicyLoadError, read_data, read_policy,
                                                vecnormalize_path)
from lg_env.tools import atomic_files

REMOVED = ":removed:"          # 1.0.0's marker of an entry whose pickled object was dropped
_POLICY_CLASS = "stable_baselines3.common.policies.ActorCriticPolicy"
_PPO_DEFAULT_CLIP_RANGE = 0.2


def stripped_keys(data: Mapping[str, Any]) -> list[str]:
    """The entries 1.0.0 replaced: a ``:removed:`` marker, a described space or class."""
    return [k for k, v in data.items() if isinstance(v, dict) and (
        REMOVED in v or (k.endswith("_space") and "space" in v) or (k == "policy_class"
                                                                    and "class" in v))]


def restore(path: Path) -> str:
    """Restore one zip in place; a line saying what was done."""
    data = read_data(path)
    if any(isinstance(v, dict) and ":serialized:" in v for v in data.values()):
        return f"{path}: already in stable-baselines3's format (PPO.load opens it)"
    keys = stripped_keys(data)
    if not keys:
        return f"{path}: nothing to restore"
    config, source = _training_config(path)
    objects = _rebuilt(data, keys, config)
    from stable_baselines3.common.save_util import data_to_json
    restored = data_to_json({k: objects.get(k, v) for k, v in data.items()})
    before = read_policy(path)
    with zipfile.ZipFile(path) as z:
        members = [(info, z.read(info)) for info in z.infolist()]
    with tempfile.TemporaryDirectory() as folder:      # checked before it replaces the file
        trial = Path(folder) / path.name
        with zipfile.ZipFile(trial, "w") as out:
            for info, content in members:
                out.writestr(info, restored if info.filename == "data" else content)
        if vecnormalize_path(path).is_file():
            shutil.copyfile(vecnormalize_path(path), vecnormalize_path(trial))
        worst = _check(trial, before)
        with atomic_files.replaced(path) as tmp:
            shutil.copyfile(trial, tmp)
    clip = ("clip_range from " + source) if source else (
        f"clip_range {_PPO_DEFAULT_CLIP_RANGE} (PPO's default: no config found)")
    return (f"{path}: restored {', '.join(keys)}; {clip}; weights identical, PPO.load opens it, "
            f"actions within {worst:.1e} of its predict")


def _training_config(path: Path) -> tuple[dict[str, Any] | None, str | None]:
    """The run's config: train.py's config.yaml in the run folder, or the record next to the
    zip (docs/policies/<stem>.json); (None, None) if neither."""
    run_config = path.parent / "config.yaml"
    if run_config.is_file():
        return atomic_files.read_yaml(run_config, "run config"), str(run_config)
    record = path.with_suffix(".json")
    if record.is_file():
        config = atomic_files.read_json(record, "run record").get("config")
        if isinstance(config, dict):
            return config, str(record)
    return None, None


def _rebuilt(data: Mapping[str, Any], keys: list[str], config: dict[str, Any] | None
             ) -> dict[str, Any]:
    from stable_baselines3.common.buffers import RolloutBuffer
    from stable_baselines3.common.policies import ActorCriticPolicy
    from stable_baselines3.common.utils import FloatSchedule, LinearSchedule

    ppo = (config or {}).get("ppo", {})
    objects: dict[str, Any] = {}
    for key in keys:
        entry = data[key]
        if key == "policy_class":
            if entry.get("class") != _POLICY_CLASS:
                raise PolicyLoadError(f"policy class {entry.get('class')} is not restored; only "
                                      f"{_POLICY_CLASS}")
            objects[key] = ActorCriticPolicy
        elif key.endswith("_space"):
            objects[key] = _space(entry, key)
        elif key == "learning_rate":
            if config is None:
                raise PolicyLoadError("its learning-rate schedule was removed and no config.yaml "
                                      "(run folder) or <stem>.json (record) next to it names it")
            lr = float(ppo.get("learning_rate", 3e-4))
            objects[key] = (LinearSchedule(lr, 0.0, 1.0) if config.get("lr_schedule") == "linear"
                            else lr)
        elif key == "clip_range":
            objects[key] = FloatSchedule(float(ppo.get("clip_range", _PPO_DEFAULT_CLIP_RANGE)))
        elif key == "rollout_buffer_class":
            objects[key] = RolloutBuffer
        elif key in ("_last_obs", "_last_episode_starts"):
            objects[key] = None
        elif key in ("ep_info_buffer", "ep_success_buffer"):
            objects[key] = deque(maxlen=int(data.get("_stats_window_size", 100)))
        elif key != "lr_schedule":
            raise PolicyLoadError(f"entry {key!r} was removed and is not restored")
    learning_rate = objects.get("learning_rate", data.get("learning_rate"))
    if "lr_schedule" in keys:          # as SB3's _setup_lr_schedule builds it
        objects["lr_schedule"] = FloatSchedule(learning_rate)
    return objects


def _space(entry: Mapping[str, Any], key: str):
    from gymnasium import spaces
    if entry.get("space") == "Box":
        return spaces.Box(np.array(entry["low"], dtype=entry["dtype"]),
                          np.array(entry["high"], dtype=entry["dtype"]), dtype=entry["dtype"])
    if entry.get("space") == "Discrete":
        return spaces.Discrete(int(entry["n"]), start=int(entry.get("start", 0)))
    raise PolicyLoadError(f"{key} {json.dumps(entry)[:80]} is not restored; only Box and Discrete")


def _check(path: Path, before) -> float:
    """PPO.load opens the restored file, with the same weights, and read_policy acts as its
    predict and as before restoring."""
    from stable_baselines3 import PPO

    from freepistonstart.agents.convert_policy import check_same_policy
    after = read_policy(path)
    same = len(after.layers) == len(before.layers) and all(
        np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
        for a, b in zip(after.layers, before.layers))
    if not same:
        raise PolicyLoadError(f"{path.name}: the restored actor differs")
    return check_same_policy(PPO.load(path, device="cpu"), None, after, 256)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m freepistonstart.agents.restore_policy",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("paths", nargs="+", type=Path, metavar="FILE.zip")
    args = parser.parse_args(argv)
    failed = 0
    for path in args.paths:
        try:
            print(restore(path))
        except Exception as err:      # SB3, zipfile and the checks raise many kinds: report each
            print(f"{path}: not restored: {err}", file=sys.stderr)
            failed += 1
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
