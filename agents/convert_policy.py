"""Convert policy files that hold pickles (as stable-baselines3 saves them) to the safe format,
in place:

    python -m agents.convert_policy --trust runs/ppo_seed0/final_model.zip [more.zip ...]

Each zip's pickled ``data`` entries are replaced by plain descriptions
(:func:`freepistonstart.agents.policy_file.strip_pickles`; the weights and every other member stay byte for
byte), and a ``<stem>_vecnormalize.pkl`` next to it is written as ``<stem>_vecnormalize.json``
(the pickle is left for you to delete). Both steps unpickle the old files, which runs any code
in them: run this only on files you trust, e.g. your own; it refuses to start without
``--trust`` (exit 2). Before anything is replaced, the converted policy is checked against
stable-baselines3's loading of the old file: identical weights, the same deterministic actions on
random observations, and identical normalised observations; any difference aborts that file.
"""

from __future__ import annotations

import argparse
import json
import pickle
import shutil
import sys
import tempfile
import zipfile
from pathlib import Path

import numpy as np

from freepistonstart.agents.policy_file import (ObsNormalizer, PolicyLoadError, pickled_vecnormalize_path,
                                read_policy, strip_pickles, vecnormalize_path)

ACTION_ATOL = 1e-5     # torch's and numpy's float32 matrix products round differently


def convert(path: Path, n_checks: int = 256) -> str:
    """Convert one trusted policy file in place; a line saying what was done."""
    from stable_baselines3 import PPO

    pickled = pickled_vecnormalize_path(path)
    if not _has_pickles(path) and (vecnormalize_path(path).is_file() or not pickled.is_file()):
        return f"{path}: already in the safe format"
    if not _has_pickles(path):
        raise PolicyLoadError(f"{path} is converted but {pickled.name} is not; convert the "
                              "pair from their old versions")
    old = PPO.load(path, device="cpu")                        # unpickles: trusted files only
    vn = None
    if pickled.is_file():
        with pickled.open("rb") as f:
            vn = pickle.load(f)                               # the same
    with tempfile.TemporaryDirectory() as tmp:
        new_path = Path(tmp) / path.name
        shutil.copyfile(path, new_path)
        replaced = strip_pickles(new_path, {"observation_space": old.observation_space,
                                            "action_space": old.action_space,
                                            "policy_class": old.policy_class})
        if vn is not None:
            ObsNormalizer.from_vecnormalize(vn).write(vecnormalize_path(new_path))
        worst = _check_same_policy(old, vn, read_policy(new_path), n_checks)
        shutil.copyfile(new_path, path)
        if vn is not None:
            shutil.copyfile(vecnormalize_path(new_path), vecnormalize_path(path))
    stats = f"; statistics -> {vecnormalize_path(path).name}" if vn is not None else ""
    return (f"{path}: removed pickled {', '.join(replaced) or 'nothing'}{stats}; weights "
            f"identical, actions within {worst:.1e} of stable-baselines3's predict")


def _has_pickles(path: Path) -> bool:
    with zipfile.ZipFile(path) as z:
        data = json.loads(z.read("data"))
    return any(isinstance(v, dict) and ":serialized:" in v for v in data.values())


def _check_same_policy(old, vn, new, n: int) -> float:
    """Raise unless the converted file is the old policy; the largest action difference."""
    old_state = {k: v.detach().numpy() for k, v in old.policy.state_dict().items()}
    for (w, b, _), name in zip(new.layers, _actor_names(len(new.layers))):
        if not (np.array_equal(w, old_state[f"{name}.weight"])
                and np.array_equal(b, old_state[f"{name}.bias"])):
            raise PolicyLoadError(f"{new.path.name}: converted weights of {name} differ")
    rng = np.random.default_rng(0)
    worst = 0.0
    for o in rng.uniform(-1.5, 1.5, (n, new.input_size)).astype(np.float32):
        ref, _ = old.predict(o, deterministic=True)
        h = o
        for w, b, act in new.layers:
            h = np.tanh(w @ h + b) if act == "tanh" else w @ h + b
        if new.discrete:
            if int(np.argmax(h)) != int(ref):
                raise PolicyLoadError(f"{new.path.name}: converted policy picks another action")
        else:
            diff = np.abs(np.clip(h, -1.0, 1.0) - np.asarray(ref).reshape(-1))
            worst = max(worst, float(diff.max()))
    if worst > ACTION_ATOL:
        raise PolicyLoadError(f"{new.path.name}: converted actions differ by {worst:.2e}")
    if vn is not None:
        size = new.normalizer.mean.shape[0]
        for o in rng.uniform(-1.5, 1.5, (n, size)).astype(np.float32):
            if not np.array_equal(new.normalizer(o), vn.normalize_obs(o)):
                raise PolicyLoadError(f"{new.path.name}: converted normalisation differs")
    return worst


def _actor_names(n_layers: int) -> list[str]:
    return [f"mlp_extractor.policy_net.{2 * i}" for i in range(n_layers - 1)] + ["action_net"]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m agents.convert_policy",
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
