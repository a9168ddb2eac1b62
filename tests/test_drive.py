"""The per-phase drive: current limit, trip, back-EMF and diode braking, commutation, energy."""

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from lg_env.config import load_plant_config
from lg_env.envs.drive_checks import BOTH_LEGS_CLIP, MISSES_ENERGY_BALANCE
from lg_env.envs.drive_checks import command_rule as _commands   # the property test's source names it
from lg_env.envs.drive_checks import energy_residual as _energy_residual
from lg_env.paper.force_speed import averaged_force, force_at_speed
from lg_env.plant import layout
from lg_env.plant.commutation import PATTERN, force_constant, phase_constants
from lg_env.plant.model import Plant, pack

I_MAX = 34.0


@pytest.fixture(scope="module")
def cfg():
    return load_plant_config()


def test_pattern_table_follows_the_commutation_rule():
    """Six-step: +1 / -1 on the pair with the largest line constant, the third leg off; square
    wave: +-1 on the phase with the largest |k|, -+1/2 on the others; every sector different."""
    six, square = PATTERN[layout.COMM_SIX_STEP], PATTERN[layout.COMM_SQUARE]
    assert sorted(map(tuple, np.sort(six[:, :3], axis=1))) == [(-1.0, 0.0, 1.0)] * 6
    assert len({tuple(r) for r in six}) == 6 and len({tuple(r) for r in square}) == 6
    assert set(six[:, 3]) == {0.0, 1.0, 2.0} and set(square[:, 3]) == {-1.0}
    assert np.allclose(square[:, :3].sum(axis=1), 0.0)
    assert np.allclose(six[:, :3].sum(axis=1), 0.0)


@pytest.mark.parametrize("commutation, ratio", [("six_step", 1.0), ("square_wave", 0.866)])
def test_force_constant_ripple(cfg, commutation, ratio):
    """Rectangular commutation: sum_j w_j k_j(x) ripples between cos(30 deg) and 1 of its peak,
    the peak being 24.2 N/A for six-step and 0.866 of it for the square wave."""
    P = pack(cfg, "current", commutation)
    ks = np.array([force_constant(x, P) for x in np.linspace(-0.0385, 0.0385, 4001)])
    peak = 24.2 * ratio
    assert ks.max() == pytest.approx(peak, rel=2e-3)
    assert ks.min() == pytest.approx(peak * np.cos(np.pi / 6), rel=2e-3)
    assert np.all(ks > 0.0)                               # a positive current always pushes +x


def test_phase_constants_are_balanced(cfg):
    P = pack(cfg)
    k = np.array([phase_constants(x, P) for x in np.linspace(-0.04, 0.04, 101)])
    assert np.allclose(k.sum(axis=1), 0.0, atol=1e-12)
    assert np.max(np.abs(k)) == pytest.approx(24.2 / np.sqrt(3.0), rel=1e-3)


@pytest.mark.parametrize("bus_voltage", [150.0, 60.0])
@pytest.mark.parametrize("commutation", ["six_step", "square_wave"])
@pytest.mark.parametrize("kind", ["bang_bang", "random", "random_with_motion"])
def test_phase_currents_never_exceed_the_rating(cfg, bus_voltage, commutation, kind):
    """The regulated phases stay within 34 A (the bounded integrator), also through every
    commutation; the three currents sum to zero; bus energy = motor work + copper loss +
    magnetic energy within 1e-3 of the bus energy (the drive's specified bound; RK4's truncation
    of the balance is ~2e-5 here, 600 ms of bang-bang)."""
    rng = np.random.default_rng(7)
    plant = Plant(cfg.replace(bus_voltage=bus_voltage), drive="current", commutation=commutation)
    plant.reset(0.0)
    rule = _commands(kind, rng)
    peak, v_max, worst_sum = 0.0, 0.0, 0.0
    for _ in range(600):
        plant.step(rule(plant), 1e-3)
        peak = max(peak, plant.S[layout.S_PEAK_I])       # the peak inside the step, not a sample
        v_max = max(v_max, abs(plant.velocity_m_s))
        worst_sum = max(worst_sum, abs(sum(plant.phase_currents_a)))
        if plant.head_strike:
            break
    assert peak <= I_MAX * (1.0 + 1e-9)
    assert worst_sum < 1e-9
    residual, e_bus = _energy_residual(plant)
    if kind == "random":
        # Set points that jump every period keep the currents in transients, where the
        # balance's miss is 3.0e-4 / 4.7e-4 of this small bus energy at h / tau_i = 0.4 (RK4
        # alone: 1.5e-3 / 2.4e-3, before the exact regulated currents); the accounting is
        # consistent if it falls at least as RK4's 4th order.
        fine = Plant(cfg.replace(bus_voltage=bus_voltage, substep=100.0), drive="current",
                     commutation=commutation)
        fine.reset(0.0)
        rule = _commands(kind, np.random.default_rng(7))
        for _ in range(600):
            fine.step(rule(fine), 1e-3)
        assert abs(_energy_residual(fine)[0]) < abs(residual) / 8.0
    else:
        assert abs(residual) < 1e-3 * max(abs(e_bus), 1.0)
    if kind == "bang_bang":
        assert peak > 0.99 * I_MAX                    # the limit is actually approached
        assert v_max > 2.0                            # at speed, where back-EMF matters


