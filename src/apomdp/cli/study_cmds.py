"""``apomdp study``: user studies from the command line.

- ``study create FILE --url URL``: create a study from its file on a running service;
- ``study list --url URL``, ``study status STUDY --url URL``: the studies; one study's
  participants, conditions and progress, who is next;
- ``study enrol STUDY PARTICIPANT --url URL [--replaces P]``: enrol a participant (the design
  assigns the condition(s) and order) and say how to run the sessions;
- ``study close STUDY --url URL``;
- ``study answers STUDY FILE.csv (--url URL | --db PATH) [--questionnaire Q]``: import
  questionnaire answers (all or nothing) and print each scale's Cronbach's alpha;
- ``study export STUDY --out DIR (--url URL | --db PATH)``: ``steps.csv/.parquet``,
  ``participants.csv/.parquet``, the answers and the study file;
- ``study report STUDY --out DIR (--url URL | --db PATH) [--simulate N]``: the HTML report with
  Fig. 8, the per-participant table and the statistics.

Writes go through the service that owns the store (``--url``); reads (and the answers, which
no live state depends on) may also use the database file (``--db``), e.g. after the study.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from apomdp.cli.argtypes import int_at_least, int_in
from apomdp.cli.tokens import add_token_options, token_of
from apomdp.cli.verbs import summary
from apomdp.errors import ValidationError

#: Most simulated users per condition beside the people (the paper ran 1000 per condition).
MAX_SIMULATED = 100_000


def _client(args: argparse.Namespace) -> Any:
    from apomdp.client import Client

    return Client(args.url, token_of(args))


@contextmanager
def _store(args: argparse.Namespace) -> Iterator[Any]:
    from apomdp.service.store import Store

    store = Store.existing(args.db)
    try:
        yield store
    finally:
        store.close()


def _source(args: argparse.Namespace) -> str:
    """Where the data is read: ``--url`` or ``--db`` (exactly one)."""
    if (args.url is None) == (getattr(args, "db", None) is None):
        raise ValidationError(
            "--url", "give the service's --url or the database's --db (one of them)"
        )
    return str(args.url or args.db)


def _data(args: argparse.Namespace) -> Any:
    """The study's export, from the service or the database."""
    from apomdp.studies.export import StudyData, study_data

    _source(args)
    if args.url is not None:
        with _client(args) as c:
            return StudyData.from_json(c.export_study(args.study))
    with _store(args) as store:
        return study_data(store, args.study)


def _print_json(obj: Any) -> None:
    from apomdp.cli.output import strict_json

    print(strict_json(obj))


# ------------------------------------------------------------------- commands
def cmd_create(args: argparse.Namespace) -> int:
    """Create a study on the service."""
    with _client(args) as c:
        study = c.create_study(args.file)
    if args.json:
        _print_json(study)
        return 0
    print(
        f"created study {study['name']}: {study['design']} subjects, conditions "
        f"{', '.join(study['conditions'])}, {study['planned']} participants planned, sessions of "
        f"{study['length']}, seed {study['seed']}"
    )
    print(f"next: apomdp study enrol {study['name']} P01 --url {args.url}")
    return 0


def cmd_list(args: argparse.Namespace) -> int:
    """One line per study."""
    from apomdp.cli.output import render_table

    with _client(args) as c:
        studies = c.studies()
    if args.json:
        _print_json({"studies": studies})
        return 0
    if not studies:
        print("no studies yet: apomdp study create FILE --url URL")
        return 0
    rows = [
        [
            s["name"],
            s["design"],
            ", ".join(s["conditions"]),
            f"{s['enrolled']}/{s['planned']}",
            str(s["waiting"]),
            str(s["running"]),
            str(s["done"]),
            "open" if s["closed"] is None else "closed",
        ]
        for s in studies
    ]
    header = ["study", "design", "conditions", "enrolled", "waiting", "running", "done", "state"]
    print(render_table(header, rows))
    return 0


def _session_text(s: dict[str, Any], max_steps: int | None) -> str:
    of = f"/{max_steps}" if max_steps is not None else ""
    text = f"{s['condition']} {s['steps']}{of} {s['state']}"
    return text + (" (excluded)" if s["excluded"] else "")


