# A variant of dagger_robust.yaml (learned_robust) whose training plants also vary the gas
# springs and the breakaway friction, each over about half the generalisation scenario's width
# and centred on the nominal value: clearance length 6.8 mm +-0.75 (generalisation: 5.5-8.5),
# exhaust port 24 mm +-1.5 (21-27), polytropic index 1.38 +-0.02 (1.30-1.40), breakaway ratio
# 1.0-1.15 (1.0-1.3); everything else as dagger_robust.yaml. The question: does the student
# fail on the generalisation plants because it never saw a gas spring other than the nominal
# one? An experiment (docs/research/learned.md), not a shipped starter. For this
# student the generalisation scenario tests ranges about twice as wide as trained, no longer
# parameters it never saw.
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
    clearance_length: [6.05, 7.55]
    exhaust_port_from_bdc: [22.5, 25.5]
    polytropic_index: [1.36, 1.40]
    static_friction_ratio: [1.0, 1.15]
  time_limit_s: 0.6     # a start takes 0.1-0.3 s; a short horizon wastes fewer steps on stuck episodes
seed: 0
torch_threads: 1
frame_stack: 4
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
