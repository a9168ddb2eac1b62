# SAC hyperparameters for RL Baselines3 Zoo on the training variant FreePistonStartShaped-v0:
#   python -m rl_zoo3.train --algo sac --env FreePistonStartShaped-v0 --gym-packages lg_env \
#       --conf-file configs/rl_zoo/sac.yml
# and, with stable-baselines3 alone, python -m freepistonstart.standard_algorithms --algos sac
# (docs/benchmark/standard-algorithms.md). Report a trained policy on FreePistonStart-v0 and the
# held-out scenarios (evaluate.py --model / freepistonstart.benchmark), not on this id.
#
# From the Zoo's entries for 1-D-action continuous tasks: Pendulum-v1's learning rate (1e-3)
# and MountainCarContinuous-v0's small network ([64, 64]); SAC's own defaults otherwise
# (batch 256, tau 0.005, automatic entropy). gamma 0.99 as PPO's: 1 ms steps, a start is
# 100-300 of them. Four envs with one gradient step per vector step (one per four transitions)
# and a 50k-step budget: about 75 s of training per run on a free core (the table's budget: 15
# runs and their evaluation in about an hour on two shared cores).
FreePistonStartShaped-v0:
  n_timesteps: !!float 5e4
  policy: 'MlpPolicy'
  n_envs: 4
  learning_rate: !!float 1e-3
  buffer_size: 100000
  batch_size: 256
  learning_starts: 1000
  gamma: 0.99
  tau: 0.005
  train_freq: 1
  gradient_steps: 1
  ent_coef: 'auto'
  policy_kwargs: "dict(net_arch=[64, 64])"
