"""Many bags in one command (``pantomon analyse``, ``report``, ``baseline``): directories expanded to the bags
under them, one bag judged per worker process (one per core), a progress bar on a terminal."""

from __future__ import annotations

import contextlib
import math
import os
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, TextIO, TypeVar

from pantomon_core.errors import PantomonError

if TYPE_CHECKING:
    from concurrent.futures import Future

J = TypeVar("J")
DEFAULT_JOBS = os.cpu_count() or 1


BAG_FILE_SUFFIXES = (".mcap", ".db3")


def is_bag(path: Path) -> bool:
    """A rosbag2 bag: a directory with ``metadata.yaml``, or a bare ``.mcap`` / ``.db3`` storage file."""
    return (path.is_dir() and (path / "metadata.yaml").is_file()) or \
        (path.is_file() and path.suffix in BAG_FILE_SUFFIXES)


def _bags_under(directory: Path) -> Iterator[Path]:
    for child in sorted(directory.iterdir()):
        if child.is_dir() and (child / "metadata.yaml").is_file():
            yield child
        elif child.is_dir():
            yield from _bags_under(child)


def expand_bags(args: Sequence[str]) -> tuple[list[Path], list[str]]:
    """The bags the arguments name: a bag as given, a directory that is no bag as the bags under it (sorted,
    recursively; a bag's own files are not searched). Returns (bags, one error line per argument that names
    none)."""
    bags: list[Path] = []
    errors: list[str] = []
    for arg in args:
        path = Path(arg)
        if is_bag(path) or not path.exists():
            bags.append(path)  # a missing one is reported by the analysis, with the others
        elif path.is_dir():
            found = list(_bags_under(path))
            if not found:
                errors.append(f"{arg}: no rosbag2 bags (directories with metadata.yaml) under this directory")
            bags.extend(found)
        else:
            bags.append(path)
    return bags, errors


ANALYSE_S_PER_BAG = 0.4
"""What judging one bag takes one worker (``pantomon analyse``), s: the sample bags' 0.1-0.3 s in a warm process
and a new worker's imports, on the 2-core development machine; only the first estimate of a run's duration, which
its own pace then replaces."""
REPORT_S_PER_BAG = 1.5
"""The same for ``pantomon report`` (a bag judged and its figure drawn), s."""
BASELINE_S_PER_BAG = 0.4
"""The same for ``pantomon baseline`` (a bag judged, one after another), s."""
LINE_EVERY_S = 5.0
"""Without a terminal: a progress line this often (s) while the work goes on."""
STATE_FROM_S = 3.0
"""Without a terminal: work expected to take longer than this (s) is announced with its expected duration."""


