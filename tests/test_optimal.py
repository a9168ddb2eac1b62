"""The optimal-start reference: search machinery vs a closed form, the oracle's replay, the lower
bound, the scores, the shipped solutions and bad input. No timing assertions (freepistonstart.bench)."""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from scipy import stats

import lg_env  # noqa: F401
from lg_env.config import load_plant_config
from lg_env.envs import task
from lg_env.optimal import rollout as R
from lg_env.optimal.bound import lower_bound, peak_force_n
from freepistonstart.oracle.cli import main as cli_main
from lg_env.optimal.episode import make_episode
from lg_env.optimal.scores import (episode_score, iqm, iqm_ci95, mean_ci95,
                                   paired_difference_ci95, success_ci95)
from lg_env.optimal.solutions import DATA_FILE, entry_is_current, load_file
from freepistonstart.oracle import solve_episode
from lg_env.optimal.toy import SpringMass, search_minimum_time
from lg_env.plant import layout

ROOT = Path(__file__).resolve().parents[1]


# --- the search machinery on a problem with a known answer -----------------------------------
@pytest.mark.parametrize("amplitude_in_steps", [1.0, 3.075, 5.0, 7.75])
def test_search_recovers_the_closed_form_minimum_time(amplitude_in_steps):
    """Spring-mass, ideal bounded force: the CMA-ES search over switching times finds
    T*(A) = G^-1(A k / F) / omega to 1e-6 (A in units of F / k, the growth per half period
    being 2 F / k)."""
    toy = SpringMass()
    a = amplitude_in_steps * toy.force / toy.stiffness
    t_star = toy.minimum_time(a)
    t_found, _ = search_minimum_time(toy, a)
    assert t_found == pytest.approx(t_star, rel=1e-6)


