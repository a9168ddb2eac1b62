"""The RK4 + event integrator: energy conservation, mirror symmetry, convergence, batch identity."""

import numpy as np
import pytest

from lg_env.config import load_plant_config
from lg_env.plant import layout
from lg_env.plant.integrator import advance, advance_batch, reset_state
from lg_env.plant.observables import mechanical_energy
from lg_env.plant.gas_spring import volume
from lg_env.plant.model import Plant, pack


@pytest.fixture(scope="module")
def cfg():
    return load_plant_config()


def _lossless(cfg):
    return cfg.replace(coulomb_friction=0.0, viscous_friction=0.0, leak_area=0.0)


@pytest.mark.parametrize("x0_mm", [4.0, -3.0, 9.5])
def test_energy_conserved_without_losses(cfg, x0_mm):
    """No friction, no leak, no motor force, ports closed (|x| < 10.5 mm): E stays constant.

    Tolerance: 1e-5 of the peak kinetic energy. RK4's energy error over the run scales as
    (h omega)^4 with h omega ~ 0.05 here, i.e. ~1e-6 of the oscillation energy.
    """
    plant = Plant(_lossless(cfg), drive="force")
    plant.reset(x0_mm)
    e0 = plant.energy_j
    ke_max, x_max, drift = 0.0, 0.0, 0.0
    for _ in range(500):
        plant.step(0.0, 1e-3)
        ke_max = max(ke_max, 0.5 * plant.config.si["translator_mass"] * plant.velocity_m_s ** 2)
        x_max = max(x_max, abs(plant.position_mm))
        drift = max(drift, abs(plant.energy_j - e0))
    assert x_max < 10.5                          # both cylinders closed throughout
    assert plant.turning_points_mm[2] >= 10      # it really oscillates
    assert ke_max > 0.01                         # J
    assert drift < 1e-5 * ke_max


def test_energy_test_detects_a_loss(cfg):
    """The same check fails as soon as any loss is on (the invariant is not vacuous)."""
    plant = Plant(_lossless(cfg).replace(coulomb_friction=1.0), drive="force")
    plant.reset(4.0)
    e0 = plant.energy_j
    plant.step(0.0, 0.5)
    assert e0 - plant.energy_j > 1e-3


def _run_bang_bang(plant, amplitude, first, n_steps, dt=1e-3):
    """Command amplitude * d with d = sgn(v), flipped when stopped after moving; d0 = first."""
    d, moved = first, False
    xs = []
    for _ in range(n_steps):
        v = plant.velocity_m_s
        if v != 0.0:
            d, moved = float(np.sign(v)), True
        elif moved:
            d = -d
        plant.step(amplitude * d, dt)
        xs.append((plant.position_mm, plant.velocity_m_s, *plant.pressures_bar))
    return np.array(xs)


@pytest.mark.parametrize("drive, amplitude, commutation", [
    ("force", 350.0, "six_step"), ("current", 34.0, "six_step"), ("current", 20.0, "square_wave")])
def test_mirror_symmetry(cfg, drive, amplitude, commutation):
    """Mirrored start and commands give the mirrored trajectory (cylinders 1 and 2 swap)."""
    a, b = (Plant(cfg, drive=drive, commutation=commutation) for _ in range(2))
    a.reset(0.3)
    b.reset(-0.3)
    ra = _run_bang_bang(a, amplitude, +1.0, 400)
    rb = _run_bang_bang(b, amplitude, -1.0, 400)
    assert np.max(np.abs(ra[:, 0])) > 30.0       # the run reaches compression on both sides
    assert np.max(np.abs(ra[:, 0] + rb[:, 0])) < 1e-9          # mm
    assert np.max(np.abs(ra[:, 1] + rb[:, 1])) < 1e-9          # m/s
    assert np.max(np.abs(ra[:, 2] - rb[:, 3])) < 1e-9          # bar: p1 <-> p2
    assert np.max(np.abs(ra[:, 3] - rb[:, 2])) < 1e-9


def _record(cfg, substep_us, duration_s=0.6):
    """34 A bang-bang at 1 ms control steps; returns the commands and the trajectory."""
    plant = Plant(cfg.replace(substep=substep_us), drive="current")
    plant.reset(0.0)
    d, moved, cmds, traj = 1.0, False, [], []
    for _ in range(int(round(duration_s / 1e-3))):
        v = plant.velocity_m_s
        if v != 0.0:
            d, moved = float(np.sign(v)), True
        elif moved:
            d = -d
        cmds.append(34.0 * d)
        plant.step(cmds[-1], 1e-3)
        traj.append((plant.position_mm, *plant.pressures_bar, *plant.phase_currents_a))
    return np.array(cmds), np.array(traj)