def test_voltage_drive_trips_at_the_rating(cfg):
    plant = Plant(cfg, drive="voltage")
    plant.reset(0.0)
    peak = 0.0
    for _ in range(20):
        plant.step(1.0, 1e-3)                         # full duty: i -> V_bus / 2R >> 34 A
        peak = max(peak, plant.S[layout.S_PEAK_I])
    assert plant.tripped
    assert peak == pytest.approx(I_MAX, abs=1e-8)     # the trip is located to 1e-9 A
    plant.step(1.0, 10e-3)                            # a tripped bridge stays off
    assert max(map(abs, plant.phase_currents_a)) < 1e-3 and plant.S[layout.S_PEAK_I] < 1.0


def test_voltage_drive_below_the_rating_does_not_trip(cfg):
    plant = Plant(cfg, drive="voltage")
    plant.reset(0.0)
    duty = 0.5 * I_MAX * 2.0 * cfg.values["phase_resistance"] / cfg.values["bus_voltage"]
    for _ in range(20):
        plant.step(duty, 1e-3)                        # line voltage d V_bus across 2R: 17 A
    assert not plant.tripped


def test_back_emf_collapses_then_reverses_the_current(cfg):
    """At constant speed on a 60 V bus: 34 A holds at low speed, the force collapses as the line
    back-EMF nears the bus, and past it the diodes brake the translator (negative force, energy
    back to the bus)."""
    c60 = cfg.replace(bus_voltage=60.0)
    slow = force_at_speed(c60, 0.5)
    assert slow["peak_phase_current_a"] == pytest.approx(I_MAX, rel=1e-3)
    assert slow["mean_force_n"] > 0.95 * 24.2 * I_MAX * 3 / np.pi
    near = force_at_speed(c60, 0.97 * 60.0 / 24.2)
    assert 0.0 < near["mean_force_n"] < 0.3 * slow["mean_force_n"]
    past = force_at_speed(c60, 1.3 * 60.0 / 24.2)
    assert past["mean_force_n"] < 0.0


def test_low_bus_cannot_hold_the_current_at_speed(cfg):
    """In a plant run: on 24 V a 34 A bang-bang never gets near 34 A in any phase once moving
    (after 100 ms), while on 150 V the phases reach 34 A (early in the start: late in it the
    speed is high enough for the commutation to cut the current too, see force_speed)."""
    peaks = {}
    for vbus in (24.0, 150.0):
        plant = Plant(cfg.replace(bus_voltage=vbus), drive="current")
        plant.reset(0.0)
        rule = _commands("bang_bang", None)
        peak_all, peak_moving = 0.0, 0.0
        for k in range(400):
            plant.step(rule(plant), 1e-3)
            peak_all = max(peak_all, plant.S[layout.S_PEAK_I])
            if k > 100:
                peak_moving = max(peak_moving, plant.S[layout.S_PEAK_I])
        peaks[vbus] = peak_all, peak_moving
    assert peaks[24.0][1] < 0.8 * I_MAX
    assert peaks[150.0][0] > 0.99 * I_MAX


@pytest.mark.parametrize("speed", [0.5, 2.0, 5.0])
@pytest.mark.parametrize("commutation", ["six_step", "square_wave"])
def test_small_inductance_tends_to_the_averaged_drive(cfg, speed, commutation):
    """As L -> 0 and tau_i -> 0 the commutation intervals vanish and the per-phase drive gives
    the force of the DC-equivalent circuit, i = min(i*, (V_bus - k v) / R_eq), also where the bus
    limits it (5 m/s). (With a finite tau_i the incoming phase still rises with tau_i however
    small L is: 1.2 % at 2 m/s, six-step, L = 0.05 mH, tau_i = 0.5 ms.) At the smallest valid L
    and tau_i (0.05 mH, 0.05 ms) the mean forces agree within 1.5 % (measured: 0.0-1.4 %), and
    the gap shrinks with L; at the shipped 2 mH it is 53 % at 5 m/s (six-step)."""
    def gap(inductance):
        c = cfg.replace(phase_inductance=inductance, current_loop_time_constant=0.05)
        return abs(force_at_speed(c, speed, commutation)["mean_force_n"]
                   / averaged_force(c, speed, commutation) - 1.0)
    small, larger = gap(0.05), gap(0.2)
    assert small < 0.015
    assert small < 0.5 * larger or larger < 0.002


