"""evaluate.py: the JSON record, paired seeds, reproducibility, and one-line errors (exit code 2)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))     # evaluate.py is a script at the repository root
import evaluate  # noqa: E402
from lg_env.optimal.scores import TIE_TOLERANCE  # noqa: E402
# The default seed, so that the optimal rows replay the shipped oracle solutions (a seed of its
# own would solve them again, ~60 s here: test_same_seed_same_table and tests/test_optimal.py
# cover that path).
SMALL = ["--agents", "energy_shaping", "bang_bang_350n", "--scenarios", "nominal", "randomized",
         "--episodes", "2", "--seed", "0"]
REQUIRED_KEYS = {"agent", "scenario", "episodes", "success_rate", "time_to_start_s_median",
                 "time_to_start_s_iqr", "strokes_to_start_median", "bus_energy_j_median",
                 "peak_current_a", "rms_current_a_median", "peak_pressure_bar", "failures"}


@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("eval")
    rc = evaluate.main(SMALL + ["--json", str(out / "r.json"), "--plots", str(out / "plots")])
    return rc, json.loads((out / "r.json").read_text()), out


def test_json_has_the_numbers_config_seeds_and_versions(small_run):
    rc, record, _ = small_run
    assert rc == 0
    rows = record["results"]
    assert {(r["agent"], r["scenario"]) for r in rows} == {
        (a, s) for a in ("optimal", "energy_shaping", "bang_bang_350n")
        for s in ("nominal", "randomized")}
    for r in rows:
        assert REQUIRED_KEYS <= set(r)
        assert r["episodes"] == 2 == len(r["per_episode"])
        assert r["success_rate"] == sum(e["outcome"] == "success" for e in r["per_episode"]) / 2
        assert sum(r["failures"].values()) + r["successes"] == 2
        assert 0.0 < r["peak_current_a"] <= 34.0 + 1e-6
    assert record["seed"] == 0 and set(record["seeds"]) == {"nominal", "randomized"}
    assert record["scenarios"]["nominal"]["plant"]["translator_mass"]["unit"] == "kg"
    assert record["versions"]["gymnasium"] == gym.__version__
    es = next(r for r in rows if r["agent"] == "energy_shaping" and r["scenario"] == "nominal")
    assert es["success_rate"] == 1.0 and es["time_to_start_s_median"] < 0.2


def test_plots_are_written(small_run):
    _, _, out = small_run
    assert (out / "plots" / "nominal_traces.png").stat().st_size > 10_000
    assert (out / "plots" / "time_to_start.png").stat().st_size > 10_000


def test_seeds_are_paired_across_agents_and_distinct_across_scenarios(small_run):
    _, record, _ = small_run
    seeds = {(r["agent"], r["scenario"]): [e["seed"] for e in r["per_episode"]]
             for r in record["results"]}
    for sc in ("nominal", "randomized"):
        assert seeds[("energy_shaping", sc)] == seeds[("bang_bang_350n", sc)] == record["seeds"][sc]
    assert set(record["seeds"]["nominal"]).isdisjoint(record["seeds"]["randomized"])
    # A scenario's seeds do not depend on which other scenarios run, nor on the episode count.
    assert evaluate.episode_seeds(0, "randomized", 5)[:2] == record["seeds"]["randomized"]


def test_same_seed_same_table(capsys, tmp_path):
    """The same seed gives the same table; another gives another, and is recorded (its optimal
    row solved afresh: no shipped solution is for seed 1)."""
    args = ["--agents", "bang_bang_400n", "energy_shaping", "--scenarios", "randomized",
            "--episodes", "1", "--no-plots"]
    assert evaluate.main(args) == 0
    first = capsys.readouterr().out
    assert evaluate.main(args) == 0
    assert capsys.readouterr().out == first
    assert evaluate.main(args + ["--seed", "1", "--json", str(tmp_path / "r.json")]) == 0
    assert capsys.readouterr().out != first
    record = json.loads((tmp_path / "r.json").read_text())
    assert record["seed"] == 1
    assert record["seeds"]["randomized"] == evaluate.episode_seeds(1, "randomized", 1)


def test_missing_default_policy_is_skipped_with_a_note(monkeypatch, capsys, tmp_path):
    monkeypatch.setitem(evaluate.LEARNED, "ppo", ("test", tmp_path / "absent.zip", "full"))
    assert evaluate.main(["--scenarios", "nominal", "--episodes", "1", "--no-plots"]) == 0
    captured = capsys.readouterr()
    assert "skipping agent 'ppo'" in captured.err and "| ppo |" not in captured.out
    # Asked for by name, a missing policy is an error.
    assert evaluate.main(["--agents", "ppo", "--episodes", "1", "--no-plots"]) == 2


def test_model_flag_evaluates_a_policy_file(tmp_path):
    from stable_baselines3 import PPO
    path = tmp_path / "mine.zip"
    PPO("MlpPolicy", gym.make("FreePistonStart-v0"), n_steps=64, batch_size=64, device="cpu",
        policy_kwargs={"net_arch": [16]}).save(path)
    out = tmp_path / "r.json"
    assert evaluate.main(["--agents", "energy_shaping", "--model", str(path), "--scenarios",
                          "nominal", "--episodes", "1", "--no-plots", "--json", str(out)]) == 0
    record = json.loads(out.read_text())
    assert [r["agent"] for r in record["results"]] == ["optimal", "energy_shaping", "model:mine"]
    assert len(record["policies"]["model:mine"]["sha256"]) == 64


def test_models_from_train_runs_get_their_run_name(tmp_path, capsys):
    """Two runs' final_model.zip are told apart; the same file twice is an error."""
    from stable_baselines3 import PPO
    paths = []
    for run in ("seedA", "seedB"):
        (tmp_path / run).mkdir()
        paths.append(tmp_path / run / "final_model.zip")
        PPO("MlpPolicy", gym.make("FreePistonStart-v0"), n_steps=64, batch_size=64,
            device="cpu", policy_kwargs={"net_arch": [16]}).save(paths[-1])
    out = tmp_path / "r.json"
    assert evaluate.main(["--agents", "energy_shaping", "--model", str(paths[0]), "--model",
                          str(paths[1]), "--scenarios", "nominal", "--episodes", "1",
                          "--no-plots", "--json", str(out)]) == 0
    agents = [r["agent"] for r in json.loads(out.read_text())["results"]]
    assert agents == ["optimal", "energy_shaping", "model:seedA/final_model",
                      "model:seedB/final_model"]
    capsys.readouterr()
    assert evaluate.main(["--model", str(paths[0]), "--model", str(paths[0]), "--no-plots"]) == 2
    assert "same name" in capsys.readouterr().err


