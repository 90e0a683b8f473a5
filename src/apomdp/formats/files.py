"""Output files written safely: the destination checked up front, the content atomically.

:func:`check_output_file` and :func:`check_output_dir` refuse a destination that cannot be
written *before* any work is done (a folder where a file is expected, a missing parent folder,
a location that refuses new files), with a one-line :class:`~apomdp.errors.ValidationError`
naming the path. :func:`write_text_atomic` writes to a temporary file next to the destination and
renames it into place, so a failed write leaves nothing behind and a reader never sees half a
file.
"""

from __future__ import annotations

import contextlib
import errno
import io
import os
import secrets
import stat
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any, BinaryIO

from apomdp.errors import ValidationError

__all__ = [
    "TEMPORARY_GLOB",
    "check_not_input",
    "check_output_dir",
    "check_output_file",
    "read_text_file",
    "replace_atomically",
    "write_bytes_atomic",
    "write_text_atomic",
]


def _reason(exc: OSError) -> str:
    return exc.strerror or str(exc)


def _folder_of(path: Path) -> Path:
    return path.parent if str(path.parent) else Path(".")


#: The names of the temporary files of :func:`replace_atomically` (a glob, in the same folder).
TEMPORARY_GLOB = ".*.*-*.tmp"


def _temporary(path: Path) -> tuple[Path, int]:
    """A new, empty temporary file next to ``path`` (open for writing)."""
    tmp = path.with_name(f".{path.name[:100]}.{os.getpid()}-{secrets.token_hex(4)}.tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    return tmp, fd


#: How long :func:`open_input` waits for a writer to connect to a named pipe (seconds).
FIFO_WAIT = 5.0


class _Prefixed(io.RawIOBase):
    """A file descriptor read from, with bytes already read from it served first."""

    def __init__(self, first: bytes, fd: int) -> None:
        self._first = first
        self._fd = fd

    def readable(self) -> bool:
        return True

    def fileno(self) -> int:
        return self._fd

    def readinto(self, buffer: Any) -> int:
        view = memoryview(buffer).cast("B")
        if self._first:
            n = min(len(view), len(self._first))
            view[:n] = self._first[:n]
            self._first = self._first[n:]
            return n
        data = os.read(self._fd, len(view))
        view[: len(data)] = data
        return len(data)

    def close(self) -> None:
        if not self.closed:
            os.close(self._fd)
        super().close()


def open_input(path: str | os.PathLike[str], wait: float | None = None) -> BinaryIO:
    """``path`` opened for binary reading, without hanging on a named pipe nobody writes to.

    The file is opened non-blocking, so ``open`` returns at once even for a FIFO. A FIFO is then
    given ``wait`` seconds (default :data:`FIFO_WAIT`) for a writer to connect (one racing this
    open is found); reads are blocking again afterwards.

    Raises
    ------
    OSError
        If it cannot be opened, or is a FIFO no writer connected to within ``wait`` seconds.
    """
    fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    try:
        if not stat.S_ISFIFO(os.fstat(fd).st_mode):
            os.set_blocking(fd, True)
            return os.fdopen(fd, "rb")
        if wait is None:
            wait = FIFO_WAIT
        first = b""
        deadline = time.monotonic() + wait
        while True:
            try:
                first = os.read(fd, 1 << 16)
            except BlockingIOError:
                break  # a writer is connected; its data will come
            if first:
                break
            if time.monotonic() >= deadline:
                raise OSError(errno.EPIPE, f"a named pipe no writer connected to within {wait:g} s")
            time.sleep(0.02)
        os.set_blocking(fd, True)
        return io.BufferedReader(_Prefixed(first, fd))
    except BaseException:
        os.close(fd)
        raise


def read_text_file(path: str | os.PathLike[str], field: str, max_bytes: int) -> str:
    """The UTF-8 text of a file of at most ``max_bytes`` bytes (a byte-order mark dropped),
    read without hanging on a named pipe (:func:`open_input`).

    Raises
    ------
    ValidationError
        Naming ``field``: ``file not found: PATH``, ``cannot read PATH: REASON`` (a folder, no
        permission, not UTF-8), or ``PATH is larger than N MiB``.
    """
    where = os.fspath(path)
    try:
        with open_input(path) as f:
            raw = f.read(max_bytes + 1)
        if len(raw) > max_bytes:
            raise ValidationError(field, f"{where} is larger than {max_bytes / 2**20:g} MiB")
        return raw.decode("utf-8-sig")
    except FileNotFoundError:
        raise ValidationError(field, f"file not found: {where}") from None
    except (OSError, UnicodeDecodeError) as e:
        reason = e.strerror if isinstance(e, OSError) and e.strerror else str(e)
        raise ValidationError(field, f"cannot read {where}: {reason}") from None


def check_output_file(path: str | os.PathLike[str], field: str) -> Path:
    """Check that a file can be written at ``path`` (without writing it).

    Parameters
    ----------
    path
        The destination file; it may exist (it will be replaced).
    field
        The option or argument named in the error, e.g. ``"--policy-out"``.

    Returns
    -------
    Path
        ``path`` as a :class:`~pathlib.Path`.

    Raises
    ------
    ValidationError
        If ``path`` is a folder, its folder does not exist or is not a folder, or the folder
        refuses a new file (probed by creating and removing a temporary file).
    """
    p = Path(path)
    folder = _folder_of(p)
    if p.is_dir():
        raise ValidationError(field, f"{p} is a folder, expected a file name")
    if not folder.exists():
        raise ValidationError(field, f"cannot write {p}: the folder {folder} does not exist")
    if not folder.is_dir():
        raise ValidationError(field, f"cannot write {p}: {folder} is not a folder")
    try:
        tmp, fd = _temporary(p)
    except OSError as exc:
        raise ValidationError(field, f"cannot write {p}: {_reason(exc)}") from None
    os.close(fd)
    with contextlib.suppress(OSError):
        tmp.unlink()
    return p


def check_not_input(
    path: str | os.PathLike[str],
    field: str,
    inputs: Mapping[str, str | os.PathLike[str] | None],
) -> None:
    """Refuse to write ``path`` over one of a command's inputs (a file, or a file inside an
    input folder), whatever the path says (links and ``..`` resolved).

    Parameters
    ----------
    path
        The output file.
    field
        The option named in the error (``"--out"``).
    inputs
        The inputs by the option that names them (``{"--db": db}``); ``None`` ones are skipped.

    Raises
    ------
    ValidationError
        Naming ``field`` and the input.
    """
    out = Path(path).resolve()
    for name, given in inputs.items():
        if given is None:
            continue
        src = Path(given).resolve()
        inside = src.is_dir() and out.is_file() and out.is_relative_to(src)
        same = out == src
        with contextlib.suppress(OSError):
            same = same or (out.exists() and src.exists() and os.path.samefile(out, src))
        if same or inside:
            what = f"a file of the input {name}" if inside and not same else f"the input {name}"
            raise ValidationError(
                field, f"{Path(path)} is {what}; write the output to another file"
            )


def check_output_dir(path: str | os.PathLike[str], field: str) -> Path:
    """Check that ``path`` is, or can be created as, a folder to write in (creating nothing).

    Parameters
    ----------
    path
        The folder: an existing one, or a new one in an existing folder.
    field
        The option named in the error, e.g. ``"--out"``.

    Returns
    -------
    Path
        ``path`` as a :class:`~pathlib.Path`.

    Raises
    ------
    ValidationError
        If ``path`` is a file, its parent folder does not exist, or the folder (or, for a new
        one, its parent) refuses a new entry (probed by creating and removing a temporary file).
    """
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise ValidationError(field, f"{p} is a file, expected a folder")
    target = p
    if not p.exists():
        target = _folder_of(p)
        if not target.is_dir():
            what = "does not exist" if not target.exists() else "is not a folder"
            raise ValidationError(field, f"cannot create {p}: the folder {target} {what}")
    try:
        tmp, fd = _temporary(target / "probe")
    except OSError as exc:
        verb = "write in" if target == p else "create"
        raise ValidationError(field, f"cannot {verb} {p}: {_reason(exc)}") from None
    os.close(fd)
    with contextlib.suppress(OSError):
        tmp.unlink()
    return p


def write_text_atomic(path: str | os.PathLike[str], text: str, field: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` through a temporary file and a rename (see
    :func:`write_bytes_atomic`)."""
    write_bytes_atomic(path, text.encode("utf-8"), field)


def write_bytes_atomic(path: str | os.PathLike[str], data: bytes, field: str) -> None:
    """Write ``data`` to ``path`` through a temporary file and a rename.

    Parameters
    ----------
    path
        The destination file (replaced if it exists; a symbolic link's target is replaced).
    data
        The content.
    field
        The option or argument named in an error.

    Raises
    ------
    ValidationError
        If the file cannot be written (see :func:`check_output_file`); nothing is left behind.
    """
    p = check_output_file(path, field)
    if p.is_symlink():  # write through the link (replacing the link itself would break it)
        p = check_output_file(p.resolve(), field)
    try:
        replace_atomically(p, data)
    except OSError as exc:
        raise ValidationError(field, f"cannot write {p}: {_reason(exc)}") from None


def replace_atomically(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file next to it, synced, then renamed over
    ``path``: a reader sees the old content or the new one, never a part; a crash leaves at most
    a temporary file (``.<name>.<pid>-<hex>.tmp``, see :data:`TEMPORARY_GLOB`).

    The one atomic write of the package (:func:`write_bytes_atomic` adds the checks and the
    one-line error of a user's output file).

    Raises
    ------
    OSError
        If the folder refuses the temporary file, the disk is full, ... (nothing is left behind).
    """
    tmp: Path | None = None
    try:
        tmp, fd = _temporary(path)
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
        tmp = None
    finally:
        if tmp is not None:
            with contextlib.suppress(OSError):
                tmp.unlink()
