"""A person at a terminal plays the user: the real-user trial without a robot.

The loop: the program asks for the user's current state, variable by variable (re-asking on
invalid input, ``q`` quits), reports it to the session — which learns the transition from the
previous state and action — and says which action the robot takes, by name. At the end it shows
a short summary. The session lives in the same SQLite store as server sessions, so it can be
resumed (``--session ID``) and analysed like them.

Input and output are injected (``read(prompt) -> str`` and ``write(line)``), so tests and other
front ends can drive the loop without a terminal.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from dataclasses import dataclass

from apomdp.core.spaces import StateSpace
from apomdp.server.service import SessionService

Reader = Callable[[str], str]
Writer = Callable[[str], None]

#: Answers that end the session loop.
QUIT_WORDS = frozenset({"q", "quit", "exit"})


def _stdout(line: str) -> None:
    sys.stdout.write(line + "\n")
    sys.stdout.flush()


@dataclass(frozen=True)
class InteractSummary:
    """What the person did in this run and where the session stands."""

    session_id: str
    steps_this_run: int
    steps: int
    top3_share: float | None
    mean_entropy: float
    samples: int
    observed_cells: int


def ask_state(
    space: StateSpace, read: Reader, write: Writer, quit_words: frozenset[str] = QUIT_WORDS
) -> tuple[int, ...] | None:
    """Ask for each variable's level until the answers are valid; ``None`` if the person quits.

    End of input and Ctrl-C count as quitting.
    """
    levels = []
    for name, n in zip(space.variables, space.levels, strict=True):
        while True:
            try:
                answer = read(f"  {name} [1-{n}]: ").strip()
            except (EOFError, KeyboardInterrupt):
                write("")
                return None
            if answer.lower() in quit_words:
                return None
            if answer.isascii() and answer.isdigit() and 1 <= int(answer) <= n:
                levels.append(int(answer))
                break
            write(
                f"  {answer!r} is not a level of {name}: enter a whole number from 1 to {n} "
                "(or q to quit)"
            )
    return tuple(levels)


def run(
    service: SessionService,
    session_id: str,
    iterations: int | None = None,
    read: Reader = input,
    write: Writer = _stdout,
) -> InteractSummary:
    """Run the terminal loop on an existing session of ``service``.

    Parameters
    ----------
    service
        The session service (in-process; no HTTP).
    session_id
        The session to drive (new or resumed).
    iterations
        Stop after this many robot actions in this run (``None``: until the person quits).
    read, write
        Terminal input (``input``-like) and output (one line per call).
    """
    status = service.get(session_id)
    space = service.session(session_id).scenario.space
    write(
        f"session {session_id} - scenario {status.scenario} "
        f"({', '.join(status.variables)}; actions: {', '.join(status.actions)})"
    )
    if status.steps:
        last = status.last_action
        did = status.actions[last] if last is not None else "nothing"
        write(f"resuming after {status.steps} steps; the robot's last action was {did}")
    write("Describe the user's current state, one variable at a time; q quits.")
    done = 0
    while iterations is None or done < iterations:
        write("")
        write(f"step {status.steps + done + 1}: how is the user now?")
        obs = ask_state(space, read, write)
        if obs is None:
            break
        reply = service.step(session_id, list(obs))
        write(f"robot: {reply.action_name}")
        write(
            f"  (policy v{reply.policy_version}, model reward {reply.reward:.3f}, "
            f"mean entropy {reply.mean_entropy:.3f} bits)"
        )
        done += 1
    final = service.get(session_id)
    model = service.model(session_id)
    summary = InteractSummary(
        session_id,
        done,
        final.steps,
        final.top3_share,
        final.mean_entropy,
        final.samples,
        len(model.cells),
    )
    write("")
    write(format_summary(summary))
    return summary


def format_summary(s: InteractSummary) -> str:
    """The end-of-run summary, a few lines."""
    share = "-" if s.top3_share is None else f"{100 * s.top3_share:.1f}%"
    return "\n".join(
        [
            f"summary of session {s.session_id}:",
            f"  steps          {s.steps} ({s.steps_this_run} in this run)",
            f"  top-3 share    {share} of the observed states were among the 3 most valuable",
            f"  mean entropy   {s.mean_entropy:.3f} bits",
            f"  counts learned {s.samples} transitions in {s.observed_cells} (s, a, s') cells",
            f"  resume with    --session {s.session_id}",
        ]
    )
