"""A person at a terminal plays the user: the real-user trial without a robot.

The loop: the program asks for the user's state, variable by variable (a level number or, for
a labelled variable, its label; re-asking on invalid input, ``q`` quits), reports it to the
session — which learns the transition from the previous state and action — and names the
action the robot takes. With ``iterations = N`` the robot acts ``N`` times and the person
reports ``N + 1`` states: the first one, then the state after every action, so that the last
action's outcome is learned too. The session's answer to that last report (the robot's next
action) is shown but not carried out in this run: it stays pending, and the first report of a
resumed run (``--session ID``) is the state after it. Quitting (``q``, end of input, Ctrl-C)
leaves the last action pending the same way. The summary says how many transitions this run
learned.

The session lives in the same SQLite store as server sessions, so it can be resumed and
analysed like them.

Input and output are injected (``read(prompt) -> str`` and ``write(line)``), so tests and other
front ends can drive the loop without a terminal.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from dataclasses import dataclass

from apomdp.errors import ValidationError
from apomdp.frontends.ports import LocalPort, PortStatus, SessionPort
from apomdp.problem.spaces import StateSpace
from apomdp.service.errors import Conflict
from apomdp.service.sessions import SessionService
from apomdp.service.views import SessionPopulation
from apomdp.text import shown

Reader = Callable[[str], str]
Writer = Callable[[str], None]

#: Answers that end the session loop (unless a variable has such a label).
QUIT_WORDS = frozenset({"q", "quit", "exit"})
#: Answers that undo the last report (unless a variable has such a label).
UNDO_WORDS = frozenset({"u", "undo"})
#: What :func:`ask_state` returns for an undo.
UNDO: tuple[int, ...] = ()


def _stdout(line: str) -> None:
    """Print ``line`` on the terminal, escaping what could drive it (names a remote service sent
    come through here: :func:`apomdp.text.shown`)."""
    sys.stdout.write("\n".join(shown(part) for part in line.split("\n")) + "\n")
    sys.stdout.flush()


@dataclass(frozen=True)
class InteractSummary:
    """What the person did in this run and where the session stands.

    Attributes
    ----------
    session_id
        The session.
    steps_this_run
        States reported in this run (each one a step of the session).
    steps
        The session's steps in all (its reported states).
    top3_share
        Share of the session's reported states among the 3 most valuable.
    mean_entropy
        Mean transition entropy ``H(T)`` of the learned model, in bits.
    samples
        Transitions the session has learned in all.
    observed_cells
        Distinct ``(s, a, s')`` cells observed (0 for a factored model).
    actions_this_run
        Robot actions carried out in this run (at most ``iterations``).
    learned_this_run
        Transitions learned in this run.
    last_state
        The last reported state, with labels (``None`` if none yet).
    pending_action
        The robot's action whose outcome is not reported yet (``None`` if none).
    top_value_share
        Share of the reported states whose value is at least the third-best value, ties
        included (``None`` if none yet).
    """

    session_id: str
    steps_this_run: int
    steps: int
    top3_share: float | None
    mean_entropy: float
    samples: int
    observed_cells: int
    actions_this_run: int = 0
    learned_this_run: int = 0
    last_state: str | None = None
    pending_action: str | None = None
    top_value_share: float | None = None


def prompt_of(space: StateSpace, variable: int) -> str:
    """The question for one variable: ``"  distance [near/ok/far or 1-3]: "``."""
    name, n = space.variables[variable], space.levels[variable]
    labels = space.labels[variable]
    choices = f"{'/'.join(labels)} or 1-{n}" if labels else f"1-{n}"
    return f"  {name} [{choices}]: "


def level_of_answer(space: StateSpace, variable: int, answer: str) -> int | None:
    """The level an answer names (a number ``1..n``, a label, or a label in another case
    when that is unambiguous); ``None`` if it names none."""
    n = space.levels[variable]
    labels = space.labels[variable] or ()
    if answer in labels:
        return labels.index(answer) + 1
    if answer.isascii() and answer.isdigit():
        return int(answer) if 1 <= int(answer) <= n else None
    folded = [k for k, x in enumerate(labels) if x.casefold() == answer.casefold()]
    return folded[0] + 1 if len(folded) == 1 else None


def _not_a_level(space: StateSpace, variable: int, answer: str) -> str:
    name, n = space.variables[variable], space.levels[variable]
    shown = repr(answer) if len(repr(answer)) <= 40 else repr(answer)[:37] + "..."
    labels = space.labels[variable]
    if labels:
        named = ", ".join(labels[:-1]) + f" or {labels[-1]}" if len(labels) > 1 else labels[0]
        what = f"enter {named}, or a whole number from 1 to {n}"
    else:
        what = f"enter a whole number from 1 to {n}"
    return f"  {shown} is not a level of {name}: {what} (or q to quit)"


def ask_state(
    space: StateSpace, read: Reader, write: Writer, quit_words: frozenset[str] = QUIT_WORDS
) -> tuple[int, ...] | None:
    """Ask for each variable's level until the answers are valid; ``None`` if the person quits,
    :data:`UNDO` if they ask to undo the last report.

    An answer is a level number or, for a labelled variable, one of its labels (see
    :func:`level_of_answer`); a label equal to a quit or undo word counts as the label. End of
    input and Ctrl-C count as quitting.
    """
    levels = []
    for v in range(space.n_variables):
        while True:
            try:
                answer = read(prompt_of(space, v)).strip()
            except (EOFError, KeyboardInterrupt):
                write("")
                return None
            if answer not in (space.labels[v] or ()) and answer.lower() in UNDO_WORDS:
                return UNDO
            if answer.lower() in quit_words and answer not in (space.labels[v] or ()):
                return None
            level = level_of_answer(space, v, answer)
            if level is not None:
                levels.append(level)
                break
            write(_not_a_level(space, v, answer))
    return tuple(levels)


def run(
    target: SessionService | SessionPort,
    session_id: str | None = None,
    iterations: int | None = None,
    read: Reader = input,
    write: Writer = _stdout,
) -> InteractSummary:
    """Run the terminal loop on an existing session.

    Parameters
    ----------
    target
        The session: a :class:`~apomdp.frontends.ports.SessionPort` (e.g. a running service's
        session over HTTP), or a session service in this process with ``session_id``.
    session_id
        The session of ``target`` when it is a service.
    iterations
        Stop after this many robot actions in this run, once the state after the last one
        is reported (``None``: until the person quits, or the session is complete).
    read, write
        Terminal input (``input``-like) and output (one line per call).

    Notes
    -----
    ``u`` at a prompt undoes the last report (a mistyped state): the model rolls back exactly
    and the state after the previous action is asked again. A session that is complete (its
    study's length reached) ends the run; one the operator paused waits (over HTTP) until it is
    resumed.
    """
    port = _port_of(target, session_id)
    loop = _Loop(port, port.status(), write)
    loop.greet()
    samples_before = port.model().samples
    while True:
        final = iterations is not None and loop.done >= iterations
        write("")
        after = f" after {loop.pending}" if loop.pending else ""
        write(f"step {loop.steps + 1}: how is the user{after}?")
        obs = ask_state(loop.space, read, write)
        if obs is None:
            break
        if obs == UNDO:
            loop.undo()
            continue
        if not loop.report(obs, final):
            break
    return loop.finish(samples_before)


def _port_of(target: SessionService | SessionPort, session_id: str | None) -> SessionPort:
    if not isinstance(target, SessionService):
        return target
    if session_id is None:
        raise ValidationError("session", "required with a session service")
    return LocalPort(target, session_id)


class _Loop:
    """Where one terminal run stands: the session's steps, the last state and pending action."""

    def __init__(self, port: SessionPort, status: PortStatus, write: Writer) -> None:
        self.port, self.write = port, write
        self.space, self.actions = status.space, status.actions
        self.status = status
        self.steps = status.steps
        self.last = status.last_observation
        self.pending = self._action(status.last_action)
        self.reports = self.done = 0

    def _action(self, action: int | None) -> str | None:
        return None if action is None else self.actions[action]

    def greet(self) -> None:
        """The opening lines: the session, its study and population, where it resumes."""
        status, space, write = self.status, self.space, self.write
        write(
            f"session {self.port.session_id} - scenario {status.scenario} "
            f"({', '.join(space.variables)}; actions: {', '.join(self.actions)})"
        )
        if status.study is not None:
            write(f"study {status.study}")
        if status.population is not None:
            write(population_line(status.population))
        if status.steps:
            at = f" at {space.format_state(self.last)}" if self.last is not None else ""
            did = (
                f"the robot's pending action is {self.pending}"
                if self.pending
                else "no action pending"
            )
            write(f"resuming after {status.steps} steps{at}; {did}")
        write(
            "Describe the user's state, one variable at a time; u undoes the last report, q quits."
        )

    def undo(self) -> None:
        """Take back the last report (the model rolls back exactly)."""
        if self.steps == 0:
            self.write("  nothing to undo yet")
            return
        self.port.undo()
        now = self.port.status()
        self.write(f"  undone: step {self.steps} is removed (the model is as before it)")
        self.steps, self.last = now.steps, now.last_observation
        self.pending = self._action(now.last_action)
        self.reports, self.done = max(0, self.reports - 1), max(0, self.done - 1)

    def report(self, obs: tuple[int, ...], final: bool) -> bool:
        """Report one state and show the robot's answer; ``False`` when the run ends here."""
        write, space = self.write, self.space
        try:
            reply = self.port.step(list(obs))
        except Conflict as e:
            write(f"  {e.message}")
            return False
        self.steps, self.reports = reply.step, self.reports + 1
        here = space.format_state(obs)
        if self.pending is not None and self.last is not None:
            write(f"  learned: {space.format_state(self.last)} --{self.pending}--> {here}")
        self.last, self.pending = obs, reply.action_name
        if reply.complete:
            write(f"the session is complete after {reply.step} steps (the robot's "
                  f"{reply.action_name} is not carried out); thank you")  # fmt: skip
            return False
        if final:
            write(f"robot's next action: {reply.action_name} (not done: the run ends here)")
            return False
        why = reply.explanation
        if why is not None and why.override:
            write(f"robot: {reply.action_name}  (the operator's choice; the policy suggested "
                  f"{self.actions[why.suggested]}; user at {here})")  # fmt: skip
        else:
            write(f"robot: {reply.action_name}  (user at {here})")
        write(
            f"  (policy v{reply.policy_version}, model reward {reply.reward:.3f}, "
            f"mean entropy {reply.mean_entropy:.3f} bits)"
        )
        self.done += 1
        return True

    def finish(self, samples_before: int) -> InteractSummary:
        """The run's summary, written out."""
        end = self.port.status()
        model = self.port.model()
        summary = InteractSummary(
            self.port.session_id,
            self.reports,
            end.steps,
            end.top3_share,
            end.mean_entropy,
            end.samples,
            len(model.cells),
            actions_this_run=self.done,
            learned_this_run=model.samples - samples_before,
            last_state=None if self.last is None else self.space.format_state(self.last),
            pending_action=self.pending,
            top_value_share=end.top_value_share,
        )
        self.write("")
        self.write(format_summary(summary))
        return summary


def population_line(p: SessionPopulation) -> str:
    """One line on a session's population and the prior it started from."""
    if p.prior is None:
        why = "joined without its prior" if p.kind == "none" else "the flat prior (no members yet)"
        return f"population {p.name}: {why}"
    types = int(p.prior.get("types", 1))
    what = f"{p.kind}, {_many(types, 'type')}" if p.kind == "mixture" else p.kind
    line = (
        f"population {p.name}: prior fit from {_many(p.members, 'session')} "
        f"({p.member_steps} steps; {what})"
    )
    post = p.type_posterior
    if post is not None and len(post) > 1:
        best = max(range(len(post)), key=lambda k: post[k])
        line += f"; most likely type {best + 1} ({100 * post[best]:.0f}%)"
    return line


def _many(n: int, what: str) -> str:
    return f"{n} {what}{'' if n == 1 else 's'}"


def format_summary(s: InteractSummary) -> str:
    """The end-of-run summary, a few lines."""
    share = "-" if s.top3_share is None else f"{100 * s.top3_share:.1f}%"
    top = "-" if s.top_value_share is None else f"{100 * s.top_value_share:.1f}%"
    lines = [
        f"summary of session {s.session_id}:",
        f"  this run       {_many(s.steps_this_run, 'state')} reported, "
        f"{_many(s.actions_this_run, 'robot action')}, "
        f"{_many(s.learned_this_run, 'transition')} learned",
        f"  steps          {s.steps} ({s.steps_this_run} in this run)",
    ]
    if s.last_state is not None:
        lines.append(f"  last state     {s.last_state}")
    if s.pending_action is not None:
        lines.append(f"  pending        {s.pending_action} (its outcome is the next report)")
    lines += [
        f"  top-3 share    {share} of the observed states were among the 3 most valuable",
        f"  top-valued     {top} had a value among the three best (ties counted)",
        f"  mean entropy   {s.mean_entropy:.3f} bits",
        f"  counts learned {_many(s.samples, 'transition')} in "
        + _many(s.observed_cells, "(s, a, s') cell"),
        f"  resume with    --session {s.session_id}",
    ]
    return "\n".join(lines)
