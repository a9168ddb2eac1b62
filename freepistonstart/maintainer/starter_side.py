"""The half of the starter tools that also runs on another revision's code.

starter_cost and starter_code_change measure this checkout's starters here, in their own
process, and another checkout's by running this file there as a program (``python - cost ...`` or
``python - actions ...``, freepistonstart.maintainer.revision.run_program), so both codes run the
same measurement. It therefore imports nothing of freepistonstart.maintainer, and takes the
starters from whichever layout the working folder's checkout has: ``freepistonstart.agents`` and
the episode loop's ``drive_settings`` in freepistonstart.benchmark or freepistonstart.evaluate,
or, in a revision before the starters installed as freepistonstart.agents, ``agents`` and the
top-level evaluate.py. Run there, it checks that lg_env and the starters came from that folder.
"""

import argparse
import cProfile
import importlib
import json
import pstats
import sys
import time
from pathlib import Path

import numpy as np


def starter_api(in_folder: bool):
    """(make_starter, play_episode, drive_settings, the catalogue module) of this installation,
    or, ``in_folder``, of the checkout in the working folder, whichever layout it has."""
    here = Path.cwd()
    if not in_folder or (here / "freepistonstart").is_dir():
        from freepistonstart.agents import catalogue
        from freepistonstart.agents.episode import play_episode
    else:                              # a revision before the starters were freepistonstart.agents
        from agents import catalogue
        from agents.episode import play_episode
    if not in_folder or (here / "freepistonstart" / "benchmark.py").is_file():
        from freepistonstart.benchmark import drive_settings
    elif (here / "freepistonstart" / "evaluate.py").is_file():
        from freepistonstart.evaluate import drive_settings
    else:
        # a revision whose top-level evaluate.py held the evaluation: that checkout's own
        # script, named at run time (the package itself never imports the shims)
        drive_settings = importlib.import_module("evaluate").drive_settings
    return catalogue.make_starter, play_episode, drive_settings, catalogue


def imported_from_here(catalogue) -> None:
    """Exit with one line unless lg_env and the starters came from the working folder."""
    import lg_env
    here = Path.cwd().resolve()
    for where in (Path(catalogue.__file__).resolve(), Path(lg_env.__file__).resolve()):
        if here not in where.parents:
            sys.exit(f"code imported from {where}, not from {here}")


def measure_cost(scenario: str, agent: str, episodes: int, repeats: int, profile: bool = False,
                 in_folder: bool = False) -> dict:
    """Wall time of ``episodes`` episodes of evaluate.py's default seeds after a warm-up
    episode, best of ``repeats``: {"code": the starters' folder, "ms_per_episode",
    "us_per_step", "steps_per_episode"}. With ``profile``, cProfile's 20 largest own times
    are printed instead (and only "code" returned)."""
    import gymnasium as gym

    import lg_env  # noqa: F401  (registers the environments)
    from lg_env import scenarios

    make_starter, play_episode, drive_settings, catalogue = starter_api(in_folder)
    if in_folder:
        imported_from_here(catalogue)
    env = gym.make(scenarios.get(scenario).env_id)
    u = env.unwrapped
    starter = make_starter(agent, u.base_config, drive_settings(u))
    seeds = scenarios.episode_seeds(0, scenario, episodes + 1)
    play_episode(env, starter, seeds[0])                     # warm-up: compiled core, caches
    steps = [0]

    def count(info: dict) -> None:
        steps[0] += 1
    code = str(Path(catalogue.__file__).resolve().parent)
    if profile:
        profiler = cProfile.Profile()
        profiler.enable()
        for s in seeds[1:]:
            play_episode(env, starter, s, count)
        profiler.disable()
        pstats.Stats(profiler).sort_stats("tottime").print_stats(20)
        return {"code": code}
    best = float("inf")
    for _ in range(repeats):
        steps[0] = 0
        t0 = time.perf_counter()
        for s in seeds[1:]:
            play_episode(env, starter, s, count)
        best = min(best, time.perf_counter() - t0)
    return {"code": code, "ms_per_episode": best / episodes * 1e3,
            "us_per_step": best / steps[0] * 1e6, "steps_per_episode": steps[0] // episodes}


def episode_actions(env, starter, seed: int) -> np.ndarray:
    """The actions the environment received in one episode, as float32 (what it acts on)."""
    obs, info = env.reset(seed=seed)
    starter.reset()
    out = []
    while True:
        a = starter.act(obs, info)
        out.append(np.array(a, dtype=np.float32).reshape(-1))
        obs, _, terminated, truncated, info = env.step(a)
        if terminated or truncated:
            return np.array(out)


def record_actions(scenarios_: list[str], agents: list[str], episodes: int,
                   in_folder: bool = False) -> tuple[dict[str, np.ndarray], dict[str, float]]:
    """({"agent/scenario/seed": actions}, {"agent/scenario": wall s}) on evaluate.py's
    episodes (base seed 0)."""
    import gymnasium as gym

    import lg_env  # noqa: F401  (registers the environments)
    from lg_env import scenarios

    make_starter, _, drive_settings, catalogue = starter_api(in_folder)
    if in_folder:
        imported_from_here(catalogue)
    actions, walls = {}, {}
    for sc in scenarios_:
        env = gym.make(scenarios.get(sc).env_id)
        for agent in agents:
            starter = make_starter(agent, env.unwrapped.base_config, drive_settings(env.unwrapped))
            t0 = time.perf_counter()
            for seed in scenarios.episode_seeds(0, sc, episodes):
                actions[f"{agent}/{sc}/{seed}"] = episode_actions(env, starter, seed)
            walls[f"{agent}/{sc}"] = time.perf_counter() - t0
        env.close()
    return actions, walls


def main(argv: list[str]) -> int:
    """As a program in another checkout: ``cost ...`` prints measure_cost's JSON line;
    ``actions --out FILE ...`` saves record_actions' arrays to FILE (.npz) and prints the walls."""
    ap = argparse.ArgumentParser()
    sub = ap.add_subparsers(dest="what", required=True)
    cost = sub.add_parser("cost")
    cost.add_argument("--scenario", required=True)
    cost.add_argument("--agent", required=True)
    cost.add_argument("--episodes", type=int, required=True)
    cost.add_argument("--repeats", type=int, required=True)
    acts = sub.add_parser("actions")
    acts.add_argument("--out", type=Path, required=True)
    acts.add_argument("--scenarios", nargs="+", required=True)
    acts.add_argument("--agents", nargs="+", required=True)
    acts.add_argument("--episodes", type=int, required=True)
    args = ap.parse_args(argv)
    if args.what == "cost":
        print(json.dumps(measure_cost(args.scenario, args.agent, args.episodes, args.repeats,
                                      in_folder=True)))
        return 0
    actions, walls = record_actions(args.scenarios, args.agents, args.episodes, in_folder=True)
    np.savez(args.out, **actions)
    print(json.dumps(walls))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
