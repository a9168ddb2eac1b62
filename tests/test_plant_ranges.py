"""Plants drawn across the config's valid ranges (hypothesis): every configuration the config
accepts starts strictly inside the stroke and steps to finite states; the ones it refuses are
refused with a message that names the parameter. Plus the start positions themselves."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from lg_env.config import load_plant_config
from lg_env.envs.freepiston_start import START_BAND, START_JITTER_M, FreePistonStartEnv
from lg_env.plant import layout
from lg_env.plant.model import Plant

BASE = load_plant_config()
RANDOM_STEPS = 20


def plant_draws():
    """Every parameter drawn independently over its whole valid range; the substep as 1 ms / n,
    so that it divides the 1-ms control period."""
    fields = {name: st.floats(low, high) for name, (low, high) in BASE.ranges().items()
              if name != "substep"}
    fields["substep"] = st.integers(2, 1000).map(lambda n: 1000.0 / n)
    return st.fixed_dictionaries(fields)


def window_for(config) -> tuple[float, float]:
    """A TDC window around this plant's TDC that the environment accepts (below its head)."""
    tdc, gap = config.values["tdc_amplitude"], config.values["head_gap"]
    return tdc - 1.0, min(60.0, tdc + 0.9 * gap)


def numeric_info(info: dict) -> list[float]:
    values = []
    for value in info.values():
        if isinstance(value, tuple):
            values.extend(value)
        elif isinstance(value, (int, float)) and not isinstance(value, bool):
            values.append(value)
    return values


def accepted_or_refused(draw):
    """The config for a draw, or None if the config refuses it with a message that names the
    parameter and the rule it breaks."""
    try:
        config = BASE.replace(**draw)
    except ValueError as err:
        named = re.search(r"plant parameter '(\w+)'.* must ", str(err))
        assert named, str(err)
        event(f"refused: {named.group(1)}")
        return None
    event("accepted")
    return config


PROPERTY_SETTINGS = settings(max_examples=400, deadline=None, derandomize=True,
                             suppress_health_check=[HealthCheck.too_slow])


@PROPERTY_SETTINGS
@given(draw=plant_draws(), seed=st.integers(0, 2**31 - 1))
def test_accepted_plants_start_strictly_inside_the_stroke(draw, seed):
    config = accepted_or_refused(draw)
    if config is None:
        return
    env = FreePistonStartEnv(plant=config, tdc_window_mm=window_for(config))
    tdc, clearance = config.si["tdc_amplitude"], config.si["clearance_length"]
    for episode in range(5):
        obs, info = env.reset(seed=seed + episode)
        x0 = env.S[layout.S_X]
        assert abs(x0) <= START_BAND * tdc + START_JITTER_M, (x0, draw)
        assert tdc + clearance - abs(x0) > 0.0                    # both gas volumes positive
        assert np.isfinite(obs).all() and all(map(math.isfinite, numeric_info(info)))


@PROPERTY_SETTINGS
@given(draw=plant_draws(), drive=st.sampled_from(("current", "voltage", "force")),
       seed=st.integers(0, 2**31 - 1))
def test_accepted_plants_step_to_finite_states(draw, drive, seed):
    """A few random steps from each start. Not covered here, but known: a head approach faster
    than one RK4 step can cover before zero gas volume gives NaN (see the test below); these
    fixed (derandomised) examples do not reach it."""
    config = accepted_or_refused(draw)
    if config is None:
        return
    env = FreePistonStartEnv(plant=config, drive=drive, tdc_window_mm=window_for(config))
    rng = np.random.default_rng(seed)
    for episode in range(3):
        env.reset(seed=seed + episode)
        for _ in range(RANDOM_STEPS):
            action = rng.uniform(-1.0, 1.0, 1).astype(np.float32)
            obs, reward, terminated, truncated, info = env.step(action)
            assert np.isfinite(obs).all() and math.isfinite(reward), (draw, drive, info)
            assert all(map(math.isfinite, numeric_info(info))), (draw, drive, info)
            if terminated or truncated:
                break


def start_positions_mm(config, n: int = 60) -> np.ndarray:
    env = FreePistonStartEnv(plant=config, tdc_window_mm=window_for(config))
    return np.array([env.reset(seed=s)[1]["position_mm"] for s in range(n)])


def test_a_long_cogging_period_starts_at_the_centre_rest_position():
    """A 44.7 mm cogging period against a 24.75 mm TDC amplitude (head at 37.15 mm): a rest
    position one period off centre would put one start in three past the cylinder head."""
    config = BASE.replace(tdc_amplitude=24.75, head_gap=12.4, clearance_length=13.0,
                          exhaust_port_from_bdc=20.0, cogging_period=44.7)
    x0 = start_positions_mm(config)
    assert np.abs(x0).max() <= 0.5


def test_the_nominal_plant_keeps_its_three_rest_positions_and_its_random_numbers():
    """-10, 0 and +10 mm (+-0.5 mm), drawn from the same random numbers as always: the shipped
    scenarios' results do not change."""
    x0 = start_positions_mm(BASE)
    for s, x in enumerate(x0):
        rng = np.random.default_rng(s)
        expected = int(rng.integers(-1, 2)) * 10.0 + rng.uniform(-0.5, 0.5)
        assert x == pytest.approx(expected, abs=1e-9)
    assert set(np.round(x0 / 10.0).astype(int)) == {-1, 0, 1}


def test_a_substep_that_would_pass_zero_gas_volume_ends_at_the_head():
    """0.5 mm between head contact and zero volume, 500-us substep, 3 m/s 0.2 mm before the
    head: a 500-us RK4 step's stage lands past zero volume. The strike must still be found (it
    is since the integrator splits this plant's substep in three for its current loop; a faster
    approach could still reach zero volume within one RK4 step: not handled)."""
    config = BASE.replace(clearance_length=4.0, head_gap=3.5, substep=500.0)
    plant = Plant(config, drive="force")
    x_head_mm = config.values["tdc_amplitude"] + config.values["head_gap"]
    plant.reset(x0_mm=x_head_mm - 0.2)
    plant.S[layout.S_V], plant.S[layout.S_STUCK], plant.S[layout.S_DIR] = 3.0, 0.0, 1.0
    plant.step(0.0, 500e-6)
    assert np.isfinite(plant.S[:layout.S_TP_LAST]).all()
    assert plant.head_strike and plant.position_mm == pytest.approx(x_head_mm)
