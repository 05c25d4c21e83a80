"""Accelerometer samples on the wire, ROS-free (unit-tested without rclpy): ``sensor_msgs/Imu`` records
encoded and decoded with numpy, and the optional batched stream.

Per-sample ``sensor_msgs/Imu`` messages are the default and what any accelerometer driver publishes. Building
and parsing them as Python message objects costs tens of microseconds each, which is most of a node's CPU at
1 kHz; so the plant publishes serialised records patched into a template
(:class:`pantomon_core.io.cdr.ImuLayout`, the same CDR as rclpy's) and the nodes take raw records and view
stamps and accelerations out of them at their fixed offsets. A record of another layout (big-endian, a
different message) falls back to a generic decoder.

The batched stream (``accel_stream: batch``) carries a block of samples per message on ``<imu topic>/batch`` as
``std_msgs/Float64MultiArray``: ``layout.dim = [("samples", n, 5 n), ("sec,nanosec,x,y,z", 5, 5)]`` and one row
``[stamp sec, stamp nanosec, a_x, a_y, a_z]`` per sample (m/s^2, the Imu's ``linear_acceleration``; the stamp's
two integers are exact in float64). It is an option for high rates or large time scales; Imu stays the default.

:func:`decode_float64_multi_array` views a raw ``std_msgs/Float64MultiArray`` (the shaker commands, the batched
stream) without building message objects; anything but the plain little-endian layout is left to rclpy's
deserialiser.
"""

from __future__ import annotations

import struct
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from pantomon_core.io.cdr import ACCEL_AFTER_STRING, CDR_LE, SIZE_AFTER_STRING, ImuLayout, aligned_after_string

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

BATCH_SUFFIX = "/batch"
BATCH_COLUMNS = "sec,nanosec,x,y,z"
_STAMP = np.dtype([("sec", "<i4"), ("nanosec", "<u4")])  # builtin_interfaces/Time in the record


def batch_topic(imu_topic: str) -> str:
    """The batched stream's topic beside an Imu topic."""
    return imu_topic.rstrip("/") + BATCH_SUFFIX


class ImuEncoder:
    """Serialised ``sensor_msgs/Imu`` records for one frame id (unknown orientation and angular velocity,
    ``covariance[0] = -1``; linear acceleration variance on the diagonal)."""

    def __init__(self, frame_id: str, accel_variance: float = 0.0) -> None:
        self.layout = ImuLayout.for_frame_id(frame_id, accel_variance)
        self._rows = np.zeros((0, self.layout.size), np.uint8)

    def encode(self, stamps_ns: IntArray, accel: FloatArray) -> list[bytes]:
        """The records of ``n`` samples: the bytes of :func:`pantomon_core.io.bagio.encode_imu_batch`, patched into
        template rows kept from the last call (a live node encodes a block of the same length each time)."""
        stamps_ns = np.asarray(stamps_ns, np.int64)
        n = stamps_ns.shape[0]
        if n == 0:
            return []
        size = self.layout.size
        if self._rows.shape[0] != n:
            self._rows = np.tile(np.frombuffer(self.layout.template, np.uint8), (n, 1))
        rows = self._rows
        off = self.layout.accel_offset
        stamp = np.empty(n, _STAMP)
        stamp["sec"], stamp["nanosec"] = np.divmod(stamps_ns, 1_000_000_000)
        rows[:, 4:12] = stamp.view(np.uint8).reshape(n, 8)
        rows[:, off:off + 24] = np.ascontiguousarray(accel, "<f8").view(np.uint8).reshape(n, 24)
        blob = rows.tobytes()
        return [blob[i:i + size] for i in range(0, n * size, size)]


@dataclass
class Decoded:
    """Samples decoded from raw records: stamps (s, float, as ``sec + nanosec * 1e-9``), stamps (ns) and
    linear acceleration (n, 3); ``invalid`` records could not be decoded."""

    stamps_s: FloatArray
    stamps_ns: IntArray
    xyz: FloatArray
    invalid: int = 0
    frame_id: str = ""


def _empty(invalid: int = 0) -> Decoded:
    return Decoded(np.zeros(0), np.zeros(0, np.int64), np.zeros((0, 3)), invalid)


def decode_imu(raws: Sequence[bytes], fallback: Callable[[bytes], tuple[int, int, float, float, float]] | None = None
               ) -> Decoded:
    """Decode raw Imu records (CDR). Records of the fixed little-endian layout are viewed with numpy (a block of
    records of one size, the usual case, without any Python work per record); others go through ``fallback``
    (``raw -> (sec, nanosec, x, y, z)``, e.g. rclpy's deserialiser) or count as invalid."""
    if not raws:
        return _empty()
    sizes = set(map(len, raws))
    if len(sizes) == 1:
        (size,) = sizes
        block = np.frombuffer(b"".join(raws), np.uint8).reshape(len(raws), size)
        if size >= 16:
            n_id = int.from_bytes(bytes(block[0, 12:16]), "little")
            ids = block[:, 12:16].copy().view("<u4").reshape(-1)
            if (size == aligned_after_string(n_id) + SIZE_AFTER_STRING and np.all(ids == n_id)
                    and np.all(block[:, 0] == CDR_LE[0]) and np.all(block[:, 1] == CDR_LE[1])):
                return _view_fixed(block, n_id, bytes(block[0, 16:16 + n_id - 1]))
    return _decode_mixed(raws, fallback)


