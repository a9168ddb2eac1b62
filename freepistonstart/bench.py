"""Speed benchmarks, each against a peer measured in the same run (ratios travel, seconds don't).

    python -m freepistonstart.bench --json bench.json              # everything (~3 min on 2 cores)
    python -m freepistonstart.bench --only single --only vector    # parts only
    python -m freepistonstart.bench --quick --json /tmp/b.json     # a tiny smoke run

single  gym.make("FreePistonStart-v0") vs gym.make("Pendulum-v1"): steps/s with pre-sampled
        random actions (resets included, as in training).
vector  the batched FreePistonStart (gym.make_vec, one compiled call for all N) vs CartPole-v1's
        native vector env at the same N, and vs SyncVectorEnv over single FreePistonStart envs:
        sub-env steps/s; with the integrator's RK4 steps per sub-env step (S_RK4) and what one
        RK4 step would have to cost to match CartPole. The target is batched >= 5x SyncVectorEnv
        at N = 256 (the CartPole target was withdrawn: out of reach at full fidelity).
ppo     PPO training frames/s, hyperparameters read from the training configs:
        configs/train/ppo.yaml with the batched SB3 adapter vs with DummyVecEnv of single
        FreePistonStart envs (same seed: identical weights) vs on Pendulum-v1 (DummyVecEnv);
        configs/train/ppo_wide.yaml (many batched envs, larger minibatches: what batching is
        for); and the wide layout with the default's updates (what batching alone gives).
        Each FreePistonStart policy is then validated on held-out nominal reset seeds
        (success rate, median start). --ppo-steps 1000000 compares the learning results too.

oracle  the oracle (freepistonstart.oracle) solving the nominal episode (reset seed --seed) vs one
        episode of the energy-shaping starter on the same episode, same run: the ratio of wall
        times (target: the oracle within 10 s on one core).

Timing: a warm-up (numba compile, caches) first; the single and vector figures are the best of
``--repeats`` repeats (the least disturbed by other load on the machine; the median is recorded
too), with the peer measured interleaved with ours. PPO runs are timed once each, after a warm-up.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import statistics
import sys
import time
from pathlib import Path
from typing import Any, Callable

import gymnasium as gym
import numpy as np

import lg_env  # noqa: F401  (registers the environments)
from lg_env.plant import layout
from lg_env.tools.run_record import machine_info
from lg_env.tools import atomic_files

PARTS = ("single", "vector", "ppo", "oracle")
# PPO runs read their hyperparameters from the training configs (default: the repository's).
TRAIN_CONFIGS = Path(__file__).resolve().parents[1] / "configs" / "train"


# --- measurement helpers ----------------------------------------------------------------------
def best_and_median(rates: list[float], cpu_rates: list[float]) -> dict[str, Any]:
    """Wall-clock rates (headline: best) and the same work per CPU second of this process
    (less sensitive to other processes on a shared machine)."""
    return {"best": max(rates), "median": statistics.median(rates), "all": rates,
            "cpu_time_best": max(cpu_rates), "cpu_time_median": statistics.median(cpu_rates)}


def rates(n: int, wall0: float, cpu0: float) -> tuple[float, float]:
    """(work per wall second, work per CPU second of this process) since (wall0, cpu0)."""
    return (n / (time.perf_counter() - wall0),
            n / max(time.process_time() - cpu0, 1e-9))


def time_single(env_id: str, n_steps: int, seed: int) -> Callable[[], tuple[float, float]]:
    """A timer: steps/s of n_steps pre-sampled random actions on gym.make(env_id)."""
    env = gym.make(env_id)
    env.reset(seed=seed)
    env.action_space.seed(seed)
    actions = [env.action_space.sample() for _ in range(n_steps)]

    def run() -> tuple[float, float]:
        step, reset = env.step, env.reset
        wall0, cpu0 = time.perf_counter(), time.process_time()
        for a in actions:
            _, _, terminated, truncated, _ = step(a)
            if terminated or truncated:
                reset()
        return rates(n_steps, wall0, cpu0)

    return run


def time_vector(make: Callable[[], Any], n_iters: int,
                seed: int) -> Callable[[], tuple[float, float]]:
    """A timer: sub-env steps/s of a Gymnasium vector env over n_iters pre-sampled batches."""
    envs = make()
    envs.reset(seed=seed)
    envs.action_space.seed(seed)
    actions = [envs.action_space.sample() for _ in range(n_iters)]
    for a in actions[:min(20, n_iters)]:   # warm-up
        envs.step(a)

    def run() -> tuple[float, float]:
        step = envs.step
        wall0, cpu0 = time.perf_counter(), time.process_time()
        for a in actions:
            step(a)
        return rates(n_iters * envs.num_envs, wall0, cpu0)

    return run


def rk4_steps_per_step(n: int, n_iters: int, seed: int, **env_kwargs: Any) -> float:
    """Mean RK4 steps per sub-env step of the batched env over the timer's pre-sampled actions
    (same seed): the integrator's work per control period, 4 RHS evaluations each."""
    envs = gym.make_vec("FreePistonStart-v0", num_envs=n, **env_kwargs)
    envs.reset(seed=seed)
    envs.action_space.seed(seed)
    total = 0.0
    for a in [envs.action_space.sample() for _ in range(n_iters)]:
        envs.step(a)
        total += float(envs.unwrapped.S[:, layout.S_RK4].sum())
    return total / (n_iters * n)


