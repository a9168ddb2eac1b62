"""freepistonstart.benchmark.evaluate: any policy's rows equal evaluate.py's for it (the same
episodes, the same oracle scores, bit for bit), serially and on Ray workers; a shipped starter as
an object equals its evaluate.py row; the paired comparison; a policy of no accepted kind is one
line. Two nominal episodes per cell throughout: the same seeds as evaluate.py's, so that the
oracle references are the shipped ones (or solved once in this process)."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
TESTS = Path(__file__).resolve().parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(TESTS))   # benchmark_policies, imported by name as --policy does

import benchmark_policies as P  # noqa: E402
from freepistonstart import benchmark, evaluate as evaluate_command  # noqa: E402
from freepistonstart.agents.catalogue import make_starter  # noqa: E402
from freepistonstart.benchmark import compare, evaluate  # noqa: E402
from freepistonstart.policy_adapters import payload_of, as_starter  # noqa: E402
from lg_env.optimal.scores import paired_difference_ci95  # noqa: E402

EPISODES = 2
COMMON = ["--scenarios", "nominal", "--episodes", str(EPISODES), "--no-plots"]
# (--policy reference, the object it names, its row name)
POLICIES = [("benchmark_policies:push_with_velocity", P.push_with_velocity,
             "policy:push_with_velocity"),
            ("benchmark_policies:PPO_MODEL", P.PPO_MODEL, "policy:PPO"),
            ("benchmark_policies:SAC_MODEL", P.SAC_MODEL, "policy:SAC"),
            ("benchmark_policies:TD3_MODEL", P.TD3_MODEL, "policy:TD3"),
            ("benchmark_policies:TORCH_MODULE", P.TORCH_MODULE, "policy:Sequential")]
if P.RECURRENT_MODEL is not None:
    POLICIES.append(("benchmark_policies:RECURRENT_MODEL", P.RECURRENT_MODEL,
                     "policy:RecurrentPPO"))
POLICY_ARGS = [a for ref, _, _ in POLICIES for a in ("--policy", ref)]


def rows_by_name(record: dict) -> dict[str, dict]:
    return {r["agent"]: r for r in record["results"]}


@pytest.fixture(scope="module")
def serial_record(tmp_path_factory) -> dict:
    """evaluate.py on energy shaping and every policy kind, serially."""
    out = tmp_path_factory.mktemp("serial") / "r.json"
    argv = ["--agents", "energy_shaping", *POLICY_ARGS, *COMMON, "--workers", "1",
            "--json", str(out)]
    assert evaluate_command.main(argv) == 0
    return json.loads(out.read_text())


def test_every_policy_kind_through_the_api_gives_evaluate_py_s_row(serial_record):
    rows = rows_by_name(serial_record)
    assert set(rows) == {"optimal", "energy_shaping", *(name for _, _, name in POLICIES)}
    for _, policy, name in POLICIES:
        result = evaluate(policy, scenarios=["nominal"], episodes=EPISODES)
        assert result.policy == name
        assert result.row("nominal") == rows[name], name
        assert result.row("nominal", "optimal") == rows["optimal"]
        # the record has evaluate.py's layout, so that lg_env.tools.leaderboard --add reads it
        assert set(result.record()) == set(serial_record)


def test_a_shipped_starter_as_an_object_or_by_name_equals_its_evaluate_py_row(serial_record):
    spec = benchmark.scenario_registry.get("nominal")
    u = gym.make(spec.env_id).unwrapped
    starter = make_starter("energy_shaping", u.base_config, benchmark.drive_settings(u))
    as_object = evaluate(starter, scenarios=["nominal"], episodes=EPISODES, name="mine")
    shipped = rows_by_name(serial_record)["energy_shaping"]
    assert as_object.row("nominal")["per_episode"] == shipped["per_episode"]
    assert as_object.row("nominal") == shipped | {"agent": "mine"}
    assert evaluate("energy_shaping", scenarios=["nominal"],
                    episodes=EPISODES).row("nominal") == shipped
    # and its episodes are the leaderboard's first ones, scores and all
    leaderboard = json.loads((ROOT / "docs" / "results" / "evaluate.json").read_text())
    (board,) = [r for r in leaderboard["results"]
                if (r["agent"], r["scenario"]) == ("energy_shaping", "nominal")]
    assert as_object.row("nominal")["per_episode"] == board["per_episode"][:EPISODES]


def test_a_starter_like_class_by_reference_is_built_and_reset_per_episode():
    by_reference = evaluate("benchmark_policies:PushEveryOther", scenarios=["nominal"],
                            episodes=EPISODES)
    instance = evaluate(P.PushEveryOther(), scenarios=["nominal"], episodes=EPISODES,
                        name=by_reference.policy)
    assert by_reference.policy == "policy:PushEveryOther"
    assert by_reference.row("nominal") == instance.row("nominal")


def test_the_paired_comparison_against_a_shipped_starter(serial_record):
    spec = benchmark.scenario_registry.get("nominal")
    u = gym.make(spec.env_id).unwrapped
    starter = make_starter("energy_shaping", u.base_config, benchmark.drive_settings(u))
    with_it = evaluate(P.push_with_velocity, scenarios=["nominal"], episodes=EPISODES,
                       against="energy_shaping")
    (d,) = compare(with_it, "energy_shaping")
    mine = rows_by_name(serial_record)["policy:push_with_velocity"]["per_episode"]
    ref = rows_by_name(serial_record)["energy_shaping"]["per_episode"]
    expected, ci = paired_difference_ci95([e["score"] for e in mine], [e["score"] for e in ref],
                                          "iqm", 0)
    assert (d.agent, d.against, d.scenario) == ("policy:push_with_velocity", "energy_shaping",
                                                "nominal")
    assert d.iqm_difference == expected and list(d.iqm_ci95) == ci
    later = sum(e["outcome"] != "success" and r["outcome"] == "success"
                for e, r in zip(mine, ref))
    assert d.sooner + d.same + d.later == EPISODES and d.later >= later
    # without against=, compare() runs the shipped starter itself on the same episodes
    alone = evaluate(P.push_with_velocity, scenarios=["nominal"], episodes=EPISODES)
    assert compare(alone, "energy_shaping") == [d]
    # a starter against itself: no difference, every episode the same
    (same,) = compare(evaluate(starter, scenarios=["nominal"], episodes=EPISODES, name="mine"),
                      "energy_shaping")
    assert (same.iqm_difference, same.mean_difference, same.same) == (0.0, 0.0, EPISODES)


def test_a_policy_runs_only_on_the_observation_it_takes():
    result = evaluate(P.push_with_velocity, scenarios=["nominal"], episodes=EPISODES,
                      observation="rig")
    assert result.skipped == {"policy:push_with_velocity": ["nominal"]}
    assert [r["agent"] for r in result.rows] == ["optimal"]
    assert as_starter(P.PPO_MODEL).observation == "full"     # from its (6,) space
    assert as_starter(P.TORCH_MODULE).observation == "full"  # from its first layer
    with pytest.raises(ValueError, match="has 5 inputs"):
        as_starter(P.torch.nn.Linear(5, 1))


@pytest.mark.parametrize("policy, what", [
    (P.NOT_A_POLICY, "builtins.int"), ("not a policy", "neither a shipped starter"),
    (P.PushEveryOther, "pass an instance"), (np.zeros(3), "numpy.ndarray")])
def test_a_policy_of_no_accepted_kind_is_one_line(policy, what):
    with pytest.raises((TypeError, ValueError)) as err:
        evaluate(policy, scenarios=["nominal"], episodes=EPISODES)
    message = str(err.value)
    assert what in message and "\n" not in message


@pytest.mark.parametrize("reference, what", [
    ("no_colon", "must be module:attribute"),
    ("no_such_module_anywhere:policy", "cannot import module 'no_such_module_anywhere'"),
    ("benchmark_policies:missing", "has no attribute 'missing'"),
    ("benchmark_policies:NOT_A_POLICY", "got builtins.int")])
def test_a_bad_policy_reference_is_one_line_and_exit_code_2(reference, what, capsys):
    assert evaluate_command.main(["--agents", "energy_shaping", "--policy", reference,
                                  *COMMON]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("evaluate.py: error: --policy") and what in err
    assert "\n" not in err


def test_a_policy_that_workers_cannot_import_is_refused_in_one_line():
    def local(obs, info):
        return np.zeros(1, dtype=np.float32)
    for policy in (local, lambda obs, info: np.zeros(1, dtype=np.float32)):
        with pytest.raises(ValueError, match="cannot be sent to Ray workers|__main__"):
            payload_of(policy, as_starter(policy))
    local.__module__ = "__main__"
    with pytest.raises(ValueError, match="defined in __main__"):
        payload_of(local, as_starter(local))


# --- on Ray workers ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def ray_cluster():
    """Two local workers; the tests folder on their PYTHONPATH, as a user puts the folder of
    their --policy module there."""
    ray = pytest.importorskip("ray")
    from lg_env.tools import distributed
    if ray.is_initialized():
        ray.shutdown()
    before = os.environ.get("PYTHONPATH")
    os.environ["PYTHONPATH"] = os.pathsep.join([str(TESTS), *filter(None, [before])])
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    try:
        distributed.start(None, 2)
        yield
    finally:
        ray.shutdown()
        if before is None:
            os.environ.pop("PYTHONPATH", None)
        else:
            os.environ["PYTHONPATH"] = before


def test_on_ray_workers_the_rows_are_the_serial_ones(serial_record, ray_cluster, tmp_path):
    out = tmp_path / "ray.json"
    argv = ["--agents", "energy_shaping", *POLICY_ARGS, *COMMON, "--workers", "2",
            "--json", str(out)]
    assert evaluate_command.main(argv) == 0
    assert json.loads(out.read_text())["results"] == serial_record["results"]
    serial = rows_by_name(serial_record)
    # objects (pickled by module name, an SB3 model by its save / load) and a reference
    for policy in (P.push_with_velocity, P.PPO_MODEL, "benchmark_policies:TORCH_MODULE"):
        result = evaluate(policy, scenarios=["nominal"], episodes=EPISODES, workers=2)
        assert result.row("nominal") == serial[result.policy]
