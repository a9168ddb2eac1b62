"""A hash of the compiled core's trajectories: equal hashes on two checkouts = the same numbers.

    python docs/experiments/trajectory_fingerprint.py                  # this checkout
    PYTHONPATH=/tmp/before python docs/experiments/trajectory_fingerprint.py   # another one
    python docs/experiments/trajectory_fingerprint.py --cold-start     # and the cold compile

For a change meant to leave every number as it was (session 19's borrowed views): the state
after every 1-ms step of ``advance`` for the current, voltage and force drives, both
commutations, feed-forward on and off, on the nominal plant and on two drawn plants (square and
random commands), then the observations and rewards of the batched env on the nominal,
randomised, square-wave and generalisation scenarios under random actions, all into one
SHA-256. ``--cold-start`` also times, in a fresh process with an empty numba cache, the first
``gym.make`` step and the first batched step (the compile a new user waits for).
"""

from __future__ import annotations

import argparse
import hashlib
import os
import subprocess
import sys
import tempfile

import gymnasium as gym
import numpy as np

import lg_env
from lg_env.config import load_plant_config
from lg_env.plant import layout
from lg_env.plant.integrator import advance, reset_state
from lg_env.plant.model import pack

_COLD = """import time; t = time.perf_counter()
import gymnasium as gym, lg_env
e = gym.make('FreePistonStart-v0'); e.reset(seed=0); e.step(e.action_space.sample())
v = gym.make_vec('FreePistonStart-v0', num_envs=4); v.reset(seed=0); v.step(v.action_space.sample())
print(f'first env and batched step from a cold numba cache: {time.perf_counter() - t:.1f} s')
"""


def fingerprint() -> str:
    h = hashlib.sha256()
    cfg = load_plant_config()
    rng = np.random.default_rng(1)
    for drive, scale in (("current", 34.0), ("voltage", 1.0), ("force", 800.0)):
        for comm in ("six_step", "square_wave"):
            for ff in (True, False):
                for trial in range(3):
                    c = cfg if trial == 0 else cfg.replace(
                        phase_inductance=float(rng.uniform(0.5, 4.0)),
                        translator_mass=float(rng.uniform(4.5, 5.5)))
                    P = pack(c, drive, comm, ff)
                    S = np.zeros(layout.N_STATE)
                    reset_state(S, P, 0.0)
                    for k in range(400):
                        a = (1.0 if (k // 7) % 2 else -1.0) if trial != 2 else rng.uniform(-1, 1)
                        advance(S, P, a * scale, 5)
                        h.update(S.tobytes())
                        if S[layout.S_HEAD] > 0.5:
                            reset_state(S, P, 0.0)
    for env_id in ("FreePistonStart-v0", "FreePistonStartRandomized-v0",
                   "FreePistonStartSquareWave-v0", "FreePistonStartGeneralization-v0"):
        envs = gym.make_vec(env_id, num_envs=32)
        envs.reset(seed=3)
        envs.action_space.seed(3)
        for _ in range(600):
            obs, reward, _, _, _ = envs.step(envs.action_space.sample())
            h.update(obs.tobytes())
            h.update(reward.tobytes())
    return h.hexdigest()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cold-start", action="store_true")
    args = ap.parse_args()
    print(f"code: {lg_env.__file__}")
    print(f"fingerprint: {fingerprint()}")
    if args.cold_start:
        with tempfile.TemporaryDirectory() as cache:
            subprocess.run([sys.executable, "-c", _COLD], check=True,
                           env={**os.environ, "NUMBA_CACHE_DIR": cache})


if __name__ == "__main__":
    main()
