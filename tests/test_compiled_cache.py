"""The compiled core's cache folder: private where the root is shared, and nothing removed that
this project did not make or that another process may still be using."""

from __future__ import annotations

import os
import time

import numba
import pytest

from lg_env.tools import compiled_cache as C


@pytest.fixture
def shared_root(tmp_path, monkeypatch):
    root = tmp_path / "shared"
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    monkeypatch.setenv(C.CACHE_ROOT_VARIABLE, str(root))
    monkeypatch.setattr(numba.config, "CACHE_DIR", numba.config.CACHE_DIR)   # restored after
    return root


def test_a_worker_cache_under_a_shared_root_is_private_and_marked(shared_root):
    C.configure()
    folder = shared_root / f"numba-{C.source_hash()}"
    assert numba.config.CACHE_DIR == str(folder)
    for path in (shared_root, folder):
        assert os.stat(path).st_mode & 0o777 == 0o700
    assert (folder / C.MARKER).is_file()


def test_a_cache_others_can_write_into_is_refused(shared_root):
    folder = shared_root / f"numba-{C.source_hash()}"
    folder.mkdir(parents=True)
    os.chmod(shared_root, 0o700)
    os.chmod(folder, 0o777)                   # planted: anyone may write index files here
    with pytest.raises(C.CacheFolderError, match="not this user's"):
        C.configure()
    link = shared_root / "numba-link"
    link.symlink_to(folder)
    with pytest.raises(C.CacheFolderError):
        C.private_folder(link)


def test_only_this_projects_stale_caches_are_removed(tmp_path):
    current = tmp_path / "numba-current"
    current.mkdir()
    foreign = tmp_path / "numba-foreign"          # not made by this project: never removed
    foreign.mkdir()
    (foreign / "index.nbi").write_bytes(b"x")
    recent = tmp_path / "numba-recent"            # ours, but another process may use it
    old = tmp_path / "numba-old"                  # ours, unused for two days
    for d in (recent, old):
        d.mkdir()
        (d / C.MARKER).touch()
    two_days = time.time() - 2 * 24 * 3600
    os.utime(old / C.MARKER, (two_days, two_days))
    os.utime(old, (two_days, two_days))
    removed = C.remove_stale_caches(current)
    assert removed == [old]
    assert foreign.is_dir() and recent.is_dir() and current.is_dir() and not old.exists()
