"""The oracle's global stage, the behaviour-only code hash, and rescoring a record.

* the batched rollout is the single rollout, plan by plan (a candidate found in a batch is
  the sequence env.step replays);
* the global stage finds the fast starts the local searches missed on a weak plant;
* the code hash ignores comments and docstrings and sees every statement;
* a record rescored against the references it was scored with comes out equal, and a record
  whose episodes are not this code's is refused.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

import lg_env  # noqa: F401  (registers the environments)
from lg_env.envs import task
from lg_env.optimal import global_search as G
from lg_env.optimal import rollout as R
from lg_env.optimal.episode import make_episode
from lg_env.optimal.oracle import Oracle, Plan, PlanRunner
from lg_env.optimal.provenance import behaviour_source
from lg_env.optimal.solve import replay_in_env

pytest.importorskip("cma")

WEAK = ("FreePistonStartRandomized-v0", 2208802069)   # shipped local-search answer: 90 ms


def test_batched_plans_are_the_single_rollouts():
    ep = make_episode(*WEAK)
    rng = np.random.default_rng(5)
    K, width = 40, 7
    dirs = rng.choice([-1.0, 1.0], K)
    ns = rng.integers(2, width + 1, K).astype(np.int64)
    offsets = rng.uniform(0.0, 0.03, (K, width))
    out, steps, count = np.zeros(K, np.int64), np.zeros(K, np.int64), np.zeros(K, np.int64)
    tp, head = np.zeros((K, 2, G.TP_RECORDED)), np.zeros(K)
    R.run_stroke_plans(ep.S0, ep.P, ep.T, ep.n_substeps, ep.control_period_s, dirs, ns,
                       offsets, ep.max_steps, out, steps, tp, count, head)
    runner = PlanRunner(ep, 0.01)
    for i in range(K):
        trial = runner.run(Plan(dirs[i], int(ns[i]), 0, 0.0, offsets[i, :ns[i]]))
        assert (trial.outcome, trial.steps) == (out[i], steps[i])
        n = min(int(count[i]), G.TP_RECORDED)
        np.testing.assert_array_equal(trial.tp_mm[:n], tp[i, R.TP_POSITION_MM, :n])
        np.testing.assert_array_equal(trial.tp_time_s[:n], tp[i, R.TP_TIME_S, :n])
    assert len(set(out.tolist())) > 1          # the sample holds starts and failures alike


def test_the_global_stage_finds_the_counter_push_start_on_a_weak_plant():
    """An independent search found a 78 ms start on this plant where the local searches
    stop at 90 ms: a short push one way, a reversal, fewer full strokes."""
    ep = make_episode(*WEAK)
    local = Oracle(ep, seed=0, global_settings=None, budget_evaluations=3000).solve()
    both = Oracle(ep, seed=0, budget_evaluations=3000).solve()
    t_local = replay_in_env(ep, local["actions"])
    t_both = replay_in_env(ep, both["actions"])
    assert t_local["success"] and t_both["success"]
    assert t_both["time_s"] <= 0.078 + 1e-9 < t_local["time_s"] - 0.005
    assert both["strategy"].startswith("global")


def test_the_global_stage_is_deterministic():
    ep = make_episode(*WEAK)
    small = G.GlobalSettings(samples_per_group=60, refine_starts=2, refine_evaluations=60)
    a = Oracle(ep, seed=3, global_settings=small, budget_evaluations=300).solve()
    b = Oracle(ep, seed=3, global_settings=small, budget_evaluations=300).solve()
    assert a["strategy"] == b["strategy"]
    np.testing.assert_array_equal(a["actions"], b["actions"])


SOURCE = '''"""Module docstring."""
import math  # a comment


def f(x):
    """Docstring of f, with a non-ASCII character: µ."""
    # why the code is so
    return math.sqrt(x)  # trailing


class C:
    """Docstring."""

    y = 2
'''


def test_the_code_hash_ignores_documentation_and_sees_code():
    base = behaviour_source(SOURCE)
    reworded = (SOURCE.replace("Docstring of f", "Reworded, longer docstring of f\n    on two lines")
                .replace("# why the code is so", "# another reason\n    # on two lines")
                .replace("# trailing", "") + "\n\n")
    assert behaviour_source(reworded) == base
    assert "sqrt" in base and "y = 2" in base and "comment" not in base and "µ" not in base
    for changed in (SOURCE.replace("sqrt", "exp"), SOURCE.replace("y = 2", "y = 3"),
                    SOURCE.replace('"""Docstring."""\n', '"""Docstring."""\n    z = 1\n')):
        assert behaviour_source(changed) != base
    # a string that is not a docstring is code
    assert behaviour_source(SOURCE.replace("return math.sqrt(x)", "return 'µ'")) != base


def test_a_record_rescored_against_its_own_references_is_unchanged(tmp_path):
    from freepistonstart import evaluate as E
    from freepistonstart import rescore as RS

    out = tmp_path / "r.json"
    assert E.main(["--workers", "1", "--episodes", "2", "--scenarios", "nominal",
                   "--agents", "bang_bang_400n", "--no-plots", "--json", str(out)]) == 0
    record = json.loads(out.read_text())
    solutions = tmp_path / "solutions.json"
    refs = {"scenarios": {"nominal": {}}}
    from freepistonstart.oracle.references import References
    shipped = References()
    spec = lg_env.scenarios.get("nominal")
    for seed in record["seeds"]["nominal"]:
        refs["scenarios"]["nominal"][str(seed)] = shipped.get("nominal", spec.env_id, seed,
                                                              spec.oracle_env_kwargs)
    solutions.write_text(json.dumps(refs))
    rows, moved = RS.rescore(record, RS.references_for(record, json.loads(solutions.read_text())))
    assert moved == [] and rows == record["results"]

    # a slower reference moves every score down; the episodes themselves are kept
    slower = json.loads(solutions.read_text())
    record2 = json.loads(out.read_text())
    row = next(r for r in record2["results"] if r["agent"] == "bang_bang_400n")
    row["per_episode"][0]["time_s"] += 0.001         # not what this code's episode did
    with pytest.raises(RS.RescoreError, match="bang_bang_400n on nominal"):
        RS.rescore(record2, RS.references_for(record2, slower))
    assert RS.main([str(out), "--references", str(tmp_path / "nope.json")]) == 2
