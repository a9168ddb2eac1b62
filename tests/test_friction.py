"""Coulomb friction with stiction: holds without creep or chatter, breaks away, dissipates."""

import numpy as np
import pytest

from lg_env.config import load_plant_config
from lg_env.plant import layout
from lg_env.plant.cogging import cogging_force
from lg_env.plant.dynamics import external_force
from lg_env.plant.model import Plant


@pytest.fixture(scope="module")
def cfg():
    return load_plant_config()


@pytest.mark.parametrize("x0_mm, current_a", [(0.0, 2.0), (0.0, -5.0), (0.5, 1.0), (-0.5, -2.0)])
def test_stiction_holds_exactly(cfg, x0_mm, current_a):
    """While |F_ext| < F_s the translator does not move at all: no creep, no chatter."""
    plant = Plant(cfg, drive="current")
    plant.reset(x0_mm)
    P = plant.P
    f_cog = cogging_force(x0_mm * 1e-3, P)        # ambient gas: no net gas force at reset
    assert abs(f_cog) < P[layout.P_BREAKAWAY]
    assert abs(f_cog) + P[layout.P_FORCE_CONST] * abs(current_a) < P[layout.P_BREAKAWAY]
    for _ in range(500):
        plant.step(current_a, 1e-3)
        assert plant.position_mm == x0_mm and plant.velocity_m_s == 0.0
        assert plant.S[layout.S_STUCK] == 1.0
    assert plant.turning_points_mm[2] == 0
    assert plant.current_a == pytest.approx(current_a, rel=1e-6)     # the current is really there
    assert plant.S[layout.S_WFRIC] == 0.0


def test_breakaway_above_static_friction(cfg):
    plant = Plant(cfg, drive="current")
    plant.reset(0.0)
    # 20 % over the breakaway force
    current = 1.2 * plant.P[layout.P_BREAKAWAY] / plant.P[layout.P_FORCE_CONST]
    plant.step(current, 5e-3)
    assert plant.position_mm > 0.0 and plant.velocity_m_s > 0.0
    plant.reset(0.0)
    plant.step(-current, 5e-3)
    assert plant.position_mm < 0.0 and plant.velocity_m_s < 0.0


def test_comes_to_rest_and_stays(cfg):
    """After a push the translator stops where stiction can hold it, and stays exactly there."""
    plant = Plant(cfg, drive="force")
    plant.reset(0.0)
    d = 1.0
    for _ in range(100):                        # 0.1 s of 400 N with the motion: a few cycles
        d = np.sign(plant.velocity_m_s) or -d
        plant.step(400.0 * d, 1e-3)
    assert abs(plant.position_mm) > 10.0 or abs(plant.velocity_m_s) > 0.5
    for _ in range(700):
        plant.step(0.0, 1e-3)
    x_rest = plant.position_mm
    n_tp = plant.turning_points_mm[2]
    for _ in range(300):
        plant.step(0.0, 1e-3)
        assert plant.position_mm == x_rest and plant.velocity_m_s == 0.0
    assert plant.turning_points_mm[2] == n_tp
    S, P = plant.S, plant.P
    f = external_force(S[layout.S_X], 0.0, S[layout.S_M1], S[layout.S_M2], S[layout.S_IA],
                       S[layout.S_IB], S[layout.S_IC], S[layout.S_Z], 0.0, S[layout.S_SECTOR],
                       S[layout.S_OFF], False, P)
    assert abs(f) <= P[layout.P_BREAKAWAY]


def test_friction_work_balances_the_energy(cfg):
    """Leak-free, ports closed: E_end - E_0 = motor work + friction work, and
    friction work = -F_c x (distance slid)."""
    c = cfg.replace(leak_area=0.0, coulomb_friction=20.0)
    plant = Plant(c, drive="force")
    plant.reset(3.0)
    e0 = plant.energy_j
    h = plant.P[layout.P_H]
    xs = [plant.position_mm]
    for k in range(2000):                       # 0.4 s at one substep per call
        plant.step(30.0 if (k // 250) % 2 == 0 else -30.0, h)
        xs.append(plant.position_mm)
    assert np.max(np.abs(xs)) < 10.5            # both cylinders stay closed
    w_motor, w_fric = plant.S[layout.S_EBUS], plant.S[layout.S_WFRIC]
    assert w_fric < 0.0
    assert plant.energy_j - e0 == pytest.approx(w_motor + w_fric, abs=1e-6)
    path_m = np.sum(np.abs(np.diff(xs))) * 1e-3
    assert -w_fric == pytest.approx(20.0 * path_m, rel=2e-3)


def test_viscous_friction_dissipates(cfg):
    c = cfg.replace(leak_area=0.0, coulomb_friction=0.0, viscous_friction=50.0)
    plant = Plant(c, drive="force")
    plant.reset(4.0)
    e0 = plant.energy_j
    plant.step(0.0, 0.2)
    assert plant.S[layout.S_WFRIC] < -1e-3
    assert plant.energy_j - e0 == pytest.approx(plant.S[layout.S_WFRIC], abs=1e-6)
