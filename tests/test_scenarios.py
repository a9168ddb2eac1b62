"""lg_env/scenarios.py: one home for every scenario, seeds that never move, a held-out test."""

from __future__ import annotations

import json
import sys
from dataclasses import replace
from pathlib import Path
from types import MappingProxyType

import gymnasium as gym
import numpy as np
import pytest

import lg_env
from lg_env import scenarios
from lg_env.scenarios import (DEFAULT_RANDOMIZATION, GENERALIZATION_RANGES, SCENARIOS, Scenario,
                              episode_seeds)

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
import evaluate  # noqa: E402
import train  # noqa: E402
from freepistonstart.agents import training  # noqa: E402


def test_published_scenarios_keep_their_seed_indices_and_seeds():
    assert {n: SCENARIOS[n].seed_index for n in ("nominal", "randomized", "square_wave",
                                                 "bus_60v")} == {
        "nominal": 0, "randomized": 1, "square_wave": 2, "bus_60v": 3}
    # the seeds behind the leaderboard (docs/results/evaluate.json, --seed 0, 100 episodes)
    published = json.loads((ROOT / "docs" / "results" / "evaluate.json").read_text())["seeds"]
    for name, seeds in published.items():
        assert episode_seeds(0, name, len(seeds)) == seeds == evaluate.episode_seeds(0, name, 100)


def test_adding_a_scenario_changes_no_other_scenarios_seeds(monkeypatch):
    before = {n: episode_seeds(3, n, 20) for n in SCENARIOS}
    new = Scenario("heavy", 1 + max(s.seed_index for s in SCENARIOS.values()),
                   "FreePistonStart-v0", "a heavier translator",
                   {"plant": {"translator_mass": 6.0}})
    # inserted first: a position-derived index would shift every other scenario
    monkeypatch.setattr(scenarios, "SCENARIOS", MappingProxyType({"heavy": new, **SCENARIOS}))
    after = {n: episode_seeds(3, n, 20) for n in before}
    assert after == before
    assert set(episode_seeds(3, "heavy", 20)).isdisjoint(set().union(*before.values()))
    assert evaluate.episode_seeds(3, "nominal", 20) == before["nominal"]
    # removing one changes nothing either
    monkeypatch.setattr(scenarios, "SCENARIOS", MappingProxyType(
        {n: s for n, s in SCENARIOS.items() if n != "randomized"}))
    assert {n: episode_seeds(3, n, 20) for n in before if n != "randomized"} == {
        n: v for n, v in before.items() if n != "randomized"}


def test_names_indices_and_ids_are_unique_and_a_duplicate_is_refused(monkeypatch):
    for what in ("name", "seed_index", "env_id"):
        values = [getattr(s, what) for s in SCENARIOS.values()]
        assert len(set(values)) == len(values), what
    dup = replace(SCENARIOS["rig"], name="rig2", env_id="FreePistonStartRig2-v0")
    monkeypatch.setattr(scenarios, "_ALL", (*scenarios._ALL, dup))
    with pytest.raises(ValueError, match="seed_index used twice"):
        scenarios._check_unique()


def test_registration_and_evaluate_read_the_scenarios():
    # every scenario's id, then the training variants (ids to train on, with no scenario)
    assert lg_env.ENV_IDS == {**scenarios.env_ids(), **lg_env.envs.training_env_ids()}
    assert not set(lg_env.envs.TRAINING_VARIANTS) & set(scenarios.env_ids())
    for name, sc in SCENARIOS.items():
        assert evaluate.SCENARIOS[name] == (sc.env_id, sc.description)
        assert gym.spec(sc.env_id).kwargs == scenarios.env_ids()[sc.env_id]
        env = gym.make(sc.env_id)
        u = env.unwrapped
        assert (dict(u.randomize) or None) == sc.randomization
        assert u.sensing == sc.sensing
    with pytest.raises(ValueError, match="unknown scenario 'nope'"):
        scenarios.get("nope")


def test_generalization_is_wider_than_training_and_varies_what_training_never_does():
    for name, (lo, hi) in DEFAULT_RANDOMIZATION.items():
        glo, ghi = GENERALIZATION_RANGES[name]
        assert glo < lo and hi < ghi, name
    never = set(GENERALIZATION_RANGES) - set(DEFAULT_RANDOMIZATION)
    assert {"clearance_length", "exhaust_port_from_bdc", "polytropic_index", "phase_resistance",
            "phase_inductance", "current_loop_time_constant"} <= never
    # inside the plant config's valid ranges, and every draw gives a finite first step
    env = gym.make("FreePistonStartGeneralization-v0")
    ranges = env.unwrapped.base_config.ranges()
    for name, (lo, hi) in GENERALIZATION_RANGES.items():
        assert ranges[name][0] <= lo < hi <= ranges[name][1], name
    for seed in episode_seeds(0, "generalization", 20):
        obs, _ = env.reset(seed=seed)
        obs, *_ = env.step(np.array([1.0], np.float32))
        assert np.isfinite(obs).all()


@pytest.mark.parametrize("name, env_id", [
    ("generalization", "FreePistonStartGeneralization-v0"),
    ("generalization_rig", "FreePistonStartGeneralizationRig-v0")])
def test_train_refuses_the_held_out_scenario(tmp_path, name, env_id):
    assert scenarios.held_out_ids() == {"FreePistonStartGeneralization-v0",
                                        "FreePistonStartGeneralizationRig-v0"}
    base = (ROOT / "configs" / "train" / "ppo.yaml").read_text()
    for text in (base.replace("env_id: FreePistonStart-v0\n", f"env_id: {env_id}\n", 1),
                 base.replace("  env_id: FreePistonStart-v0   #", f"  env_id: {env_id}   #", 1)):
        assert text != base
        path = tmp_path / "held_out.yaml"
        path.write_text(text)
        with pytest.raises(train.ConfigError, match=f"held-out scenario '{name}'"):
            train.load_config(path, {})
    cfg = train.load_config(ROOT / "configs" / "train" / "ppo.yaml", {})
    cfg["env_kwargs"] = {"randomize": {k: list(v) for k, v in GENERALIZATION_RANGES.items()}}
    with pytest.raises(train.ConfigError, match="held-out"):
        training.check_not_held_out(cfg)


def test_evaluate_records_each_scenarios_own_plant(tmp_path):
    out = tmp_path / "r.json"
    assert evaluate.main(["--agents", "bang_bang_400n", "--scenarios", "nominal", "bus_60v",
                          "--episodes", "1", "--no-plots", "--json", str(out)]) == 0
    record = json.loads(out.read_text())["scenarios"]
    assert record["nominal"]["plant"]["bus_voltage"]["value"] == 150.0
    assert record["bus_60v"]["plant"]["bus_voltage"]["value"] == 60.0
    assert record["bus_60v"]["seed_index"] == 3 and record["nominal"]["randomization"] is None
    assert record["bus_60v"]["sensing"] == scenarios.IDEAL_SENSING
