"""DAgger with the expert's online plant estimates as inputs: does identification generalise?

    python -m research.dagger_with_estimates --seed 0 --json docs/results/learned/dagger_estimates_seed0.json
    python -m research.dagger_with_estimates --features turning_points \
        --config configs/train/dagger_robust.yaml --seed 0 --json docs/results/learned/dagger_turning_points_seed0.json

The DAgger students (agents/imitation.py) imitate energy shaping from the observation alone
and over-compress on held-out plants whose gas spring is softer than any in training
(research/generalization_failures.py); energy shaping itself fits the clearance,
polytropic index, mass and friction online. Here the student gets those fits as five more
inputs beside its 4 stacked observations: an energy-shaping starter runs beside it as an
*observer* (its action discarded), and after each observation its model's mass, friction,
clearance and polytropic index (relative to the data sheet) and its aim point are read. In
training the expert is that same object (it is called at every step anyway). Everything else
is `configs/train/dagger_robust_gas.yaml` (the same training plants as the gas students, the
same rounds, labels and validation on randomised seeds 10000-10049, the best round kept).

``--features turning_points`` gives the student, instead of the fits, where the
observer's fitted stroke model puts the present stroke's turning point: coasting, at full
current along the motion and at full current against it, each in mm past the observer's aim,
and the aim's offset. The relation between those and the right current is the same on every
plant (the physics is in the model), so a student that uses them need not extrapolate in the
plant's parameters. ``--config`` picks the training config (default the gas students').

Then the kept student runs evaluate.py's episodes (--seed 0, the same plants as the tables')
of the randomised and the generalisation scenarios (``--scenarios``: any full-observation
ones); a report, nothing is selected on them. ``--fresh-seeds N`` adds evaluate.py --seed N's
episodes, with energy shaping on the same plants. ``--test-observer NAME`` puts another
energy-shaping variant behind the trained student in the tests (an ablation of what its inputs
know). ``--scores RUN.json ...`` prints finished runs' success and score IQM (T_opt / T_agent,
the shipped oracle solutions) beside energy shaping's and learned_robust's on the same episodes.
An experiment: it saves no policy. The turning-point student is also trainable by train.py
(configs/train/dagger_turning_points.yaml) and loadable by evaluate.py, which is how
``learned_robust`` is made; this script keeps the experiment's own runs (the fits and the
turning points as inputs) reproducible.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
import yaml
from stable_baselines3.common.policies import ActorCriticPolicy

import lg_env  # noqa: F401  (registers the environments)
from freepistonstart.agents.catalogue import DriveSettings, make_starter
from freepistonstart.agents.episode import play_episode
from freepistonstart.agents.frame_stack import FrameStack
from freepistonstart.agents.imitation import DaggerSettings, fit, student_mean
from freepistonstart.agents.stroke_features import turning_point_features
from lg_env import scenarios
from lg_env.tools.run_record import run_record

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs" / "train" / "dagger_robust_gas.yaml"
# evaluate.py's scenarios with the full observation, in its order
SCENARIOS = ("nominal", "randomized", "square_wave", "bus_60v", "generalization")


def estimates(es, obs=None) -> np.ndarray:
    """The observer's present fits, scaled to about +-1 over the held-out ranges."""
    m = es.model
    (m0, f0), (c0, k0) = es.nominal, es.nominal_gas
    return np.array([3.0 * (m.mass / m0 - 1.0), 2.0 * (m.friction / f0 - 1.0),
                     4.0 * (m.clearance / c0 - 1.0), (m.k - k0) / 0.05,
                     (es._aim - es.aim_m) / 1e-3], np.float32)


# turning_points: agents/stroke_features.py (trainable by train.py too:
# configs/train/dagger_turning_points.yaml)
FEATURES = {"fits": (estimates, 5), "turning_points": (turning_point_features, 4)}


class EstimateStudent:
    """The student as a starter: its frame stack and the observer's estimates."""

    name = "dagger_estimates"

    def __init__(self, policy, size: int, k: int, observer, features=estimates) -> None:
        self.policy, self.stack, self.observer = policy, FrameStack(size, k), observer
        self.features = features

    def reset(self) -> None:
        self.stack.reset()
        self.observer.reset()

    def act(self, obs, info=None):
        self.observer.act(obs, info)                 # updates its fits; the action is unused
        x = np.concatenate([self.stack.push(np.asarray(obs, np.float32)),
                            self.features(self.observer, obs)])
        with torch.no_grad():
            a = student_mean(self.policy, torch.as_tensor(x[None, :]))
        return np.array([float(np.clip(a.numpy().ravel()[0], -1.0, 1.0))], np.float32)