def interleaved(timers: dict[str, Callable[[], tuple[float, float]]],
                repeats: int) -> dict[str, dict]:
    """Repeat every timer `repeats` times, alternating between them (shared load hits all)."""
    measured: dict[str, list[tuple[float, float]]] = {name: [] for name in timers}
    for _ in range(repeats):
        for name, run in timers.items():
            measured[name].append(run())
    return {name: best_and_median([w for w, _ in m], [c for _, c in m])
            for name, m in measured.items()}


# --- the three parts --------------------------------------------------------------------------
def bench_single(args) -> dict[str, Any]:
    timers = {"freepiston": time_single("FreePistonStart-v0", args.steps, args.seed),
              "pendulum": time_single("Pendulum-v1", args.steps, args.seed)}
    for run in timers.values():
        run()   # warm-up
    r = interleaved(timers, args.repeats)
    fp, pe = r["freepiston"]["best"], r["pendulum"]["best"]
    return {"freepiston_steps_per_s": fp, "pendulum_steps_per_s": pe, "ratio": fp / pe,
            "steps_per_repeat": args.steps, "repeats": args.repeats, "detail": r}


def bench_vector(args) -> dict[str, Any]:
    rows = []
    for n in args.num_envs:
        iters = max(10, args.vector_steps // n)
        sync_iters = max(5, args.vector_steps // (4 * n))
        timers = {
            "freepiston": time_vector(lambda: gym.make_vec("FreePistonStart-v0", num_envs=n),
                                      iters, args.seed),
            "cartpole": time_vector(lambda: gym.make_vec(
                "CartPole-v1", num_envs=n, vectorization_mode="vector_entry_point"),
                iters, args.seed),
            "freepiston_sync": time_vector(lambda: gym.make_vec(
                "FreePistonStart-v0", num_envs=n, vectorization_mode="sync"),
                sync_iters, args.seed),
            # the same batched env on numba's threads (all cores): what parallel=True buys
            "freepiston_parallel": time_vector(lambda: gym.make_vec(
                "FreePistonStart-v0", num_envs=n, parallel=True), iters, args.seed),
        }
        r = interleaved(timers, args.repeats)
        fp, cp, sy, par = (r[k]["best"] for k in ("freepiston", "cartpole", "freepiston_sync",
                                                  "freepiston_parallel"))
        rk4 = rk4_steps_per_step(n, iters, args.seed)
        rows.append({"num_envs": n, "freepiston_steps_per_s": fp, "cartpole_steps_per_s": cp,
                     "ratio": fp / cp, "freepiston_sync_steps_per_s": sy,
                     "batched_over_sync": fp / sy, "freepiston_parallel_steps_per_s": par,
                     "parallel_ratio": par / cp, "iterations": iters,
                     "sync_iterations": sync_iters,
                     # the cost model behind the ratio: what one RK4 step costs us, and what it
                     # would have to cost to match CartPole's sub-env step time at this N
                     "rk4_steps_per_step": rk4, "ns_per_rk4_step": 1e9 / fp / rk4,
                     "cartpole_ns_per_step": 1e9 / cp, "rk4_budget_ns_at_cartpole": 1e9 / cp / rk4,
                     "detail": r})
        print(f"  vector N={n}: done", file=sys.stderr)
    return {"repeats": args.repeats, "results": rows}


def training_module():
    """The training library (agents.training): the PPO runs are built by the load_config,
    make_training_env and make_model that train.py's runs use, and the success rate is their
    validation loop, so the benchmark measures exactly what training runs."""
    from freepistonstart.agents import training
    return training


def ppo_setup(train, path: Path, seed: int, quick: bool) -> dict[str, Any]:
    """The resolved training config (agents.training.load_config, as train.py) with the bench's seed; "config" is
    its path. --quick shrinks the rollout to a smoke test (n_envs / 8 envs, at least 2;
    2048 / 64 = 32 frames per rollout) keeping the layout's shape."""
    cfg = train.load_config(path, {"seed": seed})
    if quick:
        ppo = cfg["ppo"]
        rollout = cfg["n_envs"] * ppo["n_steps"]
        cfg["n_envs"] = max(2, cfg["n_envs"] // 8)
        ppo["n_steps"] = max(1, rollout // 64 // cfg["n_envs"])
        ppo["batch_size"] = min(ppo["batch_size"], cfg["n_envs"] * ppo["n_steps"])
    return {"config": shown_path(path), **cfg}


def shown_path(path: Path) -> str:
    """A path as recorded in result files: relative to the repository if inside it (results
    then compare across checkouts), else in full."""
    try:
        return str(path.resolve().relative_to(TRAIN_CONFIGS.parents[1]))
    except ValueError:
        return str(path.resolve())


def gradient_steps(model) -> int:
    """Minibatch updates done so far: SB3's _n_updates counts epochs, each of
    ceil(rollout / batch_size) minibatches (no target_kl here to cut an epoch short)."""
    return model._n_updates * -(-model.n_envs * model.n_steps // model.batch_size)


def bench_ppo(args) -> dict[str, Any]:
    import torch
    from stable_baselines3.common.callbacks import BaseCallback

    train = training_module()

    class PhaseTimer(BaseCallback):
        """Wall time inside collect_rollouts (env steps + policy inference) vs the rest."""

        def __init__(self) -> None:
            super().__init__()
            self.rollout_s, self.rollout_cpu_s, self._t0, self._c0 = 0.0, 0.0, 0.0, 0.0
            self.episodes = 0

        def _on_rollout_start(self) -> None:
            self._t0, self._c0 = time.perf_counter(), time.process_time()

        def _on_rollout_end(self) -> None:
            self.rollout_s += time.perf_counter() - self._t0
            self.rollout_cpu_s += time.process_time() - self._c0

        def _on_step(self) -> bool:
            self.episodes += int(np.sum(self.locals["dones"]))
            return True

    default = ppo_setup(train, args.ppo_config, args.seed, args.quick)
    wide = ppo_setup(train, args.ppo_wide_config, args.seed, args.quick)
    torch.set_num_threads(default["torch_threads"])
    # "wide, same updates": the wide layout's envs with the default's rollout size, minibatch,
    # epochs and learning rate, so the same gradient steps per frame: what batching alone gives.
    same = {**default, "n_envs": wide["n_envs"], "vec_env": "batched",
            "ppo": {**default["ppo"], "n_steps": max(1, default["n_envs"] * default["ppo"]["n_steps"]
                                                     // wide["n_envs"])}}
    setups = {"freepiston_batched": {**default, "vec_env": "batched"},
              "freepiston_dummy": {**default, "vec_env": "dummy"},
              "pendulum_dummy": {**default, "vec_env": "dummy", "env_id": "Pendulum-v1",
                                 "env_kwargs": {}},
              "freepiston_batched_wide_same_updates": same,
              "freepiston_batched_wide": {**wide, "vec_env": "batched"}}
    runs, models = {}, {}
    for name, setup in setups.items():
        warm = train.make_model(setup, train.make_training_env(setup), None)
        warm.learn(setup["ppo"]["n_steps"] * warm.n_envs)   # warm-up: numba, torch kernels
        model = train.make_model(setup, train.make_training_env(setup), None)
        timer = PhaseTimer()
        t0, c0 = time.perf_counter(), time.process_time()
        model.learn(args.ppo_steps, callback=timer)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        runs[name] = {"config": setup["config"], "n_envs": model.n_envs,
                      "n_steps": setup["ppo"]["n_steps"],
                      "batch_size": setup["ppo"]["batch_size"],
                      "n_epochs": setup["ppo"]["n_epochs"],
                      "learning_rate": setup["ppo"]["learning_rate"],
                      "gradient_steps": gradient_steps(model),
                      "frames": model.num_timesteps, "wall_s": wall, "cpu_s": cpu,
                      "frames_per_s": model.num_timesteps / wall,
                      "frames_per_cpu_s": model.num_timesteps / cpu,
                      "rollout_s": timer.rollout_s, "update_s": wall - timer.rollout_s,
                      "rollout_cpu_s": timer.rollout_cpu_s,
                      "update_cpu_s": cpu - timer.rollout_cpu_s,
                      "episodes_completed": timer.episodes}
        if name.startswith("freepiston"):
            buffer = list(model.ep_success_buffer)
            runs[name]["success_rate_train_last_100"] = (float(np.mean(buffer)) if buffer
                                                         else None)
            evaluation = success_rate(model, args.eval_episodes, args.seed + 10_000)
            runs[name].update({"success_rate_eval": evaluation["success_rate"],
                               "median_start_s_eval": evaluation["median_start_s"],
                               "mean_return_eval": evaluation["mean_return"],
                               "eval_stalled_episodes": evaluation["stalled_episodes"]})
            models[name] = model
        print(f"  ppo {name}: {runs[name]['frames_per_s']:.0f} frames/s", file=sys.stderr)
    a, b = (models[k].policy.state_dict() for k in ("freepiston_batched", "freepiston_dummy"))
    identical = all(torch.equal(a[k], b[k]) for k in a)
    fps = {k: v["frames_per_s"] for k, v in runs.items()}
    return {"total_timesteps": args.ppo_steps, "default_config": default,
            "wide_config": wide, "runs": runs, "identical_weights_batched_vs_dummy": identical,
            "batched_over_dummy": fps["freepiston_batched"] / fps["freepiston_dummy"],
            "batched_over_pendulum": fps["freepiston_batched"] / fps["pendulum_dummy"],
            "batched_wide_same_updates_over_dummy":
                fps["freepiston_batched_wide_same_updates"] / fps["freepiston_dummy"],
            "batched_wide_over_dummy": fps["freepiston_batched_wide"] / fps["freepiston_dummy"],
            "dummy_over_pendulum": fps["freepiston_dummy"] / fps["pendulum_dummy"]}


def bench_oracle(args) -> dict[str, Any]:
    """Wall time of one oracle solve against one energy-shaping episode (the same episode)."""
    from lg_env.optimal.episode import make_episode
    from lg_env.optimal.solve import DEFAULT_BUDGET
    from freepistonstart.oracle import energy_shaping_actions, solve_episode
    budget = 300 if args.quick else DEFAULT_BUDGET
    solve_episode("FreePistonStart-v0", args.seed, budget=300)      # warm-up: numba, caches
    ep = make_episode("FreePistonStart-v0", args.seed)
    es_times = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        energy_shaping_actions(ep)
        es_times.append(time.perf_counter() - t0)
    t0, c0 = time.perf_counter(), time.process_time()
    result = solve_episode("FreePistonStart-v0", args.seed, budget=budget)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    es = min(es_times)
    return {"oracle_wall_s": wall, "oracle_cpu_s": cpu, "energy_shaping_episode_s": es,
            "ratio": wall / es, "budget": budget, "evaluations": result["evaluations"],
            "t_opt_s": result["t_opt_s"], "energy_shaping_t_s": result["energy_shaping_t_s"],
            "t_lower_bound_s": result["t_lower_bound_s"],
            "energy_shaping_repeats": args.repeats}


def success_rate(model, episodes: int, seed: int) -> dict[str, Any]:
    """Success fraction, median time to start and mean shaped return of the deterministic policy
    on the nominal task, one episode each for the reset seeds seed ... seed + episodes - 1, in
    one batch: train.py's validation (agents.training.evaluate) on the bench's seeds."""
    train = training_module()
    venv = train.make_eval_env("FreePistonStart-v0", {}, episodes)
    vn = model.get_vec_normalize_env()
    result = train.evaluate(model, venv, list(range(seed, seed + episodes)), True,
                            None if vn is None else vn.normalize_obs,
                            getattr(model, "frame_stack", 1))
    venv.close()
    return {"success_rate": result["success_rate"], "episodes": episodes,
            "median_start_s": result["median_start_s"],
            "mean_return": result["mean_shaped_return"],
            "stalled_episodes": result["stalled_episodes"]}


# --- record and report ------------------------------------------------------------------------
def versions() -> dict[str, str | None]:
    """Package versions and the code commit (lg_env.tools.run_record, as every result file)."""
    from lg_env.tools.run_record import git_commit, package_versions
    return {**package_versions(), "git_commit": git_commit()}


def print_columns(rows: list[dict[str, Any]], columns: list[tuple[str, str, int, str]],
                  note: str) -> None:
    """A right-aligned text table: columns are (heading, key, width, format spec)."""
    print("\n " + "  ".join(f"{h:>{w}}" for h, _, w, _ in columns) + f"   {note}")
    for r in rows:
        print(" " + "  ".join(f"{r[k]:>{w}{spec}}" for _, k, w, spec in columns))


def print_report(result: dict[str, Any]) -> None:
    m = result["machine"]
    print(f"\nFreePistonStart speed  ({m['cpu_model']}, {m['logical_cores']} cores, load "
          f"{m['load_average_start'][0]:.2f} -> {m['load_average_end'][0]:.2f}; "
          f"best of {result['config']['repeats']})")
    if "single" in result:
        s = result["single"]
        print(f"\n single env    FreePistonStart {s['freepiston_steps_per_s']:>10,.0f} steps/s   "
              f"Pendulum {s['pendulum_steps_per_s']:>10,.0f} steps/s   ratio {s['ratio']:.2f}")
    if "vector" in result:
        rows = result["vector"]["results"]
        print_columns(rows, [("N", "num_envs", 5, "d"),
                             ("batched FPS", "freepiston_steps_per_s", 13, ",.0f"),
                             ("CartPole vec", "cartpole_steps_per_s", 13, ",.0f"),
                             ("ratio", "ratio", 6, ".3f"),
                             ("Sync FPS", "freepiston_sync_steps_per_s", 11, ",.0f"),
                             ("batched/sync", "batched_over_sync", 12, ".1f"),
                             ("parallel FPS", "freepiston_parallel_steps_per_s", 13, ",.0f"),
                             ("ratio", "parallel_ratio", 6, ".3f")], "(sub-env steps/s)")
        print_columns(rows, [("N", "num_envs", 5, "d"),
                             ("RK4 steps/step", "rk4_steps_per_step", 14, ".2f"),
                             ("ns per RK4 step", "ns_per_rk4_step", 15, ".1f"),
                             ("CartPole ns/step", "cartpole_ns_per_step", 16, ".1f"),
                             ("RK4 budget ns", "rk4_budget_ns_at_cartpole", 13, ".1f")],
                      "(budget: CartPole's step time / RK4 steps)")
    if "ppo" in result:
        p = result["ppo"]
        print(f"\n PPO, {p['total_timesteps']:,} frames, seed {result['seed']} "
              f"(configs: {p['default_config']['config']}, {p['wide_config']['config']})")
        for name, r in p["runs"].items():
            extra = ""
            if "success_rate_eval" in r:
                start = r["median_start_s_eval"]
                extra = (f"   eval: success {r['success_rate_eval']:.2f}, median start "
                         f"{'-' if start is None else f'{start * 1e3:.0f} ms'}, return "
                         f"{r['mean_return_eval']:+.3f}, stalled {r['eval_stalled_episodes']}")
            print(f"   {name:<37} {r['n_envs']:>3} x {r['n_steps']:<3} batch {r['batch_size']:<4} "
                  f"{r['gradient_steps']:>5} grad steps {r['frames_per_s']:>7,.0f} frames/s "
                  f"({r['frames_per_cpu_s']:>6,.0f} per CPU s)   rollouts {r['rollout_s']:6.1f} s"
                  f"   updates {r['update_s']:6.1f} s{extra}")
        print(f"   batched/dummy {p['batched_over_dummy']:.2f}   wide, same updates/dummy "
              f"{p['batched_wide_same_updates_over_dummy']:.2f}   wide/dummy "
              f"{p['batched_wide_over_dummy']:.2f}   batched/pendulum "
              f"{p['batched_over_pendulum']:.2f}   identical weights (batched vs dummy): "
              f"{p['identical_weights_batched_vs_dummy']}")


def print_oracle(result: dict[str, Any]) -> None:
    if "oracle" in result:
        o = result["oracle"]
        print(f"\n oracle  solve {o['oracle_wall_s']:.2f} s ({o['evaluations']} evaluations)   "
              f"energy-shaping episode {o['energy_shaping_episode_s'] * 1e3:.2f} ms   ratio "
              f"{o['ratio']:.0f}   (T_opt {o['t_opt_s']}, energy shaping "
              f"{o['energy_shaping_t_s']}, T_lb {o['t_lower_bound_s']:.4f} s)")


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog="python -m freepistonstart.bench", description=__doc__.split("\n")[0])
    ap.add_argument("--json", type=Path, help="write the results to this JSON file")
    ap.add_argument("--only", action="append", choices=PARTS, help="run this part (repeatable)")
    ap.add_argument("--quick", action="store_true", help="tiny budgets: a smoke test, not numbers")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--steps", type=int, default=20_000, help="single env steps per repeat")
    ap.add_argument("--vector-steps", type=int, default=200_000,
                    help="sub-env steps per repeat and N (SyncVectorEnv: a quarter)")
    ap.add_argument("--num-envs", type=int, nargs="+", default=[1, 16, 256, 1024])
    ap.add_argument("--ppo-steps", type=int, default=100_000)
    ap.add_argument("--ppo-config", type=Path, default=TRAIN_CONFIGS / "ppo.yaml",
                    help="the default training config: DummyVecEnv and batched runs")
    ap.add_argument("--ppo-wide-config", type=Path, default=TRAIN_CONFIGS / "ppo_wide.yaml",
                    help="the wide training config (many batched envs, larger minibatches)")
    ap.add_argument("--eval-episodes", type=int, default=20)
    args = ap.parse_args(argv)
    if args.quick:
        args.repeats, args.steps, args.vector_steps = 1, 300, 400
        args.num_envs = [1, 4]
        args.ppo_steps, args.eval_episodes = 64, 2
    for name in ("repeats", "steps", "vector_steps", "ppo_steps", "eval_episodes"):
        if getattr(args, name) < 1:
            raise ValueError(f"--{name.replace('_', '-')} must be >= 1, got {getattr(args, name)}")
    if min(args.num_envs) < 1:
        raise ValueError(f"--num-envs must all be >= 1, got {args.num_envs}")
    return args


def main(argv: list[str] | None = None) -> int:
    try:
        args = parse_args(argv)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    parts = args.only or list(PARTS)
    missing = [m for m in ("torch", "stable_baselines3") if importlib.util.find_spec(m) is None]
    if "ppo" in parts and missing:   # before the other parts run, not after them
        print(f"error: the ppo part needs {' and '.join(missing)}: pip install torch==2.13.0 "
              '-e ".[train]", or run --only single --only vector', file=sys.stderr)
        return 2
    if "ppo" in parts:               # a bad training config, too, before minutes of benchmark
        for flag, path in (("--ppo-config", args.ppo_config),
                           ("--ppo-wide-config", args.ppo_wide_config)):
            try:
                training_module().load_config(path, {})
            except ValueError as e:
                print(f"error: {flag} {path}: {e}", file=sys.stderr)
                return 2
    config = {k: (shown_path(v) if isinstance(v, Path) else v) for k, v in vars(args).items()}
    result: dict[str, Any] = {"machine": machine_info(), "versions": versions(),
                              "seed": args.seed, "config": config,
                              "timing": "best (max) of repeats after warm-up; median in detail; "
                                        "PPO: one timed run after a warm-up run"}
    for part in PARTS:
        if part in parts:
            print(f"running {part} ...", file=sys.stderr)
            result[part] = {"single": bench_single, "vector": bench_vector,
                            "ppo": bench_ppo, "oracle": bench_oracle}[part](args)
            if part == "single":   # the headline figures, also at the top level
                result.update({k: result["single"][k] for k in
                               ("freepiston_steps_per_s", "pendulum_steps_per_s", "ratio")})
            result["machine"]["load_average_end"] = os.getloadavg()
            result["complete"] = part == [p for p in PARTS if p in parts][-1]
            if args.json:   # after every part, so that a long run never loses finished parts
                args.json.parent.mkdir(parents=True, exist_ok=True)
                atomic_files.write_text(args.json, json.dumps(result, indent=2))
    print_report(result)
    print_oracle(result)
    if args.json:
        print(f"\nwrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
