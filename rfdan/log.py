"""rfdan's log: the library reports progress through :mod:`logging`, never ``print``.

Not a paper concept. Every long-running function takes a ``log`` callable (a line at a
time) whose default is :func:`logger`'s: ``logging.getLogger("rfdan.<part>").info``. A
Python user silences or redirects rfdan as any library (``logging.getLogger("rfdan")
.setLevel(logging.WARNING)``, or a handler of their own); the CLI calls
:func:`log_to_stderr` once per command, at the level ``-q`` / ``-v`` ask for (INFO by
default: today's lines on stderr, each as it was, with no prefix).

Worker processes of a grid started by such a command inherit the level through the
environment (``RFDAN_LOG_LEVEL``) and log to their own stderr (:func:`ensure_handler`), as
they printed before.
"""
from __future__ import annotations

import logging
import os
import sys
from collections.abc import Callable

ROOT = "rfdan"
LEVEL_VARIABLE = "RFDAN_LOG_LEVEL"


class _CurrentStderr(logging.StreamHandler):
    """A handler that writes to whatever ``sys.stderr`` is now (a test may swap it)."""

    def __init__(self) -> None:
        super().__init__(sys.stderr)
        self.setFormatter(logging.Formatter("%(message)s"))

    def emit(self, record: logging.LogRecord) -> None:
        self.stream = sys.stderr
        super().emit(record)


def logger(part: str) -> Callable[[str], None]:
    """The ``log`` callable of one part of the library: INFO lines to ``rfdan.<part>``."""
    return logging.getLogger(f"{ROOT}.{part}").info


def log_to_stderr(level: int = logging.INFO) -> None:
    """rfdan's lines at ``level`` and above to stderr, as bare lines (the CLI's setting);
    the level also goes to worker processes started from now on."""
    root = logging.getLogger(ROOT)
    for handler in [h for h in root.handlers if isinstance(h, _CurrentStderr)]:
        root.removeHandler(handler)
    root.addHandler(_CurrentStderr())
    root.setLevel(level)
    root.propagate = False  # not twice where the application logs to stderr too
    os.environ[LEVEL_VARIABLE] = logging.getLevelName(level)


def ensure_handler() -> None:
    """In a worker process (a grid's pool or a Dask worker) whose parent called
    :func:`log_to_stderr` (the CLI does): log to the worker's stderr at the parent's
    level, unless rfdan's logger has handlers there already. Never in the main process:
    there, where rfdan's lines go is the application's choice."""
    import multiprocessing
    root = logging.getLogger(ROOT)
    name = os.environ.get(LEVEL_VARIABLE)
    if multiprocessing.parent_process() is None or root.handlers or name is None:
        return
    level = logging.getLevelName(name)
    log_to_stderr(level if isinstance(level, int) else logging.INFO)
