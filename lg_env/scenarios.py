"""Every scenario in one place: what it is, how its environment is made, and its seeds.

A scenario is a registered environment id with its keyword arguments (plant overrides,
randomisation, drive, sensing), a one-line description, and an explicit, stable **seed index**:
episode k of a scenario resets with seed ``SeedSequence([base_seed, seed_index, k])``
(:func:`episode_seeds`). The index is written down here, never derived from an order, so adding,
removing or reordering scenarios changes no other scenario's plants, start positions or
published numbers (tests/test_scenarios.py). The registration (``lg_env/__init__.py``),
``evaluate.py`` and ``train.py`` all read this module.

Adding a scenario is one entry in ``SCENARIOS`` with a new, unused seed index (the next free
one is ``max(index) + 1``; indices of removed scenarios are not reused) and, if it is new
ground, its own environment id; see docs/guide/extending.md.

Held-out scenarios (``held_out=True``) exist to measure generalisation: ``train.py`` refuses to
train or validate on them, and nothing in the repository tunes on them.

Ranges below are in the plant config's engineers' units (configs/plant/paper.yaml) and lie inside
each parameter's valid range there (checked when an environment is made).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Mapping

import numpy as np

# Domain randomisation of the randomised scenario (and of the training configs that use it):
# parameter -> (low, high), drawn uniformly at every reset. Our estimate of build-to-build and
# wear spread, each range centred on the nominal (calibrated) value of configs/plant/paper.yaml.
DEFAULT_RANDOMIZATION: dict[str, tuple[float, float]] = {
    "translator_mass": (4.071, 4.975),    # 4.523 kg +-10 %
    "coulomb_friction": (111.6, 207.2),   # 159.4 N +-30 % (run-in to the paper's 200 N)
    "leak_area": (1.516, 2.815),          # 2.165 mm^2 +-30 % (ring wear)
    "bus_voltage": (130.0, 170.0),        # 150 V +-20 V (battery state of charge)
    "cogging_peak": (250.0, 350.0),       # 300 N +-50 N (FEA vs build)
}

# The generalisation test (held out: never trained, validated or tuned on). Wider than any
# range used in training, and including parameters that the shipped starters' training never
# varies: the gas springs' geometry and law (clearance, port timing, polytropic index) and the
# breakaway friction. The winding impedance and the current loop are varied +-20 % in the wide
# randomisation (ppo_wide_randomized.yaml, dagger_robust.yaml); here about three times as wide.
# Uniform per reset; nominal values in brackets.
GENERALIZATION_RANGES: dict[str, tuple[float, float]] = {
    # varied in training (DEFAULT_RANDOMIZATION), here about twice as wide
    "translator_mass": (3.6, 6.0),            # [4.523 kg] -20 % .. +33 % (similar machines 4.8-7)
    "coulomb_friction": (80.0, 240.0),        # [159.4 N] -50 % .. +50 %
    "leak_area": (1.0, 3.5),                  # [2.165 mm^2] -54 % .. +62 %
    "bus_voltage": (120.0, 180.0),            # [150 V] +-30 V
    "cogging_peak": (200.0, 400.0),           # [300 N] +-100 N
    # never varied in the shipped starters' training (the winding and current loop: +-20 %)
    "clearance_length": (5.5, 8.5),           # [6.8 mm] +-20 %: compression ratio, peak pressure
    "exhaust_port_from_bdc": (21.0, 27.0),    # [24 mm] +-3 mm: where the gas spring starts
    "polytropic_index": (1.30, 1.40),         # [1.38] heat loss to the walls .. near-adiabatic
    "phase_resistance": (0.2, 0.8),           # [0.5 ohm]
    "phase_inductance": (1.0, 3.5),           # [2 mH] (4 mH costs energy shaping a stroke)
    "current_loop_time_constant": (0.3, 1.0), # [0.5 ms] current-loop bandwidth 160-530 Hz
    "static_friction_ratio": (1.0, 1.3),      # [1.0] breakaway above sliding friction
}

# The rig's sensors (the `rig` scenario's setting; engineers' units): a 5 um linear encoder,
# one control period from sampling to the controller, phase-current sensing with 0.2 A of
# noise (std) and a 0.1 A offset left after zero calibration.
RIG_SENSING: dict[str, Any] = {
    "observation": "rig",
    "encoder_resolution_um": 5.0,
    "measurement_delay_periods": 1,
    "current_noise_a": 0.2,
    "current_offset_a": 0.1,
}
# The environment's sensing keywords and their ideal values (what the oracle, which knows the
# true state, is solved with: sensing moves no plant state).
IDEAL_SENSING: dict[str, Any] = {
    "observation": "full",
    "encoder_resolution_um": 0.0,
    "measurement_delay_periods": 0,
    "current_noise_a": 0.0,
    "current_offset_a": 0.0,
}


@dataclass(frozen=True)
class Scenario:
    """One evaluation scenario (see the module docstring)."""

    name: str
    seed_index: int                 # explicit and stable: never reuse or renumber one
    env_id: str                     # registered by lg_env with env_kwargs
    description: str
    env_kwargs: Mapping[str, Any] = field(default_factory=dict)
    held_out: bool = False          # generalisation test: train.py refuses it

    @property
    def randomization(self) -> dict[str, tuple[float, float]] | None:
        r = self.env_kwargs.get("randomize")
        return dict(r) if r else None

    @property
    def sensing(self) -> dict[str, Any]:
        """The scenario's sensing keywords (ideal values where it sets none)."""
        return {k: self.env_kwargs.get(k, v) for k, v in IDEAL_SENSING.items()}

    @property
    def oracle_env_kwargs(self) -> dict[str, Any]:
        """Overrides for the oracle's environment: the same plant, drive and task with ideal
        sensing ({} when the scenario's sensing is ideal already: its id is used as it is)."""
        if self.sensing == IDEAL_SENSING:
            return {}
        return dict(IDEAL_SENSING)


