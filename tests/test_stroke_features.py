"""A student on energy shaping's stroke predictions (agents/stroke_features.py): the predictions'
physics, and that the policy file train.py writes acts as the trained student did."""

from __future__ import annotations

import re
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch
import yaml

import lg_env  # noqa: F401

pytest.importorskip("stable_baselines3")

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import train  # noqa: E402
from freepistonstart.agents.catalogue import DriveSettings, make_model_starter, make_starter  # noqa: E402
from freepistonstart.agents.energy_shaping import EnergyShapingStarter  # noqa: E402
from freepistonstart.agents.imitation import StudentStarter  # noqa: E402
from freepistonstart.agents.policy_file import PolicyLoadError, read_policy, read_state_dict  # noqa: E402
from freepistonstart.agents.stroke_features import (StrokeFeatures, turning_point_direction_features,  # noqa: E402
                                    turning_point_features)
from tiny_configs import TINY_DAGGER  # noqa: E402

TINY_FEATURES = {**TINY_DAGGER, "dagger": {**TINY_DAGGER["dagger"],
                                           "student_features": "turning_points"}}


def test_more_current_along_the_motion_turns_the_stroke_later() -> None:
    """The fitted model's turning points are ordered: full current against the motion <= coasting
    <= full current along it, at every step of an energy-shaping start on a random plant; and
    the features are those distances past the aim in 10 mm units."""
    env = gym.make("FreePistonStartRandomized-v0")
    es = EnergyShapingStarter(env.unwrapped.base_config)
    obs, info = env.reset(seed=4)
    es.reset()
    checked = 0
    for _ in range(300):
        action = es.act(obs, info)
        coast, push, brake = es.predicted_turning_points(obs)
        if abs(obs[1]) > 0.05:            # moving: a stroke to predict
            assert brake <= coast + 1e-9 and coast <= push + 1e-9, (brake, coast, push)
            f = turning_point_features(es, obs)
            assert np.allclose(f[:3], (np.array([coast, push, brake]) - es.aim_point_m) / 1e-2,
                               atol=1e-5)
            checked += 1
        obs, _, te, tr, info = env.step(action)
        if te or tr:
            break
    assert checked > 50


@pytest.mark.parametrize("commutation", ["six_step", "square_wave"])
def test_the_direction_feature_is_the_first_push_then_the_motion(commutation: str) -> None:
    """turning_points_direction's fifth input: at rest the observer's planned first push (the
    direction energy shaping then drives: farther on six-step plants, nearer with square-wave
    commutation), then the sign of the velocity; the first four as turning_points'."""
    env = gym.make("FreePistonStart-v0", commutation=commutation)
    u = env.unwrapped
    source = StrokeFeatures.for_plant("turning_points_direction", u.base_config, u.commutation,
                                      u.control_period_s, u.tdc_window_mm)
    es = EnergyShapingStarter(u.base_config, commutation=commutation)
    obs, info = env.reset(seed=3)
    assert abs(info["position_mm"]) > 5.0        # an off-centre rest, where the plan decides
    source.reset()
    es.reset()
    first = source(obs, info)
    push = float(es.act(obs, info)[0])
    nearer = np.sign(push) == np.sign(obs[0])
    assert first[4] == np.sign(push) and nearer == (commutation == "square_wave")
    moving = 0
    for _ in range(200):
        obs, _, te, tr, info = env.step(es.act(obs, info))
        if te or tr:
            break
        f = source(obs, info)
        assert np.array_equal(f[:4], turning_point_features(source.observer, obs))
        if obs[1] != 0.0:
            assert f[4] == np.sign(obs[1])
            moving += 1
    assert moving > 50                           # (a start takes 70-100 periods)
    assert turning_point_direction_features is source.function


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("tp")
    config = tmp / "tiny_tp.yaml"
    config.write_text(yaml.safe_dump(TINY_FEATURES))
    train.train_run(train.load_config(config, {}), tmp / "run", "run", 0.0)
    return tmp / "run" / "final_model.zip"


