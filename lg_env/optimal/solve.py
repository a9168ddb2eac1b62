"""Solve one episode: the oracle's start, replayed through ``env.step``, with its lower bound.

    from lg_env.optimal import solve_episode
    result = solve_episode("FreePistonStart-v0", seed=0)     # a JSON-able dict

The result's keys: ``env_id``, ``env_kwargs``, ``seed``, ``x0_mm``, ``t_opt_s`` (None when no
start was found), ``t_lower_bound_s``, ``gap`` (t_opt / t_lb), ``replay_success``, ``strokes``
(turning points at success), ``actions`` (one per control period, replayable with ``env.step``
after ``env.reset(seed)``), ``max_turning_point_mm``, ``peak_pressure_bar``,
``energy_shaping_t_s``, ``strategy``, ``evaluations``, ``wall_s``, ``fingerprint``,
``versions``, ``settings``.
"""

from __future__ import annotations

import time
from dataclasses import asdict
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from lg_env.optimal.bound import DEFAULT_LEAK_ALLOWANCE
from lg_env.optimal.episode import Episode, make_episode
from lg_env.optimal.oracle import Oracle
from lg_env.optimal.provenance import fingerprint, versions

# Plan evaluations of the local searches per episode (about 3 s on one core); the global stage
# adds GlobalSettings' samples and refinements (about 12k evaluations, 4 s).
DEFAULT_BUDGET = 12_000


def energy_shaping_actions(ep: Episode, first_push: str = "planned"
                           ) -> tuple[np.ndarray, bool, float]:
    """The energy-shaping starter's episode: (actions float32, success, end time s)."""
    # Built as agents/catalogue.py builds "energy_shaping" (not through it: the catalogue also
    # lists the learned starters, which have nothing to do with the oracle's provenance).
    from freepistonstart.agents.energy_shaping import EnergyShapingStarter
    u = ep.env.unwrapped
    starter = EnergyShapingStarter(u.base_config, commutation=u.commutation,
                                   control_period_s=u.control_period_s, window_mm=ep.window_mm,
                                   first_push=first_push)
    obs, info = ep.env.reset(seed=ep.seed)
    starter.reset()
    actions = []
    while True:
        a = starter.act(obs, info)
        actions.append(float(a[0]))
        obs, _, terminated, truncated, info = ep.env.step(a)
        if terminated or truncated:
            break
    return np.array(actions, dtype=np.float32), bool(info["is_success"]), info["sim_time_s"]


def replay_in_env(ep: Episode, actions: np.ndarray) -> dict[str, Any]:
    """Play actions through env.step after env.reset(seed): what the environment says."""
    env = ep.env
    env.reset(seed=ep.seed)
    info: dict[str, Any] = {}
    max_tp = peak_p = 0.0
    for a in actions:
        _, _, terminated, truncated, info = env.step(np.array([a], dtype=np.float32))
        max_tp = max(max_tp, abs(info["last_turning_point_mm"]))
        peak_p = max(peak_p, info["peak_pressure_bar"])
        if terminated or truncated:
            break
    return {"success": bool(info.get("is_success", False)),
            "time_s": float(info.get("sim_time_s", 0.0)),
            "strokes": int(info.get("turning_points", 0)), "failure": info.get("failure"),
            "max_turning_point_mm": max_tp, "peak_pressure_bar": peak_p}


def solve_episode(env_id: str, seed: int, env_kwargs: Mapping[str, Any] | None = None, *,
                  budget: int = DEFAULT_BUDGET, margin_mm: float = 0.01,
                  leak_allowance: float = DEFAULT_LEAK_ALLOWANCE, search_seed: int = 0,
                  guesses: Sequence[tuple[str, np.ndarray]] = (),
                  progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """The fastest start found for one episode (module docstring for the keys); ``guesses``:
    (label, actions) candidates the answer is never slower than (Oracle.solve)."""
    wall0 = time.perf_counter()
    ep = make_episode(env_id, seed, env_kwargs)
    say = progress or (lambda message: None)
    say(f"{env_id} seed {seed}: x0 = {ep.x0_mm:+.2f} mm; energy shaping ...")
    es_actions, es_ok, es_time = energy_shaping_actions(ep)
    say(f"  energy shaping: {'start at %.3f s' % es_time if es_ok else 'no start'}; "
        f"searching (budget {budget} evaluations) ...")
    oracle = Oracle(ep, margin_mm=margin_mm, budget_evaluations=budget, seed=search_seed,
                    progress=say)
    # Where energy shaping's planned first push is not toward the farther head, the
    # farther-first sequence seeds a search too: both first pushes are starting points.
    farther, _, _ = energy_shaping_actions(ep, first_push="farther")
    alternatives = ([("energy_shaping_farther_first", farther)]
                    if not np.array_equal(farther, es_actions) else [])
    found = oracle.solve((es_actions, es_ok), guesses, alternatives)
    bound = ep.lower_bound(leak_allowance)
    result: dict[str, Any] = {
        "env_id": env_id, "env_kwargs": dict(env_kwargs or {}), "seed": ep.seed,
        "x0_mm": ep.x0_mm, "t_lower_bound_s": bound.t_lb_s,
        "lower_bound": {"f_max_n": bound.f_max_n, "leak_allowance": bound.leak_allowance,
                        "turning_point_mm": bound.turning_point_mm,
                        "power_cap_w": (None if bound.power_cap_w == float("inf")
                                        else bound.power_cap_w)},
        "energy_shaping_t_s": es_time if es_ok else None,
        "strategy": found["strategy"], "evaluations": found["evaluations"],
    }
    if found["actions"] is not None:
        actions = found["actions"]
        check = replay_in_env(ep, actions)
        result.update(t_opt_s=check["time_s"] if check["success"] else None,
                      replay_success=check["success"], strokes=check["strokes"],
                      actions=[float(a) for a in actions],
                      max_turning_point_mm=check["max_turning_point_mm"],
                      peak_pressure_bar=check["peak_pressure_bar"])
    else:
        result.update(t_opt_s=None, replay_success=False, strokes=None, actions=None,
                      max_turning_point_mm=found["max_turning_point_mm"],
                      peak_pressure_bar=found["peak_pressure_bar"])
    t_opt = result["t_opt_s"]
    result["gap"] = t_opt / bound.t_lb_s if t_opt and bound.t_lb_s > 0 else None
    result["fingerprint"] = fingerprint(env_id, result["env_kwargs"], ep.S0, ep.P, ep.T)
    result["versions"] = versions()
    result["settings"] = {"budget": budget, "margin_mm": margin_mm, "search_seed": search_seed,
                          "leak_allowance": leak_allowance,
                          "global_stage": asdict(oracle.global_settings)}
    result["wall_s"] = time.perf_counter() - wall0
    ep.env.close()
    return result
