"""The console's web server, standard library only: the page and its files, a Server-Sent-Events stream of frames,
and the operator's actions; ROS-free (the node hands it a :class:`~pantomon_core.console.state.ConsoleState` and a
function that takes an action to the rig).

Threads, none of them the node's executor: ``serve_forever`` accepts connections and each request runs in a
thread of its own (``ThreadingHTTPServer``). A page's stream builds its frames in its own thread, on a grid of
``frame_rate_hz`` and at once when the state says something changed that the page shows at once (an event, a
verdict, an answer): each frame carries what that page has not had yet, so no frame ever waits in a queue. A page
that reads too slowly has its thread blocked on its own socket (at most ``SEND_BUFFER_BYTES`` waiting in the
kernel); the ticks it missed meanwhile are counted as dropped frames, and its next frame carries everything since
its last; a write that does not progress for ``SOCKET_TIMEOUT_S`` ends the stream. So a slow or vanished browser
costs the graph nothing, and no other page waits for it.

Who may use it: the server binds to a loopback address unless ``allow_remote``; requests from another host then
need the token (``?token=...`` once, kept in a cookie, or ``Authorization: Bearer ...``). Requests whose ``Host``
is not this server's (DNS rebinding) and actions without the :data:`~pantomon_core.console.protocol.ACTION_HEADER`
header or from another origin (a cross-site form) are refused.
"""

from __future__ import annotations

import contextlib
import hmac
import http.cookies
import ipaddress
import json
import secrets
import socket
import threading
import time
import urllib.parse
from collections.abc import Callable
from concurrent.futures import Future
from concurrent.futures import TimeoutError as FutureTimeout
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any

from pantomon_core.console.protocol import ACTION_HEADER, Action, ActionResult, parse_action
from pantomon_core.console.state import ConsoleState, FrameCursor
from pantomon_core.errors import ConsoleError

STATIC_DIR = Path(__file__).resolve().parent / "static"
"""The page's files, shipped in the package: nothing is fetched from anywhere else."""
CONTENT_TYPES = {".html": "text/html; charset=utf-8", ".js": "text/javascript; charset=utf-8",
                 ".css": "text/css; charset=utf-8", ".png": "image/png", ".svg": "image/svg+xml"}
SECURITY_HEADERS = {
    "Content-Security-Policy": "default-src 'self'; img-src 'self' data:; style-src 'self'; script-src 'self'; "
                               "connect-src 'self'; frame-ancestors 'none'; base-uri 'none'; form-action 'none'",
    "X-Content-Type-Options": "nosniff", "Referrer-Policy": "no-referrer", "Cache-Control": "no-store"}
COOKIE = "pantomon_console_token"
MIN_TOKEN_CHARS = 16
SEND_BUFFER_BYTES = 256 * 1024
"""The socket's send buffer of a stream: what waits in the kernel for a slow page is stale, so it is bounded too."""
SOCKET_TIMEOUT_S = 10.0
URGENT_GAP_S = 0.02
"""Frames sent at once for an urgent change are at least this far apart, s."""
ACTION_TIMEOUT_S = 15.0


def load_token(path: str | Path) -> str:
    """The access token in the file ``path`` (its first line).

    Raises:
        ConsoleError: unreadable, or shorter than :data:`MIN_TOKEN_CHARS`.
    """
    try:
        text = Path(path).read_text(encoding="utf-8").strip().splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise ConsoleError(f"token file {path}: {exc}") from exc
    token = text[0].strip() if text else ""
    if len(token) < MIN_TOKEN_CHARS:
        raise ConsoleError(f"token file {path}: the token must have at least {MIN_TOKEN_CHARS} characters")
    return token


def new_token() -> str:
    return secrets.token_urlsafe(24)


def is_loopback(address: str) -> bool:
    with contextlib.suppress(ValueError):
        return ipaddress.ip_address(address.strip("[]")).is_loopback
    return address == "localhost"


class _Stream:
    """One page's stream: frames sent, ticks it could not take (dropped), and since when it is writing."""

    def __init__(self, peer: str) -> None:
        self.peer = peer
        self.sent = 0
        self.dropped = 0
        self.writing_since: float | None = None

    def dropped_now(self, period_s: float) -> int:
        """Dropped so far, the ticks of a write still blocked counted."""
        since = self.writing_since
        return self.dropped + (int((time.monotonic() - since) / period_s) if since is not None else 0)


