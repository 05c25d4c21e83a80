"""The page's curves as append-only columns, decimated for the screen (never for the analysis), and what a frame
sends of each: only what the page does not have yet.

A curve is a few columns of numbers (a trace's bucket times, minima and maxima; a phase curve's displacements and
velocities). Points are appended at the end and, for a rolling window, dropped at the front; the last point may
still change (a trace's bucket still filling). A curve that has to be drawn anew (a new test, or a decimation
twice as coarse) gets a new revision. :meth:`Curve.delta` is what a frame carries of it: from the first point
that may have changed since the last frame, with the absolute index of the first point kept, so that the page
applies it whatever it dropped or was sent before (:data:`pantomon_core.console.protocol.PROTOCOL`).

Two decimations, both in O(new samples) per block:

- :class:`MinMaxCurve`: each bucket of ``bucket_s`` holds the smallest and largest sample in it (a trace drawn as
  its envelope keeps every peak whatever the screen's resolution); when a growing test passes ``max_points``
  buckets, pairs of buckets merge and the bucket doubles.
- :class:`PointCurve`: every ``stride``-th point (a phase curve sampled far more densely than it turns); past
  ``max_points`` every other point goes and the stride doubles.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from pantomon_core.typing import FloatArray


def rounded(values: FloatArray, decimals: int) -> list[float | None]:
    """``values`` rounded for the page (short JSON numbers), non-finite ones as null."""
    out: list[float | None] = np.round(np.asarray(values, float), decimals).tolist()
    if not np.isfinite(values).all():
        out = [None if v is None or not math.isfinite(v) else v for v in out]
    return out


class Curve:
    """Columns of a curve: ``names`` with their rounding (decimals), points kept from absolute index ``offset``.

    Attributes:
        rev: the revision; a new one means the page draws the curve anew from :attr:`offset`.
        offset: how many points were ever dropped at the front (the absolute index of the first point kept).
        meta: what the page needs to label the curve (e.g. the time origin); sent with every delta.
    """

    def __init__(self, names: Sequence[str], decimals: Sequence[int], capacity: int = 1024) -> None:
        self.names = tuple(names)
        self.decimals = tuple(decimals)
        self._cols = np.empty((len(self.names), capacity))
        self._n = 0
        self.rev = 0
        self.offset = 0
        self.meta: dict[str, Any] = {}
        self.version = 0
        """Counts every change (a sender skips a curve whose version it has sent)."""
        self._stable_from_end = 0  # how many of the last points may still change

    def __len__(self) -> int:
        return self._n

    def column(self, name: str) -> FloatArray:
        return self._cols[self.names.index(name), :self._n]

    @property
    def stable_end(self) -> int:
        """The absolute index up to which points no longer change."""
        return self.offset + self._n - self._stable_from_end

    def clear(self, **meta: Any) -> None:
        """Empty, with a new revision (the page drops what it has) and ``meta``."""
        self._n = 0
        self.offset = 0
        self.rev += 1
        self.version += 1
        self.meta = dict(meta)
        self._stable_from_end = 0

    def replace(self, columns: Sequence[FloatArray], **meta: Any) -> None:
        """The whole curve at once (a model's curve, a final trajectory), with a new revision."""
        self.clear(**meta)
        self._append(np.vstack([np.asarray(c, float) for c in columns]) if columns and len(columns[0]) else None)

    def _append(self, block: FloatArray | None) -> None:
        if block is None or block.shape[1] == 0:
            return
        k = block.shape[1]
        if self._n + k > self._cols.shape[1]:
            grown = np.empty((self._cols.shape[0], max(2 * self._cols.shape[1], self._n + k)))
            grown[:, :self._n] = self._cols[:, :self._n]
            self._cols = grown
        self._cols[:, self._n:self._n + k] = block
        self._n += k

    def _append_rows(self, *columns: FloatArray) -> None:
        """Append columns of equal length (no stacking: written into the buffer)."""
        k = int(columns[0].shape[0])
        if self._n + k > self._cols.shape[1]:
            grown = np.empty((self._cols.shape[0], max(2 * self._cols.shape[1], self._n + k)))
            grown[:, :self._n] = self._cols[:, :self._n]
            self._cols = grown
        for i, c in enumerate(columns):
            self._cols[i, self._n:self._n + k] = c
        self._n += k

    def _drop_front(self, k: int) -> None:
        if k <= 0:
            return
        k = min(k, self._n)
        self._cols[:, :self._n - k] = self._cols[:, k:self._n]
        self._n -= k
        self.offset += k

    def delta(self, since_rev: int | None, since_end: int) -> dict[str, Any]:
        """The curve from absolute index ``since_end`` on (everything if ``since_rev`` is not its revision)."""
        start = since_end if since_rev == self.rev else self.offset
        start = min(max(start, self.offset), self.offset + self._n)
        part = self._cols[:, start - self.offset:self._n]
        return {"rev": self.rev, "offset": self.offset, "from": start, "meta": self.meta,
                "cols": [rounded(part[i], d) for i, d in enumerate(self.decimals)]}


class MinMaxCurve(Curve):
    """A trace as its envelope: per bucket of ``bucket_s`` its start (s from ``t0``), smallest and largest sample.

    ``window_s``: keep only the buckets of the newest ``window_s`` (a rolling view between tests); else a growing
    view whose buckets double past ``max_points``.
    """

    def __init__(self, bucket_s: float, max_points: int, window_s: float | None = None, value_decimals: int = 4
                 ) -> None:
        super().__init__(("t_s", "low", "high"), (3, value_decimals, value_decimals), capacity=2 * max_points + 8)
        self.base_bucket_s = bucket_s
        self.bucket_s = bucket_s
        self.max_points = max_points
        self.window_s = window_s
        self.t0: float | None = None
        self._last_index: int | None = None

    def start(self, t0: float, **meta: Any) -> None:
        """Empty, buckets counted from ``t0`` (s, the stamps' clock); ``meta["mode"]``: ``idle`` (a rolling
        window) or ``test`` (growing)."""
        meta.setdefault("mode", "idle" if self.window_s is not None else "test")
        self.bucket_s = self.base_bucket_s
        self.t0 = t0
        self._last_index = None
        self.clear(t0=t0, bucket_s=self.bucket_s, **meta)

    def add(self, t_s: FloatArray, y: FloatArray) -> None:
        """Samples (stamps ``t_s``, s, non-decreasing; values ``y``); those before the last bucket are ignored."""
        t = np.asarray(t_s, float)
        if t.size == 0:
            return
        t0 = self.t0
        if t0 is None:
            t0 = float(t[0])
            self.start(t0)
        values = np.asarray(y, float)
        idx = np.floor((t - t0) / self.bucket_s).astype(np.int64)
        if self._last_index is not None and idx[0] < self._last_index:
            first = int(np.searchsorted(idx, self._last_index)) if idx[-1] >= idx[0] else 0
            keep = slice(first, None) if first else idx >= self._last_index
            idx, values = idx[keep], values[keep]
            if idx.size == 0:
                return
        changes = idx[1:] != idx[:-1]
        if np.any(idx[1:][changes] < idx[:-1][changes]):  # stamps out of order (rare): sorted first
            sort = np.argsort(idx, kind="stable")
            idx, values = idx[sort], values[sort]
            changes = idx[1:] != idx[:-1]
        starts = np.flatnonzero(np.concatenate(([True], changes)))
        low = np.minimum.reduceat(values, starts)
        high = np.maximum.reduceat(values, starts)
        index = idx[starts]
        if self._last_index is not None and self._n and index[0] == self._last_index:
            last = self._n - 1
            self._cols[1, last] = min(self._cols[1, last], low[0])
            self._cols[2, last] = max(self._cols[2, last], high[0])
            index, low, high = index[1:], low[1:], high[1:]
        if index.size:
            self._append_rows(index * self.bucket_s, low, high)
            self._last_index = int(index[-1])
        self._stable_from_end = 1
        self.version += 1
        if self.window_s is not None:
            t_col = self._cols[0, :self._n]
            self._drop_front(int(np.searchsorted(t_col, t_col[-1] - self.window_s, side="left")))
        elif self._n > self.max_points:
            self._coarsen()

    def _coarsen(self) -> None:
        """Merge pairs of buckets: the bucket doubles (a new revision: the page draws it anew)."""
        cols = self._cols[:, :self._n]
        pair = np.floor(cols[0] / (2 * self.bucket_s) + 1e-9).astype(np.int64)
        starts = np.concatenate([[0], np.flatnonzero(np.diff(pair)) + 1])
        merged = np.vstack([pair[starts] * 2 * self.bucket_s, np.minimum.reduceat(cols[1], starts),
                            np.maximum.reduceat(cols[2], starts)])
        self.bucket_s *= 2
        self._last_index = int(pair[-1])
        meta = {**self.meta, "bucket_s": self.bucket_s}
        self.clear(**meta)
        self._append(merged)
        self._stable_from_end = 1


class PointCurve(Curve):
    """A curve sampled densely (a phase curve at the sample rate): every ``stride``-th point kept, at most
    ``max_points`` (past them, every other one and the stride doubles)."""

    def __init__(self, names: Sequence[str], decimals: Sequence[int], stride: int, max_points: int) -> None:
        super().__init__(names, decimals, capacity=max_points + 8)
        self.base_stride = max(1, stride)
        self.stride = self.base_stride
        self.max_points = max_points
        self._seen = 0

    def restart(self, stride: int | None = None, **meta: Any) -> None:
        self.base_stride = max(1, stride) if stride is not None else self.base_stride
        self.stride = self.base_stride
        self._seen = 0
        self.clear(**meta)

    def add(self, *columns: FloatArray) -> None:
        """Points (one array per column, equal lengths)."""
        n = int(np.asarray(columns[0]).shape[0])
        if n == 0:
            return
        first = (-self._seen) % self.stride  # the first of these points whose count is a multiple of the stride
        self._seen += n
        if first < n:
            self._append_rows(*(np.asarray(c, float)[first::self.stride] for c in columns))
            self.version += 1
        if self._n > self.max_points:
            kept = self._cols[:, :self._n][:, ::2].copy()
            self.stride *= 2
            self.clear(**{**self.meta, "stride": self.stride})
            self._append(kept)


__all__ = ["Curve", "MinMaxCurve", "PointCurve", "rounded"]
