"""Gas springs: polytropic law, orifice blow-by, port timing, speed dependence (paper sec. IV-A)."""

import math

import numpy as np
import pytest

from lg_env.config import load_plant_config
from lg_env.plant import layout
from lg_env.plant.cranking import (Profile, cranked_peak_pressure, cranked_pressures,
                                   ideal_peak_pressure, required_starting_force, single_stroke,
                                   sinusoid)
from lg_env.plant.gas_spring import potential_energy, pressure, pressure_and_leak, volume
from lg_env.plant.model import Plant


@pytest.fixture(scope="module")
def cfg():
    return load_plant_config()


def test_polytropic_law_p_v_k_constant(cfg):
    P = cfg.pack()
    m = P[layout.P_RHO_A] * volume(0.0, 1.0, P)
    for x in (-0.01, 0.0, 0.02, 0.034):
        v = volume(x, 1.0, P)
        assert pressure(m, v, P) * v ** P[layout.P_K] == pytest.approx(
            P[layout.P_PA] * volume(0.0, 1.0, P) ** P[layout.P_K], rel=1e-12)


def test_volumes_mirror_and_clearance(cfg):
    P = cfg.pack()
    assert volume(0.012, 1.0, P) == volume(-0.012, -1.0, P)
    assert volume(P[layout.P_XTDC], 1.0, P) == pytest.approx(
        P[layout.P_AREA] * P[layout.P_CLEAR], rel=1e-12)


def test_leak_direction_and_choked_rate(cfg):
    P = cfg.pack()
    vol = volume(0.0, 1.0, P)
    m_a = P[layout.P_RHO_A] * vol
    p, dm = pressure_and_leak(m_a, vol, P)
    assert p == pytest.approx(P[layout.P_PA], rel=1e-12) and dm == pytest.approx(0.0, abs=1e-15)
    _, dm_hi = pressure_and_leak(3.0 * m_a, vol, P)       # above ambient: gas leaks out
    _, dm_lo = pressure_and_leak(0.3 * m_a, vol, P)       # below ambient: air leaks in
    assert dm_hi < 0.0 < dm_lo
    # far above the critical ratio the flow is choked: mdot = Cd A sqrt(p rho) psi*
    m = 10.0 * m_a
    p, dm = pressure_and_leak(m, vol, P)
    assert -dm == pytest.approx(
        P[layout.P_CDA] * math.sqrt(p * m / vol) * P[layout.P_PSI_CHOKED], rel=1e-12)
    P0 = cfg.replace(leak_area=0.0).pack()
    assert pressure_and_leak(m, vol, P0)[1] == 0.0


def test_potential_energy_is_the_gas_force(cfg):
    """-dU/dx equals the net gas force on piston 1, A (p_a - p1)."""
    P = cfg.pack()
    x, h = 0.02, 1e-7
    m = P[layout.P_RHO_A] * volume(-0.0105, 1.0, P)
    vp = volume(P[layout.P_XPORT], 1.0, P)
    dU = (potential_energy(m, volume(x + h, 1.0, P), vp, True, P)
          - potential_energy(m, volume(x - h, 1.0, P), vp, True, P)) / (2 * h)
    assert -dU == pytest.approx(
        P[layout.P_AREA] * (P[layout.P_PA] - pressure(m, volume(x, 1.0, P), P)), rel=1e-6)


def test_ports_open_means_ambient_and_closing_traps_ambient(cfg):
    P = cfg.pack()
    prof = sinusoid(cfg.si["tdc_amplitude"], 440.0, 2)
    p1, p2 = cranked_pressures(cfg, prof)
    open1 = prof.x <= P[layout.P_XPORT]
    open2 = prof.x >= -P[layout.P_XPORT]
    assert np.all(p1[open1] == P[layout.P_PA]) and np.all(p2[open2] == P[layout.P_PA])
    # just after closing, the pressure is (nearly) ambient: no jump at a closing port
    just_closed = np.nonzero(~open1[1:] & open1[:-1])[0] + 1
    assert just_closed.size >= 2
    assert np.allclose(p1[just_closed], P[layout.P_PA], rtol=2e-3)


