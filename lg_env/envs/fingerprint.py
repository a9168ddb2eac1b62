"""Trajectory fingerprints: what each registered environment id does, frozen per version.

A registered id promises fixed behaviour (Gymnasium's versioning rule): the same id, seed and
actions give the same trajectory in every release. This module makes the promise testable.
For every id of ``lg_env.ENV_IDS`` it runs a few reset seeds under three fixed action rules
(:data:`RULES`: two open-loop sequences and one closed-loop pump, all defined here and not in a
starter, so that improving a starter never moves them) and records per run the number of
steps, the ending flags and outcome, a few readable values and a SHA-256 of the float64 bytes
of every observation, reward, ending flag and a fixed set of info values
(:data:`HASHED_INFO`). The committed record is ``lg_env/envs/data/fingerprints.json`` (shipped
in the wheel, so an installed copy can check itself); tests/test_fingerprint.py compares it
with the present code, for the single env and for the batched one.

**The rule.** A change that moves a fingerprint registers the next version of that id
(``FreePistonStart-v0`` -> ``FreePistonStart-v1``) and keeps the old id reproducing its
fingerprint. ``--write`` therefore adds entries for ids that have none and refuses to replace
an existing entry unless that id is named with ``--force-id`` (for an id that has not been
released yet, or one whose committed entry was itself wrong).

    python -m lg_env.envs.fingerprint --check                  # every id, single and batched
    python -m lg_env.envs.fingerprint --write --id NEW-ID-v0   # record a new id only
    python -m lg_env.envs.fingerprint --digest                 # one hash of this checkout

The fingerprints are bit-exact: the compiled physics runs on one thread with no reduction
whose order can vary, so the same numbers are expected on any x86-64 CPU; the readable values
say how far a run moved if a hash differs on another machine.

``--digest`` prints one SHA-256 over a wider sweep for comparing two checkouts of the code (a
change meant to move no number): the compiled core's ``advance`` under the current, voltage
and force drives, both commutations, feed-forward on and off, on the nominal plant and two
drawn ones, then the batched env on four scenarios under random actions. Its value is not
committed: it covers settings that no registered id uses, which may change between versions.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from pathlib import Path
from typing import Any, Iterable, Sequence

import gymnasium as gym
import numpy as np

import lg_env
from lg_env.envs import fields
from lg_env.tools import atomic_files

DATA_FILE = Path(__file__).resolve().parent / "data" / "fingerprints.json"

SEEDS = (0, 1, 2)          # reset seeds of every id
MAX_STEPS = 2000           # steps per run at most (the default 2-s limit is 2000 1-ms steps)
RANDOM_SEED = 20260101     # the generator of the "random" rule's action sequence
SQUARE_HALF_PERIOD = 10    # steps at +1, then as many at -1 ("square")
RULES: dict[str, str] = {
    "random": f"open loop: numpy default_rng({RANDOM_SEED}).uniform(-1.2, 1.2) per step, the "
              "same sequence for every id and seed (values past +-1 are clipped by the env)",
    "square": f"open loop: +1 for {SQUARE_HALF_PERIOD} steps, then -1 for "
              f"{SQUARE_HALF_PERIOD}, repeated",
    "pump": "closed loop: +1 where the observed velocity is >= 0, else -1; an observation "
            "without velocity uses the change of the observed position since the last step "
            "(+1 at the first step)",
}
# Info values hashed per step (a fixed list: adding an info field moves no fingerprint).
HASHED_INFO = ("sim_time_s", "position_mm", "velocity_m_s", "current_a", "peak_current_a",
               "pressure_bar", "bus_energy_j", "turning_points", "cost")
PROTOCOL: dict[str, Any] = {
    "seeds": list(SEEDS), "max_steps": MAX_STEPS, "rules": RULES,
    "hashed": "per step: observation, reward, terminated, truncated, then info "
              + ", ".join(HASHED_INFO) + " (the reset's observation and info first, with "
              "reward and flags 0), all as float64; then the final failure name",
}
RULE_TEXT = (
    "A registered id never changes behaviour. A change that moves a fingerprint registers the "
    "next version of that id (e.g. FreePistonStart-v0 -> FreePistonStart-v1, a new entry in "
    "lg_env/scenarios.py) and keeps the old id reproducing its committed fingerprint; then "
    "record the new id only: python -m lg_env.envs.fingerprint --write --id NEW-ID. Do not "
    "re-write an existing id's entry to make the check pass (--force-id is for an id that was "
    "never released).")


# --- the rules --------------------------------------------------------------------------------
def _random_actions() -> np.ndarray:
    return np.random.default_rng(RANDOM_SEED).uniform(-1.2, 1.2, MAX_STEPS)


class _Policy:
    """One rule over n rows: ``act(k, obs)`` -> float32 actions of shape (n, 1) at step k."""

    def __init__(self, rule: str, observation: str, n: int) -> None:
        if rule not in RULES:
            raise ValueError(f"rule must be one of {sorted(RULES)}, got {rule!r}")
        self.rule, self.n = rule, n
        self.i_v = fields.obs_index(observation, "velocity")
        self.i_x = fields.obs_index(observation, "position")
        self.random = _random_actions() if rule == "random" else None
        self.x_prev: np.ndarray | None = None

    def act(self, k: int, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float64).reshape(self.n, -1)
        if self.rule == "random":
            a = np.full(self.n, self.random[k])
        elif self.rule == "square":
            a = np.full(self.n, 1.0 if (k // SQUARE_HALF_PERIOD) % 2 == 0 else -1.0)
        else:
            if self.i_v is not None:
                v = obs[:, self.i_v]
            else:
                x = obs[:, self.i_x]
                v = np.zeros(self.n) if self.x_prev is None else x - self.x_prev
                self.x_prev = x
            a = np.where(v >= 0.0, 1.0, -1.0)
        return a.astype(np.float32).reshape(self.n, 1)


# --- one run ----------------------------------------------------------------------------------
class _Trace:
    """The hashed values of one run, step by step, and its readable summary."""

    def __init__(self, obs, info: dict[str, Any]) -> None:
        self.parts: list[np.ndarray] = []
        self.steps, self.total_reward = 0, 0.0
        self.terminated = self.truncated = False
        self._add(obs, 0.0, False, False, info)
        self.info = info

    def _add(self, obs, reward, terminated, truncated, info) -> None:
        values = [np.asarray(obs, dtype=np.float64).reshape(-1),
                  np.array([reward, terminated, truncated], dtype=np.float64)]
        values += [np.asarray(info[key], dtype=np.float64).reshape(-1) for key in HASHED_INFO]
        self.parts.append(np.concatenate(values))

    def step(self, obs, reward, terminated, truncated, info) -> None:
        self._add(obs, reward, terminated, truncated, info)
        self.steps += 1
        self.total_reward += float(reward)
        self.terminated, self.truncated, self.info = bool(terminated), bool(truncated), info

    def record(self, seed: int, rule: str) -> dict[str, Any]:
        h = hashlib.sha256(np.concatenate(self.parts).tobytes())
        failure = self.info["failure"]
        h.update(str(failure).encode())
        return {"seed": seed, "rule": rule, "steps": self.steps,
                "terminated": self.terminated, "truncated": self.truncated,
                "is_success": bool(self.info["is_success"]),
                "failure": None if failure is None else str(failure),
                "final_position_mm": float(self.info["position_mm"]),
                "sim_time_s": float(self.info["sim_time_s"]),
                "turning_points": int(self.info["turning_points"]),
                "return": self.total_reward,
                "sha256": h.hexdigest()}


def _observation_mode(env_id: str) -> str:
    return lg_env.ENV_IDS[env_id].get("observation", "full")


def fingerprint(env_id: str) -> list[dict[str, Any]]:
    """The runs of ``gym.make(env_id)``: every seed of SEEDS under every rule of RULES."""
    _check_registered([env_id])
    observation = _observation_mode(env_id)
    env = gym.make(env_id)
    runs = []
    try:
        for seed in SEEDS:
            for rule in RULES:
                policy = _Policy(rule, observation, 1)
                obs, info = env.reset(seed=seed)
                trace = _Trace(obs, info)
                for k in range(MAX_STEPS):
                    obs, reward, terminated, truncated, info = env.step(policy.act(k, obs)[0])
                    trace.step(obs, reward, terminated, truncated, info)
                    if terminated or truncated:
                        break
                runs.append(trace.record(seed, rule))
    finally:
        env.close()
    return runs


def vector_fingerprint(env_id: str) -> list[dict[str, Any]]:
    """The same runs from ``gym.make_vec(env_id, num_envs=len(SEEDS))`` (the batched env),
    sub-env i reset with SEEDS[i] and followed to its first episode end."""
    _check_registered([env_id])
    observation, n = _observation_mode(env_id), len(SEEDS)
    runs: dict[tuple[int, str], dict[str, Any]] = {}
    for rule in RULES:
        envs = gym.make_vec(env_id, num_envs=n)
        try:
            policy = _Policy(rule, observation, n)
            obs, info = envs.reset(seed=list(SEEDS))
            traces = [_Trace(obs[i], _row(info, i)) for i in range(n)]
            running = np.ones(n, dtype=bool)
            for k in range(MAX_STEPS):
                obs, reward, terminated, truncated, info = envs.step(policy.act(k, obs))
                for i in np.flatnonzero(running):
                    traces[i].step(obs[i], reward[i], terminated[i], truncated[i], _row(info, i))
                running &= ~(terminated | truncated)
                if not running.any():
                    break
        finally:
            envs.close()
        runs.update({(SEEDS[i], rule): traces[i].record(SEEDS[i], rule) for i in range(n)})
    return [runs[seed, rule] for seed in SEEDS for rule in RULES]     # fingerprint()'s order


def _row(info: dict[str, Any], i: int) -> dict[str, Any]:
    """Sub-env i's values of a batched info dict, as the single env's info."""
    return {key: info[key][i] for key in ("is_success", "failure") + HASHED_INFO}


def _check_registered(ids: Iterable[str]) -> None:
    unknown = [i for i in ids if i not in lg_env.ENV_IDS]
    if unknown:
        raise ValueError(f"not a registered id: {', '.join(unknown)}; registered: "
                         f"{', '.join(lg_env.ENV_IDS)}")


# --- the committed file ------------------------------------------------------------------------
def load(path: Path = DATA_FILE) -> dict[str, Any]:
    """The committed record: {"rule", "protocol", "fingerprints": {id: runs}}."""
    if not path.exists():
        return {"rule": RULE_TEXT, "protocol": PROTOCOL, "fingerprints": {}}
    return json.loads(path.read_text())


def differences(expected: Sequence[dict], actual: Sequence[dict]) -> list[str]:
    """One line per run that moved: seed, rule and each readable value, committed -> now."""
    lines = []
    if len(expected) != len(actual):
        return [f"{len(expected)} runs committed, {len(actual)} computed"]
    for old, new in zip(expected, actual):
        if old == new:
            continue
        moved = ", ".join(f"{key} {old.get(key)!r} -> {new.get(key)!r}" for key in new
                          if key != "sha256" and old.get(key) != new.get(key))
        lines.append(f"seed {new['seed']}, rule {new['rule']}: "
                     + (moved or "same readable values, different hash"))
    return lines


def write(ids: Sequence[str] | None = None, force_ids: Sequence[str] = (),
          path: Path = DATA_FILE) -> list[str]:
    """Record the fingerprints of ``ids`` (default: every registered id without an entry).

    An id that has an entry is recomputed: equal, nothing happens; different, a ValueError
    (the versioning rule) unless it is in ``force_ids``. A forced id that is no longer
    registered has its entry removed. Returns one line per id saying what was done.
    """
    data = load(path)
    if data.get("protocol") != PROTOCOL:
        raise ValueError(f"{path}: its protocol (seeds, rules, hashed values) is not this "
                         "module's: every committed fingerprint would move. Restore the "
                         "protocol in lg_env/envs/fingerprint.py.")
    entries: dict[str, Any] = data["fingerprints"]
    force = list(dict.fromkeys(force_ids))
    if ids is None:
        todo = [i for i in lg_env.ENV_IDS if i not in entries]
    else:
        todo = list(dict.fromkeys(ids))
    todo += [i for i in force if i not in todo and i in lg_env.ENV_IDS]
    _check_registered(todo)
    report = []
    for env_id in force:
        if env_id not in lg_env.ENV_IDS and env_id in entries:
            del entries[env_id]
            report.append(f"{env_id}: not registered, entry removed (--force-id)")
    for env_id in todo:
        runs = fingerprint(env_id)
        if env_id not in entries:
            report.append(f"{env_id}: recorded ({len(runs)} runs)")
        elif entries[env_id] == runs:
            report.append(f"{env_id}: unchanged")
            continue
        elif env_id in force:
            report.append(f"{env_id}: replaced (--force-id): "
                          + "; ".join(differences(entries[env_id], runs)))
        else:
            raise ValueError(f"{env_id}: its fingerprint moved and its entry is not replaced: "
                             + "; ".join(differences(entries[env_id], runs)) + ". " + RULE_TEXT)
        entries[env_id] = runs
    for env_id in entries:
        if env_id not in lg_env.ENV_IDS:
            report.append(f"{env_id}: has an entry but is not registered (kept)")
    if not todo and not force:
        return report + ["every registered id has an entry: nothing to record"]
    data = {"rule": RULE_TEXT, "protocol": PROTOCOL,
            "fingerprints": {i: entries[i] for i in sorted(entries)}}
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_files.write_text(path, json.dumps(data, indent=1) + "\n")
    return report + [f"wrote {path}"]


def check(ids: Sequence[str] | None = None, vector: bool = True,
          path: Path = DATA_FILE) -> list[str]:
    """Problems found (empty: every id reproduces its committed fingerprint)."""
    data = load(path)
    entries = data["fingerprints"]
    problems = []
    if data.get("protocol") != PROTOCOL:
        problems.append("the protocol in the file is not this module's (seeds, rules, hashed "
                        "values): restore it in lg_env/envs/fingerprint.py")
    ids = list(lg_env.ENV_IDS) if ids is None else list(ids)
    _check_registered(ids)
    for env_id in ids:
        if env_id not in entries:
            problems.append(f"{env_id}: no committed fingerprint; record it with python -m "
                            f"lg_env.envs.fingerprint --write --id {env_id}")
            continue
        moved = differences(entries[env_id], fingerprint(env_id))
        problems += [f"{env_id}: {line}" for line in moved]
        if vector:
            problems += [f"{env_id} (batched): {line}" for line in
                         differences(entries[env_id], vector_fingerprint(env_id))]
    return problems


# --- a digest of this checkout ------------------------------------------------------------------
DIGEST_IDS = ("FreePistonStart-v0", "FreePistonStartRandomized-v0",
              "FreePistonStartSquareWave-v0", "FreePistonStartGeneralization-v0")


def checkout_digest() -> str:
    """One SHA-256 over the compiled core and the batched env (the module docstring)."""
    from lg_env.config import load_plant_config
    from lg_env.plant import layout
    from lg_env.plant.integrator import advance, reset_state
    from lg_env.plant.model import pack

    h = hashlib.sha256()
    cfg = load_plant_config()
    rng = np.random.default_rng(1)
    # command scales: the current limit (A), the full bridge duty, the motor's peak force (N)
    for drive, scale in (("current", 34.0), ("voltage", 1.0), ("force", 800.0)):
        for comm in ("six_step", "square_wave"):
            for ff in (True, False):
                for trial in range(3):
                    c = cfg if trial == 0 else cfg.replace(
                        phase_inductance=float(rng.uniform(0.5, 4.0)),
                        translator_mass=float(rng.uniform(4.5, 5.5)))
                    P = pack(c, drive, comm, ff)
                    S = np.zeros(layout.N_STATE)
                    reset_state(S, P, 0.0)
                    for k in range(400):
                        a = (1.0 if (k // 7) % 2 else -1.0) if trial != 2 else rng.uniform(-1, 1)
                        advance(S, P, a * scale, 5)
                        h.update(S.tobytes())
                        if S[layout.S_HEAD] > 0.5:
                            reset_state(S, P, 0.0)
    for env_id in DIGEST_IDS:
        envs = gym.make_vec(env_id, num_envs=32)
        envs.reset(seed=3)
        envs.action_space.seed(3)
        for _ in range(600):
            obs, reward, _, _, _ = envs.step(envs.action_space.sample())
            h.update(obs.tobytes())
            h.update(reward.tobytes())
    return h.hexdigest()


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m lg_env.envs.fingerprint",
        description="Check or record the trajectory fingerprint of each registered "
                    "environment id (lg_env/envs/data/fingerprints.json).")
    what = ap.add_mutually_exclusive_group(required=True)
    what.add_argument("--check", action="store_true",
                      help="compare every id (or --id) with its committed fingerprint, single "
                           "and batched env; exit 1 if any moved")
    what.add_argument("--write", action="store_true",
                      help="record the ids given by --id (default: every registered id without "
                           "an entry); an existing entry is never replaced unless --force-id")
    what.add_argument("--digest", action="store_true",
                      help="print one SHA-256 of this checkout's trajectories, to compare two "
                           "checkouts")
    ap.add_argument("--id", action="append", dest="ids", metavar="ID",
                    help="a registered id (repeatable; default: all)")
    ap.add_argument("--force-id", action="append", default=[], metavar="ID",
                    help="with --write: replace this id's entry even though it moved (only for "
                         "an id never released; repeatable)")
    args = ap.parse_args(argv)
    if args.force_id and not args.write:
        ap.error("--force-id needs --write")
    try:
        if args.digest:
            print(f"code: {lg_env.__file__}")
            print(f"digest: {checkout_digest()}")
            return 0
        if args.write:
            for line in write(args.ids, args.force_id):
                print(line)
            return 0
        problems = check(args.ids)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if problems:
        print("\n".join(problems))
        print(RULE_TEXT)
        return 1
    n = len(args.ids or lg_env.ENV_IDS)
    print(f"{n} ids reproduce their committed fingerprints ({len(SEEDS)} seeds x "
          f"{len(RULES)} rules each, single and batched env)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
