"""``apomdp export``: a stored session, or one trial of a run, as an MCAP recording.

- ``export SESSION_ID [--db PATH] --out FILE.mcap``: a session of the robot service's store,
  replayed exactly as a restart does (:mod:`apomdp.recordings.sessions`);
- ``export DIR [--condition ID] [--trial N] --out FILE.mcap``: one simulated trial of an
  ``apomdp run`` output (:mod:`apomdp.recordings.trials`).

The file has ROS 2 message schemas (``/apomdp/decision`` and ``/apomdp/model``, see
:mod:`apomdp.recordings.mcap`), for Foxglove and the ROS 2 tools. :func:`register` adds the
verb to the main parser; errors are one line and exit code 2.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from apomdp.cli.argtypes import int_at_least
from apomdp.cli.verbs import summary
from apomdp.errors import ValidationError

#: Library fields renamed to the verb's options in messages.
_OPTIONS = {"condition": "--condition", "trial": "--trial", "out": "--out"}


def _renamed(e: ValidationError) -> ValidationError:
    return ValidationError(_OPTIONS.get(e.field, e.field), e.message)


def _recording(args: argparse.Namespace) -> Any:
    """The recording of ``args.source`` (a results directory, or a session id)."""
    source = Path(args.source)
    if source.is_dir():
        if args.db is not None:
            raise ValidationError("--db", f"applies to a session id; {source} is a directory")
        from apomdp.recordings.trials import trial_recording

        try:
            return trial_recording(source, args.condition, args.trial)
        except ValidationError as e:
            raise _renamed(e) from None
    if "/" in args.source or "\\" in args.source:
        raise ValidationError(
            "SOURCE", f"{args.source} is not a directory (a session id has no '/')"
        )
    for option, value in (("--condition", args.condition), ("--trial", args.trial)):
        if value is not None:
            raise ValidationError(
                option, f"applies to a results directory; {args.source!r} is a session id"
            )
    from apomdp.recordings.sessions import session_recording
    from apomdp.service.store import default_db_path

    db = Path(args.db) if args.db is not None else default_db_path()
    return session_recording(db, args.source)


def _inputs(args: argparse.Namespace) -> dict[str, str | Path | None]:
    """What the export reads: a results directory, or a session database and its side files."""
    if Path(args.source).is_dir():
        return {"SOURCE": args.source}
    from apomdp.service.store import default_db_path

    db = Path(args.db) if args.db is not None else default_db_path()
    return {
        "--db": db,
        **{f"--db ({ext})": Path(f"{db}{ext}") for ext in ("-wal", "-shm", ".lock")},
    }


def _many(n: int, one: str, many: str | None = None) -> str:
    return f"{n} {one if n == 1 else (many or one + 's')}"


def cmd_export(args: argparse.Namespace) -> int:
    """Write the recording and print what was written."""
    from apomdp.cli.output import notice, strict_json
    from apomdp.formats.files import check_not_input
    from apomdp.recordings.mcap import check_recording_path, write_recording

    check_recording_path(args.out, "--out")  # before any work
    check_not_input(args.out, "--out", _inputs(args))
    recording = _recording(args)
    written = write_recording(recording, args.out, "--out")
    if args.json:
        print(strict_json(written.to_json()))
        return 0
    if written.note:
        notice("export")(written.note)
    print(
        f"wrote {_many(written.decisions, 'decision')} and "
        f"{_many(written.models, 'model summary', 'model summaries')} of {written.session_id} "
        f"to {written.path} ({written.bytes} bytes)"
    )
    return 0


def register(subparsers: Any) -> None:
    """Add ``export`` to the main parser's subcommands.

    Parameters
    ----------
    subparsers
        What ``ArgumentParser.add_subparsers`` returned.
    """
    p = subparsers.add_parser(
        "export",
        help=summary("export"),
        description="Write what the robot did step by step as an MCAP file with ROS 2 "
        "message schemas: /apomdp/decision (observation, action, reward, mean entropy, policy "
        "version per step) and /apomdp/model (the learned model's summary whenever a new "
        "policy starts acting, and at the end). SOURCE is a stored session's id (replayed from "
        "--db exactly as a restart does; times are the steps' wall times) or a results "
        "directory of 'apomdp run' (one trial; a synthetic clock of 1 s per iteration). Needs "
        "pip install 'apomdp[robot]'.",
    )
    p.add_argument(
        "source",
        metavar="SOURCE",
        help="a session id, or a results directory (with manifest.json)",
    )
    p.add_argument("--out", required=True, metavar="FILE", help="the MCAP file to write (required)")
    p.add_argument(
        "--db",
        default=None,
        metavar="PATH",
        help="session store of a session id (default: sessions.sqlite3 in the user data "
        "directory, as for 'apomdp serve')",
    )
    p.add_argument(
        "--condition",
        default=None,
        metavar="ID",
        help="condition id of a results directory (default: its only condition)",
    )
    p.add_argument(
        "--trial",
        type=int_at_least(0),
        default=None,
        metavar="N",
        help="trial of the condition, 0-based as the 'trial' column of its data/steps Parquet "
        "file (default: its only trial)",
    )
    p.add_argument("--json", action="store_true", help="print what was written as one JSON object")
    p.set_defaults(func=cmd_export)
