"""A hash of the compiled core's trajectories: equal hashes on two checkouts = the same numbers.

    python docs/experiments/trajectory_fingerprint.py                  # this checkout
    PYTHONPATH=/tmp/before python /tmp/before/docs/experiments/trajectory_fingerprint.py  # another
    python docs/experiments/trajectory_fingerprint.py --cold-start     # and the cold compile

For a change meant to leave every number as it was (another checkout runs its own copy of
this script: older copies compute the same hash inline). The hash is
``lg_env.envs.fingerprint.checkout_digest`` (also ``python -m lg_env.envs.fingerprint
--digest``): the state after every 1-ms step of ``advance`` for the current, voltage and force
drives, both commutations, feed-forward on and off, on the nominal plant and on two drawn plants
(square and random commands), then the observations and rewards of the batched env on the
nominal, randomised, square-wave and generalisation scenarios under random actions, all into
one SHA-256. The registered ids' committed fingerprints are checked by
``python -m lg_env.envs.fingerprint --check`` (tests/test_fingerprint.py). ``--cold-start``
also times, in a fresh process with an empty numba cache, the first ``gym.make`` step and the
first batched step (the compile a new user waits for).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile

import lg_env
from lg_env.envs.fingerprint import checkout_digest

_COLD = """import time; t = time.perf_counter()
import gymnasium as gym, lg_env
e = gym.make('FreePistonStart-v0'); e.reset(seed=0); e.step(e.action_space.sample())
v = gym.make_vec('FreePistonStart-v0', num_envs=4); v.reset(seed=0); v.step(v.action_space.sample())
print(f'first env and batched step from a cold numba cache: {time.perf_counter() - t:.1f} s')
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cold-start", action="store_true",
                    help="also time the first env and batched step from an empty numba cache")
    args = ap.parse_args()
    print(f"code: {lg_env.__file__}")
    print(f"fingerprint: {checkout_digest()}")
    if args.cold_start:
        with tempfile.TemporaryDirectory() as cache:
            subprocess.run([sys.executable, "-c", _COLD], check=True,
                           env={**os.environ, "NUMBA_CACHE_DIR": cache})


if __name__ == "__main__":
    main()
