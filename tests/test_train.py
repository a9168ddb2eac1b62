"""train.py end to end on a tiny config, its run record, config errors, and the shipped policy."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml

import lg_env  # noqa: F401

pytest.importorskip("stable_baselines3")

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import train  # noqa: E402
from freepistonstart.agents.episode import play_episode  # noqa: E402
from freepistonstart.agents.policy_file import read_state_dict  # noqa: E402
from freepistonstart.agents.ppo import PolicyLoadError, PPOStarter, vecnormalize_path  # noqa: E402
from tiny_configs import TINY_DAGGER  # noqa: E402  (tests/, on the path under pytest)

TINY = {
    "env_id": "FreePistonStart-v0",
    "env_kwargs": {"shaping": 1.0, "time_limit_s": 0.3},
    "n_envs": 4,
    "total_steps": 2048,
    "seed": 3,
    "progress_bar": False,
    "checkpoint_every_steps": 1024,
    "ppo": {"n_steps": 256, "batch_size": 256, "n_epochs": 2},
    "eval": {"every_steps": 1024, "n_episodes": 4, "seed_start": 500},
}


def write_config(tmp_path: Path, cfg: dict, name: str = "tiny.yaml") -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(cfg))
    return path


def run_episode(starter: PPOStarter, seed: int, env_id: str = "FreePistonStart-v0",
                **env_kwargs) -> dict:
    info = play_episode(gym.make(env_id, **env_kwargs), starter, seed)
    return {"success": bool(info["is_success"]), "failure": info["failure"],
            "time_s": round(info["sim_time_s"], 6)}


class _NeverEnds:
    """A batched env whose episodes never end (as an integrator fault would leave one)."""

    num_envs = 2

    def get_attr(self, name: str) -> tuple[float, ...]:
        return ({"time_limit_s": 0.01, "control_period_s": 0.001}[name],) * self.num_envs

    def reset(self, seed):
        self.steps = 0
        return np.zeros((2, 3), np.float32), {}

    def step(self, actions):
        self.steps += 1
        no = np.zeros(2, dtype=bool)
        info = {"reward_task": np.zeros(2), "is_success": no, "failure": ["", ""],
                "sim_time_s": np.full(2, 1e-3 * self.steps)}
        return np.zeros((2, 3), np.float32), np.full(2, -0.5), no, no, info


class _Zero:
    def predict(self, obs, deterministic=True):
        return np.zeros((len(obs), 1), np.float32), None


def test_validation_cuts_off_an_episode_that_never_ends() -> None:
    """The shared validation loop (train.py, freepistonstart.bench) stops at the time limit plus 10 %
    and counts what has not ended as stalled, instead of hanging."""
    from freepistonstart.agents.training import evaluate
    venv = _NeverEnds()
    result = evaluate(_Zero(), venv, [0, 1, 2])
    assert venv.steps == 11      # 1.1 x 10 control periods, for the last batch too
    assert result["stalled_episodes"] == 3 and result["failures"] == {"stalled": 3}
    assert result["success_rate"] == 0.0 and result["median_start_s"] is None
    assert result["mean_shaped_return"] == pytest.approx(-0.5 * 11)


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory) -> Path:
    """One tiny training run through the command line (a subprocess: the real exit code)."""
    tmp = tmp_path_factory.mktemp("train")
    config = write_config(tmp, TINY)
    proc = subprocess.run([sys.executable, str(ROOT / "train.py"), "--config", str(config),
                           "--out", str(tmp / "runs"), "--run-name", "tiny"],
                          capture_output=True, text=True, timeout=300, cwd=tmp)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return tmp / "runs" / "tiny"


def test_tiny_run_writes_policy_config_record_logs(tiny_run: Path) -> None:
    for name in ("final_model.zip", "best_model.zip", "config.yaml", "record.json"):
        assert (tiny_run / name).is_file(), name
    assert list((tiny_run / "tb").rglob("events.out.tfevents.*")), "no TensorBoard log"
    assert list((tiny_run / "checkpoints").glob("ppo_*_steps.zip")), "no checkpoint"
    assert not vecnormalize_path(tiny_run / "final_model.zip").exists()  # normalize: false

    resolved = yaml.safe_load((tiny_run / "config.yaml").read_text())
    assert resolved["seed"] == 3 and resolved["env_kwargs"] == TINY["env_kwargs"]
    record = json.loads((tiny_run / "record.json").read_text())
    assert record["seed"] == 3 and record["config"] == resolved
    assert record["timesteps"] >= TINY["total_steps"]
    for package in ("stable_baselines3", "torch", "gymnasium", "numpy", "freepistonstart"):
        assert record["versions"][package] != "not installed"
    assert [h["step"] for h in record["eval_history"]] == [1024, 2048]
    final = record["final_validation"]
    assert final["n_episodes"] == 4 and final["seeds"] == [500, 503]
    assert 0.0 <= final["success_rate"] <= 1.0
    assert record["wall_s"]["total_process"] >= record["wall_s"]["learn"] > 0


def test_saved_policy_reloads_and_reproduces_the_recorded_validation(tiny_run: Path) -> None:
    """The loader evaluate.py uses, on the single env, gives the episodes train.py recorded
    from the batched env (same policy, same seeds, same outcome and time to the step)."""
    starter = PPOStarter(tiny_run / "final_model.zip")
    recorded = json.loads((tiny_run / "record.json").read_text())["final_validation_episodes"]
    for episode in recorded:
        got = run_episode(starter, episode["seed"])
        assert got == {k: episode[k] for k in ("success", "failure", "time_s")}, episode["seed"]


def test_same_seed_same_policy(tmp_path: Path, tiny_run: Path) -> None:
    """Reproducibility: the same config and seed give the same weights (CPU, 1 torch thread)."""
    config = write_config(tmp_path, {**TINY, "eval": {**TINY["eval"], "n_episodes": 1}})
    assert train.main(["--config", str(config), "--out", str(tmp_path), "--run-name", "again"]) == 0
    a = read_state_dict(tiny_run / "final_model.zip")
    b = read_state_dict(tmp_path / "again" / "final_model.zip")
    assert a.keys() == b.keys()
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)


def test_saved_policies_open_with_ppo_load(tiny_run: Path) -> None:
    """stable-baselines3's own format (the owner's PPO.load), which --model reads without its
    pickles (tests/test_policy_file_algorithms.py)."""
    from stable_baselines3 import PPO
    for name in ("final_model.zip", "best_model.zip"):
        model = PPO.load(tiny_run / name, device="cpu")
        assert model.observation_space.shape == (6,) and model.frame_stack == 1
        weights = read_state_dict(tiny_run / name)
        assert all(np.array_equal(v.numpy(), weights[k])
                   for k, v in model.policy.state_dict().items())


def test_frame_stack_trains_and_the_loader_stacks_as_training_did(tmp_path: Path) -> None:
    """frame_stack: 3 on the encoder-only observation: the policy sees 3 positions; train.py's
    batched validation and the single-env PPOStarter (which reads k from the zip) give the same
    episodes, to the step."""
    enc = {"observation": "encoder"}
    cfg = {**TINY, "total_steps": 1024, "frame_stack": 3,
           "env_kwargs": {**TINY["env_kwargs"], **enc},
           "eval": {**TINY["eval"], "env_kwargs": enc}}
    assert train.main(["--config", str(write_config(tmp_path, cfg)), "--out", str(tmp_path),
                       "--run-name", "stacked"]) == 0
    run = tmp_path / "stacked"
    starter = PPOStarter(run / "final_model.zip", observation_size=1)
    assert starter.frame_stack == 3 and starter.layers[0][0].shape[1] == 3
    recorded = json.loads((run / "record.json").read_text())["final_validation_episodes"]
    for episode in recorded:
        got = run_episode(starter, episode["seed"], **enc)
        assert got == {k: episode[k] for k in ("success", "failure", "time_s")}, episode["seed"]
    with pytest.raises(PolicyLoadError, match="3 stacked frames"):
        PPOStarter(run / "final_model.zip", observation_size=6)


def test_vecnormalize_statistics_are_saved_next_to_the_policy_and_used(tmp_path: Path) -> None:
    cfg = {**TINY, "total_steps": 1024, "normalize": {"norm_obs": True, "norm_reward": True},
           "eval": {**TINY["eval"], "n_episodes": 2}}
    assert train.main(["--config", str(write_config(tmp_path, cfg)), "--out", str(tmp_path),
                       "--run-name", "vn"]) == 0
    policy = tmp_path / "vn" / "final_model.zip"
    assert vecnormalize_path(policy).suffix == ".json" and vecnormalize_path(policy).is_file()
    assert not list((tmp_path / "vn").glob("*_vecnormalize.pkl"))
    starter = PPOStarter(policy)
    assert starter.normalizer is not None and starter.normalizer.norm_obs
    recorded = json.loads((tmp_path / "vn" / "record.json").read_text())["final_validation_episodes"]
    got = run_episode(starter, recorded[0]["seed"])
    assert got == {k: recorded[0][k] for k in ("success", "failure", "time_s")}


@pytest.mark.parametrize("change, message", [
    ({"learnig_rate": 1.0}, "unknown key 'learnig_rate'"),
    ({"ppo": {"n_stepz": 8}}, "unknown key 'ppo.n_stepz'"),
    ({"n_envs": "four"}, "'n_envs' must be int"),
    ({"ppo": {"learning_rate": "3e-4"}}, "write 3.0e-4"),
    ({"ppo": {"gamma": True}}, "'ppo.gamma' must be float"),
    ({"total_steps": 0}, "'total_steps' must be >= 1"),
    ({"env_kwargs": {"shaping": -1.0}}, "shaping"),
    ({"env_kwargs": {"shapng": 1.0}}, "unknown FreePistonStart argument"),
    ({"env_id": "NoSuchEnv-v0"}, "NoSuchEnv"),
    ({"vec_env": "threads"}, "'vec_env' must be one of"),
])
def test_bad_config_is_one_line_and_exit_code_2(tmp_path, capsys, change, message) -> None:
    cfg = {**TINY, **change}
    assert train.main(["--config", str(write_config(tmp_path, cfg)), "--out",
                       str(tmp_path / "runs")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert message in err
    assert not (tmp_path / "runs").exists()      # nothing written for a rejected config


def test_missing_config_file_exits_2_from_the_command_line(tmp_path: Path) -> None:
    proc = subprocess.run([sys.executable, str(ROOT / "train.py"), "--config",
                           str(tmp_path / "nope.yaml")], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        f"train.py: error: config file not found: {tmp_path / 'nope.yaml'}"]


def test_default_config_is_valid_and_trains_on_the_nominal_task() -> None:
    cfg = train.load_config(train.DEFAULT_CONFIG, {})
    assert cfg["env_id"] == cfg["eval"]["env_id"] == "FreePistonStart-v0"
    assert cfg["eval"]["env_kwargs"] == {}          # validated on the unshaped nominal task
    assert cfg["env_kwargs"]["shaping"] > 0
    # Validation seeds are disjoint from the training envs' seeds (seed .. seed + n_envs - 1).
    assert cfg["eval"]["seed_start"] >= cfg["seed"] + cfg["n_envs"]


@pytest.mark.parametrize("path", sorted((ROOT / "configs" / "train").glob("*.yaml")),
                         ids=lambda p: p.name)
def test_every_shipped_training_config_is_valid(path: Path) -> None:
    cfg = train.load_config(path, {})
    assert cfg["eval"]["seed_start"] >= cfg["seed"] + cfg["n_envs"]


def test_wide_config_changes_only_the_layout_and_update_size() -> None:
    """configs/train/ppo_wide.yaml is the default with the same rollout size (n_envs x n_steps),
    a larger minibatch, the learning rate scaled with it and more epochs: nothing else may drift."""
    default = train.load_config(train.DEFAULT_CONFIG, {})
    wide = train.load_config(ROOT / "configs" / "train" / "ppo_wide.yaml", {})
    assert wide["n_envs"] * wide["ppo"]["n_steps"] == default["n_envs"] * default["ppo"]["n_steps"]
    scale = wide["ppo"]["batch_size"] / default["ppo"]["batch_size"]
    assert wide["ppo"]["learning_rate"] == pytest.approx(scale * default["ppo"]["learning_rate"])
    changed = {"n_envs", "ppo.n_steps", "ppo.batch_size", "ppo.learning_rate", "ppo.n_epochs"}
    flat = lambda c: {**{k: v for k, v in c.items() if k != "ppo"},
                      **{f"ppo.{k}": v for k, v in c["ppo"].items()}}
    a, b = flat(default), flat(wide)
    assert a.keys() == b.keys()
    assert {k for k in a if a[k] != b[k]} == changed


def test_rl_zoo_config_has_the_same_hyperparameters() -> None:
    zoo = yaml.load((ROOT / "configs" / "rl_zoo" / "ppo.yml").read_text(),
                    Loader=yaml.UnsafeLoader)["FreePistonStart-v0"]
    cfg = train.load_config(train.DEFAULT_CONFIG, {})
    assert zoo["env_kwargs"] == cfg["env_kwargs"]
    assert zoo["n_envs"] == cfg["n_envs"] and zoo["n_timesteps"] == cfg["total_steps"]
    for key, value in cfg["ppo"].items():
        if key == "learning_rate":
            prefix, _, number = str(zoo[key]).rpartition("_")   # "lin_3e-4" or a float
            assert prefix == ("lin" if cfg["lr_schedule"] == "linear" else "")
            assert float(number) == value
        elif key == "policy_kwargs":
            assert eval(zoo[key]) == value           # the Zoo writes it as a Python expression
        else:
            assert zoo[key] == value, key


def test_shipped_encoder_policy_comes_from_its_config() -> None:
    """agents/policies/ppo_encoder_stacked.zip (evaluate.py's ppo_encoder): a train.py run of
    configs/train/ppo_encoder_stacked.yaml that validated at >= 95 %."""
    from freepistonstart.agents.catalogue import ENCODER_POLICY
    record = json.loads(ENCODER_POLICY.with_suffix(".json").read_text())
    cfg = train.load_config(ROOT / "configs" / "train" / "ppo_encoder_stacked.yaml", {})
    for key in ("env_id", "env_kwargs", "n_envs", "vec_env", "total_steps", "seed", "ppo", "eval",
                "normalize", "lr_schedule", "frame_stack"):
        assert record["config"][key] == cfg[key], key
    assert record["final_validation"]["success_rate"] >= 0.95
    assert PPOStarter(ENCODER_POLICY, observation_size=1).frame_stack == cfg["frame_stack"]


def test_shipped_policy_comes_from_the_default_config_and_starts_the_engine() -> None:
    """agents/policies/ppo_default.zip: its record is a train.py run of the shipped default
    config (only the run bookkeeping differs), and it starts the nominal plant, deterministically."""
    from freepistonstart.agents.ppo import DEFAULT_POLICY
    record = json.loads(DEFAULT_POLICY.with_suffix(".json").read_text())
    cfg = train.load_config(train.DEFAULT_CONFIG, {})
    for key in ("env_id", "env_kwargs", "n_envs", "vec_env", "total_steps", "seed", "ppo", "eval",
                "normalize", "lr_schedule"):
        assert record["config"][key] == cfg[key], key
    assert record["final_validation"]["success_rate"] >= 0.95
    env = gym.make("FreePistonStart-v0")
    for seed in (0, 1, 2):
        runs = []
        for _ in range(2):
            info = play_episode(env, PPOStarter(DEFAULT_POLICY), seed)
            runs.append((info["is_success"], info["sim_time_s"]))
        assert runs[0][0], f"the shipped policy did not start seed {seed}"
        assert runs[0] == runs[1]


def test_dagger_run_is_reproducible_and_loads_as_a_starter(tmp_path: Path) -> None:
    """algo: dagger writes the same files as a PPO run; the same seed gives the same weights;
    the student loads as a starter with its frame stack, and its first round (beta = 1) was
    trained on the expert's own episodes (as many samples as the expert's episodes had steps)."""
    config = write_config(tmp_path, TINY_DAGGER)
    runs = []
    for name in ("a", "b"):
        cfg = train.load_config(config, {})
        train.train_run(cfg, tmp_path / name, name, 0.0)
        runs.append(tmp_path / name)
    for run in runs:
        assert {p.name for p in run.iterdir()} >= {"final_model.zip", "best_model.zip",
                                                   "config.yaml", "record.json"}
    a, b = (read_state_dict(r / "final_model.zip") for r in runs)
    assert a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)
    record = json.loads((runs[0] / "record.json").read_text())
    assert record["algo"] == "DAgger" and [r["beta"] for r in record["rounds"]] == [1.0, 0.5]
    from freepistonstart.agents.catalogue import DriveSettings, make_starter
    env = gym.make("FreePistonStart-v0", time_limit_s=0.3)
    expert = make_starter("energy_shaping", env.unwrapped.base_config, DriveSettings())
    steps = 0
    for seed in (2_000_000 + 100_000 * 5, 2_000_000 + 100_000 * 5 + 1):   # round 0's seeds
        obs, info = env.reset(seed=seed)
        expert.reset()
        while True:
            obs, _, te, tr, info = env.step(expert.act(obs, info))
            steps += 1
            if te or tr:
                break
    assert record["rounds"][0]["samples"] == steps
    starter = PPOStarter(runs[0] / "final_model.zip")
    assert starter.frame_stack == 2
    assert run_episode(starter, 1, time_limit_s=0.3)["time_s"] > 0.0


@pytest.mark.parametrize("change, message", [
    ({"algo": "sac"}, "'algo' must be one of ppo, dagger"),
    ({"dagger": {"expert_view": "oracle"}}, "'dagger.expert_view' must be same or full_state"),
    ({"dagger": {"round": 3}}, "unknown key 'dagger.round'"),
    ({"dagger": {"rounds": 0}}, "'dagger.rounds' must be >= 1, got 0"),
    ({"dagger": {"beta0": 1.5}}, "'dagger.beta0' must be in [0.0, 1.0], got 1.5"),
])
def test_bad_dagger_config_names_the_field(tmp_path: Path, change, message) -> None:
    cfg = {**TINY_DAGGER, **change}
    with pytest.raises(train.ConfigError, match=re.escape(message)):
        train.load_config(write_config(tmp_path, cfg), {})


@pytest.mark.parametrize("name, config", [("learned_robust",
                                           "dagger_turning_points_direction.yaml"),
                                          ("learned_rig", "dagger_rig_annealed.yaml")])
def test_shipped_learned_starters_come_from_their_configs(name: str, config: str) -> None:
    """agents/policies/learned_robust.zip and learned_rig.zip: train.py runs (seed 0, chosen
    before any evaluation) of their configs, kept at a validation of >= 95 %, with the record's
    weights' frame stack."""
    from freepistonstart.agents.catalogue import LEARNED, make_starter
    path = LEARNED[name][1]
    record = json.loads(path.with_suffix(".json").read_text())
    cfg = train.load_config(ROOT / "configs" / "train" / config, {})
    for key in ("algo", "env_id", "env_kwargs", "seed", "dagger", "ppo", "eval", "frame_stack"):
        assert record["config"][key] == cfg[key], key
    assert record["seed"] == 0
    assert record["final_validation"]["success_rate"] >= 0.95
    assert make_starter(name, None, None).frame_stack == cfg["frame_stack"]


