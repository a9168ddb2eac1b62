"""The studies (research/) and their index (docs/research/index.md): every study is listed and
imports cleanly as ``research.<name>``, every command of the index runs a module that exists,
and no code of the checkout reaches a module by file path (sys.path inserts, runpy,
spec_from_file_location): each import is by module name, as tests/test_layering.py checks the
layers on the source's import statements."""

from __future__ import annotations

import ast
import importlib
import importlib.util
import re
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
INDEX = ROOT / "docs" / "research" / "index.md"
STUDIES = sorted(p.stem for p in (ROOT / "research").glob("*.py") if p.stem != "__init__")
OPTIONAL = {"torch", "stable_baselines3", "sb3_contrib", "ray"}     # the train / parallel extras


def index_commands() -> list[str]:
    """Every ``python ...`` command in the index's table (its inline code spans)."""
    rows = [line for line in INDEX.read_text().splitlines() if line.startswith("| ")]
    return [c for line in rows for c in re.findall(r"`(python [^`]+)`", line)]


def test_the_studies_are_found():
    assert len(STUDIES) >= 20 and "first_direction" in STUDIES


@pytest.mark.parametrize("name", STUDIES)
def test_every_study_is_in_the_index(name):
    assert any(c.split()[:3] == ["python", "-m", f"research.{name}"] for c in index_commands()), \
        f"research/{name}.py has no `python -m research.{name} ...` row in {INDEX.name}"


def test_every_command_of_the_index_runs_an_existing_module():
    commands = index_commands()
    assert len(commands) >= len(STUDIES)
    for command in commands:
        words = command.split()
        if words[1] == "-m":
            module = words[2]
            if module.startswith("research."):
                assert (ROOT / "research" / f"{module.split('.', 1)[1]}.py").is_file(), command
            else:
                assert importlib.util.find_spec(module) is not None, command
        else:
            assert words[1].endswith(".py") and (ROOT / words[1]).is_file(), command


def test_the_index_says_where_the_studies_live():
    last = INDEX.read_text().strip().split("\n\n")[-1]
    assert "`research/`" in last and "python -m\nresearch.<name>" in last


@pytest.mark.parametrize("name", STUDIES)
def test_every_study_imports_cleanly(name):
    """Importing a study runs none of it (its work is in main)."""
    try:
        module = importlib.import_module(f"research.{name}")
    except ImportError as e:
        if e.name and e.name.split(".")[0] in OPTIONAL:
            pytest.skip(f"research.{name} needs {e.name} (an extra)")
        raise
    assert callable(module.main) and module.__doc__


def by_path_loading(path: Path) -> set[str]:
    """What a file does to reach code by path: sys.path changes, runpy, spec_from_file_location
    or SourceFileLoader, wherever in the file (functions included)."""
    found: set[str] = set()

    def is_sys_path(node: ast.AST) -> bool:
        return (isinstance(node, ast.Attribute) and node.attr == "path"
                and isinstance(node.value, ast.Name) and node.value.id == "sys")

    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) \
                and is_sys_path(node.func.value):
            found.add(f"sys.path.{node.func.attr}")
        elif isinstance(node, (ast.Assign, ast.AugAssign)):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            for t in targets:
                if is_sys_path(t) or (isinstance(t, ast.Subscript) and is_sys_path(t.value)):
                    found.add("sys.path assigned")
        elif isinstance(node, ast.Import):
            found |= {"runpy" for a in node.names if a.name.split(".")[0] == "runpy"}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            if node.module.split(".")[0] == "runpy":
                found.add("runpy")
            found |= {a.name for a in node.names
                      if a.name in ("spec_from_file_location", "SourceFileLoader")}
        elif isinstance(node, ast.Attribute) and node.attr in ("spec_from_file_location",
                                                               "SourceFileLoader"):
            found.add(node.attr)
    return found


CODE = sorted(p for folder in ("research", "freepistonstart", "lg_env", "agents")
              for p in (ROOT / folder).rglob("*.py"))


@pytest.mark.parametrize("path", CODE, ids=lambda p: str(p.relative_to(ROOT)))
def test_no_code_reaches_a_module_by_file_path(path):
    """Every import by module name (a Ray worker's task module too:
    lg_env.tools.distributed.load_script)."""
    assert not by_path_loading(path), path.relative_to(ROOT).as_posix()


def test_the_checker_sees_each_way(tmp_path):
    script = tmp_path / "s.py"
    script.write_text("import sys, runpy\nfrom importlib.util import spec_from_file_location\n"
                      "import importlib.machinery as m\n"
                      "def f():\n    sys.path.insert(0, 'x')\n    sys.path = []\n"
                      "    m.SourceFileLoader('a', 'b')\n")
    assert by_path_loading(script) == {"sys.path.insert", "sys.path assigned", "runpy",
                                       "spec_from_file_location", "SourceFileLoader"}


def test_the_wheel_ships_the_tools_but_not_the_studies():
    packages = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"][
        "packages"]
    assert "freepistonstart.maintainer" in packages
    assert not [p for p in packages if p == "research" or p.startswith("research.")]


def test_nothing_names_the_old_folder_of_the_studies():
    """Pages, code, configs and tests point at research/ and freepistonstart.maintainer (result
    files keep the command they were made with; CHANGELOG.md keeps its history)."""
    files = [p for p in (ROOT / "docs").rglob("*.md") if "results" not in p.parts]
    files += [p for folder in ("research", "freepistonstart", "lg_env", "agents", "tests",
                               "configs") for p in (ROOT / folder).rglob("*")
              if p.suffix in (".py", ".yaml", ".yml", ".md")]
    files.append(ROOT / "pyproject.toml")
    old = "docs/" + "experiments"
    assert [p.relative_to(ROOT).as_posix() for p in files if old in p.read_text()] == []
