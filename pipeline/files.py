"""Opening the files a user names, safely: only regular files, never blocking on a FIFO or device.

Every file the manifest or the command line names (recordings.csv, segments.csv, events.csv,
pdr-batch.toml, the recording files) is opened through :func:`open_regular`: the file is opened
non-blocking (so a FIFO without a writer cannot stall the run), checked to be a regular file on
the open descriptor itself (no race between the check and the read), and only then read.
"""
from __future__ import annotations

import errno
import os
import stat
from pathlib import Path
from typing import BinaryIO


class NotRegularFile(OSError):
    """The path exists but is a folder, FIFO, socket or device: nothing a pipeline should read."""


def kind_of(mode: int) -> str:
    """A word for the file type in a stat mode (for messages)."""
    for test, word in ((stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a FIFO (named pipe)"),
                       (stat.S_ISSOCK, "a socket"), (stat.S_ISCHR, "a character device"),
                       (stat.S_ISBLK, "a block device")):
        if test(mode):
            return word
    return "not a regular file"


def path_state(path: Path) -> str:
    """``"file"``, ``"missing"``, or a phrase for what else the path is (never raises).

    Unlike ``Path.exists()``, a path in a folder the user may not enter gives
    ``"not accessible (permission denied)"`` instead of raising PermissionError.
    """
    try:
        st = os.stat(path)
    except (FileNotFoundError, NotADirectoryError):
        try:
            if stat.S_ISLNK(os.lstat(path).st_mode):
                return f"a broken symbolic link (to {os.readlink(path)})"
        except OSError:
            pass
        return "missing"
    except PermissionError:
        return "not accessible (permission denied)"
    except OSError as exc:
        return f"not accessible ({exc.strerror or exc})"
    return "file" if stat.S_ISREG(st.st_mode) else kind_of(st.st_mode)


def open_regular(path: Path) -> BinaryIO:
    """Open ``path`` for binary reading if (and only if) it is a regular file.

    Raises
    ------
    FileNotFoundError, PermissionError, OSError
        As ``open`` would.
    NotRegularFile
        When the path is a folder, FIFO, socket or device (the message says which).
    """
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0) | getattr(os, "O_NOCTTY", 0)
    try:
        fd = os.open(path, flags)
    except (FileNotFoundError, PermissionError):
        raise
    except OSError:  # a folder (EISDIR), a socket (ENXIO), ...: say what the path is
        mode = os.stat(path).st_mode
        if not stat.S_ISREG(mode):
            raise NotRegularFile(errno.EINVAL, f"is {kind_of(mode)}, not a regular file", str(path)) from None
        raise
    try:
        mode = os.fstat(fd).st_mode
        if not stat.S_ISREG(mode):
            raise NotRegularFile(errno.EINVAL, f"is {kind_of(mode)}, not a regular file", str(path))
        if hasattr(os, "set_blocking"):
            os.set_blocking(fd, True)
        return os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise


def read_bytes(path: Path) -> bytes:
    """The whole content of a regular file (see :func:`open_regular`)."""
    with open_regular(path) as fh:
        return fh.read()


def describe_os_error(exc: OSError) -> str:
    """A short reason for an OSError of :func:`open_regular` or :func:`read_bytes`."""
    if isinstance(exc, NotRegularFile):
        return exc.strerror or "not a regular file"
    if isinstance(exc, FileNotFoundError):
        return "does not exist"
    if isinstance(exc, PermissionError):
        return "permission denied"
    return exc.strerror or str(exc)
