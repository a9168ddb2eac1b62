"""FreePistonStart-v0: API conformance, determinism, variants, endings, info, bad input."""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env

import lg_env
from lg_env.envs.drive_checks import peak_current_under_random_actions as _peak_current
from lg_env.envs.freepiston_start import FreePistonStartEnv

VARIANTS = list(lg_env.ENV_IDS)
OPTIONS = [
    {}, {"drive": "voltage"}, {"drive": "force"}, {"commutation": "square_wave"},
    {"action_type": "discrete"}, {"observation": "encoder"}, {"shaping": 1.0, "shaping_gamma": 0.99},
]


class MotionDirection:
    """The sign of the velocity; once stopped, the reverse of the last motion (+1 from rest)."""

    def __init__(self) -> None:
        self.last, self.moved = 1.0, False

    def __call__(self, v: float) -> float:
        if v != 0.0:
            self.last, self.moved = math.copysign(1.0, v), True
            return self.last
        return -self.last if self.moved else 1.0


def scripted_starter(env, seed=0, base=0.4, gain=0.1, max_steps=3000):
    """Full current until the amplitude is near, then a current proportional to the shortfall,
    always in the direction of motion (reversing when the translator stops)."""
    obs, info = env.reset(seed=seed)
    direction = MotionDirection()
    for _ in range(max_steps):
        d = direction(obs[1])
        tp = abs(info["last_turning_point_mm"])
        amp = float(np.clip(base + gain * (34.75 - tp), 0.0, 1.0)) if tp > 25.0 else 1.0
        obs, reward, terminated, truncated, info = env.step(np.array([amp * d], np.float32))
        if terminated or truncated:
            return info
    raise AssertionError("episode did not end")


def bang_bang(env, amp=1.0, seed=0, max_steps=3000):
    obs, info = env.reset(seed=seed)
    direction = MotionDirection()
    infos = []
    for _ in range(max_steps):
        obs, r, terminated, truncated, info = env.step(np.array([amp * direction(obs[1])],
                                                                np.float32))
        infos.append(info)
        if terminated or truncated:
            break
    return infos


# --- registration and conformance ---------------------------------------------------------------
def test_registered_ids_make():
    for env_id in VARIANTS:
        env = gym.make(env_id)
        assert isinstance(env.unwrapped, FreePistonStartEnv)
    assert isinstance(gym.make("lg_env:FreePistonStart-v0").unwrapped, FreePistonStartEnv)


@pytest.mark.parametrize("kwargs", OPTIONS, ids=[str(o) for o in OPTIONS])
def test_gymnasium_env_checker_without_warnings(kwargs):
    env = gym.make("FreePistonStart-v0", **kwargs)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        gym_check_env(env.unwrapped, skip_render_check=True)
    assert [str(w.message) for w in caught] == []


@pytest.mark.parametrize("env_id", VARIANTS)
def test_sb3_env_checker_without_warnings(env_id):
    sb3_env_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    env = gym.make(env_id)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sb3_env_checker.check_env(env, warn=True)
    assert [str(w.message) for w in caught] == []


def test_render_rgb_array_frame():
    env = gym.make("FreePistonStart-v0", render_mode="rgb_array")
    env.reset(seed=0)
    env.step(np.array([1.0], np.float32))
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 3     # something is drawn


def test_render_human_opens_a_window_and_closes(monkeypatch):
    """human mode draws the same frame into a pygame window (SDL's dummy driver: no screen)."""
    pygame = pytest.importorskip("pygame")
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    env = gym.make("FreePistonStart-v0", render_mode="human")
    env.reset(seed=0)                              # human mode renders on reset and every step
    for _ in range(3):
        env.step(np.array([1.0], np.float32))
    assert pygame.display.get_surface().get_size() == env.unwrapped._renderer._screen.get_size()
    env.close()
    assert not pygame.display.get_init()


# --- determinism ----------------------------------------------------------------------------------
@pytest.mark.parametrize("env_id", VARIANTS)
def test_same_seed_same_trajectory(env_id):
    actions = np.random.default_rng(3).uniform(-1, 1, (400, 1)).astype(np.float32)

    def rollout(seed):
        env = gym.make(env_id)
        obs, _ = env.reset(seed=seed)
        out = [obs]
        for a in actions:
            obs, r, te, tr, info = env.step(a)
            out.append(np.concatenate([obs, [r, info["bus_energy_j"], info["sim_time_s"]]]))
            if te or tr:
                obs, _ = env.reset()
                out.append(obs)
        return out

    a, b, c = rollout(7), rollout(7), rollout(8)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    assert not all(np.array_equal(x, y) for x, y in zip(a, c))


