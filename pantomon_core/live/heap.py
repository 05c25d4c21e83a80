"""The heap and thread settings of pantomon's processes: the long-running ones (the nodes and the judge's analysis
worker) and the commands that judge bags.

Kept free of rclpy and numpy: the judge's worker and the graph's start-up import it.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, MutableMapping

BLAS_THREADS_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
"""What makes numpy's BLAS single-threaded when set to 1 before numpy is imported."""
MMAP_THRESHOLD_BYTES = 128 * 1024
"""Heap blocks at least this large are mapped on their own and returned to the system when freed (glibc)."""


def fix_mmap_threshold(threshold_bytes: int = MMAP_THRESHOLD_BYTES) -> bool:
    """Keep glibc's mmap threshold at ``threshold_bytes`` for the life of this process; True if set.

    glibc raises the threshold each time a mapped block is freed (up to 32 MiB), after which the test-sized
    arrays a node builds and frees at each test (buffers, the analysis's temporaries, messages to its worker)
    come from the heap, where fragmentation keeps them resident: a node's memory then grows with each test to
    a high-water mark instead of staying flat. A fixed threshold hands them back to the system when freed.
    Left alone when ``MALLOC_MMAP_THRESHOLD_`` is set (the user's choice), or off glibc.
    """
    if "MALLOC_MMAP_THRESHOLD_" in os.environ:
        return False
    mallopt = _mallopt()
    if mallopt is None:
        return False
    m_mmap_threshold = -3  # <malloc.h>
    return bool(mallopt(m_mmap_threshold, int(threshold_bytes)))


REUSED_BLOCK_BYTES = 64 * 1024 * 1024
"""Heap blocks below this size stay in a command's heap when freed, for its next ones (glibc)."""


def _mallopt() -> Callable[[int, int], int] | None:
    """glibc's ``mallopt``, or None (another C library, another system)."""
    if not sys.platform.startswith("linux"):
        return None
    import ctypes  # here: the command line imports this module for its BLAS setting alone

    try:
        mallopt: Callable[[int, int], int] = ctypes.CDLL(None).mallopt  # the C library this process runs on
    except AttributeError:  # no mallopt (not glibc)
        return None
    return mallopt


def reuse_freed_memory(block_bytes: int = REUSED_BLOCK_BYTES) -> bool:
    """Keep freed heap blocks below ``block_bytes`` in this process for reuse; True if set. For a command that
    ends when its work is done (``pantomon analyse``), not for the long-running nodes
    (:func:`fix_mmap_threshold`).

    By default glibc maps a large block on its own (its threshold starts at 128 kB and follows the blocks freed)
    and gives the top of its heap back to the system when freed, so the next block faults in fresh, zeroed pages.
    A bag read chunk by chunk (about 1 MB each, and the decompressor's context with each) then spends more time
    in page faults than in decompressing. Measured on a 75 s bag's 55 chunks (57 MB), decompressed one by one and
    each dropped: 830 page faults and 0.031 s with this setting, 41 800 and 0.16–0.25 s without it (all kept: 15 000
    and 0.085 s). Left alone when ``MALLOC_MMAP_THRESHOLD_`` or ``MALLOC_TRIM_THRESHOLD_`` is set (the user's
    choice), or off glibc.
    """
    if "MALLOC_MMAP_THRESHOLD_" in os.environ or "MALLOC_TRIM_THRESHOLD_" in os.environ:
        return False
    mallopt = _mallopt()
    if mallopt is None:
        return False
    m_trim_threshold, m_mmap_threshold = -1, -3  # <malloc.h>
    return bool(mallopt(m_mmap_threshold, int(block_bytes)) and mallopt(m_trim_threshold, 2 * int(block_bytes)))


def single_threaded_blas(env: MutableMapping[str, str] | None = None) -> dict[str, str]:
    """``env`` (default: this process's, changed in place) with numpy's BLAS limited to one thread, unless the
    variables are set already (the user's choice); for a process started from it, before it imports numpy.

    The analysis's linear algebra is on small matrices: OpenBLAS's extra threads make it no faster, and they spin
    while they wait, so on a rig computer whose cores the graph's nodes share they cost several times the CPU of
    the analysis itself, and its time on a busy machine (measured: a final judgement 0.10 s of CPU single-threaded,
    0.44 s with two threads on two cores)."""
    target: MutableMapping[str, str] = os.environ if env is None else env
    for name in BLAS_THREADS_VARIABLES:
        target.setdefault(name, "1")
    return dict(target)
