"""The documentation site: generated pages are current, every constructor argument is
documented, and the site builds with warnings as errors (offline)."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import pytest

from lg_env.envs import docs_page
from lg_env.envs.freepiston_start import FreePistonStartEnv

ROOT = Path(__file__).resolve().parents[1]


def test_generated_pages_are_what_the_generator_writes_now():
    stale = [str(p.relative_to(ROOT)) for p, text in docs_page.pages().items()
             if not p.exists() or p.read_text() != text]
    assert not stale, (f"stale generated docs page(s) {stale}: run "
                       "`python -m lg_env.envs.docs_page`")


def test_the_check_command_names_a_stale_page(tmp_path, monkeypatch, capsys):
    page = tmp_path / "docs" / "envs" / "FreePistonStart-v0.md"
    page.parent.mkdir(parents=True)
    page.write_text("old\n")
    monkeypatch.setattr(docs_page, "ROOT", tmp_path)
    monkeypatch.setattr(docs_page, "DOCS", tmp_path / "docs")
    assert docs_page.main(["--check"]) == 1
    assert "stale: docs/" in capsys.readouterr().err


def test_every_constructor_argument_is_documented():
    documented = docs_page.check_arguments(FreePistonStartEnv)
    names = [p.name for p in docs_page.constructor_arguments(FreePistonStartEnv)]
    assert names and set(names) == set(documented)
    assert "plant_file" in names


def test_an_undocumented_argument_fails_loudly():
    class Extra(FreePistonStartEnv):
        __doc__ = FreePistonStartEnv.__doc__

        def __init__(self, new_knob: float = 1.0, **kwargs):   # no docstring entry
            super().__init__(**kwargs)

    with pytest.raises(docs_page.DocsError, match="new_knob"):
        docs_page.check_arguments(Extra)


def test_every_generated_page_is_in_the_nav():
    nav = (ROOT / "mkdocs.yml").read_text()
    missing = [str(p.relative_to(ROOT / "docs")) for p in docs_page.pages()
               if str(p.relative_to(ROOT / "docs")) not in nav]
    assert not missing, f"add {missing} to the nav of mkdocs.yml"


@pytest.mark.skipif(importlib.util.find_spec("mkdocs") is None
                    or importlib.util.find_spec("mkdocstrings") is None
                    or importlib.util.find_spec("material") is None,
                    reason="mkdocs, mkdocs-material or mkdocstrings not installed "
                           "(pip install -e '.[docs]')")
def test_the_site_builds_with_warnings_as_errors(tmp_path):
    run = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir",
                          str(tmp_path / "site")], cwd=ROOT, capture_output=True, text=True,
                         timeout=600, env={**os.environ, "NO_MKDOCS_2_WARNING": "1"})
    assert run.returncode == 0, run.stderr[-4000:]
    assert (tmp_path / "site" / "envs" / "FreePistonStart-v0" / "index.html").exists()
