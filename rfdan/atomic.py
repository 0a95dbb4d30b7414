"""Atomic file writes and the output policy: nothing a user made is lost or replaced.

Not a paper concept. Every result file and checkpoint is written to a temporary file in
the same folder and then renamed over the target, so a reader sees either the old file
or the new one, never half of one. The new file gets the mode a plain ``open`` would give
it (0666 less the umask), or keeps the mode of the file it replaces.

Write-then-rename is for regular files only. A path that names a device or a pipe
(``--json /dev/stdout``) is written through, never replaced; a symbolic link to anything
else is never followed: the rename replaces the link itself; a folder is refused.

The output policy, one rule for every command (``docs/cli.md``):

- a **folder** rfdan writes results into (``--out`` of ``train``, ``table``,
  ``reproduce``, ...; ``--keep``) is new, empty, or one rfdan made, which holds its
  :data:`MARK` (:func:`claim_folder`); any other folder is refused in one line and never
  written into;
- a **file** a command is named to write (``eval --json``, ``plot --out``, ``show --out``,
  ``kept-report --out``, ``store export``) replaces an existing file only where rfdan
  wrote that file (:func:`written_by_rfdan`: its own signature inside) or with
  ``--force``; a symbolic link there is refused, or with ``--force`` replaced (the link,
  never what it points to) (:func:`claim_file`). Both are checked before any work is done,
  so a long evaluation does not end in a refused write.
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


def _is_device(path: Path) -> bool:
    """A device or a pipe (``/dev/stdout``, a FIFO), itself or at the end of its links."""
    try:
        mode = path.stat().st_mode  # follows links; a dangling or looping one raises
    except (OSError, RuntimeError):
        return False
    return not stat.S_ISREG(mode) and not stat.S_ISDIR(mode)


def check_writable(path: str | Path, option: str) -> Path:
    """``path`` if a result can be written there; otherwise a one-line :class:`RfdanError`.

    A missing folder is fine (it is made when the file is written) as long as the nearest
    existing folder above it is writable."""
    path = Path(path)
    if _is_device(path):
        if not os.access(path, os.W_OK):
            raise RfdanError(f"{option}: {path}: permission denied")
        return path  # a device or a pipe: written through
    if path.is_dir() and not path.is_symlink():
        raise RfdanError(f"{option}: {path} is a folder, not a file")
    if path.exists() and not path.is_symlink() and not os.access(path, os.W_OK):
        raise RfdanError(f"{option}: {path}: permission denied")
    folder = path.parent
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
    if _is_device(path):
        with open(path, "wb") as f:  # a device or a pipe (through a link too): never replaced
            f.write(data)
        return path
    if path.is_dir() and not path.is_symlink():
        raise RfdanError(f"{path}: is a folder, not a file")
    target = path  # a link is replaced by the rename, never followed
    mode = (stat.S_IMODE(target.stat().st_mode)
            if target.exists() and not target.is_symlink() else 0o666 & ~_umask())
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
    except OSError as exc:  # a full disk, a quota: one line naming the file, the old kept
        os.unlink(tmp)
        raise RfdanError(f"{path}: cannot write it ({exc.strerror}); the file as it was is "
                         "kept") from None
    except BaseException:
        os.unlink(tmp)
        raise
    return path


def atomic_write_text(path: str | Path, text: str) -> Path:
    return atomic_write_bytes(path, text.encode())


def atomic_write_json(path: str | Path, data: Any) -> Path:
    return atomic_write_text(path, json.dumps(data, indent=2) + "\n")


def save_png(fig: Any, path: str | Path, tight: bool = True) -> Path:
    """A matplotlib figure to a PNG, written atomically, and closed (matplotlib is the
    optional ``[plot]`` extra, imported only here, where a picture is drawn). ``tight``:
    margins fitted to the labels (a layout pass); a figure drawn at every run's end sets
    its own instead."""
    import io

    import matplotlib.pyplot as plt
    if tight:
        fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=100, metadata={"Software": WRITTEN_BY})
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


def claim_folder(path: str | Path, option: str = "--out") -> Path:
    """A folder rfdan may write results into: missing (made), empty, or one rfdan made (it
    holds :data:`MARK`). A folder holding anything else is refused in one line, so no file
    rfdan did not write is ever replaced. A link to a folder is followed (a results folder
    on a bigger disk); a dangling or looping one is one line."""
    path = Path(path)
    if path.is_symlink() and not path.is_dir():
        raise RfdanError(f"{option}: {path} is a symbolic link to no folder (dangling, or a "
                         "loop); remove it or name another folder")
    if path.exists() and not path.is_dir():
        raise RfdanError(f"{option}: {path} is a file, not a folder")
    if path.is_dir():
        names = sorted(p.name for p in path.iterdir())
        # The mark's own temporary file: a process killed while marking the folder (a
        # grid's worker stopped by SIGTERM) left it, so the folder is rfdan's. Left in
        # place: another process may be marking the folder this moment.
        half_marks = [n for n in names if n.startswith(f".{MARK}.") and n.endswith(".tmp")]
        if names and MARK not in names and not half_marks:
            shown = ", ".join(names[:3]) + (f" and {len(names) - 3} more" if len(names) > 3 else "")
            raise RfdanError(f"{option}: {path} holds files rfdan did not write ({shown}); "
                             f"choose a new or empty folder (one an older rfdan made, "
                             f"without its mark: add an empty {MARK} file to it)")
    try:
        path.mkdir(parents=True, exist_ok=True)
        mark_folder(path)
    except OSError as exc:
        raise RfdanError(f"{option}: {path}: cannot write there ({exc.strerror})") from None
    return path


def mark_folder(path: str | Path) -> None:
    """Mark a folder rfdan made, so that it may write there again."""
    if not (Path(path) / MARK).exists():
        atomic_write_text(Path(path) / MARK, "This folder was made by rfdan, which may write "
                                             "into it again.\n")


# What rfdan puts in each kind of file it is named to write, to know it again: a JSON's
# first key, a PNG's Software text, a kept report's second line, an export's first member.
WRITTEN_BY = "rfdan"
SIGNATURES = (b'{\n  "written_by": "rfdan', b"Software\x00rfdan", b"\nWritten by `rfdan ",
              b"written_by_rfdan.npy")


def written_by_rfdan(path: str | Path) -> bool:
    """Whether rfdan wrote this file: its signature in the first 4 KB."""
    try:
        with open(path, "rb") as f:
            head = f.read(4096)
    except OSError:
        return False
    return any(signature in head for signature in SIGNATURES)


def claim_file(path: str | Path, option: str, force: bool = False) -> Path:
    """A file a command was named to write, checked before the work: new, rfdan's own
    (:func:`written_by_rfdan`), a device or a pipe, or anything else with ``force``. A
    symbolic link is refused without ``force``, and with it replaced, never followed."""
    path = Path(path)
    if not _is_device(path):
        if path.is_symlink() and not force:
            raise RfdanError(f"{option}: {path} is a symbolic link; rfdan never writes "
                             "through one (pass --force to replace the link, not what it "
                             "points to)")
        if path.exists() and not path.is_symlink() and path.is_file() and not force and \
                not written_by_rfdan(path):
            raise RfdanError(f"{option}: {path} exists and rfdan did not write it; pass "
                             "--force to replace it")
    return check_writable(path, option)
