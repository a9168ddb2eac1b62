"""The README's result tables are the result files they say they come from.

Each markdown file in docs/results/ that the README quotes is rebuilt here from its JSON with
evaluate.py's own table code, and every row of it must appear verbatim in the README (the full
tables) or in the .md file itself; a table pasted from an older run fails.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import evaluate  # noqa: E402

RESULTS = ROOT / "docs" / "results"
README = (ROOT / "README.md").read_text()
# result JSON -> whether the README holds its full table (else only the .md file does)
QUOTED = {"evaluate.json": True, "ablation.json": False, "evaluate_learned.json": False,
          "evaluate_finetune.json": False, "evaluate_stack16.json": False,
          "evaluate_oracle_bc.json": False, "evaluate_fresh_seed2.json": False}


def table_rows(json_name: str) -> list[str]:
    record = json.loads((RESULTS / json_name).read_text())
    return evaluate.markdown_table(record["results"]).splitlines()[2:]


@pytest.mark.parametrize("json_name", sorted(QUOTED))
def test_the_markdown_table_is_its_json(json_name: str) -> None:
    md = (RESULTS / json_name).with_suffix(".md").read_text()
    missing = [row for row in table_rows(json_name) if row not in md]
    assert not missing, f"{json_name}: rows not in its .md: {missing[:3]}"


@pytest.mark.parametrize("json_name", [n for n, full in QUOTED.items() if full])
def test_the_readme_full_table_is_its_json(json_name: str) -> None:
    missing = [row for row in table_rows(json_name) if row not in README]
    assert not missing, f"README is missing (or has an old version of) rows of {json_name}: " \
                        f"{missing[:3]}"
