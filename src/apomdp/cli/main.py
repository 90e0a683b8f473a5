"""``apomdp`` command line: the parser and the dispatch, nothing else.

The verbs live in their own modules (``simulate_cmds``, ``scenario_cmds``, ``model_cmds``,
``experiment_cmds``, ``server_cmds``), each with a ``register`` function. Every library error
becomes one line on stderr and exit code 2; nothing prints a traceback.
"""

from __future__ import annotations

import argparse
import logging
import os
import re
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
    scenario_cmds,
    server_cmds,
    simulate_cmds,
)
from apomdp.errors import ApomdpError, did_you_mean  # noqa: E402

EXIT_USAGE = 2


#: argparse's message for a value outside an option's choices.
_INVALID_CHOICE = re.compile(
    r"invalid choice: '(?P<word>[^']*)' \((?P<rest>choose from (?P<choices>.*))\)$"
)


def _suggest_choice(message: str) -> str:
    """argparse's invalid-choice message, with the nearest choice suggested."""
    m = _INVALID_CHOICE.search(message)
    if m is None:
        return message
    choices = [c.strip().strip("'") for c in m.group("choices").split(",")]
    hint = did_you_mean(m.group("word"), choices)
    return message[: m.start("rest")] + hint + message[m.start("rest") :] if hint else message


def _unrecognized(parser: argparse.ArgumentParser, extras: Sequence[str]) -> str:
    """``unrecognized arguments: ...``, with the nearest option of ``parser`` for each."""
    options = [o for a in parser._actions for o in a.option_strings if o.startswith("--")]
    hints = []
    for word in extras:
        if word.startswith("--"):
            flag = word.split("=", 1)[0]
            near = did_you_mean(flag, options)
            if near:
                hints.append(f"{flag}: {near.strip()}")
    text = f"unrecognized arguments: {' '.join(extras)}"
    return f"{text} ({'; '.join(hints)})" if hints else text


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are a single line (and exit code 2), suggesting the
    nearest choice for a mistyped one."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_USAGE, f"{self.prog}: error: {_suggest_choice(message)}\n")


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
    scenario_cmds.register(sub)
    model_cmds.register(sub)
    experiment_cmds.register(sub)
    server_cmds.register(sub)
    export_cmds.register(sub)
    ros1_cmds.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``apomdp`` console script."""
    parser = build_parser()
    args, extras = parser.parse_known_args(argv)
    if extras:  # named by the verb's parser, which knows the options to suggest
        verbs = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        verb = verbs.choices[args.command]
        verb.error(_unrecognized(verb, extras))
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
