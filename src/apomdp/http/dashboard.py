"""The live dashboard and operator console: ``/ui`` (the sessions), ``/ui/sessions/{id}`` (one
session, live, with the operator's controls), ``/ui/studies`` (the studies) and
``/ui/studies/{name}`` (one study: its participants, enrolment, closing).

The pages are static shells (plain HTML, one small vanilla script and a style sheet, shipped in
this package under ``dashboard_files/`` and served from this server: nothing is loaded from
elsewhere, so they work offline). They hold no session data and are served without the token
(:data:`PUBLIC_PATHS`, :data:`PUBLIC_PREFIXES`); the script fetches the data from the API,
``GET /v1/sessions``, ``/v1/sessions/{id}/history?since=K`` (polled every second, asking only
for the steps it does not have), ``/v1/sessions/{id}/events`` (at most every 2 s),
``/v1/sessions/{id}/model``, ``/v1/studies`` and ``/v1/studies/{name}``, posts the operator's
actions (``/v1/sessions/{id}/pause``, ``.../override``, ``.../undo``, ...,
``/v1/studies/{name}/participants``, ``.../close``), and draws the charts itself (inline SVG
and a canvas). On a server with a token the page asks for it once, keeps it in the tab's
``sessionStorage`` and sends it as ``Authorization: Bearer ...``; without the right token it
shows no data and can do nothing.

The pages forbid inline scripts and styles and every other origin (``Content-Security-Policy``).

This module also holds the response model of ``GET /v1/sessions/{id}/history``
(:class:`HistoryResponse`).
"""

from __future__ import annotations

import html
from importlib import resources
from typing import Any

from fastapi import FastAPI, Request
from fastapi.responses import HTMLResponse
from pydantic import BaseModel, Field

from apomdp.http.assets import Asset, install_assets
from apomdp.http.models import ExplanationModel, OperatorModel
from apomdp.http.payloads import explanation_json, operator_json
from apomdp.service.views import SessionHistory

UI_PATH = "/ui"
SESSION_PAGE = "/ui/sessions/{session_id}"
STUDIES_PATH = "/ui/studies"
STUDY_PAGE = "/ui/studies/{name}"
ASSET_PREFIX = "/static/ui"

#: Headers of every dashboard file: nothing from another origin, no inline script, no framing.
SECURITY_HEADERS = {
    "Content-Security-Policy": (
        "default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self' data:; "
        "connect-src 'self'; form-action 'none'; base-uri 'none'; frame-ancestors 'none'"
    ),
    "X-Content-Type-Options": "nosniff",
    "Referrer-Policy": "no-referrer",
    "Cache-Control": "no-cache",
}

#: Where the shipped files are, inside this package.
FILES = "dashboard_files"


SCRIPT = Asset(ASSET_PREFIX, "dashboard.js", "text/javascript; charset=utf-8")
STYLE = Asset(ASSET_PREFIX, "dashboard.css", "text/css; charset=utf-8")
ASSETS = (SCRIPT, STYLE)

#: The dashboard's paths served without the token (its pages and files hold no data).
PUBLIC_PATHS = frozenset({UI_PATH, STUDIES_PATH, *(a.url for a in ASSETS)})
#: Prefixes of public paths: one more path segment (a session's or a study's page) is public too.
PUBLIC_PREFIXES = ("/ui/sessions/", "/ui/studies/")


def read_file(name: str) -> bytes:
    """A shipped dashboard file's content."""
    return (resources.files("apomdp.http") / FILES / name).read_bytes()


def install_dashboard(app: FastAPI) -> None:
    """Add the dashboard pages and their files to ``app`` (none appears in the schema)."""
    index = read_file("index.html").decode()
    session = read_file("session.html").decode()
    studies = read_file("studies.html").decode()
    study = read_file("study.html").decode()

    def page(template: str, request: Request) -> HTMLResponse:
        root = html.escape(str(request.scope.get("root_path", "")), quote=True)
        return HTMLResponse(template.replace("__ROOT__", root), headers=SECURITY_HEADERS)

    install_assets(app, ASSETS, lambda asset: read_file(asset.name), SECURITY_HEADERS)

    @app.get(UI_PATH, include_in_schema=False)
    def sessions_page(request: Request) -> HTMLResponse:
        return page(index, request)

    @app.get(SESSION_PAGE, include_in_schema=False)
    def session_page(request: Request, session_id: str) -> HTMLResponse:
        # The same shell for any id (the script reads it from the address): whether a
        # session exists is data, told only to a request with the token.
        return page(session, request)

    @app.get(STUDIES_PATH, include_in_schema=False)
    def studies_page(request: Request) -> HTMLResponse:
        return page(studies, request)

    @app.get(STUDY_PAGE, include_in_schema=False)
    def study_page(request: Request, name: str) -> HTMLResponse:
        # As for a session: the same shell for any name, whether the study exists is data.
        return page(study, request)


