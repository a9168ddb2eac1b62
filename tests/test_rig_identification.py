"""The rig identifier on a plant that follows its own model exactly (the fit's algebra)."""

import math

import numpy as np
import pytest

from freepistonstart.agents.rig_identification import RigIdentifier
from freepistonstart.agents.stroke_model import StrokeModel
from lg_env.config import load_plant_config


def _simulate(true: StrokeModel, period: float, strokes: int):
    """Samples (x, i) every period of a plant that obeys StrokeModel's Newton's law exactly:
    34 A along the motion, the charges trapped at rest and then at the ports (no blow-by)."""
    x, v, h, t = 0.010, 0.0, 1e-5, 0.0
    m = {s: true.rho_a * true.volume(x, s) for s in (+1, -1)}
    closed = {s: true.is_closed(x, s) for s in (+1, -1)}
    d, turns, samples, next_sample = -1, 0, [], 0.0
    while turns < strokes:
        i = d * 34.0

        def accel(x_, v_):
            f = true.force_without_friction(x_, m[+1], m[-1], i)
            return (f - math.copysign(true.friction, v_ if v_ != 0.0 else d)) / true.mass
        if t >= next_sample - 1e-12:
            samples.append((x, i))
            next_sample += period
        k1v, k1x = accel(x, v), v
        k2v, k2x = accel(x + 0.5 * h * k1x, v + 0.5 * h * k1v), v + 0.5 * h * k1v
        k3v, k3x = accel(x + 0.5 * h * k2x, v + 0.5 * h * k2v), v + 0.5 * h * k2v
        k4v, k4x = accel(x + h * k3x, v + h * k3v), v + h * k3v
        v_new = v + h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
        x += h / 6 * (k1x + 2 * k2x + 2 * k3x + k4x)
        t += h
        if v_new * d < 0.0 and v != 0.0:           # a turning point: push the other way
            d, turns = -d, turns + 1
        v = v_new
        for s in (+1, -1):
            now = true.is_closed(x, s)
            if now and not closed[s]:
                m[s] = true.rho_a * true.volume(s * true.x_port, s)
            closed[s] = now
    return samples


def test_the_fit_explains_a_plant_that_follows_the_model():
    """The springs' law known (clearance and index as the plant's), the linear part of the fit
    explains positions and currents to a few newtons (a sign or a term wrong is hundreds), and
    lands near the plant's mechanics and charges. Near, not on: at 1 ms a compression stiffens
    within a sample's window faster than the quadrature follows, and in a compression mass and
    charge act almost alike, so both come out a few per cent low (mass 4.78 for 5.1, charges
    0.95-0.97 for 1): what the fit's residual cannot tell apart."""
    nominal = load_plant_config()
    true = StrokeModel(nominal)
    true.mass, true.friction, true.cog_peak = 5.1, 120.0, 250.0
    true.clearance, true.k = 7.6e-3, 1.33
    told = StrokeModel(nominal)
    told.clearance, told.k = true.clearance, true.k
    ident = RigIdentifier(told, 1e-3, parts=("mechanics", "charge"))
    for x, i in _simulate(true, 1e-3, 4):
        ident.add(x, i)
    e = ident.estimate
    assert e.fits >= 3
    rows = ident._rows
    residual = []
    for r in rows:
        g = ident._gas_columns(np.array([r[:3]]), r[7], told.clearance, told.k)[0]
        lhs = e.mass * r[3] + e.friction * r[4] + e.cogging_peak * r[5]
        lhs += sum(g[q] * ident.beta[cl] for q, cl in enumerate(r[7]))
        residual.append(lhs - (r[6] - ident._open_term(r[1], r[7])))
    assert np.median(np.abs(residual)) < 10.0
    assert e.mass == pytest.approx(5.1, rel=0.08)
    assert e.friction == pytest.approx(120.0, abs=50.0)
    assert e.cogging_peak == pytest.approx(250.0, abs=30.0)
    assert ident.beta == pytest.approx([1.0] * len(ident.beta), abs=0.06)


def test_the_data_sheet_is_kept_until_the_data_speak():
    ident = RigIdentifier(StrokeModel(load_plant_config()), 1e-3)
    for _ in range(10):
        ident.add(0.010, 0.0)              # at rest: no usable sample
    assert ident.estimate == ident.nominal
    assert ident.pressure(0.010, +1) == pytest.approx(ident.model.p_a)


def test_unknown_part_is_refused():
    with pytest.raises(ValueError, match="parts: unknown"):
        RigIdentifier(StrokeModel(load_plant_config()), 1e-3, parts=("mass",))


def _gas_fit(true: StrokeModel, strokes: int = 4, current_noise_a: float = 2.0) -> RigIdentifier:
    """The identifier with every part on, fed the exact plant's positions and its currents with
    the rig's force noise (2 A x 24 N/A ~ 50 N, FORCE_NOISE_N: the drive's current is not the
    pattern current x k_f around commutation)."""
    rng = np.random.default_rng(0)
    ident = RigIdentifier(StrokeModel(load_plant_config()), 1e-3)
    for x, i in _simulate(true, 1e-3, strokes):
        ident.add(x, i + current_noise_a * rng.standard_normal())
    return ident


def test_the_gas_fit_keeps_the_data_sheets_springs_unless_the_data_reject_them(monkeypatch):
    """The gate (GAS_EVIDENCE): through the rig's force noise, on a plant with the data sheet's
    springs the fit keeps its clearance and index exactly, where the ungated fit wanders off
    them; on a plant whose clearance is 3 mm larger the data reject the data sheet and the fit
    moves most of the way there."""
    from freepistonstart.agents import rig_identification
    nominal = load_plant_config()
    same = StrokeModel(nominal)
    ident = _gas_fit(same)
    assert ident.estimate.fits >= 3
    assert (ident.estimate.clearance, ident.estimate.index) == (same.clearance, same.k)
    monkeypatch.setattr(rig_identification, "GAS_EVIDENCE", 0.0)
    assert _gas_fit(same).estimate.clearance != same.clearance
    monkeypatch.undo()
    larger = StrokeModel(nominal)
    larger.clearance = same.clearance + 3e-3
    e = _gas_fit(larger).estimate
    assert abs(e.clearance - larger.clearance) < 0.5 * abs(same.clearance - larger.clearance)


def test_a_coarse_encoder_never_gives_a_negative_charge():
    """Behind a 50 um encoder a charge's per-sample update once went negative (a negative
    pressure, a NaN plan, an episode ended by the env's ValueError): charges are floored at
    MIN_CHARGE and the episode runs to its end."""
    from freepistonstart import sensing_table
    episodes = sensing_table.run_cell("energy_shaping", 50.0, 0, 0.0, [2224251158])
    assert len(episodes) == 1 and episodes[0]["time_s"] > 0.0
    _, starter = sensing_table._CELLS[("energy_shaping", 50.0, 0, 0.0)]
    assert min(starter.identifier.beta) > 0.0
