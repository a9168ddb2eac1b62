"""The named starters that ``evaluate.py`` compares, and how each is built.

Hand-designed starters get the nominal plant configuration and the drive's settings (commutation,
control period) of the scenario: what the engineer who commissions the drive knows. The learned
starters get nothing but their policy files, except one trained on energy shaping's stroke
predictions (agents/stroke_features.py), which gets what energy shaping gets, for its observer.
The ``_encoder`` starters act on the position alone (the first observation value), as on a rig
with nothing but the commutation encoder.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from freepistonstart.agents.bang_bang import BangBangStarter
from freepistonstart.agents.base import Starter
from freepistonstart.agents.encoder_observer import EncoderObserver, PositionOnly, RigObserver
from freepistonstart.agents.energy_shaping import EnergyShapingStarter
from freepistonstart.agents.policy_file import read_policy
from freepistonstart.agents.ppo import ACTION_SPACE, DEFAULT_POLICY, PPOStarter
from lg_env.config import PlantConfig


@dataclass(frozen=True)
class DriveSettings:
    """What the engineer configures on the drive (and so may tell the starter)."""

    commutation: str = "six_step"
    control_period_s: float = 1e-3
    window_mm: tuple[float, float] = (34.0, 35.5)
    observation: str = "full"       # what the controller is given (the env's observation)
    delay_periods: int = 0          # its measurement delay, control periods (rig sensing)


Factory = Callable[[PlantConfig, DriveSettings], Starter]


def _bang_bang(stop_rule: str, force_n: float | None = None) -> Factory:
    """A bang-bang starter at force_n newtons, or at the full current limit if None."""
    def make(config: PlantConfig, drive: DriveSettings) -> Starter:
        current = None if force_n is not None else config.si["current_limit"]
        return BangBangStarter(config, force_n=force_n, current_a=current,
                               stop_rule=stop_rule, window_mm=drive.window_mm)
    return make


# On the rig's sensors energy shaping aims lower in the TDC window (0.3 of its width, not the
# centre): the springs it plans with are fitted from the encoder, not measured, and a miss
# past the window is an over-compression while a miss short of it costs one more stroke.
# Chosen on validation plants (base seed 7, 100 generalisation-rig and 200 rig plants): 0.5,
# 0.4, 0.3, 0.15 started 81, 93, 96, 97 of 100 and 184, 191, 199, 200 of 200.
RIG_AIM_FRACTION = 0.3


def _energy_shaping(config: PlantConfig, drive: DriveSettings, **options) -> Starter:
    if drive.observation == "rig":
        options.setdefault("aim_fraction", RIG_AIM_FRACTION)
    observer = options.pop("rig_observer", None)
    starter = EnergyShapingStarter(config, commutation=drive.commutation,
                                   control_period_s=drive.control_period_s,
                                   window_mm=drive.window_mm, **options)
    if observer is not None:      # read by _observed: an ablation of the rig observer
        starter.rig_observer = observer
    return starter


def _energy_shaping_without(**options) -> Factory:
    return lambda config, drive: _energy_shaping(config, drive, **dict(options))


def _energy_shaping_encoder(config: PlantConfig, drive: DriveSettings) -> Starter:
    return EncoderObserver(_energy_shaping(config, drive, aim_fraction=0.5), config,
                           drive.control_period_s)


# name -> (one-line description, factory). Forces are converted with the force constant
# (F / 24.2 N/A), so "280 N" is 11.6 A of set point.
HAND_DESIGNED: dict[str, tuple[str, Factory]] = {
    "bang_bang_280n": ("paper Fig. 13: 280 N along the motion, every stroke", _bang_bang("none", 280.0)),
    "bang_bang_300n": ("paper Fig. 13: 300 N along the motion, every stroke", _bang_bang("none", 300.0)),
    "bang_bang_350n": ("paper Fig. 13: 350 N along the motion, every stroke", _bang_bang("none", 350.0)),
    "bang_bang_400n": ("paper Fig. 13: 400 N along the motion, every stroke", _bang_bang("none", 400.0)),
    "bang_bang_400n_halve": ("400 N, halved once a turning point reached the window",
                             _bang_bang("halve", 400.0)),
    "bang_bang_34a_halve": ("full 34 A, halved once a turning point reached the window",
                            _bang_bang("halve")),
    "bang_bang_34a_coast": ("full 34 A, 0 A once a turning point reached the window",
                            _bang_bang("coast")),
    "energy_shaping": ("energy balance per stroke: pump, then meter onto the window", _energy_shaping),
    "energy_shaping_encoder": ("energy shaping on the encoder alone: velocity, current, "
                               "pressures and turning points estimated", _energy_shaping_encoder),
}
# Ablations of the energy-shaping starter: each drops one of its parts. Known to evaluate.py
# (``--agents``) but not in its default run.
ABLATIONS: dict[str, tuple[str, Factory]] = {
    "energy_shaping_meter_only": ("energy shaping without the full-current push phase",
                                  _energy_shaping_without(push_first=False)),
    "energy_shaping_no_identification": ("energy shaping with the data-sheet mass and friction",
                                         _energy_shaping_without(identify=False)),
    "energy_shaping_no_lead": ("energy shaping without the reversal lead for the current lag",
                               _energy_shaping_without(lag_compensation=False)),
    "energy_shaping_no_gas_identification": ("energy shaping with the data-sheet clearance "
                                             "and polytropic index",
                                             _energy_shaping_without(identify_gas=False)),
    "energy_shaping_ideal_drive": ("energy shaping planning with an ideal current source (no "
                                   "force map of the drive at speed)",
                                   _energy_shaping_without(drive_map=False)),
    "energy_shaping_farther_first": ("energy shaping whose first push always goes toward the "
                                     "farther head, not the planned direction",
                                     _energy_shaping_without(first_push="farther")),
    # On the rig's sensors (each also runs, unchanged, where pressures are observed):
    "energy_shaping_rig_data_sheet": ("energy shaping on the rig's sensors with the data-sheet "
                                      "springs, mass, friction and cogging, the window's "
                                      "centre as aim and no reversal hold",
                                      _energy_shaping_without(
                                          aim_fraction=0.5,
                                          rig_observer={"identify": None, "reversal_m": 0.0})),
    "energy_shaping_rig_no_charge": ("energy shaping on the rig's sensors without the online "
                                     "estimate of each compression's charge",
                                     _energy_shaping_without(
                                         rig_observer={"identify": ("mechanics", "gas")})),
    "energy_shaping_rig_no_gas": ("energy shaping on the rig's sensors with the data-sheet "
                                  "clearance and polytropic index",
                                  _energy_shaping_without(
                                      rig_observer={"identify": ("mechanics", "charge")})),
    "energy_shaping_rig_no_mechanics": ("energy shaping on the rig's sensors with the "
                                        "data-sheet mass, friction and cogging",
                                        _energy_shaping_without(
                                            rig_observer={"identify": ("gas", "charge")})),
    "energy_shaping_rig_no_hold": ("energy shaping on the rig's sensors taking every sign "
                                   "change of the estimated velocity as a reversal",
                                   _energy_shaping_without(rig_observer={"reversal_m": 0.0})),
    "energy_shaping_rig_centre_aim": ("energy shaping on the rig's sensors aiming at the "
                                      "window's centre",
                                      _energy_shaping_without(aim_fraction=0.5)),
}
HAND_DESIGNED.update(ABLATIONS)
ENCODER_POLICY = DEFAULT_POLICY.with_name("ppo_encoder_stacked.zip")
# name -> (description, policy file, observation it was trained on)
LEARNED: dict[str, tuple[str, Path, str]] = {
    "ppo": ("the shipped PPO policy, agents/policies/ppo_default.zip", DEFAULT_POLICY, "full"),
    "ppo_encoder": ("PPO on the encoder alone (16 stacked positions), "
                    "agents/policies/ppo_encoder_stacked.zip", ENCODER_POLICY, "encoder"),
    "learned_robust": ("the best learned starter on the full observation: DAgger from energy "
                       "shaping on wide randomisation, with energy shaping's stroke predictions "
                       "and their direction as inputs "
                       "(configs/train/dagger_turning_points_direction.yaml)",
                       DEFAULT_POLICY.with_name("learned_robust.zip"), "full"),
    "learned_rig": ("the best learned starter on the rig's sensors: DAgger from a privileged "
                    "teacher, learning rate annealed over the rounds "
                    "(configs/train/dagger_rig_annealed.yaml)",
                    DEFAULT_POLICY.with_name("learned_rig.zip"), "rig"),
}
ALL_NAMES: tuple[str, ...] = (*HAND_DESIGNED, *LEARNED)
DEFAULT_NAMES: tuple[str, ...] = tuple(n for n in ALL_NAMES if n not in ABLATIONS)


def make_starter(name: str, config: PlantConfig | None, drive: DriveSettings | None) -> Starter:
    """Build a named starter; ValueError lists the valid names for an unknown one.

    Hand-designed starters need the plant config and drive settings. Learned ones ignore them,
    except a policy that takes energy shaping's stroke predictions (agents/stroke_features.py):
    given them, it gets its observer for that plant; without them, it loads (so that a bad file
    fails early) and is bound to a scenario later with ``starter.for_plant(config, drive)``.
    """
    if name in HAND_DESIGNED:
        if config is None or drive is None:
            raise ValueError(f"starter {name!r} is hand-designed: it needs the plant config "
                             "and the drive settings")
        starter = HAND_DESIGNED[name][1](config, drive)
        starter.name = name
        return _observed(starter, config, drive)
    if name in LEARNED:
        _, path, observation = LEARNED[name]
        if observation == "encoder":
            return PositionOnly(PPOStarter(path, name=name, observation_size=1))
        if observation == "rig":      # [encoder position, measured current, last command]
            return PPOStarter(path, name=name, observation_size=3)
        return _bound(PPOStarter(path, name=name), config, drive)
    raise ValueError(f"unknown agent {name!r}; valid: {', '.join(ALL_NAMES)}")


def _observed(starter: Starter, config: PlantConfig, drive: DriveSettings) -> Starter:
    """A full-observation starter behind the observer that rebuilds the full observation from
    what the scenario observes ("encoder": EncoderObserver, "rig": RigObserver); a starter that
    reads the position only (the _encoder ones) runs as it is on any observation."""
    if drive.observation == "full" or getattr(starter, "observation", "full") != "full":
        return starter
    if drive.observation == "encoder":
        return EncoderObserver(starter, config, drive.control_period_s, name=starter.name)
    if drive.observation == "rig":
        # The identification and the reversal hold serve a starter that plans with a plant
        # model (energy shaping); the others keep the data-sheet observer they were tuned with.
        options = {} if hasattr(starter, "model") else {"identify": None, "reversal_m": 0.0}
        options.update(getattr(starter, "rig_observer", {}))
        return RigObserver(starter, config, drive.control_period_s, drive.delay_periods,
                           name=starter.name, commutation=drive.commutation, **options)
    raise ValueError(f"unknown observation {drive.observation!r}; valid: full, encoder, rig")


def _bound(starter: PPOStarter, config: PlantConfig | None,
           drive: DriveSettings | None) -> PPOStarter:
    """A policy with stroke-prediction inputs, given its observer when the plant is known."""
    return starter if config is None or drive is None else starter.for_plant(config, drive)


def make_model_starter(path: str | Path, config: PlantConfig | None = None,
                       drive: DriveSettings | None = None) -> Starter:
    """A stable-baselines3 policy from a user's file (``--model``: PPO, A2C, SAC, TD3, DDPG, DQN,
    TQC, QR-DQN, RecurrentPPO; read without unpickling, docs/guide/policy-files.md), named
    ``model:<stem>``; train.py's generic stems (final_model, best_model, ...) get their run
    folder: ``model:<run>/<stem>``. The config and drive bind a policy with stroke-prediction
    inputs, as in make_starter."""
    path = Path(path)
    generic = path.stem in ("final_model", "best_model") or path.stem.startswith("rl_model")
    label = f"{path.parent.name}/{path.stem}" if generic and path.parent.name else path.stem
    # The observation it was trained on, from its input size per stacked frame: 6 the full
    # observation, 3 the rig's, 1 the encoder's (the position of any observation).
    policy = read_policy(path, ACTION_SPACE)
    size = (policy.input_size - policy.n_features) // policy.frame_stack
    if size == 1:
        return PositionOnly(PPOStarter(path, name=f"model:{label}", observation_size=1))
    return _bound(PPOStarter(path, name=f"model:{label}", observation_size=size if size == 3
                             else 6), config, drive)
