"""Another revision's code, run in a process of its own, for the tools that compare two codes.

:func:`worktree` checks a git revision out into a temporary worktree; :func:`run_program` runs a
Python program there (``python - ARGS``, the program on stdin). Such a program imports ``lg_env``
and the starters from that folder first, since Python puts the working folder of a program read
from stdin at the head of ``sys.path``. An editable install maps ``freepistonstart.agents`` and
``lg_env._configs`` onto its own checkout by name, so a worktree gets the two links a wheel has
(``freepistonstart/agents -> agents``, ``lg_env/_configs -> configs``), and the programs check
where their modules came from. A tool passes its own source as the program: both codes run the
same measurement, and the tool imports nothing of this package on that side (an older revision
has none of it).
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

from freepistonstart.maintainer.command_line import ToolError

# Where the wheel puts a folder of the checkout: (link in the worktree, the folder it points at)
WHEEL_LINKS = (("freepistonstart/agents", "../agents"), ("lg_env/_configs", "../configs"))


def repository() -> Path:
    """The git checkout the tool is run in (the working folder's)."""
    out = subprocess.run(["git", "rev-parse", "--show-toplevel"], capture_output=True, text=True)
    if out.returncode != 0:
        raise ToolError("run it inside the git checkout whose revisions it compares "
                        f"(git: {out.stderr.strip() or 'not a repository'})")
    return Path(out.stdout.strip())


@contextmanager
def worktree(rev: str) -> Iterator[Path]:
    """A temporary worktree of ``rev`` (removed afterwards), with the wheel's links added."""
    repo = repository()
    folder = Path(tempfile.mkdtemp(prefix="freepistonstart-rev-"))
    made = subprocess.run(["git", "worktree", "add", "--detach", str(folder), rev], cwd=repo,
                          capture_output=True, text=True)
    if made.returncode != 0:
        shutil.rmtree(folder, ignore_errors=True)
        raise ToolError(f"--rev {rev!r}: git worktree add failed: "
                        f"{made.stderr.strip().splitlines()[-1] if made.stderr.strip() else ''}")
    try:
        for link, target in WHEEL_LINKS:
            path = folder / link
            if path.parent.is_dir() and (path.parent / target).is_dir() and not path.exists():
                path.symlink_to(target, target_is_directory=True)
        yield folder
    finally:
        subprocess.run(["git", "worktree", "remove", "--force", str(folder)], cwd=repo,
                       capture_output=True)
        shutil.rmtree(folder, ignore_errors=True)


def checkout_folder(path: Path) -> Path:
    """A folder holding another checkout's code (lg_env/ at least), resolved."""
    folder = Path(path).resolve()
    if not (folder / "lg_env" / "__init__.py").is_file():
        raise ToolError(f"--checkout {path}: no lg_env/__init__.py there (give the folder of a "
                        "checkout of this project)")
    return folder


def run_program(folder: Path, source: str, args: list[str]) -> subprocess.CompletedProcess:
    """``python - ARGS`` with the program ``source`` on stdin, in ``folder``; output captured.
    A failure is a ToolError with the program's last line of stderr."""
    done = subprocess.run([sys.executable, "-", *args], input=source, cwd=folder,
                          capture_output=True, text=True)
    if done.returncode != 0:
        last = done.stderr.strip().splitlines()[-1] if done.stderr.strip() else ""
        raise ToolError(f"the code in {folder} failed (exit {done.returncode}): {last}")
    return done
