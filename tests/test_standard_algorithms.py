"""The standard-algorithms table: the shipped RL Zoo files, the aggregation, and the command end
to end on a tiny budget."""

from __future__ import annotations

import inspect
import json

import numpy as np
import pytest
from scipy import stats

from freepistonstart import standard_algorithms as sa
from freepistonstart import zoo_hyperparameters as zoo
from freepistonstart.seed_aggregates import iqm, stratified_bootstrap_ci95
from lg_env import scenarios
from lg_env.tools.atomic_files import read_yaml

# --- the RL Zoo files -------------------------------------------------------------------------


@pytest.mark.parametrize("algo", zoo.ALGORITHMS)
def test_shipped_zoo_file_builds_the_algorithm_with_valid_constructor_arguments(algo):
    raw = read_yaml(zoo.zoo_file(algo))
    assert sa.TRAIN_ID in raw
    entry = zoo.read_entry(algo, sa.TRAIN_ID)
    cls = zoo.algorithm_class(algo)
    valid = set(inspect.signature(cls.__init__).parameters)
    # every key is a constructor argument or one of the Zoo's own
    for key in raw[sa.TRAIN_ID]:
        assert key in valid or key in zoo.ZOO_KEYS, key
    assert entry.n_timesteps >= 10_000 and entry.n_envs >= 1
    kwargs = zoo.constructor_arguments(entry)
    assert set(kwargs) <= valid
    assert isinstance(kwargs["policy_kwargs"], dict)
    import lg_env  # noqa: F401
    from lg_env.envs.sb3_vec import make_sb3_vec_env
    venv = make_sb3_vec_env(sa.TRAIN_ID, n_envs=entry.n_envs, seed=0)
    model = cls(entry.policy, venv, seed=0, device="cpu", **kwargs)
    assert model.policy_kwargs["net_arch"] == kwargs["policy_kwargs"]["net_arch"]
    venv.close()


def test_zoo_entry_with_a_key_sb3_does_not_take_is_one_error(tmp_path):
    path = tmp_path / "sac.yml"
    path.write_text(f"{sa.TRAIN_ID}:\n  n_timesteps: 1000\n  policy: MlpPolicy\n"
                    "  learning_rat: 0.001\n")
    with pytest.raises(zoo.HyperparameterError, match="learning_rat is not SAC argument"):
        zoo.read_entry("sac", sa.TRAIN_ID, path)
    with pytest.raises(zoo.HyperparameterError, match="no entry for Other-v0"):
        zoo.read_entry("sac", "Other-v0", path)


def test_zoo_values_read_as_the_zoo_reads_them():
    assert zoo.policy_kwargs("dict(net_arch=[64, 64], log_std_init=-3)") == {
        "net_arch": [64, 64], "log_std_init": -3}
    assert zoo.policy_kwargs("dict(net_arch=dict(pi=[32], vf=[64]))") == {
        "net_arch": {"pi": [32], "vf": [64]}}
    with pytest.raises(zoo.HyperparameterError, match="only dict"):
        zoo.policy_kwargs("dict(activation_fn=nn.ReLU)")
    schedule = zoo.linear_schedule(3e-4)
    assert schedule(1.0) == pytest.approx(3e-4) and schedule(0.0) == 0.0
    entry = zoo.ZooEntry("td3", sa.TRAIN_ID, 1000, 1, "MlpPolicy", noise_type="normal",
                         noise_std=0.2, constructor={"learning_rate": "lin_1e-3"})
    kwargs = zoo.constructor_arguments(entry)
    assert kwargs["learning_rate"](0.5) == pytest.approx(5e-4)
    np.testing.assert_allclose(kwargs["action_noise"]._sigma, [0.2])


# --- aggregation ------------------------------------------------------------------------------


def test_iqm_and_stratified_bootstrap_on_known_inputs():
    assert iqm([0.0, 1.0, 2.0, 3.0, 4.0]) == pytest.approx(2.0)        # mean of 1, 2, 3
    assert iqm([0.0, 0.0, 1.0, 1.0, 1.0, 1.0, 1.0, 9.0]) == pytest.approx(1.0)
    point, ci = stratified_bootstrap_ci95([[0.5, 0.5], [0.5, 0.5]])
    assert point == 0.5 and ci == [0.5, 0.5]                           # constant: no spread
    runs = np.array([[0.0, 1.0], [0.2, 0.9], [0.4, 0.8], [0.6, 0.7], [0.8, 0.6]])
    point, (low, high) = stratified_bootstrap_ci95(runs, seed=1)
    assert point == pytest.approx(stats.trim_mean(runs.ravel(), 0.25))
    assert low < point < high
    assert stratified_bootstrap_ci95(runs, seed=1) == (point, [low, high])   # seeded
    assert 0.0 <= low and high <= 1.0                                  # within the data
    # one task: the plain bootstrap of the IQM over runs; scipy's percentile interval from
    # another generator agrees to the Monte Carlo error of 4000 resamples
    column = runs[:, 0]
    mine = stratified_bootstrap_ci95(column, seed=0, resamples=4000)[1]
    ref = stats.bootstrap((column,), lambda a, axis=-1: stats.trim_mean(a, 0.25, axis=axis),
                          n_resamples=4000, method="percentile",
                          random_state=np.random.default_rng(5)).confidence_interval
    assert mine == pytest.approx([ref.low, ref.high], abs=0.08)
    with pytest.raises(ValueError, match="finite"):
        stratified_bootstrap_ci95([[np.nan, 1.0]])


