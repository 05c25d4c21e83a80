"""The console's web server (ROS-free): the page's files, who may use it (loopback only unless allowed, the
token, Host and Origin checks, the action header), the stream of frames to several pages, and a page that stops
reading: its frames dropped and counted while the others get every frame."""

from __future__ import annotations

import http.client
import itertools
import json
import socket
import time
from collections.abc import Iterator
from concurrent.futures import Future
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from pantomon_core.console import server as server_module
from pantomon_core.console.protocol import Action, ActionResult
from pantomon_core.console.reader import PageReader
from pantomon_core.console.server import ConsoleServer, load_token
from pantomon_core.console.state import ConsoleState
from pantomon_core.errors import ConsoleError

TOKEN = "a-token-of-thirty-two-characters"


class Rig:
    """What the node would do with an action: answered at once, as the exciter answers a start while inactive."""

    def __init__(self) -> None:
        self.asked: list[Action] = []

    def act(self, action: Action) -> Future[ActionResult]:
        self.asked.append(action)
        f: Future[ActionResult] = Future()
        f.set_result(ActionResult(action.name == "abort", "refused: the exciter is inactive (not armed)"
                                  if action.name == "start" else f"{action.name}: done"))
        return f


@pytest.fixture
def served() -> Iterator[tuple[ConsoleServer, Rig]]:
    rig = Rig()
    srv = ConsoleServer(ConsoleState(), rig.act, "127.0.0.1", 0, frame_rate_hz=50.0)
    srv.start()
    try:
        yield srv, rig
    finally:
        srv.close()


def _get(srv: ConsoleServer, path: str, headers: dict[str, str] | None = None) -> tuple[int, dict[str, str], bytes]:
    conn = http.client.HTTPConnection("127.0.0.1", srv.port, timeout=10)
    conn.request("GET", path, headers=headers or {})
    r = conn.getresponse()
    out = r.status, {k.lower(): v for k, v in r.getheaders()}, r.read()
    conn.close()
    return out


def _post(srv: ConsoleServer, body: Any, headers: dict[str, str] | None = None) -> tuple[int, dict[str, Any]]:
    conn = http.client.HTTPConnection("127.0.0.1", srv.port, timeout=10)
    data = body if isinstance(body, bytes) else json.dumps(body).encode()
    conn.request("POST", "/api/action", body=data, headers={"Content-Type": "application/json",
                                                            **({"X-Pantomon-Console": "1"} if headers is None
                                                               else headers)})
    r = conn.getresponse()
    raw = r.read()
    conn.close()
    return r.status, json.loads(raw) if raw.startswith(b"{") else {"text": raw.decode()}


def _stream(srv: ConsoleServer) -> PageReader:
    return PageReader(srv.url, keep=True)


def _wait(reader: PageReader, count: int, timeout_s: float = 20.0) -> None:
    deadline = time.monotonic() + timeout_s
    while len(reader.frames) < count:
        assert time.monotonic() < deadline, f"{len(reader.frames)} frames of {count}"
        time.sleep(0.01)


def test_the_page_and_its_files_come_from_the_package_with_a_strict_policy(served: tuple[ConsoleServer, Rig]
                                                                           ) -> None:
    srv, _ = served
    code, headers, body = _get(srv, "/")
    assert code == 200 and headers["content-type"].startswith("text/html")
    page = body.decode()
    assert "<title>pantomon console</title>" in page and "http" not in page.replace('"/static/', "")
    assert "default-src 'self'" in headers["content-security-policy"]
    for name, kind in (("console.js", "text/javascript"), ("console.css", "text/css"), ("favicon.svg", "image/svg")):
        code, headers, body = _get(srv, f"/static/{name}")
        assert code == 200 and headers["content-type"].startswith(kind) and body
        if name != "favicon.svg":  # (whose namespace is a name, not a fetch)
            assert b"http://" not in body and b"https://" not in body  # nothing fetched from elsewhere
    assert _get(srv, "/static/../server.py")[0] == 404
    assert _get(srv, "/static/nothing.js")[0] == 404
    health = json.loads(_get(srv, "/api/health")[2])
    assert health["ok"] is True and health["url"] == srv.url


