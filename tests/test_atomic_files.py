"""Writes that cannot be half done (lg_env.tools.atomic_files), output locations tried before any
work, corrupt records reported in one line, and --overwrite removing only what the project
wrote (lg_env.tools.run_folder's manifest)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from lg_env.tools import atomic_files, run_folder

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
UNWRITABLE = Path("/proc/freepistonstart-test")     # exists as a folder no one can write in


def test_a_failed_write_leaves_the_old_file_and_no_temporary_file(tmp_path):
    path = tmp_path / "record.json"
    atomic_files.write_json(path, {"v": 1})
    with pytest.raises(RuntimeError):
        with atomic_files.replaced(path) as tmp:
            tmp.write_text('{"v": 2, "trunc')
            raise RuntimeError("killed half-way")
    assert json.loads(path.read_text()) == {"v": 1}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["record.json"]
    atomic_files.write_json(path, {"v": 2})
    assert json.loads(path.read_text()) == {"v": 2}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["record.json"]


def test_a_policy_file_is_replaced_whole_or_not_at_all(tmp_path, monkeypatch):
    """save_policy writes the model next to the old file and renames it: a failure while
    writing leaves the old policy in place, and no partial file."""
    pytest.importorskip("stable_baselines3")
    from freepistonstart.agents import policy_file
    from freepistonstart.agents.training import load_config, make_model, make_training_env
    from tiny_configs import TINY_DAGGER  # noqa: F401  (tests/ on the path)
    cfg_file = tmp_path / "c.yaml"
    cfg_file.write_text(yaml.safe_dump({
        "env_id": "FreePistonStart-v0", "env_kwargs": {"time_limit_s": 0.3}, "n_envs": 2,
        "total_steps": 256, "seed": 1, "ppo": {"n_steps": 64, "batch_size": 64},
        "eval": {"n_episodes": 2, "seed_start": 500}}))
    cfg = load_config(cfg_file, {})
    model = make_model(cfg, make_training_env(cfg), None)
    path = tmp_path / "best_model.zip"
    policy_file.save_policy(model, path)
    before = path.read_bytes()

    def crash(tmp, *args, **kwargs):
        Path(tmp).write_bytes(b"half a zip")
        raise RuntimeError("killed while writing")
    monkeypatch.setattr(model, "save", crash)
    with pytest.raises(RuntimeError):
        policy_file.save_policy(model, path)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["best_model.zip", "c.yaml"]


def test_corrupt_files_are_one_line_naming_them(tmp_path):
    bad = tmp_path / "record.json"
    bad.write_text('{"config": {"seed": 1, "tot')
    with pytest.raises(atomic_files.CorruptFile, match=str(bad)) as err:
        atomic_files.read_json(bad, "run record")
    assert "\n" not in str(err.value)
    bad_yaml = tmp_path / "config.yaml"
    bad_yaml.write_text("a: [1, 2\n")
    with pytest.raises(atomic_files.CorruptFile, match="config.yaml"):
        atomic_files.read_yaml(bad_yaml)


def test_evaluate_json_in_an_unwritable_folder_fails_before_any_episode(tmp_path):
    """--json was tried only after the whole run (a traceback at the end)."""
    proc = subprocess.run([sys.executable, str(ROOT / "evaluate.py"), "--agents",
                           "bang_bang_350n", "--scenarios", "nominal", "--episodes", "1",
                           "--no-plots", "--workers", "1", "--json",
                           str(UNWRITABLE / "r.json")],
                          capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr[-2000:]
    err = proc.stderr.strip()
    assert len(err.splitlines()) == 1 and str(UNWRITABLE) in err and "--json" in err
    assert "started" not in proc.stderr and proc.stdout == ""


def test_train_out_in_an_unwritable_folder_fails_before_any_work(tmp_path, capsys):
    pytest.importorskip("stable_baselines3")
    import train
    code = train.main(["--config", str(ROOT / "configs" / "train" / "ppo.yaml"),
                       "--out", str(UNWRITABLE), "--run-name", "x"])
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--out" in err and str(UNWRITABLE) in err


def test_a_truncated_record_in_a_sweep_to_resume_is_one_line(tmp_path, capsys):
    """--resume read record.json with json.loads: a truncated one was a JSONDecodeError
    traceback."""
    pytest.importorskip("stable_baselines3")
    import train
    from test_train import TINY, write_config
    sweep = tmp_path / "out" / "s"
    manifest = run_folder.Manifest(sweep)
    manifest.add_folder(sweep / "seed0")
    run_folder.Manifest(sweep / "seed0").write_text(sweep / "seed0" / "record.json",
                                                   '{"run_name": "seed0", "config": {"se')
    code = train.main(["--config", str(write_config(tmp_path, TINY)), "--seeds", "0",
                       "--out", str(tmp_path / "out"), "--run-name", "s", "--resume"])
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(sweep / "seed0" / "record.json") in err


def make_written_folder(folder: Path) -> run_folder.Manifest:
    manifest = run_folder.Manifest(folder)
    manifest.write_json(folder / "record.json", {"status": "finished"})
    manifest.write_text(folder / "checkpoints" / "ppo_8_steps.zip", "zip")
    manifest.add_folder(folder / "tb" / "ppo_1")
    manifest.add(folder / "tb", "tree")
    (folder / "tb" / "ppo_1" / "events.out").write_text("log")
    (folder / "checkpoints" / ".ppo_16_steps.x1.tmp.zip").write_text("half")  # a killed write
    manifest.add(folder / "checkpoints" / "ppo_16_steps.zip")
    return manifest


def test_remove_written_removes_only_what_the_manifest_lists(tmp_path):
    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "precious.txt").write_text("mine")
    run = tmp_path / "out" / "run"
    make_written_folder(run)
    (run / "notes.txt").write_text("the user's")
    (run / "checkpoints" / "mine.zip").write_text("the user's")
    (run / "link").symlink_to(outside)
    left = run_folder.remove_written(run)
    assert sorted(p.relative_to(run).as_posix() for p in left) == [
        "checkpoints", "checkpoints/mine.zip", "link", "notes.txt"]
    assert (outside / "precious.txt").read_text() == "mine"
    assert not (run / "record.json").exists() and not (run / "tb").exists()
    assert not (run / "checkpoints" / ".ppo_16_steps.x1.tmp.zip").exists()


def test_a_manifest_entry_never_leads_out_of_the_folder(tmp_path):
    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "precious.txt").write_text("mine")
    run = tmp_path / "run"
    run.mkdir()
    (run / "sub").symlink_to(outside)
    (run / run_folder.MANIFEST).write_text("../outside/precious.txt\nsub/precious.txt\n"
                                           f"{outside}/precious.txt\nsub/**\n")
    run_folder.remove_written(run)
    assert (outside / "precious.txt").read_text() == "mine"


def test_sweep_overwrite_keeps_files_train_did_not_write(tmp_path):
    """--overwrite deleted the whole sweep folder (shutil.rmtree), the user's files with it."""
    pytest.importorskip("ray")
    from freepistonstart.sweep import prepare_folder
    out = tmp_path / "out"
    sweep = out / "s"
    manifest = run_folder.Manifest(sweep)
    manifest.write_json(sweep / "summary.json", {})
    manifest.add_folder(sweep / "seed0")
    make_written_folder(sweep / "seed0")
    (sweep / "README.txt").write_text("the user's")
    prepare_folder(sweep, True, out)
    assert (sweep / "README.txt").read_text() == "the user's"
    assert sorted(p.name for p in sweep.iterdir()) == ["README.txt"]


def test_a_folder_without_a_manifest_is_never_cleared(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    (run / "data.csv").write_text("1,2")
    with pytest.raises(ValueError, match="nothing removed"):
        run_folder.remove_written(run)
    assert (run / "data.csv").read_text() == "1,2"
