"""Command line of the oracle: ``python -m freepistonstart.oracle --env ENV_ID --seed N --json FILE``.

Progress goes to stderr; the result (lg_env.optimal.solve, from energy shaping's episode) to --json and a one-line summary to
stdout. Bad input (an unknown id, a seed out of range, a plant override out of range, bad JSON):
one line on stderr, exit code 2. No start found is an answer, not an error: exit code 0, the JSON
says t_opt_s = null with the largest turning point and peak pressure reached.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import lg_env
from lg_env.optimal.bound import DEFAULT_LEAK_ALLOWANCE
from lg_env.optimal.episode import OracleInputError, check_env_id, check_seed, parse_env_kwargs
from lg_env.optimal.search import MissingOptimiser
from lg_env.optimal.solve import DEFAULT_BUDGET
from lg_env.tools import atomic_files


class _OneLine(argparse.ArgumentParser):
    def error(self, message: str):
        raise OracleInputError(message)


def parse(argv: list[str] | None, prog: str | None = None) -> argparse.Namespace:
    p = _OneLine(prog=prog or "python -m freepistonstart.oracle", description=__doc__.split("\n")[0])
    p.add_argument("--version", action="version", version=f"%(prog)s {lg_env.__version__}")
    p.add_argument("--env", required=True, metavar="ENV_ID",
                   help=f"environment id (required, no default); known: "
                   f"{', '.join(lg_env.ENV_IDS)}")
    p.add_argument("--seed", required=True, type=int,
                   help="reset seed of the episode (required, no default)")
    p.add_argument("--env-kwargs", metavar="JSON", help="gym.make keyword arguments as JSON, "
                   "e.g. '{\"plant\": {\"bus_voltage\": 60}}' (default: none, the id's own)")
    p.add_argument("--json", type=Path, metavar="FILE",
                   help="write the result here (default: none, the summary line only)")
    p.add_argument("--budget", type=int, default=DEFAULT_BUDGET,
                   help=f"plan evaluations (default {DEFAULT_BUDGET})")
    p.add_argument("--leak-allowance", type=float, default=DEFAULT_LEAK_ALLOWANCE,
                   help="the lower bound's assumption: no trapped charge loses more than this "
                   f"fraction of its mass (default {DEFAULT_LEAK_ALLOWANCE}; 1: no assumption, "
                   "a lower bound for every controller; lg_env/optimal/bound.py)")
    p.add_argument("--quiet", action="store_true",
                   help="no progress lines (default: off, progress on stderr)")
    args = p.parse_args(argv)
    check_env_id(args.env)
    check_seed(args.seed)
    args.kwargs = parse_env_kwargs(args.env_kwargs)
    if not 0.0 <= args.leak_allowance <= 1.0:
        raise OracleInputError(f"--leak-allowance must be in [0, 1], got {args.leak_allowance}")
    if not 100 <= args.budget <= 10_000_000:
        raise OracleInputError(f"--budget must be in [100, 10000000], got {args.budget}")
    if args.json is not None and args.json.is_dir():
        raise OracleInputError(f"--json {args.json} is a directory; give a file name")
    return args


def main(argv: list[str] | None = None, prog: str | None = None) -> int:
    """``python -m freepistonstart.oracle``; ``prog``: the console script's name (freepiston-oracle)."""
    try:
        args = parse(argv, prog)
        from freepistonstart.oracle import solve_episode
        progress = None if args.quiet else (lambda m: print(m, file=sys.stderr, flush=True))
        result = solve_episode(args.env, args.seed, args.kwargs, budget=args.budget,
                               leak_allowance=args.leak_allowance, progress=progress)
    except (OracleInputError, MissingOptimiser) as err:
        print(f"freepistonstart.oracle: error: {err}", file=sys.stderr)
        return 2
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        atomic_files.write_text(args.json, json.dumps(result, indent=1))
    if result["t_opt_s"] is not None:
        print(f"{args.env} seed {args.seed}: start at {result['t_opt_s']:.3f} s "
              f"({result['strokes']} turning points; replay {'ok' if result['replay_success'] else 'FAILED'}); "
              f"lower bound {result['t_lower_bound_s']:.3f} s; energy shaping "
              f"{result['energy_shaping_t_s'] if result['energy_shaping_t_s'] is None else round(result['energy_shaping_t_s'], 3)} s; "
              f"{result['evaluations']} evaluations, {result['wall_s']:.1f} s")
    else:
        print(f"{args.env} seed {args.seed}: no start found within the "
              f"time limit; largest turning point {result['max_turning_point_mm']:.2f} mm, "
              f"peak pressure {result['peak_pressure_bar']:.2f} bar; {result['wall_s']:.1f} s")
    return 0
