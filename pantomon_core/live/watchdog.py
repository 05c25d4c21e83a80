"""Watchdogs of the live graph, driven by a clock passed in (the steady clock in the nodes; any function
returning seconds in tests).

:class:`SilenceWatchdog` says when an input has been silent too long (the exciter aborts a test whose
accelerometers went silent). :class:`PhaseWatchdog` is the health judge's watch over the phase-space node
during a test: its heartbeat silent for ``timeout_s`` makes the test's pipeline suspect (the judge reports STALE
and the test is judged UNKNOWN), unless the same phase-space process comes back (it had only been descheduled);
a phase-space node *restarted* during the test (another session) does not clear it.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

Clock = Callable[[], float]
DESCHEDULED_S = 0.5
"""A poll this much later than the previous one: the watching node itself was descheduled meanwhile."""


class SilenceWatchdog:
    """Whether an input has been silent longer than ``timeout_s`` (0: never)."""

    def __init__(self, timeout_s: float) -> None:
        self.timeout_s = timeout_s

    def expired(self, silence_s: float) -> bool:
        return self.timeout_s > 0 and silence_s > self.timeout_s


@dataclass(frozen=True)
class Notice:
    """Something the watchdog found, for the node's log (``level``: ``info``, ``warning`` or ``error``)."""

    level: str
    text: str


@dataclass(frozen=True)
class PhaseCover:
    """How the phase-space node covered a test that has ended.

    Attributes:
        lost: why the pipeline is suspect (None: the node was heard throughout).
        restarted: another phase-space process spoke during the test: the loss stands.
        session: the phase-space process that covered the test (its first heartbeat's session).
    """

    lost: str | None = None
    restarted: bool = False
    session: str | None = None


class PhaseWatchdog:
    """See the module docstring. ``timeout_s`` 0 watches nothing."""

    def __init__(self, timeout_s: float, clock: Clock = time.monotonic) -> None:
        self.timeout_s = timeout_s
        self.clock = clock
        self.seen_at: float | None = None
        self.lost: str | None = None
        self.restarted = False
        self.session: str | None = None
        self._suspect = False
        self._last_poll: float | None = None

    def start(self) -> None:
        """A test from the exciter has started."""
        self.seen_at = self.clock()
        self.lost = None
        self.restarted = False
        self.session = None
        self._suspect = False

    def heartbeat(self, session: str) -> Notice | None:
        """A phase message of the current test from the process ``session``."""
        if self.session is None:
            self.session = session
        elif session != self.session:
            if not self.restarted:
                self.restarted = True
                self.lost = (self.lost or "the phase-space node stopped during the test") + \
                    "; it was restarted while the test ran"
                return Notice("error", self.lost)
            return None
        self.seen_at = self.clock()
        if self.lost is not None and not self.restarted:
            back = f"the phase-space node is back ({self.lost})"
            self.lost = None
            self._suspect = False
            return Notice("warning", back)
        return None

    def poll(self, watching: bool) -> Notice | None:
        """Look at the heartbeat now; ``watching``: a test from the exciter is under way and not yet ended."""
        now = self.clock()
        if self._last_poll is not None and now - self._last_poll > DESCHEDULED_S and self.seen_at is not None:
            # this node was descheduled: what it missed meanwhile says nothing about the phase-space node
            self.seen_at = max(self.seen_at, now - (self._last_poll - self.seen_at))
        self._last_poll = now
        if self.timeout_s <= 0 or not watching or self.lost is not None or self.seen_at is None:
            return None
        silence = now - self.seen_at
        if silence <= self.timeout_s:
            self._suspect = False
            return None
        if not self._suspect:
            # seen on two polls in a row: messages that waited while this node was descheduled are taken first
            self._suspect = True
            return None
        self.lost = (f"the phase-space node went silent during the test (no heartbeat for "
                     f"{_shown_above(silence, self.timeout_s)} s, "
                     f"timeout {self.timeout_s:g} s): the rig's pipeline failed while the test ran")
        return Notice("error", self.lost)

    def finish(self) -> PhaseCover:
        """The test has ended: how it was covered; the watch is reset."""
        cover = PhaseCover(self.lost, self.restarted, self.session)
        self.seen_at = None
        self.lost = None
        self.restarted = False
        self.session = None
        self._suspect = False
        return cover


def _shown_above(value: float, limit: float) -> str:
    """``value`` (above ``limit``) with the fewest decimals, 1 to 3, that still show it above ``limit`` (a silence
    of 1.52 s past a 1.5 s timeout reads 1.52, not 1.5)."""
    for digits in (1, 2):
        text = f"{value:.{digits}f}"
        if float(text) > limit:
            return text
    return f"{value:.3f}"


__all__ = ["Notice", "PhaseCover", "PhaseWatchdog", "SilenceWatchdog"]
