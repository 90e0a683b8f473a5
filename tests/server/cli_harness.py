"""The ``apomdp`` command line with the robot-side verbs registered, as ``main.py`` will do.

``python -m tests.server.cli_harness serve|conduct|interact ...`` behaves like ``apomdp ...``
once ``apomdp.cli.main.build_parser`` calls ``server_cmds.register``.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from apomdp.cli import main as cli_main
from apomdp.cli.server_cmds import register

_original_build_parser = cli_main.build_parser


def build_parser() -> argparse.ArgumentParser:
    """``main.build_parser()`` plus ``server_cmds.register`` (unless main already does it)."""
    parser = _original_build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    if "serve" not in sub.choices:
        register(sub, cli_main._add_condition_options)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """``apomdp.cli.main.main`` with the extended parser (same error handling)."""
    saved = cli_main.build_parser
    cli_main.build_parser = build_parser
    try:
        return cli_main.main(argv)
    finally:
        cli_main.build_parser = saved


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
