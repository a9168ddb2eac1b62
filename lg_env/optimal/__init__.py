"""The optimal-start reference: an oracle, a lower bound, and their validation.

* :func:`solve_episode`: the fastest start of one episode over the environment's own action
  space, replayed through ``env.step``, searched from a starter's episode its caller plays and
  passes in (:class:`StarterEpisode`; the benchmark's programs pass energy shaping's:
  ``freepistonstart.oracle``, ``python -m freepistonstart.oracle --env ID --seed N``);
* :func:`lower_bound`: a time no controller can beat on that plant (the argument is in
  :mod:`lg_env.optimal.bound`);
* :mod:`lg_env.optimal.ceiling`: what the bound's argument caps within an episode (turning
  point, pressure);
* :mod:`lg_env.optimal.scores`: the benchmark's metrics (score, success rate, their intervals);
* :mod:`lg_env.optimal.toy`: the search machinery on a spring-mass with a closed-form answer;
* :mod:`lg_env.optimal.solutions`: the shipped solutions for evaluate.py's default episodes,
  with what they were computed from, checked on load.
"""

from lg_env.optimal.bound import lower_bound, peak_force_n
from lg_env.optimal.episode import OracleInputError
from lg_env.optimal.solve import StarterEpisode, solve_episode

__all__ = ["solve_episode", "StarterEpisode", "lower_bound", "peak_force_n", "OracleInputError"]
