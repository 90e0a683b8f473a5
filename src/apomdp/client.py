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
"""

from __future__ import annotations

import os
import socket
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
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
    """The server's answer to a step (see the ``StepResponse`` schema)."""

    action: int
    action_name: str
    step: int
    policy_version: int
    reward: float
    mean_entropy: float


class Client:
    """Talks to one server.

    Parameters
    ----------
    url
        Base URL, e.g. ``"http://127.0.0.1:8000"``.
    token
        Bearer token, if the server requires one.
    timeout
        Seconds per request.
    max_connections
        Size of the connection pool (the client is thread-safe).
    transport
        A custom httpx transport (tests).
    """

    def __init__(
        self,
        url: str,
        token: str | None = None,
        timeout: float = 30.0,
        max_connections: int = 16,
        transport: httpx.BaseTransport | None = None,
    ) -> None:
        headers = {"Authorization": f"Bearer {token}"} if token else {}
        if transport is None:
            # Requests go out as headers + body; without TCP_NODELAY, Nagle's algorithm and the
            # peer's delayed ACK add ~40 ms to every request on loopback.
            transport = httpx.HTTPTransport(
                socket_options=[(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)]
            )
        try:
            self._http = httpx.Client(
                base_url=url.rstrip("/"),
                headers=headers,
                timeout=timeout,
                limits=httpx.Limits(
                    max_connections=max_connections, max_keepalive_connections=max_connections
                ),
                transport=transport,
            )
        except (httpx.InvalidURL, ValueError) as e:
            raise ClientError(None, f"url: invalid URL {url!r}: {e}") from None
        self.url = url

    # ----------------------------------------------------------------- plumbing
    def _request(self, method: str, path: str, body: Any = None) -> Any:
        try:
            r = self._http.request(method, path, json=body)
        except httpx.TimeoutException:
            raise ConnectionFailed(None, f"server: no answer from {self.url} in time") from None
        except httpx.TransportError as e:
            raise ConnectionFailed(None, f"server: cannot reach {self.url}: {e}") from None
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
        self, session_id: str, observation: Sequence[int | str] | Mapping[str, int | str]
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
        """
        levels = dict(observation) if isinstance(observation, Mapping) else list(observation)
        d = self._request("POST", f"/v1/sessions/{session_id}/step", {"observation": levels})
        return StepReply(
            int(d["action"]),
            str(d["action_name"]),
            int(d["step"]),
            int(d["policy_version"]),
            float(d["reward"]),
            float(d["mean_entropy"]),
        )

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