def test_inductance_costs_force_at_speed(cfg):
    shipped = force_at_speed(cfg, 5.0)["mean_force_n"]
    assert shipped < 0.6 * averaged_force(cfg, 5.0)


# An independent three-phase model of the drive at the shipped parameters (150 V, 2 mH, 0.5 ohm,
# tau_i 0.5 ms, feed-forward on), six-step, 34 A: mean force in N.
INDEPENDENT_MODEL = {2.0: 776.0, 3.0: 752.0, 4.0: 667.0, 4.5: 525.0, 5.0: 366.0}


@pytest.mark.parametrize("speed", sorted(INDEPENDENT_MODEL))
def test_force_speed_agrees_with_an_independent_three_phase_model(cfg, speed):
    """The drive's specified agreement: within 15 % of the low-speed force (786 N) at every
    speed."""
    f = force_at_speed(cfg, speed)["mean_force_n"]
    assert abs(f - INDEPENDENT_MODEL[speed]) < 0.15 * 786.0


def test_force_speed_command_writes_its_record(tmp_path, monkeypatch, capsys):
    """`python -m lg_env.paper.force_speed --json FILE`: every documented field in every row, a plot, and
    the printed table (each row against its own commutation's slowest row)."""
    import json

    import lg_env.paper.force_speed as fs
    monkeypatch.setattr(fs, "SPEEDS_M_S", (0.5, 3.0))
    out = tmp_path / "fs.json"
    assert fs.main(["--json", str(out)]) == 0
    rows = json.loads(out.read_text())["rows"]
    assert len(rows) == 4 and out.with_suffix(".png").exists()
    for key in ("speed_m_s", "mean_force_n", "ripple_n", "peak_phase_current_a", "bus_voltage_v",
                "phase_inductance_mh", "phase_resistance_ohm", "current_loop_time_constant_ms",
                "force_constant_n_per_a", "pole_pitch_mm", "current_limit_a", "commutation",
                "feed_forward"):
        assert all(key in row for row in rows), key
    assert "m/s" in capsys.readouterr().out


def test_outgoing_phase_freewheels_to_zero_then_floats(cfg):
    """At 3 m/s every sector starts with the outgoing leg clamped by its diode (S_OFF != 0) and
    its current falling to exactly zero, after which it floats (S_OFF = 0, i_f = 0)."""
    from lg_env.paper.force_speed import drive_params
    from lg_env.plant.integrator import advance, reset_state
    P = drive_params(cfg, "six_step", True)
    S = np.zeros(layout.N_STATE)
    reset_state(S, P, 0.0)
    S[layout.S_V], S[layout.S_STUCK], S[layout.S_DIR] = 3.0, 0.0, 1.0
    for _ in range(20000):                            # 40 ms: 12 sectors
        advance(S, P, I_MAX, 1)
    seen = {}
    for _ in range(10000):
        advance(S, P, I_MAX, 1)
        off = int(PATTERN[0, int(S[layout.S_SECTOR]) % 6, 3])
        state = S[layout.S_OFF]
        seen.setdefault(int(S[layout.S_SECTOR]), set()).add(state)
        if state == 0.0:
            assert S[layout.S_IA + off] == 0.0
        else:
            assert S[layout.S_IA + off] * state < 0.0      # clamped low carries i > 0, high i < 0
    full = [states for states in list(seen.values())[1:-1]]
    assert full and all(states == {0.0, -1.0} or states == {0.0, 1.0} for states in full)


ELECTRICAL = {
    "phase_inductance": st.floats(0.05, 50.0),
    "phase_resistance": st.floats(0.01, 10.0),
    "current_loop_time_constant": st.floats(0.05, 5.0),
    "bus_voltage": st.floats(12.0, 600.0),
    "force_constant": st.floats(1.0, 100.0),
    "pole_pitch": st.floats(5.0, 100.0),
    "current_limit": st.floats(1.0, 200.0),
    "substep": st.sampled_from([25.0, 100.0, 200.0, 250.0, 500.0]),
    "translator_mass": st.floats(1.0, 20.0),
    "coulomb_friction": st.floats(0.0, 1000.0),
}


