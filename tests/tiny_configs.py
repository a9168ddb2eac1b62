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
