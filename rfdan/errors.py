"""The error types of rfdan: what went wrong was the user's input, not the code.

Not a paper concept. Every error a user can cause (a malformed spec or config, an unknown
controller, a missing checkpoint, a wrong flag) is an :class:`RfdanError` whose message is
one line naming the file or option, the key and the problem; the CLI (``rfdan/cli/__init__.py``)
prints it and exits with code 2. Anything else is a bug and keeps its traceback.
"""
from __future__ import annotations


class RfdanError(Exception):
    """An error caused by the user's input; the CLI prints it as one line, exit code 2."""


class SpecError(RfdanError, ValueError):
    """A spec file or spec dictionary that cannot describe an environment population."""


class ConfigError(RfdanError, ValueError):
    """A training config that cannot be used."""


class Interrupted(Exception):
    """The user stopped a command (Ctrl-C, SIGTERM) and what it made was saved; the CLI
    prints the message as one line and exits with code 130."""
