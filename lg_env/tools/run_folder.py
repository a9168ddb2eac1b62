"""What the project wrote into a run or sweep folder, so that ``--overwrite`` removes that and
nothing else.

Each run folder and each sweep folder holds ``manifest.txt``: one path per line, relative to
the folder, added *before* the file is written (a process killed while writing still has its
file listed). A line ending in ``/`` is a folder the project made (removed once empty); one
ending in ``/**`` is a folder whose whole content the project's libraries wrote (TensorBoard's
log folder of a run); a listed folder holding its own manifest (a sweep's run) is cleared by
that one. :func:`remove_written` removes exactly the listed paths, with the temporary files an
interrupted atomic write left of them (lg_env.tools.atomic_files), never through a symbolic link and
never outside the folder; whatever else is there stays. A folder without a manifest was not
written by this project and is never cleared.
"""

from __future__ import annotations

import contextlib
import os
import shutil
from pathlib import Path, PurePosixPath
from typing import Any, Iterator

from lg_env.tools import atomic_files

MANIFEST = "manifest.txt"
HEADER = ("# Paths freepistonstart wrote into this folder (relative to it); --overwrite removes "
          "these and nothing else.\n")


class Manifest:
    """The manifest of one folder; ``add`` lists a path, the write methods list it and write it
    atomically."""

    def __init__(self, folder: str | os.PathLike) -> None:
        self.folder = Path(folder)
        self.path = self.folder / MANIFEST
        self._listed: set[str] | None = None

    def listed(self) -> set[str]:
        if self._listed is None:
            self._listed = set(entries(self.folder))
        return self._listed

    def add(self, path: str | os.PathLike, kind: str = "file") -> None:
        """Lists path (inside the folder); kind: "file", "folder" or "tree"."""
        rel = self.relative(path)
        line = rel + {"file": "", "folder": "/", "tree": "/**"}[kind]
        if line in self.listed():
            return
        self.folder.mkdir(parents=True, exist_ok=True)
        new = not self.path.exists()
        with open(self.path, "a") as f:
            f.write((HEADER if new else "") + line + "\n")
            f.flush()
            os.fsync(f.fileno())
        self.listed().add(line)

    def relative(self, path: str | os.PathLike) -> str:
        """path (under the folder, or relative to it) relative to the folder."""
        path = Path(path)
        try:
            rel = path.relative_to(self.folder)
        except ValueError:
            if path.is_absolute():
                raise ValueError(f"{path} is not inside {self.folder}") from None
            rel = path
        return PurePosixPath(rel).as_posix()

    def add_folder(self, path: str | os.PathLike) -> Path:
        """Lists a folder (and the folders between it and this one), then makes it."""
        parts = PurePosixPath(self.relative(path)).parts
        for k in range(1, len(parts) + 1):
            self.add("/".join(parts[:k]), "folder")
        path = self.folder.joinpath(*parts)
        path.mkdir(parents=True, exist_ok=True)
        return path

    @contextlib.contextmanager
    def replaced(self, path: str | os.PathLike) -> Iterator[Path]:
        """atomic_files.replaced, the path listed first."""
        parts = PurePosixPath(self.relative(path)).parts
        if len(parts) > 1:
            self.add_folder("/".join(parts[:-1]))
        else:
            self.folder.mkdir(parents=True, exist_ok=True)
        self.add("/".join(parts))
        with atomic_files.replaced(self.folder.joinpath(*parts)) as tmp:
            yield tmp

    def write_text(self, path: str | os.PathLike, text: str) -> Path:
        with self.replaced(path) as tmp:
            tmp.write_text(text)
        return Path(path)

    def write_json(self, path: str | os.PathLike, obj: Any, **dumps: Any) -> Path:
        import json
        dumps.setdefault("indent", 1)
        return self.write_text(path, json.dumps(obj, **dumps))

    def write_yaml(self, path: str | os.PathLike, obj: Any) -> Path:
        import yaml
        return self.write_text(path, yaml.safe_dump(obj, sort_keys=False))


def entries(folder: str | os.PathLike) -> list[str]:
    """The lines of a folder's manifest (comments and blank lines left out), in order."""
    try:
        text = (Path(folder) / MANIFEST).read_text()
    except (OSError, UnicodeDecodeError):
        return []
    return [line for line in text.splitlines() if line.strip() and not line.startswith("#")]


def has_manifest(folder: str | os.PathLike) -> bool:
    path = Path(folder) / MANIFEST
    return path.is_file() and not path.is_symlink()


def _inside(folder: Path, rel: str) -> Path | None:
    """folder/rel if rel is a plain relative path reached without a symbolic link, else None."""
    parts = PurePosixPath(rel).parts
    if not parts or PurePosixPath(rel).is_absolute() or any(p in ("..", ".") for p in parts):
        return None
    path = folder
    for part in parts[:-1]:
        path = path / part
        if path.is_symlink() or (path.exists() and not path.is_dir()):
            return None
    return path / parts[-1]


def remove_written(folder: str | os.PathLike) -> list[Path]:
    """Removes what the manifest of folder lists (see the module's docstring) and the manifest;
    the folder too if that leaves it empty. Returns what is left in it (not the project's).
    A folder that is a link, or has no manifest, is not touched (ValueError)."""
    folder = Path(folder)
    if folder.is_symlink() or not folder.is_dir():
        raise ValueError(f"{folder} is not a folder (a link is never followed); nothing removed")
    if not has_manifest(folder):
        raise ValueError(f"{folder} has no {MANIFEST} (it was not written by this version of "
                         "freepistonstart); nothing removed")
    for line in reversed(entries(folder)):
        kind = "tree" if line.endswith("/**") else "folder" if line.endswith("/") else "file"
        path = _inside(folder, line.removesuffix("/**").rstrip("/"))
        if path is None or path.is_symlink():
            continue                               # not a path the project wrote
        if kind == "file":
            for p in [path, *atomic_files.temporary_siblings(path)]:
                if p.is_file() and not p.is_symlink():
                    p.unlink()
        elif kind == "tree":
            if path.is_dir():
                shutil.rmtree(path)                # removes links inside, never follows them
        elif path.is_dir():
            if has_manifest(path):
                remove_written(path)
            with contextlib.suppress(OSError):
                path.rmdir()                       # only if empty: what else is there stays
    (folder / MANIFEST).unlink()
    left = sorted(folder.rglob("*"))
    if not left:
        folder.rmdir()
    return left