# The property test below keeps its text as shipped (``L`` for layout): Hypothesis derives a
# derandomized test's examples from its source, so a reformatted copy draws other parameter
# sets; one reformat drew the corner recorded in lg_env.envs.drive_checks.MISSES_ENERGY_BALANCE.
L = layout


@settings(max_examples=60, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(values=st.fixed_dictionaries(ELECTRICAL), commutation=st.sampled_from(
    ["six_step", "square_wave"]), seed=st.integers(0, 2 ** 16))
def test_every_valid_drive_runs_clean(values, commutation, seed):
    """Across the valid ranges of the drive (and the mechanics it drives): finite states, phase
    currents summing to zero, within the limit wherever the bus can drive them (line back-EMF
    plus the resistive drop below the bus), and the energy balance within 1e-3 of the bus
    energy."""
    cfg = load_plant_config().replace(**values)
    plant = Plant(cfg, drive="current", commutation=commutation)
    plant.reset(0.0)
    rng = np.random.default_rng(seed)
    rule = _commands("random_with_motion", rng)
    imax = cfg.values["current_limit"]
    bus_can_drive = True
    for _ in range(150):
        plant.step(rule(plant), 1e-3)
        assert np.all(np.isfinite(plant.S[[L.S_X, L.S_V, L.S_IA, L.S_IB, L.S_IC, L.S_EBUS]]))
        assert abs(sum(plant.phase_currents_a)) < 1e-9 * max(1.0, imax)
        line_emf = cfg.values["force_constant"] * abs(plant.velocity_m_s)
        bus_can_drive &= line_emf + 2 * cfg.values["phase_resistance"] * imax < cfg.values[
            "bus_voltage"]
        if bus_can_drive:
            assert plant.S[L.S_PEAK_I] <= imax * (1.0 + 1e-9)
        if plant.head_strike:
            break
    residual, e_bus = _energy_residual(plant)
    assert abs(residual) <= 1e-3 * max(abs(e_bus), 1e-3)


def _run_energy_case(values, commutation, rule_kind, rk4_factor=1):
    """150 ms of a command rule on a config's plant; the energy residual relative to the bus
    energy (as the property test normalises it)."""
    plant = Plant(load_plant_config().replace(**values), drive="current",
                  commutation=commutation)
    plant.P[layout.P_NSPLIT] *= rk4_factor
    plant.reset(0.0)
    rule = _commands(rule_kind, np.random.default_rng(0))
    for _ in range(150):
        plant.step(rule(plant), 1e-3)
        if plant.head_strike:
            break
    residual, e_bus = _energy_residual(plant)
    return abs(residual) / max(abs(e_bus), 1e-3)


@pytest.mark.parametrize("case", sorted(MISSES_ENERGY_BALANCE))
def test_energy_balance_where_the_split_rule_is_too_coarse(case):
    """The balance within 1e-3 of the bus energy, as the property test asks of every valid set,
    where one RK4 step per substep missed it (1.01e-3 and 4.1e-2)."""
    commutation, values = MISSES_ENERGY_BALANCE[case]
    assert _run_energy_case(values, commutation, "random_with_motion") <= 1e-3


def _substeps_refined(values, commutation, rule_kind, periods=150):
    """Run a command rule substep by substep; count the substeps that substep() did not take in
    P_NSPLIT plain RK4 steps (each checked against a copy advanced without the balance check)."""
    from lg_env.plant.integrator import _rk4_part, begin_period, end_period, substep
    plant = Plant(load_plant_config().replace(**values), drive="current",
                  commutation=commutation)
    plant.reset(0.0)
    S, P = plant.S, plant.P
    rule = _commands(rule_kind, np.random.default_rng(0))
    h, n = P[layout.P_H], int(P[layout.P_NSPLIT])
    scratch, refined, total = np.empty_like(S), 0, 0
    for _ in range(periods):
        command = float(rule(plant))
        begin_period(S, P)
        for _ in range(int(round(1e-3 / h))):
            plain = S.copy()
            allow_unstick = True
            for _ in range(n):
                allow_unstick = _rk4_part(plain, P, command, h / n, allow_unstick)
            substep(S, P, command, h, scratch)
            refined += not np.array_equal(S[:layout.S_RK4], plain[:layout.S_RK4], equal_nan=True)
            total += 1
        end_period(S, P)
        if plant.head_strike:
            break
    return refined, total


@pytest.mark.parametrize("commutation", ["six_step", "square_wave"])
@pytest.mark.parametrize("rule_kind", ["bang_bang", "random_with_motion", "random"])
def test_the_balance_check_leaves_the_shipped_plant_alone(commutation, rule_kind):
    """On the shipped plant the balance holds with the split rule's steps (and the exact
    regulated currents): with six-step commutation (the shipped drive) no substep is redone,
    not even under a new random set point each period (the speed benchmark's actions); with the
    square wave few are (2 in 750 under the random rule, when written)."""
    refined, total = _substeps_refined({}, commutation, rule_kind)
    assert total == 750
    assert refined == 0 if commutation == "six_step" else refined <= 0.01 * total


def test_refined_substeps_are_where_the_split_rule_missed():
    """Where one RK4 step per substep missed the balance by 4.1e-2 (9.6e-3 with the exact
    regulated currents alone: the clipped intervals' share), substeps are redone (177 of 750
    when written)."""
    commutation, values = MISSES_ENERGY_BALANCE["shipped_substep"]
    refined, total = _substeps_refined(values, commutation, "random_with_motion")
    assert refined > 0


def test_a_regulated_current_is_the_laws_exact_solution(cfg):
    """With no leg clipped, each phase follows di_j/dt = lambda (w_j i* - i_j) and the step
    takes its closed form: from rest (held by stiction) to a 10-A set point, after one substep
    i_j = w_j i* (1 - exp(-lambda h)), not RK4's polynomial in h lambda."""
    plant = Plant(cfg.replace(coulomb_friction=1000.0), drive="current", commutation="six_step")
    plant.reset(0.0)
    P = plant.P
    plant.step(10.0, P[layout.P_H])
    lam = 1.0 / P[layout.P_TAU_I] + P[layout.P_R] / P[layout.P_L]
    wa, wb, wc, _ = PATTERN[0, int(plant.S[layout.S_SECTOR]) % 6]
    exact = 10.0 * (1.0 - math.exp(-lam * P[layout.P_H]))
    x = lam * P[layout.P_H]
    rk4 = 10.0 * (x - x ** 2 / 2 + x ** 3 / 6 - x ** 4 / 24)
    assert abs(exact - rk4) > 1e-3                    # the two differ visibly at h lambda = 0.45
    for w, i in zip((wa, wb, wc), plant.phase_currents_a):
        assert i == pytest.approx(w * exact, abs=1e-12)


def test_energy_balance_converges_at_fourth_order_where_both_legs_clip():
    """Within 1e-3, and at least 10x smaller with twice the RK4 steps (RK4: 16x): no jump of
    the right-hand side left unlocated inside a step."""
    once = _run_energy_case(BOTH_LEGS_CLIP, "six_step", "bang_bang")
    twice = _run_energy_case(BOTH_LEGS_CLIP, "six_step", "bang_bang", rk4_factor=2)
    assert once <= 1e-3
    assert once / twice >= 10.0


def test_clamped_leg_voltages_are_continuous_in_the_demand():
    """With the off leg clamped, the two switched legs' voltages are continuous in the demanded
    phase voltages across every clip surface (both legs clipped included): along random lines
    through the clipped region, every 0.5-V interval whose leg voltages change by more than 10x
    its length is bisected 24 times toward its larger half; a jump stays a jump (its slope
    grows without bound: 5e9 V/V with plain clipping of both legs), a kink does not."""
    from lg_env.plant.drive import _legs_for_clamped
    rng = np.random.default_rng(0)
    rail = 75.0

    def legs(t, start, direction, uf):
        vp, vn = start + t * direction
        return np.array(_legs_for_clamped(vp, vn, uf, rail)[:2])

    steepest = 0.0
    for _ in range(40):
        uf = rail * rng.choice([-1.0, 1.0])
        start, direction = rng.uniform(-300.0, 300.0, 2), rng.normal(size=2)
        direction /= np.linalg.norm(direction)
        ts = np.arange(0.0, 600.0, 0.5)
        us = [legs(t, start, direction, uf) for t in ts]
        assert np.all(np.abs(us) <= rail)
        for i in range(len(ts) - 1):
            lo, hi, u_lo, u_hi = ts[i], ts[i + 1], us[i], us[i + 1]
            if np.max(np.abs(u_hi - u_lo)) <= 10.0 * (hi - lo):
                continue
            for _ in range(24):
                mid = 0.5 * (lo + hi)
                u_mid = legs(mid, start, direction, uf)
                if np.max(np.abs(u_mid - u_lo)) >= np.max(np.abs(u_hi - u_mid)):
                    hi, u_hi = mid, u_mid
                else:
                    lo, u_lo = mid, u_mid
            steepest = max(steepest, float(np.max(np.abs(u_hi - u_lo))) / (hi - lo))
    assert steepest < 10.0
