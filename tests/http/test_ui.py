"""The live dashboard in a real headless Chromium (selenium) against real server processes.

Needs Debian's ``chromium`` and ``chromium-driver`` (``/usr/bin/chromium``,
``/usr/bin/chromedriver``) and the ``selenium`` package; without them these tests are skipped
(loudly), unless ``APOMDP_REQUIRE_BROWSER=1`` (as in ``.ci/run``), which makes them fail.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from apomdp.client import Client
from tests.conftest import ServerProcess, start_server

CHROMIUM = "/usr/bin/chromium"
CHROMEDRIVER = "/usr/bin/chromedriver"
TOKEN = "ui-br0wser-token"
#: Chromium's flags: headless, and none of its own traffic (updates, sync, QUIC probes).
FLAGS = (
    "--headless=new",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--window-size=1280,1000",
)
WAIT = 15.0


def _missing() -> str | None:
    """Why the browser cannot run here, or ``None``."""
    try:
        import selenium  # noqa: F401
    except ImportError:
        return "the selenium package is not installed (pip install -e '.[test]')"
    for path in (CHROMIUM, CHROMEDRIVER):
        if not os.access(path, os.X_OK):
            return f"{path} is missing (apt-get install chromium chromium-driver)"
    return None


@pytest.fixture(scope="module")
def driver() -> Iterator[Any]:
    why = _missing()
    if why is not None:
        message = f"BROWSER TESTS SKIPPED: {why}"
        if os.environ.get("APOMDP_REQUIRE_BROWSER") == "1":
            pytest.fail(f"{message} (APOMDP_REQUIRE_BROWSER=1)")
        pytest.skip(message)
    from selenium import webdriver
    from selenium.webdriver.chrome.options import Options
    from selenium.webdriver.chrome.service import Service

    profile = tempfile.mkdtemp(prefix="apomdp-chromium-")
    options = Options()
    options.binary_location = CHROMIUM
    for flag in (*FLAGS, f"--user-data-dir={profile}"):
        options.add_argument(flag)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    d = webdriver.Chrome(service=Service(executable_path=CHROMEDRIVER), options=options)
    try:
        yield d
    finally:
        d.quit()
        shutil.rmtree(profile, ignore_errors=True)


def _server(tmp: Path, token: str | None) -> Iterator[ServerProcess]:
    srv = start_server(tmp / "s.db", token)
    try:
        yield srv
    finally:
        if srv.proc.poll() is None:
            srv.proc.kill()
            srv.proc.wait(10)


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[ServerProcess]:
    yield from _server(tmp_path_factory.mktemp("ui"), None)


@pytest.fixture(scope="module")
def token_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[ServerProcess]:
    yield from _server(tmp_path_factory.mktemp("ui-token"), TOKEN)


def wait_for(d: Any, what: Callable[[Any], Any], why: str) -> Any:
    """``what(d)`` once it is truthy (polled), failing with the page's state otherwise."""
    from selenium.common.exceptions import TimeoutException
    from selenium.webdriver.support.ui import WebDriverWait

    try:
        return WebDriverWait(d, WAIT, poll_frequency=0.1).until(what)
    except TimeoutException:
        status = d.find_element("id", "status").text
        logs = d.get_log("browser")
        raise AssertionError(
            f"timed out waiting for {why}; status {status!r}; log {logs}"
        ) from None


def text(d: Any, element_id: str) -> str:
    return str(d.find_element("id", element_id).text)


def rows(d: Any, selector: str) -> list[Any]:
    return list(d.find_elements("css selector", selector))


def assert_no_errors(d: Any) -> None:
    severe = [e for e in d.get_log("browser") if e["level"] == "SEVERE"]
    assert not severe, severe


