"""Input checked at the edge: action shapes (single env, vector env, SB3 adapter), oversized
policy-file members, convert_policy without --trust, tune --resume of a folder it did not write."""

from __future__ import annotations

import json
import struct
import zipfile
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import lg_env  # noqa: F401  (registers the environments)
from lg_env.envs.vector import FreePistonStartVectorEnv

ROOT = Path(__file__).resolve().parents[1]
SHIPPED_POLICY = ROOT / "docs" / "policies" / "ppo_default_seed1.zip"


# --- actions ----------------------------------------------------------------------------------------
@pytest.mark.parametrize("action", [np.zeros((1, 1), np.float32), np.zeros((1, 1, 1), np.float32),
                                    np.zeros(2, np.float32), [[0.0]], np.zeros(0)])
def test_single_env_refuses_other_shapes(action):
    env = gym.make("FreePistonStart-v0").unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"must have shape \(1,\) or be a scalar, got shape "
                                         + str(np.shape(action)).replace("(", r"\(").replace(")", r"\)")):
        env.step(action)


@pytest.mark.parametrize("action", [np.array([0.5], np.float32), np.array([0.5]), [0.5], 0.5,
                                    np.float32(0.5), np.array(0.5), np.array([1])])
def test_single_env_takes_its_shape_and_scalars_alike(action):
    env, ref = gym.make("FreePistonStart-v0").unwrapped, gym.make("FreePistonStart-v0").unwrapped
    env.reset(seed=0), ref.reset(seed=0)
    value = float(np.asarray(action).reshape(-1)[0])
    for _ in range(5):
        obs = env.step(action)[0]
        want = ref.step(np.array([value], np.float32))[0]
    assert np.array_equal(obs, want)


def test_none_gets_its_own_message():
    env = gym.make("FreePistonStart-v0").unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"^action is None; expected a number or an array of "
                                         r"shape \(1,\)$"):
        env.step(None)
    denv = gym.make("FreePistonStart-v0", action_type="discrete").unwrapped
    denv.reset(seed=0)
    with pytest.raises(ValueError, match="^discrete action is None"):
        denv.step(None)
    vec = FreePistonStartVectorEnv(2)
    vec.reset(seed=0)
    with pytest.raises(ValueError, match=r"^actions is None; expected an array of shape \(2, 1\)$"):
        vec.step(None)


def test_discrete_action_is_a_scalar():
    env = gym.make("FreePistonStart-v0", action_type="discrete").unwrapped
    env.reset(seed=0)
    for good in (0, np.int64(2), np.array(1)):
        env.step(good)
    with pytest.raises(ValueError, match=r"must be a scalar \(shape \(\)\), got shape \(1,\)"):
        env.step(np.array([1]))


@pytest.mark.parametrize("n", [1, 2, 3])
def test_vector_env_takes_exactly_n_by_1(n):
    vec = FreePistonStartVectorEnv(n)
    vec.reset(seed=0)
    vec.step(np.zeros((n, 1), np.float32))
    for bad in (np.zeros(2), np.zeros(n), np.zeros((n, 1, 1)), np.zeros((2 * n, 1)), 0.0):
        with pytest.raises(ValueError, match=rf"must have shape \({n}, 1\), got shape"):
            vec.step(bad)
    disc = FreePistonStartVectorEnv(n, action_type="discrete")
    disc.reset(seed=0)
    disc.step(np.ones(n, dtype=np.int64))
    with pytest.raises(ValueError, match=rf"must have shape \({n},\), got shape \({n}, 1\)"):
        disc.step(np.ones((n, 1), dtype=np.int64))


def test_sb3_adapter_refuses_bad_shapes_at_the_call():
    pytest.importorskip("stable_baselines3")
    from lg_env.envs.sb3_vec import make_sb3_vec_env
    venv = make_sb3_vec_env("FreePistonStart-v0", n_envs=2, seed=0, monitor=False)
    venv.reset()
    for bad in (np.zeros(2), np.zeros((2, 1, 1)), None):
        with pytest.raises(ValueError, match=r"shape \(2, 1\)"):
            venv.step_async(bad)
    venv.step(np.zeros((2, 1), np.float32))


# --- policy files -----------------------------------------------------------------------------------
def _with_data(tmp_path: Path, data: bytes) -> Path:
    """The shipped policy with its `data` member replaced."""
    out = tmp_path / "policy.zip"
    with zipfile.ZipFile(SHIPPED_POLICY) as z, zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as o:
        for info in z.infolist():
            if info.filename == "data":
                o.writestr("data", data)
            else:
                o.writestr(info, z.read(info))
    return out


def test_an_inflating_member_is_refused_before_reading(tmp_path, monkeypatch):
    from freepistonstart.agents import policy_file
    record = json.loads(zipfile.ZipFile(SHIPPED_POLICY).read("data"))
    record["pad"] = "x" * (4 << 20)                 # valid JSON, 4 MiB, a few kB compressed
    path = _with_data(tmp_path, json.dumps(record).encode())
    assert path.stat().st_size < 1 << 20
    opened = []
    real_open = zipfile.ZipFile.open
    monkeypatch.setattr(zipfile.ZipFile, "open",
                        lambda self, name, *a, **k: opened.append(str(name)) or
                        real_open(self, name, *a, **k))
    with pytest.raises(policy_file.PolicyLoadError,
                       match=r"its data is larger than 1 MiB uncompressed, the most read; not read"):
        policy_file.read_policy(path)
    assert "data" not in opened


