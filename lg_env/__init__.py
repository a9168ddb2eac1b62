"""FreePistonStart: starting a free-piston linear engine-generator, as a Gymnasium benchmark.

``import lg_env`` registers the environments (Gymnasium 1.x has no plugin discovery), so both
``gym.make("FreePistonStart-v0")`` after the import and ``gym.make("lg_env:FreePistonStart-v0")``
work.
"""

from __future__ import annotations

from importlib import metadata as _metadata

from gymnasium.envs.registration import register, registry

from lg_env import scenarios as _scenarios
from lg_env.tools.compiled_cache import configure as _configure_compiled_cache
from lg_env.envs import training_env_ids as _training_env_ids

_configure_compiled_cache()        # before any compiled module is imported


def _installed_version() -> str:
    """pyproject.toml's version, from the installed distribution's metadata. An installer (pip,
    for a wheel or an editable install) records itself in INSTALLER; a freepistonstart.egg-info
    folder that building a wheel leaves in a checkout does not, and may be older than the
    install, so it counts only if nothing installed does. A bare checkout on sys.path, not
    installed, has no version and says so rather than guess."""
    found = list(_metadata.distributions(name="freepistonstart"))
    for dist in found:
        if dist.read_text("INSTALLER") is not None:
            return dist.version
    return found[0].version if found else "0+unknown"


__version__: str = _installed_version()

_ENTRY = "lg_env.envs.freepiston_start:FreePistonStartEnv"

# id -> default kwargs, one per scenario of lg_env/scenarios.py (where each is described), then
# the training variants of lg_env/envs/__init__.py (ids to train on, not to report).
ENV_IDS: dict[str, dict] = {**_scenarios.env_ids(), **_training_env_ids()}


def _register() -> None:
    for env_id, kwargs in ENV_IDS.items():
        if env_id in registry:
            continue
        register(id=env_id, entry_point=_ENTRY, kwargs=kwargs,
                 vector_entry_point="lg_env.envs.vector:FreePistonStartVectorEnv")


_register()
