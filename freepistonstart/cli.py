"""Entry points of the console scripts whose module's ``main`` takes the name it reports under
(pyproject.toml, ``[project.scripts]``): each runs it under the script's own name."""

from __future__ import annotations


def validate() -> int:
    """``freepiston-validate``: the seed paper's figures and targets (lg_env.paper.reproduction)."""
    from lg_env.paper.reproduction import main
    return main(prog="freepiston-validate")


def oracle() -> int:
    """``freepiston-oracle``: the optimal start of one episode (freepistonstart.oracle.cli)."""
    from freepistonstart.oracle.cli import main
    return main(prog="freepiston-oracle")
