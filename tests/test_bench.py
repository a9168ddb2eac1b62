"""The speed benchmark runs end to end in its tiny mode and records what it promises.

No timing assertions: speed is a benchmark (freepistonstart.bench), not a test.
"""

from __future__ import annotations

import json

from freepistonstart import bench


def test_quick_bench_writes_all_keys(tmp_path, capsys):
    out = tmp_path / "bench.json"
    assert bench.main(["--quick", "--json", str(out), "--seed", "3"]) == 0
    result = json.loads(out.read_text())
    assert result["seed"] == 3 and result["complete"] is True
    assert result["ratio"] == result["freepiston_steps_per_s"] / result["pendulum_steps_per_s"]
    assert result["ratio"] == result["single"]["ratio"]
    assert {"cpu_model", "logical_cores", "load_average_start", "load_average_end"} <= set(
        result["machine"])
    assert {"gymnasium", "numba", "torch", "stable_baselines3", "numpy"} <= set(result["versions"])
    single = result["single"]
    for key in ("freepiston_steps_per_s", "pendulum_steps_per_s"):
        assert single[key] > 0
    assert single["ratio"] == single["freepiston_steps_per_s"] / single["pendulum_steps_per_s"]
    rows = result["vector"]["results"]
    assert [r["num_envs"] for r in rows] == [1, 4]
    for r in rows:
        assert r["ratio"] == r["freepiston_steps_per_s"] / r["cartpole_steps_per_s"]
        assert r["freepiston_sync_steps_per_s"] > 0
        assert r["parallel_ratio"] == r["freepiston_parallel_steps_per_s"] / r["cartpole_steps_per_s"]
        # 5 RK4 substeps per 1 ms control period, more where events split them (no autoresets
        # in the tiny run: an episode lasts up to 2 s)
        assert r["rk4_steps_per_step"] > 5.0
    ppo = result["ppo"]
    assert set(ppo["runs"]) == {"freepiston_batched", "freepiston_dummy", "pendulum_dummy",
                                "freepiston_batched_wide_same_updates", "freepiston_batched_wide"}
    runs = ppo["runs"]
    base, same, wide = (runs[k] for k in ("freepiston_batched",
                                          "freepiston_batched_wide_same_updates",
                                          "freepiston_batched_wide"))
    # The runs use the training configs' hyperparameters (shrunk by --quick, shape kept).
    assert base["config"] == "configs/train/ppo.yaml"
    assert result["config"]["ppo_config"] == "configs/train/ppo.yaml"   # not this checkout's path
    assert wide["config"] == "configs/train/ppo_wide.yaml"
    assert wide["n_envs"] > base["n_envs"] and wide["batch_size"] >= base["batch_size"]
    # "same updates": the wide layout, the default's rollout size and update settings.
    assert same["n_envs"] == wide["n_envs"]
    assert same["n_envs"] * same["n_steps"] == base["n_envs"] * base["n_steps"]
    for key in ("batch_size", "n_epochs", "learning_rate"):
        assert same[key] == base[key]
    for name, run in runs.items():
        assert run["frames"] >= result["config"]["ppo_steps"] and run["frames_per_s"] > 0
        assert run["gradient_steps"] > 0
    # gradient steps = rollouts x epochs x minibatches per epoch
    for run in (base, same, wide):
        rollouts = run["frames"] // (run["n_envs"] * run["n_steps"])
        per_epoch = -(-run["n_envs"] * run["n_steps"] // run["batch_size"])
        assert run["gradient_steps"] == rollouts * run["n_epochs"] * per_epoch
    for name in ("freepiston_batched", "freepiston_dummy", "freepiston_batched_wide"):
        assert 0.0 <= runs[name]["success_rate_eval"] <= 1.0
        assert -3.0 <= runs[name]["mean_return_eval"] <= 1.0
        assert runs[name]["eval_stalled_episodes"] >= 0
        assert (runs[name]["median_start_s_eval"] is None) == (runs[name]["success_rate_eval"] == 0)
    # Same seed and hyperparameters: the adapter must reproduce DummyVecEnv training exactly.
    assert ppo["identical_weights_batched_vs_dummy"] is True
    assert runs["freepiston_batched"]["success_rate_eval"] == runs["freepiston_dummy"]["success_rate_eval"]
    assert ppo["batched_wide_over_dummy"] == wide["frames_per_s"] / runs["freepiston_dummy"]["frames_per_s"]
    oracle = result["oracle"]
    assert oracle["ratio"] == oracle["oracle_wall_s"] / oracle["energy_shaping_episode_s"]
    assert oracle["t_opt_s"] <= oracle["energy_shaping_t_s"] and oracle["evaluations"] > 0
    out = capsys.readouterr().out
    assert "Pendulum" in out and "oracle" in out   # the readable table


def test_only_one_part(tmp_path):
    out = tmp_path / "single.json"
    assert bench.main(["--quick", "--only", "single", "--json", str(out)]) == 0
    result = json.loads(out.read_text())
    assert "single" in result and "vector" not in result and "ppo" not in result
    assert "oracle" not in result


def test_bad_arguments_exit_2(capsys):
    assert bench.main(["--num-envs", "0"]) == 2
    assert "--num-envs" in capsys.readouterr().err


def test_missing_training_config_is_one_line_error(tmp_path, capsys):
    missing = tmp_path / "nope.yaml"
    assert bench.main(["--quick", "--only", "ppo", "--ppo-wide-config", str(missing)]) == 2
    err = capsys.readouterr().err
    assert "--ppo-wide-config" in err and "nope.yaml" in err and "Traceback" not in err
