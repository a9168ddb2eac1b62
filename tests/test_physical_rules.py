"""The cylinders' rules (lg_env/plant/cylinder.py): their conventions at the ties, and that the
plant, the bound and the starters' models use them rather than copies of their own."""

import ast
import math
import re
from pathlib import Path

import numpy as np
import pytest
from numba import njit

from lg_env.config import load_plant_config
from lg_env.plant import layout
from lg_env.plant.cylinder import (cylinder_closed, gas_column, gas_volume, motion_direction,
                                   moving_towards_head)

ROOT = Path(__file__).resolve().parents[1]
# Exactly representable numbers (powers of two), so that the ties below are exact ties.
X_TDC, CLEARANCE, AREA, X_PORT = 0.03125, 0.0078125, 0.00390625, -0.0078125


@pytest.fixture(scope="module")
def cfg():
    return load_plant_config()


@njit(cache=True)
def _closed_compiled(x, side, x_port):
    return cylinder_closed(x, side, x_port)


@njit(cache=True)
def _volume_compiled(x, side):
    return gas_volume(x, side, X_TDC, CLEARANCE, AREA)


# --- closed ----------------------------------------------------------------------------------
@pytest.mark.parametrize("closed", [cylinder_closed, _closed_compiled],
                         ids=["python", "compiled"])
def test_a_cylinder_is_open_at_its_port_and_closed_just_beyond_it(closed):
    above, below = np.nextafter(X_PORT, 1.0), np.nextafter(X_PORT, -1.0)
    assert not closed(X_PORT, 1.0, X_PORT)                  # exactly at the port: open
    assert closed(above, 1.0, X_PORT) and not closed(below, 1.0, X_PORT)
    assert not closed(-X_PORT, -1.0, X_PORT)                # cylinder 2's port, mirrored
    assert closed(-above, -1.0, X_PORT) and not closed(-below, -1.0, X_PORT)


def test_each_cylinder_is_closed_towards_its_own_head_only(cfg):
    xp = cfg.pack()[layout.P_XPORT]                         # -10.5 mm: ports overlap mid-stroke
    assert cylinder_closed(0.03, 1.0, xp) and not cylinder_closed(0.03, -1.0, xp)
    assert cylinder_closed(-0.03, -1.0, xp) and not cylinder_closed(-0.03, 1.0, xp)
    assert cylinder_closed(0.0, 1.0, xp) and cylinder_closed(0.0, -1.0, xp)   # both closed
    assert cylinder_closed(0.03, 1, xp) == cylinder_closed(0.03, 1.0, xp)     # integer side


def test_closed_on_arrays_is_the_scalar_rule_element_by_element():
    x = np.linspace(-0.04, 0.04, 801)
    for side in (1.0, -1.0):
        got = cylinder_closed(x, side, X_PORT)
        assert got.dtype == bool
        assert got.tolist() == [cylinder_closed(float(v), side, X_PORT) for v in x]


# --- volume ----------------------------------------------------------------------------------
@pytest.mark.parametrize("volume", [lambda x, s: gas_volume(x, s, X_TDC, CLEARANCE, AREA),
                                    _volume_compiled], ids=["python", "compiled"])
def test_the_volume_is_the_clearance_at_the_tdc_and_zero_at_the_head(volume):
    assert volume(X_TDC, 1.0) == AREA * CLEARANCE
    assert volume(-X_TDC, -1.0) == AREA * CLEARANCE
    assert volume(X_TDC + CLEARANCE, 1.0) == 0.0
    assert volume(-(X_TDC + CLEARANCE), -1.0) == 0.0
    assert volume(0.0, 1.0) == volume(0.0, -1.0) == AREA * (X_TDC + CLEARANCE)


def test_the_volumes_mirror_and_the_column_is_the_volume_over_the_area():
    x = np.linspace(-0.035, 0.035, 141)
    v1 = gas_volume(x, 1.0, X_TDC, CLEARANCE, AREA)
    assert np.array_equal(v1, gas_volume(-x, -1.0, X_TDC, CLEARANCE, AREA))
    assert np.array_equal(v1, AREA * gas_column(x, 1.0, X_TDC, CLEARANCE))
    assert np.all(np.diff(v1) < 0.0)                        # cylinder 1 shrinks towards +x


def test_the_plant_the_bound_and_the_starters_compute_the_same_volume(cfg):
    """Every model's volume is the rule's, bit for bit, on the shipped plant."""
    from freepistonstart.agents.rig_identification import RigIdentifier
    from freepistonstart.agents.stroke_model import StrokeModel
    from lg_env.optimal.bound import RelaxedPlant
    from lg_env.plant.gas_spring import volume

    P = cfg.pack()
    model = StrokeModel(cfg)
    relaxed = RelaxedPlant.from_config(cfg, "six_step")
    ident = RigIdentifier(model, 1e-3)
    xs = np.linspace(-0.036, 0.036, 73)
    for side in (1, -1):
        want = gas_volume(xs, float(side), P[layout.P_XTDC], P[layout.P_CLEAR], P[layout.P_AREA])
        assert [volume(float(x), float(side), P) for x in xs] == want.tolist()
        assert [model.volume(float(x), side) for x in xs] == want.tolist()
        assert np.array_equal(relaxed.volume(xs, float(side)), want)
        assert np.array_equal(ident._volume(xs, side, model.clearance), want)


