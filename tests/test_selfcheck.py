"""The oracle's self-check (freepistonstart.oracle.selfcheck): its episodes, its rollouts, its verdict.

A small version of the command: one validation episode of the nominal plant and a search of
2048 plans. The independent search's start must replay through a fresh ``gym.make`` to exactly
what it reports; and handed a deliberately slower "oracle" answer, the check must say the oracle
is beaten (and exit 1 with ``--fail-if-beaten``), so that this test can fail.
"""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest

from freepistonstart import evaluate
from lg_env import scenarios
from freepistonstart.oracle import selfcheck as sc

SCENARIO = "nominal"
BUDGET, BATCH = 2048, 256
SMALL = ["--scenario", SCENARIO, "--episodes", "1", "--budget", str(BUDGET), "--batch",
         str(BATCH)]


def test_validation_episodes_lie_outside_every_test_set():
    tests = set()
    for base in sc.TEST_BASE_SEEDS:
        for name in scenarios.SCENARIOS:
            seeds = evaluate.episode_seeds(base, name, evaluate.DEFAULT_EPISODES)
            assert seeds == scenarios.episode_seeds(base, name, evaluate.DEFAULT_EPISODES)
            tests |= set(seeds)
    assert evaluate.DEFAULT_EPISODES <= sc.TEST_EPISODES
    assert tests == sc.test_set_seeds()
    for name in scenarios.SCENARIOS:
        val = sc.validation_seeds(name, 500)
        assert len(set(val)) == 500
        assert tests.isdisjoint(val), name
        assert sc.validation_seeds(name, 3, offset=2) == val[2:5]


def test_default_budget_is_several_times_the_oracles():
    from lg_env.optimal.solve import DEFAULT_BUDGET
    assert sc.DEFAULT_BUDGET >= 5 * DEFAULT_BUDGET


def test_plan_actions_are_time_weighted_means_of_the_bang_bang_signal():
    a = sc.plan_actions(np.array([1, -1]), np.array([[2.25, 4.75, sc._BIG_MS],
                                                     [1.0, 3.25, 3.5]]), 6, 1.0)
    assert a.dtype == np.float32 and a.shape == (6, 2)
    np.testing.assert_allclose(a[:, 0], [1, 1, -0.5, -1, -0.5, 1])
    np.testing.assert_allclose(a[:, 1], [-1, 1, 1, 0.5, 1, 1])        # 0.25 - 0.25 + 0.5
    assert sc.switches_of([np.array([3.0, 4.0])], 3).tolist() == [[3.0, 7.0, sc._BIG_MS]]


def test_bad_input_is_a_one_line_error(capsys):
    with pytest.raises(ValueError, match="bus_60v.*no oracle start"):
        sc.scenario_env("bus_60v")
    assert sc.scenario_env("rig") == ("FreePistonStartRig-v0", dict(scenarios.IDEAL_SENSING))
    for bad in (["--batch", "8"], ["--budget", "3"], ["--scenario", "bus_60v"],
                ["--horizon-ms", "nan"]):
        with pytest.raises(SystemExit) as e:
            sc.main(bad)
        assert e.value.code == 2
        err = capsys.readouterr().err.strip().splitlines()[-1]
        assert bad[0] in err


@pytest.fixture(scope="module")
def episode():
    seed = sc.validation_seeds(SCENARIO, 1)[0]
    env_id, kwargs = sc.scenario_env(SCENARIO)
    return env_id, kwargs, seed


def test_batched_rollouts_equal_the_single_env(episode):
    """Every sub-env of the batch, reset with the episode's seed, ends where gym.make ends."""
    env_id, kwargs, seed = episode
    rng = np.random.default_rng(7)
    n, horizon_ms = 16, 120.0
    signs = rng.choice([-1, 1], n)
    durations = [sc.sample_durations(rng, int(rng.integers(2, 7))) for _ in range(n)]
    switches = sc.switches_of(durations, 6)
    ev = sc.BatchEvaluator(env_id, kwargs, seed, n, horizon_ms)
    out = ev.evaluate(signs, switches, horizon_ms)
    ev.close()
    actions = sc.plan_actions(signs, switches, int(horizon_ms), 1.0)
    assert (out.end_step >= 0).sum() >= n // 4       # plans that end inside the horizon
    for i in range(n):
        r = sc.replay(env_id, kwargs, seed, actions[:, i])
        ended = out.end_step[i] >= 0
        assert r["success"] == bool(out.success[i]), i
        if ended:
            assert r["time_ms"] == pytest.approx(out.time_ms[i], abs=1e-9), i
        else:
            assert r["time_ms"] == pytest.approx(horizon_ms, abs=1e-9), i


