"""Wall time of a hand-designed starter's episodes in one scenario (the env step included).

    python -m freepistonstart.maintainer.starter_cost                 # energy shaping at 60 V
    python -m freepistonstart.maintainer.starter_cost --scenario nominal --agent energy_shaping_encoder
    python -m freepistonstart.maintainer.starter_cost --profile       # cProfile, by own time
    python -m freepistonstart.maintainer.starter_cost --rev d4e4f2c   # and that revision's code

Plays --episodes episodes of evaluate.py's default seeds after one warm-up episode, best of
--repeats; prints ms per episode and per control step. It uses only what earlier versions had
too (the catalogue's make_starter, play_episode, evaluate's drive_settings), so ``--rev REV`` (a
temporary git worktree) or ``--checkout DIR`` times that code as well, in a process of its own,
printed before this checkout's (freepistonstart.maintainer.starter_side).
"""

from __future__ import annotations

import json
import sys
from contextlib import nullcontext
from pathlib import Path

from freepistonstart.agents.catalogue import HAND_DESIGNED
from freepistonstart.maintainer import revision, starter_side
from freepistonstart.maintainer.command_line import parser, run
from lg_env.scenarios import SCENARIOS


def main(argv: list[str] | None = None) -> int:
    ap = parser("starter_cost", __doc__)
    ap.add_argument("--scenario", default="bus_60v", choices=list(SCENARIOS))
    ap.add_argument("--agent", default="energy_shaping", choices=list(HAND_DESIGNED),
                    metavar="NAME", help="a hand-designed starter (default energy_shaping)")
    ap.add_argument("--episodes", type=int, default=5, help="timed episodes (>= 1)")
    ap.add_argument("--repeats", type=int, default=2, help="repeats, the best kept (>= 1)")
    ap.add_argument("--profile", action="store_true", help="cProfile this checkout's episodes")
    other = ap.add_mutually_exclusive_group()
    other.add_argument("--rev", help="also time this git revision's code (a temporary worktree)")
    other.add_argument("--checkout", type=Path, help="also time the code of this checkout")

    def body() -> None:
        args = ap.parse_args(argv)
        for name in ("episodes", "repeats"):
            if getattr(args, name) < 1:
                ap.error(f"--{name} must be >= 1, got {getattr(args, name)}")
        if args.profile:
            starter_side.measure_cost(args.scenario, args.agent, args.episodes,
                                      args.repeats, profile=True)
            return
        results = []
        if args.rev or args.checkout:
            with (revision.worktree(args.rev) if args.rev
                  else nullcontext(revision.checkout_folder(args.checkout))) as folder:
                done = revision.run_program(folder, Path(starter_side.__file__).read_text(), [
                    "cost", "--scenario", args.scenario, "--agent", args.agent,
                    "--episodes", str(args.episodes), "--repeats", str(args.repeats)])
            results.append(json.loads(done.stdout.strip().splitlines()[-1]))
        results.append(starter_side.measure_cost(args.scenario, args.agent, args.episodes,
                                                 args.repeats))
        for r in results:
            print(f"{args.agent} on {args.scenario} ({r['code']}): {r['ms_per_episode']:.1f} ms "
                  f"per episode, {r['us_per_step']:.0f} us per step ({r['steps_per_episode']} "
                  f"steps an episode; best of {args.repeats})")
    return run("starter_cost", body)


if __name__ == "__main__":
    sys.exit(main())
