"""Exclusive locks on files: one writer of a results folder or a session database at a time.

The lock is the operating system's (``flock``, through :mod:`filelock`), so it dies with the
process that held it: a killed run leaves a lock file that blocks nobody. The holder writes
its pid and command line into the lock file, so that the one refused can say who holds it.
"""

from __future__ import annotations

import contextlib
import os
import sys
from pathlib import Path

from filelock import FileLock, Timeout

__all__ = ["LockHeld", "command_line", "hold"]

#: Longest command line kept in a lock file (characters).
MAX_COMMAND = 200


class LockHeld(Exception):
    """Another process (or another holder in this one) holds the lock.

    Attributes
    ----------
    holder
        Who, as its lock file says: ``"pid 123: apomdp serve --db s.db"`` (``""`` if unknown).
    """

    def __init__(self, holder: str) -> None:
        super().__init__(holder)
        self.holder = holder

    def suffix(self) -> str:
        """`` (pid 123: apomdp serve ...)`` for a message, or ``""``."""
        return f" ({self.holder})" if self.holder else ""


def _printable(text: str) -> str:
    return "".join(c if c.isprintable() else "?" for c in text)


def _holder(path: Path) -> str:
    with contextlib.suppress(OSError, ValueError, UnicodeDecodeError):
        pid, _, command = path.read_text(encoding="utf-8").strip().partition(" ")
        who = f"pid {int(pid)}"
        return f"{who}: {_printable(command)}" if command else who
    return ""


def command_line() -> str:
    """This process's command line, as a person would type it (``apomdp serve --db s.db``,
    ``python -m apomdp.server ...``), shortened to :data:`MAX_COMMAND` characters."""
    spec = getattr(sys.modules.get("__main__"), "__spec__", None)
    if spec is not None and spec.name:
        name = "python -m " + spec.name.removesuffix(".__main__")
    elif sys.argv and sys.argv[0] and sys.argv[0] != "-c":
        name = Path(sys.argv[0]).name
    else:
        name = "python"
    line = " ".join([name, *sys.argv[1:]])
    return line if len(line) <= MAX_COMMAND else line[: MAX_COMMAND - 3] + "..."


def hold(path: str | os.PathLike[str]) -> FileLock:
    """Take the exclusive lock of ``path`` (created if missing) without waiting.

    Returns
    -------
    FileLock
        The held lock; ``release()`` it when done (or let the process end).

    Raises
    ------
    LockHeld
        If another holder has it.
    OSError
        If the lock file cannot be created or opened.
    """
    p = Path(path)
    lock = FileLock(p, timeout=0, thread_local=False)
    try:
        lock.acquire()
    except Timeout:
        raise LockHeld(_holder(p)) from None
    with contextlib.suppress(OSError):  # who holds it, for the message of a second one
        p.write_text(f"{os.getpid()} {command_line()}\n", encoding="utf-8")
    return lock
