"""The heap settings of pantomon's long-running processes (the nodes and the judge's analysis worker).

Kept free of rclpy: the judge's worker imports it.
"""

from __future__ import annotations

import ctypes
import os
import sys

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
    if "MALLOC_MMAP_THRESHOLD_" in os.environ or not sys.platform.startswith("linux"):
        return False
    try:
        mallopt = ctypes.CDLL(None).mallopt  # the C library this process runs on
    except AttributeError:  # no mallopt (not glibc)
        return False
    m_mmap_threshold = -3  # <malloc.h>
    return bool(mallopt(m_mmap_threshold, int(threshold_bytes)))