def cmd_status(args: argparse.Namespace) -> int:
    """A study's participants and progress."""
    from apomdp.cli.output import render_table

    with _client(args) as c:
        study = c.study(args.study)
    if args.json:
        _print_json(study)
        return 0
    print(
        f"{study['name']}: {study['design']} subjects, {study['enrolled']} of "
        f"{study['planned']} participants enrolled ({study['waiting']} waiting, "
        f"{study['running']} running, {study['done']} done), sessions of {study['length']}"
        + ("; closed" if study["closed"] is not None else "")
    )
    if study["participants"]:
        rows = [
            [
                p["participant"],
                p["state"],
                " | ".join(_session_text(s, study["max_steps"]) for s in p["sessions"]),
                p["next_session"] or "-",
            ]
            for p in study["participants"]
        ]
        print(render_table(["participant", "state", "sessions", "next session"], rows))
    if study["next_participant"]:
        print(f"next to run: {study['next_participant']}")
    if study["next_assignment"]:
        print(f"the next participant enrolled gets: {', '.join(study['next_assignment'])}")
    return 0


def cmd_enrol(args: argparse.Namespace) -> int:
    """Enrol a participant and say how to run the sessions."""
    with _client(args) as c:
        p = c.enrol(args.study, args.participant, args.replaces)
    if args.json:
        _print_json(p)
        return 0
    order = ", ".join(f"{s['position']}. {s['condition']} ({s['id']})" for s in p["sessions"])
    print(f"enrolled {p['participant']} in {args.study} (slot {p['slot']}): {order}")
    print(
        f"run: apomdp interact --url {args.url} --study {args.study} --participant "
        f"{p['participant']}   (or apomdp ros1 ... --study/--participant, or HTTP steps on "
        f"{p['sessions'][0]['id']})"
    )
    return 0


def cmd_close(args: argparse.Namespace) -> int:
    """Close a study."""
    with _client(args) as c:
        study = c.close_study(args.study)
    if args.json:
        _print_json(study)
        return 0
    print(f"closed study {study['name']}: {study['done']} of {study['enrolled']} participants done")
    return 0


def cmd_answers(args: argparse.Namespace) -> int:
    """Import questionnaire answers; print each scale's Cronbach's alpha."""
    from apomdp.formats.files import read_text_file
    from apomdp.studies.analysis import reliability

    _source(args)
    text = read_text_file(args.file, "FILE", 64 << 20)
    name = Path(args.file).name
    if args.url is not None:
        with _client(args) as c:
            got = c.import_answers(args.study, text, args.questionnaire, name)
    else:
        from apomdp.studies.answers import import_answers

        with _store(args) as store:
            got = import_answers(store, args.study, text, args.questionnaire, name)
    data = _data(args)
    alphas = reliability(data)[got["questionnaire"]]
    if args.json:
        _print_json({**got, "cronbach_alpha": alphas})
        return 0
    print(
        f"imported {got['rows']} answer sheets of {got['questionnaire']} into {args.study} "
        f"({got['replaced']} replaced earlier ones)"
    )
    for scale, a in alphas.items():
        shown = "-" if math.isnan(a) else f"{a:.3f}"
        print(f"  {scale:<28} Cronbach's alpha {shown}")
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    """Write the study's tables."""
    from apomdp.formats.files import check_output_dir
    from apomdp.studies.export import write_export

    check_output_dir(args.out, "--out")
    data = _data(args)
    written = write_export(data, args.out, _source(args), force=args.force)
    if args.json:
        _print_json(
            {
                "files": [str(p) for p in written],
                "steps": len(data.steps.rows),
                "sessions": len(data.participants.rows),
            }
        )
        return 0
    print(
        f"wrote {len(data.steps.rows)} steps of {len(data.participants.rows)} sessions of "
        f"{args.study} to {args.out}: {', '.join(p.name for p in written)}"
    )
    return 0


def cmd_report(args: argparse.Namespace) -> int:
    """Write the study's report."""
    from apomdp.formats.files import check_output_dir
    from apomdp.studies.report import write_report
    from apomdp.studies.simulated import simulated_series

    check_output_dir(args.out, "--out")
    data = _data(args)
    simulated = None
    if args.simulate:
        steps = data.spec.length.steps or max(
            (int(s) for s in data.participants.column("steps")), default=1
        )
        simulated = {
            name: simulated_series(data.spec, name, args.simulate, steps, workers=None)
            for name in data.spec.condition_names
        }
    files = write_report(data, args.out, _source(args), simulated, seed=args.seed, force=args.force)
    if args.json:
        _print_json({"index": str(files.index), "figures": [str(p) for p in files.figures]})
        return 0
    print(f"wrote the report of {args.study} to {files.index} ({len(files.figures)} figure files)")
    return 0


