"""SIGINT (Ctrl-C) and SIGTERM as a normal end of a command: what is finished is kept, and the
command exits with one line and the shell's code for the signal (128 + its number: 130, 143).

Two ways to take a signal, both only in the main thread (elsewhere Python cannot install a
handler and the process's own handling stays):

* :func:`raising` turns either signal into :class:`Interrupted` (a KeyboardInterrupt, so no
  ``except Exception`` swallows it): for loops whose finished steps are already kept
  (evaluate.py's cells, a sweep's runs).
* :class:`StopRequest` only notes the first signal, for code that stops at a point of its own
  choosing (training stops between two environment steps, with the model consistent); a
  second signal raises :class:`Interrupted` at once.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from typing import Iterator

SIGNALS = (signal.SIGINT, signal.SIGTERM)


class Interrupted(KeyboardInterrupt):
    """A SIGINT or SIGTERM; ``exit_code`` is the shell's 128 + signal number."""

    def __init__(self, signum: int = signal.SIGINT) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = int(signum)

    @property
    def name(self) -> str:
        return signal.Signals(self.signum).name

    @property
    def exit_code(self) -> int:
        return 128 + self.signum


def exit_code(err: BaseException) -> int:
    """130 for a plain KeyboardInterrupt (SIGINT), 128 + n for Interrupted."""
    return err.exit_code if isinstance(err, Interrupted) else 128 + signal.SIGINT


def signal_name(err: BaseException) -> str:
    return err.name if isinstance(err, Interrupted) else "SIGINT"


@contextlib.contextmanager
def _handlers(handler) -> Iterator[None]:
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = {s: signal.signal(s, handler) for s in SIGNALS}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


@contextlib.contextmanager
def raising() -> Iterator[None]:
    """SIGINT and SIGTERM raise Interrupted inside the block."""
    def handler(signum, frame):
        raise Interrupted(signum)
    with _handlers(handler):
        yield


class StopRequest:
    """Notes the first SIGINT / SIGTERM while active (``with StopRequest() as stop:``);
    ``stop.signum`` is None until one arrives. A second one raises Interrupted."""

    def __init__(self) -> None:
        self.signum: int | None = None
        self._ctx = None

    def __bool__(self) -> bool:
        return self.signum is not None

    @property
    def exit_code(self) -> int:
        return 128 + (self.signum or signal.SIGINT)

    @property
    def name(self) -> str:
        return signal.Signals(self.signum or signal.SIGINT).name

    def _handler(self, signum, frame) -> None:
        if self.signum is not None:
            raise Interrupted(signum)
        self.signum = signum

    def __enter__(self) -> "StopRequest":
        self._ctx = _handlers(self._handler)
        self._ctx.__enter__()
        return self

    def __exit__(self, *exc) -> None:
        self._ctx.__exit__(*exc)
