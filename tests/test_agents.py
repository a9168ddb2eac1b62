"""Starters: the shared interface, deterministic starts, the agents' physics and their inputs."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import lg_env  # noqa: F401  (registers the environments)
from freepistonstart.agents.bang_bang import BangBangStarter
from freepistonstart.agents.base import ObservationDecoder, Starter
from freepistonstart.agents.catalogue import HAND_DESIGNED, DriveSettings, make_starter
from freepistonstart.agents.energy_shaping import EnergyShapingStarter
from freepistonstart.agents.ppo import PolicyLoadError, PPOStarter
from freepistonstart.agents.stroke_model import StrokeModel
from lg_env.config import load_plant_config
from lg_env.plant import layout
from lg_env.plant.model import Plant

SEEDS = (0, 1, 2)


def rollout(env: gym.Env, agent, seed: int, max_steps: int = 2500):
    """(info at the end, actions, observations) of one episode."""
    obs, info = env.reset(seed=seed)
    agent.reset()
    actions, observations = [], [obs]
    for _ in range(max_steps):
        a = agent.act(obs, info)
        actions.append(a)
        obs, _, terminated, truncated, info = env.step(a)
        observations.append(obs)
        if terminated or truncated:
            break
    return info, np.array(actions), np.array(observations)


@pytest.fixture(scope="module")
def nominal():
    return load_plant_config()


@pytest.fixture(scope="module")
def tiny_ppo(tmp_path_factory):
    """An untrained PPO policy saved like train.py does (a file to load, not a good starter)."""
    from stable_baselines3 import PPO
    path = tmp_path_factory.mktemp("policy") / "tiny.zip"
    PPO("MlpPolicy", gym.make("FreePistonStart-v0"), n_steps=64, batch_size=64, seed=0,
        device="cpu", policy_kwargs={"net_arch": [16, 16]}).save(path)
    return path


# --- interface -----------------------------------------------------------------------------------
@pytest.mark.parametrize("name", list(HAND_DESIGNED))
def test_hand_designed_starters_follow_the_interface(name, nominal):
    env = gym.make("FreePistonStart-v0", time_limit_s=0.3)
    agent = make_starter(name, nominal, DriveSettings())
    assert isinstance(agent, Starter) and agent.name == name
    _, actions, _ = rollout(env, agent, seed=0)
    assert actions.dtype == np.float32 and actions.shape[1:] == (1,)
    assert all(env.action_space.contains(a) for a in actions)


def test_ppo_starter_follows_the_interface_and_matches_predict(tiny_ppo):
    """A zip saved by stable-baselines3 itself (pickles inside, not decoded by the starter) acts
    as SB3's own loading of it does (trusted here: this test wrote it)."""
    from stable_baselines3 import PPO
    agent = PPOStarter(tiny_ppo)
    assert isinstance(agent, Starter)
    reference = PPO.load(tiny_ppo, device="cpu")
    env = gym.make("FreePistonStart-v0", time_limit_s=0.05)
    _, actions, observations = rollout(env, agent, seed=0)
    assert all(env.action_space.contains(a) for a in actions)
    for obs, a in zip(observations, actions):
        ref, _ = reference.predict(obs, deterministic=True)
        assert np.allclose(a, np.clip(ref, -1, 1), atol=1e-5)


def test_ppo_starter_errors_name_the_file(tmp_path):
    with pytest.raises(PolicyLoadError, match="not found"):
        PPOStarter(tmp_path / "missing.zip")
    bad = tmp_path / "corrupt.zip"
    bad.write_bytes(b"not a zip file")
    with pytest.raises(PolicyLoadError, match="corrupt.zip"):
        PPOStarter(bad)


def test_ppo_starter_rejects_a_policy_for_another_observation(tmp_path):
    from stable_baselines3 import PPO
    path = tmp_path / "encoder.zip"
    PPO("MlpPolicy", gym.make("FreePistonStart-v0", observation="encoder"), n_steps=64,
        batch_size=64, device="cpu").save(path)
    with pytest.raises(PolicyLoadError, match="shape"):
        PPOStarter(path)


