"""Many bags in one command (``pantomon analyse``, ``report``, ``baseline``): directories expanded to the bags
under them, one bag judged per worker process (one per core), a progress bar on a terminal."""

from __future__ import annotations

import os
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


class Progress:
    """A progress bar on a terminal's stderr; nothing otherwise (the result lines are the progress)."""

    def __init__(self, total: int, stream: TextIO) -> None:
        self.total = total
        self.stream = stream
        self.enabled = total > 0 and stream.isatty()
        self.done = 0
        self.t0 = time.monotonic()

    def advance(self) -> None:
        self.done += 1
        self.draw()

    def draw(self) -> None:
        if not self.enabled:
            return
        width = 30
        filled = round(width * self.done / self.total)
        elapsed = time.monotonic() - self.t0
        eta = elapsed / self.done * (self.total - self.done) if self.done else 0.0
        self.stream.write(f"\r[{'#' * filled}{'.' * (width - filled)}] {self.done}/{self.total} bags, "
                          f"{elapsed:.0f} s elapsed, ~{eta:.0f} s left ")
        self.stream.flush()

    def clear(self) -> None:
        if self.enabled:
            self.stream.write("\r\033[K")
            self.stream.flush()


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
