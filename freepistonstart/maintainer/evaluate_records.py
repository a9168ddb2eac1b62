"""Reading ``evaluate.py --json`` records for the tools that compare their rows."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from freepistonstart.maintainer.command_line import ToolError


def read_record(path: Path) -> dict[str, Any]:
    """The record in ``path``: a dict with ``results`` (rows with ``agent``, ``scenario`` and
    ``per_episode``) and ``seed``; anything else is a ToolError naming the file."""
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, ValueError) as e:
        raise ToolError(f"{path}: not an evaluate.py --json result file ({e})") from None
    if not isinstance(data, dict) or not {"results", "seed"} <= data.keys() or not all(
            isinstance(r, dict) and {"agent", "scenario", "per_episode"} <= r.keys()
            for r in data["results"]):
        raise ToolError(f"{path}: not an evaluate.py --json result file (it needs results "
                        "rows with agent, scenario and per_episode, and a seed)")
    return data


def scenario_rows(record: dict[str, Any], scenario: str, path: Path) -> dict[str, dict]:
    """The rows of one scenario by agent; none is a ToolError listing the scenarios there are."""
    rows = {r["agent"]: r for r in record["results"] if r["scenario"] == scenario}
    if not rows:
        have = sorted({r["scenario"] for r in record["results"]})
        raise ToolError(f"--scenario {scenario!r}: no rows in {path}; it has {', '.join(have)}")
    return rows
