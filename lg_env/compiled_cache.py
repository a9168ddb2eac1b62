"""Where numba keeps the compiled core: a folder named by a hash of the package's source.

numba's on-disk cache checks only the timestamp of the file that defines a function, so a
caller compiled against an edited callee in another module (the integrator calls the drive,
the task calls the integrator) would be served stale. Naming the cache folder by a hash of every
source file compiled into it (``lg_env``'s and the starters') makes any edit start a fresh
cache. A user's own NUMBA_CACHE_DIR wins.

The folder is lg_env/__pycache__/numba-<hash>, or $FREEPISTONSTART_NUMBA_CACHE_ROOT/numba-<hash>
if that is set: lg_env.distributed sets it to a local temporary folder for the workers of a
Ray cluster, so that a checkout shared between machines does not share one cache between them.
"""

from __future__ import annotations

import hashlib
import os
import shutil
from pathlib import Path

import numba

PACKAGE = Path(__file__).resolve().parent


# The starters compile into the same cache (their stroke model and fits); their folder is the
# checkout's agents/ or, in a wheel, freepistonstart/agents/. Found by path, not imported: this
# runs while lg_env itself is being imported.
STARTER_FOLDERS = (PACKAGE.parent / "agents", PACKAGE.parent / "freepistonstart" / "agents")


def source_hash() -> str:
    """A hash of every source file compiled into the cache. numba's cache entries also name the
    module they were compiled in, so a module that is renamed or moves package must start a
    fresh cache too: the starters' sources are hashed with their folder."""
    h = hashlib.sha256()
    for root in (PACKAGE, *(f for f in STARTER_FOLDERS if f.is_dir())):
        for path in sorted(root.rglob("*.py")):
            h.update(f"{root.name}/{path.relative_to(root).as_posix()}".encode())
            h.update(path.read_bytes())
    return h.hexdigest()[:16]


CACHE_ROOT_VARIABLE = "FREEPISTONSTART_NUMBA_CACHE_ROOT"


def configure() -> None:
    if os.environ.get("NUMBA_CACHE_DIR"):
        return
    root = Path(os.environ.get(CACHE_ROOT_VARIABLE) or PACKAGE / "__pycache__")
    folder = root / f"numba-{source_hash()}"
    numba.config.CACHE_DIR = str(folder)
    for old in folder.parent.glob("numba-*"):       # caches of earlier source states
        if old != folder:
            shutil.rmtree(old, ignore_errors=True)
    announce_first_compile(folder)


def announce_first_compile(folder: Path) -> None:
    """Say, on a terminal, that the first run compiles for a while (otherwise it sits silent
    for ~40 s). Only on a terminal: scripted runs and their one-line error contracts see
    nothing."""
    import sys
    if sys.stderr.isatty() and not (folder.is_dir() and any(folder.rglob("*.nbi"))):
        print("lg_env: the first run on this machine and source version compiles the physics "
              f"core (about 40 s on 2 cores) into {folder}; later runs load it in ~1 s",
              file=sys.stderr, flush=True)


def cache_folder() -> Path:
    """The folder numba reads and writes the compiled core in, in this process."""
    return Path(numba.config.CACHE_DIR or PACKAGE / "__pycache__")


def warm() -> dict[str, object]:
    """Compile (first time on a machine) or load from the cache every compiled function a
    training or evaluation run calls: the single and the batched step and the oracle's replay.
    Returns what it cost: seconds, the cache folder and whether it held compiled code before."""
    import time

    import gymnasium as gym
    import numpy as np

    import lg_env  # noqa: F401  (registers the environments)

    folder = cache_folder()
    had_cache = any(folder.rglob("*.nbi")) if folder.is_dir() else False
    t0 = time.perf_counter()
    env = gym.make("FreePistonStart-v0")
    env.reset(seed=0)
    env.step(np.zeros(1, dtype=np.float32))
    venv = gym.make_vec("FreePistonStart-v0", num_envs=2, vectorization_mode="vector_entry_point")
    venv.reset(seed=0)
    venv.step(np.zeros((2, 1), dtype=np.float32))
    from lg_env.optimal import rollout
    from lg_env.optimal.episode import make_episode

    ep = make_episode("FreePistonStart-v0", 0)
    rollout.replay(ep.S0, ep.P, ep.T, ep.n_substeps, np.zeros(1), np.zeros(rollout.N_STATS))
    return {"seconds": round(time.perf_counter() - t0, 3), "cache_dir": str(folder),
            "had_cache": had_cache, "pid": os.getpid()}
