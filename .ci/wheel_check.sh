#!/usr/bin/env bash
# CI: the package as a user gets it. Builds a wheel of this checkout, checks that it carries
# every file a wheel user needs (the programs, configs, shipped policies, oracle solutions, the
# licence), installs it into a fresh virtual environment outside the checkout with the base
# dependencies only (gymnasium, numpy, scipy, numba, pyyaml: no torch), and from a folder outside
# the checkout runs one episode of FreePistonStart-v0 under the energy-shaping starter and every
# console script (--version, --help, freepiston-evaluate --list-agents, and freepiston-train
# saying in one line which extra it needs). Catches data files that an editable install finds
# in the checkout but a wheel does not ship.
#
#   .ci/wheel_check.sh            (PYTHON=... to build with another interpreter; default python3)
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
python="${PYTHON:-python3}"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT

# Build from a copy of the source (tracked and new files, not ignored ones), so that no build/
# folder of an earlier build can slip stale modules into the wheel, and the checkout stays clean.
mkdir "$work/src"
git -C "$root" ls-files -z --cached --others --exclude-standard \
    | tar -C "$root" --null --files-from=- --ignore-failed-read -cf - | tar -C "$work/src" -xf -
"$python" -m pip wheel --quiet --no-deps --wheel-dir "$work/dist" "$work/src"

# What the wheel must carry: every file of the packages' folders in the checkout, modules and
# data (configs/ ships as lg_env._configs), and the licence.
wheel="$(ls "$work/dist"/freepistonstart-*.whl)"
"$python" - "$wheel" "$work/src" <<'PY'
import sys
import zipfile
from pathlib import Path

wheel, src = Path(sys.argv[1]), Path(sys.argv[2])
names = set(zipfile.ZipFile(wheel).namelist())
needed = set()
for folder, inside in (("lg_env", "lg_env"), ("agents", "freepistonstart/agents"),
                       ("configs", "lg_env/_configs"),
                       ("freepistonstart", "freepistonstart")):
    needed |= {f"{inside}/{p.relative_to(src / folder).as_posix()}"
               for p in (src / folder).rglob("*") if p.is_file()}
missing = sorted(needed - names)
assert not missing, f"the wheel lacks {missing}"
dist_info = {n.split("/")[0] for n in names if ".dist-info/" in n}.pop()
assert f"{dist_info}/licenses/LICENSE" in names, "the wheel lacks its LICENSE"
assert any(n.endswith("entry_points.txt") for n in names), "the wheel has no console scripts"
print(f"wheel check: {wheel.name} carries all {len(needed)} files of the packages and the "
      "LICENSE")
PY
"$python" -m venv "$work/venv"
"$work/venv/bin/python" -m pip install --quiet "$work/dist"/freepistonstart-*.whl

cd "$work"            # nothing of the checkout on sys.path
"$work/venv/bin/python" - "$root" <<'PY'
import importlib.util
import sys
from pathlib import Path

import gymnasium as gym

import lg_env
from freepistonstart.agents.catalogue import DriveSettings, make_starter
from lg_env.config import load_plant_config

checkout = Path(sys.argv[1]).resolve()
for module in (lg_env, sys.modules["freepistonstart.agents"]):
    where = Path(module.__file__).resolve()
    assert checkout not in where.parents, f"{module.__name__} imported from the checkout: {where}"
assert importlib.util.find_spec("torch") is None, "the base install must not need torch"

env = gym.make("FreePistonStart-v0")
starter = make_starter("energy_shaping", load_plant_config(), DriveSettings())
obs, info = env.reset(seed=0)
starter.reset()
for _ in range(10_000):                  # the 2-s time limit ends it at 2000 steps
    obs, reward, terminated, truncated, info = env.step(starter.act(obs, info))
    if terminated or truncated:
        break
assert info["is_success"], f"energy shaping did not start the nominal plant: {info}"
print(f"wheel check: installed {lg_env.__file__}; energy shaping started the engine in "
      f"{info['sim_time_s']:.3f} s")
PY

# The console scripts, from the wheel install, outside the checkout, on the base dependencies.
version="$("$work/venv/bin/python" -c 'import importlib.metadata as m; print(m.version("freepistonstart"))')"
declared="$(sed -n 's/^version = "\(.*\)"/\1/p' "$root/pyproject.toml")"
[ "$version" = "$declared" ] || { echo "wheel check: installed $version, pyproject $declared" >&2; exit 1; }
for name in freepiston-evaluate freepiston-train freepiston-validate freepiston-oracle; do
    got="$("$work/venv/bin/$name" --version)"
    [ "$got" = "$name $version" ] || { echo "wheel check: $name --version said '$got'" >&2; exit 1; }
    "$work/venv/bin/$name" --help >/dev/null
done
agents="$("$work/venv/bin/freepiston-evaluate" --list-agents)"
for name in energy_shaping bang_bang_350n ppo optimal; do
    grep -q "^$name " <<<"$agents" || { echo "wheel check: --list-agents lacks $name" >&2; exit 1; }
done
scenarios="$("$work/venv/bin/freepiston-evaluate" --list-scenarios)"
grep -q "^nominal  *FreePistonStart-v0 " <<<"$scenarios" \
    || { echo "wheel check: --list-scenarios lacks nominal: $scenarios" >&2; exit 1; }
# Training needs the train extra (torch): without it, one line that names the extra, exit code 2.
rc=0
err="$("$work/venv/bin/freepiston-train" --total-steps 1 2>&1 >/dev/null)" || rc=$?
if [ "$rc" -ne 2 ] || [ "$(wc -l <<<"$err")" -ne 1 ] || ! grep -q 'freepistonstart\[train\]' <<<"$err"; then
    echo "wheel check: freepiston-train without torch: exit $rc, '$err'" >&2; exit 1
fi
echo "wheel check: the 4 console scripts answer --version ($version) and --help; --list-agents" \
     "lists $(wc -l <<<"$agents") starters; freepiston-train names the train extra"