@pytest.mark.parametrize("argv, message", [
    (["--agents", "no_such_starter"], "unknown agent 'no_such_starter'"),
    (["--scenarios", "mars"], "unknown scenario 'mars'"),
    (["--episodes", "0"], "--episodes must be in"),
    (["--episodes", "many"], "invalid int value"),
    (["--seed", "-3"], "--seed must be >= 0"),
    (["--model", "does/not/exist.zip"], "not found"),
])
def test_bad_arguments_give_one_line_and_exit_code_2(argv, message, capsys):
    assert evaluate.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and err.startswith("evaluate.py: error:") and "\n" not in err


def test_corrupt_model_gives_one_line_and_exit_code_2(tmp_path, capsys):
    bad = tmp_path / "corrupt.zip"
    bad.write_text("this is not a policy")
    assert evaluate.main(["--model", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert "corrupt.zip" in err and "\n" not in err


def test_script_exit_code_and_no_traceback():
    """The real script, as a user runs it."""
    for argv in (["--agents", "bogus"], ["--model", "missing_policy.zip"]):
        proc = subprocess.run([sys.executable, str(ROOT / "evaluate.py"), *argv],
                              capture_output=True, text=True, cwd=ROOT, timeout=120)
        assert proc.returncode == 2
        assert "Traceback" not in proc.stderr and len(proc.stderr.strip().splitlines()) == 1


def test_missing_matplotlib_is_reported_before_the_run(monkeypatch, capsys):
    import importlib.util
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "matplotlib" else real(name, *a))
    assert evaluate.main(["--agents", "energy_shaping", "--episodes", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert "matplotlib" in err and "--no-plots" in err and "\n" not in err
    assert evaluate.main(["--agents", "energy_shaping", "--episodes", "1", "--scenarios",
                          "nominal", "--no-plots"]) == 0


def test_every_named_agent_runs_and_is_recorded(tmp_path):
    """All of the catalogue (ablations, encoder-only and rig starters too) through the whole
    command, JSON record included: on the nominal scenario every starter but the rig's (it
    observes the rig's sensors only), on the rig scenario every starter that can observe it;
    learned starters name their policy file and its hash."""
    from freepistonstart.agents.catalogue import ALL_NAMES, LEARNED
    out = tmp_path / "all.json"
    assert evaluate.main(["--agents", *ALL_NAMES, "--scenarios", "nominal", "rig", "--episodes",
                          "1", "--no-plots", "--json", str(out)]) == 0
    record = json.loads(out.read_text())
    rows = {sc: [r["agent"] for r in record["results"] if r["scenario"] == sc]
            for sc in ("nominal", "rig")}
    assert rows["nominal"] == ["optimal", *[n for n in ALL_NAMES if n != "learned_rig"]]
    full_only = {n for n, (_, _, obs) in LEARNED.items() if obs == "full"}
    assert rows["rig"] == ["optimal", *[n for n in ALL_NAMES if n not in full_only]]
    assert set(record["agents"]) == set(ALL_NAMES) | {"optimal"}
    for name in LEARNED:
        assert record["policies"][name]["path"] == str(LEARNED[name][1])
        assert len(record["policies"][name]["sha256"]) == 64


def test_optimal_row_and_scores(small_run):
    """The privileged optimal row is there for every scenario although --agents named two
    starters; it scores 1, every row carries its score and both 95 % intervals."""
    _, record, _ = small_run
    rows = record["results"]
    for sc in ("nominal", "randomized"):
        opt = next(r for r in rows if r["agent"] == "optimal" and r["scenario"] == sc)
        assert opt["privileged"] is True and opt["success_rate"] == 1.0
        assert opt["score_iqm"] == 1.0 and opt["score_ci95"] == [1.0, 1.0]
        assert all(e["score"] == 1.0 for e in opt["per_episode"])
    for r in rows:
        assert {"score_iqm", "score_ci95", "success_ci95", "oracle_beaten"} <= set(r)
        lo, hi = r["success_ci95"]
        assert 0.0 <= lo <= r["success_rate"] <= hi <= 1.0
        # <= 1 up to the float sums of a tie (a starter at the oracle's own control step)
        assert r["score_ci95"][0] <= r["score_iqm"] <= r["score_ci95"][1] <= 1.0 + TIE_TOLERANCE
        assert r["oracle_beaten"] == 0
        t_opt = {e["seed"]: e["time_s"] for e in next(
            o for o in rows if o["agent"] == "optimal" and o["scenario"] == r["scenario"]
        )["per_episode"]}
        for e in r["per_episode"]:
            expected = t_opt[e["seed"]] / e["time_s"] if e["outcome"] == "success" else 0.0
            assert e["score"] == expected
    assert "optimal (privileged)" in evaluate.markdown_table(rows)


def test_failed_episodes_score_zero_and_no_start_is_unscored(tmp_path):
    out = tmp_path / "r.json"
    assert evaluate.main(["--agents", "bang_bang_34a_coast", "--scenarios", "nominal", "bus_60v",
                          "--episodes", "2", "--no-plots", "--json", str(out)]) == 0
    rows = json.loads(out.read_text())["results"]
    coast = next(r for r in rows if r["agent"] == "bang_bang_34a_coast" and
                 r["scenario"] == "nominal")
    assert coast["successes"] == 0 and coast["score_iqm"] == 0.0
    assert all(e["score"] == 0.0 for e in coast["per_episode"])
    for r in (r for r in rows if r["scenario"] == "bus_60v"):   # the oracle starts none
        assert r["score_iqm"] is None and all(e["score"] is None for e in r["per_episode"])


def test_workers_auto_uses_every_core_for_a_large_run_with_ray():
    """--workers auto (the default): every core for the default run when Ray is installed;
    serial for a small run, on one core, or without Ray (then with a note saying how)."""
    resolve = evaluate.resolve_workers
    big, small = 6 * 13 * 100, evaluate.AUTO_MIN_EPISODES - 1
    assert resolve("auto", None, big, 2, True) == (2, None)
    assert resolve("auto", None, big, 8, True) == (8, None)
    assert resolve("auto", None, small, 8, True) == (1, None)
    assert resolve("auto", None, big, 1, True) == (1, None)
    assert resolve("auto", None, big, None, True) == (1, None)
    workers, note = resolve("auto", None, big, 2, False)
    assert workers == 1 and ".[parallel]" in note and "--workers 1" in note
    assert resolve("auto", "10.0.0.1:6379", big, 2, True) == (None, None)  # the cluster's CPUs
    assert resolve(3, None, small, 2, False) == (3, None)                    # as asked


@pytest.mark.parametrize("text, message", [
    ("0", "--workers must be >= 1, got 0"),
    ("two", "--workers must be an integer >= 1 or 'auto', got 'two'"),
])
def test_bad_workers_is_one_line(text, message, capsys):
    assert evaluate.main(["--workers", text]) == 2
    assert capsys.readouterr().err.strip() == f"evaluate.py: error: {message}"
