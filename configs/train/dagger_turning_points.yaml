# A DAgger student on energy shaping's stroke predictions (agents/stroke_features.py): as
# dagger_robust.yaml (the same plants, rounds, labels, validation and network), but beside its 4
# stacked observations the student gets where energy shaping's fitted stroke model turns the
# present stroke (coasting, full current along and against the motion, in 10 mm units past its
# aim) and the aim's offset. A hybrid: it carries an energy-shaping observer (its action is not
# used) and needs the nominal plant data as energy shaping does. The experiment
# python -m research.dagger_with_estimates --features turning_points is the same design with
# its own initial weights. Its seed 0 is docs/policies/dagger_turning_points_seed0.zip;
# learned_robust comes from dagger_turning_points_direction.yaml (one input more).
# How learned_robust is chosen (written 2026-12-24, before any of this config's runs): seed 0,
# if on validation seeds 20000-20199 (freepistonstart/maintainer/validation_seeds.py, randomised plants,
# outside every training, validation and test set) it starts >= 198/200 with a mean
# T_energy_shaping / T_student >= 0.98 (what the student without these inputs,
# docs/policies/dagger_robust_seed0.zip, gives: 200/200, 0.991); seeds 1 and 2 are reported,
# never chosen among. The design itself (these inputs) was chosen after its experiment had
# started 99 % of the generalisation scenario: a choice of method made with that scenario in
# view (docs/guide/learned.md). The blind check is evaluate.py --seed 2's
# generalisation episodes, which nobody had run, run once after the choice.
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
frame_stack: 4
dagger:
  expert: energy_shaping
  expert_view: same     # the expert sees what the student sees (here: the full observation)
  student_features: turning_points   # the expert's stroke predictions, after the stack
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
