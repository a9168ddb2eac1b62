"""What the environment reports, declared once: the info fields and the observation fields.

Info: the compiled step writes the numeric fields below, in this order, into the rows of an
info matrix (one column per environment; :func:`lg_env.envs.task.write_info`). The single
env's info dict, the batched env's arrays, the stable-baselines3 adapter's per-env dicts and
the tests are all made from :data:`INFO_FIELDS`, so adding a field is one line here and its
line in ``write_info``. ``is_success`` and ``failure`` come from the step's outcome code.

Observations: each observation mode lists its fields in order with the scale that normalises
each one (observed value = SI value / scale; the scale is a constant in SI or a plant parameter,
read in SI) and the bounds of the normalised value. The compiled step, the observation space,
the sensor model and the starters' decoders read this table.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import numpy as np


@dataclass(frozen=True)
class InfoField:
    """One numeric info value, in engineers' units."""

    key: str
    unit: str
    description: str
    width: int = 1          # rows in the info matrix; 2: a (cylinder 1, cylinder 2) pair
    integer: bool = False   # reported as an int (the matrix holds float64)


OUTCOME_KEYS = ("is_success", "failure")
INFO_FIELDS: tuple[InfoField, ...] = (
    InfoField("sim_time_s", "s", "simulated time since reset"),
    InfoField("position_mm", "mm", "translator position (0 mid-stroke, + toward cylinder 1)"),
    InfoField("velocity_m_s", "m/s", "translator velocity"),
    InfoField("current_a", "A", "drive current along the sector's set-point pattern"),
    InfoField("peak_current_a", "A", "largest phase current max_j |i_j| during the step"),
    InfoField("pressure_bar", "bar", "absolute cylinder pressures (cylinder 1, cylinder 2)",
              width=2),
    InfoField("peak_pressure_bar", "bar", "largest cylinder pressure during the step"),
    InfoField("last_turning_point_mm", "mm", "position of the last turning point (0 before "
              "the first)"),
    InfoField("turning_points", "-", "turning points since reset", integer=True),
    InfoField("bus_energy_j", "J", "energy drawn from the DC bus since reset"),
    InfoField("rms_current_a", "A", "RMS phase current since reset, sqrt(int sum_j i_j^2 dt "
              "/ 3t) (0 at reset)"),
    InfoField("cost", "-", "1 for a phase current above the limit during the step, plus 1 for "
              "an over-compression (Safety-Gymnasium style)"),
    InfoField("reward_task", "-", "the unshaped part of the step's reward"),
    InfoField("reward_shaping", "-", "the potential-based shaping part of the step's reward"),
)
INFO_KEYS: tuple[str, ...] = OUTCOME_KEYS + tuple(f.key for f in INFO_FIELDS)


def _first_rows(fields: tuple[InfoField, ...]) -> dict[str, int]:
    rows, row = {}, 0
    for f in fields:
        rows[f.key] = row
        row += f.width
    return rows


INFO_ROW: Mapping[str, int] = _first_rows(INFO_FIELDS)
N_INFO = sum(f.width for f in INFO_FIELDS)


def _single_info_builder():
    """``build(values, is_success, failure) -> dict`` for one column of the info matrix.

    Generated from INFO_FIELDS as a dict display (as ``dataclasses`` generates ``__init__``):
    the single env's step builds this dict every step, and a display is about twice as fast as
    a loop over the fields.
    """
    items = ["'is_success': is_success", "'failure': failure"]
    for f in INFO_FIELDS:
        r = INFO_ROW[f.key]
        if f.width > 1:
            value = "(" + ", ".join(f"v[{r + k}]" for k in range(f.width)) + ")"
        else:
            value = f"int(v[{r}])" if f.integer else f"v[{r}]"
        items.append(f"{f.key!r}: {value}")
    source = "def build(v, is_success, failure):\n    return {" + ", ".join(items) + "}\n"
    namespace: dict = {}
    exec(source, namespace)       # noqa: S102  (source made above from INFO_FIELDS only)
    return namespace["build"]


single_info = _single_info_builder()


