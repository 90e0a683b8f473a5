"""The robot-side verbs: ``apomdp serve``, ``apomdp conduct`` and ``apomdp interact``.

:func:`register` adds them to the main parser; ``python -m apomdp.server`` runs
:func:`serve_main` (the ``serve`` verb on its own). Every command raises library errors, which
the caller turns into one line on stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import os
import sys
import threading
from collections.abc import Sequence
from typing import Any, NoReturn

from apomdp.cli.argtypes import byte_size, float_in
from apomdp.cli.argtypes import int_at_least as _int_at_least
from apomdp.cli.front_ends import add_front_end_options, check_front_end, remote_session
from apomdp.cli.options import add_options, renamed
from apomdp.cli.simulate_cmds import add_run_options
from apomdp.cli.tokens import add_token_options, token_of
from apomdp.cli.verbs import summary
from apomdp.config import registry
from apomdp.config.fields import Surface
from apomdp.errors import ApomdpError, ValidationError
from apomdp.service.leases import LEASE_SECONDS, MAX_LEASE_SECONDS, MIN_LEASE_SECONDS
from apomdp.service.planner_defaults import DEFAULT_PLAN_WAIT_MS, default_planners

EXIT_USAGE = 2


def _port(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer in 0..65535, got {text!r}") from None
    if not 0 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"must be an integer in 0..65535, got {value}")
    return value


_positive = _int_at_least(1)


def _non_negative_ms(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number >= 0, got {text!r}") from None
    if not value >= 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"must be a number >= 0, got {text}")
    return value


def scenario_spec(text: str) -> str | dict[str, Any]:
    """What a session is created with: a built-in name, or a TOML file's parsed content.

    Unlike the service, an unknown name is refused here, before anything starts.
    """
    spec = registry.scenario_spec(text)
    if isinstance(spec, str):
        registry.scenario(spec)  # an unknown name: one line naming the known ones
    return spec


# ----------------------------------------------------------------------- serve
def add_session_limit_options(p: argparse.ArgumentParser) -> None:
    """``--max-session-bytes`` and ``--solve-budget`` of the verbs that run a session service."""
    from apomdp.config.session_setup import DEFAULT_MAX_SESSION_BYTES, DEFAULT_SOLVE_SECONDS

    p.add_argument(
        "--max-session-bytes",
        type=byte_size,
        default=DEFAULT_MAX_SESSION_BYTES,
        metavar="BYTES",
        help="refuse a new session whose estimated memory (learner, rewards, solver) is larger, "
        f"e.g. 512M (default: {DEFAULT_MAX_SESSION_BYTES >> 20}M)",
    )
    p.add_argument(
        "--solve-budget",
        type=float_in(0.0, 1e6, lo_open=True),
        default=DEFAULT_SOLVE_SECONDS,
        metavar="SECONDS",
        help="refuse a new session whose estimated solve takes longer (naming the knobs to "
        "change), and stop any running solve there, keeping its last iterate "
        f"(default: {DEFAULT_SOLVE_SECONDS:g})",
    )


def add_db_option(p: argparse.ArgumentParser, postgres: bool = False) -> None:
    """``--db`` of the verbs that run a session store (and ``--store`` where PostgreSQL
    serves too)."""
    p.add_argument(
        "--db",
        default=None,
        metavar="PATH",
        help="SQLite session store (default: sessions.sqlite3 in the user data directory)",
    )
    if postgres:
        p.add_argument(
            "--store",
            default=None,
            metavar="TARGET",
            help="the session store: a PostgreSQL URL (postgresql://user@host:port/db; "
            "pip install 'apomdp[postgresql]') or an SQLite file; default $APOMDP_STORE, "
            "else --db's default",
        )
        p.add_argument(
            "--lease-seconds",
            type=float_in(MIN_LEASE_SECONDS, MAX_LEASE_SECONDS),
            default=None,
            metavar="S",
            help="PostgreSQL: how long a replica's hold on a session lasts unless renewed; a "
            f"replica that dies gives its sessions up after it (default {LEASE_SECONDS:g})",
        )


def store_of(args: argparse.Namespace) -> tuple[str, Any]:
    """The store ``--db`` / ``--store`` / ``$APOMDP_STORE`` name (shown, opened)."""
    from apomdp.service.store_postgres import redacted
    from apomdp.service.stores import open_store, store_target

    target = store_target(args.db, getattr(args, "store", None))
    lease = getattr(args, "lease_seconds", None)
    store = open_store(target, durable=getattr(args, "durable", False), lease_seconds=lease)
    return redacted(target), store


def add_durable_option(p: argparse.ArgumentParser) -> None:
    """``--durable`` of the verbs that run a session store."""
    p.add_argument(
        "--durable",
        action="store_true",
        help="fsync every commit (survives OS crashes too; default survives process crashes)",
    )


def add_serve_options(p: argparse.ArgumentParser) -> None:
    """Options of ``serve``."""
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default: 127.0.0.1)")
    p.add_argument(
        "--port", type=_port, default=8000, help="TCP port; 0 picks a free one (default: 8000)"
    )
    add_db_option(p, postgres=True)
    add_token_options(
        p,
        "require 'Authorization: Bearer TOKEN' on every request; mandatory on a non-loopback host",
    )
    p.add_argument(
        "--allowed-host",
        action="append",
        default=[],
        metavar="NAME",
        help="also answer requests whose Host is NAME (repeatable). Without a token the service "
        "answers only localhost and loopback addresses, against DNS rebinding; with a token, any "
        "name unless some are given (default: none)",
    )
    p.add_argument(
        "--max-body",
        type=_positive,
        default=1 << 20,
        metavar="BYTES",
        help="largest request body (default: 1048576)",
    )
    add_session_limit_options(p)
    planners = p.add_mutually_exclusive_group()
    planners.add_argument(
        "--planner-processes",
        type=_positive,
        default=None,
        metavar="N",
        help="solve background re-plans in N worker processes, off the server's GIL (default: "
        "min(4, cores - 1) with 2 cores or more, else one thread)",
    )
    planners.add_argument(
        "--planner-threads",
        type=_positive,
        default=None,
        metavar="N",
        help="solve background re-plans on N threads of the server process instead (default: "
        "worker processes, as --planner-processes says; one thread on one core)",
    )
    p.add_argument(
        "--planner-inline-ms",
        type=_non_negative_ms,
        default=None,
        metavar="MS",
        help="with planner processes, a session's re-plans expected (from its previous ones) to "
        "take less CPU than this stay in the server's planner threads (default: 0, ship every "
        "one: measured, solving in the server's process holds the GIL its steps wait for)",
    )
    p.add_argument(
        "--plan-wait-ms",
        type=float_in(0, 10_000),
        default=DEFAULT_PLAN_WAIT_MS,
        metavar="MS",
        help="longest a step of a background session waits for its re-plan still running, so "
        "that steps back to back act on the newest policy (0: never; a robot stepping every "
        f"100 ms never waits; default: {DEFAULT_PLAN_WAIT_MS:g})",
    )
    add_durable_option(p)
    p.add_argument(
        "--log-level",
        default="warning",
        choices=("critical", "error", "warning", "info", "debug"),
        help="server log level (default: warning)",
    )


def cmd_serve(args: argparse.Namespace) -> int:
    """Run the policy service until interrupted."""
    from apomdp.http.app import create_app
    from apomdp.http.hosts import allowed_hosts
    from apomdp.http.serving import bind, check_exposure, close_within, end_process, serve
    from apomdp.service.sessions import SessionService
    from apomdp.service.stores import store_target

    token = token_of(args)
    check_exposure(args.host, token)
    allowed_hosts(token, args.allowed_host)  # checked before anything starts
    store_target(args.db, args.store)  # (the options checked before anything starts)
    sock = bind(args.host, args.port)
    db, store = store_of(args)
    processes, threads = args.planner_processes, args.planner_threads
    if processes is None and threads is None:  # measured: worker processes with 2+ cores
        processes, threads = (n or None for n in default_planners())
    service = SessionService(
        store,
        planner_threads=threads,
        max_session_bytes=args.max_session_bytes,
        solve_seconds=args.solve_budget,
        planner_processes=processes,
        **({} if args.planner_inline_ms is None else {"planner_inline_ms": args.planner_inline_ms}),
        plan_wait_ms=args.plan_wait_ms,
    )
    served = False
    try:
        stored = len(store.session_ids())
        host, port = sock.getsockname()[:2]
        shown = f"[{host}]" if ":" in host else host
        print(
            f"apomdp serve: listening on http://{shown}:{port} (db {db}; restoring {stored} "
            f"stored sessions{'; token required' if token else ''}); Ctrl-C stops",
            file=sys.stderr,
            flush=True,
        )

        def restore() -> None:
            restored = service.restore()  # requests get 503 meanwhile, not a hang
            for sid, why in service.restore_errors.items():
                print(f"apomdp serve: warning: session {sid} not restored: {why}", file=sys.stderr)
            print(f"apomdp serve: ready: {restored} sessions restored", file=sys.stderr, flush=True)

        threading.Thread(target=restore, name="apomdp-restore", daemon=True).start()
        app = create_app(service, token, args.max_body, allowed_hosts=args.allowed_host)
        serve(app, sock, args.log_level)
        served = True
    finally:
        sock.close()
        if not served:
            service.close()
    # Stopped by SIGTERM or Ctrl-C: wind down for a bounded time, then end at once, even with
    # a thread still inside a solve (every acknowledged step is committed already).
    close_within(service)
    if threading.current_thread() is threading.main_thread():
        end_process(0)
    return 0


# --------------------------------------------------------------------- conduct
def cmd_conduct(args: argparse.Namespace) -> int:
    """Play simulated users against a server and print the Table 1 row (or JSON)."""
    from apomdp.cli.options import condition_of, options_from_args
    from apomdp.cli.output import (
        TABLE_HEADER,
        render_table,
        result_json,
        result_row,
        strict_json,
    )
    from apomdp.cli.progress import progress_bars
    from apomdp.client import Client
    from apomdp.client.conductor import conduct, replan_period

    options = options_from_args(args, Surface.CLI)
    cond = condition_of(options)
    try:
        replan_period(cond)
    except ValidationError as e:
        raise renamed(e) from None
    spec = scenario_spec(options["scenario"])
    workers = args.workers or (os.cpu_count() or 1)
    with Client(args.url, token_of(args), max_connections=workers) as client:
        client.health()
        with progress_bars() as bars:
            res = conduct(
                client,
                cond,
                spec,
                background=args.background,
                workers=workers,
                keep=args.keep,
                progress=bars(f"{cond.label} via {args.url}"),
            )
    if args.json:
        print(strict_json(result_json(res)))
    else:
        print(render_table(TABLE_HEADER, [result_row(res)]))
        mode = "background" if args.background else "sync"
        print(
            f"\n{cond.trials} trials x {cond.iterations} iterations, scenario "
            f"{cond.scenario.name}, seed {cond.seed}, wall {res.wall_seconds:.2f} s, "
            f"via {args.url} ({mode} re-planning, {workers} sessions at a time)"
        )
    return 0


# -------------------------------------------------------------------- interact
def _given_knobs(
    args: argparse.Namespace, fixed: tuple[str, ...], defaults: dict[str, Any]
) -> list[str]:
    from apomdp.cli.options import options_from_args

    given = options_from_args(args, Surface.SESSION, fixed, defaults).given
    return sorted(f"--{k.replace('_', '-')}" for k in given)


def cmd_interact(args: argparse.Namespace) -> int:
    """Play the user at the terminal."""
    check_front_end(args, tuple(_given_knobs(args, INTERACT_FIXED, INTERACT_DEFAULTS))
                    if args.study else ())  # fmt: skip
    if args.url is not None:
        return _interact_remote(args)
    from apomdp.cli.options import options_from_args
    from apomdp.config.session import check_name
    from apomdp.frontends import interact
    from apomdp.service.sessions import SessionService
    from apomdp.service.store import StoreError

    options = options_from_args(args, Surface.SESSION, INTERACT_FIXED, INTERACT_DEFAULTS)
    if args.session:
        check_name(args.session, "--session")
    _, store = store_of(args)
    service = SessionService(
        store, planner_threads=1, max_session_bytes=args.max_session_bytes,
        solve_seconds=args.solve_budget,
    )  # fmt: skip
    try:
        if args.session and args.session in service.store.session_ids():
            if options.given - {"scenario"}:
                raise ValidationError(
                    "--session",
                    "resumes a stored session with its own configuration; leave out "
                    + ", ".join(_given_knobs(args, INTERACT_FIXED, INTERACT_DEFAULTS)),
                )
            service.restore([args.session])
            if args.session in service.restore_errors:
                raise StoreError(service.restore_errors[args.session])
            sid = args.session
        else:
            config = options.given_values()
            config["scenario"] = scenario_spec(options["scenario"])
            config["replan"] = "background" if args.background else "sync"
            try:
                sid = service.create(config, session_id=args.session)
            except ValidationError as e:
                raise renamed(e) from None
        interact.run(service, sid, args.iterations)
    finally:
        service.close()
    return 0


def _interact_remote(args: argparse.Namespace) -> int:
    """``interact --url``: the session lives on a running service."""
    from apomdp.cli.options import options_from_args
    from apomdp.client import Client
    from apomdp.frontends import interact
    from apomdp.frontends.ports import RemotePort

    waited: list[str] = []

    def wait(message: str) -> None:
        if not waited:
            print("the operator has paused the session; waiting until it is resumed (Ctrl-C "
                  "quits)", flush=True)  # fmt: skip
        waited.append(message)

    with Client(args.url, token_of(args)) as client:
        if args.study is None:
            options = options_from_args(args, Surface.SESSION, INTERACT_FIXED, INTERACT_DEFAULTS)
            config = options.given_values()
            config["scenario"] = scenario_spec(options["scenario"])
            config["replan"] = "background" if args.background else "sync"
            sid, _ = remote_session(client, args, config, set(options.given))
            interact.run(RemotePort(client, sid, wait), iterations=args.iterations)
            return 0
        while True:
            port = RemotePort.participant(client, args.study, args.participant, wait=wait)
            interact.run(port, iterations=args.iterations)
            nxt = client.participant(args.study, args.participant)["next_session"]
            if nxt is None or nxt == port.session_id or args.iterations is not None:
                return 0
            try:
                answer = input(f"\nnext: session {nxt}; press Enter to start it, q to stop: ")
            except (EOFError, KeyboardInterrupt):
                return 0
            if answer.strip().lower() in ("q", "quit", "exit"):
                return 0


#: Session knobs ``interact`` does not offer as options (``--background`` picks ``replan``).
INTERACT_FIXED = ("replan", "spawn_key")
#: Where ``interact``'s defaults differ from the service's.
INTERACT_DEFAULTS = {"scenario": "real"}


def add_interact_options(p: argparse.ArgumentParser) -> None:
    """Options of ``interact``: every session knob, plus the terminal's own."""
    add_options(p, Surface.SESSION, INTERACT_FIXED, INTERACT_DEFAULTS)
    p.add_argument(
        "--background", action="store_true", help="re-plan in the background (default: sync)"
    )
    add_db_option(p, postgres=True)
    add_session_limit_options(p)
    p.add_argument(
        "--session",
        default=None,
        metavar="ID",
        help="resume this stored session, or create it under this id (default: a new session)",
    )
    add_front_end_options(p)
    p.add_argument(
        "--iterations",
        type=_positive,
        default=None,
        help="stop after N robot actions, once the state after the last one is reported "
        "(N + 1 states, N transitions learned; default: until q)",
    )


