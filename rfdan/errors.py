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


class Terminated(BaseException):
    """SIGTERM reached a grid's client (``rfdan/grid/runner.py``): raised in its main
    thread, like KeyboardInterrupt, so that the backend stops its workers on the way out."""


class Interrupted(Exception):
    """The user stopped a command (Ctrl-C, SIGTERM) and what it made was saved; the CLI
    prints the message as one line and exits with code 130."""


# Windows' device names, with any extension (NUL.txt is NUL there).
_RESERVED = frozenset({"CON", "PRN", "AUX", "NUL", *(f"COM{i}" for i in range(10)),
                       *(f"LPT{i}" for i in range(10))})
_NAME_CHARS = frozenset("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789._+=-")


def file_name(name: str, where: str, error: type[RfdanError] = RfdanError) -> str:
    """``name`` if it can become one file or folder name under a results folder (a spec's,
    a pool's or a set's ``name`` becomes ``runs/NAME-...``); otherwise one line. Letters,
    digits and ``. _ + = -``, not starting with a dot or a dash, not a Windows device name
    (``NUL.txt``), at most 100 characters: no
    ``/``, no ``..``, nothing a shell or another OS would read differently."""
    bad = sorted(set(name) - _NAME_CHARS)
    reserved = name.split(".")[0].upper() in _RESERVED
    if not name or bad or name.startswith((".", "-")) or len(name) > 100 or reserved:
        why = (f"holds {bad[0]!r}" if bad else "is empty" if not name else
               "starts with a dot" if name.startswith(".") else
               "starts with a dash (a shell reads it as an option)" if name.startswith("-")
               else "is a name Windows reserves for a device" if reserved
               else f"is {len(name)} characters long")
        raise error(f"{where}: {brief(name)} {why}; a name becomes a file name, so it may "
                         "hold only letters, digits and . _ + = - (at most 100, not starting "
                         "with a dot or a dash, not a device name such as NUL)")
    return name


def brief(value: object, limit: int = 80) -> str:
    """``repr(value)``, cut to ``limit`` characters: a message never echoes a whole input."""
    import reprlib
    shown = reprlib.Repr()  # its limits as attributes (keyword arguments only from 3.12)
    shown.maxstring = shown.maxother = limit
    shown.maxlist = shown.maxtuple = shown.maxdict = shown.maxset = 6
    shown.maxlevel = 3
    text = shown.repr(value)
    return text if len(text) <= limit else text[:limit - 3] + "..."
