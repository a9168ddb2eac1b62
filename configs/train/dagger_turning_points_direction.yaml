# A DAgger student on energy shaping's stroke predictions and the direction they are measured
# along (agents/stroke_features.py, turning_points_direction): dagger_turning_points.yaml (the
# config of docs/policies/dagger_turning_points_seed0.zip) with one input more, the direction of
# the present stroke (+-1: the motion's, at rest the observer's planned first push). Why
# (docs/research/learned.md): on validation seeds 20000-20199 the turning-point
# student pushed first the other way from its teacher on 25 of 200 plants, every one resting
# within 0.5 mm of the centre (the features are in the stroke's frame, and the student has to
# tell the frame from the sign of a position near zero), each 1-3 ms later; and on 31 more its
# first current differed from the teacher's by over 10 A.
# The rule (written 2026-12-24, before any run of this config): seed 0 replaces
# learned_robust if on validation seeds 20000-20199 (python -m freepistonstart.maintainer.validation_seeds
# FILE; randomised plants outside every training, validation and test set) it starts >= 198 of
# 200 with a mean T_energy_shaping / T_student above 0.993, the shipped learned_robust's there.
# Seeds 1 and 2 are reported, never chosen among. No test scenario is looked at before the rule
# has decided; evaluate.py's tables are run after it, whatever it decides, and reported.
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
  student_features: turning_points_direction   # the expert's stroke predictions and their direction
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
