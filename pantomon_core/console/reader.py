"""A page's stream read as a browser reads it, in a thread: for the benchmarks (frames per second, how soon a
verdict reaches the page) and the tests. It keeps each frame's arrival, not the frames (unless asked)."""

from __future__ import annotations

import http.client
import json
import threading
import time
import urllib.parse
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class Arrival:
    """One frame as it reached the reader: monotonic and wall-clock time (s), its ``seq`` and ``base``."""

    monotonic_s: float
    wall_s: float
    seq: int
    base: int | None


class PageReader:
    """Reads ``url``'s ``/api/stream``; ``keep``: also keep every frame (decoded)."""

    def __init__(self, url: str, keep: bool = False, timeout_s: float = 10.0) -> None:
        parts = urllib.parse.urlsplit(url)
        self.conn = http.client.HTTPConnection(parts.hostname or "127.0.0.1", parts.port or 80, timeout=timeout_s)
        self.conn.request("GET", "/api/stream")
        self.response = self.conn.getresponse()
        if self.response.status != 200:
            raise ConnectionError(f"{url}api/stream: HTTP {self.response.status}")
        self.keep = keep
        self.arrivals: list[Arrival] = []
        self.frames: list[dict[str, Any]] = []
        self.verdict_seen: dict[tuple[str, str], float] = {}
        """(test id, ``firm`` or ``final``) -> wall-clock time (s) of the first frame that showed it."""
        self._thread = threading.Thread(target=self._read, name="page_reader", daemon=True)
        self._thread.start()

    def _read(self) -> None:
        try:
            for line in self.response:
                if not line.startswith(b"data: "):
                    continue
                now, wall = time.monotonic(), time.time()
                frame = json.loads(line[6:])
                self.arrivals.append(Arrival(now, wall, int(frame["seq"]), frame.get("base")))
                verdict = frame.get("status", {}).get("verdict", {})
                if verdict.get("stage") in ("firm", "final"):
                    self.verdict_seen.setdefault((str(verdict["test_id"]), verdict["stage"]), wall)
                if self.keep:
                    self.frames.append(frame)
        except (OSError, ValueError):
            return

    def frames_between(self, start_s: float, end_s: float) -> int:
        """Frames that arrived between two monotonic instants."""
        return sum(1 for a in self.arrivals if start_s <= a.monotonic_s <= end_s)

    def missed(self) -> int:
        """Frames that did not follow the one before (the server sent a full one after dropping some)."""
        return sum(1 for a in self.arrivals[1:] if a.base is None)

    def close(self) -> None:
        self.conn.close()


__all__ = ["Arrival", "PageReader"]
