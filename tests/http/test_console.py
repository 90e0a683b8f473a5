"""The operator console and the study pages in a real headless Chromium (selenium), against a
real server process, with the data made over HTTP.

The browser, the servers and the helpers are test_ui.py's (skipped loudly without Chromium,
failing under ``APOMDP_REQUIRE_BROWSER=1``). Each page is screenshot into a temporary folder
(or ``$APOMDP_UI_SHOTS``, to look at them).
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest

from . import test_ui
from .test_ui import TOKEN, rows, text, wait_for

# test_ui's fixtures, for this module: one browser, an open server and one with a token
driver = test_ui.driver
server = test_ui.server
token_server = test_ui.token_server

STUDY = "examples/studies/isvr-vs-svr.toml"
WITHIN = "examples/studies/within-exploration.toml"
NAME = "isvr-vs-svr"
ROOT = Path(__file__).resolve().parents[2]


# ----------------------------------------------------------------- helpers
def http(url: str, token: str | None = None) -> httpx.Client:
    headers = {"Authorization": f"Bearer {token}"} if token else {}
    return httpx.Client(base_url=url, headers=headers, timeout=30)


def call(h: httpx.Client, method: str, path: str, body: Any = None, status: int = 200) -> Any:
    """A request whose status must be ``status``; its JSON body."""
    r = h.request(method, path, json=body)
    assert r.status_code == status, (method, path, r.status_code, r.text)
    return r.json()


def create_study(h: httpx.Client, path: str) -> str:
    source = (ROOT / path).read_text()
    return str(call(h, "POST", "/v1/studies", {"source": source}, 201)["name"])


def enrol(h: httpx.Client, study: str, participant: str) -> dict[str, Any]:
    body = {"participant": participant}
    reply: dict[str, Any] = call(h, "POST", f"/v1/studies/{study}/participants", body, 201)
    return reply


def step(h: httpx.Client, sid: str, observation: list[int], status: int = 200) -> Any:
    return call(h, "POST", f"/v1/sessions/{sid}/step", {"observation": observation}, status)


def until(d: Any, what: Callable[[Any], Any], why: str) -> Any:
    """:func:`wait_for`, retrying when the page redrew the element being read."""
    from selenium.common.exceptions import StaleElementReferenceException

    def safe(drv: Any) -> Any:
        try:
            return what(drv)
        except StaleElementReferenceException:
            return False

    return wait_for(d, safe, why)


def assert_no_errors(d: Any, *provoked: str) -> None:
    """No SEVERE entry in the browser's console since the last look, but Chromium's network
    lines of the refusals this test provoked on purpose (``"409"``: a status it names)."""
    severe = [e for e in d.get_log("browser") if e["level"] == "SEVERE"]
    unexpected = [
        e
        for e in severe
        if not (
            e.get("source") == "network"
            and any(f"status of {code}" in e["message"] for code in provoked)
        )
    ]
    assert not unexpected, unexpected


def cells(row: Any) -> list[str]:
    return [td.text for td in row.find_elements("css selector", "td")]


def shown(d: Any, element_id: str) -> bool:
    return bool(d.find_element("id", element_id).is_displayed())


def click(d: Any, element_id: str) -> None:
    d.find_element("id", element_id).click()


def type_into(d: Any, element_id: str, value: str, enter: bool = False) -> None:
    from selenium.webdriver.common.keys import Keys

    box = d.find_element("id", element_id)
    box.clear()
    box.send_keys(value + (Keys.ENTER if enter else ""))


def event_rows(d: Any) -> list[tuple[str, str, str]]:
    """The events list as (step, kind, detail), newest first."""
    out = []
    for r in rows(d, "#events tbody tr[data-kind]"):
        c = cells(r)
        out.append((c[1], str(r.get_attribute("data-kind")), c[3]))
    return out


def steps_table(h: httpx.Client, study: str, sid: str) -> list[dict[str, Any]]:
    """The study export's ``steps`` rows of one session, as dicts."""
    table = call(h, "GET", f"/v1/studies/{study}/export")["steps"]
    out = [dict(zip(table["columns"], r, strict=True)) for r in table["rows"]]
    return [r for r in out if r["session"] == sid]


