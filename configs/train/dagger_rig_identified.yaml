# dagger_rig_wide_gas.yaml with the other teacher: energy shaping behind the identifying rig
# observer, on the same sensors as the student (expert_view: same), in place of energy shaping
# on the full state. That teacher starts 96 of 100 held-out generalisation-rig test plants where
# learned_rig starts 62; a teacher on the student's own sensors shows only what the sensors can
# tell. Everything else as dagger_rig_wide_gas.yaml.
# The rule, fixed before its runs: it becomes learned_rig if its three seeds start more of the
# wide-gas validation plants on average than dagger_rig_annealed.yaml's three seeds (184.7 of
# 200) and no fewer of the rig env's (199.0), by research/rig_student_validation.py
# (reset seeds 20000-20199); the seed shipped is the one whose kept round validated best.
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
    clearance_length: [6.12, 7.48]
    exhaust_port_from_bdc: [22.5, 25.5]
    polytropic_index: [1.34, 1.40]
    static_friction_ratio: [1.0, 1.15]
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
  expert_view: same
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
