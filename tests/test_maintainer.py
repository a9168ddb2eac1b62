"""The maintainer tools (freepistonstart.maintainer): each answers --help, reports bad input in
one line, and computes what it says on tiny inputs (records written here, a few steps, one or
two episodes; the other revision's side run in this checkout)."""

from __future__ import annotations

import importlib
import json
import pkgutil
import re
import subprocess
from pathlib import Path

import numpy as np
import pytest

import freepistonstart.maintainer as maintainer
from freepistonstart.maintainer import (compare_evaluate_rows, evaluate_trace, mean_scores,
                                        paired_scores, resolve_unchanged, revision,
                                        starter_code_change, starter_cost, step_cost,
                                        step_shares, trajectory_fingerprint, validation_seeds)
from lg_env.optimal.scores import mean_ci95

ROOT = Path(__file__).resolve().parents[1]
TOOLS = ("compare_evaluate_rows", "evaluate_trace", "mean_scores", "paired_scores",
         "resolve_unchanged", "starter_code_change", "starter_cost", "step_cost", "step_shares",
         "trajectory_fingerprint", "validation_seeds")
HELPERS = ("command_line", "evaluate_records", "revision", "starter_side")


def test_the_package_holds_the_tools_and_their_helpers():
    found = {m.name for m in pkgutil.iter_modules(maintainer.__path__)}
    assert found == set(TOOLS) | set(HELPERS)


@pytest.mark.parametrize("name", TOOLS)
def test_every_tool_answers_help(name, capsys):
    module = importlib.import_module(f"freepistonstart.maintainer.{name}")
    with pytest.raises(SystemExit) as done:
        module.main(["--help"])
    assert done.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith(f"usage: python -m freepistonstart.maintainer.{name}")
    assert "python -m freepistonstart.maintainer." in out         # its usage examples


def one_line_error(capsys, name: str) -> str:
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(
        f"python -m freepistonstart.maintainer.{name}: error: "), err
    return err


# --- records of evaluate.py --json -------------------------------------------------------------
def episode(seed: int, score: float | None, time_s: float, outcome: str = "success") -> dict:
    return {"seed": seed, "score": score, "time_s": time_s, "outcome": outcome}


def row(agent: str, scenario: str, episodes: list[dict]) -> dict:
    scores = [e["score"] for e in episodes if e["score"] is not None]
    return {"agent": agent, "scenario": scenario, "episodes": len(episodes),
            "successes": sum(e["outcome"] == "success" for e in episodes),
            "score_iqm": float(np.mean(scores)), "per_episode": episodes}


def write_record(path: Path, rows: list[dict], seed: int = 0) -> Path:
    path.write_text(json.dumps({"seed": seed, "results": rows}))
    return path


