"""What every maintainer tool shares on the command line: its parser, and one line per error.

A tool's ``main(argv)`` builds its parser with :func:`parser` and runs its body with :func:`run`:
bad arguments and a :class:`ToolError` print ``python -m freepistonstart.maintainer.<name>:
error: ...`` as one line on stderr and exit with code 2, as the programs of this package do.
"""

from __future__ import annotations

import argparse
import sys
from typing import Callable

PACKAGE = "freepistonstart.maintainer"


class ToolError(Exception):
    """Bad input to a tool: reported as one line, exit code 2."""


class OneLineParser(argparse.ArgumentParser):
    def error(self, message: str):  # argparse prints usage + message; one line is enough
        raise ToolError(message)


def parser(name: str, doc: str) -> OneLineParser:
    """The parser of tool ``name``: its docstring's first paragraph as the description, the
    rest (its usage examples and what it prints) after the options."""
    head, _, rest = doc.strip().partition("\n\n")
    return OneLineParser(prog=f"python -m {PACKAGE}.{name}", description=head, epilog=rest,
                         formatter_class=argparse.RawDescriptionHelpFormatter)


def run(name: str, body: Callable[[], int | None]) -> int:
    """body's exit code (0 if it returns None); a ToolError as one line on stderr, code 2."""
    try:
        return body() or 0
    except ToolError as e:
        print(f"python -m {PACKAGE}.{name}: error: {e}", file=sys.stderr)
        return 2
