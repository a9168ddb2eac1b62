# PPO hyperparameters for RL Baselines3 Zoo, the same as configs/train/ppo.yaml (train.py):
#   python -m rl_zoo3.train --algo ppo --env FreePistonStart-v0 --gym-packages lg_env \
#       --conf-file configs/rl_zoo/ppo.yml
# Differences from train.py: the Zoo uses DummyVecEnv over gym.make (same steps, slower), and its
# evaluation env takes these env_kwargs (shaped, 0.6 s limit) unless --eval-env-kwargs is given;
# for the nominal task's success rate evaluate the saved model with evaluate.py --model.
FreePistonStart-v0:
  n_envs: 8
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  env_kwargs:
    shaping: 1.0
    shaping_gamma: 1.0
    time_limit_s: 0.6
  n_steps: 256
  batch_size: 256
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  learning_rate: lin_3e-4
  policy_kwargs: "dict(net_arch=[64, 64])"

# The training variant FreePistonStartShaped-v0 is FreePistonStart-v0 with the env_kwargs above
# registered (lg_env/envs/__init__.py), so a tool that does not pass env_kwargs trains on what
# train.py trains on. Its budget is the one of the standard-algorithms table
# (python -m freepistonstart.standard_algorithms, docs/benchmark/standard-algorithms.md): 300k
# steps, about 100 s on a free core.
FreePistonStartShaped-v0:
  n_envs: 8
  n_timesteps: !!float 3e5
  policy: 'MlpPolicy'
  n_steps: 256
  batch_size: 256
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  learning_rate: lin_3e-4
  policy_kwargs: "dict(net_arch=[64, 64])"
