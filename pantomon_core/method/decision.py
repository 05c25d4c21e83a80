"""The one rule by which a verdict counts as decided, live and offline (light to import: numpy only).

Looks at a test judge its response up to a window ``w`` after the release (:mod:`pantomon_core.method.early`); the
windows form one grid, ``w = FIRST_LOOK_S + k LOOK_STEP_S`` up to ``LAST_LOOK_S``, and the look at ``w`` uses the
samples up to ``w + FILTER_EDGE_S``. A verdict is *firm* (:class:`FirmVerdict`) when ``CONFIRMING_LOOKS`` looks in a
row agree (verdict and fault type) and, for HEALTHY, once the response has died out into the noise: a fault is
evidence as soon as it is significant; a short response without one is not yet evidence of health. The window that
makes it firm is the verdict's ``decided_after_s``. A test of several releases is looked at release by release as
they come, each look judging the releases so far (the earlier ones whole): the grid starts again at each release,
the run of agreeing looks goes on across them, and HEALTHY needs the last planned release's response to have died
out (no more information is coming; a fault is evidence in any release). The health judge applies the rule to the
looks it takes live,
each at the newest window whose samples have arrived (it skips windows rather than queue stale work);
:func:`pantomon_core.method.early.replay` applies it to every window of a recording, so ``pantomon analyse``
reports the figure a judge that keeps up decides.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pantomon_core.method.verdict import FaultEstimate, Verdict, VerdictKey
from pantomon_core.typing import FloatArray

LOOK_STEP_S = 0.5
"""Windows of the look grid are this far apart, s."""
FIRST_LOOK_S = 1.0
"""The first look's window, s after the release."""
LAST_LOOK_S = 20.0
"""No look beyond this window: a test undecided by then is decided at its end, s."""
CONFIRMING_LOOKS = 3
"""Looks in a row that must agree for a verdict to be firm."""
FILTER_EDGE_S = 0.1
"""A look at window ``w`` uses the samples up to ``w`` plus this (the zero-phase fit filter's future), s."""
@dataclass(frozen=True)
class Look:
    """One look at a test under way.

    Parameters
    ----------
    after_release_s : float
        The window looked at, s from the release (a point of the look grid).
    verdict : Verdict
        The judgement of that much response.
    reason : str
        Why (the judgement's words).
    fault : FaultEstimate or None
        The faulty component and how badly; None when the verdict names none.
    died_out : bool
        The response had died out into the noise by then.
    solution : tuple of float
        The fit's solution vector (warm start of the next look); empty when the look did not fit.
    release : int
        The release whose response the window counts from (a test of several releases: the look judged the
        releases before it whole, and this one up to the window), from 1.
    threshold : float or None
        The threshold that decided (:class:`~pantomon_core.method.judgement.Decision`'s); None when none did.
    threshold_of : str
        The check whose threshold it is; empty when none.
    """

    after_release_s: float
    verdict: Verdict
    reason: str
    fault: FaultEstimate | None
    died_out: bool
    solution: tuple[float, ...] = ()
    release: int = 1
    threshold: float | None = None
    threshold_of: str = ""

    @property
    def key(self) -> VerdictKey:
        """The verdict with its fault type (None without a fault): what agreeing looks share."""
        return self.verdict, self.fault.type if self.fault else None


@dataclass(frozen=True)
class NoLook:
    """A look that could not be taken (too little response yet, bad data), and why.

    Parameters
    ----------
    reason : str
        Why the look could not be taken.
    """

    reason: str


def look_grid(last_s: float = LAST_LOOK_S) -> FloatArray:
    """The windows looked at, s after the release.

    Parameters
    ----------
    last_s : float
        The last window, s after the release.

    Returns
    -------
    ndarray of float, shape (n,)
        ``FIRST_LOOK_S`` to ``last_s`` every ``LOOK_STEP_S``, s (rounded to 1e-9 s).

    Examples
    --------
    >>> look_grid(3.0).tolist()
    [1.0, 1.5, 2.0, 2.5, 3.0]
    """
    return np.round(np.arange(FIRST_LOOK_S, last_s + 1e-9, LOOK_STEP_S), 9)


