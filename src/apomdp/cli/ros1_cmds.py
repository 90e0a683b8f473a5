"""``apomdp ros1``: the session service as a ROS 1 node (the original ``policy_calculator``).

The node's options are the session knobs, as for ``interact`` and server sessions, plus where it
stores (``--db``), which session it serves (``--session``) and where it lives in the ROS graph.
``--session ID`` resumes that stored session, or creates it under that id when the database does
not hold it yet, so the same command line starts a robot's session the first time and resumes it
after any stop, ``kill -9`` included. Options given when resuming must agree with the stored
configuration (a different one is refused, naming the option).
"""

from __future__ import annotations

import argparse
import os
import sys
from typing import Any

from apomdp.cli.front_ends import add_front_end_options, check_front_end, disagreements
from apomdp.cli.options import add_options, options_from_args, renamed
from apomdp.cli.server_cmds import (
    add_db_option,
    add_durable_option,
    add_session_limit_options,
    scenario_spec,
    store_of,
)
from apomdp.cli.verbs import summary
from apomdp.config.fields import Surface
from apomdp.config.options import cli_name
from apomdp.errors import ValidationError

#: Session knobs ``ros1`` does not offer as options (``--background`` picks ``replan``).
ROS1_FIXED = ("replan", "spawn_key")
#: Where ``ros1``'s defaults differ from the service's: the paper's robot scenario.
ROS1_DEFAULTS = {"scenario": "real"}


def _remapping(text: str) -> str:
    name, sep, value = text.partition(":=")
    if not sep or not name or not value:
        raise argparse.ArgumentTypeError(f"expected a ROS remapping NAME:=VALUE, got {text!r}")
    return text


def _session_config(args: argparse.Namespace) -> tuple[dict[str, Any], set[str]]:
    """The session configuration the command line gives, and which knobs it names."""
    options = options_from_args(args, Surface.SESSION, ROS1_FIXED, ROS1_DEFAULTS)
    config = options.given_values()
    given = set(config)
    config["scenario"] = scenario_spec(options["scenario"])
    if args.background:
        config["replan"] = "background"
        given.add("replan")
    else:
        config["replan"] = "sync"
    return config, given


def _names(args: argparse.Namespace) -> Any:
    from apomdp.frontends.ros1 import NodeNames

    namespace = args.namespace
    if namespace is None and os.environ.get("ROS_NAMESPACE"):  # set by roslaunch's ns=
        namespace = os.environ["ROS_NAMESPACE"]
    given_names = {"node": args.node_name, "namespace": namespace}
    try:
        return NodeNames(**{k: v for k, v in given_names.items() if v is not None})
    except ValidationError as e:
        raise ValidationError(
            "--node-name" if e.field == "node" else "--namespace", e.message
        ) from None


def _serve(port: Any, args: argparse.Namespace, names: Any, how: str, where: str) -> None:
    """Register the node and answer calls until it is shut down."""
    from apomdp.frontends.ros1 import PolicyNode, start_node

    master = args.master_uri or os.environ.get("ROS_MASTER_URI", "http://localhost:11311")
    print(f"apomdp ros1: registering with the ROS master at {master}", file=sys.stderr)
    rospy = start_node(names, args.master_uri, args.remappings)
    node = PolicyNode(port, rospy, names)
    print(
        f"apomdp ros1: ready: serving {node.server.resolved_name} for session "
        f"{port.session_id} ({how}; {where}); decisions on {node.decisions.resolved_name}",
        file=sys.stderr,
        flush=True,
    )
    rospy.spin()


