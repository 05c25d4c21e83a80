"""Serialised records of one topic without one Python object per record.

:class:`RawRecords` is what a bag's storage reader hands out (:mod:`pantomon_core.io.bag`) and the Imu codec
decodes (:mod:`pantomon_core.io.imu_codec`).
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import TypeVar

import numpy as np

from pantomon_core.typing import ByteArray, IntArray

_EMPTY = np.zeros(0, np.int64)
T = TypeVar("T")


@dataclass(frozen=True)
class RawRecords:
    """The serialised records of one topic, with their receive times, left in the buffers they were read into.

    Record ``i`` is ``buffers[b][offsets[i]:offsets[i] + sizes[i]]`` with ``b = buffer_index[i]``: the buffers are a
    decompressed mcap chunk, a concatenation of sqlite3 rows, or the records joined (:meth:`from_blobs`).

    Parameters
    ----------
    log_ns : ndarray of int64, shape (n,)
        Receive (log) times, ns since the epoch.
    sizes : ndarray of int64, shape (n,)
        Each record's size, bytes.
    offsets : ndarray of int64, shape (n,)
        Each record's offset in its buffer, bytes.
    buffer_index : ndarray of int64, shape (n,)
        Each record's buffer, an index into ``buffers``.
    buffers : tuple of ndarray of uint8
        The bytes the records are in.
    """

    log_ns: IntArray
    sizes: IntArray
    offsets: IntArray
    buffer_index: IntArray
    buffers: tuple[ByteArray, ...]

    @classmethod
    def from_blobs(cls, log_ns: Iterable[int], blobs: Sequence[bytes]) -> RawRecords:
        """Records given one by one, joined into one buffer.

        Parameters
        ----------
        log_ns : iterable of int
            The records' receive times, ns since the epoch, one per record.
        blobs : sequence of bytes
            The serialised records.

        Returns
        -------
        RawRecords
            The records, in the order given.
        """
        sizes = np.fromiter((len(b) for b in blobs), np.int64, len(blobs))
        offsets = np.zeros(len(blobs), np.int64)
        if len(blobs) > 1:
            np.cumsum(sizes[:-1], out=offsets[1:])
        buf = np.frombuffer(b"".join(blobs), np.uint8)
        return cls(np.fromiter(log_ns, np.int64, len(blobs)), sizes, offsets, np.zeros(len(blobs), np.int64),
                   (buf,))

    @classmethod
    def in_buffer(cls, buffer: ByteArray, log_ns: IntArray, offsets: IntArray, sizes: IntArray) -> RawRecords:
        """Records that lie in one buffer.

        Parameters
        ----------
        buffer : ndarray of uint8, shape (m,)
            The bytes the records are in (kept, not copied).
        log_ns : ndarray of int64, shape (n,)
            The records' receive times, ns since the epoch.
        offsets : ndarray of int64, shape (n,)
            Each record's offset in ``buffer``, bytes.
        sizes : ndarray of int64, shape (n,)
            Each record's size, bytes.

        Returns
        -------
        RawRecords
            The records, in the order given.
        """
        return cls(log_ns, sizes, offsets, np.zeros(offsets.shape[0], np.int64), (buffer,))

    @classmethod
    def empty(cls) -> RawRecords:
        """No records.

        Returns
        -------
        RawRecords
            Records of length 0.
        """
        return cls(_EMPTY, _EMPTY, _EMPTY, _EMPTY, ())

    @classmethod
    def concatenate(cls, parts: Sequence[RawRecords]) -> RawRecords:
        """One topic's records from several buffers, sorted (stably) by receive time.

        Parameters
        ----------
        parts : sequence of RawRecords
            The records of each buffer (a chunk, a database row set).

        Returns
        -------
        RawRecords
            All of them, the buffers kept; no records for no parts.
        """
        if not parts:
            return cls.empty()
        buffers: list[ByteArray] = []
        index = []
        for part in parts:
            index.append(part.buffer_index + len(buffers))
            buffers.extend(part.buffers)
        log_ns = np.concatenate([p.log_ns for p in parts])
        sizes = np.concatenate([p.sizes for p in parts])
        offsets = np.concatenate([p.offsets for p in parts])
        buffer_index = np.concatenate(index)
        if log_ns.shape[0] > 1 and np.any(np.diff(log_ns) < 0):
            order = np.argsort(log_ns, kind="stable")
            log_ns, sizes, offsets, buffer_index = log_ns[order], sizes[order], offsets[order], buffer_index[order]
        return cls(log_ns, sizes, offsets, buffer_index, tuple(buffers))

    def __len__(self) -> int:
        """The number of records."""
        return int(self.log_ns.shape[0])

    def select(self, keep: IntArray) -> RawRecords:
        """Some of the records.

        Parameters
        ----------
        keep : ndarray of int64, shape (k,)
            The positions of the records to keep, in the order wanted.

        Returns
        -------
        RawRecords
            Those records, in the buffers they are in.
        """
        return RawRecords(self.log_ns[keep], self.sizes[keep], self.offsets[keep], self.buffer_index[keep],
                          self.buffers)

    def compact(self) -> RawRecords:
        """The same records in one buffer of their own.

        Returns
        -------
        RawRecords
            A copy: a few records no longer keep a whole chunk alive.
        """
        return RawRecords.from_blobs(self.log_ns.tolist(), self.blobs())

    def blob(self, i: int) -> bytes:
        """One record's bytes.

        Parameters
        ----------
        i : int
            The record's position.

        Returns
        -------
        bytes
            A copy of the record.
        """
        o, n = int(self.offsets[i]), int(self.sizes[i])
        return self.buffers[int(self.buffer_index[i])][o:o + n].tobytes()

    def blobs(self) -> list[bytes]:
        """Every record's bytes.

        Returns
        -------
        list of bytes
            A copy of each record, in order.
        """
        return [self.blob(i) for i in range(len(self))]

    def columns(self, start: int, length: int) -> ByteArray:
        """The same bytes of every record, as columns.

        Parameters
        ----------
        start : int
            The first byte's offset in each record.
        length : int
            How many bytes.

        Returns
        -------
        ndarray of uint8, shape (n, length)
            Bytes ``start:start + length`` of each record; only those bytes are copied.

        Raises
        ------
        ValueError
            A record is shorter than ``start + length`` bytes.
        """
        if np.any(self.sizes < start + length):
            raise ValueError(f"records shorter than {start + length} bytes")
        n = len(self)
        if n == 0:
            return np.empty((0, length), np.uint8)
        if len(self.buffers) == 1 and self._packed():  # records one after another, all of one size
            size = int(self.sizes[0])
            whole = self.buffers[0][int(self.offsets[0]):int(self.offsets[0]) + n * size]
            return whole.reshape(n, size)[:, start:start + length].copy()
        out = np.empty((n, length), np.uint8)
        windows = [np.lib.stride_tricks.sliding_window_view(buf, length) for buf in self.buffers]
        offs = self.offsets + start
        # records come in runs from one buffer (a chunk); copy run by run
        cuts = np.flatnonzero(np.diff(self.buffer_index)) + 1
        if cuts.shape[0] < 4 * len(self.buffers):
            bounds = [0, *cuts.tolist(), n]
            for i, j in itertools.pairwise(bounds):
                out[i:j] = windows[int(self.buffer_index[i])][offs[i:j]]
        else:
            for b, window in enumerate(windows):
                sel = np.flatnonzero(self.buffer_index == b)
                out[sel] = window[offs[sel]]
        return out

    def _packed(self) -> bool:
        """Whether the records are of one size and follow each other in their buffer (records joined)."""
        n, size = self.sizes.shape[0], int(self.sizes[0])
        if n == 1:
            return True
        if int(self.offsets[-1] - self.offsets[0]) != (n - 1) * size:  # (records among others: a chunk's)
            return False
        return bool(np.all(self.sizes == size) and np.all(np.diff(self.offsets) == size))


Take = Callable[[str, RawRecords], T]
"""What a bag's reader does with each buffer's records of a topic while that buffer is in memory.

``take(topic, records) -> part``: decode them, or copy them out.
"""

__all__ = ["RawRecords", "Take"]
