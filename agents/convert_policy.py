"""Convert the pickled normalisation statistics of trusted policy files to JSON:

    python -m freepistonstart.agents.convert_policy --trust runs/ppo_seed0/final_model.zip [more.zip ...]

``--model`` reads a stable-baselines3 zip as it is, without its pickles
(:mod:`freepistonstart.agents.policy_file`), but not a ``<stem>_vecnormalize.pkl``: VecNormalize
saves itself as a pickle. This writes it as ``<stem>_vecnormalize.json`` next to the zip (the zip
and the pickle are left as they are). Converting unpickles the statistics, and the check below
loads the zip with stable-baselines3, which unpickles it: both run any code in them, so run
this only on files you trust, e.g. your own; it refuses to start without ``--trust`` (exit 2).
Before the JSON is written, the policy read without pickles is checked against
stable-baselines3's loading of the pair: identical weights, the same deterministic actions
(``predict``) on random observations, and identical normalised observations; any difference
aborts that file.
"""

from __future__ import annotations

import argparse
import pickle
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np

from freepistonstart.agents import sb3_policies
from freepistonstart.agents.policy_file import (ObsNormalizer, PolicyFile, PolicyLoadError,
                                                pickled_vecnormalize_path, read_data,
                                                read_policy, read_state_dict, vecnormalize_path)

# torch's and numpy's float32 matrix products sum in different orders: on the shipped trained
# policies the actions differ by up to 1.1e-6 (none on untrained ones: 1.2e-7).
ACTION_ATOL = 1e-5


def convert(path: Path, n_checks: int = 256) -> str:
    """Convert one trusted policy's statistics; a line saying what was done."""
    pickled, stats = pickled_vecnormalize_path(path), vecnormalize_path(path)
    if not pickled.is_file():
        return f"{path}: nothing to convert (no {pickled.name}); --model reads the zip as it is"
    if stats.is_file():
        return f"{path}: already converted ({stats.name} is read, {pickled.name} is not)"
    model = load_trusted(path)                                # unpickles: trusted files only
    with pickled.open("rb") as f:
        vn = pickle.load(f)                                   # the same
    with tempfile.TemporaryDirectory() as tmp:
        new_path = Path(tmp) / path.name
        shutil.copyfile(path, new_path)
        ObsNormalizer.from_vecnormalize(vn).write(vecnormalize_path(new_path))
        worst = check_same_policy(model, vn, read_policy(new_path), n_checks)
        shutil.copyfile(vecnormalize_path(new_path), stats)
    return (f"{path}: statistics -> {stats.name} (delete {pickled.name} if you like); weights "
            f"identical, actions within {worst:.1e} of stable-baselines3's predict")


def load_trusted(path: Path):
    """stable-baselines3's own loading of the zip, with the algorithm its policy class names
    (unpickles the file: trusted files only)."""
    data = read_data(path)
    _, kind = sb3_policies.policy_kind(data)
    if kind.actor == "actor_critic":
        from stable_baselines3 import A2C, PPO
        cls = PPO if "clip_range" in data else A2C      # only PPO has a clip range
    elif kind.actor == "recurrent":
        from sb3_contrib import RecurrentPPO as cls
    elif kind.algorithms == "TQC":
        from sb3_contrib import TQC as cls
    elif kind.actor == "sac":
        from stable_baselines3 import SAC as cls
    elif kind.actor == "q_values":
        from stable_baselines3 import DQN as cls
    elif kind.actor == "quantiles":
        from sb3_contrib import QRDQN as cls
    else:
        from stable_baselines3 import TD3 as cls      # DDPG is a TD3: the same load
    return cls.load(path, device="cpu")


def check_same_policy(model, vn, new: PolicyFile, n: int) -> float:
    """Raise unless ``new`` acts as the SB3 model (and its VecNormalize) does; the largest action
    difference."""
    old_state = {k: v.detach().numpy() for k, v in model.policy.state_dict().items()}
    weights = read_state_dict(new.path)
    if weights.keys() != old_state.keys() or not all(
            np.array_equal(weights[k], old_state[k]) for k in weights):
        raise PolicyLoadError(f"{new.path.name}: the weights read differ from SB3's")
    rng = np.random.default_rng(0)
    worst, lstm_state, sb3_state = 0.0, new.network.initial_state(), None
    for i, o in enumerate(rng.uniform(-1.5, 1.5, (n, new.input_size)).astype(np.float32)):
        if new.network.lstm:
            ref, sb3_state = model.predict(o, state=sb3_state, episode_start=np.array([i == 0]),
                                           deterministic=True)
        else:
            ref, _ = model.predict(o, deterministic=True)
        action, lstm_state = new.network.act(o, lstm_state)
        if new.discrete:
            if int(action) != int(ref):
                raise PolicyLoadError(f"{new.path.name}: the policy read picks another action")
        else:
            worst = max(worst, float(np.abs(action - np.asarray(ref)).max()))
    if worst > ACTION_ATOL:
        raise PolicyLoadError(f"{new.path.name}: the actions read differ by {worst:.2e}")
    if vn is not None:
        size = new.normalizer.mean.shape[0]
        for o in rng.uniform(-1.5, 1.5, (n, size)).astype(np.float32):
            if not np.array_equal(new.normalizer(o), vn.normalize_obs(o)):
                raise PolicyLoadError(f"{new.path.name}: converted normalisation differs")
    return worst


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m freepistonstart.agents.convert_policy",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("paths", nargs="+", type=Path, metavar="FILE.zip")
    parser.add_argument("--trust", action="store_true",
                        help="confirm that the files are trusted: converting unpickles them")
    args = parser.parse_args(argv)
    if not args.trust:
        print("convert_policy: error: converting unpickles each file (and its _vecnormalize.pkl), "
              "which runs any code they hold; pass --trust if they are your own or you trust "
              "them", file=sys.stderr)
        return 2
    failed = 0
    for path in args.paths:
        try:
            print(convert(path))
        except Exception as err:      # SB3, pickle and zipfile raise many kinds: report each
            print(f"{path}: not converted: {err}", file=sys.stderr)
            failed += 1
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