# ----------------------------------------------------------- history (the API)
class VariableModel(BaseModel):
    """A state variable and the names of its levels."""

    name: str
    levels: int = Field(description="number of levels: the variable takes 1..levels")
    labels: list[str] | None = Field(
        description="the levels' names in level order, or null (levels shown as numbers)"
    )


class HistoryRecord(BaseModel):
    """One accepted step."""

    step: int = Field(description="its number (1-based)")
    at: float = Field(description="wall time it was accepted, seconds since the epoch")
    observation: list[int] = Field(description="the user's observed state: 1-based levels")
    action: int = Field(description="action index")
    action_name: str
    reward: float = Field(description="model reward R(s, a) of the action, at acting time")
    mean_entropy: float = Field(description="mean transition entropy H(T), at acting time")
    policy_version: int = Field(description="version of the policy that chose the action")
    value: float | None = Field(
        description="true value V_w(s) = sum_k w_k V_k(s) of the observed state under the "
        "session's value functions (null if not a finite number)"
    )
    override: bool = Field(False, description="an operator chose the action, not the policy")


class HistoryResponse(BaseModel):
    """A session's figures now and its steps after ``since`` (oldest first)."""

    id: str
    scenario: str
    reward: str = Field(description="the reward scheme or exploration strategy")
    variables: list[VariableModel] = Field(description="the state variables, in order")
    actions: list[str] = Field(description="the action names, in index order")
    steps: int = Field(description="accepted steps so far")
    policy_version: int
    mean_entropy: float
    top3_share: float | None = Field(
        description="share of steps whose observed state is among the 3 highest-valued"
    )
    first: int = Field(
        description="the oldest step held in memory (1 unless the history has dropped old "
        "steps; steps + 1 before the first step)"
    )
    records: list[HistoryRecord] = Field(
        description="the steps after `since`, at most `limit`; when fewer than `steps - since` "
        "come back, ask again from the last one"
    )
    top_value_share: float | None = Field(
        None, description="share of steps in states of at least the third-best value, ties included"
    )
    cumulative_reward: float = Field(0.0, description="R_c: the model rewards summed")
    plan_age: int = Field(0, description="samples learned since the acting policy's model")
    explanation: ExplanationModel | None = Field(
        None, description="why the last step's action won (null: no step yet)"
    )
    operator: OperatorModel | None = Field(None, description="operator state and study")


def history_json(h: SessionHistory) -> dict[str, Any]:
    """The JSON body of :class:`HistoryResponse` for ``h`` (built without validation)."""
    return {
        "id": h.id,
        "scenario": h.scenario,
        "reward": h.reward,
        "variables": [
            {
                "name": v.name,
                "levels": v.levels,
                "labels": None if v.labels is None else list(v.labels),
            }
            for v in h.variables
        ],
        "actions": list(h.actions),
        "steps": h.steps,
        "policy_version": h.policy_version,
        "mean_entropy": h.mean_entropy,
        "top3_share": h.top3_share,
        "first": h.first,
        "records": [
            {
                "step": r.step,
                "at": r.at,
                "observation": list(r.observation),
                "action": r.action,
                "action_name": r.action_name,
                "reward": r.reward,
                "mean_entropy": r.mean_entropy,
                "policy_version": r.policy_version,
                "value": r.value,
                "override": r.override,
            }
            for r in h.records
        ],
        "top_value_share": h.top_value_share,
        "cumulative_reward": h.cumulative_reward,
        "plan_age": h.plan_age,
        "explanation": explanation_json(h.explanation),
        "operator": operator_json(h.operator, h.actions),
    }
