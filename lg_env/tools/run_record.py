"""What every result file records about how it was made: versions, code commit, machine."""

from __future__ import annotations

import importlib.metadata as md
import os
import platform
import subprocess
import sys
from pathlib import Path
from typing import Any

PACKAGES = ("freepistonstart", "numpy", "scipy", "numba", "gymnasium", "pyyaml", "matplotlib",
            "torch", "stable_baselines3", "cma", "ray", "optuna")


def check_run_name(name: str) -> str:
    """A run's name is one plain folder name inside the output folder: no path separator, not
    absolute, not '.' or '..' (a name like '../x' would put, and with --overwrite delete, a
    folder outside it). Raises ValueError naming the rule; returns the name."""
    bad = (not name or name in (".", "..") or "/" in name or "\\" in name or "\0" in name
           or (os.altsep is not None and os.altsep in name) or Path(name).is_absolute())
    if bad:
        raise ValueError(f"--run-name must be one plain folder name (no '/' or '\\', not '.' "
                         f"or '..', not absolute), got {name!r}")
    return name


def package_versions() -> dict[str, str]:
    out = {"python": sys.version.split()[0]}
    for pkg in PACKAGES:
        try:
            out[pkg] = md.version(pkg)
        except md.PackageNotFoundError:
            out[pkg] = "not installed"
    # this package's as lg_env reads it: the installed one, not a checkout's stale egg-info
    from lg_env import __version__
    out["freepistonstart"] = __version__
    return out


def git_commit(*paths: str) -> str | None:
    """Short hash of the last commit touching paths (all of the repository if none); a '+' is
    appended when those paths have uncommitted changes; None outside a git checkout."""
    root = Path(__file__).resolve().parents[2]
    try:
        run = dict(cwd=root, text=True, capture_output=True, timeout=10)
        commit = subprocess.run(["git", "log", "-1", "--format=%h", "--", *paths], **run)
        if commit.returncode != 0 or not commit.stdout.strip():
            return None
        dirty = subprocess.run(["git", "status", "--porcelain", "--", *paths], **run).stdout
        return commit.stdout.strip() + ("+" if dirty.strip() else "")
    except (OSError, subprocess.SubprocessError):
        return None


def machine_info() -> dict[str, Any]:
    cpu = platform.processor() or "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    info: dict[str, Any] = {"cpu_model": cpu, "logical_cores": os.cpu_count(),
                            "platform": platform.platform(), "python": platform.python_version(),
                            "load_average_start": os.getloadavg()}
    try:
        info["usable_cores"] = len(os.sched_getaffinity(0))
    except AttributeError:
        pass
    return info


def run_record(**fields: Any) -> dict[str, Any]:
    """fields (config, seed, command, ...) plus versions, code commit and machine."""
    return {**fields, "versions": package_versions(), "code_commit": git_commit(),
            "machine": machine_info()}
