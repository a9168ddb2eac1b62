# learned_rig's config: dagger_rig.yaml with two changes that target its round-to-round noise
# (seed 0, DAgger rounds 10-19: 74-98 % validation success; the kept round's 98 % on 50 plants
# was 87 % on 200 independent ones): the learning rate decays by 0.9 a round
# (1e-3 in round 0, 1.35e-4 in round 19), and the kept round is chosen on 200 validation plants
# (reset seeds 10000-10199) instead of 50. Developed on the independent validation seeds
# 20000-20199 (python -m freepistonstart.maintainer.validation_seeds --rig) after learned_rig seed 0's test
# result was known; neither value was tuned (one run per seed). Everything else as
# dagger_rig.yaml, whose header follows.
#
# learned_rig: a neural starter on the rig's own sensors (observation="rig": the quantised,
# one-period-delayed encoder position, the measured phase current with noise and offset, the
# last command; lg_env/scenarios.py RIG_SENSING), distilled by DAgger (agents/imitation.py) from
# a privileged teacher: energy shaping acting on the ideal full state (expert_view: full_state;
# training only), while the student sees the rig's measurements. The last 16 observations are
# stacked (the velocity and the stroke's energy must be read off the history). Trained on the
# wide randomisation of ppo_wide_randomized.yaml; validated on the rig scenario's env
# (randomised plants, rig sensing) over held-out reset seeds 10000-10049.
# Chosen over the non-privileged teacher (expert_view: same: energy shaping behind the rig
# observer) on validation seeds 20000-20199 of the rig env, before any evaluate.py run:
# privileged 198/200 (median 0.098 s), same-sensor teacher 189/200 (0.081 s).
algo: dagger
env_id: FreePistonStart-v0
env_kwargs:
  randomize:
    translator_mass: [4.071, 4.975]
    coulomb_friction: [111.6, 207.2]
    leak_area: [1.516, 2.815]
    bus_voltage: [130.0, 170.0]
    cogging_peak: [250.0, 350.0]
    phase_resistance: [0.4, 0.6]
    phase_inductance: [1.5, 2.5]
    current_loop_time_constant: [0.4, 0.6]
  observation: rig
  encoder_resolution_um: 5.0
  measurement_delay_periods: 1
  current_noise_a: 0.2
  current_offset_a: 0.1
  time_limit_s: 0.6
seed: 0
torch_threads: 1
frame_stack: 16
dagger:
  expert: energy_shaping
  expert_view: full_state
  rounds: 20
  episodes_per_round: 48
  beta0: 0.5
  epochs: 30
  batch_size: 256
  learning_rate: 1.0e-3
  lr_decay: 0.9
ppo:
  policy_kwargs:
    net_arch: [128, 128]
eval:
  env_id: FreePistonStartRig-v0   # randomised plants seen through the rig's sensors, 2 s limit
  env_kwargs: {}
  seed_start: 10000
  n_episodes: 200
  deterministic: true
