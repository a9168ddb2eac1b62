"""A change to the energy-shaping starter's code that should move no number: is that so?

    python docs/experiments/starter_code_change.py --rev 867a5ff
    python docs/experiments/starter_code_change.py --rev 867a5ff --scenarios rig \
        --agents bang_bang_280n --episodes 20

Runs each starter on evaluate.py's episodes (base seed 0) twice, once with the stroke model and
the identification of git revision REV (agents/stroke_model.py, agents/identification.py, read
with ``git show``; they are what the starter and the observers plan with) and once with this
checkout's, and compares the actions the environment received, bit for bit (float32). Equal
actions on every episode mean equal episodes: every evaluate.py row, oracle search start and
design-curve point of these starters is what it was. Prints, per starter and scenario, the
episodes whose actions differ (and by how much) and the two codes' wall times. Written to check
that compiling the stroke model and the gas fit (0.3.0, CHANGELOG.md) moved no action; the
revision in the command above is the plain-Python code before it. Reads, writes nothing.
"""

from __future__ import annotations

import argparse
import importlib.util
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

import evaluate  # noqa: E402
import freepistonstart.agents.encoder_observer as observer_module  # noqa: E402
import freepistonstart.agents.energy_shaping as starter_module  # noqa: E402
from freepistonstart.agents.catalogue import make_starter  # noqa: E402

FILES = ("stroke_model", "identification")


def load_revision(rev: str, folder: Path) -> dict:
    """The two modules as they were at rev, imported under other names."""
    out = {}
    for name in FILES:
        path = folder / f"{name}_{rev}.py"
        path.write_text(subprocess.run(["git", "show", f"{rev}:agents/{name}.py"], cwd=ROOT,
                                       check=True, capture_output=True, text=True).stdout)
        spec = importlib.util.spec_from_file_location(f"{name}_at_{rev}", path)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        out[name] = module
    return out


def use(modules: dict) -> None:
    """Have the starter and the observers build their models from these modules."""
    starter_module.StrokeModel = observer_module.StrokeModel = modules["stroke_model"].StrokeModel
    starter_module.GasSpringEstimator = modules["identification"].GasSpringEstimator
    starter_module.MassFrictionEstimator = modules["identification"].MassFrictionEstimator


def actions(env: gym.Env, starter, seed: int) -> np.ndarray:
    obs, info = env.reset(seed=seed)
    starter.reset()
    out = []
    while True:
        a = starter.act(obs, info)
        out.append(np.array(a, dtype=np.float32).reshape(-1))
        obs, _, terminated, truncated, info = env.step(a)
        if terminated or truncated:
            return np.array(out)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--rev", required=True, help="git revision of the code to compare against")
    p.add_argument("--scenarios", nargs="+", default=list(evaluate.SCENARIOS))
    p.add_argument("--agents", nargs="+", default=["energy_shaping", "energy_shaping_encoder"])
    p.add_argument("--episodes", type=int, default=100)
    args = p.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        old = load_revision(args.rev, Path(tmp))
    new = {"stroke_model": sys.modules["freepistonstart.agents.stroke_model"],
           "identification": sys.modules["freepistonstart.agents.identification"]}
    differing_total = 0
    for sc in args.scenarios:
        env = gym.make(evaluate.scenario_registry.get(sc).env_id)
        drive = evaluate.drive_settings(env.unwrapped)
        for agent in args.agents:
            starters = {}
            for label, modules in (("old", old), ("new", new)):
                use(modules)
                starters[label] = make_starter(agent, env.unwrapped.base_config, drive)
            use(new)
            wall = {"old": 0.0, "new": 0.0}
            differing, steps = [], 0
            for seed in evaluate.episode_seeds(0, sc, args.episodes):
                runs = {}
                for label in ("new", "old"):
                    t0 = time.perf_counter()
                    runs[label] = actions(env, starters[label], seed)
                    wall[label] += time.perf_counter() - t0
                steps += len(runs["old"])
                if runs["old"].shape != runs["new"].shape:
                    differing.append(f"{seed} (length {len(runs['old'])} -> {len(runs['new'])})")
                elif not np.array_equal(runs["old"], runs["new"]):
                    gap = float(np.max(np.abs(runs["old"] - runs["new"])))
                    differing.append(f"{seed} (max |action difference| {gap:.2e})")
            differing_total += len(differing)
            print(f"{agent:24s} {sc:14s} {args.episodes} episodes, {steps} steps: "
                  f"{len(differing)} differ; {args.rev} {wall['old']:.1f} s, this checkout "
                  f"{wall['new']:.1f} s (x{wall['old'] / max(wall['new'], 1e-9):.1f})")
            for line in differing:
                print(f"    differs: seed {line}")
        env.close()
    print(f"{differing_total} episodes differ in all")
    return 1 if differing_total else 0


if __name__ == "__main__":
    sys.exit(main())