def cmd_ros1(args: argparse.Namespace) -> int:
    """Serve ``<namespace>/get_action`` until the node is shut down."""
    from apomdp.config.session import check_name
    from apomdp.frontends.ros1 import rospy_available

    names = _names(args)
    config, given = _session_config(args)
    check_front_end(
        args, tuple(sorted(cli_name(k) for k in given - {"replan"})) if args.study else ()
    )
    if args.study is not None and args.background:
        raise ValidationError("--background", "a study session re-plans as its study says")
    if args.session is not None:
        check_name(args.session, "--session")
    rospy_available()
    if args.url is not None:
        _ros1_remote(args, names, config, given)
        return 0
    from apomdp.frontends.ports import LocalPort
    from apomdp.service.sessions import SessionService
    from apomdp.service.store import StoreError

    db, store = store_of(args)
    service = SessionService(
        store,
        planner_threads=1,
        max_session_bytes=args.max_session_bytes,
        solve_seconds=args.solve_budget,
    )
    try:
        resumed = False
        if args.session is not None and args.session in service.store.session_ids():
            service.restore([args.session])
            if args.session in service.restore_errors:
                raise StoreError(service.restore_errors[args.session])
            stored = service.get(args.session).config
            differ = disagreements(stored, {k: config[k] for k in given})
            if differ:
                flags = ["--background" if k == "replan" else cli_name(k) for k in differ]
                raise ValidationError(
                    flags[0],
                    f"session {args.session!r} in {db} was created with a different "
                    f"configuration ({', '.join(flags)}); leave these out to resume it, or pass "
                    "a new --session",
                )
            sid, resumed = args.session, True
        else:
            try:
                sid = service.create(config, session_id=args.session)
            except ValidationError as e:
                if e.field == "session":
                    raise ValidationError("--session", e.message) from None
                raise renamed(e) from None
        steps = service.get(sid).steps
        how = f"resumed at step {steps}" if resumed else "new"
        _serve(LocalPort(service, sid), args, names, how, f"db {db}")
    finally:
        service.close()
    return 0


def _ros1_remote(
    args: argparse.Namespace, names: Any, config: dict[str, Any], given: set[str]
) -> None:
    """``ros1 --url``: the session lives on a running service."""
    from apomdp.cli.front_ends import remote_session
    from apomdp.cli.tokens import token_of
    from apomdp.client import Client
    from apomdp.frontends.ports import RemotePort

    with Client(args.url, token_of(args)) as client:
        if args.study is not None:
            port = RemotePort.participant(client, args.study, args.participant)
            how = f"participant {args.participant} of study {args.study}"
        else:
            sid, resumed = remote_session(client, args, config, given)
            port = RemotePort(client, sid)
            how = "resumed" if resumed else "new"
        status = port.status()
        how += f", at step {status.steps}" if status.steps else ""
        _serve(port, args, names, how, f"service {args.url}")


def add_ros1_options(p: argparse.ArgumentParser) -> None:
    """Options of ``ros1``: every session knob, plus the node's own.

    The node's names default to :class:`~apomdp.frontends.ros1.NodeNames`' (not imported here:
    ``--help`` stays light).
    """
    add_options(p, Surface.SESSION, ROS1_FIXED, ROS1_DEFAULTS)
    p.add_argument(
        "--background", action="store_true", help="re-plan in the background (default: sync)"
    )
    add_db_option(p, postgres=True)
    add_front_end_options(p)
    p.add_argument(
        "--session",
        default=None,
        metavar="ID",
        help="serve this session: resumed if the store holds it, else created under this id "
        "(default: a new session with a random id)",
    )
    p.add_argument(
        "--node-name",
        default=None,
        metavar="NAME",
        help="the node's name (default: policy_calculator)",
    )
    p.add_argument(
        "--namespace",
        default=None,
        metavar="NS",
        help="the node's namespace; the service is /NS/get_action (default: $ROS_NAMESPACE, "
        "as roslaunch sets it, else apomdp)",
    )
    p.add_argument(
        "--master-uri",
        default=None,
        metavar="URI",
        help="the ROS master, e.g. http://localhost:11311 (default: $ROS_MASTER_URI)",
    )
    p.add_argument(
        "remappings",
        nargs="*",
        type=_remapping,
        metavar="NAME:=VALUE",
        help="ROS remappings, passed to rospy (e.g. __name:=robot_policy, decision:=/log); "
        "roslaunch adds its own",
    )
    add_session_limit_options(p)
    add_durable_option(p)


def register(subparsers: Any) -> None:
    """Add ``ros1`` to the main parser's subcommands.

    Parameters
    ----------
    subparsers
        What ``ArgumentParser.add_subparsers`` returned.
    """
    p = subparsers.add_parser(
        "ros1",
        help=summary("ros1"),
        description="A ROS 1 node that replaces the original αPOMDP policy_calculator: it "
        "serves NS/get_action (type apomdp/GetAction: uint16[] observation -> uint16 action; "
        "the observation is the user's state as 1-based levels in the scenario's variable "
        "order), learns every step, stores it before replying (kill -9 the node and start it "
        "again on the same --db and --session: it resumes), and publishes each decision on "
        "~decision and the learned model on ~model. Needs Debian's python3-rospy in the "
        "Python running apomdp (a venv made with --system-site-packages).",
    )
    add_ros1_options(p)
    p.set_defaults(func=cmd_ros1)


__all__ = ["add_ros1_options", "cmd_ros1", "disagreements", "register"]
