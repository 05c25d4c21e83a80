"""The operator's console in a real browser: Debian's headless Chromium, driven by playwright (its driver only),
on the simulated graph with the console node, every node in its own process.

The exciter starts unconfigured, so the page arms it: everything is clicked as an operator clicks it. Short
release tests (3 s approach, 2 s hold, 20 s of response; 35 s for the leaking dashpot's) at 500 Hz on the
batched stream, at up to 6x real time. Screenshots are written to the test's output directory (printed;
``PANTOMON_CONSOLE_SCREENS`` names another). Under CI=true a missing browser fails.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager
from pathlib import Path
from typing import Any

import pytest

pytest.importorskip("rclpy")

from pantomon_core.rig.shaker import SAFE_COMMAND
from pantomon_ros.graph.client import RigClient
from pantomon_ros.graph.dds import graph_env
from pantomon_ros.graph.processes import Rig, RigConfig

RunningRig = Callable[..., AbstractContextManager[tuple[Rig, RigClient]]]  # the fixture of tests/ros/conftest.py

pytestmark = pytest.mark.ros

NODES = ("plant_sim", "exciter", "phase_space", "health_judge")
UNIT = "PX-CONSOLE-1"
TEST_S = 120.0
LEAK_TEST_S = 35.0
"""The 90 % leak's response dies out into the noise in about 30 s: its test records 35 s."""
SAFE_MODE = SAFE_COMMAND.as_array()[0]
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update"]


def _unavailable(why: str) -> None:
    message = f"no browser for the console's tests: {why} (tools/setup.sh installs Debian's chromium)"
    if os.environ.get("CI"):
        pytest.fail(message)
    pytest.skip(message)


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    executable = shutil.which("chromium") or shutil.which("chromium-browser")
    if executable is None:
        _unavailable("chromium is not installed")
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        _unavailable("playwright is not installed (the test extra)")
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=executable, args=CHROMIUM_ARGS)
        try:
            yield b
        finally:
            b.close()