def test_the_policy_file_acts_as_the_trained_student(tiny_run: Path) -> None:
    """The file records its features; loaded for a plant (numpy actor, its own observer) it gives
    the actions of the student as DAgger validated it (torch, the same kind of observer)."""
    policy = read_policy(tiny_run)
    assert (policy.features, policy.n_features, policy.frame_stack) == ("turning_points", 4, 2)
    assert policy.input_size == 6 * 2 + 4
    env = gym.make("FreePistonStart-v0", time_limit_s=0.3)
    u = env.unwrapped
    loaded = make_model_starter(tiny_run, u.base_config, DriveSettings())
    from stable_baselines3.common.policies import ActorCriticPolicy
    policy_net = ActorCriticPolicy(gym.spaces.Box(-np.inf, np.inf, (16,), np.float32),
                                   env.action_space, lambda _: 1e-3, net_arch=[16, 16])
    policy_net.load_state_dict({k: torch.as_tensor(v)
                                for k, v in read_state_dict(tiny_run).items()})
    student = StudentStarter(policy_net, 6, 2, StrokeFeatures.for_plant(
        "turning_points", u.base_config, u.commutation, u.control_period_s, u.tdc_window_mm))
    driver = EnergyShapingStarter(u.base_config)   # moves the plant (the tiny student barely)
    obs, info = env.reset(seed=11)
    for starter in (loaded, student, driver):
        starter.reset()
    actions = []
    with torch.no_grad():
        for _ in range(150):
            a, b = loaded.act(obs, info), student.act(obs, info)
            assert abs(float(a[0]) - float(b[0])) < 1e-5
            actions.append(float(a[0]))
            obs, _, te, tr, info = env.step(driver.act(obs, info))
            if te or tr:
                break
    assert len(set(np.round(actions, 5))) > 20     # the inputs moved: not a trivial comparison


def test_a_student_without_its_observer_says_how_to_build_one(tiny_run: Path) -> None:
    unbound = make_model_starter(tiny_run)
    obs, _ = gym.make("FreePistonStart-v0").reset(seed=0)
    with pytest.raises(RuntimeError, match=re.escape("make_starter(name, config, drive)")):
        unbound.act(obs)
    bound = unbound.for_plant(gym.make("FreePistonStart-v0").unwrapped.base_config,
                              DriveSettings())
    assert bound is not unbound and -1.0 <= float(bound.act(obs)[0]) <= 1.0


def test_a_policy_file_with_unknown_features_is_refused(tiny_run: Path, tmp_path: Path) -> None:
    import json
    import zipfile
    bad = tmp_path / "bad.zip"
    with zipfile.ZipFile(tiny_run) as z, zipfile.ZipFile(bad, "w") as out:
        for item in z.infolist():
            content = z.read(item)
            if item.filename == "data":
                data = json.loads(content)
                data["student_features"] = "crystal_ball"
                content = json.dumps(data).encode()
            out.writestr(item, content)
    with pytest.raises(PolicyLoadError, match="unknown student features 'crystal_ball'"):
        read_policy(bad)


@pytest.mark.parametrize("change, message", [
    ({"student_features": "crystal_ball"}, "'dagger.student_features' must be one of "
                                           "turning_points, turning_points_direction, got "
                                           "'crystal_ball'"),
    ({"student_features": "turning_points", "expert_view": "full_state"},
     "'dagger.student_features' needs 'dagger.expert_view: same'"),
])
def test_bad_student_features_name_the_field(tmp_path: Path, change, message) -> None:
    cfg = {**TINY_DAGGER, "dagger": {**TINY_DAGGER["dagger"], **change}}
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(cfg))
    with pytest.raises(train.ConfigError, match=re.escape(message)):
        train.load_config(path, {})


def test_the_catalogue_binds_a_featured_policy_only_with_a_plant(tiny_run: Path,
                                                                  monkeypatch) -> None:
    """make_starter(name, None, None) loads (a bad file fails early); with the plant it is
    ready to act."""
    from freepistonstart.agents import catalogue
    monkeypatch.setitem(catalogue.LEARNED, "tiny_tp", ("a test policy", tiny_run, "full"))
    assert make_starter("tiny_tp", None, None).feature_source is None
    config = gym.make("FreePistonStart-v0").unwrapped.base_config
    assert make_starter("tiny_tp", config, DriveSettings()).feature_source is not None


def test_evaluate_runs_a_featured_policy_file(tiny_run: Path, tmp_path: Path) -> None:
    """evaluate.py --model binds the policy to each scenario's plant (the observer is built
    there), as it does the shipped learned_robust."""
    import json

    import evaluate
    out = tmp_path / "r.json"
    assert evaluate.main(["--agents", "energy_shaping", "--model", str(tiny_run), "--scenarios",
                          "nominal", "square_wave", "--episodes", "1", "--no-plots",
                          "--workers", "1", "--json", str(out)]) == 0
    rows = json.loads(out.read_text())["results"]
    assert {(r["agent"], r["scenario"]) for r in rows} >= {("model:run/final_model", "nominal"),
                                                          ("model:run/final_model", "square_wave")}
