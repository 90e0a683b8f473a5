"""One session as a front-end (the terminal, the ROS node) sees it: in this process, or over
HTTP from the service that owns the store.

:class:`SessionPort` is what ``interact`` and the ROS node need: the session's figures, a step,
the learned model, and an undo. :class:`LocalPort` serves it from a
:class:`~apomdp.service.sessions.SessionService` in this process (``--db``); :class:`RemotePort`
from a running service (``--url``), so that one process owns the store and the operator's
console sees the session whatever front-end runs it. Both return the service's own views
(:class:`~apomdp.service.views.StepResult`, :class:`~apomdp.service.views.ModelSnapshot`), so a
front-end never branches on where the session lives.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

from apomdp.client import Client, RequestRejected
from apomdp.errors import ValidationError
from apomdp.problem.spaces import StateSpace
from apomdp.service.errors import Conflict
from apomdp.service.sessions import SessionService
from apomdp.service.views import Explanation, ModelSnapshot, SessionPopulation, StepResult

Observation = Sequence[int | str] | Mapping[str, int | str]


@dataclass(frozen=True)
class PortStatus:
    """What a front-end shows of a session.

    Attributes
    ----------
    id, scenario
        The session and its scenario's name.
    space, actions
        Its state variables (with level labels) and action names.
    steps, samples, policy_version, mean_entropy, top3_share, top_value_share
        Its progress (as in :class:`~apomdp.service.views.SessionStatus`).
    last_observation, last_action
        The last reported state (levels) and the action answered (``None`` before a step).
    population
        Its population and prior (``None``: none).
    paused, complete
        The operator paused it; it takes no more steps.
    study
        ``"study, participant, condition (position)"`` for a study session, else ``None``.
    """

    id: str
    scenario: str
    space: StateSpace
    actions: tuple[str, ...]
    steps: int
    samples: int
    policy_version: int
    mean_entropy: float
    top3_share: float | None
    top_value_share: float | None
    last_observation: tuple[int, ...] | None
    last_action: int | None
    population: SessionPopulation | None = None
    paused: bool = False
    complete: bool = False
    study: str | None = None


class SessionPort(Protocol):
    """One session, as the terminal and the ROS node use it."""

    @property
    def session_id(self) -> str:
        """The session's id."""
        ...

    def status(self) -> PortStatus:
        """The session's figures now."""
        ...

    def step(self, observation: Observation) -> StepResult:
        """Report the user's state; get the next action (errors as the service raises them)."""
        ...

    def model(self) -> ModelSnapshot:
        """The learned counts."""
        ...

    def undo(self) -> None:
        """Remove the last step."""
        ...


def _study_text(study: Any) -> str | None:
    if study is None:
        return None
    return f"{study.study}, participant {study.participant}, {study.condition} ({study.position})"


class LocalPort:
    """A session of a service in this process."""

    def __init__(self, service: SessionService, session_id: str) -> None:
        self.service = service
        self.session_id = session_id

    def status(self) -> PortStatus:
        """The session's figures now."""
        s = self.service.get(self.session_id)
        op = s.operator
        return PortStatus(
            s.id, s.scenario, self.service.session(self.session_id).scenario.space, s.actions,
            s.steps, s.samples, s.policy_version, s.mean_entropy, s.top3_share,
            s.top_value_share, s.last_observation, s.last_action, s.population, op.paused,
            op.complete, _study_text(op.study),
        )  # fmt: skip

    def step(self, observation: Observation) -> StepResult:
        """One step of the session."""
        return self.service.step(self.session_id, observation)

    def model(self) -> ModelSnapshot:
        """The learned counts."""
        return self.service.model(self.session_id)

    def undo(self) -> None:
        """Remove the last step."""
        self.service.session(self.session_id).undo()


def _explanation(d: Mapping[str, Any] | None, actions: tuple[str, ...]) -> Explanation | None:
    if d is None:
        return None
    top = tuple((int(t["action"]), float(t["value"])) for t in d["top"])
    return Explanation(top, int(d["suggested_action"]), bool(d["override"]),
                       float(d["value_impact"]), float(d["info_bonus"]), actions)  # fmt: skip


class RemotePort:
    """A session of a running service, over HTTP.

    Parameters
    ----------
    client
        The service's client.
    session_id
        The session.
    wait
        Called with the refusal's message while the operator has paused the session (the step is
        retried every ``retry`` seconds until it is resumed); default: wait silently.
    """

    def __init__(
        self,
        client: Client,
        session_id: str,
        wait: Callable[[str], None] | None = None,
        retry: float = 1.0,
    ) -> None:
        self.client = client
        self.session_id = session_id
        self._wait = wait
        self._retry = float(retry)
        h = client.history(session_id, limit=0)
        self._space = StateSpace.from_mapping(
            {v["name"]: v["labels"] if v["labels"] else v["levels"] for v in h["variables"]}
        )
        self._actions = tuple(h["actions"])

    @classmethod
    def participant(cls, client: Client, study: str, participant: str, **kw: Any) -> RemotePort:
        """The next session of a study's participant.

        Raises
        ------
        Conflict
            If the participant has completed every session.
        """
        p = client.participant(study, participant)
        if p["next_session"] is None:
            raise Conflict(
                "participant", f"{participant} has completed every session of study {study}"
            )
        return cls(client, str(p["next_session"]), **kw)

    def status(self) -> PortStatus:
        """The session's figures now."""
        s = self.client.get(self.session_id)
        op = s.get("operator") or {}
        pop = s.get("population")
        population = None
        if pop is not None:
            population = SessionPopulation(
                pop["name"], pop["kind"], pop["members"], pop["member_steps"], pop["prior"],
                None if pop["type_posterior"] is None else tuple(pop["type_posterior"]),
                pop["digest"],
            )  # fmt: skip
        link = op.get("study")
        study = None
        if link is not None:
            study = (f"{link['study']}, participant {link['participant']}, {link['condition']} "
                     f"({link['position']})")  # fmt: skip
        last = s["last_observation"]
        return PortStatus(
            s["id"], s["scenario"], self._space, self._actions, s["steps"], s["samples"],
            s["policy_version"], s["mean_entropy"], s["top3_share"], s.get("top_value_share"),
            None if last is None else tuple(last), s["last_action"], population,
            bool(op.get("paused")), bool(op.get("complete")), study,
        )  # fmt: skip

    def step(self, observation: Observation) -> StepResult:
        """One step; while the operator has paused the session, wait and retry."""
        while True:
            try:
                r = self.client.step(self.session_id, observation)
            except RequestRejected as e:
                if e.status == 409 and "paused" in e.message and self._wait is not None:
                    self._wait(e.message)
                    time.sleep(self._retry)
                    continue
                if e.status == 409:
                    raise Conflict("session", e.message.split(": ", 1)[-1]) from None
                if e.status == 422:
                    field, _, message = e.message.partition(": ")
                    raise ValidationError(field, message) from None
                raise
            return StepResult(
                r.action, r.action_name, r.step, r.policy_version, r.reward, r.mean_entropy,
                r.complete, _explanation(r.explanation, self._actions),
            )  # fmt: skip

    def model(self) -> ModelSnapshot:
        """The learned counts."""
        m = self.client.model(self.session_id)
        cells = tuple(tuple(c) for c in m["cells"])
        return ModelSnapshot(
            m["n_states"],
            m["n_actions"],
            m["prior"],
            m["samples"],
            cells,
            m["effective_samples"],
        )

    def undo(self) -> None:
        """Remove the last step."""
        self.client.undo(self.session_id)