def test_decoder_matches_the_environment_info(nominal):
    """The starters' reading of the observation agrees with the env's own report (SI vs mm/bar)."""
    env = gym.make("FreePistonStart-v0")
    decode = ObservationDecoder(nominal)
    obs, info = env.reset(seed=3)
    for k in range(120):
        obs, _, _, _, info = env.step(np.array([1.0 if (k // 15) % 2 else -1.0], np.float32))
        r = decode(obs)
        assert r.x_m * 1e3 == pytest.approx(info["position_mm"], abs=1e-4)
        assert r.v_m_s == pytest.approx(info["velocity_m_s"], abs=1e-5)
        assert r.current_a == pytest.approx(info["current_a"], abs=1e-4)
        assert r.p1_pa * 1e-5 == pytest.approx(info["pressure_bar"][0], rel=1e-5)
        assert r.p2_pa * 1e-5 == pytest.approx(info["pressure_bar"][1], rel=1e-5)
        assert r.last_turning_point_m * 1e3 == pytest.approx(info["last_turning_point_mm"], abs=1e-4)


def test_hand_designed_starters_refuse_the_encoder_observation(nominal):
    env = gym.make("FreePistonStart-v0", observation="encoder")
    obs, _ = env.reset(seed=0)
    for agent in (EnergyShapingStarter(nominal), BangBangStarter(nominal, force_n=350.0)):
        with pytest.raises(ValueError, match="full"):
            agent.act(obs)


def test_bad_starter_settings_raise_naming_the_field(nominal):
    with pytest.raises(ValueError, match="current limit"):
        BangBangStarter(nominal, current_a=50.0)
    with pytest.raises(ValueError, match="stop_rule"):
        BangBangStarter(nominal, force_n=300.0, stop_rule="sometimes")
    with pytest.raises(ValueError, match="exactly one"):
        BangBangStarter(nominal)
    with pytest.raises(ValueError, match="aim_fraction"):
        EnergyShapingStarter(nominal, aim_fraction=1.5)
    with pytest.raises(ValueError, match="commutation"):
        EnergyShapingStarter(nominal, commutation="trapezoidal")
    with pytest.raises(ValueError, match="first_push must be one of planned, farther, nearer"):
        EnergyShapingStarter(nominal, first_push="left")


def first_step_direction(env: gym.Env, agent, x0_mm: float) -> float:
    agent.reset()
    obs, info = env.reset(seed=0, options={"x0_mm": x0_mm})
    return float(np.sign(agent.act(obs, info)[0]))


@pytest.mark.parametrize("commutation, nearer", [("six_step", False), ("square_wave", True)])
def test_energy_shapings_planned_first_push_is_the_sooner_start_on_the_data_sheet(
        nominal, commutation, nearer):
    """The plan simulates both first pushes on the data-sheet plant; the chosen one starts that
    plant no later than the other (six-step: toward the farther head, square wave: the nearer)."""
    env = gym.make("FreePistonStart-v0", commutation=commutation)
    planned = EnergyShapingStarter(nominal, commutation=commutation)
    assert planned.nearer_first is nearer
    starters = {f: EnergyShapingStarter(nominal, commutation=commutation, first_push=f)
                for f in ("farther", "nearer")}
    for x0 in (10.0, -10.0):
        want = np.sign(x0) if nearer else -np.sign(x0)
        assert first_step_direction(env, planned, x0) == want
        assert first_step_direction(env, starters["farther"], x0) == -np.sign(x0)
        assert first_step_direction(env, starters["nearer"], x0) == np.sign(x0)
    times = {}
    for f, agent in starters.items():
        agent.reset()
        obs, info = env.reset(seed=0, options={"x0_mm": 10.0})
        while True:
            obs, _, terminated, truncated, info = env.step(agent.act(obs, info))
            if terminated or truncated:
                break
        assert info["is_success"]
        times[f] = info["sim_time_s"]
    chosen, other = ("nearer", "farther") if nearer else ("farther", "nearer")
    assert times[chosen] < times[other]
    # from the centre there is no nearer head: every rule pushes the same way
    assert len({first_step_direction(env, a, 0.2) for a in (planned, *starters.values())}) == 1


# --- behaviour -----------------------------------------------------------------------------------
# (bang_bang_400n_halve is not here: on the per-phase drive its halved 200 N cannot make up the
# amplitude lost at speed, 0/100 on the nominal plant; docs/guide/starters.md.)
@pytest.mark.parametrize("name", ["energy_shaping", "energy_shaping_encoder", "bang_bang_350n"])
def test_starter_starts_the_nominal_plant_deterministically(name, nominal):
    env = gym.make("FreePistonStart-v0")
    for seed in SEEDS:
        info1, actions1, _ = rollout(env, make_starter(name, nominal, DriveSettings()), seed)
        info2, actions2, _ = rollout(env, make_starter(name, nominal, DriveSettings()), seed)
        assert info1["is_success"], f"{name} did not start with seed {seed}: {info1['failure']}"
        assert np.array_equal(actions1, actions2)
        assert info1["sim_time_s"] == info2["sim_time_s"]


def test_encoder_starters_see_only_the_position(nominal):
    """The _encoder starters act on x alone: on the full observation and on the encoder-only one
    they give the same actions, to the bit (same seed)."""
    from freepistonstart.agents.catalogue import ENCODER_POLICY
    full, enc = gym.make("FreePistonStart-v0"), gym.make("FreePistonStart-v0", observation="encoder")
    assert ENCODER_POLICY.is_file()     # shipped with the package
    starters = [lambda: make_starter("energy_shaping_encoder", nominal, DriveSettings()),
                lambda: make_starter("ppo_encoder", None, None)]
    for make in starters:
        _, a_full, _ = rollout(full, make(), seed=4, max_steps=300)
        _, a_enc, _ = rollout(enc, make(), seed=4, max_steps=300)
        assert np.array_equal(a_full, a_enc)


def test_encoder_observer_tracks_the_plant(nominal):
    """The observer's reconstruction against the plant's own values (info), over a nominal start:
    velocity by a second-order difference, pressures from the trapped mass (blow-by ignored)."""
    env = gym.make("FreePistonStart-v0")
    agent = make_starter("energy_shaping_encoder", nominal, DriveSettings())
    obs, info = env.reset(seed=0)
    agent.reset()
    dv, dp, dtp = [], [], []
    while True:
        action = agent.act(obs, info)
        x, v, _, p1, p2, tp = agent.estimate
        assert x * 1e3 == pytest.approx(info["position_mm"], abs=1e-4)
        dv.append(abs(v - info["velocity_m_s"]))
        for p_est, p_true in zip((p1, p2), info["pressure_bar"]):
            if p_true > 1.02:      # closed and compressed
                dp.append(abs(p_est * 1e-5 - p_true) / p_true)
        if info["turning_points"] > 0 and tp != 0.0:
            dtp.append(abs(tp * 1e3 - info["last_turning_point_mm"]))
        obs, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            break
    assert info["is_success"]
    print(f"observer, seed 0: velocity error median {np.median(dv):.4f} m/s, max {max(dv):.3f}; "
          f"pressure error median {np.median(dp):.3f}, 95th pct {np.percentile(dp, 95):.3f}; "
          f"turning point error median {np.median(dtp):.4f} mm")
    # Measured (seeds 0-2): velocity error median 0.016-0.019 m/s, max 0.20-0.21 m/s (peak
    # 5.3 m/s); pressure error over the compressed samples median 4.2-4.3 %, 95th percentile
    # 19-22 % (blow-by, which the model leaves out); turning points median 0.005 mm. The bounds
    # below are about 1.5x those figures: a regression guard, not a tuned pass.
    assert np.median(dv) < 0.03 and max(dv) < 0.3
    assert np.median(dp) < 0.065 and np.percentile(dp, 95) < 0.33
    assert np.median(dtp) < 0.01


def test_energy_shaping_is_faster_than_the_papers_bang_bang(nominal):
    """Its reason to exist: fewer strokes to start than 350 N in the direction of motion."""
    env = gym.make("FreePistonStart-v0")
    es, _, _ = rollout(env, EnergyShapingStarter(nominal), seed=0)
    bb, _, _ = rollout(env, BangBangStarter(nominal, force_n=350.0), seed=0)
    assert es["is_success"] and bb["is_success"]
    assert es["turning_points"] < bb["turning_points"]
    assert es["sim_time_s"] < bb["sim_time_s"]


def test_energy_shaping_reads_the_plant_from_its_config():
    """A heavier, more frictional plant: the starter built from that plant's config still
    meters the strokes into the window (nothing about the paper plant is hard-coded)."""
    overrides = {"translator_mass": 6.5, "coulomb_friction": 220.0, "leak_area": 2.8}
    env = gym.make("FreePistonStart-v0", plant=overrides)
    agent = EnergyShapingStarter(load_plant_config(overrides=overrides))
    for seed in SEEDS:
        info, _, _ = rollout(env, agent, seed)
        assert info["is_success"], info["failure"]


def test_bang_bang_pushes_along_the_motion_and_backs_off_at_the_window(nominal):
    env = gym.make("FreePistonStart-v0")
    agent = BangBangStarter(nominal, current_a=34.0, stop_rule="halve")
    decode = ObservationDecoder(nominal)
    _, actions, observations = rollout(env, agent, seed=1)
    backed_off = 0
    for obs, a in zip(observations, actions):
        r = decode(obs)
        if r.v_m_s != 0.0:
            assert np.sign(a[0]) == np.sign(r.v_m_s)
        expected = 0.5 if abs(r.last_turning_point_m) >= 34.0e-3 else 1.0
        assert abs(a[0]) == pytest.approx(expected)
        backed_off += expected == 0.5
    assert backed_off > 0


def test_bang_bang_flips_once_when_the_translator_stops(nominal):
    """At v = 0 it pushes the other way and holds that direction (no chatter against stiction)."""
    agent = BangBangStarter(nominal, force_n=300.0)
    moving = np.array([0.0, 0.2, 0.0, 0.0, 0.0, 0.0], np.float32)   # v = +1 m/s
    stopped = np.zeros(6, np.float32)
    assert agent.act(moving)[0] > 0
    assert [agent.act(stopped)[0] < 0 for _ in range(3)] == [True, True, True]


@pytest.mark.parametrize("amplitude_mm", [22.0, 30.0, 34.0])
def test_stroke_model_predicts_the_leak_free_turning_point(amplitude_mm):
    """The starter's energy balance agrees with the simulator on a leak-free, unforced stroke:
    released from rest at +x, where does the translator turn on the other side?"""
    cfg = load_plant_config(overrides={"leak_area": 0.0})
    plant, model = Plant(cfg, drive="force"), StrokeModel(cfg)
    plant.reset(0.0)
    plant.S[layout.S_X] = amplitude_mm * 1e-3
    xp = cfg.si["exhaust_port_from_bdc"] - cfg.si["tdc_amplitude"]
    plant.S[layout.S_M1] = plant.P[layout.P_RHO_A] * plant.P[layout.P_AREA] * (
        cfg.si["tdc_amplitude"] + cfg.si["clearance_length"] - xp)   # ambient gas trapped at the port
    plant.S[layout.S_STUCK] = 0.0
    plant.S[layout.S_DIR] = -1.0
    p1 = plant.pressures_bar[0] * 1e5
    m1 = model.trapped_mass(plant.S[layout.S_X], +1, p1)
    m2 = model.trapped_mass(plant.S[layout.S_X], -1, 1.01325e5)
    predicted = model.turning_point(plant.S[layout.S_X], -1e-9, m1, m2, -1)
    while plant.turning_points_mm[2] == 0 and plant.time_s < 0.1:
        plant.step(0.0, 2e-4)
    assert plant.turning_points_mm[2] == 1
    assert predicted * 1e3 == pytest.approx(plant.turning_points_mm[1], abs=0.05)


@pytest.mark.parametrize("commutation", ["six_step", "square_wave"])
def test_stroke_model_force_constant_and_motor_work_match_the_drive(commutation, nominal):
    """k(x) equals the plant's commutated force constant; its integral is the motor work."""
    from lg_env.plant.commutation import force_constant
    from lg_env.plant.model import pack
    P = pack(nominal, "current", commutation)
    model = StrokeModel(nominal, commutation)
    xs = np.linspace(-0.038, 0.038, 3001)
    ks = np.array([model.force_constant(x) for x in xs])
    assert np.allclose(ks, [force_constant(x, P) for x in xs], rtol=1e-12)
    for a, b in ((-0.038, 0.038), (0.021, -0.004), (0.0, 0.0123)):
        grid = np.linspace(a, b, 20001)
        numeric = abs(np.trapezoid([model.force_constant(x) for x in grid], grid))
        assert model.motor_work_per_ampere(a, b) == pytest.approx(numeric, rel=1e-6)


def test_force_map_is_the_drive_force_at_speed_and_the_model_plans_with_it(nominal):
    """The stroke model's force map is the drive's mean force at constant speed (pushing at
    34 A and 5 m/s: under half the standstill force, braking: almost all of it); with it the
    model credits a fast push with less work than the ideal current source, a slow one with the
    same, and its planned current lands on the aim by its own balance (K(x*) = 0)."""
    from lg_env.paper.force_speed import force_at_speed, force_map
    fractions, speeds, ratio = force_map(nominal)
    ideal = StrokeModel(nominal)
    mapped = StrokeModel(nominal, force_map=(fractions, speeds, ratio))
    k_mean = nominal.si["force_constant"] * 3.0 / math.pi        # mean of cos over +-30 deg
    for frac, speed in ((1.0, 5.0), (-1.0, 5.0), (0.5, 4.0)):
        f = force_at_speed(nominal, speed, current_a=frac * 34.0)["mean_force_n"]
        eta = mapped.force_ratio(frac, speed)
        assert eta == pytest.approx(f / (frac * 34.0 * k_mean), rel=2e-3)
    assert mapped.force_ratio(1.0, 5.0) < 0.5 < 0.9 < mapped.force_ratio(-1.0, 5.0)
    m = ideal.rho_a * ideal.volume(ideal.x_port, +1)              # ambient gas at the port
    fast = (-0.02, 5.0, m, m, 0.03)                              # x0, v0, m1, m2, x
    slow = (-0.02, 0.3, m, m, -0.015)
    assert mapped.motor_work(*fast, 34.0) < 0.8 * ideal.motor_work(*fast, 34.0)
    assert mapped.motor_work(*slow, 34.0) == pytest.approx(ideal.motor_work(*slow, 34.0),
                                                           rel=1e-2)
    x0, v0, m1, m2 = -0.02, 3.0, m, m
    u = mapped.current_to_turn_at(x0, v0, m1, m2, 0.03475)
    assert 0.0 < u < 34.0 and u > ideal.current_to_turn_at(x0, v0, m1, m2, 0.03475)
    k_left = (mapped.kinetic_energy_left(x0, v0, m1, m2, 0.03475, 0.0)
              + mapped.motor_work(x0, v0, m1, m2, 0.03475, u))
    assert abs(k_left) < 0.02 * 0.5 * mapped.mass * v0 ** 2
    # The planner caches the current-independent parts of the balance: its current is the
    # fixed point iterated on the uncached motor_work, to the bit.
    k0 = mapped.kinetic_energy_left(x0, v0, m1, m2, 0.03475, 0.0)
    per_ampere = max(mapped.motor_work_per_ampere(x0, 0.03475), 1e-9)
    u_ref = -k0 / per_ampere
    for _ in range(3):
        uc = min(max(u_ref, -mapped.i_max), mapped.i_max)
        w = mapped.motor_work(x0, v0, m1, m2, 0.03475, uc) / uc
        u_ref = -k0 / max(w, 1e-3 * per_ampere)
    assert u == u_ref


def test_gas_spring_estimator_recovers_clearance_and_index_from_exact_compressions():
    """p V^k = const samples of two compressions (one per cylinder, different trapped masses):
    the fit returns the clearance and index they were made with; nominal values until then."""
    from freepistonstart.agents.identification import GasSpringEstimator
    x_tdc, c, k, pa = 0.0345, 0.0091, 1.31, 1.01325e5
    est = GasSpringEstimator(0.0068, 1.38, x_tdc, pa, (0.0034, 0.0136), (1.05, 1.67))
    assert est.estimate() == (0.0068, 1.38)
    for side, const in ((+1, 2.0e5), (-1, 3.1e5)):
        for x in np.linspace(0.012, 0.034, 9):
            p = const * ((x_tdc + c - 0.012) / (x_tdc + c - x)) ** k
            est.add(side * x, p, side, compressing=True)
        est.add(side * 0.034, 0.0, side, compressing=False)      # the turning point
    c_fit, k_fit = est.estimate()
    assert c_fit == pytest.approx(c, rel=1e-5) and k_fit == pytest.approx(k, rel=1e-6)


def test_the_compiled_sums_are_numpys():
    """The gas fit's compiled pairwise sum is numpy's summation, bit for bit, at every length
    (so the compiled fit keeps the numpy version's numbers); its residual and the mass
    estimator's 2 x 2 solve and condition number agree with numpy (the solve and the dots go
    through BLAS, which may order its sums otherwise on another machine: to rounding there)."""
    from freepistonstart.agents.identification import _condition_number, _pairwise_sum, _residual, _solve_2x2
    rng = np.random.default_rng(7)
    for n in list(range(1, 140)) + [255, 300, 1000]:
        a = rng.normal(size=n + 5) * 10.0 ** rng.uniform(-3, 3)
        assert _pairwise_sum(a, 5, n) == np.add.reduce(a[5:])
    x_tdc, c = 0.0345, 0.0081
    done = [(side, rng.uniform(0.012, 0.034, n), rng.normal(size=n))
            for side, n in ((1, 7), (-1, 23), (1, 40))]
    num = den = 0.0
    for side, xs, yc in done:                     # the numpy formulation of the residual
        z = np.log(x_tdc + c - side * xs)
        zc = z - z.mean()
        num, den = num + float(zc @ yc), den + float(zc @ zc)
    k = -num / den
    ssr = sum(float(((yc + k * (np.log(x_tdc + c - s * xs) - np.log(x_tdc + c - s * xs).mean()))
                     ** 2).sum()) for s, xs, yc in done)
    got = _residual(np.array([1.0, -1.0, 1.0]), np.cumsum([7, 23, 40]),
                    np.concatenate([d[1] for d in done]), np.concatenate([d[2] for d in done]),
                    x_tdc, c, 1.38)
    assert got == pytest.approx((ssr, k), rel=1e-12)
    for _ in range(200):
        a = rng.normal(size=(2, 2)) * 10.0 ** rng.uniform(-3, 3, size=(2, 2))
        ata, b = a.T @ a, rng.normal(size=2)
        assert _solve_2x2(*ata.ravel(), *b) == pytest.approx(np.linalg.solve(ata, b), rel=1e-9)
        # the closed form is good to about cond * 1e-16: plenty for the 1e12 threshold
        cond = np.linalg.cond(ata)
        assert _condition_number(ata[0, 0], ata[0, 1], ata[1, 1]) == pytest.approx(
            cond, rel=max(1e-9, 1e-14 * cond))
    assert _condition_number(1.0, 1.0, 1.0) == math.inf        # singular


def test_energy_shaping_identifies_a_larger_clearance_and_starts_the_plant(nominal):
    """A plant with 8.5 mm clearance instead of 6.8 (a lower compression ratio): the starter
    built from the nominal data moves its clearance from the data sheet's at least halfway to
    the true one (measured: 8.09-8.72 mm; the fitted values are effective ones, blow-by trades
    clearance against index) and starts every one of 10 resets; with the data-sheet gas
    springs it over-compresses some of them."""
    env = gym.make("FreePistonStart-v0", plant={"clearance_length": 8.5,
                                                 "polytropic_index": 1.38})
    agent = EnergyShapingStarter(nominal)
    blind = EnergyShapingStarter(nominal, identify_gas=False)
    starts = blind_starts = 0
    for seed in range(900000, 900010):
        info, _, _ = rollout(env, agent, seed=seed)
        starts += info["is_success"]
        assert abs(agent.model.clearance - 8.5e-3) < 0.5 * abs(6.8e-3 - 8.5e-3)
        blind_starts += rollout(env, blind, seed=seed)[0]["is_success"]
    assert starts == 10 and blind_starts < 10


def test_identification_finds_mass_and_friction_of_an_off_nominal_plant(nominal):
    """The starter built from the nominal data (4.5 kg, 159 N) identifies a 6 kg, 100 N plant
    from its first stroke, and starts it (without identification it over-compresses)."""
    plant = {"translator_mass": 6.0, "coulomb_friction": 100.0}
    env = gym.make("FreePistonStart-v0", plant=plant)
    agent = EnergyShapingStarter(nominal)
    info, _, _ = rollout(env, agent, seed=0)
    assert info["is_success"], info["failure"]
    mass, friction = agent.estimator.estimate()
    assert mass == pytest.approx(6.0, rel=0.05)
    assert friction == pytest.approx(100.0, abs=15.0)
    blind, _, _ = rollout(env, EnergyShapingStarter(nominal, identify=False), seed=0)
    assert not blind["is_success"]


def test_280n_starts_from_an_ideal_force_source_but_not_through_the_drive(nominal):
    """The paper's weakest Fig. 13 force: as an ideal force source (the paper's simulation) it
    starts the engine (~0.71 s); as 11.6 A through six-step commutation it cannot, because the
    commutated force ripples between 0.866 and 1 of its peak (mean 0.955) and lags at reversals.
    docs/guide/starters.md reports this; evaluate.py's table shows the drive case."""
    outcomes = {}
    for drive in ("force", "current"):
        env = gym.make("FreePistonStart-v0", drive=drive)
        agent = BangBangStarter(nominal, force_n=280.0, stop_rule="none")
        info, _, _ = rollout(env, agent, seed=0)
        outcomes[drive] = (info["is_success"], info["sim_time_s"])
    assert outcomes["force"][0] and 0.5 < outcomes["force"][1] < 1.0
    assert not outcomes["current"][0] and outcomes["current"][1] == pytest.approx(2.0)
