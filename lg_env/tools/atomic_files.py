"""Writes that cannot be left half done, and reads that fail in one line.

Every record, summary, JSON file and policy file the project writes goes through
:func:`replaced` (or the ``write_*`` functions built on it): the content is written to a
temporary file in the destination's own folder, flushed and fsynced, then renamed over the
destination with ``os.replace``, which is atomic on one file system. A reader, a crash or an
interruption therefore sees the old file or the new one, never a truncated one; a failed write
leaves no temporary file behind.

The temporary file is ``.<stem>.<random>.tmp<suffix>`` (the suffix kept, as stable-baselines3's
``model.save`` appends ``.zip`` to a path without it); :func:`temporary_siblings` finds the ones
a killed process left, so that the files a run wrote can be removed with them.

:func:`check_writable` tries a location before a run of minutes rather than after it;
:func:`read_json` and :func:`read_yaml` turn a corrupt or truncated file into a
:class:`CorruptFile` naming it.
"""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from pathlib import Path
from typing import Any, Iterator

TEMP_MARK = ".tmp"


class CorruptFile(ValueError):
    """A file that is missing, unreadable, truncated or not the format expected (one line)."""


class NotWritable(ValueError):
    """An output location that cannot be written (one line)."""


def _fsync_folder(folder: Path) -> None:
    """Makes a rename durable; a file system that cannot open folders is left as it is."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


@contextlib.contextmanager
def replaced(path: str | os.PathLike) -> Iterator[Path]:
    """Yields a temporary path next to ``path``; when the block ends without an error, the file
    written there is fsynced and renamed to ``path``; on an error (or an interruption) it is
    removed and ``path`` is left as it was."""
    path = Path(path)
    fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.",
                                suffix=f"{TEMP_MARK}{path.suffix}")
    os.close(fd)
    tmp = Path(name)
    try:
        yield tmp
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    _fsync_folder(path.parent)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    with replaced(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def write_text(path: str | os.PathLike, text: str) -> Path:
    with replaced(path) as tmp:
        tmp.write_text(text)
    return Path(path)


def write_json(path: str | os.PathLike, obj: Any, **dumps: Any) -> Path:
    """``json.dumps(obj, **dumps)`` into path (indent=1 unless given)."""
    dumps.setdefault("indent", 1)
    return write_text(path, json.dumps(obj, **dumps))


def write_yaml(path: str | os.PathLike, obj: Any) -> Path:
    import yaml
    return write_text(path, yaml.safe_dump(obj, sort_keys=False))


def temporary_siblings(path: str | os.PathLike) -> list[Path]:
    """The temporary files :func:`replaced` makes for ``path`` that are still there (a process
    killed while writing leaves one)."""
    path = Path(path)
    try:
        return sorted(p for p in path.parent.glob(f".{path.stem}.*{TEMP_MARK}{path.suffix}")
                      if p.is_file() and not p.is_symlink())
    except OSError:
        return []


def read_json(path: str | os.PathLike, what: str = "JSON file") -> Any:
    """The JSON in path; a missing, unreadable or corrupt file raises CorruptFile naming it."""
    path = Path(path)
    try:
        return json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, ValueError) as err:
        raise CorruptFile(f"{path}: not a readable {what} ({_reason(err)})") from None


def read_yaml(path: str | os.PathLike, what: str = "YAML file") -> Any:
    import yaml
    path = Path(path)
    try:
        return yaml.safe_load(path.read_text())
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as err:
        raise CorruptFile(f"{path}: not a readable {what} ({_reason(err)})") from None


def _reason(err: BaseException) -> str:
    text = " ".join(str(err).split())
    return f"{type(err).__name__}: {text}" if text else type(err).__name__


def check_writable(path: str | os.PathLike, flag: str, folder: bool = False) -> Path:
    """Makes sure ``path`` (a file, or with ``folder`` a folder) can be written, creating
    nothing: a temporary file is made and removed in it, or in the nearest folder above it
    that exists (where the missing ones would be made). Raises NotWritable naming the flag
    and the path."""
    path = Path(path)
    if not folder and path.is_dir():
        raise NotWritable(f"{flag} {path} is a folder; give a file name")
    if folder and path.exists() and not path.is_dir():
        raise NotWritable(f"{flag} {path} is a file, not a folder")
    target = path if folder else path.parent
    target = Path(os.path.abspath(target))
    while not target.exists():
        target = target.parent
    if not target.is_dir():
        raise NotWritable(f"{flag} {path}: {target} is a file, not a folder")
    try:
        fd, name = tempfile.mkstemp(dir=target, prefix=".write-test.", suffix=TEMP_MARK)
        os.close(fd)
        os.unlink(name)
    except OSError as err:
        raise NotWritable(f"{flag} {path}: cannot write in {target} "
                          f"({err.strerror or type(err).__name__})") from None
    return path
