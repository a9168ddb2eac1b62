"""The lower bound (lg_env/optimal/bound.py): no start beats it, it is at least the free-mass
bound, it moves the right way with the plant, and its premises hold on replayed starts."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import lg_env  # noqa: F401
from lg_env.config import load_plant_config
from lg_env.optimal.bound import (_motor_peak_cells, free_mass_lower_bound, lower_bound,
                                  peak_force_n, search_lower_bound)
from lg_env.optimal.episode import make_episode
from lg_env.optimal.solutions import load_file
from lg_env.plant import layout
from lg_env.scenarios import SCENARIOS

WINDOW = (0.034, 0.0355)
SHIPPED = load_file()["scenarios"]


def _episode(scenario: str, seed: int):
    sc = SCENARIOS[scenario]
    return make_episode(sc.env_id, seed, sc.oracle_env_kwargs)


def _play(ep, act):
    """Run a controller act(obs, info, S) through env.step after reset(seed): (success, time,
    the per-step (x before, x after, motor work before, after, turning points before, after))."""
    env, u = ep.env, ep.env.unwrapped
    obs, info = env.reset(seed=ep.seed)
    steps = []
    while True:
        x0, w0, n0 = u.S[layout.S_X], u.S[layout.S_WMOT], u.S[layout.S_TP_COUNT]
        a = np.asarray(act(obs, info, u.S), dtype=np.float32).reshape(1)
        obs, _, terminated, truncated, info = env.step(a)
        steps.append((x0, u.S[layout.S_X], w0, u.S[layout.S_WMOT], n0, u.S[layout.S_TP_COUNT]))
        if terminated or truncated:
            return bool(info["is_success"]), float(info["sim_time_s"]), steps


def _replay(actions):
    it = iter(actions)
    return lambda obs, info, S: next(it, 0.0)


@pytest.mark.parametrize("scenario", [s for s in ("nominal", "randomized", "square_wave",
                                                   "generalization", "rig") if s in SHIPPED])
def test_bound_is_below_every_shipped_start(scenario):
    """Every tenth shipped oracle solution of the scenario: its recorded T_opt is at or above
    the bound (python -m lg_env.optimal.bound --report checks all of them)."""
    checked = 0
    for k, (seed, entry) in enumerate(SHIPPED[scenario].items()):
        if k % 10 or not entry.get("t_opt_s"):
            continue
        ep = _episode(scenario, int(seed))
        lb = ep.lower_bound()
        assert lb.t_lb_s <= entry["t_opt_s"], (scenario, seed, lb, entry["t_opt_s"])
        checked += 1
        ep.env.close()
    assert checked >= 8


@pytest.mark.parametrize("scenario, index", [("nominal", 0), ("nominal", 7),
                                             ("randomized", 3), ("square_wave", 1),
                                             ("generalization", 5)])
def test_replayed_starts_are_not_faster_than_the_bound(scenario, index):
    """The shipped actions replayed through env.step (the true time, whatever the file says),
    and energy shaping's and the full-current bang-bang's starts on the same episode."""
    from agents.catalogue import DriveSettings, make_starter
    seed, entry = list(SHIPPED[scenario].items())[index]
    ep = _episode(scenario, int(seed))
    lb = ep.lower_bound()
    u = ep.env.unwrapped
    drive = DriveSettings(u.commutation, u.control_period_s, ep.window_mm)
    players = {"oracle": _replay(entry["actions"])}
    for name in ("energy_shaping", "bang_bang_34a_halve", "bang_bang_400n"):
        starter = make_starter(name, u.base_config, drive)
        starter.reset()
        players[name] = lambda obs, info, S, st=starter: st.act(obs, info)
    started = 0
    for name, act in players.items():
        ok, t, _ = _play(ep, act)
        if ok:
            assert t >= lb.t_lb_s, (name, t, lb)
            started += 1
    assert started >= 2
    ep.env.close()


@pytest.mark.parametrize("scenario, index", [("nominal", 0), ("nominal", 1),
                                             ("randomized", 0)])
def test_perturbed_oracle_plans_are_not_faster_than_the_bound(scenario, index):
    """Deliberately aggressive starts: the shipped oracle plan made bang-bang (every command
    saturated), its switches moved by up to 3 ms each at random, some with a short
    counter-push first: every one that starts is no faster than the bound."""
    rng = np.random.default_rng(7 + index)
    seed, entry = list(SHIPPED[scenario].items())[index]
    ep = _episode(scenario, int(seed))
    lb = ep.lower_bound()
    base = np.sign(np.asarray(entry["actions"], dtype=np.float64))
    base[base == 0.0] = 1.0
    switches = np.flatnonzero(np.diff(base)) + 1
    started = 0
    for trial in range(40):
        plan = np.full(len(base) + 40, base[0])
        moved = np.sort(switches + (rng.integers(-3, 4, size=len(switches)) if trial else 0))
        for s in moved:
            plan[max(int(s), 1):] *= -1.0
        if trial % 4 == 3:                      # a counter-push of 1-4 ms first
            plan = np.concatenate([np.full(int(rng.integers(1, 5)), -base[0]), plan])
        ok, t, _ = _play(ep, _replay(plan.astype(np.float32)))
        if ok:
            assert t >= lb.t_lb_s, (t, lb)
            started += 1
    ep.env.close()
    assert started >= 1


def test_the_search_is_at_least_the_free_mass_bound_and_the_bound_is_their_maximum():
    """Both are proven; the search is the tighter one on the 150 V plants, the reported bound
    the larger of the two everywhere (the free-mass bound wins only where the bus binds)."""
    for scenario, seeds in (("nominal", range(0, 100, 20)), ("randomized", range(0, 100, 25)),
                            ("square_wave", range(0, 100, 50)),
                            ("generalization", range(0, 100, 33))):
        for k in seeds:
            seed = int(list(SHIPPED[scenario])[k])
            ep = _episode(scenario, seed)
            lb = ep.lower_bound()
            assert lb.search_t_lb_s >= lb.free_mass_t_lb_s, (scenario, seed, lb)
            assert lb.t_lb_s == max(lb.search_t_lb_s, lb.free_mass_t_lb_s)
            ep.env.close()


def test_more_current_gives_a_lower_bound_and_more_friction_a_higher_one():
    cfg = load_plant_config()
    by_current = [lower_bound(cfg.replace(current_limit=i), "six_step", 0.0, WINDOW).t_lb_s
                  for i in (25.0, 34.0, 45.0)]
    assert by_current[0] > by_current[1] > by_current[2] > 0.0
    by_friction = [search_lower_bound(cfg.replace(coulomb_friction=f), "six_step", 0.0,
                                      WINDOW)[0] for f in (80.0, 159.4, 240.0)]
    assert by_friction[0] < by_friction[1] < by_friction[2]


def test_leak_allowance_range_and_monotone():
    cfg = load_plant_config()
    bounds = [lower_bound(cfg, "six_step", 0.01, WINDOW, leak_allowance=a).t_lb_s
              for a in (0.0, 0.1, 0.3, 1.0)]
    assert all(a >= b for a, b in zip(bounds, bounds[1:])) and bounds[-1] > 0.0
    for bad in (-0.1, 1.5):
        with pytest.raises(ValueError, match="leak_allowance must be in"):
            lower_bound(cfg, "six_step", 0.0, WINDOW, leak_allowance=bad)
        with pytest.raises(ValueError, match="leak_allowance must be in"):
            free_mass_lower_bound(cfg, "six_step", 0.0, WINDOW, leak_allowance=bad)


@pytest.mark.parametrize("commutation", ["six_step", "square_wave"])
def test_motor_work_per_step_is_within_the_position_dependent_force(commutation):
    """The search's motor force F_mot(x) (below peak_force_n between commutation peaks): on
    every control step without a turning point, the motor's work is at most the largest F_mot
    over the positions the step covered times its travel; on energy shaping's start and the
    full-current bang-bang's, nominal seed 0."""
    from agents.catalogue import DriveSettings, make_starter
    ep = make_episode("FreePistonStart-v0", 0, {"commutation": commutation})
    u = ep.env.unwrapped
    f_pk = peak_force_n(u.config, commutation)
    drive = DriveSettings(u.commutation, u.control_period_s, ep.window_mm)
    checked = 0
    for name in ("energy_shaping", "bang_bang_34a_halve"):
        starter = make_starter(name, u.base_config, drive)
        starter.reset()
        _, _, steps = _play(ep, lambda obs, info, S, st=starter: st.act(obs, info))
        for x0, x1, w0, w1, n0, n1 in steps:
            if n1 != n0 or x1 == x0:
                continue
            lo, hi = min(x0, x1), max(x0, x1)
            f = float(_motor_peak_cells(u.config, commutation, np.array([lo]), np.array([hi]))[0])
            assert f <= f_pk * (1.0 + 1e-12)
            assert w1 - w0 <= f * (hi - lo) * (1.0 + 1e-6) + 1e-9, (x0, x1, w1 - w0, f)
            checked += 1
    assert checked > 50
    ep.env.close()


def test_the_bound_is_fast_enough_for_every_shipped_solution():
    """The bound is computed for every oracle solution: well under a second (a loose check,
    the machine may be busy)."""
    import time
    ep = make_episode("FreePistonStart-v0", 0)
    ep.lower_bound()
    t0 = time.perf_counter()
    ep.lower_bound()
    assert time.perf_counter() - t0 < 5.0
    ep.env.close()
