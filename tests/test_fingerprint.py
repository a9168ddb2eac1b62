"""Every registered id reproduces its committed trajectory fingerprint (Gymnasium's rule).

lg_env/envs/data/fingerprints.json records, per registered id, a few reset seeds under fixed
action rules (two open-loop sequences and a closed-loop pump defined in
lg_env/envs/fingerprint.py, not in a starter, so improving a starter moves nothing): steps,
ending, outcome, readable values and a SHA-256 of every observation, reward and a fixed set of
info values. The single env and the batched env must both reproduce it bit for bit.

The rule: a change that moves a fingerprint registers the next version of that id (e.g.
``FreePistonStart-v1``, a new entry in lg_env/scenarios.py) and keeps the old id reproducing
its committed fingerprint; the new id is recorded with
``python -m lg_env.envs.fingerprint --write --id NEW-ID``. ``--write`` refuses to replace an
existing id's entry unless that id is named with ``--force-id``: re-writing an entry to make
this test pass breaks the promise a released id makes.
"""

from __future__ import annotations

import json

import pytest

import lg_env
from lg_env.envs import fingerprint as fp

COMMITTED = fp.load()
ENTRIES = COMMITTED["fingerprints"]


def _moved(env_id: str, runs: list[dict], what: str) -> str:
    lines = fp.differences(ENTRIES[env_id], runs)
    return (f"{env_id} ({what}) no longer reproduces its committed fingerprint:\n  "
            + "\n  ".join(lines) + "\n" + fp.RULE_TEXT)


def test_the_file_lists_exactly_the_registered_ids():
    missing = [i for i in lg_env.ENV_IDS if i not in ENTRIES]
    assert not missing, (
        f"registered id(s) without a committed fingerprint: {', '.join(missing)}; record them, "
        "and only them, with: " + "; ".join(
            f"python -m lg_env.envs.fingerprint --write --id {i}" for i in missing))
    gone = [i for i in ENTRIES if i not in lg_env.ENV_IDS]
    assert not gone, (
        f"id(s) with a committed fingerprint that are no longer registered: {', '.join(gone)}. "
        "A released id stays registered and keeps its behaviour (gym.make of it is what users "
        "were promised); register it again in lg_env/scenarios.py.")


def test_the_protocol_is_the_committed_one():
    assert COMMITTED["protocol"] == fp.PROTOCOL, (
        "the fingerprint protocol (seeds, rules, hashed values) in lg_env/envs/fingerprint.py "
        "is not the one the committed fingerprints were made with: restore it")


@pytest.mark.parametrize("env_id", list(lg_env.ENV_IDS))
def test_single_env_reproduces_its_fingerprint(env_id):
    if env_id not in ENTRIES:
        pytest.fail(f"{env_id} has no committed fingerprint: python -m "
                    f"lg_env.envs.fingerprint --write --id {env_id}")
    runs = fp.fingerprint(env_id)
    assert runs == ENTRIES[env_id], _moved(env_id, runs, "gym.make")


@pytest.mark.parametrize("env_id", list(lg_env.ENV_IDS))
def test_batched_env_reproduces_the_fingerprint(env_id):
    if env_id not in ENTRIES:
        pytest.fail(f"{env_id} has no committed fingerprint: python -m "
                    f"lg_env.envs.fingerprint --write --id {env_id}")
    runs = fp.vector_fingerprint(env_id)
    assert runs == ENTRIES[env_id], _moved(env_id, runs, "gym.make_vec")


def test_fingerprints_tell_the_rules_and_seeds_apart():
    # Each run hashes something of its own (a rule or seed that collapsed onto another would
    # freeze less than it seems); the pump ends episodes, the open-loop rules mostly truncate.
    hashes = [run["sha256"] for runs in ENTRIES.values() for run in runs]
    assert len(set(hashes)) == len(hashes)
    ends = {(run["rule"], run["terminated"]) for runs in ENTRIES.values() for run in runs}
    assert ("pump", True) in ends and ("random", False) in ends


def test_write_refuses_to_replace_an_entry_that_moved(tmp_path):
    env_id = "FreePistonStartSquareWave-v0"
    path = tmp_path / "fingerprints.json"
    data = json.loads(json.dumps(COMMITTED))
    data["fingerprints"][env_id][4]["sha256"] = "0" * 64      # as if the env had moved
    data["fingerprints"][env_id][4]["steps"] += 1
    path.write_text(json.dumps(data))

    with pytest.raises(ValueError, match=f"{env_id}: its fingerprint moved.*steps.*next version"):
        fp.write([env_id], path=path)
    assert json.loads(path.read_text()) == data                # nothing written
    with pytest.raises(ValueError, match=f"{env_id}: its fingerprint moved"):
        fp.write([env_id, "FreePistonStartRig-v0"], force_ids=["FreePistonStartRig-v0"],
                 path=path)
    assert json.loads(path.read_text()) == data

    report = fp.write(None, force_ids=[env_id], path=path)
    assert any(line.startswith(f"{env_id}: replaced (--force-id)") for line in report)
    assert json.loads(path.read_text())["fingerprints"] == ENTRIES


def test_write_records_only_the_ids_without_an_entry(tmp_path, monkeypatch):
    path = tmp_path / "fingerprints.json"
    data = json.loads(json.dumps(COMMITTED))
    new_id = "FreePistonStart60V-v0"
    del data["fingerprints"][new_id]                           # as if newly registered
    data["fingerprints"]["FreePistonStartOld-v0"] = []         # released, no longer registered
    path.write_text(json.dumps(data))
    computed = []
    real = fp.fingerprint
    monkeypatch.setattr(fp, "fingerprint", lambda i: computed.append(i) or real(i))

    report = fp.write(path=path)
    assert computed == [new_id]
    assert f"{new_id}: recorded (9 runs)" in report
    assert "FreePistonStartOld-v0: has an entry but is not registered (kept)" in report
    written = json.loads(path.read_text())["fingerprints"]
    assert written[new_id] == ENTRIES[new_id] and written["FreePistonStartOld-v0"] == []
    assert fp.write(path=path)[-1] == "every registered id has an entry: nothing to record"


def test_command_line_errors(capsys):
    with pytest.raises(SystemExit):
        fp.main(["--check", "--force-id", "FreePistonStart-v0"])
    assert "--force-id needs --write" in capsys.readouterr().err
    assert fp.main(["--check", "--id", "NoSuchEnv-v0"]) == 2
    assert "not a registered id: NoSuchEnv-v0" in capsys.readouterr().err
