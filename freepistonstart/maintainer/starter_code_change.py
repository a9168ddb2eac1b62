"""A change to the starters' code that should move no number: is that so?

    python -m freepistonstart.maintainer.starter_code_change --rev 867a5ff
    python -m freepistonstart.maintainer.starter_code_change --rev 867a5ff --scenarios rig \\
        --agents bang_bang_280n --episodes 20
    python -m freepistonstart.maintainer.starter_code_change --checkout /tmp/old

Runs each starter on evaluate.py's episodes (base seed 0) with the code of git revision REV (a
temporary worktree, or the checkout in --checkout DIR), in a process of its own, and with this
checkout's, and compares the actions the environment received, bit for bit (float32). Equal
actions on every episode mean equal episodes: every evaluate.py row, oracle search start and
design-curve point of these starters is what it was. Prints, per starter and scenario, the
episodes whose actions differ (and by how much) and the two codes' wall times; exit code 1 if
any differ. The oracle's code hash (lg_env.optimal.provenance) cannot answer this: it moves
with any changed statement of the starter's files, whether or not an action moves, and covers
energy shaping's files only. Both sides run freepistonstart.maintainer.starter_side, so the
other revision needs only the catalogue's make_starter and evaluate's drive_settings. Writes
only to a temporary folder.
"""

from __future__ import annotations

import json
import sys
import tempfile
from contextlib import nullcontext
from pathlib import Path

import numpy as np

from freepistonstart.agents.catalogue import ALL_NAMES
from freepistonstart.maintainer import revision, starter_side
from freepistonstart.maintainer.command_line import parser, run
from lg_env.scenarios import SCENARIOS, episode_seeds


def differing(old: dict[str, np.ndarray], new: dict[str, np.ndarray], agent: str,
              scenario: str, episodes: int) -> tuple[list[str], int]:
    """(the episodes whose actions differ, described; the steps compared) of one cell."""
    out, steps = [], 0
    for seed in episode_seeds(0, scenario, episodes):
        key = f"{agent}/{scenario}/{seed}"
        a, b = old[key], new[key]
        steps += len(a)
        if a.shape != b.shape:
            out.append(f"{seed} (length {len(a)} -> {len(b)})")
        elif not np.array_equal(a, b):
            out.append(f"{seed} (max |action difference| {float(np.max(np.abs(a - b))):.2e})")
    return out, steps


def main(argv: list[str] | None = None) -> int:
    ap = parser("starter_code_change", __doc__)
    other = ap.add_mutually_exclusive_group(required=True)
    other.add_argument("--rev", help="the git revision to compare with (a temporary worktree)")
    other.add_argument("--checkout", type=Path, help="a checkout of the code to compare with")
    ap.add_argument("--scenarios", nargs="+", choices=list(SCENARIOS), default=list(SCENARIOS),
                    metavar="NAME")
    ap.add_argument("--agents", nargs="+", choices=list(ALL_NAMES), metavar="NAME",
                    default=["energy_shaping", "energy_shaping_encoder"])
    ap.add_argument("--episodes", type=int, default=100, help="episodes per scenario (>= 1)")

    def body() -> int:
        args = ap.parse_args(argv)
        if args.episodes < 1:
            ap.error(f"--episodes must be >= 1, got {args.episodes}")
        label = args.rev or str(args.checkout)
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / "actions.npz"
            with (revision.worktree(args.rev) if args.rev
                  else nullcontext(revision.checkout_folder(args.checkout))) as folder:
                done = revision.run_program(folder, Path(starter_side.__file__).read_text(), [
                    "actions", "--out", str(out), "--scenarios", *args.scenarios,
                    "--agents", *args.agents, "--episodes", str(args.episodes)])
            old_wall = json.loads(done.stdout.strip().splitlines()[-1])
            with np.load(out) as arrays:
                old = {k: arrays[k] for k in arrays.files}
        new, new_wall = starter_side.record_actions(args.scenarios, args.agents, args.episodes)
        total = 0
        for sc in args.scenarios:
            for agent in args.agents:
                cell = f"{agent}/{sc}"
                lines, steps = differing(old, new, agent, sc, args.episodes)
                total += len(lines)
                print(f"{agent:24s} {sc:18s} {args.episodes} episodes, {steps} steps: "
                      f"{len(lines)} differ; {label} {old_wall[cell]:.1f} s, this checkout "
                      f"{new_wall[cell]:.1f} s")
                for line in lines:
                    print(f"    differs: seed {line}")
        print(f"{total} episodes differ in all")
        return 1 if total else 0
    return run("starter_code_change", body)


if __name__ == "__main__":
    sys.exit(main())