@pytest.fixture(scope="module")
def screens(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Where the screenshots go: the test's output, or ``PANTOMON_CONSOLE_SCREENS`` (e.g. to renew the docs')."""
    chosen = os.environ.get("PANTOMON_CONSOLE_SCREENS")
    out = Path(chosen) if chosen else tmp_path_factory.mktemp("console_screens")
    out.mkdir(parents=True, exist_ok=True)
    print(f"console screenshots in {out}")
    return out


def _page_url(client: RigClient) -> str:
    url: str = client.wait_for(lambda: client.newest_values("console: page").get("url"), 30.0,
                               "the console's address on /diagnostics")
    return url


@pytest.fixture(scope="module")
def rig(tmp_path_factory: pytest.TempPathFactory, running_rig: RunningRig) -> Iterator[tuple[Rig, RigClient, str]]:
    tmp = tmp_path_factory.mktemp("console")
    fleet = tmp / "fleet.db"
    config = RigConfig(rate_hz=500.0, time_scale=6.0, stream="batch", approach_s=3.0, hold_s=2.0, duration_s=20.0,
                       fleet_db=str(fleet), arm_exciter=False)
    with running_rig(config, tmp) as (r, client):
        r.start("console", port=0, nodes=list(NODES))
        yield r, client, _page_url(client)


OPEN: list[Any] = []


@pytest.fixture(autouse=True)
def _close_pages() -> Iterator[None]:
    """Every page a test opened is closed after it, whatever happened (a page left open is one more client)."""
    yield
    while OPEN:
        page = OPEN.pop()
        if not page.is_closed():
            page.close()


def _open(browser: Any, url: str) -> Any:
    page = browser.new_page(viewport={"width": 1400, "height": 1050})
    OPEN.append(page)
    page.errors = []  # type: ignore[attr-defined]
    page.on("pageerror", lambda exc: page.errors.append(str(exc)))
    page.goto(url)
    page.wait_for_function("() => window.pantomonConsole && window.pantomonConsole.frames > 0", timeout=30_000)
    return page


def _until(client: RigClient | None, page: Any, js: str, what: str, timeout_s: float = TEST_S) -> Any:
    """Poll ``js`` in the page (spinning the rig's client meanwhile) until it is truthy; its value."""
    deadline = time.monotonic() + timeout_s
    while True:
        value = page.evaluate(js)
        if value:
            return value
        assert time.monotonic() < deadline, f"timed out after {timeout_s:g} s waiting for {what} in the page"
        if client is not None:
            client.spin_for(0.1)
        else:
            page.wait_for_timeout(100)


def _click(page: Any, selector: str, client: RigClient) -> str:
    """Click a button and wait for the answer the page shows."""
    page.evaluate("() => { document.getElementById('answer').textContent = ''; }")
    page.click(selector)
    return str(_until(client, page, "() => { const a = document.getElementById('answer'); "
                      "return a.textContent.includes(':') && !a.textContent.endsWith('…') && a.textContent; }",
                      f"the answer to {selector}", 30.0))


def _start(page: Any, client: RigClient, timeout_s: float = 60.0) -> str:
    """Click start, again while the exciter says the pantograph is not at rest yet (a test aborted a moment ago
    leaves it ringing), as an operator would; its answer."""
    deadline = time.monotonic() + timeout_s
    while "not at rest" in (answer := _click(page, "#start", client)) and time.monotonic() < deadline:
        page.wait_for_timeout(500)
    return answer


def _text(page: Any, selector: str) -> str:
    return str(page.inner_text(selector))


def _points(page: Any, canvas: str) -> dict[str, int]:
    series = page.eval_on_selector(canvas, "e => e.dataset.series || '[]'")
    return dict(json.loads(series))


def _last_action(page: Any) -> str:
    return str(page.evaluate("() => (window.pantomonConsole.status.last_action || {}).action"))


def _test_id(answer: str) -> str:
    found = re.search(r"started test (\S+)", answer)
    assert found, answer
    return found.group(1)


def test_the_page_with_no_graph_says_what_is_missing(browser: Any, screens: Path, tmp_path: Path) -> None:
    r = Rig(RigConfig(stream="batch"), log_dir=tmp_path / "logs")
    client: RigClient | None = None
    try:
        r.start("console", port=0)
        client = RigClient(r.domain_id, use_sim_time=False, keep_commands=False)
        page = _open(browser, _page_url(client))
        missing = _until(None, page, "() => !document.getElementById('missing').hidden && "
                         "document.getElementById('missing-list').innerText", "what is missing")
        assert "the exciter (/exciter): not heard" in missing and "is the rig's graph running" in missing
        assert "no data on /pantograph/accel/frame" in missing and "no data on /pantograph/accel/head" in missing
        assert "health_judge: no diagnostics heard" in missing and "phase_space: no diagnostics heard" in missing
        assert _text(page, "#exciter-state") == "not heard"
        diag = page.eval_on_selector_all("#diag tr", "rows => rows.map(r => [r.dataset.node, "
                                         "r.querySelector('.badge').textContent])")
        assert ["health_judge", "STALE"] in diag and ["exciter", "STALE"] in diag
        # an action with no exciter to take it: the page says so, and nothing breaks
        answer = _start(page, client)
        assert "not available" in answer and "/exciter/start" in answer
        page.screenshot(path=str(screens / "no_graph.png"), full_page=True)
        assert page.errors == []
        page.close()
    finally:
        if client is not None:
            client.close()
        r.close()


def test_the_node_refuses_an_address_or_port_it_must_not_or_cannot_serve(tmp_path: Path) -> None:
    """One line on stderr and exit code 2, never a traceback: a port in use, another computer's address without
    allow_remote, remote access with a bad token file."""
    env = graph_env(1 + (os.getpid() * 11) % 200)
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        (tmp_path / "token").write_text("short\n")
        for args, said in ((["-p", f"port:={port}"], f"cannot serve the page on 127.0.0.1:{port}"),
                           (["-p", "address:=0.0.0.0"], "not a loopback address"),
                           (["-p", "address:=0.0.0.0", "-p", "allow_remote:=true", "-p",
                             f"token_file:={tmp_path / 'token'}"], "at least 16 characters")):
            run = subprocess.run([sys.executable, "-m", "pantomon_ros.console", "--ros-args", *args], env=env,
                                 capture_output=True, text=True, timeout=60)
            assert run.returncode == 2, run.stdout + run.stderr
            lines = [line for line in run.stderr.splitlines() if line.strip()]
            assert len(lines) == 1 and lines[0].startswith("console: error: ") and said in lines[0], run.stderr


def test_an_operator_arms_the_exciter_and_runs_a_healthy_test_by_clicking(rig: tuple[Rig, RigClient, str],
                                                                          browser: Any, screens: Path) -> None:
    _r, client, url = rig
    page = _open(browser, url)
    _until(client, page, "() => document.getElementById('exciter-state').textContent === 'unconfigured'",
           "the exciter's state")
    assert _text(page, "#armed") == "not armed"
    # the plan comes from the exciter's parameters, read once the console has found the exciter's services
    _until(client, page, "() => document.getElementById('plan').textContent.includes("
           "'release, preload 20 mm, approach 3 s, hold 2 s, 20 s recorded')", "the planned test")
    # the rules stay in the exciter: a start refused while not armed says so, with the exciter's words
    assert "refused: the exciter is unconfigured" in _start(page, client)
    page.fill("#unit-input", UNIT)
    assert f"unit id set to {UNIT}" in _click(page, "#set-unit", client)
    _until(client, page, f"() => document.getElementById('unit').textContent === '{UNIT}'", "the unit id")
    assert "configure: done" in _click(page, "[data-action=configure]", client)
    _until(client, page, "() => document.getElementById('exciter-state').textContent === 'inactive'", "inactive")
    answer = _start(page, client)
    assert "refused: the exciter is inactive (not armed)" in answer
    assert "refused" in page.get_attribute("#answer", "class")
    assert "activate: done" in _click(page, "[data-action=activate]", client)
    _until(client, page, "() => document.getElementById('armed').textContent === 'ARMED'", "armed")
    test_id = _test_id(_start(page, client))
    # during the test: the traces and the live phase plots grow, the healthy model's curve beside them
    _until(client, page, "() => document.getElementById('test-stage').textContent === 'response'", "the release")
    _until(client, page, "() => JSON.parse(document.getElementById('phase-frame').dataset.series || '[]')"
           ".some(([n, k]) => n === 'live' && k > 60)", "the live phase plot")
    page.screenshot(path=str(screens / "during_test.png"), full_page=True)
    grown = "() => window.pantomonConsole.curves.phase_head.cols[0].length"
    before = page.evaluate(grown)
    client.spin_for(0.3)
    assert page.evaluate(grown) > before > 0
    assert _points(page, "#phase-head")["model"] > 50 and _points(page, "#trace-frame")["measured"] > 50
    assert _points(page, "#trace-head")["model"] > 50
    # the verdict: early, then firm during the test, then final
    _until(client, page, "() => { const v = document.getElementById('verdict'); "
           "return v.dataset.stage === 'final' && v.dataset.verdict; }", "the final verdict")
    verdict = client.wait_verdict(test_id, 30.0)
    assert verdict["verdict"] == "HEALTHY" and _text(page, "#verdict") == "HEALTHY"
    assert _text(page, "#fault") == "no fault" and verdict["reason"] in _text(page, "#reason")
    shown = page.evaluate("() => window.pantomonConsole.verdictShown")
    assert shown[f"{test_id}/firm"]["verdict"] == "HEALTHY"
    assert shown[f"{test_id}/firm"]["at"] <= shown[f"{test_id}/final"]["at"]
    # the phase plots: the phase-space node's trajectories and reference points at the end
    for dof in ("frame", "head"):
        drawn = _until(client, page, f"() => {{ const s = JSON.parse(document.getElementById('phase-{dof}')"
                       ".dataset.series || '[]'); return s.some(([n, k]) => n === 'refs' && k > 0) && s; }",
                       "the reference points")
        assert dict(drawn)["final"] > 100 and dict(drawn)["refs"] >= 6
    # the history of the unit from the fleet store: this test, its parameters inside the healthy band
    rows = _until(client, page, "() => { const r = [...document.querySelectorAll('#history tbody tr:not(.band)')];"
                  " return r.length && r.map(x => [...x.cells].map(c => [c.textContent, c.className])); }",
                  "the unit's history")
    assert rows[0][1][0] == test_id and rows[0][2][0] == "HEALTHY"
    assert [c[1] for c in rows[0][5:9]] == ["num in"] * 4
    page.wait_for_timeout(300)
    page.screenshot(path=str(screens / "healthy.png"), full_page=True)
    assert page.errors == []
    page.close()


def test_a_dashpot_leak_shows_faulty_with_its_severity(rig: tuple[Rig, RigClient, str], browser: Any,
                                                       screens: Path) -> None:
    _, client, url = rig
    page = _open(browser, url)
    _until(client, page, "() => document.getElementById('armed').textContent === 'ARMED'", "armed")
    # the leaking dashpot's response takes longer to die out: a longer test, loaded at the next configure
    assert "deactivate: done" in _click(page, "[data-action=deactivate]", client)
    assert "cleanup: done" in _click(page, "[data-action=cleanup]", client)
    client.set_parameter("exciter", "duration_s", LEAK_TEST_S)  # ros2 param set, while not armed
    _until(client, page, f"() => document.getElementById('plan').textContent.includes('{LEAK_TEST_S:g} s recorded')",
           "the planned test from the exciter's parameter events")
    assert "configure: done" in _click(page, "[data-action=configure]", client)
    assert "activate: done" in _click(page, "[data-action=activate]", client)
    client.set_faults(["dashpot_leak=0.9"])
    try:
        test_id = _test_id(_start(page, client))
        _until(client, page, "() => { const v = document.getElementById('verdict'); "
               "return v.dataset.stage === 'final' && v.dataset.verdict; }", "the final verdict")
    finally:
        client.set_faults([])
    verdict = client.wait_verdict(test_id, 30.0)
    assert verdict["verdict"] == "FAULTY" and _text(page, "#verdict") == "FAULTY"
    fault = verdict["fault"]
    shown = _text(page, "#fault")
    assert shown.startswith("dashpot_leak ") and fault["type"] == "dashpot_leak"
    severity = re.search(r"([\d.]+) % ± ([\d.]+) %", shown)
    assert severity, shown
    assert float(severity.group(1)) == pytest.approx(100 * fault["severity"], abs=0.05)
    assert float(severity.group(2)) == pytest.approx(100 * fault["uncertainty"], abs=0.05)
    assert 80.0 < float(severity.group(1)) < 100.0
    assert "firm during the test: FAULTY" in _text(page, "#decided")
    # the unit's history: the leak's damping far outside the healthy band
    rows = _until(client, page, "() => { const r = [...document.querySelectorAll('#history tbody tr:not(.band)')];"
                  " return r.length >= 2 && r.map(x => [...x.cells].map(c => [c.textContent, c.className])); }",
                  "the unit's history")
    newest = rows[0]
    assert newest[1][0] == test_id and newest[2][0] == "FAULTY" and newest[3][0] == "dashpot_leak"
    assert newest[5][1] == "num out"  # c_p
    _until(client, page, "() => JSON.parse(document.getElementById('phase-frame').dataset.series || '[]')"
           ".some(([n, k]) => n === 'refs' && k > 0)", "the reference points")
    page.wait_for_timeout(300)
    page.screenshot(path=str(screens / "faulty.png"), full_page=True)
    assert page.errors == []
    page.close()


def test_abort_stops_a_test_even_while_the_page_waits_for_another_answer(rig: tuple[Rig, RigClient, str],
                                                                          browser: Any) -> None:
    _, client, url = rig
    page = _open(browser, url)
    _until(client, page, "() => document.getElementById('armed').textContent === 'ARMED'", "armed")
    # a long test, so that it surely runs when the abort comes, however slow the machine
    assert client.lifecycle("deactivate") and client.lifecycle("cleanup")
    client.set_parameter("exciter", "duration_s", 600.0)
    assert client.lifecycle("configure") and client.lifecycle("activate")
    test_id = _test_id(_start(page, client))
    _until(client, page, "() => ['hold', 'response'].includes(document.getElementById('test-stage').textContent)",
           "the test under way")
    # the page busy: an answer it waits for (held back here), every button but the abort disabled meanwhile
    held: list[Any] = []
    page.route("**/api/action", lambda route: held.append(route) if "abort" not in (route.request.post_data or "")
               else route.continue_())
    page.fill("#unit-input", "PX-OTHER")
    page.click("#set-unit")
    _until(client, page, "() => document.getElementById('start').disabled", "the page busy")
    assert page.is_enabled("#abort") and held
    since = time.monotonic()
    page.click("#abort")
    _until(client, page, "() => document.getElementById('answer').textContent.startsWith('abort: aborted test')",
           "the abort's answer", 30.0)
    client.wait_for(lambda: "abort" in client.events_of(test_id), 10.0, "the abort event")
    client.wait_for(lambda: any(at >= since and data[0] == SAFE_MODE for at, data, _ in client.commands), 10.0,
                    "the safe command")
    _until(client, page, "() => document.getElementById('test-stage').textContent.startsWith('aborted')",
           "the aborted test")
    event = next(e for e in client.events if e["test_id"] == test_id and e["event"] == "abort")
    assert event["reason"] == "abort requested"
    for route in held:
        route.abort()
    _until(client, page, "() => !document.getElementById('start').disabled", "the page free again", 30.0)
    verdict = client.wait_verdict(test_id, 60.0)
    assert verdict["verdict"] == "UNKNOWN" and "aborted" in verdict["reason"]
    assert client.lifecycle("deactivate") and client.lifecycle("cleanup")  # the next test: the short one again
    client.set_parameter("exciter", "duration_s", 20.0)
    assert client.lifecycle("configure") and client.lifecycle("activate")
    _until(client, page, "() => document.getElementById('verdict').dataset.verdict === 'UNKNOWN'",
           "UNKNOWN in the page")
    assert "why: " in _text(page, "#reason") and "aborted" in _text(page, "#reason")
    assert page.errors == []
    page.close()


def test_two_browsers_at_once_and_one_closed_mid_test(rig: tuple[Rig, RigClient, str], browser: Any) -> None:
    r, client, url = rig
    first, second = _open(browser, url), _open(browser, url)
    _until(client, first, "() => window.pantomonConsole.status.console.clients === 2", "two pages")
    first.fill("#unit-input", UNIT)
    _click(first, "#set-unit", client)
    _until(client, second, f"() => (window.pantomonConsole.status.last_action || {{}}).action === "
           f"'set_unit_id {UNIT}'", "the other page's action")
    assert _last_action(first) == _last_action(second) == f"set_unit_id {UNIT}"
    health0 = client.graph_health()
    test_id = _test_id(_start(first, client))
    _until(client, second, "() => document.getElementById('test-stage').textContent === 'response'", "the release")
    second.close()  # a browser gone in the middle of the test
    _until(client, first, "() => { const v = document.getElementById('verdict'); "
           "return v.dataset.stage === 'final' && v.dataset.verdict; }", "the final verdict")
    verdict = client.wait_verdict(test_id, 30.0)
    assert _text(first, "#verdict") == verdict["verdict"] == "HEALTHY", (verdict["fault"], verdict["reason"])
    assert first.evaluate("() => window.pantomonConsole.status.console.clients") == 1
    assert r.dead() == []
    health = client.graph_health()
    for node in ("exciter", "phase_space", "health_judge"):
        assert health[f"{node}_lost"] == health0[f"{node}_lost"], health
    assert first.errors == []
    first.close()
