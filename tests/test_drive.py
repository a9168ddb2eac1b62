"""The drive: current limit, overcurrent trip, back-EMF and diode braking, commutation."""

import numpy as np
import pytest

from lg_env.config import load_plant_config
from lg_env.plant import layout as L
from lg_env.plant.commutation import equivalent_circuit, force_constant
from lg_env.plant.dynamics import motor
from lg_env.plant.model import Plant

I_MAX = 34.0


@pytest.fixture(scope="module")
def cfg():
    return load_plant_config()


def _commands(kind, rng):
    """Yield (plant -> command) rules: bang-bang with the motion, uniform random, random with it."""
    state = {"d": 1.0, "moved": False}

    def rule(plant):
        v = plant.velocity_m_s
        if v != 0.0:
            state["d"], state["moved"] = float(np.sign(v)), True
        elif state["moved"]:
            state["d"] = -state["d"]
        if kind == "bang_bang":
            return I_MAX * state["d"]
        if kind == "random":
            return rng.uniform(-I_MAX, I_MAX)
        return state["d"] * rng.uniform(0.5, 1.0) * I_MAX        # random, mostly with the motion
    return rule


@pytest.mark.parametrize("bus_voltage", [150.0, 60.0])
@pytest.mark.parametrize("commutation", ["six_step", "square_wave"])
@pytest.mark.parametrize("kind", ["bang_bang", "random", "random_with_motion"])
def test_current_never_exceeds_the_rating(cfg, bus_voltage, commutation, kind):
    rng = np.random.default_rng(7)
    plant = Plant(cfg.replace(bus_voltage=bus_voltage), drive="current", commutation=commutation)
    plant.reset(0.0)
    rule = _commands(kind, rng)
    peak, v_max = 0.0, 0.0
    for _ in range(600):
        plant.step(rule(plant), 1e-3)
        peak = max(peak, plant.S[L.S_PEAK_I])       # the peak inside the step, not a sample
        v_max = max(v_max, abs(plant.velocity_m_s))
        if plant.head_strike:
            break
    assert peak <= I_MAX * (1.0 + 1e-9)
    if kind == "bang_bang":
        assert peak > 0.99 * I_MAX                    # the limit is actually approached
        assert v_max > 2.0                            # at speed, where back-EMF matters


def test_voltage_drive_trips_at_the_rating(cfg):
    plant = Plant(cfg, drive="voltage")
    plant.reset(0.0)
    peak = 0.0
    for _ in range(20):
        plant.step(1.0, 1e-3)                         # full duty: i -> V_bus / R_eq >> 34 A
        peak = max(peak, plant.S[L.S_PEAK_I])
    assert plant.tripped
    assert peak == pytest.approx(I_MAX, rel=1e-9)     # trips exactly at the limit
    plant.step(1.0, 10e-3)                            # a tripped bridge stays off
    assert abs(plant.current_a) < 1e-3 and plant.S[L.S_PEAK_I] < 1.0


def test_voltage_drive_below_the_rating_does_not_trip(cfg):
    plant = Plant(cfg, drive="voltage")
    plant.reset(0.0)
    r_eq, _ = equivalent_circuit(plant.P)
    duty = 0.5 * I_MAX * r_eq / cfg.values["bus_voltage"]       # steady state at 17 A
    for _ in range(20):
        plant.step(duty, 1e-3)
    assert not plant.tripped


def _frozen_speed_current(P, x, v, command, t_end=0.05, dt=2e-6):
    """Integrate only the drive's current at a frozen position and speed (its steady state)."""
    i = 0.0
    for _ in range(int(t_end / dt)):
        _, di, _ = motor(x, v, i, command, False, P)
        i += dt * di
    return i


def test_back_emf_collapses_then_reverses_the_current(cfg):
    """On a 60 V bus, a 34 A set point holds while k v + R i* < V_bus, collapses as k v nears
    V_bus and reverses beyond it (freewheeling diodes brake the translator)."""
    from lg_env.plant.model import pack
    P = pack(cfg.replace(bus_voltage=60.0), "current", "six_step")
    x = 0.0
    k = force_constant(x, P)
    r_eq, _ = equivalent_circuit(P)
    vbus = 60.0
    slow, near, past = 1.0, 0.97 * vbus / k, 1.2 * vbus / k
    assert k * slow + r_eq * I_MAX < vbus
    assert _frozen_speed_current(P, x, slow, I_MAX) == pytest.approx(I_MAX, rel=1e-6)
    i_near = _frozen_speed_current(P, x, near, I_MAX)
    assert i_near == pytest.approx((vbus - k * near) / r_eq, rel=1e-4)    # bridge saturated
    assert 0.0 < i_near < 0.1 * I_MAX
    i_past = _frozen_speed_current(P, x, past, I_MAX)
    assert i_past == pytest.approx((vbus - k * past) / r_eq, rel=1e-4)
    force, _, p_bus = motor(x, past, i_past, I_MAX, False, P)
    assert i_past < 0.0 and force < 0.0 and p_bus < 0.0      # braking, energy back to the bus


def test_low_bus_cannot_hold_the_current_at_speed(cfg):
    """In a plant run the same happens: on 24 V a 34 A bang-bang never gets near 34 A once
    moving, while on 150 V it holds 34 A."""
    peaks = {}
    for vbus in (24.0, 150.0):
        plant = Plant(cfg.replace(bus_voltage=vbus), drive="current")
        plant.reset(0.0)
        rule = _commands("bang_bang", None)
        peak_moving = 0.0
        for k in range(400):
            plant.step(rule(plant), 1e-3)
            if k > 100:
                peak_moving = max(peak_moving, abs(plant.current_a))
        peaks[vbus] = peak_moving
    assert peaks[24.0] < 0.8 * I_MAX
    assert peaks[150.0] > 0.99 * I_MAX


@pytest.mark.parametrize("commutation, ratio", [("six_step", 1.0), ("square_wave", 0.866)])
def test_force_constant_ripple(cfg, commutation, ratio):
    """Rectangular commutation: k(x) ripples between cos(30 deg) and 1 of its peak, the peak
    being 24.2 N/A for six-step and 0.866 of it for the square wave."""
    from lg_env.plant.model import pack
    P = pack(cfg, "current", commutation)
    ks = np.array([force_constant(x, P) for x in np.linspace(-0.0385, 0.0385, 4001)])
    peak = 24.2 * ratio
    assert ks.max() == pytest.approx(peak, rel=2e-3)
    assert ks.min() == pytest.approx(peak * np.cos(np.pi / 6), rel=2e-3)
    assert np.all(ks > 0.0)                               # a positive current always pushes +x
