# A variant of dagger_robust.yaml (learned_robust) with the last 16 observations stacked
# instead of 4, and nothing else changed: does a longer memory let the student follow what the
# expert learns online (its identification of the mass, friction and gas springs)? An
# experiment (docs/research/learned.md), not a shipped starter.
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
  time_limit_s: 0.6     # a start takes 0.1-0.3 s; a short horizon wastes fewer steps on stuck episodes
seed: 0
torch_threads: 1
frame_stack: 16
dagger:
  expert: energy_shaping
  expert_view: same     # the expert sees what the student sees (here: the full observation)
  rounds: 20
  episodes_per_round: 48
  beta0: 0.5            # expert share of the actions in round r: 0.5^r
  epochs: 30
  batch_size: 256
  learning_rate: 1.0e-3
ppo:                    # the student is an SB3 PPO MlpPolicy (saved and loaded like every policy)
  policy_kwargs:
    net_arch: [128, 128]
eval:
  env_id: FreePistonStartRandomized-v0   # the randomised, unshaped task with its 2 s limit
  env_kwargs: {}
  seed_start: 10000
  n_episodes: 50        # after every round
  deterministic: true
