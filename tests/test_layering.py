"""The layout shows the architecture: each layer imports only from the layers below it.

    lg_env (the benchmark)  <-  agents (the starters, installed as freepistonstart.agents)
        <-  freepistonstart (the programs)  <-  evaluate.py, train.py (shims)

lg_env's top level holds only its role groups (:data:`LG_ENV_GROUPS`), so the folder reads as
the architecture and a new module has to choose one:

    lg_env/plant/      the physics, importing nothing above it
    lg_env/config.py, scenarios.py, envs/
                       the environment core: the plant's parameters, the scenarios, the
                       Gymnasium environments, their reward and sensing
    lg_env/optimal/    the optimal reference: oracle, lower bound, scores, shipped solutions
    lg_env/paper/      the seed paper's reproduction: reproduction, calibrate, resonance,
                       force_speed, parameter_table
    lg_env/tools/      what the commands share: compiled cache, Ray, atomic files, run folders
                       and records, interruption, leaderboard

The oracle takes the starter's episode it searches from as actions from its caller, so lg_env
imports no starter; the programs that play energy shaping for it, regenerate and re-stamp its
solutions, and run sweeps, tuning and benchmarks sit in freepistonstart (freepistonstart.oracle,
.sweep, .tune, .bench, .bench_sweep, .design_curves).

Checked on the source (every import statement, also those inside functions), so a shortcut
taken in a hurry fails here rather than in a reader's head.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def layer(module: str) -> str:
    """The layer a module belongs to: the starters are imported as freepistonstart.agents."""
    if module == "freepistonstart.agents" or module.startswith("freepistonstart.agents."):
        return "agents"
    return module.split(".")[0]


def imported_modules(path: Path) -> set[str]:
    """Every module a file imports at run time (``if TYPE_CHECKING:`` blocks are annotations)."""
    out: set[str] = set()

    def visit(node: ast.AST) -> None:
        if (isinstance(node, ast.If) and isinstance(node.test, ast.Name)
                and node.test.id == "TYPE_CHECKING"):
            return
        if isinstance(node, ast.Import):
            out.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module)
        for child in ast.iter_child_nodes(node):
            visit(child)

    visit(ast.parse(path.read_text(), filename=str(path)))
    return out


@pytest.mark.parametrize("path", sorted((ROOT / "lg_env" / "plant").glob("*.py")),
                         ids=lambda p: p.name)
def test_the_plant_imports_nothing_above_it(path):
    """Physics only: no config, environment, agent or script code at run time."""
    mods = imported_modules(path)
    above = {m for m in mods
             if (m == "lg_env" or m.startswith("lg_env.")) and not m.startswith("lg_env.plant")}
    above |= {m for m in mods if layer(m) in ("agents", "gymnasium")}
    assert not above, f"{path.name} imports {sorted(above)}"


@pytest.mark.parametrize("path", sorted((ROOT / "lg_env").rglob("*.py")), ids=lambda p: str(p.relative_to(ROOT)))
def test_the_package_does_not_import_the_agents_or_the_scripts(path):
    """lg_env is the benchmark; starters (agents/) and scripts build on it, not the reverse,
    with no exception: the oracle is handed the starter's episode it searches from by its
    caller (freepistonstart.oracle), and the Ray helpers the warm-ups of the layers above."""
    rel = path.relative_to(ROOT / "lg_env")
    bad = {m for m in imported_modules(path) if layer(m) in ("agents", "train", "evaluate")}
    assert not bad, f"lg_env/{rel} imports {sorted(bad)}"


# lg_env's top level: the package's own module, the environment core's two modules, the groups.
LG_ENV_MODULES = {"__init__.py", "config.py", "scenarios.py"}
LG_ENV_GROUPS = {"plant", "envs", "optimal", "paper", "tools"}


def test_the_top_level_of_lg_env_holds_only_the_role_groups():
    """A new module goes into the group whose role it has (module docstring), not beside them."""
    top = {p.name for p in (ROOT / "lg_env").iterdir()
           if p.suffix == ".py" or (p.is_dir() and (p / "__init__.py").exists())}
    assert top - LG_ENV_MODULES - LG_ENV_GROUPS == set(), (
        f"lg_env/ holds {sorted(top - LG_ENV_MODULES - LG_ENV_GROUPS)} beside its groups "
        f"{sorted(LG_ENV_GROUPS)}: move each into the group of its role")
    assert LG_ENV_GROUPS <= top, f"groups missing: {sorted(LG_ENV_GROUPS - top)}"
    stray = [p.name for p in (ROOT / "lg_env").iterdir() if p.is_dir()
             and p.name not in LG_ENV_GROUPS | {"__pycache__"} and any(p.rglob("*.py"))]
    assert not stray, f"lg_env/ holds Python folders that are no group: {stray}"


def lg_env_group(module: str) -> str | None:
    """The group of an lg_env module (``lg_env.paper.calibrate`` -> ``paper``); None outside."""
    parts = module.split(".")
    return parts[1] if parts[0] == "lg_env" and len(parts) > 1 else None


@pytest.mark.parametrize("group", ["envs", "optimal", "paper"])
def test_the_optimal_reference_and_the_papers_reproduction_stand_apart(group):
    """The environment core imports neither the optimal reference nor the paper's reproduction,
    and those two do not import each other: each is a consumer of the environment alone."""
    forbidden = {"envs": {"optimal", "paper"}, "optimal": {"paper"}, "paper": {"optimal"}}[group]
    core = [ROOT / "lg_env" / name for name in LG_ENV_MODULES] if group == "envs" else []
    for path in sorted((ROOT / "lg_env" / group).rglob("*.py")) + core:
        bad = {m for m in imported_modules(path) if lg_env_group(m) in forbidden}
        assert not bad, f"{path.relative_to(ROOT)} imports {sorted(bad)}"


SCRIPTS = ("freepistonstart", "train", "evaluate")   # the programs and the checkout's shims


@pytest.mark.parametrize("path", sorted([*(ROOT / "lg_env").rglob("*.py"),
                                         *(ROOT / "agents").rglob("*.py")]),
                         ids=lambda p: str(p.relative_to(ROOT)))
def test_the_benchmark_and_the_starters_do_not_import_the_programs(path):
    """freepistonstart is the layer above lg_env and agents: it may import both, neither of them
    imports it (nor the shims), not even the tools that compare starters. A worker that runs a
    program's function imports it by name at run time (lg_env.tools.distributed.load_script)."""
    bad = {m for m in imported_modules(path) if layer(m) in SCRIPTS}
    assert not bad, f"{path.relative_to(ROOT)} imports {sorted(bad)}"


