"""Where does the drive's right-hand side jump inside an RK4 step? A trace of the clip branches.

    python -m research.clip_jump_trace            # the 200-us miss and the shipped plant

Runs the compiled core as plain Python (NUMBA_DISABLE_JIT=1, in a child process
that sets it before numba is imported) and
wraps the two switched legs' voltage functions of lg_env/plant/drive.py, so that every RK4 step
records which clip branch each of its four stages took: with the off leg clamped, neither leg
clipped, one (the other then holds its phase voltage) or both; with it floating, clipped or
not. A step whose stages take different branches has a clip surface inside it, which no event
locates. Where both legs are beyond a rail, the script also computes how far the one-clipped
rule's value lies from plain clipping: the jump that plain clipping there would make at that
surface (a kink is harmless to RK4's order, a jump is not). The law in use blends the two rules
and is continuous (tests/test_drive.py), so this counts plain clipping's jumps along the
present trajectory: 9 steps, 3392 V for the 200-us case (the plain-clipping law of 0.2.0,
CHANGELOG.md, made 11 steps and 5780 V along its own trajectory).
Prints, for a bang-bang start of 150 ms, the count of steps per branch pair and the steps with
such a jump above 1 uV with their total. Writes nothing.
"""

from __future__ import annotations

import argparse
import collections
import os
import subprocess
import sys

from lg_env.envs.drive_checks import BOTH_LEGS_CLIP

# numba reads NUMBA_DISABLE_JIT once, when it is first imported: a process that has not set it
# runs the study in a child that has (the wrappers below see only plain-Python calls).
JIT_OFF = {"NUMBA_DISABLE_JIT": "1"}


def _clip(u: float, rail: float) -> float:
    return min(max(u, -rail), rail)


def trace(values: dict[str, float]) -> tuple[collections.Counter, int, float]:
    from lg_env.plant import drive, integrator
    from research.energy_balance_search import residual

    branches: list[tuple] = []
    jumps: list[float] = []
    clamped, legs, rk4 = drive._legs_for_clamped, drive._legs, integrator._rk4

    def traced_clamped(vp, vn, uf, rail):
        up, un = 2.0 * vp + vn + uf, vp + 2.0 * vn + uf
        p_out, n_out = abs(up) > rail, abs(un) > rail
        if p_out and n_out:            # the one-clipped rules' values against plain clipping
            cp, cn = _clip(up, rail), _clip(un, rail)
            jumps.append(max(abs(_clip(1.5 * vn + 0.5 * (cp + uf), rail) - cn),
                             abs(_clip(1.5 * vp + 0.5 * (cn + uf), rail) - cp)))
        branches.append(("clamped", bool(p_out), bool(n_out)))
        return clamped(vp, vn, uf, rail)

    def traced_legs(vp, vn, uf, floating, rail):
        if floating:
            branches.append(("floating", bool(abs(0.5 * (vp - vn)) > rail)))
        return legs(vp, vn, uf, floating, rail)

    pairs: collections.Counter = collections.Counter()
    jump_steps, jump_total = 0, 0.0

    def traced_rk4(S, P, command, h):
        nonlocal jump_steps, jump_total
        branches.clear()
        jumps.clear()
        out = rk4(S, P, command, h)
        if len(set(branches)) > 1:
            pairs[" <-> ".join(map(str, sorted(set(branches), key=str)))] += 1
            if jumps and max(jumps) > 1e-6:
                jump_steps += 1
                jump_total += max(jumps)
        return out

    # borrowed() builds its view with a numba intrinsic, which plain Python cannot run; the
    # array itself is the same memory, so it stands in for the view here
    borrowed = integrator.borrowed
    drive._legs_for_clamped, drive._legs, integrator._rk4 = (traced_clamped, traced_legs,
                                                             traced_rk4)
    integrator.borrowed = lambda a: a
    try:                                   # 150 ms of full-current bang-bang with the motion
        residual(values, "six_step", 0, 1, bang_bang=True)
    finally:
        drive._legs_for_clamped, drive._legs, integrator._rk4 = clamped, legs, rk4
        integrator.borrowed = borrowed
    return pairs, jump_steps, jump_total


def main(argv: list[str] | None = None) -> int:
    argparse.ArgumentParser(description=__doc__.splitlines()[0]).parse_args(argv)
    if os.environ.get("NUMBA_DISABLE_JIT") != "1":
        return subprocess.run([sys.executable, "-m", "research.clip_jump_trace"],
                              env={**os.environ, **JIT_OFF}).returncode
    for name, values in (("200-us miss (BOTH_LEGS_CLIP)", BOTH_LEGS_CLIP), ("shipped plant", {})):
        pairs, steps, total = trace(values)
        print(f"{name}: RK4 steps where the pre-fix law jumps by > 1 uV: {steps} "
              f"(jumps summed {total:.0f} V)")
        for pair, n in pairs.most_common():
            print(f"  {n:4d} steps cross {pair}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
