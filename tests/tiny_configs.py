"""Tiny training configs shared by the test files (seconds, not minutes: they check behaviour,
not learning)."""

TINY_DAGGER = {
    "algo": "dagger",
    "env_id": "FreePistonStart-v0",
    "env_kwargs": {"time_limit_s": 0.3},
    "seed": 5,
    "frame_stack": 2,
    "dagger": {"rounds": 2, "episodes_per_round": 2, "epochs": 2},
    "ppo": {"policy_kwargs": {"net_arch": [16, 16]}},
    "eval": {"n_episodes": 2, "seed_start": 700, "env_kwargs": {"time_limit_s": 0.3}},
}

TINY_PPO = {
    "env_id": "FreePistonStart-v0",
    "env_kwargs": {"shaping": 1.0, "time_limit_s": 0.3},
    "n_envs": 4, "total_steps": 1024, "seed": 0, "progress_bar": False,
    "checkpoint_every_steps": 1024,
    "ppo": {"n_steps": 128, "batch_size": 256, "n_epochs": 2},
    "eval": {"every_steps": 512, "n_episodes": 4, "seed_start": 500},
}
