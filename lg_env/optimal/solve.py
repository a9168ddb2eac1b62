"""Solve one episode: the oracle's start, replayed through ``env.step``, with its lower bound.

The search starts from a starter's episode that its caller plays and passes in as actions
(:class:`StarterEpisode`): the benchmark's programs pass energy shaping's
(``freepistonstart.oracle.solve_episode``), so that this package needs no starter::

    from freepistonstart.oracle import solve_episode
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
from dataclasses import asdict, dataclass
from typing import Any, Callable, Mapping, Sequence

import gymnasium as gym
import numpy as np

from lg_env.optimal.bound import DEFAULT_LEAK_ALLOWANCE
from lg_env.optimal.episode import Episode, make_episode
from lg_env.optimal.oracle import Oracle
from lg_env.optimal.provenance import fingerprint, versions

# Plan evaluations of the local searches per episode (about 3 s on one core); the global stage
# adds GlobalSettings' samples and refinements (about 12k evaluations, 4 s).
DEFAULT_BUDGET = 12_000


@dataclass(frozen=True)
class StarterEpisode:
    """A starter's episode as its caller played it: ``env.reset(seed)``, then ``actions`` (one
    per control period, float32) until the episode ended, at ``time_s`` (s), a start or not."""

    actions: np.ndarray
    success: bool
    time_s: float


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
                  energy_shaping: StarterEpisode,
                  alternatives: Sequence[tuple[str, np.ndarray]] = (),
                  guesses: Sequence[tuple[str, np.ndarray]] = (),
                  env: gym.Env | None = None,
                  budget: int = DEFAULT_BUDGET, margin_mm: float = 0.01,
                  leak_allowance: float = DEFAULT_LEAK_ALLOWANCE, search_seed: int = 0,
                  progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """The fastest start found for one episode (module docstring for the keys).

    ``energy_shaping``: the energy-shaping starter's episode, a candidate as it is and the start
    of the local searches; ``alternatives``: (label, actions) of its other first-push rules,
    each a candidate and a start too; ``guesses``: (label, actions) candidates taken as they are,
    the answer is never slower than one that starts the episode (Oracle.solve). ``env``: the
    environment they were played on (made from the same id and kwargs), reused."""
    wall0 = time.perf_counter()
    ep = make_episode(env_id, seed, env_kwargs, env)
    say = progress or (lambda message: None)
    say(f"{env_id} seed {seed}: x0 = {ep.x0_mm:+.2f} mm; energy shaping: "
        f"{'start at %.3f s' % energy_shaping.time_s if energy_shaping.success else 'no start'}"
        f"; searching (budget {budget} evaluations) ...")
    oracle = Oracle(ep, margin_mm=margin_mm, budget_evaluations=budget, seed=search_seed,
                    progress=say)
    found = oracle.solve((energy_shaping.actions, energy_shaping.success), guesses,
                         alternatives)
    es_ok, es_time = energy_shaping.success, energy_shaping.time_s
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