def test_a_member_whose_header_lies_is_read_only_up_to_the_cap(tmp_path, monkeypatch):
    from freepistonstart.agents import policy_file
    monkeypatch.setitem(policy_file.MAX_READ_BYTES, "data", 1 << 20)
    record = json.loads(zipfile.ZipFile(SHIPPED_POLICY).read("data"))
    record["pad"] = "x" * (3 << 20)
    path = _with_data(tmp_path, json.dumps(record).encode())
    raw = bytearray(path.read_bytes())
    central = raw.find(b"PK\x01\x02")                   # the central directory's entries
    while raw[central + 46:central + 50] != b"data" or struct.unpack_from("<H", raw, central + 28)[0] != 4:
        central = raw.find(b"PK\x01\x02", central + 4)
    struct.pack_into("<I", raw, central + 24, 1000)     # its uncompressed size: 1000 bytes
    path.write_bytes(bytes(raw))
    reads = []
    real_read = zipfile.ZipExtFile.read
    monkeypatch.setattr(zipfile.ZipExtFile, "read",
                        lambda self, n=-1: reads.append(n) or real_read(self, n))
    with pytest.raises(policy_file.PolicyLoadError):
        policy_file.read_policy(path)
    assert reads and all(0 < n <= (1 << 20) + 1 for n in reads)


def test_oversized_statistics_are_not_read(tmp_path):
    from freepistonstart.agents.policy_file import ObsNormalizer, PolicyLoadError
    stats = tmp_path / "p_vecnormalize.json"
    stats.write_text(json.dumps({"pad": "x" * (2 << 20)}))
    with pytest.raises(PolicyLoadError, match="larger than 1 MiB"):
        ObsNormalizer.read(stats)


def test_convert_policy_needs_trust(tmp_path, capsys):
    from freepistonstart.agents.convert_policy import main
    path = tmp_path / "p.zip"
    path.write_bytes(SHIPPED_POLICY.read_bytes())
    before = path.read_bytes()
    assert main([str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "unpickles" in err and "--trust" in err
    assert path.read_bytes() == before


# --- tune --resume -----------------------------------------------------------------------------------
class _CreatesFile:
    """Unpickling this creates the file ``path``: the stand-in for a payload that runs code."""

    def __init__(self, path: Path) -> None:
        self.path = str(path)

    def __reduce__(self):
        import builtins
        return builtins.open, (self.path, "w")


def test_tune_resumes_only_folders_it_wrote(tmp_path, capsys):
    import pickle

    from freepistonstart import tune
    planted = tmp_path / "ran"
    foreign = tmp_path / "theirs"
    foreign.mkdir()
    (foreign / "tuner.pkl").write_bytes(pickle.dumps(_CreatesFile(planted)))
    assert tune.main(["--out", str(tmp_path), "--run-name", "theirs", "--resume"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and f"no {tune.MARKER}" in err and "unpickles" in err
    assert not planted.exists()
    (foreign / tune.MARKER).symlink_to(tmp_path / "elsewhere.json")
    (tmp_path / "elsewhere.json").write_text(json.dumps({"format": tune.MARKER_FORMAT}))
    assert tune.main(["--out", str(tmp_path), "--run-name", "theirs", "--resume"]) == 2
    assert "a link" in capsys.readouterr().err
    assert not planted.exists()


@pytest.mark.parametrize("name", ["../x", "/tmp/x", ".."])
def test_tune_run_name_is_one_folder_name(tmp_path, capsys, name):
    from freepistonstart import tune
    assert tune.main(["--out", str(tmp_path), "--run-name", name]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--run-name must be one plain folder name" in err


def test_the_docs_bad_input_table_says_what_the_envs_raise():
    """The action rows of docs/guide/security.md's table, run: each message is the one raised."""
    import re
    vec = FreePistonStartVectorEnv(4)
    envs = {"env": gym.make("FreePistonStart-v0").unwrapped,
            "discrete env": gym.make("FreePistonStart-v0", action_type="discrete").unwrapped,
            "vector env": vec, "vector env, N = 4": vec}
    for env in envs.values():
        env.reset(seed=0)
    page = (ROOT / "docs" / "guide" / "security.md").read_text()
    rows = re.findall(r"^\| (?:(discrete env|vector env(?:, N = 4)?): )?`((?:env\.)?step\((.*)\))` "
                      r"\| `ValueError: (.*)` \|$", page, flags=re.M)
    assert len(rows) >= 14
    for which, _, arg, message in rows:
        env = envs[which or "env"]
        with pytest.raises(ValueError) as err:
            env.step(eval(arg, {"np": np}))
        assert str(err.value) == message
