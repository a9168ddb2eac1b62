"""The interface every starter implements, and the decoding of the environment's observation.

A starter is anything with a ``name``, ``reset()`` (called at the start of every episode) and
``act(obs, info)`` returning an action of FreePistonStart-v0's continuous action space: a float32
array of shape (1,), the phase-current set point as a fraction of the current limit, in [-1, 1]
(the sign is the force direction; the drive commutates by encoder position). ``evaluate.py``
treats hand-designed and learned starters alike through this interface.

Hand-designed starters may be built from the *nominal* plant configuration (an engineer knows
her plant's data sheet), but act only on the observation. On a randomised plant they keep the
nominal configuration: that is the robustness test.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

from lg_env.config import PlantConfig
from lg_env.envs.fields import obs_index, obs_scales, obs_size

# FreePistonStart-v0's "full" observation, as declared in lg_env/envs/fields.py: [x / tdc_amplitude,
# v / 5 m/s, i / current_limit, p1 / 20 bar, p2 / 20 bar, last turning point / tdc_amplitude].
# tests/test_agents.py checks the decoding below against the environment's info dict.
FULL_OBSERVATION_SIZE = obs_size("full")
_FULL = {name: obs_index("full", name) for name in
         ("position", "velocity", "current", "p1", "p2", "last_turning_point")}


@runtime_checkable
class Starter(Protocol):
    """A starting strategy: observation in, phase-current set point out."""

    name: str

    def reset(self) -> None:
        """Forget everything about the previous episode."""
        ...

    def act(self, obs: np.ndarray, info: dict[str, Any] | None = None) -> np.ndarray:
        """Action for this observation: float32 array (1,) in [-1, 1] (fraction of I_max)."""
        ...


@dataclass(frozen=True)
class Reading:
    """One observation in SI units (x = 0 mid-stroke, cylinder 1 on the +x side)."""

    x_m: float
    v_m_s: float
    current_a: float
    p1_pa: float
    p2_pa: float
    last_turning_point_m: float     # 0.0 before the first turning point


class ObservationDecoder:
    """Turns the normalised "full" observation back into engineers' quantities (SI)."""

    def __init__(self, config: PlantConfig) -> None:
        self.scales = obs_scales("full", config.si)

    def __call__(self, obs: np.ndarray) -> Reading:
        o = np.asarray(obs, dtype=np.float64).reshape(-1)
        if o.size != FULL_OBSERVATION_SIZE:
            raise ValueError(
                f"hand-designed starters need the 'full' observation ({FULL_OBSERVATION_SIZE} "
                f"values), got {o.size}; make the environment with observation='full'")
        v = (o * self.scales).tolist()
        f = _FULL
        return Reading(x_m=v[f["position"]], v_m_s=v[f["velocity"]],
                       current_a=v[f["current"]], p1_pa=v[f["p1"]], p2_pa=v[f["p2"]],
                       last_turning_point_m=v[f["last_turning_point"]])


def current_action(current_a: float, current_limit_a: float) -> np.ndarray:
    """A phase-current set point in A -> the environment's action (clipped to [-1, 1])."""
    return np.array([min(max(current_a / current_limit_a, -1.0), 1.0)], dtype=np.float32)