class FirmVerdict:
    """The decision rule: tracks the looks at one test and says when its verdict becomes firm.

    Parameters
    ----------
    confirming : int
        Looks in a row that must agree for a verdict to be firm.
    step_s : float
        The look grid's step, s.
    first_s : float
        The first window, s after the release.
    last_s : float
        The last window, s after the release.
    releases : int
        How many releases the test plans (HEALTHY is firm in the last one only).

    Attributes
    ----------
    release : int
        The release the looks count from now, from 1.
    looks : list of Look
        The looks taken, in order.
    firm : Look or None
        The look that made the verdict firm; None until one has.

    See Also
    --------
    pantomon_core.method.decision : The rule (the module's docstring).

    Examples
    --------
    Three agreeing looks at a fault make it firm at the third one's window:

    >>> rule = FirmVerdict()
    >>> fault = FaultEstimate("dashpot_leak", 0.3, 0.05)
    >>> for window in (1.0, 1.5, 2.0):
    ...     firm = rule.add(Look(window, Verdict.FAULTY, "leak", fault, died_out=False))
    >>> firm.after_release_s
    2.0
    """

    def __init__(self, confirming: int = CONFIRMING_LOOKS, step_s: float = LOOK_STEP_S,
                 first_s: float = FIRST_LOOK_S, last_s: float = LAST_LOOK_S, releases: int = 1) -> None:
        self.releases = releases
        self.release = 1
        self.confirming = confirming
        self.step_s = step_s
        self.first_s = first_s
        self.last_s = last_s
        self.looks: list[Look] = []
        self.firm: Look | None = None
        self._run = 0
        self._last_window: float | None = None

    def next_window(self, available_s: float, newest: bool = True) -> float | None:
        """The window to look at next.

        Parameters
        ----------
        available_s : float
            The response received so far, s after the release.
        newest : bool
            Look at the newest grid window whose samples have all arrived and that is later than the last look
            (a judge that keeps up skips windows); False: the first such window (every window in turn).

        Returns
        -------
        float or None
            The window, s after the release; None when none is due (or the verdict is firm, or the last window
            has been looked at).
        """
        if self.firm is not None:
            return None
        k = np.floor((min(available_s - FILTER_EDGE_S, self.last_s) - self.first_s) / self.step_s + 1e-9)
        if k < 0:
            return None
        window = round(self.first_s + float(k) * self.step_s, 9)
        if self._last_window is not None and window <= self._last_window + 1e-9:
            return None
        if not newest and self._last_window is not None:
            window = round(self._last_window + self.step_s, 9)
        elif not newest:
            window = self.first_s
        return window

    def new_release(self, number: int) -> None:
        """Start the grid of windows again from a new release (the run of agreeing looks goes on).

        Parameters
        ----------
        number : int
            The release that has come, from 1.
        """
        if number != self.release:
            self.release = number
            self._last_window = None

    def due(self, available_s: float) -> bool:
        """Whether a look is worth taking.

        Parameters
        ----------
        available_s : float
            The response received so far, s after the release.

        Returns
        -------
        bool
            A window is due (:meth:`next_window`).
        """
        return self.next_window(available_s) is not None

    @property
    def start(self) -> tuple[float, ...] | None:
        """The warm start for the next look: the last successful fit's solution (None before one)."""
        return next((lk.solution for lk in reversed(self.looks) if lk.solution), None)

    def add(self, new: Look | NoLook | None, window_s: float | None = None) -> Look | None:
        """Record a look.

        Parameters
        ----------
        new : Look or NoLook or None
            The look; a NoLook or None is one that failed.
        window_s : float, optional
            The window of a look that failed, s after the release.

        Returns
        -------
        Look or None
            ``new`` when it makes the verdict firm, else None (also once the verdict is firm).
        """
        if self.firm is not None:
            return None
        if isinstance(new, Look) and new.release == self.release:
            self._last_window = new.after_release_s
        elif window_s is not None:
            self._last_window = window_s
        if not isinstance(new, Look) or new.verdict == Verdict.UNKNOWN:
            self._run = 0
            if isinstance(new, Look):
                self.looks.append(new)
            return None
        self._run = self._run + 1 if self.looks and self._run and self.looks[-1].key == new.key else 1
        self.looks.append(new)
        healthy_firm = new.died_out and new.release >= self.releases
        if self._run >= self.confirming and (new.verdict != Verdict.HEALTHY or healthy_firm):
            self.firm = new
            return new
        return None


__all__ = ["CONFIRMING_LOOKS", "FILTER_EDGE_S", "FIRST_LOOK_S", "LAST_LOOK_S", "LOOK_STEP_S", "FirmVerdict", "Look",
           "NoLook", "look_grid"]
