# PPO on FreePistonStart-v0, wide: what the batched environment is for. The default config
# (configs/train/ppo.yaml) with only the layout and the update size changed:
#   32 batched envs x 64 steps   the same 2048-frame rollout, one policy forward pass per 32 env
#                                steps instead of per 8 (the collection gets ~3x cheaper)
#   batch_size 1024, 15 epochs   2 minibatches per epoch instead of 8: 30 gradient steps per
#                                rollout instead of 80 (PPO's updates were 60 % of the default's
#                                wall time)
#   learning_rate 1.2e-3         4x the default's, with the 4x batch (the linear scaling rule)
# Over 12 seeds on an earlier, DC-equivalent drive model it learned as the default did (not
# re-run on the present drive); with 10 epochs, or without the scaled learning rate, PPO more
# often learned a starter one stroke slower. Everything else (reward shaping, horizon,
# validation) is the default's.
env_id: FreePistonStart-v0
env_kwargs:
  shaping: 1.0
  shaping_gamma: 1.0
  time_limit_s: 0.6
n_envs: 32
vec_env: batched
lr_schedule: linear
total_steps: 1000000
seed: 0
torch_threads: 1
normalize: false
progress_bar: true
checkpoint_every_steps: 250000
ppo:
  learning_rate: 1.2e-3
  n_steps: 64
  batch_size: 1024
  n_epochs: 15
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  policy_kwargs:
    net_arch: [64, 64]
eval:
  env_id: FreePistonStart-v0
  env_kwargs: {}
  every_steps: 50000
  seed_start: 10000
  n_episodes: 100
  deterministic: true