def test_reset_starts_at_rest_near_a_cogging_rest_position():
    env = gym.make("FreePistonStart-v0")
    period = env.unwrapped.config.values["cogging_period"]
    for seed in range(20):
        _, info = env.reset(seed=seed)
        x = info["position_mm"]
        assert info["velocity_m_s"] == 0.0 and info["current_a"] == 0.0
        assert min(abs(x - k * period) for k in (-1, 0, 1)) <= 0.5
        assert info["pressure_bar"] == pytest.approx((1.01325, 1.01325))


def test_randomized_variant_draws_plants_within_ranges():
    env = gym.make("FreePistonStartRandomized-v0")
    masses = set()
    for seed in range(5):
        env.reset(seed=seed)
        cfg = env.unwrapped.config
        for name, (lo, hi) in lg_env.scenarios.DEFAULT_RANDOMIZATION.items():
            assert lo <= cfg.values[name] <= hi
        masses.add(cfg.values["translator_mass"])
    assert len(masses) == 5


# --- every variant runs; success and each failure are reachable -----------------------------------
@pytest.mark.parametrize("kwargs", OPTIONS, ids=[str(o) for o in OPTIONS])
def test_every_option_runs_an_episode(kwargs):
    env = gym.make("FreePistonStart-v0", time_limit_s=0.3, **kwargs)
    env.reset(seed=0)
    for _ in range(400):
        _, r, te, tr, info = env.step(env.action_space.sample())
        assert np.isfinite(r)
        if te or tr:
            break
    assert te or tr


def test_success_reachable_by_a_scripted_starter():
    info = scripted_starter(gym.make("FreePistonStart-v0"))
    assert info["is_success"] and info["failure"] is None
    assert 34.0 <= abs(info["last_turning_point_mm"]) <= 35.5


def test_over_compression_by_continuous_full_current():
    info = bang_bang(gym.make("FreePistonStart-v0"))[-1]
    assert info["failure"] == "over_compression" and abs(info["last_turning_point_mm"]) > 35.5
    assert info["cost"] >= 1.0


def _just_before_a_turning_point(env, v0_m_s=5.0, lead_substeps=5):
    """Reset to mid-stroke at v0 (0 A), then coast to lead_substeps substeps before the first
    turning point (found on a copy of the state)."""
    from lg_env.plant import layout
    from lg_env.plant.integrator import advance
    u = env.unwrapped
    env.reset(seed=0, options={"x0_mm": 0.0})
    u.S[layout.S_V], u.S[layout.S_STUCK] = v0_m_s, 0.0
    probe, n = u.S.copy(), 0
    while probe[layout.S_TP_COUNT] == 0:
        advance(probe, u.P, 0.0, 1)
        n += 1
    for _ in range(n - lead_substeps):
        advance(u.S, u.P, 0.0, 1)


def test_an_over_compression_followed_by_a_turning_point_in_the_window_in_one_period():
    """A 20-ms control period can hold two turning points. The first one past the window ends
    the episode as an over-compression even when the second, later in the same period, lands
    in the window (classifying only the last two turning points of the period missed it)."""
    from lg_env.plant import layout
    from lg_env.plant.integrator import advance
    # The plant's own turning points in one 20-ms period pushed at -34 A from 1 ms before the
    # first one: it turns past +37 mm, then the push brings it round to about -36.4 mm.
    probe = gym.make("FreePistonStart-v0", control_period_ms=20.0)
    _just_before_a_turning_point(probe)
    S, P = probe.unwrapped.S, probe.unwrapped.P
    tps = []
    for _ in range(100):
        count = S[layout.S_TP_COUNT]
        advance(S, P, -34.0, 1)
        if S[layout.S_TP_COUNT] > count:
            tps.append(abs(S[layout.S_TP_LAST]) * 1e3)
    first, second = tps
    window = (second - 0.2, 0.5 * (first + second))     # second inside, first past the top
    env = gym.make("FreePistonStart-v0", control_period_ms=20.0, tdc_window_mm=window)
    _just_before_a_turning_point(env)
    _, _, terminated, _, info = env.step(np.array([-1.0], np.float32))
    assert info["turning_points"] == 2
    assert abs(info["last_turning_point_mm"]) == pytest.approx(second, abs=1e-9)
    assert terminated and info["failure"] == "over_compression"