@pytest.fixture(scope="module")
def searched(episode):
    env_id, kwargs, seed = episode
    return sc.search_episode(env_id, kwargs, seed, budget=BUDGET, batch=BATCH, search_seed=1)


def _planted(monkeypatch, t_opt_s, calls):
    def fake_solve_episode(env_id, seed, env_kwargs=None, **kw):
        calls.append((env_id, seed, env_kwargs, kw))
        return {"t_opt_s": t_opt_s, "evaluations": 0, "strategy": "planted"}
    monkeypatch.setattr("freepistonstart.oracle.solve_episode", fake_solve_episode)


def test_search_start_replays_to_what_it_reports(episode, searched):
    env_id, kwargs, seed = episode
    assert searched.best is not None and searched.best.time_ms is not None
    assert searched.evaluations == BUDGET
    plan = sc.plan_record(searched.best, 1.0, int(round(searched.best.time_ms)))
    env = gym.make(env_id, **kwargs)
    env.reset(seed=seed)
    for k, a in enumerate(plan["actions"]):
        _, _, terminated, truncated, info = env.step(np.array([a], dtype=np.float32))
        if terminated or truncated:
            break
    assert k == len(plan["actions"]) - 1
    assert info["is_success"] and 1e3 * info["sim_time_s"] == pytest.approx(searched.best.time_ms,
                                                                            abs=1e-9)
    assert 2 <= plan["n_switches"] <= 6 and plan["switches_ms"] == sorted(plan["switches_ms"])


def test_a_slower_oracle_answer_is_reported_beaten(episode, searched, monkeypatch, tmp_path,
                                                   capsys):
    env_id, _, seed = episode
    t_ind = searched.best.time_ms
    calls: list = []
    _planted(monkeypatch, (t_ind + 5.0) / 1e3, calls)       # 5 ms slower than a known start
    out = tmp_path / "beaten.json"
    rc = sc.main(SMALL + ["--fail-if-beaten", "1", "--json", str(out), "--quiet"])
    assert rc == 1
    assert "ORACLE BEATEN by more than 1 ms on 1 of 1" in capsys.readouterr().out
    assert calls == [(env_id, seed, None, {})]
    rec = json.loads(out.read_text())
    ep = rec["episodes"][0]
    assert ep["seed"] == seed and not ep["test_episode"]
    assert ep["independent"]["t_ms"] == pytest.approx(t_ind)
    assert ep["independent"]["replay"]["success"]
    assert ep["margin_ms"] == pytest.approx(-5.0)
    assert ep["evaluations_ratio"] is None             # the planted answer counts none
    assert rec["summary"]["beaten"] == 1 and rec["summary"]["beaten_seeds"] == [seed]
    assert rec["command"].endswith("--quiet") and rec["versions"]["numpy"] == np.__version__
    assert len(rec["code"]["selfcheck_sha256"]) == 64
    merged = tmp_path / "merged.json"
    assert sc.main(["--merge", str(out), "--fail-if-beaten", "1", "--json", str(merged)]) == 1
    assert json.loads(merged.read_text())["summary"] == {**rec["summary"], "wall_s": None}
    # Without --fail-if-beaten the command reports the same and exits 0.
    assert sc.main(SMALL + ["--quiet"]) == 0


def test_an_oracle_answer_as_fast_is_not_beaten(searched, monkeypatch, capsys):
    calls: list = []
    _planted(monkeypatch, searched.best.time_ms / 1e3, calls)
    assert sc.main(SMALL + ["--fail-if-beaten", "1", "--quiet"]) == 0
    assert "oracle not beaten by more than 1 ms on any of 1" in capsys.readouterr().out