def _replay(cfg, substep_us, cmds):
    plant = Plant(cfg.replace(substep=substep_us), drive="current")
    plant.reset(0.0)
    traj = []
    for c in cmds:
        plant.step(c, 1e-3)
        traj.append((plant.position_mm, *plant.pressures_bar, *plant.phase_currents_a))
    assert not plant.head_strike
    return np.array(traj)


def test_convergence_in_the_substep(cfg):
    """Halving the substep changes the trajectory by less than a stated tolerance.

    The 200-us command sequence (34 A bang-bang, 0.6 s, to over-compression) is replayed
    open-loop at 100 us and at a 25-us reference. Tolerances: 0.01 mm (under 1 % of the 1.5-mm
    TDC window that decides success), 0.05 bar (0.5 % of a ~10-bar compression peak) and 0.1 A
    for the three phase currents (0.3 % of the limit), sampled at the control steps.
    """
    cmds, t200 = _record(cfg, 200.0)
    assert np.max(np.abs(t200[:, 0])) > 34.5
    ref = _replay(cfg, 25.0, cmds)
    t100 = _replay(cfg, 100.0, cmds)
    err = {}
    for name, t in (("200", t200), ("100", t100)):
        err[name] = (np.max(np.abs(t[:, 0] - ref[:, 0])), np.max(np.abs(t[:, 1:3] - ref[:, 1:3])),
                     np.max(np.abs(t[:, 3:] - ref[:, 3:])))
        assert err[name][0] < 0.01, f"{name} us: position error {err[name][0]:.2e} mm"
        assert err[name][1] < 0.05, f"{name} us: pressure error {err[name][1]:.2e} bar"
        assert err[name][2] < 0.1, f"{name} us: phase current error {err[name][2]:.2e} A"
    assert err["100"][0] < err["200"][0]           # and it converges
    assert err["100"][1] < err["200"][1]
    assert err["100"][2] < err["200"][2]


def test_batch_equals_single(cfg):
    """advance_batch runs the very same code as advance: identical numbers."""
    P = np.stack([pack(cfg, "current"), pack(cfg.replace(translator_mass=5.0), "current")])
    S = np.zeros((2, layout.N_STATE))
    for e in range(2):
        reset_state(S[e], P[e], 0.0)
    singles = S.copy()
    cmds = np.array([34.0, -20.0])
    for _ in range(50):
        advance_batch(S, P, cmds, 5)
        for e in range(2):
            advance(singles[e], P[e], cmds[e], 5)
    assert np.array_equal(S, singles, equal_nan=True)


def test_rk4_counter_counts_the_integrators_work(cfg):
    """S_RK4 (the benchmark's cost counter): one RK4 step per substep without events, and at
    least two more for each located event (the candidate that found it, the step up to it)."""
    from lg_env.plant.commutation import sector_index
    plant = Plant(cfg)
    plant.step(0.0, 1e-3)                     # at rest, held by stiction: no events
    assert plant.S[layout.S_RK4] == 5
    crossings = 0
    for _ in range(100):
        x0 = plant.S[layout.S_X]
        plant.step(34.0 if plant.velocity_m_s >= 0.0 else -34.0, 1e-3)
        assert plant.S[layout.S_RK4] >= 5
        if sector_index(x0, plant.P) != sector_index(plant.S[layout.S_X], plant.P):
            crossings += 1
            assert plant.S[layout.S_RK4] >= 7
    assert crossings > 10


def test_deterministic(cfg):
    a, b = Plant(cfg), Plant(cfg)
    ra = _run_bang_bang(a, 34.0, 1.0, 200)
    rb = _run_bang_bang(b, 34.0, 1.0, 200)
    assert np.array_equal(ra, rb)
    assert mechanical_energy(a.S, a.P) == mechanical_energy(b.S, b.P)


