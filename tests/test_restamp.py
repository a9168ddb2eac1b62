"""lg_env.optimal.restamp: a refactor carries the shipped solutions only if every number holds."""

import copy
import json

import pytest

from lg_env.optimal import restamp
from lg_env.optimal.solutions import DATA_FILE, load_file


def _small_file(tmp_path, tamper=None):
    data = load_file(DATA_FILE)
    keep = {}
    for scenario in ("nominal", "bus_60v"):     # one start, and (at 60 V) one without a start
        entries = data["scenarios"][scenario]
        seed = next(s for s, e in entries.items()
                    if (e["actions"] is None) == (scenario == "bus_60v"))
        keep[scenario] = {seed: copy.deepcopy(entries[seed])}
    for entry in keep["nominal"].values():
        entry["fingerprint"]["code"] = "0" * 64          # as after a refactor: stale hash
        if tamper:
            tamper(entry)
    path = tmp_path / "solutions.json"
    path.write_text(json.dumps({"scenarios": keep}))
    return path


def test_unchanged_numbers_are_restamped(tmp_path):
    path = _small_file(tmp_path)
    assert restamp.restamp(path, say=lambda m: None)
    data = json.loads(path.read_text())
    from lg_env.optimal.provenance import code_hash
    assert all(e["fingerprint"]["code"] == code_hash()
               for entries in data["scenarios"].values() for e in entries.values())
    assert data["restamped"]["entries_checked"] == 2


def test_a_moved_number_writes_nothing(tmp_path):
    def later(entry):
        entry["t_opt_s"] += 1e-3          # the replay no longer ends at the stored time
    path = _small_file(tmp_path, later)
    before = path.read_text()
    said = []
    assert not restamp.restamp(path, say=said.append)
    assert path.read_text() == before
    assert any("replay time_s" in m for m in said) and any("regenerate" in m for m in said)


def test_a_moved_bound_writes_nothing(tmp_path):
    def bound(entry):
        entry["t_lower_bound_s"] *= 1.0 + 1e-9      # small, but far above rounding
    path = _small_file(tmp_path, bound)
    assert not restamp.restamp(path, say=lambda m: None)


def test_rounding_across_cpus_is_not_a_difference(tmp_path):
    # Another CPU's numpy kernels move the last bits (measured: up to 3.7e-16 relative); the
    # stored numbers are kept as they were, not replaced by this machine's.
    def ulps(entry):
        entry["t_lower_bound_s"] *= 1.0 + 4e-16
        entry["energy_shaping_t_s"] *= 1.0 - 4e-16
    path = _small_file(tmp_path, ulps)
    stored = json.loads(path.read_text())["scenarios"]["nominal"]
    assert restamp.restamp(path, say=lambda m: None)
    assert json.loads(path.read_text())["scenarios"]["nominal"].keys() == stored.keys()
    for seed, entry in json.loads(path.read_text())["scenarios"]["nominal"].items():
        assert entry["t_lower_bound_s"] == stored[seed]["t_lower_bound_s"]
        assert entry["energy_shaping_t_s"] == stored[seed]["energy_shaping_t_s"]


def test_same_is_equality_but_for_rounding():
    assert restamp.same(0.074, 0.074 * (1 + 4e-16)) and restamp.same(None, None)
    assert restamp.same(3, 3) and not restamp.same(3, 4)
    assert not restamp.same(0.074, 0.074 * (1 + 1e-9)) and not restamp.same(None, 0.074)


def test_rebound_stores_the_recomputed_bound_and_gap(tmp_path):
    def bound(entry):
        entry["t_lower_bound_s"] *= 1.0 + 1e-9
    path = _small_file(tmp_path, bound)
    shipped = load_file(DATA_FILE)["scenarios"]["nominal"]     # what the code recomputes
    assert restamp.restamp(path, say=lambda m: None, rebound=True)
    data = json.loads(path.read_text())
    for seed, entry in data["scenarios"]["nominal"].items():
        assert restamp.same(entry["t_lower_bound_s"], shipped[seed]["t_lower_bound_s"])
        assert entry["gap"] == entry["t_opt_s"] / entry["t_lower_bound_s"]
    assert data["restamped"]["lower_bounds_recomputed"] == {"nominal": 1}


def test_regenerate_solves_only_the_named_scenarios(tmp_path, capsys):
    """--scenarios limits the solving: with the shipped entries current, nothing is solved and
    the other scenarios are never looked at; an unknown name is one line naming the valid ones."""
    from lg_env.optimal.regenerate import main as regenerate
    from lg_env.optimal.solutions import DATA_FILE
    out = tmp_path / "solutions.json"
    out.write_bytes(DATA_FILE.read_bytes())
    assert regenerate(["--only", "solutions", "--scenarios", "bus_60v", "--out", str(out)]) == 0
    assert "solutions: 0 episodes to solve" in capsys.readouterr().err
    with pytest.raises(SystemExit) as stop:
        regenerate(["--only", "solutions", "--scenarios", "square_wav", "--out", str(out)])
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert "unknown square_wav; valid: nominal, randomized, square_wave" in err
