# TD3 hyperparameters for RL Baselines3 Zoo on the training variant FreePistonStartShaped-v0:
#   python -m rl_zoo3.train --algo td3 --env FreePistonStartShaped-v0 --gym-packages lg_env \
#       --conf-file configs/rl_zoo/td3.yml
# and, with stable-baselines3 alone, python -m freepistonstart.standard_algorithms --algos td3
# (docs/benchmark/standard-algorithms.md). Report a trained policy on FreePistonStart-v0 and the
# held-out scenarios (evaluate.py --model / freepistonstart.benchmark), not on this id.
#
# From the Zoo's entries for 1-D-action continuous tasks (Pendulum-v1, MountainCarContinuous-v0,
# and its TD3 default): learning rate 1e-3, Gaussian action noise of std 0.1, one gradient step
# per vector step; the small network of MountainCarContinuous-v0's SAC entry ([64, 64]) in
# place of [400, 300], for the budget. gamma 0.99 as PPO's (1 ms steps, a start is 100-300).
# Four envs (one gradient step per four transitions) and 50k steps: about 35 s of training per run
# on a free core (the table's budget: 15 runs and their evaluation in about an hour on two shared
# cores).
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
  noise_type: 'normal'
  noise_std: 0.1
  policy_kwargs: "dict(net_arch=[64, 64])"
