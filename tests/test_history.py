"""The product describes the project as it is, not how it got there.

Every tracked text file (README, docs, code comments and docstrings, configs, CI scripts) is
searched for references to the order of development: numbered development sessions or rounds,
issue numbers, commit hashes cited as history, the build machines the numbers were measured on,
result file names carrying those, and "old -> new" result histories. What changed between
versions belongs in CHANGELOG.md, which may give old -> new numbers (but names no session,
machine or issue either). Machine records (docs/results/*.json, docs/policies/*.json, the
oracle's solutions in lg_env/optimal/data/) are data, not prose, and are not searched.

Legitimate uses stay legal: a DAgger round ("the kept round", "DAgger round 3"), a Ray or
TensorBoard session, a SHA-256 digest (64 hex digits), a hash inside a URL, a revision given to a
command that checks out an older version to compare with (``git worktree add DIR REV``).

Each hit is reported as file:line with the text that matched.
"""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TEXT_SUFFIXES = {".md", ".py", ".yaml", ".yml", ".toml", ".cfg", ".txt", ".sh", ".cff"}
TEXT_FILES_WITHOUT_SUFFIX = {".ci/run"}
EXCLUDED = (re.compile(r"^docs/(results|policies)/.*\.json$"),
            re.compile(r"^lg_env/optimal/data/"))
THIS_FILE = "tests/test_history.py"     # its own docstring and patterns name what they forbid

# (what, pattern); each pattern is applied to one line at a time
PATTERNS: list[tuple[str, re.Pattern]] = [
    ("numbered development session",
     re.compile(r"\bsessions?[ -]\d+|\bsessions? \d+\s*(?:-|to|and)\s*\d+", re.I)),
    ("development session",
     re.compile(r"\b(?:this|that|each|every|the|a|one|our|next|previous|last|earlier|later|"
                r"same|other|another) (?:development )?session(?:'s|s)?\b(?! (?:dir|state|id)\b)",
                re.I)),
    ("numbered development round",
     re.compile(r"\bround \d+ of (?:the )?(?:project|development)\b|\b(?:development|project) "
                r"rounds?\b|\brounds? \d+\s*(?:-|to)\s*\d+ of (?:the )?(?:project|development)",
                re.I)),
    ("issue number", re.compile(r"\bissues? #?\d+\b|(?<![\w&/#])#\d{1,4}\b(?!\.\d)", re.I)),
    ("build machine", re.compile(r"\b(?:EPYC|Intel|AMD|Xeon)\b")),
    ("result file named after a session or machine",
     re.compile(r"[\w./-]*(?:_s\d{2}b?|_epyc|_intel|_amd|_second_machine)\w*\.(?:json|md|zip|png)"
                r"\b", re.I)),
    ("until recently", re.compile(r"\buntil recently\b", re.I)),
]
# a commit hash in prose: 7-12 hex digits with at least one digit and one letter, as a word
HEX = re.compile(r"(?<![\w/.#=-])([0-9a-f]{7,12})(?![\w/.-])")
URL = re.compile(r"https?://\S+")
# a revision in a command that checks out an older version to compare with is an argument, not
# history told in prose
REVISION_COMMAND = re.compile(r"\bgit (?:worktree add|show|checkout|diff|log)\b|--rev\b")
# an old -> new number, outside the changelog (e.g. "0.943 -> 0.982", "42 -> 99 %")
RESULT_HISTORY = re.compile(r"(?<![\w.])\d+(?:\.\d+)?\s?(?:%|ms|s|mm|A|V|N|bar)?\s?->\s?\**\d")
CHANGELOG = "CHANGELOG.md"


def tracked_files() -> list[str]:
    try:
        out = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True,
                             check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout")
    return [p for p in out.splitlines()
            if (Path(p).suffix in TEXT_SUFFIXES or p in TEXT_FILES_WITHOUT_SUFFIX)
            and not any(x.search(p) for x in EXCLUDED) and p != THIS_FILE
            and (ROOT / p).is_file()]


def line_hits(path: str, line: str) -> list[str]:
    hits = [f"{what}: {m.group(0)!r}" for what, pattern in PATTERNS
            for m in pattern.finditer(line)]
    prose = "" if REVISION_COMMAND.search(line) else URL.sub("", line)
    for m in HEX.finditer(prose):
        token = m.group(1)
        if re.search(r"\d", token) and re.search(r"[a-f]", token):
            hits.append(f"commit hash: {token!r}")
    if path != CHANGELOG:
        hits += [f"old -> new result: {m.group(0)!r}" for m in RESULT_HISTORY.finditer(line)]
    return hits


def history_hits() -> list[str]:
    found = []
    for path in tracked_files():
        try:
            text = (ROOT / path).read_text(encoding="utf-8")
        except UnicodeDecodeError:
            continue
        for number, line in enumerate(text.splitlines(), 1):
            found += [f"{path}:{number}: {hit}" for hit in line_hits(path, line)]
    return found


def test_no_development_history_in_tracked_text() -> None:
    found = history_hits()
    assert not found, (f"{len(found)} reference(s) to the development history (CHANGELOG.md "
                       "is where changes go):\n" + "\n".join(found))


def test_no_result_file_named_after_a_session_or_machine() -> None:
    try:
        out = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True,
                             check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout")
    name = re.compile(r"(?:^|[_/-])(?:s\d{2}b?|epyc|intel|amd|second_machine)(?:[_.-]|$)", re.I)
    bad = [p for p in out.splitlines() if name.search(Path(p).name)]
    assert not bad, "tracked files named after a session or build machine:\n" + "\n".join(bad)


@pytest.mark.parametrize("line", [
    "measured in session 12 on the new host", "the session-18 learned_robust",
    "sessions 19-20 chose it", "Issue 13's target", "as in issue #10", "fixed in #42",
    "on the AMD EPYC machine", "bench_epyc_s23.json", "python -m freepistonstart.bench --json x_s19.json",
    "the record of 6689ccc", "until recently", "round 3 of the project",
    "held out 42 -> 99 %", "0.943 -> 0.982",
])
def test_the_patterns_catch(line: str) -> None:
    assert line_hits("README.md", line), line


@pytest.mark.parametrize("line", [
    "DAgger round 3 keeps the best student", "the kept round (rounds 10-19)",
    "ray.init starts a Ray session", "sha256 " + "ab12" * 16, "def f(x) -> None:",
    "https://github.com/o/r/commit/6689ccc", "seed 20000-20199", "a 200-us substep",
    "the facade", "decade 1e-12", "Fig. 13", "mapping x -> y", "0.943 -> 0.982 in the changelog",
    "    git worktree add /tmp/old d4e4f2c && PYTHONPATH=/tmp/old python x.py",
])
def test_the_patterns_leave_legitimate_text(line: str) -> None:
    path = CHANGELOG if "changelog" in line else "README.md"
    assert not line_hits(path, line), (line, line_hits(path, line))