def run_round(env, expert, student: EstimateStudent, seeds, beta, rng):
    xs, ys = [], []
    for seed in seeds:
        obs, info = env.reset(seed=seed)
        expert.reset()
        student.stack.reset()
        while True:
            label = float(np.asarray(expert.act(obs, info)).ravel()[0])
            x = np.concatenate([student.stack.push(np.asarray(obs, np.float32)),
                                student.features(expert, obs)])
            xs.append(x)
            ys.append(label)
            if rng.random() < beta:
                a = label
            else:
                with torch.no_grad():
                    a = float(np.clip(student_mean(student.policy, torch.as_tensor(x[None, :]))
                                      .numpy().ravel()[0], -1.0, 1.0))
            obs, _, terminated, truncated, info = env.step(np.array([a], np.float32))
            if terminated or truncated:
                break
    return np.array(xs, np.float32), np.array(ys, np.float32)


def episodes(env, student, seeds) -> dict:
    ends = [play_episode(env, student, s) for s in seeds]
    times = [e["sim_time_s"] for e in ends if e["is_success"]]
    failures: dict[str, int] = {}
    for e in ends:
        if not e["is_success"]:
            reason = e["failure"] or "timeout"      # as evaluate.py names a truncated episode
            failures[reason] = failures.get(reason, 0) + 1
    return {"episodes": len(seeds), "successes": len(times),
            "median_start_s": float(np.median(times)) if times else None,
            "failures": failures,
            "per_episode": [{"seed": s, "success": bool(e["is_success"]),
                             "time_s": e["sim_time_s"] if e["is_success"] else None}
                            for s, e in zip(seeds, ends)]}


ORACLE = ROOT / "lg_env" / "optimal" / "data" / "evaluate_default.json"
REFERENCE = ROOT / "docs" / "results" / "evaluate_learned.json"


