"""The ceiling from the lower bound's argument (lg_env.optimal.ceiling): what no controller can
exceed within an episode. It must hold on every start we can replay, agree with the bound it
comes from, and say "no ceiling" where its assumption is dropped."""

from __future__ import annotations

import math

import numpy as np
import pytest

import lg_env  # noqa: F401
from lg_env.optimal.bound import RelaxedPlant
from lg_env.optimal.ceiling import ceiling, episode_ceiling, main as ceiling_main
from lg_env.optimal.episode import make_episode
from lg_env.optimal.solutions import load_file
from lg_env.optimal.solve import replay_in_env
from freepistonstart.oracle import energy_shaping_actions

SIXTY = ("bus_60v", "FreePistonStart60V-v0")


def test_no_start_we_can_replay_exceeds_the_ceiling():
    """Nominal: the shipped oracle starts with the farthest turning points (17-19 bar), replayed
    through env.step; 60 V: energy shaping's 2 s episodes, replayed. Turning point and pressure
    under the ceiling, and the ceiling under the head."""
    shipped = load_file()["scenarios"]["nominal"]
    seeds = sorted(shipped, key=lambda s: -shipped[s]["max_turning_point_mm"])[:3]
    runs = [("FreePistonStart-v0", int(s), np.array(shipped[s]["actions"], dtype=np.float32))
            for s in seeds]
    for seed in (0, 1):
        ep = make_episode(SIXTY[1], seed)
        runs.append((SIXTY[1], seed, energy_shaping_actions(ep)[0]))
        ep.env.close()
    for env_id, seed, actions in runs:
        ep = make_episode(env_id, seed)
        c = episode_ceiling(ep)
        got = replay_in_env(ep, actions)
        assert got["max_turning_point_mm"] <= c.turning_point_mm < c.head_mm
        assert got["peak_pressure_bar"] <= c.peak_pressure_bar
        ep.env.close()


def test_the_searched_60v_episodes_stay_under_their_ceilings():
    """What the oracle's search reached on the shipped 60 V episodes (no start: their largest
    turning point and peak pressure are recorded), against each episode's own ceiling."""
    shipped = load_file()["scenarios"][SIXTY[0]]
    assert len(shipped) >= 20
    for seed in sorted(shipped)[:20]:
        ep = make_episode(SIXTY[1], int(seed))
        c = episode_ceiling(ep)
        assert shipped[seed]["t_opt_s"] is None
        assert shipped[seed]["max_turning_point_mm"] <= c.turning_point_mm
        assert shipped[seed]["peak_pressure_bar"] <= c.peak_pressure_bar
        ep.env.close()


def test_the_turning_point_ceiling_sits_where_the_floor_meets_the_budget():
    """At a time limit where the ceiling lies inside the stroke (the nominal plant, 20 ms), one
    grid step beyond it the potential floor of the lightest admissible charge exceeds the gas
    energy cap; at it, it does not."""
    ep = make_episode("FreePistonStart-v0", 0)
    u = ep.env.unwrapped
    c = ceiling(u.config, u.commutation, ep.x0_mm * 1e-3, 0.02, ep.window_mm[0] * 1e-3,
                drive=u.drive)
    rp = RelaxedPlant.from_config(u.config, u.commutation)
    a = c.turning_point_mm * 1e-3
    assert 0.0 < a < rp.x_tdc + rp.clearance - 1e-3
    m_port = rp.rho_a * float(rp.volume(rp.x_port, 1.0))
    m_low = 0.7 * min(m_port, rp.rho_a * float(rp.volume(ep.x0_mm * 1e-3, 1.0)))
    assert float(rp.exergy(m_low, rp.volume(a, 1.0))) <= c.gas_energy_cap_j
    assert float(rp.exergy(m_low, rp.volume(a + 1e-6, 1.0))) > c.gas_energy_cap_j
    ep.env.close()


def test_the_ceiling_agrees_with_the_lower_bound():
    """By its time bound the relaxation can reach the window (so the ceiling at T_lb lies in
    or past it); with a tenth of that time it cannot, and the ceiling grows with time."""
    ep = make_episode("FreePistonStart-v0", 0)
    u = ep.env.unwrapped
    lo = ep.window_mm[0]
    t_lb = ep.lower_bound().t_lb_s

    def at(t: float):
        return ceiling(u.config, u.commutation, ep.x0_mm * 1e-3, t, lo * 1e-3,
                       drive=u.drive)
    assert at(t_lb).turning_point_mm >= lo
    assert at(0.1 * t_lb).turning_point_mm < lo
    times = [0.1 * t_lb, 0.5 * t_lb, t_lb, 0.1, 2.0]
    reach = [at(t).turning_point_mm for t in times]
    budget = [at(t).energy_budget_j for t in times]
    assert reach == sorted(reach) and budget == sorted(budget)
    ep.env.close()


def test_without_the_assumption_there_is_no_ceiling_short_of_the_head():
    ep = make_episode(*SIXTY[1:], 0)
    c = episode_ceiling(ep, leak_allowance=1.0)
    assert c.head_mm - c.turning_point_mm <= 1e-3 + 1e-9        # one grid step
    assert math.isinf(c.peak_pressure_bar) and c.start_needs_j == 0.0
    ep.env.close()


def test_bad_input_names_the_field(capsys):
    ep = make_episode("FreePistonStart-v0", 0)
    u = ep.env.unwrapped
    with pytest.raises(ValueError, match="leak_allowance must be in"):
        ceiling(u.config, u.commutation, 0.0, 2.0, 0.034, leak_allowance=1.5)
    with pytest.raises(ValueError, match="time_limit_s must be > 0"):
        ceiling(u.config, u.commutation, 0.0, 0.0, 0.034)
    ep.env.close()
    with pytest.raises(SystemExit) as err:
        ceiling_main(["--scenario", "moon"])
    assert err.value.code == 2 and "--scenario must be one of" in capsys.readouterr().err