def test_port_event_then_turning_point_in_one_substep(cfg):
    """Regression: a piston that has just covered its port (state snapped 1e-13 m inside) and
    turns back within the next substep. An event search past the turning point would find the
    port crossing *after* it at s = 0 and re-apply it forever, so simulated time would stop;
    the turning point must come first, the port be uncovered after it, and time advance."""
    from lg_env.plant.commutation import pattern, sector_index
    plant = Plant(cfg)
    plant.reset(0.0)
    S, P = plant.S, plant.P
    xp = P[layout.P_XPORT]                    # cylinder 1 is closed for x > xp (xp = -10.5 mm)
    # Moving in slowly against the full current: it turns within ~40 us and is back across the
    # port before the 200 us substep ends.
    S[layout.S_X], S[layout.S_V], S[layout.S_DIR] = xp + 1e-13, 0.0079, 1.0
    S[layout.S_SECTOR] = sector_index(S[layout.S_X], P)
    w = pattern(S[layout.S_SECTOR], P)
    S[layout.S_IA], S[layout.S_IB], S[layout.S_IC] = -34.0 * w[0], -34.0 * w[1], -34.0 * w[2]
    S[layout.S_STUCK] = 0.0
    S[layout.S_M1] = P[layout.P_RHO_A] * volume(xp, 1.0, P)
    t0, n0 = S[layout.S_T], S[layout.S_TP_COUNT]
    advance(S, P, -34.0, 10)             # 2 ms, pushing back toward -x (current rising from 0)
    assert S[layout.S_T] == pytest.approx(t0 + 10 * P[layout.P_H], abs=1e-12)
    assert S[layout.S_UNRESOLVED] == 0.0
    assert S[layout.S_TP_COUNT] == n0 + 1     # the turning point was registered
    assert S[layout.S_X] < xp                 # and the piston went back out past its port,
    assert S[layout.S_P1] == P[layout.P_PA]        # which opened the cylinder


@pytest.mark.parametrize("env_id", ["FreePistonStart-v0", "FreePistonStartRandomized-v0",
                                    "FreePistonStartSquareWave-v0"])
def test_time_always_advances_under_random_actions(env_id):
    """Every step of every sub-environment advances simulated time by one control period (or
    ends the episode at a head strike), with no substep left unresolved: random actions over
    512 plants for 300 steps visit port, reversal, stiction and commutation events together
    (with the old event search, nominal plant, this seed stalled a plant at step 166)."""
    import gymnasium as gym
    import lg_env  # noqa: F401  (registers the ids)
    n = 512
    env = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point")
    base = env.unwrapped if hasattr(env, "unwrapped") else env
    rng = np.random.default_rng(0)
    _, info = env.reset(seed=1)
    t_prev, done = info["sim_time_s"].copy(), np.zeros(n, bool)
    dt = base._template.control_period_s
    for _ in range(300):
        a = rng.uniform(-1.0, 1.0, (n, 1)).astype(np.float32)
        _, _, term, trunc, info = env.step(a)
        t = info["sim_time_s"]
        head = np.array([f == "head_strike" for f in info["failure"]])
        moved = (t - t_prev) > dt * (1 - 1e-9)
        assert np.all(done | head | moved), "simulated time stopped advancing"
        assert not base.S[:, layout.S_UNRESOLVED].any()
        done, t_prev = term | trunc, t
    env.close()


def test_the_core_works_on_the_callers_memory(cfg):
    """advance borrows S and P (lg_env.plant.borrowed: no reference counting): the caller's
    own arrays are what it advances, C-contiguous rows of a 2-D array included."""
    P = pack(cfg, "current")
    rows = np.zeros((3, layout.N_STATE))
    for e in range(3):
        reset_state(rows[e], P, 0.0)
    advance(rows[1], P, 20.0, 5)
    alone = np.zeros(layout.N_STATE)
    reset_state(alone, P, 0.0)
    advance(alone, P, 20.0, 5)
    assert rows[1, layout.S_T] == pytest.approx(1e-3)
    np.testing.assert_array_equal(rows[1], alone)
    np.testing.assert_array_equal(rows[0], rows[2])          # the neighbours untouched
    assert rows[0, layout.S_T] == 0.0


def test_a_strided_state_row_is_refused_with_a_clear_error(cfg):
    """A non-contiguous view (a column slice) cannot be borrowed: a clear error, not garbage."""
    P = pack(cfg, "current")
    S = np.zeros((layout.N_STATE, 2))[:, 0]
    with pytest.raises(ValueError, match="C-contiguous"):
        advance(S, P, 20.0, 5)


def test_a_borrowed_view_keeps_the_arrays_dtype():
    """borrowed() is the same memory read with the array's own dtype (a float32 array is not
    reinterpreted as float64)."""
    from numba import njit

    from lg_env.plant.borrowed import borrowed

    @njit
    def total(a):
        return borrowed(a).sum()

    assert total(np.arange(4, dtype=np.float32)) == 6.0
    assert total(np.arange(6.0).reshape(2, 3)) == 15.0