def test_leak_free_cranking_reaches_the_closed_form_peak(cfg):
    c0 = cfg.replace(leak_area=0.0)
    assert cranked_peak_pressure(c0, 440.0) == pytest.approx(ideal_peak_pressure(c0), rel=1e-6)
    assert cranked_peak_pressure(c0, 60.0) == pytest.approx(ideal_peak_pressure(c0), rel=1e-6)


def test_blow_by_makes_the_spring_speed_dependent(cfg):
    """Paper sec. III-A: the slower the piston, the more leaks; peak rises with speed to the ideal."""
    ideal = ideal_peak_pressure(cfg)
    speeds = (60.0, 120.0, 240.0, 440.0, 2000.0, 20000.0)
    peaks = [cranked_peak_pressure(cfg, cpm) for cpm in speeds]
    assert all(b > a for a, b in zip(peaks, peaks[1:]))
    assert all(p < ideal for p in peaks)
    assert peaks[0] < 0.7 * ideal                 # strongly softened at 60 cycles/min
    assert peaks[-1] > 0.98 * ideal               # nearly ideal when far faster than the leak


def test_cranking_resolution_converged(cfg):
    a = cranked_peak_pressure(cfg, 440.0, dt=20e-6)
    b = cranked_peak_pressure(cfg, 440.0, dt=5e-6)
    assert a == pytest.approx(b, rel=1e-5)


def test_cranking_reproduces_the_plants_own_gas_springs(cfg):
    """Feeding a free-running plant trajectory back as a prescribed motion gives its pressures."""
    c = cfg.replace(substep=25.0)
    plant = Plant(c, drive="force")
    plant.reset(0.0)
    h = 25e-6
    xs, ps = [plant.position_mm * 1e-3], [plant.pressures_bar]
    for k in range(int(0.15 / h)):
        plant.step(350.0 if plant.velocity_m_s >= 0 else -350.0, h)
        xs.append(plant.position_mm * 1e-3)
        ps.append(plant.pressures_bar)
    x = np.array(xs)
    prof = Profile(np.arange(x.size) * h, x, np.zeros_like(x), np.zeros_like(x))
    p1, p2 = cranked_pressures(c, prof)
    ref = np.array(ps)
    assert np.max(np.abs(p1 / 1e5 - ref[:, 0])) < 5e-3        # bar
    assert np.max(np.abs(p2 / 1e5 - ref[:, 1])) < 5e-3


def test_required_force_inverts_the_dynamics(cfg):
    """Eq. 10 along a trajectory driven by a known constant force returns that force."""
    c = cfg.replace(substep=25.0)
    plant = Plant(c, drive="force")
    plant.reset(-30.0)
    h, force = 25e-6, 1500.0
    xs = [-0.030]
    while True:
        plant.step(force, h)
        if plant.velocity_m_s <= 0.05 and plant.position_mm > 0.0:   # before the turning point
            break
        xs.append(plant.position_mm * 1e-3)
    x = np.array(xs)
    t = np.arange(x.size) * h
    v, a = np.gradient(x, h), np.gradient(np.gradient(x, h), h)
    f = required_starting_force(c, Profile(t, x, v, a))
    assert x[-1] > 0.02       # a long stroke: suction, both port events, cogging, compression
    # finite differences cannot follow the force step where port 2 opens on sub-ambient gas
    smooth = np.abs(x + c.pack()[layout.P_XPORT]) > 0.5e-3
    smooth[:3] = smooth[-3:] = False
    # central differences err by ~1e-4 of M a near TDC, where a is largest: allow 1e-3 of it
    tol = 1.0 + 1e-3 * np.max(np.abs(c.values["translator_mass"] * a[smooth]))
    assert np.max(np.abs(f[smooth] - force)) < tol    # N


def test_single_stroke_profile(cfg):
    prof = single_stroke(0.0345, 240.0)
    assert prof.t[-1] == pytest.approx(0.125)
    assert prof.x[0] == pytest.approx(-0.0345) and prof.x[-1] == pytest.approx(0.0345)
    assert prof.v[0] == pytest.approx(0.0, abs=1e-12)


def test_prescribed_motion_into_the_head_is_refused(cfg):
    with pytest.raises(ValueError, match="cylinder head"):
        cranked_pressures(cfg, sinusoid(0.040, 440.0, 1))
