"""FreePistonStart's command-line programs, as installed console scripts.

The benchmark itself is two packages: ``lg_env`` (the plant, the environments, the optimal
reference) and ``agents`` (the starters). This package sits above both and holds the programs
that use them, so that a wheel carries them too:

* ``freepiston-evaluate`` (:mod:`freepistonstart.evaluate`; ``python evaluate.py`` in a checkout):
  every starter on every scenario, scored against the optimal reference;
* ``freepiston-train`` (:mod:`freepistonstart.train`; ``python train.py``): train PPO;
* ``freepiston-validate`` (:mod:`lg_env.paper.reproduction`): reproduce the seed paper's figures;
* ``freepiston-oracle`` (:mod:`freepistonstart.oracle.cli`): the optimal start of one episode.

Evaluating your own policy from Python: :func:`freepistonstart.benchmark.evaluate` (any policy
kind, the leaderboard's episodes and scores; :func:`freepistonstart.benchmark.compare` pairs it
with a shipped starter). Standard algorithms from their RL Zoo files:
:mod:`freepistonstart.standard_algorithms`. Maintainer tools: :mod:`freepistonstart.maintainer`.

Beside them: :mod:`freepistonstart.oracle` (lg_env's oracle started from energy shaping's
episode, its shipped solutions regenerated, re-stamped and self-checked), the sweeps and the
search (:mod:`freepistonstart.sweep`, :mod:`freepistonstart.tune`), the benchmarks
(:mod:`freepistonstart.bench`, :mod:`freepistonstart.bench_sweep`) and the design curves.
"""

from lg_env import __version__

__all__ = ["__version__"]