@pytest.mark.parametrize("name", ["../victim", "/tmp/abs", "a/b", "..", ".", "", "a\\b"])
def test_a_run_name_that_is_not_one_plain_folder_name_is_refused(name, tmp_path, capsys):
    """A run name like ../victim put (and with --overwrite deleted) a folder outside --out."""
    victim = tmp_path / "victim"
    victim.mkdir()
    (victim / "keep.txt").write_text("mine")
    out = tmp_path / "out"
    code = train.main(["--config", str(write_config(tmp_path, TINY)), "--out", str(out),
                       "--run-name", name,
                       "--seeds", "0", "--workers", "1", "--overwrite"])
    assert code == 2
    assert "--run-name must be one plain folder name" in capsys.readouterr().err
    assert (victim / "keep.txt").read_text() == "mine" and not out.exists()


def test_overwrite_deletes_only_a_real_folder_inside_out(tmp_path):
    from freepistonstart.sweep import SweepUsageError, prepare_folder
    out = tmp_path / "out"
    out.mkdir()
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (elsewhere / "keep.txt").write_text("mine")
    link = out / "run"
    link.symlink_to(elsewhere)
    with pytest.raises(SweepUsageError, match="nothing deleted"):
        prepare_folder(link, True, out)
    assert (elsewhere / "keep.txt").read_text() == "mine"