def test_compare_evaluate_rows_finds_the_largest_difference_and_the_outcomes(tmp_path, capsys):
    same = row("a", "nominal", [episode(1, 0.9, 0.1), episode(2, 0.8, 0.2)])
    moved = row("b", "nominal", [episode(1, 0.5, 0.1), episode(2, 1.0, 0.2)])
    flipped = row("b", "nominal", [episode(1, 0.55, 0.1), episode(2, 1.0, 0.2, "timeout")])
    first = write_record(tmp_path / "a.json", [same, moved, row("c", "rig", [episode(3, 1, 1)])])
    second = write_record(tmp_path / "b.json", [same, flipped])
    assert compare_evaluate_rows.main([str(first), str(second)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == f"c / rig: only in {first}"
    assert lines[1] == ("b / nominal: largest difference inf at per_episode[1].outcome; "
                        "1 episode outcome(s) differ")
    assert lines[2] == "1 of 2 common rows equal in every field"
    out: list = []
    compare_evaluate_rows.differences(moved, flipped, "", out)
    assert (pytest.approx(0.05 / 0.55), ".per_episode[0].score") in out


def test_a_file_that_is_no_record_is_one_line(tmp_path, capsys):
    (tmp_path / "x.json").write_text("[1, 2]")
    assert compare_evaluate_rows.main([str(tmp_path / "x.json"), str(tmp_path / "y.json")]) == 2
    assert "not an evaluate.py --json result file" in one_line_error(capsys,
                                                                      "compare_evaluate_rows")


def test_mean_scores_counts_every_failure_and_leaves_out_unscored_episodes(tmp_path, capsys):
    eps = [episode(1, 1.0, 0.1), episode(2, 0.5, 0.2), episode(3, 0.0, 2.0, "timeout"),
           episode(4, None, 0.3)]
    path = write_record(tmp_path / "r.json", [row("a", "nominal", eps), row("b", "rig", eps)])
    assert mean_scores.main([str(path), "--scenario", "nominal"]) == 0
    lines = capsys.readouterr().out.splitlines()
    mean, (low, high) = mean_ci95([1.0, 0.5, 0.0])
    assert lines[2] == f"| a | 3/4 | 0.500 | {mean:.3f} [{low:.3f}, {high:.3f}] |"
    assert len(lines) == 3                                    # only the scenario's rows
    assert mean_scores.main([str(path), "--scenario", "bus_60v"]) == 2
    assert "it has nominal, rig" in one_line_error(capsys, "mean_scores")


def test_paired_scores_gives_the_paired_difference_and_who_started_sooner(tmp_path, capsys):
    ref = [episode(s, 0.8, 0.2) for s in range(8)]
    better = [episode(s, 0.9, 0.15) for s in range(6)] + [episode(6, 0.8, 0.2),
                                                          episode(7, 0.0, 2.0, "timeout")]
    path = write_record(tmp_path / "r.json", [row("energy_shaping", "nominal", ref),
                                              row("x", "nominal", better)], seed=3)
    assert paired_scores.main([str(path), "--scenario", "nominal"]) == 0
    out = capsys.readouterr().out
    assert "seed 3" in out
    line = next(line for line in out.splitlines() if line.startswith("| x "))
    assert line.endswith("| 6 / 1 / 1 |")                   # the failure is later
    mean_difference = (6 * 0.1 + 0.0 - 0.8) / 8
    assert f"{mean_difference:+.4f} [" in line
    assert paired_scores.main([str(path), "--scenario", "nominal", "--against", "y"]) == 2
    assert "rows: energy_shaping, x" in one_line_error(capsys, "paired_scores")


def test_paired_scores_refuses_rows_of_other_episodes(tmp_path, capsys):
    path = write_record(tmp_path / "r.json", [
        row("energy_shaping", "nominal", [episode(1, 0.8, 0.2)]),
        row("x", "nominal", [episode(2, 0.9, 0.1)])])
    assert paired_scores.main([str(path), "--scenario", "nominal"]) == 2
    assert "did not run the same episodes" in one_line_error(capsys, "paired_scores")


# --- the oracle's entries ----------------------------------------------------------------------
def test_resolve_unchanged_solves_the_first_entries_that_still_replay(monkeypatch, capsys):
    seen: list[tuple[str, int]] = []
    checked: list[int] = []

    def check_entry(scenario, seed, entry):
        checked.append(seed)
        return (["actions replay differently"], None) if len(checked) == 1 else ([], None)

    def resolve_matches(scenario, seed, entry):
        seen.append((scenario, seed))
        return [] if len(seen) == 1 else ["t_opt moved"]
    monkeypatch.setattr(resolve_unchanged, "check_entry", check_entry)
    monkeypatch.setattr(resolve_unchanged, "resolve_matches", resolve_matches)
    assert resolve_unchanged.main(["--per-scenario", "2", "--scenarios", "nominal"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [s for _, s in seen] == checked[1:3]               # the moved first entry skipped
    assert lines == [f"nominal {checked[1]}: as stored", f"nominal {checked[2]}: t_opt moved"]
    assert resolve_unchanged.main(["--per-scenario", "0"]) == 2
    one_line_error(capsys, "resolve_unchanged")


# --- costs ---------------------------------------------------------------------------------------
def test_step_cost_times_both_drives(capsys):
    assert step_cost.main(["--steps", "50", "--repeats", "1"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == f"code: {ROOT / 'lg_env' / 'plant' / 'integrator.py'}"
    for line, drive in zip(lines[1:], step_cost.DRIVES):
        got = re.fullmatch(rf" *{drive} drive: ([0-9.]+) us per 1-ms control step", line)
        assert got and float(got[1]) > 0.0
    assert step_cost.main(["--checkout", str(ROOT / "docs")]) == 2
    assert "no lg_env/__init__.py" in one_line_error(capsys, "step_cost")


def test_step_shares_gives_each_part_against_the_gym_make_step(capsys):
    assert step_shares.main(["--steps", "20", "--repeats", "1"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in lines] == list(step_shares.PARTS)
    assert lines[0].endswith("(100% of the gym.make step)")


def test_starter_cost_times_the_episodes_of_this_checkout_and_another(capsys):
    assert starter_cost.main(["--scenario", "nominal", "--episodes", "1", "--repeats", "1",
                              "--checkout", str(ROOT)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 2
    steps = set()
    for line in lines:
        got = re.fullmatch(r"energy_shaping on nominal \((.*)\): [0-9.]+ ms per episode, [0-9]+ "
                           r"us per step \(([0-9]+) steps an episode; best of 1\)", line)
        assert got and Path(got[1]) == ROOT / "agents"
        steps.add(got[2])
    assert len(steps) == 1                                     # the same code, the same episode
    assert starter_cost.main(["--agent", "ppo"]) == 2
    one_line_error(capsys, "starter_cost")


# --- two codes -----------------------------------------------------------------------------------
def test_starter_code_change_finds_no_difference_between_the_same_codes(capsys):
    assert starter_code_change.main(["--checkout", str(ROOT), "--scenarios", "nominal",
                                     "--agents", "energy_shaping", "--episodes", "1"]) == 0
    out = capsys.readouterr().out
    assert re.search(r"energy_shaping +nominal +1 episodes, [1-9][0-9]* steps: 0 differ", out)
    assert out.endswith("0 episodes differ in all\n")


def test_starter_code_change_reports_an_action_or_a_length_that_moved():
    from lg_env.scenarios import episode_seeds
    first, second = episode_seeds(0, "nominal", 2)
    new = {f"a/nominal/{first}": np.zeros((3, 1), np.float32),
           f"a/nominal/{second}": np.zeros((3, 1), np.float32)}
    old = {f"a/nominal/{first}": np.array([[0.0], [0.25], [0.0]], np.float32),
           f"a/nominal/{second}": np.zeros((4, 1), np.float32)}
    lines, steps = starter_code_change.differing(old, new, "a", "nominal", 2)
    assert steps == 7
    lengths = (len(old[f"a/nominal/{second}"]), len(new[f"a/nominal/{second}"]))
    assert lines == [f"{first} (max |action difference| 2.50e-01)",
                     f"{second} (length {lengths[0]} -> {lengths[1]})"]


def test_trajectory_fingerprint_says_whether_two_codes_hash_alike(monkeypatch, capsys):
    """The hash itself is lg_env.envs.fingerprint's (tests/test_fingerprint.py); here: what the
    tool makes of the other code's answer."""
    monkeypatch.setattr(trajectory_fingerprint, "this_digest", lambda: ("here", "abc"))
    for other, code, verdict in (("abc", 0, "equal"), ("abd", 1, "differ")):
        monkeypatch.setattr(revision, "run_program", lambda folder, source, args, o=other:
                            subprocess.CompletedProcess([], 0, f"{folder}\n{o}\n", ""))
        assert trajectory_fingerprint.main(["--checkout", str(ROOT)]) == code
        out = capsys.readouterr().out.splitlines()
        assert out[:4] == [f"code: {ROOT}", f"fingerprint: {other}", "code: here",
                           "fingerprint: abc"]
        assert out[4].startswith(verdict)


def test_a_revision_is_checked_out_with_the_wheels_links_and_removed():
    with revision.worktree("HEAD") as folder:
        assert (folder / "lg_env" / "__init__.py").is_file()
        assert (folder / "freepistonstart" / "agents" / "catalogue.py").is_file()
        assert (folder / "lg_env" / "_configs").resolve() == (folder / "configs").resolve()
    assert not folder.exists()
    listed = subprocess.run(["git", "worktree", "list"], cwd=ROOT, capture_output=True,
                            text=True).stdout
    assert str(folder) not in listed
    with pytest.raises(revision.ToolError, match="git worktree add failed"):
        with revision.worktree("no-such-revision-here"):
            pass


# --- learned starters ----------------------------------------------------------------------------
def test_validation_seeds_plays_the_policy_and_its_teacher(capsys):
    pytest.importorskip("torch")
    policy = ROOT / "agents" / "policies" / "learned_robust.zip"
    assert validation_seeds.main([str(policy), "--episodes", "2", "--per-plant"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert re.match(r"policy +[0-2]/2  median ", lines[0])
    assert re.match(r"energy_shaping +[0-2]/2  median ", lines[1])
    assert lines[2].startswith("mean T_energy_shaping / T_policy: ")
    assert lines[3].startswith("per plant (")
    assert validation_seeds.main([str(policy), "--episodes", "201"]) == 2
    assert "[1, 200]" in one_line_error(capsys, "validation_seeds")


# --- a parallel run ------------------------------------------------------------------------------
def test_evaluate_trace_notes_every_task_of_the_run(monkeypatch, capsys):
    """evaluate.main replaced by a run whose two tasks finish in a ScriptChunks: the tool's
    wrapper sees both, in the order they arrive, and restores ScriptChunks afterwards."""
    from freepistonstart import evaluate
    from lg_env.tools import distributed
    original = distributed.ScriptChunks._store

    def fake_run(argv):
        assert argv[-5:-1] == ["--workers", "2", "--no-plots", "--json"]
        chunks = distributed.ScriptChunks("freepistonstart.benchmark", {
            "cell a": distributed.Job("f", (), [1]), "cell b": distributed.Job("f", (), [2])}, 2)
        for index, wall in ((1, 0.5), (0, 0.25)):
            outcome = distributed.TaskOutcome(index)
            outcome.wall_s = wall
            chunks._store(outcome)
        return 0
    monkeypatch.setattr(evaluate, "main", fake_run)
    code, run_s, tasks = evaluate_trace.traced_run(["--workers", "2", "--no-plots", "--json", "x"])
    assert code == 0 and distributed.ScriptChunks._store is original
    assert [(t.cell, t.wall_s) for t in tasks] == [("cell b", 0.5), ("cell a", 0.25)]
    lines = evaluate_trace.report(tasks, run_s, 2, top=1)
    assert lines[0].startswith("2 tasks on 2 workers;") and "walls sum to 0.8 s" in lines[0]
    assert lines[1:] == ["     0.5 s  cell b"]
    assert evaluate_trace.main(["--workers", "1"]) == 2
    one_line_error(capsys, "evaluate_trace")
    assert evaluate_trace.main(["--", "--json", "x.json"]) == 2
    assert "set by this tool" in one_line_error(capsys, "evaluate_trace")