# ------------------------------------------------------------------ open server
def test_the_sessions_page_lists_every_session(driver, server):
    with Client(server.url) as c:
        a = c.create_session(scenario="real", replan="sync", seed=1)
        b = c.create_session(scenario="reduced", replan="sync", seed=1)
        c.step(a, [1, 2, 2])
        last = c.step(a, [3, 1, 1])
        info = c.get(a)
    driver.get(server.url + "/ui")

    def both(d: Any) -> bool:
        shown = {r.get_attribute("data-session") for r in rows(d, "#sessions tbody tr")}
        return {a, b} <= shown

    wait_for(driver, both, "both sessions listed")
    row = driver.find_element("css selector", f'#sessions tr[data-session="{a}"]')
    cells = [td.text for td in row.find_elements("css selector", "td")]
    assert cells == [
        a,
        "—",  # study, participant, condition: not in a study
        "—",
        "—",
        "running",
        "real",
        "isvr",
        "2",
        str(info["policy_version"]),
        last.action_name,
        f"{info['mean_entropy']:.3f}",
        f"{100 * info['top_value_share']:.1f} %",  # ties counted (not the paper's t_3)
    ]
    other = driver.find_element("css selector", f'#sessions tr[data-session="{b}"]')
    assert [td.text for td in other.find_elements("css selector", "td")][4:10] == [
        "pending", "reduced", "isvr", "0", "1", "—"
    ]  # fmt: skip
    assert not driver.find_element("id", "auth").is_displayed()
    link = row.find_element("css selector", "a")
    assert link.get_attribute("href") == f"{server.url}/ui/sessions/{a}"
    link.click()
    wait_for(driver, lambda d: text(d, "card-steps") == "2", "the session page")
    assert text(driver, "session-id") == a
    assert_no_errors(driver)


def test_the_session_page_shows_each_new_step(driver, server):
    with Client(server.url) as c:
        sid = c.create_session(scenario="real", replan="sync", seed=2)
        actions = c.get(sid)["actions"]
        driver.get(f"{server.url}/ui/sessions/{sid}")
        wait_for(driver, lambda d: text(d, "card-steps") == "0", "the empty session")
        assert text(driver, "card-action") == "—"
        first = c.step(sid, [1, 2, 2])
        wait_for(driver, lambda d: text(d, "card-steps") == "1", "step 1 on the page")
        assert text(driver, "card-action") == first.action_name
        recent = rows(driver, "#recent tbody tr")
        assert len(recent) == 1 and recent[0].get_attribute("data-step") == "1"
        cells = [td.text for td in recent[0].find_elements("css selector", "td")]
        assert cells[0] == "1" and cells[3] == first.action_name
        assert cells[2] == "satisfaction=1, volume=2, distance=2"
        assert cells[5] == "10"  # V(s) = 10 * satisfaction
        second = c.step(sid, [3, 1, 1])
        wait_for(driver, lambda d: text(d, "card-steps") == "2", "step 2 on the page")
        assert text(driver, "card-action") == second.action_name
        assert text(driver, "card-policy") == str(second.policy_version)
        assert text(driver, "card-entropy") == f"{second.mean_entropy:.3f}"
        assert text(driver, "card-value") == "40"  # cumulative: 10 + 30
        newest = rows(driver, "#recent tbody tr")[0]
        assert newest.get_attribute("data-step") == "2"
        assert newest.find_elements("css selector", "td")[3].text == second.action_name
    # the charts: a lane per variable, a row per action, both curves
    lanes = [t.text for t in driver.find_elements("css selector", "#chart-state .lane-title")]
    assert lanes == ["satisfaction", "volume", "distance"]
    chart_text = driver.find_element("id", "chart-actions").text
    assert all(name in chart_text for name in actions)
    for chart in ("chart-entropy", "chart-value"):
        path = driver.find_element("css selector", f"#{chart} path.series")
        assert path.get_attribute("d").count("L") == 1, chart  # two points
    # the model: one option per action, and a heatmap
    options = driver.find_elements("css selector", "#model-action option")
    assert [o.text for o in options] == actions
    wait_for(driver, lambda d: rows(d, "#model-view canvas"), "the model heatmap")
    assert "1 transitions learned" in text(driver, "model-info")
    assert_no_errors(driver)