def test_a_request_naming_another_host_is_refused(served: tuple[ConsoleServer, Rig]) -> None:
    srv, _ = served
    code, _, body = _get(srv, "/", {"Host": f"attacker.example:{srv.port}"})
    assert code == 403 and b"Host" in body
    assert _get(srv, "/", {"Host": f"localhost:{srv.port}"})[0] == 200


def test_actions_need_the_pages_header_its_origin_and_a_known_action(served: tuple[ConsoleServer, Rig]) -> None:
    srv, rig = served
    assert _post(srv, {"action": "start"}, headers={})[0] == 403  # a cross-site form cannot send the header
    code, _ = _post(srv, {"action": "start"}, headers={"X-Pantomon-Console": "1", "Origin": "http://evil.example"})
    assert code == 403
    assert rig.asked == []
    code, answer = _post(srv, b"{not json")
    assert code == 400 and "not JSON" in answer["message"]
    code, answer = _post(srv, {"action": "launch_missiles"})
    assert code == 400 and "unknown action" in answer["message"]
    code, answer = _post(srv, {"action": "set_unit_id", "unit_id": "no spaces"})
    assert code == 400 and "expected 1 to 64" in answer["message"]
    # the rig's answer comes back, and every page's status says it
    code, answer = _post(srv, {"action": "start"},
                         headers={"X-Pantomon-Console": "1", "Origin": f"http://127.0.0.1:{srv.port}"})
    assert code == 200 and answer == {"ok": False, "message": "refused: the exciter is inactive (not armed)"}
    assert _post(srv, {"action": "set_unit_id", "unit_id": " PX-7 "})[1]["ok"] is False
    assert [a for a in rig.asked] == [Action("start"), Action("set_unit_id", "PX-7")]
    last = srv.state.status()["last_action"]
    assert last["action"] == "set_unit_id PX-7" and last["message"] == "set_unit_id: done"


def test_an_action_the_rig_does_not_answer_times_out_with_the_reason() -> None:
    never: Future[ActionResult] = Future()
    srv = ConsoleServer(ConsoleState(), lambda _a: never, "127.0.0.1", 0, action_timeout_s=0.2)
    srv.start()
    try:
        code, answer = _post(srv, {"action": "configure"})
        assert code == 200 and answer["ok"] is False and "no answer within 0.2 s" in answer["message"]
    finally:
        srv.close()


def _applied(frames: list[dict[str, Any]], name: str) -> list[list[Any]]:
    """A curve as a page has it after applying ``frames`` (console.js's rule)."""
    rev, offset, cols = None, 0, []
    for f in frames:
        d = f["curves"].get(name)
        if d is None:
            continue
        if d["rev"] != rev:
            rev, offset, cols = d["rev"], d["offset"], [[] for _ in d["cols"]]
        if d["offset"] > offset:
            cols, offset = [c[d["offset"] - offset:] for c in cols], d["offset"]
        cols = [c[:max(0, d["from"] - offset)] + add for c, add in zip(cols, d["cols"], strict=True)]
    return cols


def test_two_pages_each_start_from_a_full_frame_and_end_with_the_same_curves(served: tuple[ConsoleServer, Rig]
                                                                             ) -> None:
    srv, _ = served
    a = _stream(srv)
    _wait(a, 3)
    b = _stream(srv)
    t = 100.0 + np.arange(200) / 1000.0
    srv.state.on_samples("frame", t, 9.81 + np.sin(t))
    _wait(b, 4)
    _wait(a, len(a.frames) + 2)
    for frames in (a.frames, b.frames):
        assert frames[0]["base"] is None and frames[0]["protocol"] == "pantomon/console/1"
        for before, after in itertools.pairwise(frames):
            assert after["base"] == before["seq"]  # each frame follows the last: none missed
    trace = srv.state.curves["trace_frame"]
    expected = [np.round(trace.column(n), d).tolist() for n, d in zip(trace.names, trace.decimals, strict=True)]
    assert _applied(a.frames, "trace_frame") == _applied(b.frames, "trace_frame") == expected
    assert srv.stats()["clients"] == 2
    a.close()
    b.close()