def test_success_curve_bins_episode_ends_by_step():
    ends = [(10, False), (50, True), (51, True), (100, False), (100, True)]
    curve = sa.success_curve(ends, total_steps=100, points=2)
    assert curve == [{"steps": 50, "episodes": 2, "success_rate": 0.5},
                     {"steps": 100, "episodes": 3, "success_rate": 2 / 3}]
    assert sa.success_curve([], 10, 2)[0] == {"steps": 5, "episodes": 0, "success_rate": None}


def _run(algo, seed, sc_values):
    return {"algo": algo, "seed": seed, "training_s": 10.0 + seed, "steps": 100,
            "evaluation": {sc: {"success_rate": s, "score_mean": None if sc == "bus_60v"
                                else s / 2} for sc, s in sc_values.items()}}


def test_aggregates_across_seeds_per_scenario_and_over_all():
    # bus_60v: the oracle starts no episode, so no score is defined (as on the real bus)
    runs = [_run("sac", k, {"nominal": v, "generalization": 0.5 * v, "bus_60v": 0.0})
            for k, v in enumerate([0.0, 0.2, 0.4, 0.6, 1.0])]
    agg = sa.aggregates(runs, ["nominal", "generalization", "bus_60v"])["sac"]
    assert agg["all_scenarios"] == ["nominal", "generalization"]
    assert "bus_60v" not in agg["score"]["by_scenario"]
    assert agg["success"]["by_scenario"]["bus_60v"]["iqm"] == 0.0
    nominal = agg["success"]["by_scenario"]["nominal"]
    assert nominal["iqm"] == pytest.approx(0.4)               # mean of 0.2, 0.4, 0.6
    assert nominal["per_seed"] == [0.0, 0.2, 0.4, 0.6, 1.0]
    assert agg["score"]["by_scenario"]["nominal"]["iqm"] == pytest.approx(0.2)
    both = np.array([[v, 0.5 * v] for v in [0.0, 0.2, 0.4, 0.6, 1.0]])
    assert agg["success"]["all_scenarios"]["iqm"] == pytest.approx(iqm(both))
    assert agg["training_s"] == {"median": 12.0, "min": 10.0, "max": 14.0}


def test_bad_arguments_are_one_line_and_code_2(capsys, tmp_path):
    assert sa.main(["--algos", "a2c", "--out", str(tmp_path)]) == 2
    assert "--algos: a2c not one of ppo, sac, td3" in capsys.readouterr().err
    assert sa.main(["--scenarios", "rig", "--out", str(tmp_path)]) == 2
    assert "not a full-observation test scenario" in capsys.readouterr().err


def test_test_scenarios_are_the_full_observation_ones():
    assert "nominal" in sa.TEST_SCENARIOS and "generalization" in sa.TEST_SCENARIOS
    for name, sc in scenarios.SCENARIOS.items():
        assert (name in sa.TEST_SCENARIOS) == (sc.sensing["observation"] == "full")


# --- the command, end to end ------------------------------------------------------------------


def test_tiny_table_end_to_end_writes_a_valid_record(tmp_path):
    out, policies = tmp_path / "out", tmp_path / "policies"
    code = sa.main(["--algos", "sac", "--seeds", "0", "--n-timesteps", "300", "--episodes", "2",
                    "--scenarios", "nominal", "--out", str(out), "--policies", str(policies)])
    assert code == 0
    record = json.loads((out / "standard_algorithms.json").read_text())
    assert record["status"] == "finished"
    assert record["config"]["train_id"] == "FreePistonStartShaped-v0"
    assert record["config"]["report_on"] == "FreePistonStart-v0"
    assert record["seed"] == [0] and "versions" in record and "stable_baselines3" in \
        record["versions"]
    (run,) = record["runs"]
    assert run["status"] == "ok" and run["steps"] == 300 and run["training_s"] >= 0
    assert run["hyperparameters"]["hyperparameters"]["learning_rate"] == pytest.approx(1e-3)
    assert len(run["learning_curve"]) == sa.CURVE_POINTS
    assert run["learning_curve"][-1]["steps"] == 300
    nominal = run["evaluation"]["nominal"]
    assert nominal["episodes"] == 2 and 0.0 <= nominal["success_rate"] <= 1.0
    assert (policies / "sac_seed0.zip").is_file()
    agg = record["aggregates"]["sac"]
    assert agg["success"]["by_scenario"]["nominal"]["per_seed"] == [nominal["success_rate"]]
    table = (out / "standard_algorithms.md").read_text()
    assert "| SAC | nominal |" in table
    assert (out / "standard_algorithms.png").stat().st_size > 1000
    # the same record summarised again, training nothing, gives the same aggregates
    again = tmp_path / "again"
    assert sa.main(["--from-record", str(out / "standard_algorithms.json"), "--out",
                    str(again)]) == 0
    assert json.loads((again / "standard_algorithms.json").read_text())["aggregates"] == \
        record["aggregates"]
