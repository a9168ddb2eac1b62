"""FreePistonStart: starting a free-piston linear engine-generator, as a Gymnasium benchmark.

``import lg_env`` registers the environments (Gymnasium 1.x has no plugin discovery), so both
``gym.make("FreePistonStart-v0")`` after the import and ``gym.make("lg_env:FreePistonStart-v0")``
work.
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

from lg_env import scenarios as _scenarios
from lg_env.compiled_cache import configure as _configure_compiled_cache

_configure_compiled_cache()        # before any compiled module is imported

__version__ = "0.2.0"

_ENTRY = "lg_env.envs.freepiston_start:FreePistonStartEnv"

# id -> default kwargs, one per scenario of lg_env/scenarios.py (where each is described).
ENV_IDS: dict[str, dict] = _scenarios.env_ids()


def _register() -> None:
    for env_id, kwargs in ENV_IDS.items():
        if env_id in registry:
            continue
        register(id=env_id, entry_point=_ENTRY, kwargs=kwargs,
                 vector_entry_point="lg_env.envs.vector:FreePistonStartVectorEnv")


_register()
