"""How often does the voltage drive's phase current pass I_max? The env test's loop over action seeds.

    python -m research.trip_overshoot --seeds 300

tests/test_env.py::test_phase_current_within_34_a_in_every_action_mode runs 500 random actions
on the voltage drive (reset seed 1, 0.5 s episodes) and asks that the peak phase current stay
within 34 A (1e-9 relative) with its action space seeded; this script runs the same loop for
action seeds 0..N-1 and lists those whose peak passed the limit (with the trip location of
0.2.0, CHANGELOG.md: 1 of 60, seed 57, 34.018 A). Reads nothing, writes nothing.
"""

from __future__ import annotations

import argparse

import gymnasium as gym

import lg_env  # noqa: F401  (registers the environments)
from lg_env.envs.drive_checks import peak_current_under_random_actions

LIMIT = 34.0 * (1 + 1e-9)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=60, help="action seeds 0..N-1 (default 60)")
    args = ap.parse_args()
    env = gym.make("FreePistonStart-v0", time_limit_s=0.5, drive="voltage")
    peaks = [(seed, peak_current_under_random_actions(env, seed)) for seed in range(args.seeds)]
    over = [(seed, round(peak, 6)) for seed, peak in peaks if peak > LIMIT]
    print(f"{len(over)} of {args.seeds} action seeds passed 34 A: {over}")


if __name__ == "__main__":
    main()
