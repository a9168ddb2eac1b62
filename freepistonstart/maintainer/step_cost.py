"""Cost of the compiled core per 1-ms control step, under random actions (no Python env).

    python docs/experiments/step_cost.py

Times ``advance`` (5 substeps of 200 us) in current drive and in force drive (which skips the
electrics), best of 5 repeats of 20,000 steps. It uses only ``pack``, ``advance`` and
``reset_state``, which the averaged-drive code had too, so the same script compares the two
drives side by side on one machine (run it on a checkout of the older commit as well):

    git worktree add /tmp/averaged 75fbb87 && PYTHONPATH=/tmp/averaged python docs/experiments/step_cost.py
"""

from __future__ import annotations

import time

import numpy as np

from lg_env.config import load_plant_config
from lg_env.plant import layout
from lg_env.plant.integrator import advance, reset_state
from lg_env.plant.model import pack


def step_cost_us(drive: str, steps: int = 20000, repeats: int = 5, seed: int = 0) -> float:
    cfg = load_plant_config()
    P = pack(cfg, drive)
    scale = cfg.si["current_limit"] if drive == "current" else (
        cfg.si["current_limit"] * cfg.si["force_constant"])
    actions = np.random.default_rng(seed).uniform(-1.0, 1.0, steps) * scale
    S = np.zeros(layout.N_STATE)
    reset_state(S, P, 0.0)
    advance(S, P, 1.0, 5)                         # compile outside the timing
    best = float("inf")
    for _ in range(repeats):
        reset_state(S, P, 0.0)
        t0 = time.perf_counter()
        for a in actions:
            advance(S, P, a, 5)
            if S[layout.S_HEAD] > 0.5:
                reset_state(S, P, 0.0)
        best = min(best, time.perf_counter() - t0)
    return best / steps * 1e6


if __name__ == "__main__":
    import lg_env.plant.integrator as integrator
    print(f"code: {integrator.__file__}")
    for drive in ("current", "force"):
        print(f"{drive:>8} drive: {step_cost_us(drive):.2f} us per 1-ms control step")
