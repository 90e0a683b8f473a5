"""``apomdp store``: migrate a session store to this version's schema, or copy it into another
(SQLite to PostgreSQL and back), verified by row counts, row digests and model digests."""

from __future__ import annotations

import argparse
from typing import Any

from apomdp.cli.verbs import summary
from apomdp.errors import ApomdpError


def _open(target: str, existing: bool = True) -> Any:
    """The store ``target`` names, claimed (no service may write it meanwhile); an SQLite file
    must exist unless ``existing`` is false (a copy's destination may be new)."""
    from apomdp.service.store import Store
    from apomdp.service.store_postgres import is_postgres_url
    from apomdp.service.stores import open_store

    store = Store.existing(target) if existing and not is_postgres_url(target) else open_store(
        target)  # fmt: skip
    store.claim()
    return store


def cmd_migrate(args: argparse.Namespace) -> int:
    """Open a store (which upgrades its schema in place) and say its version."""
    from apomdp.cli.output import strict_json
    from apomdp.service.store_postgres import redacted
    from apomdp.service.store_schema import SCHEMA_VERSION

    store = _open(args.target)
    store.close()
    shown = redacted(args.target)
    if args.json:
        print(strict_json({"store": shown, "schema_version": SCHEMA_VERSION}))
    else:
        print(f"{shown}: schema version {SCHEMA_VERSION} (this apomdp's)")
    return 0


def cmd_copy(args: argparse.Namespace) -> int:
    """Copy every row of SRC into the empty DST, then compare both stores' models."""
    from apomdp.cli.output import strict_json
    from apomdp.service.errors import StoreError
    from apomdp.service.sessions import SessionService
    from apomdp.service.store_copy import copy_store, model_digests
    from apomdp.service.store_postgres import redacted

    if args.src == args.dst:
        raise StoreError("db: SRC and DST are the same store")
    src = _open(args.src)
    try:
        dst = _open(args.dst, existing=False)
    except ApomdpError:
        src.close()
        raise
    try:
        report = copy_store(src, dst)
    except ApomdpError:
        src.close()
        dst.close()
        raise

    def service(store: Any) -> SessionService:
        return SessionService(store, planner_threads=1)

    before = model_digests(src, service)  # (each closes its store)
    after = model_digests(dst, service)
    differ = sorted(sid for sid in before if after.get(sid) != before[sid])
    if differ or set(after) != set(before):
        raise StoreError(
            f"db: {len(differ)} sessions learned another model from the copy "
            f"(first: {differ[0] if differ else sorted(set(after) ^ set(before))[0]})"
        )
    report.models_checked = len(before)
    if args.json:
        print(strict_json({"src": redacted(args.src), "dst": redacted(args.dst),
                           **report.to_json()}))  # fmt: skip
        return 0
    for t in report.tables:
        print(f"{t.table:<20} {t.rows:>9} rows  {t.digest[:16]}")
    checked = report.models_checked
    print(f"copied {redacted(args.src)} -> {redacted(args.dst)}: every table's rows and digest "
          f"equal; {checked} sessions replay to the same model and policy")  # fmt: skip
    return 0


def register(subparsers: Any) -> None:
    """Add ``store`` and its sub-commands to the main parser's subcommands."""
    top = subparsers.add_parser(
        "store",
        help=summary("store"),
        description="Manage a session store: an SQLite file or a PostgreSQL URL "
        "(postgresql://user@host:port/db). Stop the service using a store first.",
    )
    sub = top.add_subparsers(dest="store_command", metavar="COMMAND", parser_class=type(top))
    sub.required = True
    p = sub.add_parser("migrate", help="upgrade a store's schema to this version's, in place")
    p.add_argument("target", metavar="TARGET", help="an SQLite file or a PostgreSQL URL")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.set_defaults(func=cmd_migrate)
    p = sub.add_parser(
        "copy",
        help="copy a store into an empty one (SQLite <-> PostgreSQL), verified",
        description="Copy every session, step, plan, event, study and answer of SRC into the "
        "empty store DST, in one transaction; each table's row count and row digest are "
        "checked before it commits, then every session is replayed from both stores and the "
        "learned models and policies compared.",
    )
    p.add_argument("src", metavar="SRC", help="the store to copy (an SQLite file or a URL)")
    p.add_argument("dst", metavar="DST", help="the empty store to fill")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.set_defaults(func=cmd_copy)
