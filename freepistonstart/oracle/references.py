"""The shipped oracle solutions of evaluate.py's episodes, a stale one solved again from energy
shaping's episode (:func:`freepistonstart.oracle.solve_episode`)."""

from __future__ import annotations

from pathlib import Path
from typing import Callable

from lg_env.optimal import solutions
from lg_env.optimal.solutions import DATA_FILE, remember_solved
from freepistonstart.oracle import solve_episode

__all__ = ["References", "remember_solved"]


class References(solutions.References):
    """Oracle entries for (scenario, seed), from the shipped file or solved as the benchmark
    solves them."""

    def __init__(self, path: Path = DATA_FILE,
                 note: Callable[[str], None] | None = None) -> None:
        super().__init__(solve_episode, path, note)