class Progress:
    """Progress of work over many bags, on stderr: on a terminal a bar with the time elapsed and the time left;
    otherwise, for work expected to take over :data:`STATE_FROM_S`, a first line with its expected duration and a
    line every :data:`LINE_EVERY_S` while it goes on (a background timer: also while one long bag is judged).

    The expected duration comes first from ``seconds_per_bag`` and the number of workers, then from the pace the
    run has measured (its elapsed time per bag done)."""

    def __init__(self, total: int, stream: TextIO, what: str = "pantomon", done_word: str = "judged",
                 workers: int = 1, seconds_per_bag: float = ANALYSE_S_PER_BAG,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.total = total
        self._clock = clock
        self.stream = stream
        self.what = what
        self.done_word = done_word
        self.workers = max(1, min(workers, total))
        self.seconds_per_bag = seconds_per_bag
        try:
            tty = stream.isatty()
        except (AttributeError, ValueError):
            tty = False
        self.enabled = total > 0 and tty
        self.done = 0
        self.t0 = clock()
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._timer: threading.Thread | None = None
        if total > 0 and not tty and self.expected_s() > STATE_FROM_S:
            self._line(f"{what}: {total} bags to be {done_word}, {self.workers} at a time; expected to take about "
                       f"{_duration(self.expected_s())}")
            self._timer = threading.Thread(target=self._tick, name="progress", daemon=True)
            self._timer.start()

    def expected_s(self) -> float:
        """The whole work's expected duration, s: from the pace measured so far, else from ``seconds_per_bag``."""
        if self.done:
            return (self._clock() - self.t0) / self.done * self.total
        return self.seconds_per_bag * math.ceil(self.total / self.workers)

    def left_s(self) -> float:
        return max(0.0, self.expected_s() - (self._clock() - self.t0))

    def advance(self) -> None:
        with self._lock:
            self.done += 1
        self.draw()

    def draw(self) -> None:
        if not self.enabled:
            return
        width = 30
        filled = round(width * self.done / self.total)
        elapsed = self._clock() - self.t0
        self.stream.write(f"\r[{'#' * filled}{'.' * (width - filled)}] {self.done}/{self.total} bags, "
                          f"{elapsed:.0f} s elapsed, ~{self.left_s():.0f} s left ")
        self.stream.flush()

    def clear(self) -> None:
        if self.enabled:
            self.stream.write("\r\033[K")
            self.stream.flush()

    def close(self) -> None:
        """The work is over: no more lines."""
        self._stop.set()
        if self._timer is not None:
            self._timer.join()
        self.clear()

    def _tick(self) -> None:
        while not self._stop.wait(LINE_EVERY_S):
            with self._lock:
                done = self.done
            if done >= self.total:
                return
            self._line(f"{self.what}: {done}/{self.total} bags {self.done_word}, "
                       f"{self._clock() - self.t0:.0f} s elapsed, about {_duration(self.left_s())} left")

    def _line(self, text: str) -> None:
        with contextlib.suppress(OSError, ValueError):  # stderr gone: the work goes on without its progress
            print(text, file=self.stream, flush=True)


def _duration(seconds: float) -> str:
    if seconds < 90:
        return f"{max(1, round(seconds))} s"
    return f"{seconds / 60:.0f} min"


def run_parallel(work: Callable[[J], dict[str, Any]], jobs: Sequence[J], workers: int,
                 on_error: Callable[[J, BaseException], dict[str, Any]] | None = None,
                 preload: Sequence[str] = ()) -> Iterator[dict[str, Any]]:
    """``work(job)`` for every job, the outcomes as they complete (in this process for one job or one worker).
    ``work`` must be a module-level function (it is sent to the workers) that never raises; a worker that dies
    nevertheless (killed, out of memory) gives ``on_error(job, exc)`` for its jobs (raised when None).
    ``preload``: modules the work needs (``module`` or ``module:function``, the function then called without
    arguments), imported here before the workers start, so that forked workers inherit them instead of each
    importing them again."""
    if workers <= 1 or len(jobs) <= 1:
        for job in jobs:
            yield work(job)
        return
    import importlib
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    for name in preload:
        module, _, function = name.partition(":")
        loaded = importlib.import_module(module)
        if function:
            getattr(loaded, function)()
    # fork where there is one: the workers start with this process' imports (spawn would import them again)
    context = multiprocessing.get_context("fork") if "fork" in multiprocessing.get_all_start_methods() else None
    with ProcessPoolExecutor(max_workers=min(workers, len(jobs)), mp_context=context) as pool:
        futures: dict[Future[dict[str, Any]], J] = {pool.submit(work, job): job for job in jobs}
        for fut in as_completed(futures):
            try:
                outcome = fut.result()
            except Exception as exc:  # the worker process died (BrokenProcessPool) or the job could not be sent
                if on_error is None:
                    raise
                outcome = on_error(futures[fut], exc)
            yield outcome


def failure(index: int, bag: str, exc: BaseException) -> dict[str, Any]:
    """The outcome of a bag that could not be judged: the reason in one line (a bug in the analysis of one bag
    must not cost the others their results)."""
    text = " ".join(str(exc).split())
    if not isinstance(exc, PantomonError):
        text = f"{bag}: unexpected {type(exc).__name__} during analysis: {text}"
    return {"index": index, "bag": bag, "error": text}
