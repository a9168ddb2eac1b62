"""Where numba keeps the compiled core: a folder named by a hash of the package's source.

numba's on-disk cache checks only the timestamp of the file that defines a function, so a
caller compiled against an edited callee in another module (the integrator calls the drive,
the task calls the integrator) would be served stale. Naming the cache folder by a hash of every
source file compiled into it (``lg_env``'s and the starters') makes any edit start a fresh
cache. A user's own NUMBA_CACHE_DIR wins.

The folder is lg_env/__pycache__/numba-<hash>, or $FREEPISTONSTART_NUMBA_CACHE_ROOT/numba-<hash>
if that is set: lg_env.tools.distributed sets it to a local temporary folder for the workers of a
Ray cluster, so that a checkout shared between machines does not share one cache between them.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import stat
from pathlib import Path

import numba

PACKAGE = Path(__file__).resolve().parents[1]     # lg_env/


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


# Written into every cache folder this project creates: only such folders are ever removed.
MARKER = ".freepistonstart-cache"
# A cache of an earlier source state is removed only when unused this long: a process of that
# state may still be running (a long re-solve reads its cache for an hour without writing).
STALE_AFTER_S = 24 * 3600


class CacheFolderError(RuntimeError):
    """A cache folder that is not this user's alone: numba unpickles its index files, so a
    folder another user can write into could run their code in this process."""


def private_folder(path: Path) -> Path:
    """Create path with mode 0700, or check an existing one: a real directory (not a link),
    owned by this user, with no access for anyone else."""
    path.mkdir(mode=0o700, parents=True, exist_ok=True)
    st = os.lstat(path)
    if not stat.S_ISDIR(st.st_mode) or st.st_uid != os.getuid() or st.st_mode & 0o077:
        raise CacheFolderError(
            f"{path}: owned by uid {st.st_uid} with mode {stat.S_IMODE(st.st_mode):o}, not this "
            f"user's (uid {os.getuid()}) alone; numba loads code from its cache, so it is not "
            "used. Remove it, or set NUMBA_CACHE_DIR to a folder of your own")
    return path


def configure() -> None:
    """Point numba's cache at this source state's folder. Under the package (a user's own
    install) the folder is created as usual; under FREEPISTONSTART_NUMBA_CACHE_ROOT (a
    cluster worker's temporary folder, shared by every user of the node) it must be this
    user's alone (private_folder)."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return
    shared_root = os.environ.get(CACHE_ROOT_VARIABLE)
    root = Path(shared_root or PACKAGE / "__pycache__")
    folder = root / f"numba-{source_hash()}"
    try:
        if shared_root:
            private_folder(root)
            private_folder(folder)
        else:
            folder.mkdir(parents=True, exist_ok=True)
        (folder / MARKER).touch()
    except OSError:
        pass             # a read-only install: numba then compiles in memory and says so
    numba.config.CACHE_DIR = str(folder)
    remove_stale_caches(folder)
    announce_first_compile(folder)


def remove_stale_caches(folder: Path, now: float | None = None) -> list[Path]:
    """Remove the caches of earlier source states beside folder: only folders this project
    made (they hold MARKER) and unused for STALE_AFTER_S. Returns what it removed."""
    import time
    now = time.time() if now is None else now
    removed = []
    for old in folder.parent.glob("numba-*"):
        marker = old / MARKER
        if old == folder or old.is_symlink() or not marker.is_file():
            continue
        if now - max(marker.stat().st_mtime, old.stat().st_mtime) > STALE_AFTER_S:
            shutil.rmtree(old, ignore_errors=True)
            removed.append(old)
    return removed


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
