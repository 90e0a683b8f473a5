"""A robot-side ROS 1 client, run as its own process by tests/frontends/test_ros1.py.

It calls ``apomdp/get_action`` exactly as the original αPOMDP conductor did
(``from apomdp.srv import GetAction``; ``rospy.ServiceProxy("apomdp/get_action", GetAction)``),
with whatever ``apomdp.srv`` its ``PYTHONPATH`` provides (the test puts a package generated from
the original ``GetAction.srv`` first). With ``--listen`` it also subscribes to the node's
``decision`` and ``model`` topics (with apomdp's own message types) before calling.

Prints one JSON object on stdout: ``srv_file``, ``md5sum``, ``replies`` (an action, or
``{"error": message}``, per observation), and with ``--listen`` ``decisions`` and ``models``.
"""

from __future__ import annotations

import argparse
import json
import sys
import threading
import time

import rospy

from apomdp.srv import GetAction


def _fields(msg: object) -> dict[str, object]:
    out: dict[str, object] = {}
    for name in msg.__slots__:  # type: ignore[attr-defined]
        value = getattr(msg, name)
        out[name] = list(value) if isinstance(value, tuple | list) else value
    return out


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--observations", required=True, help="JSON list of observations")
    p.add_argument("--listen", default=None, help="the node's resolved name, to subscribe")
    p.add_argument("--models", type=int, default=1, help="model messages to wait for")
    p.add_argument("--timeout", type=float, default=30.0)
    args = p.parse_args()
    observations = json.loads(args.observations)
    rospy.init_node("robot_conductor", anonymous=True, disable_signals=True)

    lock = threading.Lock()
    decisions: list[dict[str, object]] = []
    models: list[dict[str, object]] = []
    subs = []
    if args.listen:
        from apomdp.msg import Decision, ModelSummary

        def on_decision(msg: Decision) -> None:
            with lock:
                decisions.append(_fields(msg))

        def on_model(msg: ModelSummary) -> None:
            with lock:
                models.append(_fields(msg))

        subs.append(rospy.Subscriber(f"{args.listen}/decision", Decision, on_decision))
        subs.append(rospy.Subscriber(f"{args.listen}/model", ModelSummary, on_model))
        deadline = time.monotonic() + args.timeout
        while time.monotonic() < deadline:
            with lock:
                have_model = len(models) >= 1  # latched: its arrival proves the connection
            if have_model and all(s.get_num_connections() > 0 for s in subs):
                break
            time.sleep(0.05)
        else:
            print("subscriptions did not connect", file=sys.stderr)
            return 1

    rospy.wait_for_service("apomdp/get_action", timeout=args.timeout)
    get_action = rospy.ServiceProxy("apomdp/get_action", GetAction)
    replies: list[object] = []
    for obs in observations:
        try:
            replies.append(int(get_action(obs).action))
        except rospy.ServiceException as e:
            replies.append({"error": str(e)})

    if args.listen:
        wanted = sum(isinstance(r, int) for r in replies)
        deadline = time.monotonic() + args.timeout
        while time.monotonic() < deadline:
            with lock:
                if len(decisions) >= wanted and len(models) >= args.models:
                    break
            time.sleep(0.05)
    import apomdp.srv

    with lock:
        out = {
            "srv_file": apomdp.srv.__file__,
            "md5sum": GetAction._md5sum,
            "type": GetAction._type,
            "replies": replies,
            "decisions": decisions,
            "models": models,
        }
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
