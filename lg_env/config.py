"""Plant configuration: load, validate and convert the parameter table.

Parameters live in YAML (``configs/plant/paper.yaml``) in engineers' units (mm, bar, A, ...),
each with its unit, valid range and source. This module is the only place that converts them to
SI and packs them into the flat float64 array that the compiled physics core reads
(:mod:`lg_env.plant.layout`). Validation errors name the field and its valid range.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache
from importlib import resources
from pathlib import Path
from types import MappingProxyType
from typing import Any, Mapping

import numpy as np
import yaml

from lg_env.plant import layout

# Engineers' unit -> factor to SI.
UNIT_TO_SI: dict[str, float] = {
    "mm": 1e-3,
    "mm^2": 1e-6,
    "kg": 1.0,
    "-": 1.0,
    "bar": 1e5,
    "K": 1.0,
    "J/(kg K)": 1.0,
    "N": 1.0,
    "N s/m": 1.0,
    "N/A": 1.0,
    "ohm": 1.0,
    "mH": 1e-3,
    "A": 1.0,
    "V": 1.0,
    "ms": 1e-3,
    "us": 1e-6,
}

# The order here is the order of the first entries of the packed array (layout.P_*).
PARAMETER_NAMES: tuple[str, ...] = layout.PARAMETER_NAMES

DEFAULT_PLANT_FILE = "plant/paper.yaml"


def configs_dir() -> Path:
    """The shipped ``configs/`` folder: the package ``lg_env._configs`` (pyproject.toml maps it
    onto the checkout's ``configs/``, which has an ``__init__.py`` so that it is a real folder)."""
    try:
        root = resources.files("lg_env._configs")
    except ModuleNotFoundError:                     # a source tree on sys.path, not installed
        root = Path(__file__).resolve().parents[1] / "configs"
    if not isinstance(root, Path) or not (root / DEFAULT_PLANT_FILE).is_file():
        raise RuntimeError(f"the shipped plant config {DEFAULT_PLANT_FILE} is missing from "
                           f"{root!r}: reinstall FreePistonStart from a complete checkout")
    return root


@dataclass(frozen=True)
class Parameter:
    """One row of the parameter table, in engineers' units."""

    name: str
    value: float
    unit: str
    low: float
    high: float
    source: str
    estimate: bool

    @property
    def si(self) -> float:
        return self.value * UNIT_TO_SI[self.unit]


@dataclass(frozen=True)
class PlantConfig:
    """A validated parameter set. ``values`` are engineers' units; ``si`` the same in SI."""

    parameters: dict[str, Parameter]
    path: str = ""
    overrides: dict[str, float] = field(default_factory=dict)

    @property
    def values(self) -> dict[str, float]:
        return {n: p.value for n, p in self.parameters.items()}

    @property
    def si(self) -> dict[str, float]:
        return {n: p.si for n, p in self.parameters.items()}

    def ranges(self) -> dict[str, tuple[float, float]]:
        return {n: (p.low, p.high) for n, p in self.parameters.items()}

    def replace(self, **overrides: float) -> "PlantConfig":
        """A new config with some values changed (validated like a user override)."""
        merged = dict(self.overrides)
        merged.update(overrides)
        return _build(self.parameters, merged, self.path)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-able record: every value with unit, source and range (for result files)."""
        return {
            n: {"value": p.value, "unit": p.unit, "range": [p.low, p.high],
                "source": p.source, "estimate": p.estimate}
            for n, p in self.parameters.items()
        }

    def pack(self) -> np.ndarray:
        """The float64 array the compiled core reads (SI, plus derived constants)."""
        return layout.pack_parameters(self.si)


def _check_value(name: str, value: Any, unit: str, low: float, high: float) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ValueError(
            f"plant parameter '{name}' must be a number in [{low}, {high}] {unit}, got {value!r}")
    v = float(value)
    if not math.isfinite(v) or not (low <= v <= high):
        raise ValueError(
            f"plant parameter '{name}' = {v} {unit} is outside its valid range [{low}, {high}] {unit}")
    return v


def _parse_table(raw: Mapping[str, Any], path: str) -> dict[str, Parameter]:
    if not isinstance(raw, Mapping) or "parameters" not in raw:
        raise ValueError(f"{path}: a plant config needs a top-level 'parameters' mapping")
    table = raw["parameters"]
    missing = [n for n in PARAMETER_NAMES if n not in table]
    unknown = [n for n in table if n not in PARAMETER_NAMES]
    if missing:
        raise ValueError(f"{path}: missing plant parameters {missing}")
    if unknown:
        raise ValueError(f"{path}: unknown plant parameters {unknown}; known: {list(PARAMETER_NAMES)}")
    out: dict[str, Parameter] = {}
    for name in PARAMETER_NAMES:
        row = table[name]
        for key in ("value", "unit", "range", "source", "estimate"):
            if key not in row:
                raise ValueError(f"{path}: parameter '{name}' lacks '{key}'")
        unit = row["unit"]
        if unit not in UNIT_TO_SI:
            raise ValueError(f"{path}: parameter '{name}' has unknown unit {unit!r}; known: {list(UNIT_TO_SI)}")
        low, high = (float(b) for b in row["range"])
        value = _check_value(name, row["value"], unit, low, high)
        out[name] = Parameter(name, value, unit, low, high, str(row["source"]), bool(row["estimate"]))
    return out


def _build(base: Mapping[str, Parameter], overrides: Mapping[str, Any], path: str) -> PlantConfig:
    params = dict(base)
    clean: dict[str, float] = {}
    for name, value in overrides.items():
        if name not in params:
            raise ValueError(
                f"unknown plant parameter '{name}'; known: {', '.join(PARAMETER_NAMES)}")
        p = params[name]
        v = _check_value(name, value, p.unit, p.low, p.high)
        params[name] = Parameter(name, v, p.unit, p.low, p.high,
                                 f"user override (was {p.value} {p.unit}: {p.source})", p.estimate)
        clean[name] = v
    _check_consistency(params)
    return PlantConfig(params, path, clean)


def _check_consistency(p: Mapping[str, Parameter]) -> None:
    """Cross-field rules that a per-field range cannot express."""
    stroke = 2 * p["tdc_amplitude"].value
    port = p["exhaust_port_from_bdc"].value
    if not port < stroke:
        raise ValueError(
            f"plant parameter 'exhaust_port_from_bdc' = {port} mm must lie inside the stroke "
            f"(0, {stroke}) mm (2 x tdc_amplitude)")
    gap, clearance = p["head_gap"].value, p["clearance_length"].value
    if not gap < clearance:
        raise ValueError(
            f"plant parameter 'head_gap' = {gap} mm must be smaller than clearance_length = "
            f"{clearance} mm (the gas volume at head contact must stay positive)")


def read_yaml(path: Path, what: str) -> Any:
    """The parsed YAML file; a ValueError naming the file if it is missing or not YAML."""
    if not path.is_file():
        raise ValueError(f"{what} file not found: {path}")
    try:
        return yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ValueError(f"{path} is not valid YAML: {str(exc).splitlines()[0]}") from None


def load_plant_config(path: str | Path | None = None,
                      overrides: Mapping[str, Any] | None = None) -> PlantConfig:
    """Load a plant YAML (default: the shipped paper calibration) and apply overrides.

    ``overrides`` are in the file's engineers' units, e.g. ``{"translator_mass": 5.5}``.
    """
    if path is None:
        path = configs_dir() / DEFAULT_PLANT_FILE
    path = Path(path)
    try:
        stamp = path.stat()
    except OSError:
        stamp = None
    if stamp is None:
        base = _parse_table(read_yaml(path, "plant config"), str(path))  # the error names it
    else:
        base = _parsed_table(str(path), stamp.st_mtime_ns, stamp.st_size)
    return _build(base, dict(overrides or {}), str(path))


@lru_cache(maxsize=8)
def _parsed_table(path: str, mtime_ns: int, size: int) -> Mapping[str, Parameter]:
    """The parsed parameter table of a file, by path and modification stamp: parsing the YAML
    was 99 % of gym.make's 0.13 s, and evaluate.py and the oracle make thousands of envs. An
    edited file has another stamp and is read again. Parameters are frozen; callers copy the
    mapping before changing it."""
    return MappingProxyType(_parse_table(read_yaml(Path(path), "plant config"), path))


def markdown_table(config: PlantConfig) -> str:
    """The parameter table as markdown (``python -m lg_env.paper.parameter_table``)."""
    rows = ["| parameter | value | unit | valid range | estimate | source |",
            "|---|---|---|---|---|---|"]
    for p in config.parameters.values():
        rows.append(f"| {p.name} | {p.value:g} | {p.unit} | {p.low:g} - {p.high:g} | "
                    f"{'yes' if p.estimate else 'no'} | {p.source} |")
    return "\n".join(rows)
