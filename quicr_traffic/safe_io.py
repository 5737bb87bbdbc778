"""Opening files a user or another program may have replaced: only regular files, bounded reads.

A results folder, a scenario file or an input table may hold a symbolic link, a FIFO or a
device where a file is expected. Reading a FIFO blocks forever, reading ``/dev/zero`` never
ends, and following a link out of a results folder reads (or, for a lock, writes) a file of
the user's. Everything here opens with ``O_NONBLOCK`` (a FIFO opens at once, and is then
refused) and checks what was opened with ``fstat``, so a file swapped between a check and
the open is caught too. This module imports nothing of the package: every layer may use it.
"""

from __future__ import annotations

import errno
import os
import stat
from pathlib import Path
from typing import BinaryIO


class UnsafeFileError(OSError):
    """A path is not a regular file (a link where none is allowed, a FIFO, a device, a folder) or is too large.

    ``str()`` is the reason, naming the path, in one line.
    """

    def __init__(self, reason: str):
        super().__init__(reason)
        self.reason = reason

    def __str__(self) -> str:
        return self.reason


def open_regular(path: Path, *, follow: bool = False, limit: int | None = None) -> BinaryIO:
    """Open ``path`` for reading if it is a regular file (of at most ``limit`` bytes).

    Args:
        path: the file.
        follow: follow a symbolic link in the last component (a file the user named);
            without it a link is refused (a file inside a results folder).
        limit: the most bytes the file may hold; None: no bound.

    Raises:
        UnsafeFileError: a link (without ``follow``), a FIFO, a device, a socket, a folder,
            or a file larger than ``limit``.
        OSError: the file cannot be opened (missing, permissions).
    """
    path = Path(path)
    flags = os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0)
    if not follow:
        flags |= getattr(os, "O_NOFOLLOW", 0)
    try:
        fd = os.open(path, flags)
    except OSError as exc:
        if exc.errno == errno.ELOOP and not follow:
            raise UnsafeFileError(f"{path}: is a symbolic link, not a file this tool wrote") from None
        if exc.errno in (errno.ENXIO, errno.EISDIR):
            raise UnsafeFileError(f"{path}: {kind(path)}, not a regular file") from None
        raise
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            raise UnsafeFileError(f"{path}: {_kind(info.st_mode)}, not a regular file")
        if limit is not None and info.st_size > limit:
            raise UnsafeFileError(f"{path}: holds {info.st_size} bytes, more than the {limit} expected")
        # Reads of a regular file never block; blocking mode is restored for the caller's reads.
        os.set_blocking(fd, True)
        return os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise


def read_regular(path: Path, *, follow: bool = False, limit: int | None = None) -> bytes:
    """The bytes of a regular file, as :func:`open_regular` allows; never more than ``limit``.

    A file that grows past ``limit`` between the check and the read is refused as well.
    """
    with open_regular(path, follow=follow, limit=limit) as handle:
        data = handle.read() if limit is None else handle.read(limit + 1)
    if limit is not None and len(data) > limit:
        raise UnsafeFileError(f"{path}: holds more than the {limit} bytes expected")
    return data


def kind(path: Path) -> str:
    """What ``path`` is, as words ("is a folder", "is a FIFO", "does not exist", ...), following links."""
    try:
        return _kind(os.stat(path).st_mode)
    except FileNotFoundError:
        return "does not exist"
    except OSError as exc:
        return f"cannot be examined ({exc.strerror or exc})"


def _kind(mode: int) -> str:
    if stat.S_ISREG(mode):
        return "is a regular file"
    if stat.S_ISDIR(mode):
        return "is a folder"
    if stat.S_ISFIFO(mode):
        return "is a FIFO (named pipe)"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "is a device"
    if stat.S_ISSOCK(mode):
        return "is a socket"
    return "is a special file"


def is_regular(path: Path, *, follow: bool = True) -> bool:
    """Whether ``path`` is a regular file (a link to one counts only with ``follow``)."""
    try:
        mode = (os.stat if follow else os.lstat)(path).st_mode
    except OSError:
        return False
    return stat.S_ISREG(mode)


def is_link_or_not_folder(path: Path) -> bool:
    """Whether ``path`` exists but is not a plain folder (a link, even to a folder, counts)."""
    try:
        mode = os.lstat(path).st_mode
    except FileNotFoundError:
        return False
    return not stat.S_ISDIR(mode)


def temporary_name(path: Path) -> str:
    """A fresh hidden name beside ``path`` for its temporary file (``.NAME.XXXXXXXX.tmp``).

    Writers choose it before creating the file (``os.open(..., O_CREAT | O_EXCL)``), so a
    Ctrl-C that lands while the file is being created still finds it to remove; inside
    ``tempfile.mkstemp`` it could land after the file existed and before its name came back.
    """
    import secrets

    return str(Path(path).parent / f".{Path(path).name}.{secrets.token_hex(4)}.tmp")