def cell_map(model: dict[str, Any]) -> dict[tuple[int, int, int], float]:
    return {(a, s, s2): c for a, s, s2, c in model["cells"]}


@pytest.fixture(scope="module")
def shots(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Where the screenshots go (never committed)."""
    where = os.environ.get("APOMDP_UI_SHOTS")
    if where:
        Path(where).mkdir(parents=True, exist_ok=True)
        return Path(where)
    return tmp_path_factory.mktemp("console-shots")


def snap(d: Any, shots: Path, name: str) -> None:
    """A full-page screenshot (the window made as tall as the page, then put back)."""
    size = d.get_window_size()
    height = d.execute_script("return document.documentElement.scrollHeight")
    d.set_window_size(size["width"], min(4000, int(height) + 140))
    try:
        assert d.save_screenshot(str(shots / f"{name}.png"))
    finally:
        d.set_window_size(size["width"], size["height"])


def narrow(d: Any, shots: Path, name: str) -> None:
    """At 800 px wide the page still fits (tables scroll inside their panels): screenshot."""
    size = d.get_window_size()
    d.set_window_size(800, size["height"])
    try:
        until(d, lambda d: d.execute_script("return window.innerWidth") <= 800, "the narrow window")
        time.sleep(0.4)  # the charts redraw 150 ms after a resize
        overflow = d.execute_script(
            "return document.documentElement.scrollWidth - document.documentElement.clientWidth"
        )
        assert overflow <= 0, f"{name}: {overflow} px wider than the window"
        snap(d, shots, f"{name}-800")
    finally:
        d.set_window_size(size["width"], size["height"])


@pytest.fixture(scope="module")
def study(server: Any) -> Iterator[str]:
    """isvr-vs-svr with P01 (two steps) and P02 (none) enrolled."""
    with http(server.url) as h:
        create_study(h, STUDY)
        enrol(h, NAME, "P01")
        enrol(h, NAME, "P02")
        step(h, f"{NAME}.P01.1", [1, 2, 3])
        step(h, f"{NAME}.P01.1", [2, 2, 2])
    yield NAME


# ------------------------------------------------------------- the studies
def test_the_study_pages_show_participants_and_enrol(driver, server, study, shots):
    with http(server.url) as h:
        before = call(h, "GET", f"/v1/studies/{study}")
    driver.get(server.url + "/ui/studies")
    row = until(
        driver,
        lambda d: d.find_element("css selector", f'#studies tr[data-study="{study}"]'),
        "the study listed",
    )
    assert cells(row) == ["isvr-vs-svr", "between", "isvr, svr", "2 / 14", "1", "1", "0", "open"]
    assert driver.find_element("css selector", "#nav a[aria-current]").text == "studies"
    assert_no_errors(driver)
    snap(driver, shots, "studies")

    row.find_element("css selector", "a").click()
    until(driver, lambda d: len(rows(d, "#participants tbody tr")) >= 2, "the participants")
    assert text(driver, "study-name") == study
    p01, p02 = (rows(driver, f'tr[data-participant="{p}"]')[0] for p in ("P01", "P02"))
    cond = {p["participant"]: p["conditions"][0] for p in before["participants"]}
    # participant, its state, order, session, condition, steps of the length, state, excluded
    s1, s2 = f"{study}.P01.1", f"{study}.P02.1"
    assert cells(p01) == ["P01", "running", "1", s1, cond["P01"], "2 / 40", "running", "—"]
    assert cells(p02) == ["P02", "waiting", "1", s2, cond["P02"], "0 / 40", "pending", "—"]
    link = p01.find_element("css selector", "td.session a")
    assert link.get_attribute("href") == f"{server.url}/ui/sessions/{study}.P01.1"
    assert text(driver, "next-participant") == "P02"
    assignment = " → ".join(before["next_assignment"])
    assert text(driver, "study-assignment") == f"The next participant enrolled gets: {assignment}"
    facts = text(driver, "study-facts")
    assert "between subjects" in facts and "40 steps" in facts and "godspeed" in facts
    assert "42" in facts  # the seed

    # enrol through the form (Enter submits): the assignment it got is shown and listed
    type_into(driver, "enrol-id", "P03", enter=True)
    until(driver, lambda d: "Enrolled P03" in text(d, "enrol-message"), "the enrolment")
    with http(server.url) as h:
        after = call(h, "GET", f"/v1/studies/{study}")
    got = next(p for p in after["participants"] if p["participant"] == "P03")
    assert got["conditions"] == before["next_assignment"]
    assert text(driver, "enrol-message") == f"Enrolled P03: {assignment} ({study}.P03.1)"
    p03 = until(
        driver, lambda d: d.find_element("css selector", 'tr[data-participant="P03"]'), "P03 listed"
    )
    assert cells(p03)[4:7] == [got["conditions"][0], "0 / 40", "pending"]
    # the same id again: the server's 409 detail, as an error
    type_into(driver, "enrol-id", "P03", enter=True)
    until(driver, lambda d: "already" in text(d, "enrol-message"), "the refusal")
    message = driver.find_element("id", "enrol-message")
    assert message.text == f"participant: P03 is enrolled in {study} already"
    assert "error" in message.get_attribute("class")
    assert driver.find_element("id", "enrol-id").get_attribute("value") == "P03"
    assert_no_errors(driver, "409")
    narrow(driver, shots, "study")
    # a replacement takes the slot (conditions and order) of the one it replaces
    from selenium.webdriver.support.ui import Select

    Select(driver.find_element("id", "enrol-replaces")).select_by_value("P02")
    type_into(driver, "enrol-id", "P04", enter=True)
    until(driver, lambda d: "Enrolled P04 (replacing P02)" in text(d, "enrol-message"), "P04")
    p04 = until(
        driver, lambda d: d.find_element("css selector", 'tr[data-participant="P04"]'), "P04 listed"
    )
    assert p04.find_element("css selector", "td.participant").text == "P04\nreplaces P02"
    assert cells(p04)[4] == cond["P02"]
    snap(driver, shots, "study")


def test_closing_a_study_asks_first(driver, server, shots):
    with http(server.url) as h:
        name = create_study(h, WITHIN)
        enrol(h, name, "W01")
    driver.get(f"{server.url}/ui/studies/{name}")
    until(driver, lambda d: rows(d, 'tr[data-participant="W01"]'), "the study page")
    sessions = rows(driver, 'tr[data-participant="W01"]')  # within: one row per session
    assert sorted(r.find_element("css selector", "td.condition").text for r in sessions) == [
        "beb", "isvr", "svr"
    ]  # fmt: skip
    click(driver, "close-study")
    until(driver, lambda d: shown(d, "close-confirm"), "the confirmation")
    click(driver, "close-no")  # not yet
    assert not shown(driver, "close-confirm")
    with http(server.url) as h:
        assert call(h, "GET", f"/v1/studies/{name}")["closed"] is None
    click(driver, "close-study")
    until(driver, lambda d: shown(d, "close-confirm"), "the confirmation")
    assert name in text(driver, "close-text")
    click(driver, "close-yes")
    until(driver, lambda d: text(d, "study-state").startswith("closed"), "the study closed")
    with http(server.url) as h:
        assert call(h, "GET", f"/v1/studies/{name}")["closed"] is not None
    assert not driver.find_element("id", "enrol-add").is_enabled()
    assert not driver.find_element("id", "close-study").is_enabled()
    assert text(driver, "study-assignment") == "Closed: no more enrolments."
    assert_no_errors(driver)


# ------------------------------------------------------------ the console
def test_the_console_annotates_overrides_undoes_and_pauses(driver, server, study, shots):
    h = http(server.url)
    enrol(h, study, "C01")
    sid = f"{study}.C01.1"
    step(h, sid, [1, 2, 3])
    step(h, sid, [2, 2, 2])
    actions = call(h, "GET", f"/v1/sessions/{sid}")["actions"]
    driver.get(f"{server.url}/ui/sessions/{sid}")
    until(driver, lambda d: text(d, "card-steps") == "2", "the session page")
    until(driver, lambda d: text(d, "op-state") == "running", "the operator panel")
    line = text(driver, "study-line")
    condition = call(h, "GET", f"/v1/sessions/{sid}")["operator"]["study"]["condition"]
    assert f"study {study}" in line and "participant C01" in line
    assert f"condition {condition} (1)" in line and "progress 2 / 40 steps" in line
    assert text(driver, "card-state") == "satisfaction 2 · volume 2 · distance 2"

    # an annotation (Enter adds it): in the list, and in the API's events at step 2
    type_into(driver, "note-text", "participant laughed", enter=True)
    until(driver, lambda d: ("2", "annotation", "participant laughed") in event_rows(d), "the note")
    assert driver.find_element("id", "note-text").get_attribute("value") == ""
    events = call(h, "GET", f"/v1/sessions/{sid}/events")["events"]
    assert [(e["kind"], e["step"], e["detail"]) for e in events] == [
        ("annotation", 2, {"text": "participant laughed"})
    ]

    # a double click on Add sends the note once
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.support.ui import Select

    type_into(driver, "note-text", "said hello")
    ActionChains(driver).double_click(driver.find_element("id", "note-add")).perform()
    until(driver, lambda d: ("2", "annotation", "said hello") in event_rows(d), "the second note")
    time.sleep(0.3)  # a second request, had one been sent, would be answered by now
    events = call(h, "GET", f"/v1/sessions/{sid}/events")["events"]
    assert [e["detail"]["text"] for e in events] == ["participant laughed", "said hello"]

    # an override: pending, then the robot's next step answers it, marked as such

    chosen = actions[-1]
    Select(driver.find_element("id", "op-action")).select_by_visible_text(chosen)
    click(driver, "op-override")
    until(driver, lambda d: shown(d, "op-pending"), "the pending override")
    assert text(driver, "op-pending-name") == chosen
    assert call(h, "GET", f"/v1/sessions/{sid}")["operator"]["pending_override_name"] == chosen
    reply = step(h, sid, [3, 1, 1])
    assert reply["action_name"] == chosen and reply["explanation"]["override"] is True
    suggested = reply["explanation"]["suggested_action_name"]
    until(driver, lambda d: text(d, "card-steps") == "3", "the override step")
    until(driver, lambda d: not shown(d, "op-pending"), "the override used")
    assert text(driver, "card-action") == chosen and shown(driver, "card-override")
    newest = rows(driver, "#recent tbody tr")[0]
    assert newest.get_attribute("data-step") == "3" and "override" in newest.get_attribute("class")
    assert newest.find_element("css selector", "td.action .pill").text == "override"
    assert not rows(driver, '#recent tr[data-step="2"].override')
    assert text(driver, "why-suggested") == f"policy suggested {suggested}"
    assert "operator override" in text(driver, "why-summary")
    top = [g.get_attribute("data-action") for g in rows(driver, "#why-chart g.why-row")]
    assert top == [t["action_name"] for t in reply["explanation"]["top"]]
    table = steps_table(h, study, sid)
    assert [(r["step"], r["override"]) for r in table] == [(1, False), (2, False), (3, True)]
    assert table[2]["action"] == chosen and table[2]["suggested_action"] == suggested
    notes = [r["annotation"] for r in table]  # the notes made after each step, " | "-joined
    assert notes == [None, "participant laughed | said hello", None]
    snap(driver, shots, "session-override")
    narrow(driver, shots, "session-override")

    # undo: a mistyped step 4 goes, the model is the one before it, and replays the same
    model_before = call(h, "GET", f"/v1/sessions/{sid}/model")
    typo = step(h, sid, [1, 1, 1])
    model_typo = call(h, "GET", f"/v1/sessions/{sid}/model")
    until(driver, lambda d: text(d, "card-steps") == "4", "the mistyped step")
    click(driver, "op-undo")
    until(driver, lambda d: shown(d, "undo-confirm"), "the undo confirmation")
    assert text(driver, "undo-text").startswith(
        f"Remove step 4 (satisfaction 1 · volume 1 · distance 1 → {typo['action_name']})?"
    )
    click(driver, "undo-yes")
    until(driver, lambda d: text(d, "card-steps") == "3", "the step undone")
    assert call(h, "GET", f"/v1/sessions/{sid}")["steps"] == 3
    assert cell_map(call(h, "GET", f"/v1/sessions/{sid}/model")) == cell_map(model_before)
    shown_steps = [r.get_attribute("data-step") for r in rows(driver, "#recent tbody tr")]
    assert shown_steps == ["3", "2", "1"]
    until(driver, lambda d: event_rows(d)[0][1] == "undo", "the undo listed")
    assert event_rows(driver)[0][2] == (
        f"removed step 4: satisfaction 1 · volume 1 · distance 1 → {typo['action_name']}"
    )
    again = step(h, sid, [1, 1, 1])
    assert again["action_name"] == typo["action_name"]
    assert cell_map(call(h, "GET", f"/v1/sessions/{sid}/model")) == cell_map(model_typo)
    until(driver, lambda d: text(d, "card-steps") == "4", "the step again")

    # pause (a double click pauses once): the robot's step is refused and the page says so;
    # resume lets it through
    ActionChains(driver).double_click(driver.find_element("id", "op-pause")).perform()
    until(driver, lambda d: text(d, "op-state") == "paused", "the pause")
    assert text(driver, "op-pause") == "Resume"
    assert "error" not in driver.find_element("id", "op-message").get_attribute("class")
    refused = h.post(f"/v1/sessions/{sid}/step", json={"observation": [2, 2, 2]})
    assert refused.status_code == 409 and "paused" in refused.json()["detail"]
    snap(driver, shots, "session-paused")
    click(driver, "op-pause")
    until(driver, lambda d: text(d, "op-state") == "running", "the resume")
    assert text(driver, "op-pause") == "Pause"
    step(h, sid, [2, 2, 2])
    until(driver, lambda d: text(d, "card-steps") == "5", "the step after resuming")
    until(driver, lambda d: [k for _, k, _ in event_rows(d)][:2] == ["resume", "pause"], "events")
    kinds = [e["kind"] for e in call(h, "GET", f"/v1/sessions/{sid}/events")["events"]]
    assert kinds == ["annotation", "annotation", "override", "undo", "pause", "resume"]
    h.close()
    assert_no_errors(driver)


def test_exclude_and_finish_show_on_the_study_page(driver, server, study, shots):
    h = http(server.url)
    enrol(h, study, "C02")
    sid = f"{study}.C02.1"
    step(h, sid, [2, 1, 1])
    driver.get(f"{server.url}/ui/sessions/{sid}")
    until(driver, lambda d: text(d, "op-state") == "running", "the operator panel")
    # no reason: the server's 422 detail
    click(driver, "op-exclude")
    until(driver, lambda d: "reason" in text(d, "op-message"), "the refusal")
    assert text(driver, "op-message") == "reason: must be non-empty text"
    assert "error" in driver.find_element("id", "op-message").get_attribute("class")
    assert_no_errors(driver, "422")
    type_into(driver, "op-reason", "participant knew the robot")
    click(driver, "op-exclude")
    until(driver, lambda d: shown(d, "op-excluded"), "the exclusion")
    assert text(driver, "op-excluded-reason") == "participant knew the robot"
    assert shown(driver, "op-excluded-pill") and not shown(driver, "op-exclude")
    excluded = call(h, "GET", f"/v1/sessions/{sid}")["operator"]["excluded"]
    assert excluded == "participant knew the robot"

    # finish, after a confirmation: complete, and only Include and notes still apply
    type_into(driver, "op-finish-reason", "fire alarm")
    click(driver, "op-finish")
    until(driver, lambda d: shown(d, "finish-confirm"), "the finish confirmation")
    assert "fire alarm" in text(driver, "finish-text")
    click(driver, "finish-yes")
    until(driver, lambda d: text(d, "op-state") == "complete", "the session complete")
    for control in ("op-pause", "op-override", "op-action", "op-undo", "op-finish"):
        assert not driver.find_element("id", control).is_enabled(), control
    assert driver.find_element("id", "op-include").is_enabled()
    assert driver.find_element("id", "note-add").is_enabled()
    assert "is complete" in step(h, sid, [2, 2, 2], status=409)["detail"]
    snap(driver, shots, "session-complete")

    driver.get(f"{server.url}/ui/studies/{study}")
    row = until(
        driver, lambda d: d.find_element("css selector", f'tr[data-session="{sid}"]'), "C02 listed"
    )
    c = cells(row)
    assert c[0] == "C02" and c[-1] == "participant knew the robot"
    assert c[-2] == "complete finished: fire alarm"
    assert "done" in c[1]  # nothing left to run
    # the sessions list shows the study columns and the state, excluded marked
    driver.get(server.url + "/ui")
    row = until(
        driver,
        lambda d: d.find_element("css selector", f'#sessions tr[data-session="{sid}"]'),
        "C02",
    )
    condition = call(h, "GET", f"/v1/sessions/{sid}")["operator"]["study"]["condition"]
    assert cells(row)[1:5] == [study, "C02", f"{condition} (1)", "complete excluded"]
    assert row.find_element("css selector", "td.study a").get_attribute("href") == (
        f"{server.url}/ui/studies/{study}"
    )
    h.close()
    assert_no_errors(driver)
    snap(driver, shots, "sessions")
    narrow(driver, shots, "sessions")


# ------------------------------------------------------------ with a token
def test_without_the_token_the_console_shows_nothing(driver, token_server, shots):
    h = http(token_server.url, TOKEN)
    name = create_study(h, STUDY)
    enrol(h, name, "T01")
    sid = f"{name}.T01.1"
    step(h, sid, [1, 1, 1])
    driver.execute_script("sessionStorage.clear()")
    empty = {  # per page, what would hold its data
        "/ui/studies": "#studies tbody tr",
        f"/ui/studies/{name}": "#participants tbody tr, #study-facts dt",
        f"/ui/sessions/{sid}": "#events tbody tr, #op-action option, #recent tbody tr",
    }
    for page, data in empty.items():
        driver.get(token_server.url + page)
        until(driver, lambda d: shown(d, "auth"), f"the token form on {page}")
        assert not shown(driver, "content"), page
        assert rows(driver, data) == [], page
        assert "T01" not in driver.find_element("tag name", "main").get_attribute("textContent")
        assert_no_errors(driver, "401")
    assert text(driver, "card-steps") == "" and text(driver, "op-state") == ""
    box = driver.find_element("id", "token")
    box.send_keys(TOKEN)
    box.submit()
    until(driver, lambda d: text(d, "op-state") == "running", "the console with the token")
    click(driver, "op-pause")
    until(driver, lambda d: text(d, "op-state") == "paused", "the pause")
    assert call(h, "GET", f"/v1/sessions/{sid}")["operator"]["paused"] is True
    type_into(driver, "note-text", "with the token", enter=True)
    until(driver, lambda d: ("1", "annotation", "with the token") in event_rows(d), "the note")
    # a token the server refuses: the action is not taken, the form comes back, data goes
    driver.execute_script("sessionStorage.setItem('apomdp.token', 'not-the-token')")
    # (clicked by script: the next poll may have hidden the panel already)
    driver.execute_script("document.getElementById('op-pause').click()")
    until(driver, lambda d: shown(d, "auth"), "the token form again")
    assert "refused" in text(driver, "auth-message")
    assert not shown(driver, "content") and rows(driver, "#events tbody tr") == []
    assert call(h, "GET", f"/v1/sessions/{sid}")["operator"]["paused"] is True
    h.close()
    assert_no_errors(driver, "401")
