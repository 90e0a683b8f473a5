"""Telling a waiting user which SARSOP kernel numba is compiling, as it happens.

numba compiles a kernel on its first call in a process unless its on-disk cache holds it (then
it loads it in milliseconds). Only a real compilation emits numba's ``"numba:compile"`` event,
so listening to it tells a cold cache from a warm one exactly, kernel by kernel, without
guessing from elapsed time.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

from numba.core import event

#: The first line said when a kernel has to be compiled (the cache does not hold it).
COMPILE_NOTICE = (
    "compiling the SARSOP kernels this call needs (once per installation and version; later "
    "runs load them from numba's cache)"
)

_PACKAGE = __name__.rpartition(".")[0]


class _Announcer(event.Listener):
    """Says :data:`COMPILE_NOTICE`, then one line per kernel of ``package`` compiled."""

    def __init__(self, notice: Callable[[str], None], package: str) -> None:
        self.notice = notice
        self.package = package
        self.t0 = time.perf_counter()
        self.kernels = 0

    def _name(self, ev: event.Event) -> str | None:
        py_func = getattr(ev.data.get("dispatcher"), "py_func", None)
        module = getattr(py_func, "__module__", "") or ""
        if module != self.package and not module.startswith(self.package + "."):
            return None
        return f"{module.rpartition('.')[2]}.{getattr(py_func, '__name__', '?')}"

    def on_start(self, ev: event.Event) -> None:
        name = self._name(ev)
        if name is None:
            return
        if self.kernels == 0:
            self.notice(COMPILE_NOTICE)
        self.kernels += 1
        self.notice(
            f"compiling kernel {self.kernels}: {name} ({time.perf_counter() - self.t0:.1f} s)"
        )

    def on_end(self, ev: event.Event) -> None:
        pass

    def finish(self) -> None:
        if self.kernels:
            self.notice(
                f"compiled {self.kernels} kernel(s) in {time.perf_counter() - self.t0:.1f} s"
            )


@contextmanager
def announce_compiles(
    notice: Callable[[str], None] | None, package: str = _PACKAGE
) -> Iterator[Any]:
    """Within the block, call ``notice`` when numba compiles a kernel of ``package``.

    Parameters
    ----------
    notice
        Called with :data:`COMPILE_NOTICE` before the first compilation, with
        ``"compiling kernel N: module.name (T s)"`` as each kernel starts (``T`` since the block
        began), and with a summary at the end of the block. Nothing is said when every kernel
        is loaded from the cache. ``None``: nothing is said.
    package
        Whose kernels are announced (default: this package's).
    """
    if notice is None:
        yield None
        return
    listener = _Announcer(notice, package)
    with event.install_listener("numba:compile", listener):
        yield listener
    listener.finish()