@pytest.mark.parametrize("path", sorted((ROOT / "freepistonstart").rglob("*.py")),
                         ids=lambda p: p.name)
def test_the_programs_do_not_import_the_shims(path):
    """The package must work from a wheel, where no evaluate.py or train.py exists."""
    bad = {m for m in imported_modules(path) if layer(m) in ("train", "evaluate")}
    assert not bad, f"freepistonstart/{path.name} imports {sorted(bad)}"


@pytest.mark.parametrize("name", ["evaluate.py", "train.py"])
def test_the_top_level_scripts_are_shims(name):
    """evaluate.py and train.py hold no code of their own: they import their module of
    freepistonstart and nothing else of the project."""
    mods = imported_modules(ROOT / name)
    assert mods - {"sys"} == {"freepistonstart"}, f"{name} imports {sorted(mods)}"


def test_the_first_compile_is_announced_on_a_terminal_only(tmp_path, monkeypatch, capsys):
    """A fresh checkout compiles for ~40 s: on a terminal it says so once, while the cache is
    empty; with a filled cache, or off a terminal (scripts, CI, the one-line error contracts),
    it says nothing."""
    import sys

    from lg_env.tools.compiled_cache import announce_first_compile
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True, raising=False)
    announce_first_compile(tmp_path / "numba-empty")
    assert "compiles the physics core" in capsys.readouterr().err
    filled = tmp_path / "numba-filled"
    filled.mkdir()
    (filled / "integrator.advance-1.py311.nbi").write_bytes(b"")
    announce_first_compile(filled)
    assert capsys.readouterr().err == ""
    monkeypatch.setattr(sys.stderr, "isatty", lambda: False, raising=False)
    announce_first_compile(tmp_path / "numba-empty")
    assert capsys.readouterr().err == ""
