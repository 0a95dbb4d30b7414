"""A stop request: how a long run is asked to save and end where no signal reaches it.

Not a paper concept. A training run stops cleanly on SIGINT or SIGTERM (it finishes its
iteration, saves a resumable checkpoint and raises ``Interrupted``; ``rfdan/dan/train.py``),
but a signal handler can be set only in a process's main thread, and a Dask worker runs a
cell in a thread of its own. So the loop also reads this process-wide flag: a Dask worker
that is asked to stop (retired, reaching its ``--lifetime``, sent SIGTERM) sets it from
``rfdan/grid/dask.py``'s worker plugin, and every run in the process saves and
stops at the end of its iteration.
"""
from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
from collections.abc import Iterator
from typing import Any

from rfdan.errors import Terminated

_STOP = threading.Event()
_why: list[str] = []


def request_stop(why: str) -> None:
    """Ask every run in this process to save a checkpoint and stop at its next iteration."""
    _why[:] = [why]
    _STOP.set()


def stop_requested() -> str | None:
    """Why a stop was asked for, or None."""
    return _why[0] if _STOP.is_set() and _why else None


def clear_stop() -> None:
    _STOP.clear()
    _why.clear()


@contextlib.contextmanager
def terminate_raises(backstop: float | None = None, last_words: str = "") -> Iterator[None]:
    """While it is open, SIGTERM raises :class:`Terminated` in this (main) thread, as Ctrl-C
    raises KeyboardInterrupt, instead of ending the process at once: ``finally`` blocks and
    transactions then undo half-done work, and a grid stops its worker processes. The CLI
    opens it around every command (its signal policy); a grid again around its run; a
    training run sets a handler of its own inside (``rfdan/dan/train.py``). Elsewhere than
    the main thread (a Dask worker's cell) it does nothing.

    ``backstop`` seconds after the signal, a process still running (the exception was
    swallowed: raised inside a finalizer, or inside a compiler that caught it) prints
    ``last_words`` and ends with exit code 130 (``os._exit``): a SIGTERM is always obeyed."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def end() -> None:
        if last_words:
            sys.stderr.write(last_words + "\n")
            sys.stderr.flush()
        os._exit(130)

    def handler(signum: int, frame: Any) -> None:
        if backstop is not None:
            timer = threading.Timer(backstop, end)
            timer.daemon = True
            timer.start()
        raise Terminated()
    old = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)
