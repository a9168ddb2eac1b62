"""The README is the front page: its leaderboard is its result file, its code runs, its links hold.

* The leaderboard block is what ``python -m lg_env.tools.leaderboard`` makes of
  docs/results/evaluate.json (a table pasted from an older run, or edited by hand, fails), and
  ``--check`` reports a stale block in one line with exit code 1.
* Each markdown table in docs/results/ is rebuilt from its JSON with evaluate.py's table code.
* The README's python blocks run as a reader would paste them, one after another into one
  interpreter; the evaluation of block (c) runs on 1 episode instead of 100 (the first one).
* The extras table names every extra of pyproject.toml and what it brings; relative links
  point to files that exist; the README stays within 250 lines.
"""

from __future__ import annotations

import contextlib
import io
import json
import re
import sys
from pathlib import Path

import pytest

try:
    import tomllib
except ImportError:          # Python 3.10
    tomllib = pytest.importorskip("tomli")

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import evaluate  # noqa: E402
from lg_env.tools import leaderboard  # noqa: E402

RESULTS = ROOT / "docs" / "results"
README_PATH = ROOT / "README.md"
README = README_PATH.read_text()
# every results table written by evaluate.py --json next to its .md (its record has "results";
# the standard algorithms' record is checked by test_the_standard_algorithms_table_is_its_json)
RESULT_TABLES = sorted(p.with_suffix(".json").name for p in RESULTS.glob("*.md")
                       if p.with_suffix(".json").is_file()
                       and '"results"' in p.with_suffix(".json").read_text())


def table_rows(json_name: str) -> list[str]:
    record = json.loads((RESULTS / json_name).read_text())
    return evaluate.markdown_table(record["results"]).splitlines()[2:]


@pytest.mark.parametrize("json_name", RESULT_TABLES)
def test_the_markdown_table_is_its_json(json_name: str) -> None:
    md = (RESULTS / json_name).with_suffix(".md").read_text()
    missing = [row for row in table_rows(json_name) if row not in md]
    assert not missing, f"{json_name}: rows not in its .md: {missing[:3]}"


def test_the_standard_algorithms_table_is_its_json() -> None:
    from freepistonstart import standard_algorithms
    record = json.loads((RESULTS / "standard_algorithms.json").read_text())
    md = (RESULTS / "standard_algorithms.md").read_text()
    assert md.strip() == standard_algorithms.markdown(record).strip()


def test_the_leaderboard_is_evaluate_json() -> None:
    reason = leaderboard.check(README_PATH, RESULTS / "evaluate.json")
    assert reason is None, reason


def test_the_leaderboard_names_version_and_ids() -> None:
    record = json.loads((RESULTS / "evaluate.json").read_text())
    start, end = leaderboard.readme_block(README)
    block = README[start:end]
    assert f"freepistonstart {record['versions']['freepistonstart']}" in block
    for sc, info in record["scenarios"].items():
        assert f"**{sc}** (`{info['env_id']}`)" in block


def test_check_reports_a_stale_leaderboard_in_one_line(tmp_path: Path, capsys) -> None:
    stale = tmp_path / "README.md"
    start, end = leaderboard.readme_block(README)
    block = README[start:end]
    changed = block.replace("100/100", "99/100", 1)
    assert changed != block
    stale.write_text(README[:start] + changed + README[end:])
    args = ["--check", "--readme", str(stale), "--results", str(RESULTS / "evaluate.json")]
    assert leaderboard.main(args) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "python -m lg_env.tools.leaderboard" in err
    assert leaderboard.main(args[1:]) == 0          # rewriting it mends it
    assert leaderboard.main(args) == 0
    assert stale.read_text() == README


def test_the_ranking_and_yours() -> None:
    record = json.loads((RESULTS / "evaluate.json").read_text())
    mine = {"episodes": 100, "seed": 0, "versions": {"freepistonstart": "x"}, "results": [
        dict(next(r for r in record["results"] if r["scenario"] == "nominal"
                  and r["agent"] == "energy_shaping"), agent="model:mine")]}
    text = leaderboard.render(record, mine)
    nominal = text.split("**randomized**")[0]
    assert "| model:mine (yours) |" in nominal and "**randomized**" not in text
    ranks = [int(line.split("|")[1]) for line in nominal.splitlines()
             if re.match(r"\| \d+ \|", line)]
    assert ranks == sorted(ranks) and ranks[0] == 1


def python_blocks(text: str) -> list[str]:
    return re.findall(r"^```python\n(.*?)^```", text, flags=re.S | re.M)


def test_the_readme_python_blocks_run(monkeypatch) -> None:
    blocks = python_blocks(README)
    assert len(blocks) >= 3, "the quick start's (a), (b) and (c)"
    code = "\n".join(blocks)
    assert "episodes=100" in code
    code = code.replace("episodes=100", "episodes=1")
    monkeypatch.chdir(ROOT)
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(code, "README.md", "exec"), {"__name__": "__readme__"})
    printed = out.getvalue()
    # (c): the policy's rows beside the oracle's, then one paired line per scenario
    assert "| optimal" in printed and "nominal" in printed, printed[-2000:]
    assert [line.split()[0] for line in printed.splitlines()[-2:]] == ["nominal", "randomized"]


def test_the_extras_table_is_pyproject() -> None:
    extras = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"][
        "optional-dependencies"]
    table = {m.group(1): m.group(2) for m in
             re.finditer(r"^\| `([\w-]+)` \| ([^|]+) \|", README, flags=re.M)}
    table = {k: v for k, v in table.items() if not k.startswith("FreePistonStart")}
    assert set(table) == set(extras), f"README extras {sorted(table)} != {sorted(extras)}"
    for name, requirements in extras.items():
        for req in requirements:
            package = re.match(r"[A-Za-z0-9_.\-]+(\[[\w,]+\])?", req).group(0)
            assert package in table[name], f"extra {name}: README does not name {package}"


def test_the_readme_links_exist() -> None:
    links = re.findall(r"\]\(([^)#]+)(?:#[^)]*)?\)", README)
    missing = [link for link in links if "://" not in link and not (ROOT / link).exists()]
    assert not missing, f"README links to missing files: {missing}"


def test_the_readme_is_a_front_page() -> None:
    assert len(README.splitlines()) <= 250
