"""The experiments in docs/experiments measure what they say they measure."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np

EXPERIMENTS = Path(__file__).resolve().parents[1] / "docs" / "experiments"


def _load(name: str):
    spec = importlib.util.spec_from_file_location(name, EXPERIMENTS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_cartpole_floor_times_the_plants_own_rhs():
    """The floor's lockstep RHS (polynomial exp/log/sin, branch-free, reciprocals) computes the
    shipped dynamics.derivatives: if the plant's equations change, this fails and the floor in
    the README must be measured again."""
    floor = _load("cartpole_floor")
    errors = floor.elementary_errors(np.random.default_rng(0).uniform(-1.0, 1.0, 20_000))
    assert np.all(errors < 1e-15), errors              # a few ulp, as libm
    _, _, max_rel = floor.rhs_inputs(64, seed=1)
    assert max_rel < 1e-12
