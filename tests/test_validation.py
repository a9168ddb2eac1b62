"""The calibrated plant against the seed paper's targets (the functions behind lg_env.paper.reproduction).

Each test asserts one paper target with the tolerance of lg_env/paper/reproduction.py. One target is not
met by the model and is marked as a strict expected failure with the reason: if a change ever
makes it pass, the marker must go (strict=True turns an unexpected pass into a failure).
"""

import json
import math

import pytest

from lg_env.paper import calibrate as C
from lg_env.paper import reproduction as V
from lg_env.config import load_plant_config


@pytest.fixture(scope="module")
def cfg():
    return load_plant_config()


@pytest.fixture(scope="module")
def runs(cfg):
    return V.fig13_data(cfg)


def _by_name(targets):
    return {t["target"]: t for t in targets}


def test_fig9_blow_by_reduction_28_percent(cfg):
    t = V.fig9_targets(cfg)[0]
    assert abs(t["model"] - 28.0) <= 3.0
    assert t["pass"]


def test_fig9_ideal_peak_on_the_figure_scale(cfg):
    t = V.fig9_targets(cfg)[1]
    assert 16.0 <= t["model"] <= 17.0
    assert t["pass"]


@pytest.fixture(scope="module")
def fig12(cfg):
    return V.fig12_targets(cfg)


def test_fig12_required_force_grows_with_speed(fig12):
    peaks = fig12[0]["model"]
    assert len(peaks) == 4 and all(b > a for a, b in zip(peaks, peaks[1:]))
    assert fig12[0]["pass"]


@pytest.mark.xfail(strict=True, reason=(
    "known model limit: with orifice blow-by fitted to Fig. 9 (28 % at 440 cycles/min) the "
    "240 cycles/min single stroke needs ~4.0 kN, not > 5 kN; 5 kN would need leak_area "
    "~1.3 mm^2, i.e. ~18 % in Fig. 9 (see validation.json notes)"))
def test_fig12_peak_exceeds_5kN_at_240cpm(fig12):
    assert fig12[1]["model"] > 5000.0


def test_fig12_shortfall_is_reported(fig12):
    """The miss is reported with its size, not hidden."""
    t = fig12[1]
    assert not t["pass"] and "short by" in t["notes"] and "leak_area" in t["notes"]


def test_fig13_all_forces_reach_full_amplitude(cfg, runs):
    for F, r in runs.items():
        assert math.isfinite(r.reach_time_s), f"{F} N never reaches 34.5 mm"
        assert r.reach_amplitude_mm >= 34.5
    assert V.fig13_targets(cfg, runs)[0]["pass"]


@pytest.mark.parametrize("force, window", [(280.0, 1.0), (300.0, 1.0), (350.0, 0.5), (400.0, 0.5)])
def test_fig13_reach_time_within_the_plot(runs, force, window):
    assert runs[force].reach_time_s <= window


def test_fig13_more_force_sooner(cfg, runs):
    times = [runs[F].reach_time_s for F in C.FIG13_FORCES]
    assert all(b < a for a, b in zip(times, times[1:]))
    assert all(t["pass"] for t in V.fig13_targets(cfg, runs))


def test_sec5_frequency_25_hz_at_full_amplitude(cfg, runs):
    for F, r in runs.items():
        assert abs(r.frequency_hz - 25.0) <= 2.0, f"{F} N: {r.frequency_hz:.2f} Hz"
    assert all(t["pass"] for t in V.sec5_targets(cfg, runs))


# --- the shipped values are what the calibration rule gives (to their rounding) --------------
def test_leak_area_is_the_fig9_fit(cfg):
    assert C.fit_leak_area(cfg) == pytest.approx(cfg.values["leak_area"], abs=6e-4)


def test_mass_is_the_sec5_fit(cfg):
    assert C.mean_frequency(cfg) == pytest.approx(C.TARGET_FREQUENCY_HZ, abs=0.02)


def test_friction_is_the_fig13_fit(cfg):
    """280 N reaches full amplitude at 0.75 s (0.1 N of friction moves it by ~5 ms)."""
    assert C.reach_time(cfg, 280.0) == pytest.approx(C.FRICTION_TARGET_TIME, abs=0.01)


def test_validate_without_matplotlib_says_what_to_do(monkeypatch, tmp_path, capsys):
    """No matplotlib (the environment-only install): one line naming the extra, exit 2; with
    --no-plots the targets are still written."""
    import importlib.util
    from lg_env.paper import reproduction as V
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "matplotlib" else real(name, *a))
    assert V.main(["--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert "matplotlib" in err and "--no-plots" in err and "\n" not in err
    assert V.main(["--out", str(tmp_path), "--no-plots"]) == 0
    record = json.loads((tmp_path / "validation.json").read_text())
    assert record["figures"] == [] and record["total"] == 14
