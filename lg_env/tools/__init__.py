"""The tools the benchmark's commands share, none of them physics or a score:

* :mod:`lg_env.tools.compiled_cache`: where numba keeps the compiled core;
* :mod:`lg_env.tools.distributed`: Ray, an embedded cluster on loopback or a running one;
* :mod:`lg_env.tools.atomic_files`: writes that cannot be left half done;
* :mod:`lg_env.tools.run_folder`: what a run wrote, so that ``--overwrite`` removes only that;
* :mod:`lg_env.tools.run_record`: versions, commit and machine of every result file;
* :mod:`lg_env.tools.interruption`: SIGINT and SIGTERM as a normal end of a command;
* :mod:`lg_env.tools.leaderboard`: the ranked tables generated from an evaluate.py record.
"""
