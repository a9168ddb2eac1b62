"""Residual reinforcement learning on energy shaping: PPO learns a bounded correction
to the hand-designed starter's set point, instead of a whole starter.

    python -m research.residual_energy_shaping --seed 0 --steps 200000

Residual policy learning (Silver, Allen, Tenenbaum & Kaelbling 2018, arXiv:1812.06298;
Johannink et al., "Residual reinforcement learning for robot control", ICRA 2019): the action is

    u = clip(u_ES + scale * a, -1, 1),        a = pi(obs, u_ES) in [-1, 1],

where u_ES is energy shaping's action on the same observation (its online identification of
mass, friction and gas spring runs as if it were acting; it sees the current the drive really
carries). The policy sees the full observation plus u_ES, so it can learn where to correct the
expert; its last layer starts near zero (SB3's action-net gain 0.01), so training starts from
energy shaping itself rather than from a random starter. The question: does the learned part keep
what the identification gives on plants nobody trained on (the generalisation scenario), and
does it gain anything over the expert on the plants it trained on?

Trains on configs/train/ppo_wide_randomized.yaml's env (the widest training randomisation, the
winding included; shaped, 0.6 s horizon; ``--shaping 0``: the task reward), 8 environments.
Validates against energy shaping alone on the randomised env's held-out seeds 10000-10099
(paired: on how many plants the residual changed the time to start, and how much it corrects),
then plays evaluate.py's randomised and
generalisation episodes (the same seeds, 100 each) with the deterministic residual starter and
scores them against the shipped oracle solutions exactly as evaluate.py does; writes
docs/results/learned/residual_es_seed<N>.json (config, seed, versions, rows) and, with
``--save-policy``, the policy's weights to docs/policies/residual_es_seed<N>.npz (arrays only, no
pickle: ``policy.load_state_dict({k: torch.as_tensor(v) for k, v in np.load(f).items()})``).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
import yaml

import lg_env  # noqa: F401  (registers the environments)
from freepistonstart.agents.catalogue import make_starter
from lg_env import scenarios
from freepistonstart.oracle.references import References
from lg_env.tools.run_record import run_record

from freepistonstart.benchmark import drive_settings, episode_seeds, run_episode, summarise

ROOT = Path(__file__).resolve().parents[1]

WIDE = yaml.safe_load((ROOT / "configs/train/ppo_wide_randomized.yaml").read_text())["env_kwargs"]


class Residual(gym.Wrapper):
    """The env as the residual policy sees it: observation + [u_ES]; action moves u_ES."""

    def __init__(self, env: gym.Env, scale: float) -> None:
        super().__init__(env)
        u = env.unwrapped
        self.expert = make_starter("energy_shaping", u.base_config, drive_settings(u))
        self.scale = scale
        space = env.observation_space
        self.observation_space = gym.spaces.Box(np.append(space.low, -1.0).astype(np.float32),
                                                np.append(space.high, 1.0).astype(np.float32))
        self._u = 0.0

    def _with_expert(self, obs, info) -> np.ndarray:
        self._u = float(self.expert.act(obs, info)[0])
        return np.append(obs, np.float32(self._u)).astype(np.float32)

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self.expert.reset()
        return self._with_expert(obs, info), info

    def step(self, action):
        a = float(np.clip(np.asarray(action, dtype=np.float64).reshape(-1)[0], -1.0, 1.0))
        u = min(max(self._u + self.scale * a, -1.0), 1.0)
        obs, reward, terminated, truncated, info = self.env.step(np.array([u], np.float32))
        return self._with_expert(obs, info), reward, terminated, truncated, info


class ResidualStarter:
    """The trained residual as a starter (agents/base.py's interface) for evaluate's loop."""

    def __init__(self, policy, config, drive, scale: float, name: str) -> None:
        self.expert = make_starter("energy_shaping", config, drive)
        self.policy, self.scale, self.name = policy, scale, name
        self.steps, self.corrected, self.correction = 0, 0, 0.0   # how much the residual acts

    def reset(self) -> None:
        self.expert.reset()

    def act(self, obs, info=None) -> np.ndarray:
        u = float(self.expert.act(obs, info)[0])
        o = torch.as_tensor(np.append(obs, np.float32(u)).astype(np.float32))[None]
        with torch.no_grad():
            a = float(self.policy.get_distribution(o).mode().reshape(-1)[0])
        a = min(max(a, -1.0), 1.0)
        out = min(max(u + self.scale * a, -1.0), 1.0)
        self.steps += 1
        self.corrected += abs(out - u) > 0.01            # more than 1 % of the limit (0.34 A)
        self.correction += abs(out - u)
        return np.array([out], dtype=np.float32)


def paired(policy, scale: float, env_id: str, seeds: range) -> dict:
    """The residual starter against energy shaping alone on the same episodes: success, median
    start, and on how many episodes (both started) the residual changed the time to start."""
    env = gym.make(env_id)
    u = env.unwrapped
    res = ResidualStarter(policy, u.base_config, drive_settings(u), scale, "residual")
    es = make_starter("energy_shaping", u.base_config, drive_settings(u))
    a, b = [run_episode(env, res, s) for s in seeds], [run_episode(env, es, s) for s in seeds]
    both = [(x.time_s, y.time_s) for x, y in zip(a, b)
            if x.outcome == "success" and y.outcome == "success"]
    dt = np.array([x - y for x, y in both])
    med = lambda eps: float(np.median([e.time_s for e in eps if e.outcome == "success"]))  # noqa
    return {"env_id": env_id, "seeds": [seeds.start, seeds.stop - 1],
            "residual_success": sum(e.outcome == "success" for e in a) / len(a),
            "energy_shaping_success": sum(e.outcome == "success" for e in b) / len(b),
            "residual_median_s": med(a), "energy_shaping_median_s": med(b),
            "faster": int(np.sum(dt < -1e-9)), "slower": int(np.sum(dt > 1e-9)),
            "same": int(np.sum(np.abs(dt) <= 1e-9)), "mean_dt_ms": round(1e3 * float(dt.mean()), 3),
            "steps_corrected_over_1pct": round(res.corrected / max(res.steps, 1), 4),
            "mean_correction_of_limit": round(res.correction / max(res.steps, 1), 5)}


def test_rows(policy, scale: float, seed: int, episodes: int = 100) -> list[dict]:
    """evaluate.py's rows of the residual starter on the randomised and generalisation
    scenarios (evaluate's seeds, 100 episodes, scores against the shipped oracle solutions)."""
    references, rows = References(), []
    for sc in ("randomized", "generalization"):
        spec = scenarios.get(sc)
        env = gym.make(spec.env_id)
        u = env.unwrapped
        starter = ResidualStarter(policy, u.base_config, drive_settings(u), scale,
                                  f"residual_es_seed{seed}")
        seeds = episode_seeds(0, sc, episodes)
        t_opt = {s: references.get(sc, spec.env_id, s, spec.oracle_env_kwargs)["t_opt_s"]
                 for s in seeds}
        rows.append(summarise(starter.name, sc, [run_episode(env, starter, s) for s in seeds],
                              t_opt, seed=0))
        rows[-1]["steps_corrected_over_1pct"] = round(starter.corrected / max(starter.steps, 1), 4)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--steps", type=int, default=200_000)
    ap.add_argument("--scale", type=float, default=0.25,
                    help="largest correction, as a fraction of the current limit")
    ap.add_argument("--log-std", type=float, default=-1.0, help="initial action noise (log)")
    ap.add_argument("--shaping", type=float, help="shaping weight (default: the wide config's)")
    ap.add_argument("--learning-rate", type=float, default=1e-4)
    ap.add_argument("--name", help="result stem (default: residual_es_seed<N>)")
    ap.add_argument("--episodes", type=int, default=100, help="test episodes per scenario")
    ap.add_argument("--save-policy", action="store_true")
    args = ap.parse_args()
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv

    torch.set_num_threads(1)
    env_kwargs = WIDE if args.shaping is None else {**WIDE, "shaping": args.shaping}
    venv = DummyVecEnv([lambda: Residual(gym.make("FreePistonStart-v0", **env_kwargs),
                                         args.scale)] * 8)
    venv.seed(args.seed)
    model = PPO("MlpPolicy", venv, seed=args.seed, device="cpu", n_steps=256, batch_size=256,
                n_epochs=10, learning_rate=args.learning_rate, gamma=0.99,
                policy_kwargs={"net_arch": [64, 64], "log_std_init": args.log_std})
    t0 = time.perf_counter()
    model.learn(args.steps)
    learn_s = time.perf_counter() - t0
    # Validation (what a choice among configs or seeds may use): the randomised env's held-out
    # reset seeds, as train.py validates; the test scenarios below are played only to report.
    validation = paired(model.policy, args.scale, "FreePistonStartRandomized-v0",
                        range(10_000, 10_000 + args.episodes))
    rows = test_rows(model.policy, args.scale, args.seed, args.episodes)
    command = " ".join(["python -m research.residual_energy_shaping", *sys.argv[1:]])
    config = {"steps": args.steps, "scale": args.scale, "log_std_init": args.log_std,
              "env_kwargs": env_kwargs, "n_envs": 8, "ppo": {"learning_rate": args.learning_rate,
              "n_steps": 256, "batch_size": 256, "n_epochs": 10, "net_arch": [64, 64]}}
    record = {**run_record(config=config, seed=args.seed, command=command),
              "wall_s": {"learn": round(learn_s, 1)}, "validation": validation, "results": rows}
    name = args.name or f"residual_es_seed{args.seed}"
    out = ROOT / "docs/results/learned" / f"{name}.json"
    if args.save_policy:
        policy = ROOT / "docs/policies" / f"{name}.npz"
        np.savez(policy, **{k: v.numpy() for k, v in model.policy.state_dict().items()})
        record["policy"] = str(policy.relative_to(ROOT))
    out.write_text(json.dumps(record, indent=1))
    for r in rows:
        print(f"{r['agent']} {r['scenario']}: {r['successes']}/{r['episodes']}, score IQM "
              f"{r['score_iqm']:.3f}, failures {r['failures']}")
    print(f"validation: {validation}")
    print(f"learn {learn_s:.0f} s -> {out}")


if __name__ == "__main__":
    main()
