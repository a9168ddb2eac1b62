# PPO on the encoder-only observation (position alone, as on the rig): a partially observed task.
# Same as ppo.yaml but observation: encoder in training and validation; an MLP policy sees
# only x, so it must act without velocity, current or pressures (docs/guide/training.md reports the result).
env_id: FreePistonStart-v0
env_kwargs:
  observation: encoder
  shaping: 1.0          # weight of Phi = -|E - E*| / E_scale (potential-based: optimum unchanged)
  shaping_gamma: 1.0    # undiscounted potential difference: an energy-progress reward
  time_limit_s: 0.6     # a start takes 0.1-0.3 s; a short horizon wastes fewer steps on stuck episodes
n_envs: 8
vec_env: batched
lr_schedule: linear
total_steps: 1000000
seed: 0
torch_threads: 1
normalize: false        # observations are already scaled to about [-1, 1] by the env
progress_bar: true
checkpoint_every_steps: 250000
ppo:
  learning_rate: 3.0e-4
  n_steps: 256
  batch_size: 256
  n_epochs: 10
  gamma: 0.99           # 1 ms steps: a horizon of ~100 steps = 0.1 s, one start
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  policy_kwargs:
    net_arch: [64, 64]
eval:
  env_id: FreePistonStart-v0   # the nominal, unshaped task with its 2 s limit
  env_kwargs: {observation: encoder}
  every_steps: 50000
  seed_start: 10000            # validation seeds 10000-10099; training uses seed, seed+1, ...
  n_episodes: 100
  deterministic: true