def _swing_back_then_push(env, swing_periods: int) -> tuple[list[float], dict]:
    """From rest at +10 mm: full current toward the farther head for swing_periods, full current
    back until the translator turns, then full current along the motion until the episode
    ends. Returns the turning points (mm) and the last info."""
    env.reset(seed=0, options={"x0_mm": 10.0})
    d, tps = -1.0, []
    for k in range(300):
        if k == swing_periods:
            d = 1.0                                  # brake, then push toward the nearer head
        _, _, terminated, truncated, info = env.step(np.array([d], np.float32))
        if info["turning_points"] > len(tps):
            tps.append(info["last_turning_point_mm"])
        if len(tps) and info["velocity_m_s"] != 0.0:
            d = math.copysign(1.0, info["velocity_m_s"])
        if terminated or truncated:
            break
    return tps, info


def test_the_gas_left_at_rest_is_not_a_charge():
    """A swing back from +10 mm that never uncovers cylinder 1's port, then a push into it,
    compresses the gas left there at rest (trapped at +10 mm, not at port closing: a partial
    charge, so a low pressure at the window): that turning point does not count toward a
    start, though it and the next one, in cylinder 2 on a charge trapped at its port, are
    both in the window (counting it would end the episode there, 20 % sooner than the oracle's
    best start)."""
    env = gym.make("FreePistonStart-v0")
    tps, info = _swing_back_then_push(env, swing_periods=8)
    lo, hi = env.unwrapped.tdc_window_mm
    assert tps[0] > 0.0 and lo <= tps[1] <= hi and -hi <= tps[2] <= -lo   # the swing, then both
    assert min(tps[:2]) > -11.0            # cylinder 1's port (24 mm above BDC) never uncovered
    # the episode went on past that pair (then over-compressed: this pusher does not meter)
    assert len(tps) > 3 and info["failure"] == "over_compression"


def test_head_strike_when_the_head_is_close():
    env = gym.make("FreePistonStart-v0", plant={"head_gap": 1.5})   # head at 36.0 mm
    info = bang_bang(env)[-1]
    assert info["failure"] == "head_strike" and abs(info["position_mm"]) == pytest.approx(36.0)


def test_overcurrent_trip_in_voltage_drive():
    env = gym.make("FreePistonStart-v0", drive="voltage")
    env.reset(seed=0)
    for _ in range(100):
        _, _, te, _, info = env.step(np.array([1.0], np.float32))
        if te:
            break
    assert info["failure"] == "overcurrent_trip"
    assert info["peak_current_a"] <= 34.0 + 1e-6


def test_truncation_at_the_time_limit():
    env = gym.make("FreePistonStart-v0", time_limit_s=0.05)
    env.reset(seed=0)
    for k in range(1, 100):
        _, _, te, tr, info = env.step(np.array([0.0], np.float32))
        if te or tr:
            break
    assert tr and not te and k == 50 and info["sim_time_s"] == pytest.approx(0.05)


def test_60v_bus_cannot_reach_full_amplitude_with_full_current():
    infos = bang_bang(gym.make("FreePistonStart60V-v0"), max_steps=1000)
    peak = max(abs(i["last_turning_point_mm"]) for i in infos)
    assert 15.0 < peak < 34.0            # back-EMF caps the amplitude well short of TDC


# --- info and units -------------------------------------------------------------------------------
def test_info_keys_and_units():
    env = gym.make("FreePistonStart-v0", control_period_ms=2.0)
    _, info0 = env.reset(seed=0)
    keys = {"is_success", "sim_time_s", "position_mm", "velocity_m_s", "current_a",
            "pressure_bar", "last_turning_point_mm", "bus_energy_j", "cost", "failure",
            "peak_current_a", "peak_pressure_bar", "turning_points", "reward_task",
            "reward_shaping", "rms_current_a"}
    assert keys == set(info0)
    infos = bang_bang(env, amp=0.4, max_steps=60)
    assert infos[0]["sim_time_s"] == pytest.approx(0.002)
    assert infos[-1]["sim_time_s"] == pytest.approx(0.002 * len(infos))
    assert max(abs(i["position_mm"]) for i in infos) > 5.0            # mm, not m
    assert max(max(i["pressure_bar"]) for i in infos) > 1.5           # bar, not Pa
    assert all(i["bus_energy_j"] >= 0.0 for i in infos[:5])           # motoring draws energy
    assert infos[-1]["bus_energy_j"] > 1.0


