"""The ``apomdp`` command line: the parser and its dispatch (:mod:`~apomdp.cli.main`), one
module per group of verbs (``*_cmds``, imported only when their verb runs, so ``--help``
loads neither numpy nor the kernels), and the shared options, argument types, output and
progress bars.
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the names, for type checkers; at run time they load on first use
    from apomdp.cli.main import build_parser, main, run

#: Where each public name lives (imported on first use).
_NAMES = {
    "build_parser": "apomdp.cli.main",
    "main": "apomdp.cli.main",
    "run": "apomdp.cli.main",
}

__all__ = [
    "build_parser",
    "main",
    "run",
]


def __getattr__(name: str) -> Any:
    if name not in _NAMES:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(import_module(_NAMES[name]), name)
    globals()[name] = value
    return value