class ConsoleServer:
    """The page's server (see the module docstring). ``act(action)`` takes an action to the rig and returns a future
    of its answer; it must not block."""

    def __init__(self, state: ConsoleState, act: Callable[[Action], Future[ActionResult]],
                 address: str = "127.0.0.1", port: int = 8080, allow_remote: bool = False, token: str = "",
                 frame_rate_hz: float = 12.5, action_timeout_s: float = ACTION_TIMEOUT_S) -> None:
        if not is_loopback(address) and not allow_remote:
            raise ConsoleError(f"address {address} is not a loopback address: the page is served to this computer "
                               "only, unless allow_remote is set (with a token)")
        if allow_remote and len(token) < MIN_TOKEN_CHARS:
            raise ConsoleError(f"remote access needs a token of at least {MIN_TOKEN_CHARS} characters")
        self.state = state
        self.act = act
        self.address = address
        self.allow_remote = allow_remote
        self.token = token
        self.period_s = 1.0 / frame_rate_hz
        self.action_timeout_s = action_timeout_s
        self.streams: list[_Stream] = []
        self.streams_lock = threading.Lock()
        self.closed_sent = 0
        self.closed_dropped = 0
        self.stopping = threading.Event()
        self.files = {p.name: p for p in STATIC_DIR.iterdir() if p.suffix in CONTENT_TYPES}
        handler = _handler(self)
        try:
            server_class = _V6Server if ":" in address else ThreadingHTTPServer
            self.httpd = server_class((address.strip("[]"), port), handler)
        except OSError as exc:
            raise ConsoleError(f"cannot serve the page on {address}:{port}: {exc.strerror or exc}") from exc
        self.httpd.daemon_threads = True
        self.port = int(self.httpd.server_address[1])
        self._threads = [threading.Thread(target=self.httpd.serve_forever, name="console_http", daemon=True)]

    @property
    def url(self) -> str:
        host = self.address if ":" not in self.address else f"[{self.address.strip('[]')}]"
        if host in ("0.0.0.0", "[::]"):
            host = socket.gethostname()
        return f"http://{host}:{self.port}/"

    def start(self) -> None:
        for t in self._threads:
            t.start()

    def close(self) -> None:
        self.stopping.set()
        self.state.changed.set()  # every stream wakes, and ends
        if self._threads[0].is_alive():
            self.httpd.shutdown()
        self.httpd.server_close()
        for t in self._threads:
            if t.is_alive():
                t.join(timeout=5.0)

    def stats(self) -> dict[str, Any]:
        """Pages connected, frames sent and dropped (closed streams' too); kept in the state for the page."""
        with self.streams_lock:
            streams = list(self.streams)
            sent = self.closed_sent + sum(s.sent for s in streams)
            dropped = self.closed_dropped + sum(s.dropped_now(self.period_s) for s in streams)
        out = {"clients": len(streams), "frames_sent": sent, "frames_dropped": dropped, "url": self.url,
               "frame_rate_hz": round(1.0 / self.period_s, 2)}
        self.state.set_server(**out)
        return out

    # --- a page's stream -------------------------------------------------------------------------------
    def stream_frames(self, write: Any, peer: str) -> None:
        """Write frames with ``write(bytes)`` until the server stops or the write fails (see the module
        docstring)."""
        stream = _Stream(peer)
        with self.streams_lock:
            self.streams.append(stream)
        cursor = FrameCursor()
        seen = self.state.changed.generation
        start = last = time.monotonic()
        tick = 0
        try:
            while not self.stopping.is_set():
                wait = start + tick * self.period_s - time.monotonic()
                if wait > 0:
                    now_seen = self.state.changed.wait(seen, wait)
                    if now_seen != seen:  # urgent: now, though not sooner than URGENT_GAP_S after the last
                        seen = now_seen
                        time.sleep(max(0.0, last + URGENT_GAP_S - time.monotonic()))
                    elif self.stopping.is_set():
                        return
                text = json.dumps(self.state.frame(cursor), separators=(",", ":"), allow_nan=False)
                stream.writing_since = time.monotonic()
                write(b"data: " + text.encode() + b"\n\n")
                stream.writing_since = None
                stream.sent += 1
                last = time.monotonic()
                due = int((last - start) / self.period_s) + 1  # the next tick still ahead
                stream.dropped += max(0, due - tick - 1)
                tick = max(tick + 1, due)
        finally:
            stream.writing_since = None
            with self.streams_lock:
                self.streams.remove(stream)
                self.closed_sent += stream.sent
                self.closed_dropped += stream.dropped

    # --- who may ---------------------------------------------------------------------------------------
    def allowed_hosts(self) -> set[str]:
        hosts = {f"127.0.0.1:{self.port}", f"localhost:{self.port}", f"[::1]:{self.port}"}
        host = self.address if ":" not in self.address else f"[{self.address.strip('[]')}]"
        hosts.add(f"{host}:{self.port}")
        return hosts

    def token_ok(self, presented: str | None) -> bool:
        return bool(presented) and hmac.compare_digest(str(presented).encode(), self.token.encode())

    def do_action(self, action: Action) -> ActionResult:
        self.state.action_asked(action)
        try:
            result = self.act(action).result(timeout=self.action_timeout_s)
        except FutureTimeout:
            result = ActionResult(False, f"no answer within {self.action_timeout_s:g} s (is the exciter running?)")
        except Exception as exc:  # the rig's side failed: the page says so, the server goes on
            result = ActionResult(False, f"{type(exc).__name__}: {exc}")
        self.state.action_done(action, result)
        return result


class _V6Server(ThreadingHTTPServer):
    address_family = socket.AF_INET6