_ALL: tuple[Scenario, ...] = (
    Scenario("nominal", 0, "FreePistonStart-v0",
             "the paper's plant, 150 V bus, six-step commutation"),
    Scenario("randomized", 1, "FreePistonStartRandomized-v0",
             "plant drawn per episode (mass, friction, blow-by, bus, cogging); starters keep "
             "the nominal data", {"randomize": DEFAULT_RANDOMIZATION}),
    Scenario("square_wave", 2, "FreePistonStartSquareWave-v0",
             "180-degree instead of six-step commutation", {"commutation": "square_wave"}),
    Scenario("bus_60v", 3, "FreePistonStart60V-v0", "the 60 V battery bus of the UTP rig",
             {"plant": {"bus_voltage": 60.0}}),
    Scenario("generalization", 4, "FreePistonStartGeneralization-v0",
             "held out: plants drawn from ranges wider than training's, incl. clearance, port "
             "timing, polytropic index, winding R and L, current loop (GENERALIZATION_RANGES)",
             {"randomize": GENERALIZATION_RANGES}, held_out=True),
    Scenario("rig", 5, "FreePistonStartRig-v0",
             "randomised plants seen through the rig's sensors: 5 um encoder, 1-period delay, "
             "phase current with 0.2 A noise and 0.1 A offset, plus the last command",
             {"randomize": DEFAULT_RANDOMIZATION, **RIG_SENSING}),
    Scenario("generalization_rig", 6, "FreePistonStartGeneralizationRig-v0",
             "held out: the generalisation test's plants seen through the rig's sensors (no "
             "pressures; the starters know the data sheet only)",
             {"randomize": GENERALIZATION_RANGES, **RIG_SENSING}, held_out=True),
)

SCENARIOS: Mapping[str, Scenario] = MappingProxyType({s.name: s for s in _ALL})


def _check_unique() -> None:
    for what in ("name", "seed_index", "env_id"):
        values = [getattr(s, what) for s in _ALL]
        dup = {v for v in values if values.count(v) > 1}
        if dup:
            raise ValueError(f"lg_env.scenarios: scenario {what} used twice: {sorted(dup)}")


_check_unique()


def env_ids() -> dict[str, dict[str, Any]]:
    """Registered id -> its default keyword arguments (copies: safe to modify)."""
    return {s.env_id: _copy(s.env_kwargs) for s in SCENARIOS.values()}


def held_out_ids() -> frozenset[str]:
    return frozenset(s.env_id for s in SCENARIOS.values() if s.held_out)


def episode_seeds(base_seed: int, scenario: str | Scenario, n: int) -> list[int]:
    """Reset seed of episodes 0..n-1 of a scenario: depends on the base seed, the scenario's own
    seed index and k only (not on the agent, the other scenarios or n)."""
    sc = scenario if isinstance(scenario, Scenario) else get(scenario)
    return [int(np.random.SeedSequence([base_seed, sc.seed_index, k]).generate_state(1)[0])
            for k in range(n)]


def get(name: str) -> Scenario:
    try:
        return SCENARIOS[name]
    except KeyError:
        raise ValueError(f"unknown scenario {name!r}; valid: {', '.join(SCENARIOS)}") from None


def _copy(kwargs: Mapping[str, Any]) -> dict[str, Any]:
    return {k: (dict(v) if isinstance(v, Mapping) else v) for k, v in kwargs.items()}
