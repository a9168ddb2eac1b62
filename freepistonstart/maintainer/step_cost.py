"""Cost of the compiled core per 1-ms control step, under random actions (no Python env).

    python -m freepistonstart.maintainer.step_cost
    python -m freepistonstart.maintainer.step_cost --rev 75fbb87      # and that revision's core
    python -m freepistonstart.maintainer.step_cost --checkout /tmp/old --steps 5000

Times ``advance`` (5 substeps of 200 us) in current drive and in force drive (which skips the
electrics), best of --repeats repeats of --steps steps. It uses only ``pack``, ``advance`` and
``reset_state``, which the averaged-drive code had too, so ``--rev REV`` (a temporary git
worktree) or ``--checkout DIR`` times that code as well, in a process of its own, printed before
this checkout's (freepistonstart.maintainer.revision). Alternate runs on a loaded machine.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from contextlib import nullcontext
from pathlib import Path

import numpy as np

DRIVES = ("current", "force")


def step_cost_us(drive: str, steps: int = 20000, repeats: int = 5, seed: int = 0) -> float:
    """Best wall time per control step, us."""
    from lg_env.config import load_plant_config
    from lg_env.plant import layout
    from lg_env.plant.integrator import advance, reset_state
    from lg_env.plant.model import pack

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


def measure(steps: int, repeats: int) -> dict:
    """{"code": the integrator's file, drive: us per step}."""
    import lg_env.plant.integrator as integrator
    return {"code": str(Path(integrator.__file__).resolve()),
            **{drive: step_cost_us(drive, steps, repeats) for drive in DRIVES}}


def measure_main(argv: list[str]) -> int:
    """The side run in another checkout (``python - ARGS``): one JSON line, nothing imported
    from this package."""
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, required=True)
    ap.add_argument("--repeats", type=int, required=True)
    args = ap.parse_args(argv)
    out = measure(args.steps, args.repeats)
    if Path.cwd().resolve() not in Path(out["code"]).parents:
        sys.exit(f"lg_env was imported from {out['code']}, not from {Path.cwd()}")
    print(json.dumps(out))
    return 0


def main(argv: list[str] | None = None) -> int:
    from freepistonstart.maintainer import revision
    from freepistonstart.maintainer.command_line import parser, run

    ap = parser("step_cost", __doc__)
    ap.add_argument("--steps", type=int, default=20000, help="control steps per repeat (>= 1)")
    ap.add_argument("--repeats", type=int, default=5, help="repeats, the best kept (>= 1)")
    other = ap.add_mutually_exclusive_group()
    other.add_argument("--rev", help="also time this git revision's core (a temporary worktree)")
    other.add_argument("--checkout", type=Path, help="also time the core of this checkout")

    def body() -> None:
        args = ap.parse_args(argv)
        for name in ("steps", "repeats"):
            if getattr(args, name) < 1:
                ap.error(f"--{name} must be >= 1, got {getattr(args, name)}")
        results = []
        if args.rev or args.checkout:
            with (revision.worktree(args.rev) if args.rev
                  else nullcontext(revision.checkout_folder(args.checkout))) as folder:
                done = revision.run_program(folder, Path(__file__).read_text(), [
                    "--steps", str(args.steps), "--repeats", str(args.repeats)])
            results.append(json.loads(done.stdout.strip().splitlines()[-1]))
        results.append(measure(args.steps, args.repeats))
        for r in results:
            print(f"code: {r['code']}")
            for drive in DRIVES:
                print(f"{drive:>8} drive: {r[drive]:.2f} us per 1-ms control step")
    return run("step_cost", body)


if __name__ == "__main__":
    # run_program feeds this file to another checkout's Python as "python - ARGS"
    sys.exit(measure_main(sys.argv[1:]) if sys.argv[0] == "-" else main())