def test_the_plant_and_the_starters_agree_on_closed(cfg):
    from freepistonstart.agents.stroke_model import StrokeModel

    P, model = cfg.pack(), StrokeModel(cfg)
    xp = P[layout.P_XPORT]
    for x in (xp, np.nextafter(xp, 1.0), -xp, np.nextafter(-xp, -1.0), 0.0, 0.03, -0.03):
        for side in (1, -1):
            assert model.is_closed(float(x), side) == cylinder_closed(float(x), float(side), xp)


# --- direction of motion ----------------------------------------------------------------------
@njit(cache=True)
def _direction_compiled(v, at_rest):
    return motion_direction(v, at_rest)


@pytest.mark.parametrize("direction", [motion_direction, _direction_compiled],
                         ids=["python", "compiled"])
def test_the_direction_is_the_sign_of_the_velocity_and_the_callers_at_rest(direction):
    tiny = np.nextafter(0.0, 1.0)                           # the smallest positive double
    assert direction(3.0, 0.0) == 1.0 and direction(tiny, -1.0) == 1.0
    assert direction(-3.0, 0.0) == -1.0 and direction(-tiny, 1.0) == -1.0
    for zero in (0.0, -0.0):                                # either zero is rest
        assert direction(zero, 0.0) == 0.0
        assert direction(zero, 1.0) == 1.0 and direction(zero, -1.0) == -1.0
    assert direction(0.0, 1) == 1.0                         # an integer held direction
    assert direction(math.nan, 1.0) == -1.0                 # as 1 if v > 0 else -1 did


def test_a_piston_moves_towards_its_own_head_only_while_moving():
    assert moving_towards_head(0.5, 1.0) and not moving_towards_head(0.5, -1.0)
    assert moving_towards_head(-0.5, -1) and not moving_towards_head(-0.5, 1)
    for zero in (0.0, -0.0):
        assert not moving_towards_head(zero, 1.0) and not moving_towards_head(zero, -1.0)


def test_the_stroke_models_friction_opposes_the_motion_and_vanishes_at_rest(cfg):
    from freepistonstart.agents.stroke_model import StrokeModel

    model = StrokeModel(cfg)
    m = model.trapped_mass(0.0, 1, model.p_a)
    x, i = 0.005, 10.0
    f = model.force_without_friction(x, m, m, i)
    assert model.acceleration(x, 0.0, m, m, i) == f / model.mass
    assert model.acceleration(x, -0.0, m, m, i) == f / model.mass
    assert model.acceleration(x, 2.0, m, m, i) == (f - model.friction) / model.mass
    assert model.acceleration(x, -2.0, m, m, i) == (f + model.friction) / model.mass


# --- written once ------------------------------------------------------------------------------
_SOURCES = sorted(p for top in ("lg_env", "agents", "freepistonstart")
                  for p in (ROOT / top).rglob("*.py"))
_RULES = ROOT / "lg_env" / "plant" / "cylinder.py"
# x_tdc + clearance - side * x in any spelling of its names (attributes, packed indices).
_VOLUME = re.compile(r"(x_tdc|X_TDC\]|P_XTDC\])\s*\+\s*[\w.\[\]]*?(clearance|CLEARANCE\]|"
                     r"P_CLEAR\]|\bc)\s*-\s*(sides?|s)\b(\[[^\]]*\])?\s*\*")
_PORT_NAMES = {"x_port", "P_XPORT", "X_PORT", "xp"}
# A comparison with a margin on either side of the port is not the closed rule: the rig's
# identifier leaves out the samples near the port, where it cannot tell open from closed.
_PORT_MARGIN_OK = {("agents/rig_identification.py", "open_for_sure")}


def test_the_volume_formula_is_written_only_in_the_rules():
    found = [f"{p.relative_to(ROOT)}:{n}" for p in _SOURCES if p != _RULES
             for n, line in enumerate(p.read_text().splitlines(), 1) if _VOLUME.search(line)]
    assert found == []


def _port_comparisons(path: Path) -> list[tuple[str, int]]:
    """(enclosing function, line) of each comparison that involves a port position."""
    tree = ast.parse(path.read_text())
    out = []

    def visit(node: ast.AST, function: str) -> None:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            function = node.name
        if isinstance(node, ast.Compare):
            names = {n.id for n in ast.walk(node) if isinstance(n, ast.Name)}
            names |= {n.attr for n in ast.walk(node) if isinstance(n, ast.Attribute)}
            if names & _PORT_NAMES:
                out.append((function, node.lineno))
        for child in ast.iter_child_nodes(node):
            visit(child, function)

    visit(tree, "")
    return out


def test_port_timing_is_decided_only_by_the_rule():
    """No comparison against a port position outside cylinder.py: every "is it closed" goes
    through cylinder_closed (a port crossing in the integrator is located, not compared)."""
    found = []
    for p in _SOURCES:
        rel = p.relative_to(ROOT).as_posix()
        if p == _RULES:
            continue
        found += [f"{rel}:{line} ({fn})" for fn, line in _port_comparisons(p)
                  if (rel, fn) not in _PORT_MARGIN_OK]
    assert found == []


def test_the_checks_above_can_fail(tmp_path):
    """The two source checks find the patterns they look for."""
    assert _VOLUME.search("return p[AREA] * (p[X_TDC] + p[CLEARANCE] - side * x)")
    assert _VOLUME.search("self.area * (self.x_tdc + self.clearance - s * np.asarray(x))")
    assert _VOLUME.search("math.log(x_tdc + c - sides[j] * xs[i])")
    src = tmp_path / "m.py"
    src.write_text("def f(x, P):\n    return x > P[layout.P_XPORT]\n")
    assert _port_comparisons(src) == [("f", 2)]