# -------------------------------------------------------------------- parser
def _url(p: argparse.ArgumentParser, required: bool) -> None:
    p.add_argument(
        "--url",
        required=required,
        default=None,
        help="the running service, e.g. http://127.0.0.1:8000"
        + (" (required)" if required else ""),
    )
    add_token_options(p, "its bearer token")


def _read_source(p: argparse.ArgumentParser) -> None:
    _url(p, required=False)
    p.add_argument(
        "--db",
        default=None,
        metavar="PATH",
        help="or read the session database file instead of a running service",
    )


def register(subparsers: Any) -> None:
    """Add ``study`` and its sub-commands to the main parser's subcommands.

    Parameters
    ----------
    subparsers
        What ``ArgumentParser.add_subparsers`` returned.
    """
    top = subparsers.add_parser(
        "study",
        help=summary("study"),
        description="Run a user study with people: create it from its study file on a running "
        "service, enrol participants (their conditions and order come from the design), run "
        "their sessions with interact, the ROS node or HTTP, import questionnaire answers, then "
        "export the data and write the report (Fig. 8 and the statistics the design calls for).",
    )
    sub = top.add_subparsers(dest="study_command", metavar="COMMAND", parser_class=type(top))
    sub.required = True

    p = sub.add_parser("create", help="create a study from its file on a running service")
    p.add_argument("file", metavar="FILE", help="the study file (TOML)")
    _url(p, required=True)
    p.set_defaults(func=cmd_create)

    p = sub.add_parser("list", help="the studies of a running service")
    _url(p, required=True)
    p.set_defaults(func=cmd_list)

    p = sub.add_parser("status", help="a study's participants, conditions, progress, who is next")
    p.add_argument("study", metavar="STUDY")
    _url(p, required=True)
    p.set_defaults(func=cmd_status)

    p = sub.add_parser("enrol", help="enrol a participant (assigns the conditions and order)")
    p.add_argument("study", metavar="STUDY")
    p.add_argument("participant", metavar="PARTICIPANT", help="the participant's id, e.g. P01")
    p.add_argument(
        "--replaces",
        default=None,
        metavar="P",
        help="an enrolled participant this one replaces (takes its conditions)",
    )
    _url(p, required=True)
    p.set_defaults(func=cmd_enrol)

    p = sub.add_parser("close", help="close a study: no more participants or steps")
    p.add_argument("study", metavar="STUDY")
    _url(p, required=True)
    p.set_defaults(func=cmd_close)

    p = sub.add_parser("answers", help="import questionnaire answers (CSV) and check them")
    p.add_argument("study", metavar="STUDY")
    p.add_argument("file", metavar="FILE", help="CSV: participant, [order,] one column per item")
    p.add_argument(
        "--questionnaire",
        default=None,
        metavar="Q",
        help="which of the study's questionnaires (default: its only one)",
    )
    _read_source(p)
    p.set_defaults(func=cmd_answers)

    p = sub.add_parser("export", help="write steps.csv/.parquet, participants.csv/.parquet")
    p.add_argument("study", metavar="STUDY")
    p.add_argument("--out", required=True, metavar="DIR", help="the folder to write (required)")
    p.add_argument(
        "--force",
        action="store_true",
        help="replace files in DIR that apomdp did not write (default: refuse, naming the first)",
    )
    _read_source(p)
    p.set_defaults(func=cmd_export)

    p = sub.add_parser("report", help="write the HTML report: Fig. 8, participants, statistics")
    p.add_argument("study", metavar="STUDY")
    p.add_argument("--out", required=True, metavar="DIR", help="the folder to write (required)")
    p.add_argument(
        "--force",
        action="store_true",
        help="replace files in DIR that apomdp did not write (default: refuse, naming the first)",
    )
    p.add_argument(
        "--simulate",
        type=int_in(1, MAX_SIMULATED),
        default=None,
        metavar="N",
        help="also run each condition with N simulated users, drawn beside the people",
    )
    p.add_argument(
        "--seed",
        type=int_at_least(0),
        default=0,
        help="seed of the effect sizes' bootstrap intervals (default: 0)",
    )
    _read_source(p)
    p.set_defaults(func=cmd_report)

    for p in sub.choices.values():
        p.add_argument("--json", action="store_true", help="print one JSON object")


__all__ = ["register"]
