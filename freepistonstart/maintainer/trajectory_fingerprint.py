"""A hash of the compiled core's trajectories: equal hashes on two checkouts = the same numbers.

    python -m freepistonstart.maintainer.trajectory_fingerprint                 # this checkout
    python -m freepistonstart.maintainer.trajectory_fingerprint --rev REV       # against REV
    python -m freepistonstart.maintainer.trajectory_fingerprint --checkout DIR  # against DIR
    python -m freepistonstart.maintainer.trajectory_fingerprint --cold-start    # and the compile

For a change meant to leave every number as it was. The hash is
``lg_env.envs.fingerprint.checkout_digest`` (also ``python -m lg_env.envs.fingerprint
--digest``): the state after every 1-ms step of ``advance`` for the current, voltage and force
drives, both commutations, feed-forward on and off, on the nominal plant and on two drawn plants
(square and random commands), then the observations and rewards of the batched env on the
nominal, randomised, square-wave and generalisation scenarios under random actions, all into
one SHA-256. ``--rev`` (a temporary git worktree) or ``--checkout`` computes the other code's
hash in a process of its own (freepistonstart.maintainer.revision) and says whether the two are
equal: exit code 0 if so, 1 if not. The registered ids' committed fingerprints are checked by
``python -m lg_env.envs.fingerprint --check`` (tests/test_fingerprint.py). ``--cold-start``
also times, in a fresh process with an empty numba cache, the first ``gym.make`` step and the
first batched step (the compile a new user waits for).
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
from contextlib import nullcontext
from pathlib import Path

from freepistonstart.maintainer import revision
from freepistonstart.maintainer.command_line import parser, run

# Run in the other checkout's folder: its own lg_env, checked to be the one imported.
_DIGEST = """import sys
from pathlib import Path
import lg_env
from lg_env.envs.fingerprint import checkout_digest
where = Path(lg_env.__file__).resolve()
if Path.cwd().resolve() not in where.parents:
    sys.exit(f"lg_env was imported from {where}, not from {Path.cwd()}")
print(where)
print(checkout_digest())
"""

_COLD = """import time; t = time.perf_counter()
import gymnasium as gym, lg_env
e = gym.make('FreePistonStart-v0'); e.reset(seed=0); e.step(e.action_space.sample())
v = gym.make_vec('FreePistonStart-v0', num_envs=4); v.reset(seed=0); v.step(v.action_space.sample())
print(f'first env and batched step from a cold numba cache: {time.perf_counter() - t:.1f} s')
"""


def this_digest() -> tuple[str, str]:
    """(lg_env's file, the trajectory hash) of the code imported here."""
    import lg_env
    from lg_env.envs.fingerprint import checkout_digest
    return lg_env.__file__, checkout_digest()


def main(argv: list[str] | None = None) -> int:
    ap = parser("trajectory_fingerprint", __doc__)
    other = ap.add_mutually_exclusive_group()
    other.add_argument("--rev", help="also hash this git revision's code (a temporary worktree)")
    other.add_argument("--checkout", type=Path, help="also hash the code of this checkout")
    ap.add_argument("--cold-start", action="store_true",
                    help="also time the first env and batched step from an empty numba cache")

    def body() -> int:
        args = ap.parse_args(argv)
        digests = []
        if args.rev or args.checkout:
            with (revision.worktree(args.rev) if args.rev
                  else nullcontext(revision.checkout_folder(args.checkout))) as folder:
                where, digest = revision.run_program(folder, _DIGEST,
                                                     []).stdout.strip().splitlines()[-2:]
            digests.append(digest)
            print(f"code: {where}\nfingerprint: {digest}")
        where, digest = this_digest()
        digests.append(digest)
        print(f"code: {where}\nfingerprint: {digest}")
        if len(digests) == 2:
            print("equal: the same trajectories" if digests[0] == digests[1]
                  else "differ: the trajectories are not the same")
        if args.cold_start:
            with tempfile.TemporaryDirectory() as cache:
                subprocess.run([sys.executable, "-c", _COLD], check=True,
                               env={**os.environ, "NUMBA_CACHE_DIR": cache})
        return 0 if digests[0] == digests[-1] else 1
    return run("trajectory_fingerprint", body)


if __name__ == "__main__":
    sys.exit(main())