def _view_fixed(block: npt.NDArray[np.uint8], n_id: int, frame_id: bytes) -> Decoded:
    """Stamps and accelerations of records of one fixed layout, ``block`` (n, size)."""
    off = aligned_after_string(n_id) + ACCEL_AFTER_STRING
    sec = block[:, 4:8].copy().view("<i4").reshape(-1).astype(np.int64)
    nsec = block[:, 8:12].copy().view("<u4").reshape(-1).astype(np.int64)
    xyz = block[:, off:off + 24].copy().view("<f8").reshape(-1, 3)
    stamps_s = sec + nsec * 1e-9  # as pantomon_core.io.bagio reads a bag's records: the same floats live and offline
    return Decoded(stamps_s, sec * 1_000_000_000 + nsec, xyz, 0, frame_id.decode("utf-8", "replace"))


def _decode_mixed(raws: Sequence[bytes], fallback: Callable[[bytes], tuple[int, int, float, float, float]] | None
                  ) -> Decoded:
    """Records of several sizes or encodings: grouped by layout, the others through ``fallback``."""
    groups: dict[int, list[int]] = {}
    other: list[int] = []
    for i, raw in enumerate(raws):
        ok = len(raw) >= 16 and raw[:2] == CDR_LE[:2]
        if ok:
            n_id = int.from_bytes(raw[12:16], "little")
            ok = len(raw) == aligned_after_string(n_id) + SIZE_AFTER_STRING
        if ok:
            groups.setdefault(n_id, []).append(i)
        else:
            other.append(i)
    n = len(raws)
    sec = np.zeros(n, np.int64)
    nsec = np.zeros(n, np.int64)
    xyz = np.zeros((n, 3))
    good = np.zeros(n, bool)
    frame_id = ""
    for n_id, idx in groups.items():
        size = aligned_after_string(n_id) + SIZE_AFTER_STRING
        block = np.frombuffer(b"".join(raws[i] for i in idx), np.uint8).reshape(len(idx), size)
        part = _view_fixed(block, n_id, raws[idx[0]][16:16 + n_id - 1])
        sec[idx] = part.stamps_ns // 1_000_000_000
        nsec[idx] = part.stamps_ns % 1_000_000_000
        xyz[idx] = part.xyz
        good[idx] = True
        frame_id = frame_id or part.frame_id
    invalid = 0
    for i in other:
        if fallback is None:
            invalid += 1
            continue
        try:
            s, ns, x, y, z = fallback(raws[i])
        except Exception:
            invalid += 1
            continue
        sec[i], nsec[i], xyz[i] = s, ns, (x, y, z)
        good[i] = True
    if not good.all():
        sec, nsec, xyz = sec[good], nsec[good], xyz[good]
    stamps_s = sec + nsec * 1e-9
    return Decoded(stamps_s, sec * 1_000_000_000 + nsec, xyz, invalid, frame_id)


def encode_batch(stamps_ns: IntArray, accel: FloatArray) -> tuple[list[tuple[str, int, int]], list[float]]:
    """The batched stream's layout dims ``(label, size, stride)`` and row-major data for a block of samples."""
    stamps_ns = np.asarray(stamps_ns, np.int64)
    n = int(stamps_ns.shape[0])
    rows = np.empty((n, 5))
    rows[:, 0] = stamps_ns // 1_000_000_000
    rows[:, 1] = stamps_ns % 1_000_000_000
    rows[:, 2:] = accel
    return [("samples", n, 5 * n), (BATCH_COLUMNS, 5, 5)], rows.reshape(-1).tolist()


def decode_float64_multi_array(raw: bytes) -> tuple[list[tuple[str, int, int]], list[float]] | None:
    """``(layout dims (label, size, stride), data)`` of a serialised ``std_msgs/Float64MultiArray`` in the plain
    little-endian CDR of rclpy's serialiser, or None for anything else (another encoding, trailing bytes, a
    label not UTF-8, implausible sizes): the caller then uses rclpy's deserialiser, which decides."""
    if len(raw) < 16 or raw[:4] != b"\x00\x01\x00\x00":
        return None
    try:
        (n_dims,) = struct.unpack_from("<I", raw, 4)
        if n_dims > 64:
            return None
        pos = 8
        dims = []
        for _ in range(n_dims):
            (n_chars,) = struct.unpack_from("<I", raw, pos)
            pos += 4
            end = pos + n_chars
            if n_chars == 0 or end > len(raw) or raw[end - 1] != 0:
                return None
            label = raw[pos:end - 1].decode("utf-8")
            pos = end + (-(end - 4) % 4)
            size, stride = struct.unpack_from("<II", raw, pos)
            pos += 8
            dims.append((label, size, stride))
        (n,) = struct.unpack_from("<I", raw, pos + 4)  # after layout.data_offset
        pos += 8
        pos += -(pos - 4) % 8
        if pos + 8 * n != len(raw):
            return None
        data = list(struct.unpack_from(f"<{n}d", raw, pos))
    except (struct.error, UnicodeDecodeError):
        return None
    return dims, data


def decode_batch(dims: Sequence[tuple[str, int, int]], data: Sequence[float] | FloatArray) -> Decoded:
    """Samples from a batched message; a message of another layout, or non-finite values, is invalid
    (``Decoded.invalid == 1``, no samples)."""
    if len(dims) != 2 or dims[1][0] != BATCH_COLUMNS or dims[1][1] != 5:
        return _empty(1)
    n = int(dims[0][1])
    arr = np.asarray(data, float)
    if arr.shape != (5 * n,) or not np.all(np.isfinite(arr)):
        return _empty(1)
    rows = arr.reshape(n, 5)
    sec = rows[:, 0].astype(np.int64)
    nsec = rows[:, 1].astype(np.int64)
    if np.any(rows[:, 0] != sec) or np.any(rows[:, 1] != nsec) or np.any((nsec < 0) | (nsec >= 1_000_000_000)):
        return _empty(1)
    return Decoded(sec + nsec * 1e-9, sec * 1_000_000_000 + nsec, rows[:, 2:].copy(), 0)
