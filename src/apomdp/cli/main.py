"""``apomdp`` command line: the parser and the dispatch, nothing else.

The verbs live in their own modules (``simulate_cmds``, ``model_cmds``, ``experiment_cmds``,
``server_cmds``), each with a ``register`` function. Every library error becomes one line on
stderr and exit code 2; nothing prints a traceback.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
from collections.abc import Sequence
from concurrent.futures.process import BrokenProcessPool
from typing import NoReturn

from apomdp.cli.blas import limit_blas_threads

limit_blas_threads()  # before numpy loads (see apomdp.cli.blas)

from apomdp import __version__  # noqa: E402
from apomdp.cli import (  # noqa: E402
    experiment_cmds,
    export_cmds,
    model_cmds,
    ros1_cmds,
    server_cmds,
    simulate_cmds,
)
from apomdp.errors import ApomdpError  # noqa: E402

EXIT_USAGE = 2


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are a single line (and exit code 2)."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser."""
    parser = _Parser(
        prog="apomdp",
        description="αPOMDP: user-adaptive decision-making for social robots.",
    )
    parser.add_argument("--version", action="version", version=f"apomdp {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    simulate_cmds.register(sub)
    model_cmds.register(sub)
    experiment_cmds.register(sub)
    server_cmds.register(sub)
    export_cmds.register(sub)
    ros1_cmds.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``apomdp`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not logging.getLogger().handlers:
        logging.basicConfig(level=logging.WARNING, format="apomdp: warning: %(message)s")
    try:
        code = int(args.func(args))
    except ApomdpError as e:
        print(f"apomdp {args.command}: error: {e}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print(f"apomdp {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenProcessPool:
        kept = "; finished conditions are kept" if args.command in ("run", "reproduce") else ""
        print(
            f"apomdp {args.command}: error: a worker process died (out of memory? try fewer "
            f"--workers){kept}",
            file=sys.stderr,
        )
        return 1
    except BrokenPipeError:  # e.g. `apomdp ... | head`
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0
    return code


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