def test_a_page_that_stops_reading_loses_frames_and_no_other_page_waits_for_it(
        served: tuple[ConsoleServer, Rig], monkeypatch: pytest.MonkeyPatch) -> None:
    srv, _ = served
    monkeypatch.setattr(server_module, "SEND_BUFFER_BYTES", 8192)  # the slow page's socket full sooner
    slow = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    slow.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    slow.connect(("127.0.0.1", srv.port))
    slow.sendall(f"GET /api/stream HTTP/1.1\r\nHost: 127.0.0.1:{srv.port}\r\n\r\n".encode())  # and never reads
    fast = _stream(srv)
    rng = np.random.default_rng(0)
    t0 = 100.0
    srv.state.on_event({"schema": "pantomon/test_event/1", "test_id": "t", "event": "start", "stamp_s": t0})
    deadline = time.monotonic() + 30.0
    while srv.stats()["frames_dropped"] < 10:  # a growing trace fills the slow page's socket; then it misses ticks
        assert time.monotonic() < deadline, srv.stats()
        t = t0 + np.arange(2000) / 1000.0
        srv.state.on_samples("frame", t, 9.81 + rng.standard_normal(t.size))
        srv.state.on_samples("head", t, 9.81 + rng.standard_normal(t.size))
        t0 += 2.0
        time.sleep(0.02)
    count = len(fast.frames)
    _wait(fast, count + 10)  # the reading page goes on at its rate
    for before, after in itertools.pairwise(fast.frames):
        assert after["base"] == before["seq"], "the reading page missed a frame"
    stats = srv.stats()
    assert stats["clients"] == 2 and srv.state.status()["console"]["frames_dropped"] >= 10
    assert fast.missed() == 0 and len(fast.arrivals) == len(fast.frames)
    slow.close()
    fast.close()


def test_remote_pages_need_the_token(monkeypatch: pytest.MonkeyPatch) -> None:
    srv = ConsoleServer(ConsoleState(), Rig().act, "127.0.0.1", 0, allow_remote=True, token=TOKEN)
    srv.start()
    try:
        assert _get(srv, "/")[0] == 200  # this computer's own browser
        monkeypatch.setattr(server_module, "is_loopback", lambda _address: False)  # as if from another host
        code, _, body = _get(srv, "/")
        assert code == 401 and b"token" in body
        assert _get(srv, "/?token=wrong-token-of-many-characters")[0] == 401
        code, headers, _ = _get(srv, f"/?token={TOKEN}")
        assert code == 303 and headers["location"] == "/"
        cookie = headers["set-cookie"].split(";")[0]
        assert "HttpOnly" in headers["set-cookie"] and "SameSite=Strict" in headers["set-cookie"]
        assert _get(srv, "/", {"Cookie": cookie})[0] == 200
        assert _get(srv, "/api/health", {"Authorization": f"Bearer {TOKEN}"})[0] == 200
        assert _post(srv, {"action": "abort"}, {"X-Pantomon-Console": "1"})[0] == 401
    finally:
        srv.close()


def test_what_the_server_refuses_to_serve(tmp_path: Path) -> None:
    with pytest.raises(ConsoleError, match="not a loopback address"):
        ConsoleServer(ConsoleState(), Rig().act, "0.0.0.0", 0)
    with pytest.raises(ConsoleError, match="at least 16"):
        ConsoleServer(ConsoleState(), Rig().act, "0.0.0.0", 0, allow_remote=True, token="short")
    first = ConsoleServer(ConsoleState(), Rig().act, "127.0.0.1", 0)
    try:
        with pytest.raises(ConsoleError, match=f"cannot serve the page on 127.0.0.1:{first.port}"):
            ConsoleServer(ConsoleState(), Rig().act, "127.0.0.1", first.port)
    finally:
        first.close()
    (tmp_path / "token").write_text(f"{TOKEN}\n")
    assert load_token(tmp_path / "token") == TOKEN
    (tmp_path / "short").write_text("abc\n")
    with pytest.raises(ConsoleError, match="at least 16"):
        load_token(tmp_path / "short")
    with pytest.raises(ConsoleError, match="token file"):
        load_token(tmp_path / "missing")
