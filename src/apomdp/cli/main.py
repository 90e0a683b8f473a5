"""``apomdp`` command line: the parser and the dispatch, nothing else.

The verbs live in their own modules (``simulate_cmds``, ``scenario_cmds``, ``model_cmds``,
``experiment_cmds``, ``server_cmds``, ``export_cmds``, ``ros1_cmds``), each with a ``register``
function; :data:`VERBS` maps each verb to its module, which is imported only when needed.
Every library error becomes one line on stderr and exit code 2; nothing prints a traceback.
"""

from __future__ import annotations

import argparse
import atexit
import contextlib
import importlib
import logging
import os
import re
import sys
import threading
from collections.abc import Sequence
from concurrent.futures import BrokenExecutor
from typing import Any, NoReturn

from apomdp.cli.blas import limit_blas_threads

limit_blas_threads()  # before numpy loads (see apomdp.cli.blas)

from apomdp import __version__  # noqa: E402
from apomdp.cli.verbs import VERBS as _VERBS  # noqa: E402
from apomdp.errors import ApomdpError, did_you_mean  # noqa: E402

EXIT_USAGE = 2

#: The module of ``apomdp.cli`` that registers each verb, in the order of ``--help`` (see
#: :mod:`apomdp.cli.verbs`, which also gives each verb's summary).
VERBS: dict[str, str] = {verb: v.module for verb, v in _VERBS.items()}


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
            if flag in options:  # given before the verb (``apomdp --json solve``)
                hints.append(f"{flag}: put it after the verb")
            elif near:
                hints.append(f"{flag}: {near.strip()}")
    text = f"unrecognized arguments: {' '.join(extras)}"
    return f"{text} ({'; '.join(hints)})" if hints else text


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are a single line (and exit code 2), suggesting the
    nearest choice for a mistyped one."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_USAGE, f"{self.prog}: error: {_suggest_choice(message)}\n")


def _top_parser() -> tuple[argparse.ArgumentParser, Any]:
    """The ``apomdp`` parser with no verb yet, and its subparsers object."""
    parser = _Parser(
        prog="apomdp",
        description="αPOMDP: user-adaptive decision-making for social robots.",
    )
    parser.add_argument("--version", action="version", version=f"apomdp {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    return parser, sub


def build_parser(verb: str | None = None) -> argparse.ArgumentParser:
    """The argument parser: of every verb, or only of ``verb`` if it is one (see :data:`VERBS`)."""
    parser, sub = _top_parser()
    modules = [VERBS[verb]] if verb in VERBS else list(dict.fromkeys(VERBS.values()))
    for name in modules:
        importlib.import_module(f"apomdp.cli.{name}").register(sub)
    return parser


def summary_parser() -> argparse.ArgumentParser:
    """The parser of ``apomdp --help``: every verb with its summary, none of its options.

    It imports no verb module (their options load numpy, the agent and the registries), so
    ``--help``, ``--version`` and a mistyped verb (with its suggestion) answer at once.
    """
    parser, sub = _top_parser()
    for verb, v in _VERBS.items():
        sub.add_parser(verb, help=v.summary, add_help=False)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``apomdp`` console script."""
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv and argv[0] in VERBS:
        parser = build_parser(argv[0])
        args, extras = parser.parse_known_args(argv)
    else:  # --help, --version, no verb, a mistyped one: each ends in the summary parser
        args, _ = summary_parser().parse_known_args(argv)
        parser = build_parser(args.command)  # a verb after an option: parse it properly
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
    except BrokenExecutor:  # a process pool's worker died (BrokenProcessPool)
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


def _exit_now(code: int) -> NoReturn:
    """Exit with ``code``, skipping the interpreter's teardown when nothing else runs.

    Freeing every module and object of a process that loaded numba and LLVM takes about 0.17 s,
    a fifth of a small solve. When no other thread and no child process is alive, the output
    is flushed and the ``atexit`` handlers run (what a normal exit does that matters), then the
    process ends at once, as ``mypy`` does. Otherwise it exits normally, as it does under a
    profiler or a debugger, and for ``python -m apomdp.cli.main``.
    """
    mp = sys.modules.get("multiprocessing")  # not imported: no child processes
    others = threading.active_count() > 1 or (mp is not None and mp.active_children())
    if others or sys.getprofile() is not None or sys.gettrace() is not None:
        sys.exit(code)  # (a profiler or debugger reports at the normal exit)
    atexit._run_exitfuncs()
    logging.shutdown()
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(OSError, ValueError):  # a closed pipe or stream
            stream.flush()
    os._exit(code)


def run() -> NoReturn:
    """Entry point of the ``apomdp`` console script: :func:`main`, then a quick exit."""
    try:
        code = main()
    except SystemExit as done:  # --help, --version, usage errors
        if done.code is None or isinstance(done.code, int):
            _exit_now(done.code or 0)
        raise
    _exit_now(code)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