# -------------------------------------------------------------------- register
def register(subparsers: Any) -> None:
    """Add ``serve``, ``conduct`` and ``interact`` to the main parser's subcommands.

    Parameters
    ----------
    subparsers
        What ``ArgumentParser.add_subparsers`` returned.
    """
    p = subparsers.add_parser(
        "serve",
        help=summary("serve"),
        description="Serve αPOMDP sessions over HTTP/JSON: a robot reports its user's state "
        "and gets the next action; every step is stored in SQLite before the reply and "
        "sessions resume after a restart. OpenAPI docs at /docs.",
    )
    add_serve_options(p)
    p.set_defaults(func=cmd_serve)

    p = subparsers.add_parser(
        "conduct",
        help=summary("conduct"),
        description="Run one condition like 'simulate', but each trial is a session on the "
        "server at --url, driven over HTTP; prints the same row (or JSON). Sync re-planning "
        "reproduces 'simulate' exactly for the same seed. --workers is the number of "
        "sessions run at a time.",
    )
    add_options(p, Surface.CLI)
    add_run_options(p, memory=False)
    p.add_argument(
        "--url", required=True, help="server base URL, e.g. http://127.0.0.1:8000 (required)"
    )
    add_token_options(p, "bearer token")
    p.add_argument(
        "--background",
        action="store_true",
        help="background re-planning (default: sync, which reproduces 'simulate')",
    )
    p.add_argument("--keep", action="store_true", help="keep the sessions on the server")
    p.set_defaults(func=cmd_conduct)

    p = subparsers.add_parser(
        "interact",
        help=summary("interact"),
        description="The real-user trial at a terminal: the program asks for the user's state "
        "variable by variable (a level number, or a label of a labelled variable), names the "
        "robot's action and learns from the next state reported; q quits. Sessions are stored "
        "like server sessions and can be resumed with --session.",
    )
    add_interact_options(p)
    p.set_defaults(func=cmd_interact)


# ------------------------------------------------------------------ standalone
class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}\n")


def serve_main(argv: Sequence[str] | None = None) -> int:
    """``python -m apomdp.server [serve options]``."""
    parser = _Parser(prog="python -m apomdp.server", description="Run the apomdp policy service.")
    add_serve_options(parser)
    args = parser.parse_args(argv)
    try:
        return cmd_serve(args)
    except ApomdpError as e:
        print(f"apomdp serve: error: {e}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        return 130


__all__ = [
    "add_db_option",
    "add_durable_option",
    "add_interact_options",
    "add_serve_options",
    "cmd_conduct",
    "cmd_interact",
    "cmd_serve",
    "register",
    "scenario_spec",
    "serve_main",
]