def score_table(paths: list[Path]) -> None:
    """Success and score IQM [95 % CI] of finished runs on their test episodes, beside energy
    shaping's and learned_robust's on the same episodes (evaluate_learned.json, --seed 0;
    learned_robust is a turning-point student, and the student on the observation alone is the
    row model:dagger_robust_seed0)."""
    from lg_env.optimal.scores import episode_score, iqm_ci95
    oracle = json.loads(ORACLE.read_text())["scenarios"]
    reference = {(r["agent"], r["scenario"]): r
                 for r in json.loads(REFERENCE.read_text())["results"]}
    runs = {p.stem: json.loads(p.read_text())["tests"] for p in paths}
    print("| starter | scenario | success | score IQM [95 % CI] |\n|---|---|---|---|")
    for sc in SCENARIOS:
        if not any(sc in tests for tests in runs.values()):
            continue
        rows = [(agent, [(e["seed"], e["outcome"] == "success", e["time_s"])
                         for e in reference[(agent, sc)]["per_episode"]])
                for agent in ("energy_shaping", "learned_robust", "model:dagger_robust_seed0")
                if (agent, sc) in reference]
        rows += [(name, [(e["seed"], e["success"], e["time_s"]) for e in tests[sc]["per_episode"]])
                 for name, tests in runs.items() if sc in tests]
        for name, episodes_ in rows:
            scores = [episode_score(oracle[sc][str(seed)]["t_opt_s"], ok, t)
                      for seed, ok, t in episodes_]
            scores = [x for x in scores if x is not None]
            point, (lo, hi) = iqm_ci95(scores)
            wins = sum(ok for _, ok, _ in episodes_)
            print(f"| {name} | {sc} | {wins}/{len(episodes_)} | {point:.3f} [{lo:.3f}, {hi:.3f}] |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scores", type=Path, nargs="+", metavar="JSON",
                    help="only print the scores of finished runs (their --json files)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", type=Path)
    ap.add_argument("--rounds", type=int, help="DAgger rounds (default: the config's)")
    ap.add_argument("--test-episodes", type=int, default=100)
    ap.add_argument("--features", choices=sorted(FEATURES), default="fits")
    ap.add_argument("--test-observer", default="energy_shaping",
                    help="the observer behind the student in the tests (an ablation: e.g. "
                         "energy_shaping_no_gas_identification); training always uses the expert")
    ap.add_argument("--scenarios", nargs="+", default=["randomized", "generalization"],
                    choices=SCENARIOS,
                    help="evaluate.py scenarios (full observation) to test the kept student on")
    ap.add_argument("--fresh-seeds", type=int, nargs="*", default=[],
                    help="also test on evaluate.py --seed N's episodes (student and energy shaping)")
    ap.add_argument("--config", type=Path, default=CONFIG, help="training config (DAgger)")
    args = ap.parse_args()
    if args.scores:
        score_table(args.scores)
        return
    if not args.config.is_file():
        raise SystemExit(f"--config {args.config}: no such file")
    features, n_features = FEATURES[args.features]
    t_start = time.perf_counter()
    torch.set_num_threads(1)
    cfg = yaml.safe_load(args.config.read_text())
    seed, k = args.seed, cfg["frame_stack"]
    torch.manual_seed(seed)
    d = cfg["dagger"]
    if args.rounds is not None:
        d["rounds"] = args.rounds
    settings = DaggerSettings(**{key: d[key] for key in d if key not in ("expert", "expert_view")},
                              validation_episodes=cfg["eval"]["n_episodes"],
                              validation_seed_start=cfg["eval"]["seed_start"])
    train_env = gym.make(cfg["env_id"], **cfg["env_kwargs"])
    u = train_env.unwrapped
    drive = DriveSettings(u.commutation, u.control_period_s, observation="full",
                          delay_periods=0)
    new_es = lambda: make_starter("energy_shaping", u.base_config, drive)  # noqa: E731
    expert = new_es()
    size = train_env.observation_space.shape[0]
    space = gym.spaces.Box(-np.inf, np.inf, (size * k + n_features,), np.float32)
    policy = ActorCriticPolicy(space, train_env.action_space, lambda _: settings.learning_rate,
                               net_arch=cfg["ppo"]["policy_kwargs"]["net_arch"])
    student = EstimateStudent(policy, size, k, new_es(), features)
    validation_env = gym.make(cfg["eval"]["env_id"], **cfg["eval"]["env_kwargs"])
    val_seeds = list(range(settings.validation_seed_start,
                           settings.validation_seed_start + settings.validation_episodes))
    rng = np.random.default_rng(seed)
    optimizer = torch.optim.Adam(policy.parameters(), lr=settings.learning_rate)
    xs, ys, history, best = [], [], [], None
    for r in range(settings.rounds):
        t0 = time.perf_counter()
        first = settings.train_seed_start + 100_000 * seed + r * settings.episodes_per_round
        x, y = run_round(train_env, expert, student,
                         list(range(first, first + settings.episodes_per_round)),
                         settings.beta0 ** r, rng)
        xs.append(x)
        ys.append(y)
        loss = fit(policy, np.concatenate(xs), np.concatenate(ys), settings, rng, optimizer)
        val = episodes(validation_env, student, val_seeds)
        rate = val["successes"] / len(val_seeds)
        history.append({"round": r, "loss": loss, "validation_success": rate,
                        "median_start_s": val["median_start_s"],
                        "wall_s": round(time.perf_counter() - t0, 1)})
        print(f"round {r}: loss {loss:.4f}, validation {rate:.0%} ({history[-1]['wall_s']} s)",
              flush=True)
        key = (rate, -(val["median_start_s"] or math.inf))
        if best is None or key > best[0]:
            best = (key, {n: t.detach().clone() for n, t in policy.state_dict().items()}, r)
    policy.load_state_dict(best[1])
    train_wall = time.perf_counter() - t_start
    from freepistonstart.benchmark import episode_seeds
    tests, fresh = {}, {}
    for sc in args.scenarios:
        env = gym.make(scenarios.get(sc).env_id)
        # the observer (and the fresh tests' energy shaping) for this scenario's drive, with
        # the nominal data, as evaluate.py builds energy shaping
        ue = env.unwrapped
        sc_drive = DriveSettings(ue.commutation, ue.control_period_s, observation="full",
                                 delay_periods=0)
        student.observer = make_starter(args.test_observer, ue.base_config, sc_drive)
        tests[sc] = episodes(env, student, episode_seeds(0, sc, args.test_episodes))
        print(f"{sc}: {tests[sc]['successes']}/{args.test_episodes} started, median "
              f"{tests[sc]['median_start_s']}, failures {tests[sc]['failures']}", flush=True)
        for base in args.fresh_seeds:
            # evaluate.py --seed base's episodes, which no table has used: the student and,
            # on the same plants, energy shaping (the teacher as shipped)
            seeds = episode_seeds(base, sc, args.test_episodes)
            fresh[f"{sc}/seed{base}"] = {"student": episodes(env, student, seeds),
                                         "energy_shaping": episodes(env, make_starter(
                                             "energy_shaping", ue.base_config, sc_drive), seeds)}
            row = fresh[f"{sc}/seed{base}"]
            print(f"{sc}, evaluate.py --seed {base}'s episodes: student "
                  f"{row['student']['successes']}/{len(seeds)}, energy shaping "
                  f"{row['energy_shaping']['successes']}/{len(seeds)}", flush=True)
    out = {"what": __doc__.splitlines()[0], "features": args.features,
           "test_observer": args.test_observer,
           "config": str(args.config.resolve().relative_to(ROOT)),
           "kept_round": best[2], "history": history,
           "train_wall_s": round(train_wall, 1), "tests": tests, "fresh_tests": fresh,
           **run_record(seed=seed, command=" ".join(["python", "-m", "research.dagger_with_estimates",
                                                     *sys.argv[1:]]))}
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