def test_level_labels_are_shown(driver, server):
    scenario = {
        "name": "labelled",
        "variables": {"satisfaction": 3, "distance": ["near", "ok", "far"]},
        "actions": ["greet", "approach", "retreat"],
        "values": "satisfaction",
    }
    with Client(server.url) as c:
        try:
            sid = c.create_session(scenario=scenario, replan="sync", seed=3)
        except Exception as e:  # pragma: no cover - a version without labels in scenarios
            pytest.skip(f"this version's scenarios cannot name levels: {e}")
        reply = c.step(sid, {"satisfaction": 2, "distance": "far"})
    driver.get(f"{server.url}/ui/sessions/{sid}")
    wait_for(driver, lambda d: text(d, "card-steps") == "1", "the labelled session")
    newest = rows(driver, "#recent tbody tr")[0]
    cells = [td.text for td in newest.find_elements("css selector", "td")]
    assert cells[2] == "satisfaction=2, distance=far" and cells[3] == reply.action_name
    ticks = driver.find_element("id", "chart-state").text.split()
    assert {"near", "ok", "far", "1", "2", "3"} <= set(ticks)
    assert "distance (near, ok, far)" in text(driver, "meta")


def test_an_unknown_session_says_so(driver, server):
    driver.get(f"{server.url}/ui/sessions/no-such-session")
    wait_for(driver, lambda d: d.find_element("id", "missing").is_displayed(), "the 404 note")
    assert text(driver, "missing-message") == "session: no session 'no-such-session'"
    assert not driver.find_element("id", "content").is_displayed()


# ------------------------------------------------------------------ with a token
def test_without_the_token_no_data_is_shown(driver, token_server):
    with Client(token_server.url, token=TOKEN) as c:
        sid = c.create_session(scenario="real", replan="sync", seed=4)
        reply = c.step(sid, [2, 2, 2])
    driver.get(token_server.url + "/ui")
    wait_for(driver, lambda d: d.find_element("id", "auth").is_displayed(), "the token form")
    assert not driver.find_element("id", "content").is_displayed()
    assert sid not in driver.page_source and rows(driver, "#sessions tbody tr") == []
    # a wrong token: refused, still nothing shown
    box = driver.find_element("id", "token")
    box.send_keys("not-the-token")
    box.submit()
    wait_for(driver, lambda d: "refused" in text(d, "auth-message"), "the refusal")
    assert sid not in driver.page_source
    assert driver.execute_script("return sessionStorage.getItem('apomdp.token')") is None
    # the right one: the data, and the token kept for this tab only
    box = driver.find_element("id", "token")
    box.send_keys(TOKEN)
    box.submit()
    wait_for(
        driver,
        lambda d: [r.get_attribute("data-session") for r in rows(d, "#sessions tbody tr")] == [sid],
        "the session listed",
    )
    assert driver.execute_script("return sessionStorage.getItem('apomdp.token')") == TOKEN
    # the session page uses the kept token without asking again
    driver.get(f"{token_server.url}/ui/sessions/{sid}")
    wait_for(driver, lambda d: text(d, "card-steps") == "1", "the session's data")
    assert text(driver, "card-action") == reply.action_name
    assert not driver.find_element("id", "auth").is_displayed()
    # forgetting it wipes the data
    driver.find_element("id", "forget").click()
    wait_for(driver, lambda d: d.find_element("id", "auth").is_displayed(), "the token form")
    assert not driver.find_element("id", "content").is_displayed()
    assert text(driver, "card-steps") == "" and rows(driver, "#recent tbody tr") == []
    assert driver.execute_script("return sessionStorage.getItem('apomdp.token')") is None


def test_a_session_page_opened_without_the_token_shows_nothing(driver, token_server):
    with Client(token_server.url, token=TOKEN) as c:
        sid = c.create_session(scenario="real", replan="sync", seed=5)
        c.step(sid, [1, 1, 1])
    driver.execute_script("sessionStorage.clear()")
    driver.get(f"{token_server.url}/ui/sessions/{sid}")
    wait_for(driver, lambda d: d.find_element("id", "auth").is_displayed(), "the token form")
    assert not driver.find_element("id", "content").is_displayed()
    assert text(driver, "card-steps") == "" and rows(driver, "#recent tbody tr") == []
    assert rows(driver, "#model-action option") == []