@pytest.mark.parametrize("kwargs", [{}, {"action_type": "discrete"}, {"drive": "force"},
                                    {"commutation": "square_wave"}, {"drive": "voltage"},
                                    {"plant": {"bus_voltage": 60.0}}])
def test_phase_current_within_34_a_in_every_action_mode(kwargs):
    assert _peak_current(gym.make("FreePistonStart-v0", time_limit_s=0.5, **kwargs), 0) \
        <= 34.0 * (1 + 1e-9)


def test_a_trip_just_before_a_turning_point_stops_at_34_a():
    """Voltage drive: a trip whose linear guess falls after a turning point in the same RK4 step
    must still stop the current at 34 A (an unrefined guess lets it run to 34.018 A; action
    seed 57 of the test above)."""
    env = gym.make("FreePistonStart-v0", time_limit_s=0.5, drive="voltage")
    assert _peak_current(env, 57) <= 34.0 * (1 + 1e-9)


# --- bad input --------------------------------------------------------------------------------------
@pytest.mark.parametrize("action", [np.array([np.nan], np.float32), np.array([np.inf], np.float32),
                                    [float("-inf")]])
def test_non_finite_actions_raise(action):
    env = gym.make("FreePistonStart-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        env.step(action)


def test_out_of_range_actions_are_clipped():
    a, b = gym.make("FreePistonStart-v0"), gym.make("FreePistonStart-v0")
    a.reset(seed=0), b.reset(seed=0)
    for _ in range(20):
        oa = a.step(np.array([5.0], np.float32))[0]
        ob = b.step(np.array([1.0], np.float32))[0]
    assert np.array_equal(oa, ob)


def test_bad_action_shapes_raise():
    env = gym.make("FreePistonStart-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        env.unwrapped.step(np.array([0.1, 0.2], np.float32))
    denv = gym.make("FreePistonStart-v0", action_type="discrete")
    denv.reset(seed=0)
    with pytest.raises(ValueError, match="0, 1 or 2"):
        denv.unwrapped.step(3)


@pytest.mark.parametrize("kwargs, field", [
    ({"drive": "hydraulic"}, "drive"),
    ({"commutation": "sine"}, "commutation"),
    ({"control_period_ms": 0.3}, "substep"),
    ({"control_period_ms": -1.0}, "control_period_ms"),
    ({"time_limit_s": float("nan")}, "time_limit_s"),
    ({"tdc_window_mm": (35.5, 34.0)}, "tdc_window_mm"),
    ({"tdc_window_mm": (34.0, 39.0)}, "head strike"),
    ({"plant": {"translator_mass": -1.0}}, "translator_mass"),
    ({"plant": {"no_such_thing": 1.0}}, "no_such_thing"),
    ({"randomize": {"translator_mass": (0.1, 5.0)}}, "translator_mass"),
    ({"shaping_gamma": 1.5}, "shaping_gamma"),
    ({"bogus": 1}, "bogus"),
])
def test_bad_kwargs_raise_value_error_naming_the_field(kwargs, field):
    with pytest.raises(ValueError, match=field):
        gym.make("FreePistonStart-v0", **kwargs)


def test_the_package_version_is_the_newest_in_the_version_history():
    """pyproject.toml, lg_env.__version__ and the env docstring's history name one version."""
    import re
    from pathlib import Path
    toml = (Path(lg_env.__file__).resolve().parents[1] / "pyproject.toml").read_text()
    declared = re.search(r'^version = "([^"]+)"', toml, re.M).group(1)
    history = re.findall(r"FreePistonStart (\d+\.\d+\.\d+)", FreePistonStartEnv.__doc__)
    newest = max(history, key=lambda v: tuple(int(p) for p in v.split(".")))
    assert declared == lg_env.__version__ == newest
