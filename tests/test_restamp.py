"""freepistonstart.oracle.restamp: a refactor carries the shipped solutions only if every number holds."""

import copy
import json

import pytest

from freepistonstart.oracle import restamp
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
    from freepistonstart.oracle.regenerate import main as regenerate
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


def _as_before_the_state_grew(entry, scenario, seed, k):
    """The entry's episode hash as it was when the state had k fewer slots (zero at reset)."""
    from lg_env.optimal.episode import make_episode
    from lg_env.optimal.provenance import episode_hash
    from lg_env.scenarios import SCENARIOS
    spec = SCENARIOS[scenario]
    kwargs = dict(spec.oracle_env_kwargs or {})
    ep = make_episode(spec.env_id, int(seed), kwargs)
    entry["fingerprint"]["episode"] = episode_hash(spec.env_id, kwargs, ep.S0[:-k], ep.P, ep.T)
    ep.env.close()


def test_added_state_slots_carry_an_episode_only_when_the_rest_hashes_as_stored(tmp_path):
    """After the state grew by k slots at its end, --added-state k accepts an entry whose start
    state without them hashes as stored, writes the new episode hash, and refuses one that
    does not; without the option every such entry is refused."""
    path = _small_file(tmp_path)
    data = json.loads(path.read_text())
    for scenario, entries in data["scenarios"].items():
        for seed, entry in entries.items():
            _as_before_the_state_grew(entry, scenario, seed, 4)
    path.write_text(json.dumps(data))
    said = []
    assert not restamp.restamp(path, say=said.append, write=False)
    assert any("episode arrays" in m for m in said)
    assert not restamp.restamp(path, say=lambda m: None, added_state=3)   # the wrong count
    assert restamp.restamp(path, say=lambda m: None, added_state=4)
    assert json.loads(path.read_text())["restamped"]["command"].endswith("--added-state 4")
    assert restamp.restamp(path, say=lambda m: None)      # the new hashes: plain restamp holds
