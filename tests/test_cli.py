"""The console scripts: one version everywhere, --version, a default in every option's help, and
the lists of starters and scenarios.

The scripts are pyproject.toml's ``[project.scripts]``, installed beside this interpreter by
``pip install -e .`` (or from the wheel: .ci/wheel_check.sh runs them outside the checkout).
"""

from __future__ import annotations

import importlib.metadata as md
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))     # evaluate.py and train.py are shims at the repository root
import evaluate  # noqa: E402
import train  # noqa: E402
import lg_env  # noqa: E402
from freepistonstart.agents.catalogue import ALL_NAMES, HAND_DESIGNED, LEARNED  # noqa: E402
from lg_env import scenarios  # noqa: E402

PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())
SCRIPTS = PYPROJECT["project"]["scripts"]
BIN = Path(sys.executable).parent


def script(name: str) -> str:
    path = BIN / name
    assert path.is_file(), (f"{name} is not installed beside {sys.executable}: reinstall "
                            "(pip install -e .) to get the console scripts")
    return str(path)


def test_one_version_everywhere():
    """pyproject.toml's version is the installed metadata's (what pip recorded: a checkout's
    freepistonstart.egg-info, a by-product of building there, may be older), lg_env's
    __version__, freepistonstart's and the one every result file records."""
    from freepistonstart import __version__ as programs_version
    from lg_env.tools.run_record import package_versions
    declared = PYPROJECT["project"]["version"]
    installed = [d.version for d in md.distributions(name="freepistonstart")
                 if d.read_text("INSTALLER") is not None]
    assert installed[:1] == [declared], (
        f"the installed metadata says {installed}, pyproject.toml {declared}: reinstall "
        "(pip install -e .)")
    assert lg_env.__version__ == programs_version == declared
    assert package_versions()["freepistonstart"] == declared
    assert re.fullmatch(r"\d+\.\d+\.\d+", declared)


def test_the_four_console_scripts_are_declared():
    assert set(SCRIPTS) == {"freepiston-evaluate", "freepiston-train", "freepiston-validate",
                            "freepiston-oracle"}


@pytest.mark.parametrize("name", sorted(SCRIPTS))
def test_version_names_the_script_and_the_one_version(name):
    proc = subprocess.run([script(name), "--version"], capture_output=True, text=True,
                          cwd=ROOT, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == f"{name} {PYPROJECT['project']['version']}"


@pytest.mark.parametrize("name", ["evaluate.py", "train.py"])
def test_the_checkout_shims_give_the_same_version(name):
    proc = subprocess.run([sys.executable, name, "--version"], capture_output=True, text=True,
                          cwd=ROOT, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == f"{name} {lg_env.__version__}"


def test_importing_a_shim_gives_the_package_module():
    """``import evaluate`` / ``import train`` in a checkout (as the tests do) is the package's
    module itself, so a monkeypatch of one is a monkeypatch of the other."""
    import freepistonstart.evaluate
    import freepistonstart.train
    assert evaluate is freepistonstart.evaluate
    assert train is freepistonstart.train


def help_text(name: str, capsys) -> str:
    """``--help`` of a console script, in this process (the main its entry point calls)."""
    from freepistonstart.oracle.cli import main as oracle_main
    from lg_env.paper.reproduction import main as validate_main
    mains = {"freepiston-evaluate": evaluate.main, "freepiston-train": train.main,
             "freepiston-validate": lambda argv: validate_main(argv, prog=name),
             "freepiston-oracle": lambda argv: oracle_main(argv, prog=name)}
    with pytest.raises(SystemExit) as done:
        mains[name](["--help"])
    assert done.value.code == 0
    return capsys.readouterr().out


def option_entries(text: str) -> dict[str, str]:
    """Option -> its help text (wrapped lines joined), from argparse's --help output."""
    entries: dict[str, str] = {}
    current = None
    for line in text.splitlines():
        match = re.match(r"^  (-[-\w]+)", line)
        if match:
            current = match.group(1)
            entries[current] = line[len(match.group(0)):]
        elif current and line.startswith("    "):
            entries[current] += " " + line.strip()
        else:
            current = None
    return {k: " ".join(v.split()) for k, v in entries.items()}


EXITING = {"-h", "--version", "--list-agents", "--list-scenarios"}   # act and exit: no default


@pytest.mark.parametrize("name", sorted(SCRIPTS))
def test_help_shows_the_default_of_every_option(name, capsys):
    entries = option_entries(help_text(name, capsys))
    assert "--version" in entries and len(entries) > 3, entries
    missing = {opt: text for opt, text in entries.items()
               if opt not in EXITING and "default" not in text}
    assert not missing, f"{name} --help: options without their default: {missing}"


def test_train_help_names_the_shipped_config_values(capsys):
    """The defaults train.py takes from configs/train/ppo.yaml are read from it, not copied."""
    import yaml
    cfg = yaml.safe_load((ROOT / "configs" / "train" / "ppo.yaml").read_text())
    entries = option_entries(help_text("freepiston-train", capsys))
    assert f"{cfg['seed']} in ppo.yaml" in entries["--seed"]
    assert f"{cfg['total_steps']} in ppo.yaml" in entries["--total-steps"]
    assert f"{cfg['n_envs']} in ppo.yaml" in entries["--n-envs"]


def test_list_agents_prints_every_starter_with_its_description():
    proc = subprocess.run([script("freepiston-evaluate"), "--list-agents"], capture_output=True,
                          text=True, cwd=ROOT, timeout=120)
    assert proc.returncode == 0, proc.stderr
    lines = {line.split()[0]: " ".join(line.split()[1:]) for line in proc.stdout.splitlines()}
    assert list(lines) == [*ALL_NAMES, "optimal"]
    for name in ALL_NAMES:
        description = (HAND_DESIGNED.get(name) or LEARNED[name])[0]
        assert lines[name].startswith(" ".join(description.split())), name


def test_list_scenarios_prints_every_scenario_with_its_id_and_description(capsys):
    with pytest.raises(SystemExit) as done:
        evaluate.main(["--list-scenarios"])
    assert done.value.code == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in lines] == list(scenarios.SCENARIOS)
    for line, (name, sc) in zip(lines, scenarios.SCENARIOS.items()):
        assert line.split()[1] == sc.env_id
        assert " ".join(line.split()[2:]) == " ".join(sc.description.split()), name


def test_the_citation_and_the_licence_name_this_release():
    """CITATION.cff cites this version under the declared licence, with the seed paper (its
    schema, CFF 1.2.0, is checked by ``pip install cffconvert; cffconvert --validate``)."""
    import yaml
    cff = yaml.safe_load((ROOT / "CITATION.cff").read_text())
    required = {"cff-version", "message", "title", "authors"}
    assert required <= set(cff), required - set(cff)
    assert cff["cff-version"] == "1.2.0"
    assert cff["version"] == PYPROJECT["project"]["version"]
    assert cff["license"] == PYPROJECT["project"]["license"] == "MIT"
    paper = cff["references"][0]
    assert paper["title"].startswith("Starting of a Free-Piston Linear Engine-Generator")
    assert [a["family-names"] for a in paper["authors"]] == ["Zulkifli", "Karsiti", "Aziz"]
    assert paper["year"] == 2008
    licence = (ROOT / "LICENSE").read_text()
    assert licence.startswith("MIT License") and "The FreePistonStart developers" in licence
    assert PYPROJECT["project"]["license-files"] == ["LICENSE"]