def batch_info(M: np.ndarray, is_success: np.ndarray, failure: np.ndarray) -> dict:
    """The info keys as arrays over the environments (views of the info matrix M); a pair
    field is an (n, 2) array."""
    info = {"is_success": is_success, "failure": failure}
    for f in INFO_FIELDS:
        r = INFO_ROW[f.key]
        block = M[r] if f.width == 1 else M[r:r + f.width].T
        info[f.key] = block.astype(np.int64) if f.integer else block
    return info


def info_pairs() -> tuple[str, ...]:
    """Keys whose single-env value is a tuple (a row of the batched (n, width) array)."""
    return tuple(f.key for f in INFO_FIELDS if f.width > 1)


# --- observations -------------------------------------------------------------------------------
VELOCITY_SCALE_M_S = 5.0
PRESSURE_SCALE_PA = 20e5


@dataclass(frozen=True)
class ObservationField:
    """One observed value: SI value / scale, within [low, high] (None: the head's position)."""

    name: str
    unit: str              # of the SI value
    scale: float | str     # a constant in the unit, or the name of a plant parameter
    low: float | None
    high: float | None
    description: str


_POSITION = ObservationField("position", "m", "tdc_amplitude", None, None,
                             "translator position / TDC amplitude")
_CURRENT = ObservationField("current", "A", "current_limit", -10.0, 10.0,
                            "drive current along the sector's pattern / current limit")
OBSERVATIONS: Mapping[str, tuple[ObservationField, ...]] = {
    "full": (
        _POSITION,
        ObservationField("velocity", "m/s", VELOCITY_SCALE_M_S, -10.0, 10.0,
                         "translator velocity / 5 m/s"),
        _CURRENT,
        ObservationField("p1", "Pa", PRESSURE_SCALE_PA, 0.0, 10.0,
                         "cylinder-1 absolute pressure / 20 bar"),
        ObservationField("p2", "Pa", PRESSURE_SCALE_PA, 0.0, 10.0,
                         "cylinder-2 absolute pressure / 20 bar"),
        ObservationField("last_turning_point", "m", "tdc_amplitude", None, None,
                         "last turning point / TDC amplitude (0 before the first)"),
    ),
    "encoder": (_POSITION,),
    "rig": (
        _POSITION,
        _CURRENT,
        ObservationField("last_command", "-", 1.0, -1.0, 1.0,
                         "the previous step's clipped action (0 at reset), as commanded"),
    ),
}


def obs_index(observation: str, name: str) -> int | None:
    """Where field ``name`` sits in the observation (None: not observed)."""
    names = [f.name for f in OBSERVATIONS[observation]]
    return names.index(name) if name in names else None


def obs_size(observation: str) -> int:
    return len(OBSERVATIONS[observation])


def obs_scales(observation: str, si: Mapping[str, float]) -> np.ndarray:
    """The SI scale of each field for a plant (``si``: its parameters in SI)."""
    return np.array([si[f.scale] if isinstance(f.scale, str) else f.scale
                     for f in OBSERVATIONS[observation]])


def obs_bounds(observation: str, position_bound: float) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) float32 arrays; positions within +-position_bound (normalised)."""
    fields = OBSERVATIONS[observation]
    low = [-position_bound if f.low is None else f.low for f in fields]
    high = [position_bound if f.high is None else f.high for f in fields]
    return np.array(low, dtype=np.float32), np.array(high, dtype=np.float32)


def decode(observation: str, obs, si: Mapping[str, float]) -> dict[str, float]:
    """A normalised observation -> {field name: SI value}; a ValueError if its size is wrong."""
    o = np.asarray(obs, dtype=np.float64).reshape(-1)
    fields = OBSERVATIONS[observation]
    if o.size != len(fields):
        raise ValueError(f"the '{observation}' observation has {len(fields)} values, got "
                         f"{o.size}; make the environment with observation='{observation}'")
    return {f.name: float(v) for f, v in zip(fields, o * obs_scales(observation, si))}


def encode(observation: str, values: Mapping[str, float], si: Mapping[str, float]) -> np.ndarray:
    """{field name: SI value} -> the normalised float32 observation (every field needed)."""
    fields = OBSERVATIONS[observation]
    return (np.array([values[f.name] for f in fields])
            / obs_scales(observation, si)).astype(np.float32)
