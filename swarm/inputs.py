"""Reading a file the user named (or making a folder there): one error, one line, naming it.

Every file a command reads because the user pointed at it (a scenario, credentials, a Zenoh
configuration, a certificate, a run record or summary) is read through :func:`read_bytes` or
:func:`read_text`. A missing file, a folder, an unreadable file or bytes that are not UTF-8
raise :class:`InputFileError` (a ValueError, so the commands' existing ``except ValueError``
gives exit 2) whose message is ``PATH: cannot read WHAT: REASON``, never a traceback.
"""

from __future__ import annotations

import errno
import os
import time
from pathlib import Path


class InputFileError(ValueError):
    """A file the user named cannot be read. ``path`` the file, ``reason`` why (without it)."""

    def __init__(self, path: Path | str, reason: str) -> None:
        self.path = Path(path)
        self.reason = reason
        super().__init__(f"{path}: {reason}")


def read_bytes(path: Path | str, *, what: str) -> bytes:
    """The bytes of ``path``, a file holding ``what`` (``"scenario"``, ``"run record"``)."""
    try:
        return Path(path).read_bytes()
    except OSError as exc:
        raise InputFileError(path, f"cannot read {what}: {_why(exc)}") from None


def read_text(path: Path | str, *, what: str) -> str:
    """The text of ``path``, which must be UTF-8."""
    data = read_bytes(path, what=what)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise InputFileError(
            path,
            f"{what} is not UTF-8 text (byte 0x{data[exc.start]:02x} at offset {exc.start}, "
            f"line {line})",
        ) from None


def output_folder(path: Path | str, *, what: str) -> Path:
    """Create the folder ``path`` (holding ``what``) if need be; InputFileError naming it when
    it cannot be (a file is there, no permission)."""
    try:
        Path(path).mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        reason = "a file is there" if exc.errno == errno.EEXIST else _why(exc)
        raise InputFileError(path, f"cannot create {what}: {reason}") from None
    return Path(path)


def new_run_folder(stem: str, *, root: Path = Path("runs")) -> Path:
    """A fresh folder ``root/STEM-YYYYmmdd-HHMMSS`` (UTC), ``-2``, ``-3``... when one of that
    second exists already: two runs started in the same second (a test, a script) must never
    write into one record. InputFileError when it cannot be created."""
    base = root / f"{stem}-{time.strftime('%Y%m%d-%H%M%S', time.gmtime())}"
    output_folder(root, what="the runs folder")
    for n in range(1, 1000):
        path = base if n == 1 else base.with_name(f"{base.name}-{n}")
        try:
            path.mkdir()
        except FileExistsError:
            continue
        except OSError as exc:
            raise InputFileError(path, f"cannot create the run folder: {_why(exc)}") from None
        return path
    raise InputFileError(base, "cannot create the run folder: 999 of that second exist")


def _why(exc: OSError) -> str:
    """The reason of an OSError in a few words (``no such file``, ``is a folder``)."""
    if exc.errno == errno.ENOENT:
        return "no such file"
    if exc.errno == errno.EISDIR:
        return "is a folder, not a file"
    if exc.errno in (errno.EACCES, errno.EPERM):
        return "permission denied"
    return exc.strerror or os.strerror(exc.errno or 0) or str(exc)
