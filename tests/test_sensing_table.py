"""freepistonstart.sensing_table: the record, agreement with evaluate.py at the rig's own
sensing, the plants shared by every cell, and one-line errors (exit code 2)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from freepistonstart import evaluate, sensing_table
from lg_env import scenarios

# Two cells (the rig's own sensing and a noisier one), two episodes, the default seed so that the
# shipped oracle references score them. energy_shaping starts these plants, so its scores are
# not all 0; bang_bang_34a_coast is the cheap second starter.
AGENTS = ["energy_shaping", "bang_bang_34a_coast"]
TINY = ["--agents", *AGENTS, "--resolutions", "5", "--delays", "1", "--noises", "0.2", "2",
        "--episodes", "2", "--seed", "0"]


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    out = tmp_path_factory.mktemp("sensing")
    rc = sensing_table.main(TINY + ["--json", str(out / "s.json"), "--figure", str(out / "s.png")])
    return rc, json.loads((out / "s.json").read_text()), out


def test_record_has_grid_seeds_rows_and_provenance(tiny):
    rc, record, out = tiny
    assert rc == 0
    assert record["grid"] == {"resolutions": [5.0], "delays": [1], "noises": [0.2, 2.0],
                              "current_offset_a": 0.1}
    assert record["seeds"] == scenarios.episode_seeds(0, "rig", 2)
    assert record["agents"] == AGENTS and record["scenario"] == "rig"
    for key in ("versions", "code_commit", "code_hash", "machine", "command", "optimal"):
        assert key in record
    assert len(record["optimal"]["t_opt_s"]) == 2
    rows = record["results"]
    assert {(r["agent"], r["sensing"]["current_noise_a"]) for r in rows} == {
        (a, n) for a in AGENTS for n in (0.2, 2.0)}
    for r in rows:
        assert r["sensing"]["current_offset_a"] == 0.1
        assert r["episodes"] == 2 and len(r["scores"]) == len(r["outcomes"]) == 2
        assert r["successes"] == r["outcomes"].count("success")
        assert 0.0 <= r["success_ci95"][0] <= r["success_rate"] <= r["success_ci95"][1] <= 1.0
        assert all(s == 0.0 for s, o in zip(r["scores"], r["outcomes"]) if o != "success")
    assert (out / "s.png").is_file() and (out / "s_heatmaps.png").is_file()


def test_rig_sensing_cell_is_evaluate_rig_row(tiny, tmp_path):
    """At the rig's own sensing (5 um, 1 period, 0.2 A, 0.1 A offset) a cell is the `rig`
    scenario itself: evaluate.py's row for the same starter and seeds, episode for episode."""
    _, record, _ = tiny
    path = tmp_path / "e.json"
    assert evaluate.main(["--agents", *AGENTS, "--scenarios", "rig", "--episodes", "2",
                          "--seed", "0", "--workers", "1", "--no-plots",
                          "--json", str(path)]) == 0
    expected = {r["agent"]: r for r in json.loads(path.read_text())["results"]}
    for r in record["results"]:
        if r["sensing"]["current_noise_a"] != 0.2:
            continue
        e = expected[r["agent"]]
        assert r["outcomes"] == [x["outcome"] for x in e["per_episode"]]
        assert r["times_s"] == [x["time_s"] for x in e["per_episode"]]
        assert r["scores"] == [x["score"] for x in e["per_episode"]]
        assert (r["score_iqm"], r["score_ci95"]) == (e["score_iqm"], e["score_ci95"])


def test_sensing_moves_no_plant_state():
    """Why one set of oracle references scores every cell: the same seed draws the same plant
    and start state whatever the sensing."""
    seed = scenarios.episode_seeds(0, "rig", 1)[0]
    first, other = (sensing_table.rig_env(*cell).unwrapped for cell in ((1, 0, 0.0), (50, 2, 2.0)))
    first.reset(seed=seed)
    other.reset(seed=seed)
    np.testing.assert_array_equal(first.P, other.P)
    np.testing.assert_array_equal(first.S, other.S)


def test_markdown_from_a_record(tiny, capsys):
    _, _, out = tiny
    assert sensing_table.main(["--from-json", str(out / "s.json"), "--no-figure",
                               "--markdown"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == "| starter | delay (periods) | noise (A) | 5 um |"
    assert len(lines) == 2 + len(AGENTS) * 2


@pytest.mark.parametrize("argv, message", [
    (["--resolutions", "5", "200"], "--resolutions must be in [0, 100] um, got 200"),
    (["--delays", "3"], "--delays must be in [0, 2] periods, got 3"),
    (["--noises", "-1"], "--noises must be in [0, 10] A, got -1"),
    (["--episodes", "0"], "--episodes must be in [1, 100000], got 0"),
    (["--episodes", "101"], "no shipped oracle reference for episode 100 of scenario rig"),
    (["--seed", "1"], "--seed 1 --episodes 50: no shipped oracle reference for episode 0"),
    (["--agents", "ppo"], "agent 'ppo' acts on the full observation"),
    (["--agents", "nope"], "unknown agent 'nope'"),
    (["--workers", "0"], "--workers must be an integer >= 1, got 0"),
])
def test_bad_input_is_one_line(argv, message, tmp_path, capsys):
    rc = sensing_table.main(argv + ["--json", str(tmp_path / "s.json"), "--no-figure"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2
    assert len(err) == 1 and err[0].startswith("sensing_table: error: ") and message in err[0]