def _handler(server: ConsoleServer) -> type[BaseHTTPRequestHandler]:
    class Handler(BaseHTTPRequestHandler):
        timeout = SOCKET_TIMEOUT_S
        server_version = "pantomon-console"
        sys_version = ""

        def log_message(self, format: str, *args: Any) -> None:
            return

        # --- replies -----------------------------------------------------------------------------
        def _headers(self, code: int, content_type: str, length: int | None = None,
                     extra: dict[str, str] | None = None) -> None:
            self.send_response(code)
            self.send_header("Content-Type", content_type)
            if length is not None:
                self.send_header("Content-Length", str(length))
            for k, v in {**SECURITY_HEADERS, **(extra or {})}.items():
                self.send_header(k, v)
            self.end_headers()

        def _send(self, code: int, body: bytes, content_type: str, extra: dict[str, str] | None = None) -> None:
            self._headers(code, content_type, len(body), extra)
            if self.command != "HEAD":
                self.wfile.write(body)

        def _json(self, code: int, data: Any) -> None:
            self._send(code, json.dumps(data, allow_nan=False).encode(), "application/json")

        def _refuse(self, code: int, why: str) -> None:
            self._send(code, f"{why}\n".encode(), "text/plain; charset=utf-8")

        # --- who may -------------------------------------------------------------------------------
        def _query(self) -> dict[str, list[str]]:
            return urllib.parse.parse_qs(urllib.parse.urlsplit(self.path).query)

        def _presented_token(self) -> str | None:
            auth = self.headers.get("Authorization", "")
            if auth.startswith("Bearer "):
                return auth[7:].strip()
            cookies = http.cookies.SimpleCookie()
            with contextlib.suppress(http.cookies.CookieError):
                cookies.load(self.headers.get("Cookie", ""))
            if COOKIE in cookies:
                return cookies[COOKIE].value
            tokens = self._query().get("token")
            return tokens[0] if tokens else None

        def _authorised(self) -> bool:
            if is_loopback(self.client_address[0]):
                if self.headers.get("Host", "") not in server.allowed_hosts():
                    self._refuse(403, "refused: the Host header names another server")
                    return False
                return True
            if not server.allow_remote:
                self._refuse(403, "refused: the console serves this computer only (allow_remote is false)")
                return False
            if not server.token_ok(self._presented_token()):
                self._refuse(401, "refused: this page needs its access token (open it as /?token=...)")
                return False
            return True

        # --- routes --------------------------------------------------------------------------------
        def do_HEAD(self) -> None:
            self.do_GET()

        def do_GET(self) -> None:
            if not self._authorised():
                return
            path = urllib.parse.urlsplit(self.path).path
            if path == "/" and "token" in self._query() and not is_loopback(self.client_address[0]):
                cookie = f"{COOKIE}={server.token}; Path=/; HttpOnly; SameSite=Strict"
                self._send(303, b"", "text/plain", {"Location": "/", "Set-Cookie": cookie})
                return
            if path == "/":
                path = "/static/index.html"
            if path == "/api/stream":
                self._stream()
            elif path == "/api/snapshot":
                self._json(200, server.state.full_frame())
            elif path == "/api/health":
                self._json(200, {"ok": True, **server.stats()})
            elif path.startswith("/static/") and path[len("/static/"):] in server.files:
                file = server.files[path[len("/static/"):]]
                self._send(200, file.read_bytes(), CONTENT_TYPES[file.suffix])
            else:
                self._refuse(404, "not found")

        def do_POST(self) -> None:
            if not self._authorised():
                return
            if urllib.parse.urlsplit(self.path).path != "/api/action":
                self._refuse(404, "not found")
                return
            if self.headers.get(ACTION_HEADER) != "1":
                self._refuse(403, f"refused: an action needs the {ACTION_HEADER} header (the console's page sends it)")
                return
            origin = self.headers.get("Origin")
            if origin is not None and origin != f"http://{self.headers.get('Host', '')}":
                self._refuse(403, "refused: an action from another site's page")
                return
            try:
                length = int(self.headers.get("Content-Length", "0"))
            except ValueError:
                length = -1
            if not 0 < length <= 4096:
                self._json(400, {"ok": False, "message": "an action is a JSON body of at most 4096 bytes"})
                return
            try:
                action = parse_action(self.rfile.read(length))
            except ConsoleError as exc:
                self._json(400, {"ok": False, "message": str(exc)})
                return
            self._json(200, server.do_action(action).as_dict())

        def _stream(self) -> None:
            def write(data: bytes) -> None:
                self.wfile.write(data)

            try:
                self.connection.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, SEND_BUFFER_BYTES)
                self._headers(200, "text/event-stream", extra={"X-Accel-Buffering": "no"})
                self.wfile.write(b"retry: 1000\n\n")
                server.stream_frames(write, self.client_address[0])
            except OSError:  # the browser went away, or stopped reading for SOCKET_TIMEOUT_S
                pass

    return Handler


__all__ = ["STATIC_DIR", "ConsoleServer", "is_loopback", "load_token", "new_token"]
