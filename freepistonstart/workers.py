"""What every Ray worker of the programs has compiled before its first task, beside the plant's
core (lg_env.tools.compiled_cache): the energy-shaping starter's compiled balance and fits, which
every evaluation, sweep and search runs. Passed to ``lg_env.tools.distributed.start`` (which imports
no starter), so that each machine compiles them once and no two workers race to write the same
cache::

    cluster, warm = distributed.start(address, workers, warm_ups=STARTER_WARM_UPS)
"""

from __future__ import annotations

from freepistonstart.agents import identification, stroke_model

STARTER_WARM_UPS = (stroke_model.warm, identification.warm)
