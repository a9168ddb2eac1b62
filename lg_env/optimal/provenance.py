"""What a generated artefact was computed from, and the check that it still holds.

A fingerprint has three parts, each a SHA-256:

* ``episode``: the arrays ``env.reset(seed)`` leaves (start state, packed plant and task) with
  the environment id and kwargs: the plant drawn, the drive mode and the task;
* ``code``: the source of everything that decides the numbers: the plant core, the task step,
  the environment, the oracle, the energy-shaping starter its callers start it from (and the
  code that plays that start, freepistonstart/oracle/starts.py), and the plant config file's
  values. The source is hashed without its comments, docstrings and blank lines
  (:func:`behaviour_source`), so rewording documentation keeps every shipped solution, while any
  change to a statement refuses it;
* ``config_hash``: both together (what a result file is keyed by).

A new drive model changes ``code`` (and usually ``episode``), so every artefact computed before
it is refused or recomputed on load.
"""

from __future__ import annotations

import hashlib
import json
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
# The files whose change can move an oracle result, relative to the repository / package root.
# The starters and the programs are layers above this package: their source is read here as
# text, not imported (their folders located by importlib.util.find_spec, which runs no starter
# module), since the references' numbers depend on it.
CODE_FILES: tuple[str, ...] = (
    "lg_env/plant/*.py", "lg_env/envs/task.py", "lg_env/envs/fields.py",
    "lg_env/envs/freepiston_start.py",
    "lg_env/config.py", "lg_env/optimal/rollout.py", "lg_env/optimal/oracle.py",
    "lg_env/optimal/search.py", "lg_env/optimal/bound.py", "lg_env/optimal/global_search.py",
    "lg_env/optimal/solve.py", "agents/energy_shaping.py", "agents/stroke_model.py",
    "agents/identification.py", "agents/base.py", "freepistonstart/oracle/starts.py",
    "lg_env/paper/force_speed.py",     # the energy-shaping starter's force map
)


def _chars(line: str, byte_offset: int) -> int:
    """ast gives columns in UTF-8 bytes, tokenize in characters."""
    return len(line.encode()[:byte_offset].decode(errors="ignore"))


def behaviour_source(text: str) -> str:
    """Python source without what cannot change behaviour: comments, docstrings, trailing
    spaces and blank lines. Docstrings are located by the ``ast`` module and comments by
    ``tokenize``, both by position in the text, so the result is the same on every Python
    version (a dump of the syntax tree would not be: its fields change between versions)."""
    import ast
    import io
    import tokenize

    lines = text.splitlines()
    cuts: list[tuple[int, int, int, int]] = []     # (line0, col0, line1, col1), 1-based lines
    for node in ast.walk(ast.parse(text)):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            body = node.body
            if (body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant)
                    and isinstance(body[0].value.value, str)):
                d = body[0]
                cuts.append((d.lineno, _chars(lines[d.lineno - 1], d.col_offset),
                             d.end_lineno, _chars(lines[d.end_lineno - 1], d.end_col_offset)))
    for tok in tokenize.generate_tokens(io.StringIO(text).readline):
        if tok.type == tokenize.COMMENT:
            (r0, c0), (r1, c1) = tok.start, tok.end
            cuts.append((r0, c0, r1, c1))
    for r0, c0, r1, c1 in sorted(cuts, reverse=True):     # from the end: positions stay valid
        head, tail = lines[r0 - 1][:c0], lines[r1 - 1][c1:]
        lines[r0 - 1:r1] = [head + tail]
    return "\n".join(line.rstrip() for line in lines if line.strip())


@lru_cache(maxsize=1)
def code_hash() -> str:
    """The code files, and the shipped plant config's *values* (the starter's nominal plant;
    its units, ranges and source notes do not move a result, so editing them keeps the
    shipped solutions)."""
    import importlib.util
    from lg_env.config import load_plant_config
    # Each folder where its package is (checkout, editable or wheel install: the starters are
    # freepistonstart.agents, whose folder is the checkout's agents/), hashed under its
    # checkout name; the import name of the starters is not behaviour.
    def folder(package: str) -> Path:
        return Path(importlib.util.find_spec(package).submodule_search_locations[0]).resolve()
    folders = {"lg_env": Path(__file__).resolve().parents[1],
               "agents": folder("freepistonstart.agents"),
               "freepistonstart": folder("freepistonstart")}
    h = hashlib.sha256()
    for pattern in CODE_FILES:
        top, rest = pattern.split("/", 1)
        for path in sorted(folders[top].glob(rest)):
            h.update(f"{top}/{path.relative_to(folders[top]).as_posix()}".encode())
            text = path.read_text().replace("freepistonstart.agents", "agents")
            h.update((behaviour_source(text) if path.suffix == ".py" else text).encode())
    h.update(np.ascontiguousarray(load_plant_config().pack(), dtype=np.float64).tobytes())
    return h.hexdigest()


def episode_hash(env_id: str, env_kwargs: dict[str, Any], S0: np.ndarray, P: np.ndarray,
                 T: np.ndarray) -> str:
    h = hashlib.sha256()
    h.update(json.dumps({"env_id": env_id, "env_kwargs": env_kwargs}, sort_keys=True,
                        default=str).encode())
    for a in (S0, P, T):
        h.update(np.ascontiguousarray(a, dtype=np.float64).tobytes())
    return h.hexdigest()


def combined_hash(episode: str, code: str) -> str:
    """The ``config_hash`` of an episode hash and a code hash."""
    return hashlib.sha256((episode + code).encode()).hexdigest()


def fingerprint(env_id: str, env_kwargs: dict[str, Any], S0, P, T) -> dict[str, str]:
    ep = episode_hash(env_id, env_kwargs, S0, P, T)
    code = code_hash()
    return {"episode": ep, "code": code, "config_hash": combined_hash(ep, code)}


def versions() -> dict[str, str]:
    """The package versions every result file records (lg_env.tools.run_record)."""
    from lg_env.tools.run_record import package_versions
    return package_versions()
