"""A small Python client for the apomdp policy service (``apomdp serve``).

Example
-------
>>> from apomdp.client import Client                        # doctest: +SKIP
>>> with Client("http://127.0.0.1:8000") as c:             # doctest: +SKIP
...     sid = c.create_session(scenario="real", reward="beb", params={"beta_v": 10.0})
...     reply = c.step(sid, [1, 2, 2])
...     reply = c.step(sid, {"satisfaction": 2, "volume": 2, "distance": 1})
...     print(reply.action_name)

Every 4xx reply raises :class:`RequestRejected` (or its subclasses :class:`Unauthorized`,
:class:`SessionNotFound`) carrying the server's one-line message; 5xx replies raise
:class:`ServerError`, and an unreachable server :class:`ConnectionFailed`.

Exactly-once steps: every step carries an ``Idempotency-Key`` (a random one unless given), and a
step that got no answer — a timeout, a dropped connection, a 502/503/504 from a server that is
stopping or a proxy whose server is down — is sent again with the same key, after a growing
pause, to the next of the client's URLs (several replicas of one service): the service answers
a repeated key with the first reply and learns the step once. Reads are retried the same way;
other writes (creates, operator actions) are not.
"""

from __future__ import annotations

import builtins
import os
import socket
import time
import uuid
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from types import TracebackType
from typing import Any

import httpx

from apomdp.errors import ApomdpError


class ClientError(ApomdpError):
    """Base class of the client's errors.

    Parameters
    ----------
    status
        HTTP status code, or ``None`` when no reply was received.
    message
        The server's ``detail`` (or what went wrong).
    """

    def __init__(self, status: int | None, message: str) -> None:
        self.status = status
        self.message = message
        super().__init__(f"{message} (HTTP {status})" if status is not None else message)


class RequestRejected(ClientError):
    """The server refused the request (4xx)."""


class Unauthorized(RequestRejected):
    """Missing or wrong token (401)."""


class SessionNotFound(RequestRejected):
    """No such session (404)."""


class ServerError(ClientError):
    """The server failed (5xx)."""


class ConnectionFailed(ClientError):
    """The server could not be reached or did not answer in time."""


@dataclass(frozen=True)
class StepReply:
    """The server's answer to a step (the ``StepResponse`` schema).

    The fields of the service's :class:`~apomdp.service.views.StepResult`, in its order (a test
    holds them to it), as they come over the wire: ``complete``: the session takes no more
    steps (its study length is reached); ``explanation``: why the action won, as its JSON
    object (the best actions with their values, the value impact and information bonus, the
    policy's own action and whether an operator overrode it).
    """

    action: int
    action_name: str
    step: int
    policy_version: int
    reward: float
    mean_entropy: float
    complete: bool = False
    explanation: dict[str, Any] | None = None

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> StepReply:
        """The reply in a step's JSON body (each field converted to its type; an absent field
        with a default takes it)."""
        values: dict[str, Any] = {}
        for f in fields(cls):
            if f.name in d:
                convert = _WIRE_TYPES.get(str(f.type))
                values[f.name] = d[f.name] if convert is None else convert(d[f.name])
        return cls(**values)


_WIRE_TYPES: dict[str, type] = {"int": int, "str": str, "float": float, "bool": bool}


#: Statuses after which a request may not have been served, and is sent again (with its key).
RETRY_STATUSES = frozenset({502, 503, 504})


