"""Energy shaping's stroke predictions as a learned starter's extra inputs.

A policy trained with ``dagger.student_features: turning_points`` (configs/train/
dagger_turning_points.yaml) sees, beside its stacked observations, four numbers from an
energy-shaping starter that runs beside it as an *observer* (its action is discarded, but its
online fits of mass, friction, clearance and polytropic index follow the episode):

    [ (x_coast - x*) / 10 mm, (x_push - x*) / 10 mm, (x_brake - x*) / 10 mm, (x* - x*_0) / 1 mm ]

where x_coast, x_push, x_brake are where its fitted stroke model (agents/stroke_model.py) turns
the present stroke at zero current, at full current along the motion and at full current against
it (distance from the centre along the motion), x* its present aim and x*_0 the window's centre.
The relation between these and the right current is the same on every plant (the plant is in
the model), so a student that uses them need not extrapolate in the plant's parameters
(docs/research/learned.md). ``turning_points_direction`` adds a fifth: the
direction d = +-1 they are measured along (the motion's; at rest the observer's first push).

Such a student is a hybrid: a learned feedback law on a hand-designed observer. It needs what
energy shaping needs (the nominal plant data and the drive's settings), which
:meth:`StrokeFeatures.for_plant` takes, and the full observation.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Callable, NamedTuple

import numpy as np

if TYPE_CHECKING:   # imported where an observer is built: reading a policy file stays light
    from freepistonstart.agents.energy_shaping import EnergyShapingStarter
    from lg_env.config import PlantConfig


def turning_point_features(observer: EnergyShapingStarter, obs: np.ndarray) -> np.ndarray:
    """The four inputs above, from an observer whose ``act(obs)`` has just run."""
    aim = observer.aim_point_m
    tps = observer.predicted_turning_points(obs)
    return np.array([(tp - aim) / 1e-2 for tp in tps] + [(aim - observer.aim_m) / 1e-3],
                    np.float32)


def turning_point_direction_features(observer: EnergyShapingStarter,
                                     obs: np.ndarray) -> np.ndarray:
    """The four inputs above and the direction (+1 / -1) they are measured along: the motion's,
    at rest the observer's first push. The first four are in the stroke's frame, so without it
    a student must tell the frame from the sign of the position, which at rest near the centre
    is a step an MLP smooths over (the student without it pushed first toward the nearer head on
    25 of 200 validation plants resting within 0.5 mm of it, 1-3 ms later, one a stroke)."""
    return np.append(turning_point_features(observer, obs), np.float32(observer.direction))


class FeatureSet(NamedTuple):
    """One set of student inputs read from an energy-shaping observer."""
    function: Callable[["EnergyShapingStarter", np.ndarray], np.ndarray]  # (observer, obs)
    count: int          # how many values it returns
    first_push: str     # the observer's rule at rest (EnergyShapingStarter's first_push)


# turning_points: first_push="farther", the observer those students were trained beside (their
# training plants are six-step, where the plan says farther too), whose direction at rest shapes
# the first step's features. turning_points_direction: the plan, as energy shaping's own
# (farther on six-step plants, so in training the same), since those students are told the
# direction and can follow it where the plan says nearer.
FEATURES: dict[str, FeatureSet] = {
    "turning_points": FeatureSet(turning_point_features, 4, "farther"),
    "turning_points_direction": FeatureSet(turning_point_direction_features, 5, "planned"),
}


def feature_count(name: str | None) -> int:
    """How many inputs the named features add (0 for None); ValueError names the valid ones."""
    if name is None:
        return 0
    if name not in FEATURES:
        raise ValueError(f"unknown student features {name!r}; valid: {', '.join(FEATURES)}")
    return FEATURES[name].count


class StrokeFeatures:
    """An energy-shaping observer and the features read from it after each observation."""

    def __init__(self, name: str, observer: EnergyShapingStarter) -> None:
        feature_count(name)
        self.name, self.observer = name, observer
        self.function = FEATURES[name].function

    @classmethod
    def for_plant(cls, name: str, config: PlantConfig, commutation: str,
                  control_period_s: float, window_mm: tuple[float, float]) -> "StrokeFeatures":
        """The observer as evaluate.py builds energy shaping: the nominal data, the drive's
        commutation and control period, the TDC window."""
        from freepistonstart.agents.energy_shaping import EnergyShapingStarter
        feature_count(name)
        return cls(name, EnergyShapingStarter(config, commutation=commutation,
                                              control_period_s=control_period_s,
                                              window_mm=window_mm,
                                              first_push=FEATURES[name].first_push))

    def reset(self) -> None:
        self.observer.reset()

    def __call__(self, obs: np.ndarray, info: dict[str, Any] | None = None) -> np.ndarray:
        """Update the observer with this observation and return its features."""
        self.observer.act(obs, info)
        return self.function(self.observer, obs)
