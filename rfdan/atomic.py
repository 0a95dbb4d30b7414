"""Atomic file writes: nothing a user made is lost to a crash or an interrupt.

Not a paper concept. Every result file and checkpoint is written to a temporary file in
the same folder and then renamed over the target, so a reader sees either the old file
or the new one, never half of one. The new file gets the mode a plain ``open`` would give
it (0666 less the umask), or keeps the mode of the file it replaces.

Write-then-rename is for regular files only. A path that names a device or a pipe
(``--json /dev/stdout``) is written through, never replaced; a symbolic link is followed
and its target written (atomically, if the target is a regular file); a folder is
refused. :func:`check_writable` says before any work is done whether a path can be
written, so a long evaluation does not end in a failed write.
"""
from __future__ import annotations

import json
import os
import stat
import tempfile
from pathlib import Path
from typing import Any

from rfdan.errors import RfdanError


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def check_writable(path: str | Path, option: str) -> Path:
    """``path`` if a result can be written there; otherwise a one-line :class:`RfdanError`.

    A missing folder is fine (it is made when the file is written) as long as the nearest
    existing folder above it is writable."""
    path = Path(path)
    target = path.resolve() if path.is_symlink() else path
    if target.exists():
        if target.is_dir():
            raise RfdanError(f"{option}: {path} is a folder, not a file")
        if not os.access(target, os.W_OK):
            raise RfdanError(f"{option}: {path}: permission denied")
        if not stat.S_ISREG(target.stat().st_mode):
            return path  # a device or a pipe: written through
    folder = target.parent
    while not folder.exists():
        folder = folder.parent
    if not folder.is_dir():
        raise RfdanError(f"{option}: {path}: {folder} is not a folder")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise RfdanError(f"{option}: {path}: cannot write in {folder} (permission denied)")
    return path


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (temporary file + rename); returns the path."""
    path = Path(path)
    target = path.resolve() if path.is_symlink() else path
    if target.exists() and not stat.S_ISREG(target.stat().st_mode):
        if target.is_dir():
            raise RfdanError(f"{path}: is a folder, not a file")
        with open(target, "wb") as f:  # a device or a pipe: never replaced
            f.write(data)
        return path
    mode = (stat.S_IMODE(target.stat().st_mode) if target.exists()
            else 0o666 & ~_umask())
    try:  # a folder that cannot be written is the user's to fix: one line naming the file
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".tmp")
    except OSError as exc:
        raise RfdanError(f"{path}: cannot write it ({exc.strerror})") from None
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fchmod(f.fileno(), mode)
            os.fsync(f.fileno())
        os.replace(tmp, target)
    except BaseException:
        os.unlink(tmp)
        raise
    return path


def atomic_write_text(path: str | Path, text: str) -> Path:
    return atomic_write_bytes(path, text.encode())


def atomic_write_json(path: str | Path, data: Any) -> Path:
    return atomic_write_text(path, json.dumps(data, indent=2) + "\n")


def save_png(fig: Any, path: str | Path) -> Path:
    """A matplotlib figure to a PNG, written atomically, and closed (matplotlib is the
    optional ``[plot]`` extra, imported only here, where a picture is drawn)."""
    import io

    import matplotlib.pyplot as plt
    fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=100)
    plt.close(fig)
    return atomic_write_bytes(path, buffer.getvalue())


def read_json(path: str | Path, what: str) -> Any:
    """A JSON file rfdan wrote; empty or damaged (a disk that filled, a hand edit) is one
    line naming it, never a traceback and never taken as done."""
    try:
        return json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise RfdanError(f"{path}: {what} is missing") from None
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        why = "empty" if isinstance(exc, ValueError) and not Path(path).read_bytes().strip() \
            else f"damaged ({str(exc).splitlines()[0][:80]})"
        raise RfdanError(f"{path}: {what} is {why}; delete it to make it again") from None


def read_text(path: str | Path, what: str) -> str:
    """A text file rfdan wrote, as UTF-8; unreadable or not UTF-8 is one line naming it."""
    try:
        return Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        why = "not UTF-8 text" if isinstance(exc, UnicodeDecodeError) else exc.strerror
        raise RfdanError(f"{path}: {what} cannot be read ({why})") from None


MARK = ".rfdan"  # in every folder rfdan made: it may write there again


def claim_folder(path: str | Path, option: str = "--out",
                 made_by_rfdan: tuple[str, ...] = (), only: tuple[str, ...] = ()) -> Path:
    """A folder rfdan may write results into: missing (made), empty, or one rfdan made
    (it holds :data:`MARK`; or, made before the mark, every name of ``made_by_rfdan``, or
    nothing but names of ``only``). A folder holding anything else is refused in one line,
    so no file rfdan did not write is ever replaced."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise RfdanError(f"{option}: {path} is a file, not a folder")
    if path.is_dir():
        names = sorted(p.name for p in path.iterdir())
        # The mark's own temporary file: a process killed while marking the folder (a
        # grid's worker stopped by SIGTERM) left it, so the folder is rfdan's. Left in
        # place: another process may be marking the folder this moment.
        half_marks = [n for n in names if n.startswith(f".{MARK}.") and n.endswith(".tmp")]
        ours = (MARK in names or bool(half_marks)
                or bool(made_by_rfdan and set(made_by_rfdan) <= set(names))
                or bool(only and set(names) <= set(only)))
        if names and not ours:
            shown = ", ".join(names[:3]) + (f" and {len(names) - 3} more" if len(names) > 3 else "")
            raise RfdanError(f"{option}: {path} holds files rfdan did not write ({shown}); "
                             "choose a new or empty folder")
    try:
        path.mkdir(parents=True, exist_ok=True)
        if not (path / MARK).exists():
            atomic_write_text(path / MARK, "This folder was made by rfdan, which may write "
                                           "into it again.\n")
    except OSError as exc:
        raise RfdanError(f"{option}: {path}: cannot write there ({exc.strerror})") from None
    return path
