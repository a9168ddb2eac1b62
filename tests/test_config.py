"""The parameter table: shipped values, validation errors that name the field and its range."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest
import yaml

from lg_env.config import PARAMETER_NAMES, configs_dir, load_plant_config
from lg_env.plant import layout

PAPER_YAML = configs_dir() / "plant" / "paper.yaml"


@pytest.fixture(scope="module")
def cfg():
    return load_plant_config()


def test_shipped_table_is_complete_and_inside_its_ranges(cfg):
    assert list(cfg.parameters) == list(PARAMETER_NAMES)
    for name, p in cfg.parameters.items():
        assert p.low <= p.value <= p.high, name
        assert p.unit and p.source, name
    json.dumps(cfg.to_dict())                               # a result file can record it


def test_paper_values_and_fitted_sources(cfg):
    v = cfg.values
    assert (v["bore"], v["tdc_amplitude"], v["polytropic_index"]) == (76.0, 34.5, 1.38)
    assert (v["force_constant"], v["current_limit"]) == (24.2, 34.0)
    for name, fig in (("leak_area", "Fig. 9"), ("translator_mass", "sec. V"),
                      ("coulomb_friction", "Fig. 13")):
        src = cfg.parameters[name].source
        assert "python -m lg_env.paper.calibrate" in src and fig in src, name
        assert cfg.parameters[name].estimate


def test_si_and_pack(cfg):
    P = cfg.pack()
    assert P.shape == (layout.N_PARAMS,)
    assert P[layout.P_BORE] == pytest.approx(0.076)
    assert P[layout.P_AREA] == pytest.approx(math.pi / 4 * 0.076 ** 2)
    assert P[layout.P_XPORT] == pytest.approx(-0.0105)        # port 24 mm above BDC at -34.5 mm
    assert P[layout.P_LEAK] == pytest.approx(cfg.values["leak_area"] * 1e-6)
    assert P[layout.P_H] == pytest.approx(cfg.values["substep"] * 1e-6)


@pytest.mark.parametrize("overrides, field, rng", [
    ({"translator_mass": 0.0}, "translator_mass", "[1.0, 20.0]"),
    ({"translator_mass": -5.0}, "translator_mass", "[1.0, 20.0]"),
    ({"leak_area": -0.1}, "leak_area", "[0.0, 50.0]"),
    ({"coulomb_friction": float("nan")}, "coulomb_friction", "[0.0, 1000.0]"),
    ({"bus_voltage": float("inf")}, "bus_voltage", "[12.0, 600.0]"),
    ({"bore": "76"}, "bore", "[40.0, 150.0]"),
    ({"bore": None}, "bore", "[40.0, 150.0]"),
    ({"bore": True}, "bore", "[40.0, 150.0]"),
    ({"substep": 1000.0}, "substep", "[1.0, 500.0]"),
    ({"exhaust_port_from_bdc": 70.0}, "exhaust_port_from_bdc", "[1.0, 60.0]"),
])
def test_invalid_value_names_the_field_and_range(cfg, overrides, field, rng):
    with pytest.raises(ValueError) as e:
        cfg.replace(**overrides)
    assert field in str(e.value) and rng in str(e.value)
    with pytest.raises(ValueError):
        load_plant_config(overrides=overrides)


def test_port_outside_the_stroke(cfg):
    with pytest.raises(ValueError, match=r"exhaust_port_from_bdc.*inside the stroke \(0, 40.0\)"):
        cfg.replace(tdc_amplitude=20.0, exhaust_port_from_bdc=45.0)


def test_head_gap_must_be_inside_the_clearance(cfg):
    with pytest.raises(ValueError, match="head_gap.*clearance_length"):
        cfg.replace(head_gap=7.0)                     # clearance 6.8 mm
    with pytest.raises(ValueError, match="head_gap"):
        cfg.replace(head_gap=6.8)                     # equal is not allowed either
    cfg.replace(head_gap=6.7)


def test_stiff_electrics_are_split_not_refused(cfg):
    """The integrator splits a substep into P_NSPLIT RK4 steps so that h (1/tau_i + R/L) stays
    <= STIFF_HL: 1 for the shipped plant (0.45), more for stiff corners of the valid ranges,
    which the config accepts (a single RK4 step there gives NaN or a wrong steady state)."""
    assert cfg.pack()[layout.P_NSPLIT] == 1.0
    stiff = cfg.replace(current_loop_time_constant=0.05)             # 0.2 ms x 20250 /s = 4.05
    assert stiff.pack()[layout.P_NSPLIT] == 9.0
    worst = cfg.replace(phase_inductance=0.05, phase_resistance=10.0, substep=500.0,
                        current_loop_time_constant=0.05)
    n = worst.pack()[layout.P_NSPLIT]
    assert 500e-6 / n * (1 / 0.05e-3 + 10.0 / 0.05e-3) <= layout.STIFF_HL < 500e-6 / (n - 1) * (
        1 / 0.05e-3 + 10.0 / 0.05e-3)

def test_unknown_parameter_lists_the_known_ones(cfg):
    with pytest.raises(ValueError, match="unknown plant parameter 'mass'.*translator_mass"):
        cfg.replace(mass=5.0)


def _write(tmp_path, mutate):
    raw = yaml.safe_load(PAPER_YAML.read_text())
    mutate(raw)
    path = tmp_path / "plant.yaml"
    path.write_text(yaml.safe_dump(raw))
    return path


def test_bad_files(tmp_path):
    with pytest.raises(ValueError, match="unknown plant parameters.*'spring_rate'"):
        load_plant_config(_write(tmp_path, lambda r: r["parameters"].update(
            spring_rate={"value": 1.0, "unit": "-", "range": [0, 2], "source": "x",
                         "estimate": True})))
    with pytest.raises(ValueError, match="missing plant parameters.*leak_area"):
        load_plant_config(_write(tmp_path, lambda r: r["parameters"].pop("leak_area")))
    with pytest.raises(ValueError, match="translator_mass.*outside its valid range"):
        load_plant_config(_write(tmp_path, lambda r: r["parameters"]["translator_mass"].update(
            value=-1.0)))
    with pytest.raises(ValueError, match="not found"):
        load_plant_config(tmp_path / "nope.yaml")


def test_replace_keeps_the_source_trail(cfg):
    c = cfg.replace(translator_mass=5.5)
    assert c.values["translator_mass"] == 5.5
    assert c.parameters["translator_mass"].source.startswith("user override (was ")
    assert cfg.values["translator_mass"] != 5.5                  # the original is untouched
    assert np.isfinite(c.pack()).all()


@pytest.mark.parametrize("module", ["lg_env.paper.reproduction", "lg_env.paper.calibrate"])
def test_scripts_fail_with_one_line_and_exit_2(tmp_path, module):
    bad = _write(tmp_path, lambda r: r["parameters"]["leak_area"].update(value=-3.0))
    res = subprocess.run([sys.executable, "-m", module, "--out", str(tmp_path / "out"),
                          "--config", str(bad)], capture_output=True, text=True, timeout=300)
    assert res.returncode == 2
    assert "Traceback" not in res.stderr
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "leak_area" in lines[0]


def test_calibration_writes_only_the_fitted_value_and_source_lines(tmp_path):
    from lg_env.paper.calibrate import write_config
    path = tmp_path / "plant.yaml"
    path.write_text(PAPER_YAML.read_text())
    write_config(path, {"leak_area": 3.0, "translator_mass": 6.0, "coulomb_friction": 100.0})
    before, after = PAPER_YAML.read_text().splitlines(), path.read_text().splitlines()
    assert len(before) == len(after)
    changed = [(a, b) for a, b in zip(before, after) if a != b]
    assert all(b.startswith(("    value:", "    source:")) for _, b in changed)
    assert sum(b.startswith("    value:") for _, b in changed) <= 3
    c = load_plant_config(path)
    assert (c.values["leak_area"], c.values["translator_mass"], c.values["coulomb_friction"]) \
        == (3.0, 6.0, 100.0)
    assert c.ranges() == load_plant_config().ranges()


def test_an_edited_plant_file_is_read_again(tmp_path):
    """load_plant_config caches the parsed file by its modification stamp: an edit shows."""
    import os
    src = configs_dir() / "plant" / "paper.yaml"
    path = tmp_path / "plant.yaml"
    text = src.read_text()
    path.write_text(text)
    first = load_plant_config(path).values["translator_mass"]
    assert load_plant_config(path).values["translator_mass"] == first      # from the cache
    edited = text.replace(f"value: {first}", "value: 4.9", 1)
    assert edited != text
    path.write_text(edited)
    stat = path.stat()
    os.utime(path, ns=(stat.st_atime_ns, stat.st_mtime_ns + 1_000_000))   # a later edit
    assert load_plant_config(path).values["translator_mass"] == 4.9
