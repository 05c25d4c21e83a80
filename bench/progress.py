"""What a benchmark says while it runs: its expected duration at the start, then a progress line every few seconds
(done of total, elapsed, the time left at the rate so far), so that a long run is never silent.

    expect("bench/detection.py", 1425 * 0.9 / 2, "1425 simulated tests on 2 processes")
    progress = Progress("simulated tests", 1425)
    for row in progress.iterate(pool.map(run_one, jobs)):
        ...
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Iterable, Iterator
from typing import TextIO, TypeVar

T = TypeVar("T")

EVERY_S = 5.0
"""At most one progress line per this many seconds."""


def duration(seconds: float) -> str:
    """``42 s``, ``3.5 min``, ``1.2 h``."""
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.1f} min"
    return f"{seconds / 3600:.1f} h"


def expect(script: str, seconds: float, what: str, stream: TextIO = sys.stdout) -> None:
    """The first line of a run: what it does and how long it is expected to take on this project's 2-core machine
    (more when the machine is busy)."""
    print(f"{script}: {what}; expected run time about {duration(seconds)} on 2 quiet cores", file=stream, flush=True)


class Progress:
    """A line every :data:`EVERY_S` seconds at most: ``label: done/total (percent), elapsed, about ... left``."""

    def __init__(self, label: str, total: int, every_s: float = EVERY_S, stream: TextIO = sys.stdout) -> None:
        self.label = label
        self.total = total
        self.every_s = every_s
        self.stream = stream
        self.done = 0
        self.t0 = time.monotonic()
        self.last = self.t0

    def advance(self, n: int = 1, note: str = "") -> None:
        self.done += n
        now = time.monotonic()
        if now - self.last >= self.every_s:
            self.last = now
            self.line(note)

    def line(self, note: str = "") -> None:
        """The progress line now, whether or not one is due."""
        elapsed = time.monotonic() - self.t0
        left = elapsed / self.done * (self.total - self.done) if self.done else float("nan")
        eta = f", about {duration(left)} left" if self.done and self.done < self.total else ""
        share = f" ({100 * self.done / self.total:.0f} %)" if self.total else ""
        print(f"  ... {self.label}: {self.done}/{self.total}{share}, {duration(elapsed)} elapsed{eta}"
              + (f"; {note}" if note else ""), file=self.stream, flush=True)

    def iterate(self, items: Iterable[T]) -> Iterator[T]:
        """``items`` passed through, one step each."""
        for item in items:
            yield item
            self.advance()


class Ticker:
    """A line every :data:`EVERY_S` seconds at most while something runs for a known wall-clock time (a live graph
    in real time): ``label: elapsed of expected``, with what ``status`` says."""

    def __init__(self, label: str, expected_s: float, every_s: float = EVERY_S, stream: TextIO = sys.stdout) -> None:
        self.label = label
        self.expected_s = expected_s
        self.every_s = every_s
        self.stream = stream
        self.t0 = time.monotonic()
        self.last = self.t0

    def tick(self, status: str = "") -> None:
        now = time.monotonic()
        if now - self.last < self.every_s:
            return
        self.last = now
        print(f"  ... {self.label}: {duration(now - self.t0)} of about {duration(self.expected_s)}"
              + (f"; {status}" if status else ""), file=self.stream, flush=True)

    def watching(self, condition: Callable[[], T], status: str = "") -> Callable[[], T]:
        """``condition`` for a wait that polls it (``RigClient.wait_for``), ticking at each poll."""

        def check() -> T:
            self.tick(status)
            return condition()

        return check
