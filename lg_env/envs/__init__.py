"""The environment package; its training variants are registered by ``import lg_env``.

A **training variant** is an id to train on, never one to report: the same physics, seeds and
success rule as the scenario id it is made from, with a reward and horizon that make learning
easier. It has no scenario (no seed index, no oracle references): results of a policy trained
on one are reported on its ``report_on`` id and the held-out scenarios (docs/benchmark/).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Mapping


@dataclass(frozen=True)
class TrainingVariant:
    """An id to train on, made from the scenario id ``report_on`` by ``env_kwargs``."""

    env_id: str
    report_on: str                  # the scenario id the trained policy is reported on
    description: str
    env_kwargs: Mapping[str, Any] = field(default_factory=dict)


TRAINING_VARIANTS: Mapping[str, TrainingVariant] = MappingProxyType({v.env_id: v for v in (
    # What train.py trains with (configs/train/ppo.yaml): an episode of the nominal task rewards
    # little but its end, so a policy that never starts sees -2 (2 s at -1/s) whatever it does;
    # the energy-progress term rewards every step towards the compression energy, and 0.6 s is
    # about twice the slowest start (0.1-0.3 s), so stuck episodes cost fewer steps.
    TrainingVariant(
        "FreePistonStartShaped-v0", "FreePistonStart-v0",
        "the nominal task (its plant, start states and success rule) with the potential-based "
        "energy shaping (weight 1, undiscounted) and a 0.6 s time limit, as train.py trains",
        {"shaping": 1.0, "shaping_gamma": 1.0, "time_limit_s": 0.6}),
)})


def training_env_ids() -> dict[str, dict[str, Any]]:
    """Training variant id -> its keyword arguments (copies: safe to modify)."""
    return {v.env_id: dict(v.env_kwargs) for v in TRAINING_VARIANTS.values()}