def test_closed_form_and_simulator_agree_and_greedy_is_slower():
    toy = SpringMass()
    a = 5.3 * toy.force / toy.stiffness
    t_star = toy.minimum_time(a)
    half = math.pi / toy.omega
    # the optimal control switches every half period counted back from T*
    n = int(t_star // half)
    switches = np.array([t_star - j * half for j in range(n, 0, -1)])
    assert toy.first_passage(switches, a, 1.0) == pytest.approx(t_star, rel=1e-9)
    # the greedy pump from rest (switch at every turning point: k half periods) is slower
    greedy = half * (np.arange(12) + 1.0)
    assert toy.first_passage(greedy, a, 1.0) > t_star * (1.0 + 1e-3)
    # amplitude grows by 2 F / k per half period under the greedy pump
    assert toy.minimum_time(2.0 * toy.force / toy.stiffness * 3) == pytest.approx(3 * half)


# --- the oracle on the plant ---------------------------------------------------------------------
@pytest.fixture(scope="module")
def nominal_solution():
    return solve_episode("FreePistonStart-v0", 0)


def test_oracle_start_replays_through_env_step(nominal_solution):
    r = nominal_solution
    assert r["replay_success"] is True and r["t_opt_s"] is not None
    env = gym.make("FreePistonStart-v0")
    env.reset(seed=0)
    for k, a in enumerate(r["actions"]):
        assert -1.0 <= a <= 1.0 and float(np.float32(a)) == a
        _, _, terminated, truncated, info = env.step(np.array([a], dtype=np.float32))
        if terminated or truncated:
            break
    assert k == len(r["actions"]) - 1 and info["is_success"]
    assert info["sim_time_s"] == pytest.approx(r["t_opt_s"], abs=1e-12)
    assert info["turning_points"] == r["strokes"]
    for key in ("env_id", "seed", "t_opt_s", "t_lower_bound_s", "replay_success", "strokes",
                "actions", "max_turning_point_mm", "peak_pressure_bar", "evaluations", "wall_s"):
        assert key in r
    assert len(r["fingerprint"]["config_hash"]) == 64 and r["versions"]["cma"]


def test_oracle_is_never_slower_than_energy_shaping_and_above_the_bound(nominal_solution):
    r = nominal_solution
    assert r["energy_shaping_t_s"] is not None
    assert r["t_opt_s"] <= r["energy_shaping_t_s"] + 1e-12
    assert 0.0 < r["t_lower_bound_s"] <= r["t_opt_s"]
    assert r["gap"] == pytest.approx(r["t_opt_s"] / r["t_lower_bound_s"])


def test_a_start_at_a_lower_current_limit_is_a_start_at_a_higher_one():
    """The design curves' neighbour guess: the 40 A start, scaled to the same amperes, is given
    to the 50 A search, whose answer is then never slower (the search alone found only 0.062 s
    there, against 0.045 s at 40 A: a miss that made the curve rise with the limit)."""
    from freepistonstart.design_curves import neighbour_guess
    at40 = solve_episode("FreePistonStart-v0", 0, {"plant": {"current_limit": 40.0}})
    guesses = neighbour_guess("current_limit", {"value": 40.0, "actions": at40["actions"]}, 50.0)
    at50 = solve_episode("FreePistonStart-v0", 0, {"plant": {"current_limit": 50.0}},
                         guesses=guesses)
    assert at40["t_opt_s"] is not None and at50["replay_success"]
    assert at50["t_opt_s"] <= at40["t_opt_s"] + 1e-12


def test_infeasible_plant_reports_reach_not_a_start():
    r = solve_episode("FreePistonStart60V-v0", 3, budget=600)
    assert r["t_opt_s"] is None and r["replay_success"] is False and r["actions"] is None
    assert 20.0 < r["max_turning_point_mm"] < 34.0
    assert 1.0 < r["peak_pressure_bar"] < 20.0
    assert math.isfinite(r["t_lower_bound_s"])      # the bound ignores the back-EMF


def test_cli_writes_the_json_and_a_summary(tmp_path, capsys):
    out = tmp_path / "r.json"
    assert cli_main(["--env", "FreePistonStart60V-v0", "--seed", "1", "--json", str(out),
                     "--budget", "300", "--quiet"]) == 0
    r = json.loads(out.read_text())
    assert r["env_id"] == "FreePistonStart60V-v0" and r["seed"] == 1
    assert "no start found" in capsys.readouterr().out


@pytest.mark.parametrize("argv, message", [
    (["--env", "FreePistonStart-v9", "--seed", "0"], "unknown environment id"),
    (["--env", "FreePistonStart-v0", "--seed", "-1"], "seed must be an integer in [0, 4294967295]"),
    (["--env", "FreePistonStart-v0", "--seed", str(2**40)], "seed must be an integer in"),
    (["--env", "FreePistonStart-v0", "--seed", "0", "--env-kwargs", "{bad"], "not valid JSON"),
    (["--env", "FreePistonStart-v0", "--seed", "0", "--env-kwargs",
      '{"plant": {"bus_voltage": 5000}}'], "bus_voltage"),
    (["--env", "FreePistonStart-v0", "--seed", "0", "--budget", "5"], "--budget must be in"),
    (["--env", "FreePistonStart-v0", "--seed", "0", "--leak-allowance", "1.5"],
     "--leak-allowance must be in [0, 1]"),
    (["--seed", "0"], "--env"),
])
def test_bad_input_is_one_line(argv, message, capsys):
    assert cli_main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and err.startswith("freepistonstart.oracle: error:") and "\n" not in err


def test_bad_input_no_traceback_as_a_command():
    proc = subprocess.run([sys.executable, "-m", "freepistonstart.oracle", "--env", "Nope-v0",
                           "--seed", "0"], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


# --- the lower bound -----------------------------------------------------------------------------
@pytest.mark.parametrize("commutation", ["six_step", "square_wave"])
def test_peak_force_bounds_the_plant_motor(commutation):
    """The bound's F_max is at least the motor's force anywhere in the commutation cycle, and it
    is the peak, not a loose number. Six-step: for any phase currents within the limit (the
    hexagon |i_j| <= I_max, sum zero, whose vertices are the permutations of (I, -I, 0)).
    Square wave: along its set-point patterns, and in the drive's own force at constant speed
    through every commutation, 0.25-6 m/s (the regulated phases move between patterns, not
    over the whole hexagon, whose peak is six-step's)."""
    from itertools import permutations

    from lg_env.paper.force_speed import force_at_speed
    from lg_env.plant.commutation import force_constant, phase_constants
    env = gym.make("FreePistonStart-v0", commutation=commutation)
    u = env.unwrapped
    f_max = peak_force_n(u.config, commutation)
    i_max = u.config.si["current_limit"]
    xs = np.linspace(-0.0385, 0.0385, 2001)
    if commutation == "six_step":
        vertices = set(permutations((i_max, -i_max, 0.0)))
        biggest = max(max(abs(sum(kj * ij for kj, ij in zip(phase_constants(x, u.P), i)))
                          for i in vertices) for x in xs)
    else:
        biggest = max(abs(force_constant(x, u.P)) * i_max for x in xs)
        driven = max(force_at_speed(u.config, v, commutation)["max_force_n"]
                     for v in (0.25, 1.0, 3.0, 4.5, 6.0))
        assert driven <= f_max * (1.0 + 1e-6)        # RK4's own rounding of the peak
    assert biggest <= f_max * (1.0 + 1e-9)
    assert biggest >= 0.999 * f_max


def test_lower_bound_is_below_every_recorded_start():
    """No starter in the recorded evaluate.py run (docs/results/evaluate.json, every episode
    of every agent) starts faster than the bound for its episode."""
    record = json.loads((ROOT / "docs/results/evaluate.json").read_text())
    checked = 0
    cache: dict[tuple[str, int], float] = {}
    for row in record["results"]:
        for e in row["per_episode"]:
            if e["outcome"] != "success":
                continue
            key = (row["env_id"], e["seed"])
            if key not in cache:
                ep = make_episode(row["env_id"], e["seed"])
                cache[key] = ep.lower_bound().t_lb_s
                ep.env.close()
            assert cache[key] <= e["time_s"], (row["agent"], key)
            checked += 1
    assert checked > 1000


def test_leak_allowance_holds_on_fast_and_slow_starts(nominal_solution):
    """The bound's one assumption: no trapped charge loses more than leak_allowance of its
    mass. Checked over the closed life of every charge of the oracle's start, energy
    shaping's and the slow 350 N bang-bang's (the most blow-by per charge: the slowest starter
    that still starts on the per-phase drive), nominal seed 0."""
    from freepistonstart.agents.catalogue import DriveSettings, make_starter
    allowance = nominal_solution["lower_bound"]["leak_allowance"]
    ep = make_episode("FreePistonStart-v0", 0)
    env, u = ep.env, ep.env.unwrapped
    P = ep.P
    port_charge = P[layout.P_RHO_A] * P[layout.P_AREA] * (
        P[layout.P_XTDC] + P[layout.P_CLEAR] - P[layout.P_XPORT])
    drive = DriveSettings(u.commutation, u.control_period_s, ep.window_mm)
    oracle = iter(nominal_solution["actions"])
    players = {"optimal": lambda obs, info: np.array([next(oracle, 0.0)], np.float32),
               "energy_shaping": make_starter("energy_shaping", u.base_config, drive).act,
               "bang_bang_350n": make_starter("bang_bang_350n", u.base_config, drive).act}
    for name, act in players.items():
        obs, info = env.reset(seed=0)
        S = u.S
        charge = [S[layout.S_M1], S[layout.S_M2]]
        closed = [S[layout.S_X] > P[layout.P_XPORT], -S[layout.S_X] > P[layout.P_XPORT]]
        worst = 0.0
        while True:
            obs, _, terminated, truncated, info = env.step(act(obs, info))
            for j, (slot, s) in enumerate(((layout.S_M1, 1.0), (layout.S_M2, -1.0))):
                now = s * S[layout.S_X] > P[layout.P_XPORT]
                if now and not closed[j]:
                    charge[j] = port_charge          # ambient gas trapped at the port
                if now:
                    worst = max(worst, 1.0 - S[slot] / charge[j])
                closed[j] = now
            if terminated or truncated:
                break
        assert info["is_success"], name
        assert 0.01 < worst < allowance, name


def test_the_bound_without_the_leak_assumption_is_the_cogging_only_bound_and_lower():
    """leak_allowance = 1 (no floor on any charge's mass): the potential floor is the cogging
    energy alone, so the bound holds for every controller; it lies below the default one, and
    the bound falls as the allowance grows (less assumed, less claimed)."""
    from lg_env.optimal.bound import RelaxedPlant
    ep = make_episode("FreePistonStartRandomized-v0", 3)
    u = ep.env.unwrapped
    lo, hi = ep.window_mm
    rp = RelaxedPlant.from_config(u.config, u.commutation)
    x = np.linspace(-hi * 1e-3, hi * 1e-3, 501)
    assert np.array_equal(rp.potential_floor(x, (0.0, 0.0)), rp.cogging_energy(x))
    bounds = [ep.lower_bound(a).t_lb_s for a in (0.0, 0.3, 0.6, 1.0)]
    assert all(a > b for a, b in zip(bounds, bounds[1:])) and bounds[-1] > 0.0
    ep.env.close()


@pytest.mark.parametrize("bus_v, commutation, drive", [
    (40.0, "six_step", "current"), (60.0, "six_step", "current"),
    (60.0, "square_wave", "current"), (150.0, "six_step", "current"),
    (60.0, "six_step", "voltage")])
def test_the_bus_power_cap_holds_at_every_step(bus_v, commutation, drive):
    """The premise of the bound's power cap (lg_env/optimal/bound.py): at every control step the
    bus energy less the copper loss, and so the motor's work, is at most P_cap t, and the
    power's mean over each step at most P_cap (the pointwise claim: measured up to 0.77 of it
    at 60 V); under commands that pump (full set point with the motion) and random ones."""
    from lg_env.optimal.bound import power_cap_w
    rng = np.random.default_rng(int(bus_v))
    for pump in (True, False):
        env = gym.make("FreePistonStart-v0", plant={"bus_voltage": bus_v}, drive=drive,
                       commutation=commutation, time_limit_s=0.6)
        u = env.unwrapped
        env.reset(seed=int(bus_v))
        cap = power_cap_w(u.config, drive)
        r = u.config.si["phase_resistance"]
        steps, worst, last = 0, 0.0, (0.0, 0.0)
        while True:
            v = u.S[layout.S_V]
            a = np.sign(v) if pump and v != 0.0 else rng.uniform(-1.0, 1.0)
            a *= 0.3 if drive == "voltage" else 1.0       # a duty of 0.3 trips only at speed
            _, _, terminated, truncated, _ = env.step(np.array([a], dtype=np.float32))
            t = u.S[layout.S_T]
            supplied = u.S[layout.S_EBUS] - r * u.S[layout.S_I2]
            # the step's mean of p_bus - R sum i^2 (the pointwise claim, averaged), and the
            # integrals the bound uses
            worst = max(worst, (supplied - last[1]) / (cap * (t - last[0])),
                        supplied / (cap * t), u.S[layout.S_WMOT] / (cap * t))
            last = (t, supplied)
            steps += 1
            if terminated or truncated:
                break
        assert worst <= 1.0 and steps > 50, (pump, steps, worst)
        env.close()


def test_power_cap_formula_and_where_it_moves_the_bound():
    """P_cap = V I - 1.5 R I^2 while the vertex 2 V / (3 R) lies beyond 2 I, else V^2 / (6 R);
    none for the ideal force drive. It leaves the 150 V bound as it was and raises the 60 V
    one, as the shipped solutions record (python -m freepistonstart.oracle.restamp --rebound)."""
    from lg_env.optimal.bound import power_cap_w
    cfg = load_plant_config()
    assert power_cap_w(cfg) == pytest.approx(150.0 * 34.0 - 1.5 * 0.5 * 34.0 ** 2)
    assert power_cap_w(cfg.replace(bus_voltage=40.0)) == pytest.approx(40.0 ** 2 / 3.0)
    assert power_cap_w(cfg, "force") == float("inf")
    with pytest.raises(ValueError, match="drive must be"):
        power_cap_w(cfg, "hydraulic")
    window = (0.034, 0.0355)
    for bus_v, moves in ((150.0, False), (60.0, True)):
        c = cfg.replace(bus_voltage=bus_v)
        capped = lower_bound(c, "six_step", 0.01, window).t_lb_s
        uncapped = lower_bound(c, "six_step", 0.01, window, drive="force").t_lb_s
        assert (capped > uncapped) if moves else (capped == uncapped)


# --- scores --------------------------------------------------------------------------------------
def test_scores_failed_zero_oracle_one_undefined_without_oracle():
    assert episode_score(0.07, False, 2.0) == 0.0
    assert episode_score(0.07, True, 0.07) == 1.0
    assert episode_score(0.07, True, 0.14) == pytest.approx(0.5)
    assert episode_score(None, True, 0.1) is None and episode_score(None, False, 2.0) is None
    with pytest.raises(ValueError, match="t_agent_s"):
        episode_score(0.07, True, 0.0)


def test_score_interval_stays_within_the_sample():
    """A percentile interval of the IQM cannot leave the sample's range; scipy's rounding put
    4 of these 300 samples an ulp outside (a score interval up to 1.0000000000000002, above
    the oracle's own score); the interval is clipped to the sample."""
    rng = np.random.default_rng(0)
    for _ in range(300):
        x = rng.uniform(0.5, 1.0, size=rng.integers(2, 6))
        x[0] = 1.0
        point, (low, high) = iqm_ci95(x)
        assert x.min() <= low <= point <= high <= x.max()


def test_the_mean_counts_failures_the_iqm_drops():
    """Twenty failed episodes (score 0) of 100 fall in the IQM's trimmed lowest quarter: it does
    not see them; the mean does (freepistonstart/maintainer/mean_scores.py)."""
    x = np.array([0.0] * 20 + [0.9] * 80)
    assert iqm(x) == pytest.approx(0.9)
    mean, (low, high) = mean_ci95(x)
    assert mean == pytest.approx(0.72) and low <= mean <= high < 0.9
    assert mean_ci95([1.0] * 5) == (1.0, [1.0, 1.0])


def test_iqm_and_intervals_come_from_scipy():
    x = np.array([0.0, 0.5, 0.9, 0.95, 1.0, 1.0, 0.2, 0.8])
    point, (low, high) = iqm_ci95(x, seed=3)
    assert point == pytest.approx(stats.trim_mean(x, 0.25)) == pytest.approx(iqm(x))
    assert low <= point <= high and 0.0 <= low and high <= 1.0
    assert iqm_ci95([1.0] * 5) == (1.0, [1.0, 1.0])
    ci = stats.binomtest(63, 100).proportion_ci(0.95, method="exact")
    assert success_ci95(63, 100) == pytest.approx([ci.low, ci.high])
    assert success_ci95(100, 100)[1] == 1.0 and success_ci95(0, 100)[0] == 0.0
    with pytest.raises(ValueError):
        success_ci95(3, 2)


def test_a_paired_interval_sees_a_small_difference_the_plant_spread_hides():
    """Two starters on the same 100 plants, b 1 % slower than a on every one, the plants'
    scores spread over 0.7-1.0: each one's IQM interval overlaps the other's, the paired
    interval of the difference lies above zero and holds the true 1 %."""
    rng = np.random.default_rng(1)
    a = rng.uniform(0.7, 1.0, 100)
    b = a * 0.99
    (ia, (la, ha)), (ib, (lb, hb)) = iqm_ci95(a), iqm_ci95(b)
    assert la < hb and lb < ha                          # unpaired: the intervals overlap
    d, (low, high) = paired_difference_ci95(a, b)
    assert d == pytest.approx(ia - ib)
    assert 0.0 < low <= d <= high and low < 0.01 * iqm(a) < high
    assert paired_difference_ci95(b, a)[1][1] < 0.0
    dm, (lm, hm) = paired_difference_ci95(a, b, "mean")
    assert dm == pytest.approx(np.mean(a - b)) and 0.0 < lm <= dm <= hm


def test_a_paired_interval_of_a_starter_with_itself_is_zero():
    x = np.random.default_rng(2).uniform(0.5, 1.0, 50)
    assert paired_difference_ci95(x, x) == (0.0, [0.0, 0.0])
    assert paired_difference_ci95([1.0] * 5, [0.5] * 5) == (0.5, [0.5, 0.5])


@pytest.mark.parametrize("a, b, statistic, message", [
    ([1.0, 0.9], [1.0], "iqm", "two equal, non-empty 1-D samples"),
    ([], [], "iqm", "two equal, non-empty 1-D samples"),
    ([1.0], [0.9], "median", "statistic must be 'iqm' or 'mean', got 'median'"),
])
def test_bad_paired_input_is_named(a, b, statistic, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        paired_difference_ci95(a, b, statistic)


# --- shipped solutions ---------------------------------------------------------------------------
def test_shipped_solutions_are_current_and_replay():
    """Every shipped entry matches this code and its episode, and its actions start the engine
    at the recorded time (compiled replay); one per scenario also through env.step."""
    from lg_env.scenarios import SCENARIOS
    data = load_file(DATA_FILE)
    scenarios = data["scenarios"]
    assert set(scenarios) == set(SCENARIOS)
    for sc, entries in scenarios.items():
        assert len(entries) == data["episodes"]
        spec = SCENARIOS[sc]
        oracle_env = gym.make(spec.env_id, **spec.oracle_env_kwargs)
        env = gym.make(spec.env_id)            # the scenario's own (sensing moves no plant)
        for k, (seed, entry) in enumerate(entries.items()):
            assert entry_is_current(entry, spec.env_id, int(seed), oracle_env,
                                    spec.oracle_env_kwargs), (sc, seed)
            if entry["t_opt_s"] is not None:
                assert entry["t_lower_bound_s"] <= entry["t_opt_s"]
                assert entry["energy_shaping_t_s"] is None or (
                    entry["t_opt_s"] <= entry["energy_shaping_t_s"] + 1e-12)
            if k == 0 and entry["actions"] is not None:
                env.reset(seed=int(seed))
                for a in entry["actions"]:
                    _, _, term, trunc, info = env.step(np.array([a], dtype=np.float32))
                    if term or trunc:
                        break
                assert info["is_success"] and info["sim_time_s"] == pytest.approx(
                    entry["t_opt_s"], abs=1e-12)


def test_a_stale_or_broken_entry_is_refused():
    data = load_file(DATA_FILE)
    seed, entry = next(iter(data["scenarios"]["nominal"].items()))
    assert entry_is_current(entry, "FreePistonStart-v0", int(seed))
    stale = dict(entry, fingerprint=dict(entry["fingerprint"], config_hash="0" * 64))
    assert not entry_is_current(stale, "FreePistonStart-v0", int(seed))
    broken = dict(entry, actions=[0.0] * len(entry["actions"]))
    assert not entry_is_current(broken, "FreePistonStart-v0", int(seed))
    # another seed's episode has another fingerprint
    other = next(s for s in data["scenarios"]["nominal"] if s != seed)
    assert not entry_is_current(entry, "FreePistonStart-v0", int(other))


def test_replay_kernel_matches_env_step_outcomes():
    ep = make_episode("FreePistonStart-v0", 11)
    stats_out = np.zeros(R.N_STATS)
    outcome, steps, _ = R.replay(ep.S0, ep.P, ep.T, ep.n_substeps, np.ones(300), stats_out)
    env = gym.make("FreePistonStart-v0")
    env.reset(seed=11)
    for k in range(300):
        _, _, term, trunc, info = env.step(np.array([1.0], dtype=np.float32))
        if term or trunc:
            break
    assert steps == k + 1 and outcome == task.OVER_COMPRESSION
    assert info["failure"] == "over_compression"
    assert stats_out[R.ST_PEAK_P_BAR] >= info["peak_pressure_bar"]


@pytest.mark.parametrize("env_id, seeded", [("FreePistonStartSquareWave-v0", True),
                                            ("FreePistonStart-v0", False)])
def test_the_oracle_also_searches_from_energy_shapings_farther_first_start(env_id, seeded):
    """Where energy shaping's planned first push is the nearer head (square wave), the
    farther-first sequence, its rule before, seeds a search too (no start found from it is
    lost); where the plan is the farther head (six-step) the search is as it was."""
    messages: list[str] = []
    r = solve_episode(env_id, 0, budget=600, progress=messages.append)
    assert r["replay_success"]
    searched = any("from energy_shaping_farther_first" in m for m in messages)
    assert searched is seeded
    if seeded:
        assert r["t_opt_s"] <= r["energy_shaping_t_s"] + 1e-12
