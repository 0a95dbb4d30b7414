"""The ``rfdan`` command line: each command parses its options and calls one library function.

Bad input (a malformed spec, an unknown controller, a wrong flag) prints one line,
``rfdan <command>: error: ...``, and exits with code 2, never a traceback.
"""
from __future__ import annotations

import errno
import logging
import sys

import click

from rfdan.cli.agents import (
    eval_command,
    plot_command,
    record_command,
    show_command,
    spec_group,
    train_command,
    zoo_command,
)
from rfdan.cli.experiments import demo_command, kept_report_command, reproduce_command, table_command
from rfdan.cli.feedback import feedback_group
from rfdan.cli.field import reconstruct_group, store_group
from rfdan.errors import Interrupted, RfdanError, Terminated
from rfdan.log import log_to_stderr
from rfdan.stop import terminate_raises


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="rfdan")
@click.option("-q", "--quiet", count=True,
              help="fewer progress lines on stderr (-q: warnings only, -qq: errors only)")
@click.option("-v", "--verbose", count=True, help="more lines on stderr (debug)")
def cli(quiet: int, verbose: int) -> None:
    """rfdan: learned sensor control for RF spectrum monitoring (Deep Anticipatory Networks)."""
    # rfdan/log.py: the library's lines go through logging; INFO is today's output.
    log_to_stderr(logging.INFO + 10 * min(quiet, 2) - 10 * min(verbose, 1))


for command in (eval_command, train_command, plot_command, show_command, spec_group,
                zoo_command, record_command,                                       # agents.py
                feedback_group,                                                    # feedback.py
                store_group, reconstruct_group,                                    # field.py
                table_command, demo_command, reproduce_command,                    # experiments.py
                kept_report_command):
    cli.add_command(command)


_FILE_ERRNOS = {errno.EACCES, errno.EPERM, errno.EROFS, errno.ENOSPC, errno.EDQUOT,
                errno.ENOTDIR, errno.EISDIR, errno.ENAMETOOLONG, errno.ENOENT}


def _interrupted(exc: BaseException | None) -> bool:
    """Whether ``exc`` is, or wraps, a Ctrl-C (numba wraps one that lands mid-compile)."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, click.exceptions.Abort) and isinstance(exc.__context__, EOFError):
            return False  # click turns any EOFError into Abort: a short file, not a Ctrl-C
        if isinstance(exc, (KeyboardInterrupt, Terminated, click.exceptions.Abort)):
            return True
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return False


def _caused_by(exc: BaseException | None, kind: type[BaseException]) -> bool:
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, kind):
            return True
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return False


BACKSTOP = 30.0  # seconds a command may take to unwind after SIGTERM (rfdan/stop.py)


def _line(message: str) -> str:
    """A message as one line: a newline or another control character in a name the user
    gave (a path, a collection) is shown escaped, never breaks the line."""
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in message)


def _command_name(argv: list[str] | None) -> str:
    args = sys.argv[1:] if argv is None else argv
    words = [a for a in args[:2] if not a.startswith("-")]
    if words[:1] in (["spec"], ["feedback"], ["table"], ["store"], ["reconstruct"]):
        return " ".join(["rfdan", *words])
    return " ".join(["rfdan", *words[:1]])


def main(argv: list[str] | None = None) -> None:
    """Console-script entry: runs the CLI, turning user errors into one line and exit code 2,
    and an interrupt into one line and exit code 130."""
    try:
        with terminate_raises(BACKSTOP, f"{_command_name(argv)}: interrupted by SIGTERM; it "
                              f"did not unwind within {BACKSTOP:.0f} s and was ended"):
            code = cli.main(args=argv, prog_name="rfdan", standalone_mode=False)
    except Interrupted as exc:
        click.echo(_line(f"{_command_name(argv)}: {exc}"), err=True)
        sys.exit(130)
    except click.ClickException as exc:
        ctx = getattr(exc, "ctx", None)  # a UsageError's; other ClickExceptions have none
        where = ctx.command_path if ctx else "rfdan"
        hint = f" (see '{where} --help')" if isinstance(exc, click.UsageError) else ""
        click.echo(_line(f"{where}: error: {exc.format_message()}{hint}"), err=True)
        sys.exit(2)
    except RfdanError as exc:
        click.echo(_line(f"{_command_name(argv)}: error: {exc}"), err=True)
        sys.exit(2)
    except OSError as exc:
        # A folder that cannot be written (read-only, not ours, full): the user's machine,
        # not a bug; one line naming the file. Any other OSError keeps its traceback.
        if exc.errno not in _FILE_ERRNOS:
            raise
        where = exc.filename if exc.filename is not None else "a file"
        click.echo(_line(f"{_command_name(argv)}: error: {where}: {exc.strerror}"), err=True)
        sys.exit(2)
    except BaseException as exc:
        if not _interrupted(exc):
            raise
        by = " by SIGTERM" if _caused_by(exc, Terminated) else ""
        click.echo(f"{_command_name(argv)}: interrupted{by}; what it had finished is kept, "
                   "nothing half-written", err=True)
        sys.exit(130)
    sys.exit(code if isinstance(code, int) else 0)