class Client:
    """Talks to a server, or to the replicas of one service.

    Parameters
    ----------
    url
        Base URL, e.g. ``"http://127.0.0.1:8000"``, or several (replicas sharing one store):
        requests go to the first that answers, and stay there.
    token
        Bearer token, if the server requires one.
    timeout
        Seconds per request.
    max_connections
        Size of the connection pool (the client is thread-safe).
    transport
        A custom httpx transport (tests).
    retries
        How many times a step (with its key) or a read that got no answer is sent again.
    backoff
        Seconds before the first retry; each later one waits twice as long (at most 2 s).
    """

    def __init__(
        self,
        url: str | Sequence[str],
        token: str | None = None,
        timeout: float = 30.0,
        max_connections: int = 16,
        transport: httpx.BaseTransport | None = None,
        *,
        retries: int = 4,
        backoff: float = 0.05,
    ) -> None:
        urls = [url] if isinstance(url, str) else list(url)
        if not urls or not all(isinstance(u, str) and u for u in urls):
            raise ClientError(None, f"url: give one URL or a list of URLs, got {url!r}")
        if isinstance(retries, bool) or not isinstance(retries, int) or retries < 0:
            raise ClientError(None, f"retries: must be an integer >= 0, got {retries!r}")
        if not isinstance(backoff, int | float) or not 0 <= backoff <= 60:
            raise ClientError(None, f"backoff: must be in [0, 60] seconds, got {backoff!r}")
        headers = {"Authorization": f"Bearer {token}"} if token else {}
        if transport is None:
            # Requests go out as headers + body; without TCP_NODELAY, Nagle's algorithm and the
            # peer's delayed ACK add ~40 ms to every request on loopback.
            transport = httpx.HTTPTransport(
                socket_options=[(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)]
            )
        self._urls = [u.rstrip("/") for u in urls]
        for u in self._urls:
            try:
                httpx.URL(u)
            except (httpx.InvalidURL, ValueError) as e:
                raise ClientError(None, f"url: invalid URL {u!r}: {e}") from None
        try:
            self._http = httpx.Client(
                headers=headers,
                timeout=timeout,
                limits=httpx.Limits(
                    max_connections=max_connections, max_keepalive_connections=max_connections
                ),
                transport=transport,
            )
        except (httpx.InvalidURL, ValueError) as e:
            raise ClientError(None, f"url: invalid URL {url!r}: {e}") from None
        self._current = 0
        self.retries = retries
        self.backoff = float(backoff)
        #: How many requests were sent again (after no answer), since the client was made.
        self.retried = 0

    @property
    def url(self) -> str:
        """The URL requests go to now."""
        return self._urls[self._current]

    # ----------------------------------------------------------------- plumbing
    def _send(
        self, method: str, path: str, body: Any, headers: Mapping[str, str]
    ) -> httpx.Response:
        url = self.url
        try:
            return self._http.request(method, url + path, json=body, headers=headers)
        except httpx.TimeoutException:
            raise ConnectionFailed(None, f"server: no answer from {url} in time") from None
        except httpx.TransportError as e:
            raise ConnectionFailed(None, f"server: cannot reach {url}: {e}") from None

    def _request(
        self,
        method: str,
        path: str,
        body: Any = None,
        headers: Mapping[str, str] | None = None,
        retry: bool | None = None,
    ) -> Any:
        """Send a request and decode its reply; ``retry`` (default: for reads) sends it again
        after no answer, to the next URL (see the module docstring)."""
        again = method == "GET" if retry is None else retry
        attempt = 0
        while True:
            try:
                r = self._send(method, path, body, headers or {})
                if not (again and r.status_code in RETRY_STATUSES and attempt < self.retries):
                    break
            except ConnectionFailed:
                if not again or attempt >= self.retries:
                    raise
            time.sleep(min(2.0, self.backoff * 2**attempt))
            attempt += 1
            self.retried += 1
            self._current = (self._current + 1) % len(self._urls)
        return self._reply(r)

    @staticmethod
    def _reply(r: httpx.Response) -> Any:
        if r.status_code >= 400:
            try:
                detail = str(r.json().get("detail", r.text))
            except (ValueError, AttributeError):
                detail = r.text.strip() or r.reason_phrase
            if r.status_code == 401:
                raise Unauthorized(401, detail)
            if r.status_code == 404:
                raise SessionNotFound(404, detail)
            if r.status_code < 500:
                raise RequestRejected(r.status_code, detail)
            raise ServerError(r.status_code, detail)
        if r.status_code == 204 or not r.content:
            return None
        try:
            return r.json()
        except ValueError:
            raise ServerError(r.status_code, "server: reply is not JSON") from None

    # ---------------------------------------------------------------------- API
    def create_session(
        self, scenario: str | os.PathLike[str] | Mapping[str, Any] = "real", **config: Any
    ) -> str:
        """Create a session; ``config`` holds the other fields of the ``CreateSessionRequest``.

        Parameters
        ----------
        scenario
            A built-in scenario name, a scenario object, or a scenario file (TOML: a path
            object, or a string that names an existing file or ends in ``.toml``), read and
            checked here and sent as a scenario object.
        **config
            ``reward`` (a paper scheme or an exploration strategy: ``svr``, ``isvr``, ``msvr``,
            ``rmax``, ``mbie-eb``, ``beb``, ``psrl``, ``isvr-ig``, ``egreedy``), ``params``
            (its knobs, e.g. ``{"beta_v": 10.0}``), ``solver``, ``replan_every``, ``replan``,
            ``values``, ``seed``, ``spawn_key``, ``info_weight``, ``discount``, ``prior`` and
            the learner options ``forgetting``, ``forgetting_mode``, ``window``, ``factored``.

        Returns
        -------
        str
            The session id.

        Raises
        ------
        ValidationError
            Naming ``scenario``, for a missing or unreadable file or invalid TOML or content
            (before any request).
        """
        spec: str | Mapping[str, Any]
        if isinstance(scenario, Mapping):
            spec = scenario
        else:
            # Imported on first use, so that importing the client stays light.
            from apomdp.config.registry import scenario_spec

            spec = scenario_spec(scenario)
        body = {"scenario": dict(spec) if isinstance(spec, Mapping) else spec, **config}
        return str(self._request("POST", "/v1/sessions", body)["id"])

    def step(
        self,
        session_id: str,
        observation: Sequence[int | str] | Mapping[str, int | str],
        key: str | None = None,
    ) -> StepReply:
        """Report the user's observed state; get the next action.

        Parameters
        ----------
        session_id
            The session.
        observation
            The 1-based level of every state variable (or, for a variable with level labels,
            its label): in the scenario's order, or by name
            (``{"satisfaction": 2, "volume": 1, "distance": "far"}``).
        key
            The step's ``Idempotency-Key`` (default: a new random one). The step is sent again
            with it after no answer (see the module docstring): learned once, answered with
            the first reply.
        """
        levels = dict(observation) if isinstance(observation, Mapping) else list(observation)
        headers = {"Idempotency-Key": key if key is not None else uuid.uuid4().hex}
        d = self._request(
            "POST", f"/v1/sessions/{session_id}/step", {"observation": levels}, headers, True
        )
        return StepReply.from_json(d)

    def get(self, session_id: str) -> dict[str, Any]:
        """The session's status (steps, mean_entropy, top3_share, policy_version, config,
        reward, reward_params, learning, ...)."""
        out: dict[str, Any] = self._request("GET", f"/v1/sessions/{session_id}")
        return out

    def model(self, session_id: str) -> dict[str, Any]:
        """The learned (effective) counts: ``cells`` as ``[action, state, next_state, count]``,
        or a factored model's ``factors``; ``samples`` and ``effective_samples``."""
        out: dict[str, Any] = self._request("GET", f"/v1/sessions/{session_id}/model")
        return out

    def delete(self, session_id: str) -> None:
        """End a session."""
        self._request("DELETE", f"/v1/sessions/{session_id}")

    def list(self) -> list[dict[str, Any]]:
        """Summaries of all sessions."""
        out: list[dict[str, Any]] = self._request("GET", "/v1/sessions")["sessions"]
        return out

    def history(self, session_id: str, since: int = 0, limit: int = 1000) -> dict[str, Any]:
        """The session's figures now and its steps after step ``since`` (what the dashboard
        polls)."""
        out: dict[str, Any] = self._request(
            "GET", f"/v1/sessions/{session_id}/history?since={int(since)}&limit={int(limit)}"
        )
        return out

    # ------------------------------------------------------------- operator
    def _operate(self, session_id: str, action: str, body: Any = None) -> dict[str, Any]:
        out: dict[str, Any] = self._request("POST", f"/v1/sessions/{session_id}/{action}", body)
        return out

    def events(self, session_id: str) -> dict[str, Any]:
        """The session's operator events (``events``) and operator state (``operator``)."""
        out: dict[str, Any] = self._request("GET", f"/v1/sessions/{session_id}/events")
        return out

    def annotate(self, session_id: str, text: str) -> dict[str, Any]:
        """A timestamped note on the session now; returns the event and the operator state."""
        return self._operate(session_id, "annotations", {"text": text})

    def pause(self, session_id: str) -> dict[str, Any]:
        """Refuse the session's steps until :meth:`resume`."""
        return self._operate(session_id, "pause")

    def resume(self, session_id: str) -> dict[str, Any]:
        """Accept the session's steps again."""
        return self._operate(session_id, "resume")

    def override(self, session_id: str, action: int | str) -> dict[str, Any]:
        """Make the next step answer ``action`` (a name or an index) instead of the policy's."""
        return self._operate(session_id, "override", {"action": action})

    def cancel_override(self, session_id: str) -> dict[str, Any]:
        """Drop the pending override."""
        return self._operate(session_id, "override/cancel")

    def undo(self, session_id: str) -> dict[str, Any]:
        """Remove the session's last step (a mistyped state): the model rolls back exactly."""
        return self._operate(session_id, "undo")

    def exclude(self, session_id: str, reason: str) -> dict[str, Any]:
        """Mark the session excluded from its study's analysis."""
        return self._operate(session_id, "exclude", {"reason": reason})

    def include(self, session_id: str) -> dict[str, Any]:
        """Take an excluded session back into the analysis."""
        return self._operate(session_id, "include")

    def finish(self, session_id: str, reason: str | None = None) -> dict[str, Any]:
        """End the session now (it takes no more steps)."""
        return self._operate(session_id, "finish", {"reason": reason})

    # -------------------------------------------------------------- studies
    def create_study(self, study: str | os.PathLike[str]) -> dict[str, Any]:
        """Create a study from its file (a path), checked here first; a scenario file it names
        is read here and sent with it.

        Raises
        ------
        ValidationError
            Naming the file's key, before any request.
        """
        from apomdp.studies.spec import load_study  # here: the client stays light to import

        spec = load_study(study)
        scenario = spec.scenario if isinstance(spec.scenario, Mapping) else None
        out: dict[str, Any] = self._request(
            "POST", "/v1/studies", {"source": spec.source, "scenario": scenario}
        )
        return out

    def studies(self) -> builtins.list[dict[str, Any]]:
        """One line per study."""
        out: builtins.list[dict[str, Any]] = self._request("GET", "/v1/studies")["studies"]
        return out

    def study(self, name: str) -> dict[str, Any]:
        """A study's status: participants, conditions, progress, who is next."""
        out: dict[str, Any] = self._request("GET", f"/v1/studies/{name}")
        return out

    def enrol(self, name: str, participant: str, replaces: str | None = None) -> dict[str, Any]:
        """Enrol a participant; returns its conditions, sessions and the session to run."""
        body = {"participant": participant, "replaces": replaces}
        out: dict[str, Any] = self._request("POST", f"/v1/studies/{name}/participants", body)
        return out

    def participant(self, name: str, participant: str) -> dict[str, Any]:
        """A participant's conditions, sessions and the session to run next."""
        out: dict[str, Any] = self._request("GET", f"/v1/studies/{name}/participants/{participant}")
        return out

    def close_study(self, name: str) -> dict[str, Any]:
        """Close a study (no more participants or steps)."""
        out: dict[str, Any] = self._request("POST", f"/v1/studies/{name}/close")
        return out

    def import_answers(
        self,
        name: str,
        csv_text: str,
        questionnaire: str | None = None,
        source: str = "answers.csv",
    ) -> dict[str, Any]:
        """Import questionnaire answers (CSV text); all or nothing."""
        body = {"questionnaire": questionnaire, "csv": csv_text, "source": source}
        out: dict[str, Any] = self._request("POST", f"/v1/studies/{name}/answers", body)
        return out

    def export_study(self, name: str) -> dict[str, Any]:
        """The study's stored file and tidy tables (see :mod:`apomdp.studies.export`)."""
        out: dict[str, Any] = self._request("GET", f"/v1/studies/{name}/export")
        return out

    def health(self) -> bool:
        """Whether the server answers."""
        return bool(self._request("GET", "/v1/health").get("status") == "ok")

    def close(self) -> None:
        """Close the connection pool."""
        self._http.close()

    def __enter__(self) -> Client:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
