"""What the front-ends ``interact`` and ``ros1`` share: their ``--url``, ``--study`` and
``--participant`` options, the checks of those, and the session they serve on a running service
(resumed when it exists, with options that must agree, else created)."""

from __future__ import annotations

import argparse
import json
from collections.abc import Mapping
from typing import Any

from apomdp.cli.options import renamed
from apomdp.cli.tokens import add_token_options
from apomdp.errors import ValidationError


def _normal(value: Any) -> Any:
    return json.loads(json.dumps(value))


def disagreements(stored: Mapping[str, Any], given: Mapping[str, Any]) -> list[str]:
    """The given session knobs whose values differ from a stored session's configuration.

    A mapping (``params``) agrees when every given key has the stored value (the stored one
    also holds the defaults pinned at creation).
    """
    out = []
    for key, value in given.items():
        have = stored.get(key)
        if isinstance(value, Mapping) and isinstance(have, Mapping):
            same = all(_normal(have.get(k)) == _normal(v) for k, v in value.items())
        else:
            same = _normal(have) == _normal(value)
        if not same:
            out.append(key)
    return out


def check_front_end(args: argparse.Namespace, verb_options: tuple[str, ...]) -> None:
    """Check the front-end options of ``interact`` and ``ros1``: ``--study`` and
    ``--participant`` together, only with ``--url``, and not with ``--session`` or session
    knobs (a study session's configuration comes from its study)."""
    if args.url is not None and getattr(args, "db", None) is not None:
        raise ValidationError("--db", "the service at --url owns its store; leave --db out")
    study, person = args.study is not None, args.participant is not None
    if study != person:
        raise ValidationError(
            "--study" if person else "--participant", "give --study and --participant together"
        )
    if not study:
        return
    if args.url is None:
        raise ValidationError(
            "--study", "serves a participant's session of a running service: give its --url"
        )
    if args.session is not None:
        raise ValidationError(
            "--session", "the study names the participant's session; leave it out"
        )
    if verb_options:
        raise ValidationError(
            verb_options[0], "a study session's configuration comes from its study; leave it out"
        )


def remote_session(
    client: Any, args: argparse.Namespace, config: dict[str, Any], given: set[str]
) -> tuple[str, bool]:
    """The session ``interact``/``ros1`` serve on a running service: ``--session`` resumed when
    the service has it (its options must agree), else created (under that id); returns the id
    and whether it was resumed."""
    from apomdp.client import SessionNotFound
    from apomdp.config.options import cli_name

    if args.session is not None:
        try:
            stored = client.get(args.session)["config"]
        except SessionNotFound:
            pass
        else:
            differ = disagreements(stored, {k: config[k] for k in given})
            if differ:
                flags = ["--background" if k == "replan" else cli_name(k) for k in differ]
                raise ValidationError(
                    flags[0],
                    f"session {args.session!r} on {args.url} was created with a different "
                    f"configuration ({', '.join(flags)}); leave these out to resume it",
                )
            return str(args.session), True
    from apomdp.client import RequestRejected

    knobs = {k: v for k, v in config.items() if k != "scenario"}
    if args.session is not None:
        knobs["id"] = args.session
    try:
        return str(client.create_session(config["scenario"], **knobs)), False
    except RequestRejected as e:
        field, _, message = e.message.partition(": ")
        raise renamed(ValidationError(field, message)) from None


def add_front_end_options(p: argparse.ArgumentParser) -> None:
    """``--url``, ``--token`` (or ``--token-file``), ``--study`` and ``--participant`` of
    ``interact`` and ``ros1``."""
    p.add_argument(
        "--url",
        default=None,
        help="serve a session of the running service at URL (e.g. http://127.0.0.1:8000), which "
        "owns the store (the operator's console then sees it) (default: a store of this "
        "process, --db)",
    )
    add_token_options(p, "the service's bearer token")
    p.add_argument(
        "--study",
        default=None,
        metavar="STUDY",
        help="with --participant and --url: run the participant's next session of this study "
        "(default: none)",
    )
    p.add_argument(
        "--participant",
        default=None,
        metavar="ID",
        help="the study's participant whose sessions to run (default: none)",
    )
