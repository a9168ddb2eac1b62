# PPO on wider domain randomisation: the randomised scenario's ranges plus the winding and the
# current loop (phase resistance, inductance, loop time constant, +-20 % around nominal), with
# the last 4 observations stacked (memory for what the plant is). An experiment on wider
# randomisation; validated on the randomised scenario (held-out reset seeds). The
# generalisation scenario (lg_env/scenarios.py) is wider than every range here and never used.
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
frame_stack: 4
progress_bar: false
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
  env_id: FreePistonStartRandomized-v0   # the randomised, unshaped task with its 2 s limit
  env_kwargs: {}
  every_steps: 100000
  seed_start: 10000            # validation seeds 10000-10099; training uses seed, seed+1, ...
  n_episodes: 100
  deterministic: true
