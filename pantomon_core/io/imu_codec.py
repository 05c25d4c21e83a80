"""Accelerometer samples on the wire, ROS-free: the one ``sensor_msgs/Imu`` codec of the bags and the nodes.

It also encodes and decodes the optional batched stream.

Per-sample ``sensor_msgs/Imu`` messages are the default and what any accelerometer driver publishes. Building and
parsing them as Python message objects costs tens of microseconds each, which is most of a node's CPU at 1 kHz and
most of the time of reading a bag; so :class:`ImuEncoder` patches stamps and accelerations into a template record
(:class:`pantomon_core.io.cdr.ImuLayout`, the same CDR as rclpy's and rosbags'), and :func:`decode_imu` views stamps
and accelerations out of records of that fixed layout with numpy. A record of another layout (big-endian, another
writer's padding, a damaged one) goes to the caller's ``fallback`` deserialiser (rclpy's in the nodes, rosbags' for
a bag), or is counted as invalid.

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
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from pantomon_core.io.cdr import (
    ACCEL,
    ACCEL_FROM_END,
    CDR_LE,
    CDR_LE_REPRESENTATION,
    IMU_HEAD,
    IMU_HEAD_DTYPE,
    ImuLayout,
    imu_frame_id,
    imu_record_size,
)
from pantomon_core.io.records import RawRecords
from pantomon_core.typing import FloatArray, IntArray

BoolArray = npt.NDArray[np.bool_]

BATCH_SUFFIX = "/batch"
BATCH_COLUMNS = "sec,nanosec,x,y,z"
NS_PER_S = 1_000_000_000


def batch_topic(imu_topic: str) -> str:
    """The batched stream's topic beside an Imu topic.

    Parameters
    ----------
    imu_topic : str
        The Imu topic.

    Returns
    -------
    str
        ``<imu topic>/batch``.

    Examples
    --------
    >>> batch_topic("/pantograph/accel/frame")
    '/pantograph/accel/frame/batch'
    """
    return imu_topic.rstrip("/") + BATCH_SUFFIX


class ImuSample(NamedTuple):
    """One Imu message as a ``fallback`` deserialiser gives it.

    Parameters
    ----------
    frame_id : str
        ``header.frame_id``.
    sec : int
        ``header.stamp.sec``, s.
    nanosec : int
        ``header.stamp.nanosec``, ns.
    x : float
        ``linear_acceleration.x``, m/s^2.
    y : float
        ``linear_acceleration.y``, m/s^2.
    z : float
        ``linear_acceleration.z``, m/s^2.
    """

    frame_id: str
    sec: int
    nanosec: int
    x: float
    y: float
    z: float


Fallback = Callable[[bytes], ImuSample]
"""A generic deserialiser of one Imu record (rclpy's, rosbags'); it raises for a record it cannot read."""


class ImuEncoder:
    """Serialised ``sensor_msgs/Imu`` records for one frame id.

    Parameters
    ----------
    frame_id : str
        The records' ``header.frame_id``.
    accel_variance : float
        The variance of each acceleration component, m^2/s^4, on the diagonal of its covariance (orientation and
        angular velocity unknown: ``covariance[0] = -1``).
    """

    def __init__(self, frame_id: str, accel_variance: float = 0.0) -> None:
        self.layout = ImuLayout.for_frame_id(frame_id, accel_variance)
        self._frame_id_length = len(frame_id.encode("utf-8")) + 1
        self._rows = np.zeros((0, self.layout.size), np.uint8)

    def encode(self, stamps_ns: IntArray, accel: FloatArray) -> list[bytes]:
        """The records of a block of samples.

        Parameters
        ----------
        stamps_ns : ndarray of int64, shape (n,)
            The stamps, ns since the epoch.
        accel : ndarray of float, shape (n, 3)
            The linear accelerations (x, y, z), m/s^2.

        Returns
        -------
        list of bytes
            One little-endian CDR record per sample; never changed by a later call.

        Notes
        -----
        The samples are patched into template rows kept from the last call: a live node encodes a block of the
        same length each time.
        """
        stamps_ns = np.asarray(stamps_ns, np.int64)
        n = stamps_ns.shape[0]
        if n == 0:
            return []
        size = self.layout.size
        if self._rows.shape[0] != n:
            self._rows = np.tile(np.frombuffer(self.layout.template, np.uint8), (n, 1))
        rows = self._rows
        head = np.empty(n, IMU_HEAD_DTYPE)
        head["representation"], head["options"], head["frame_id_length"] = CDR_LE_REPRESENTATION, 0, \
            self._frame_id_length
        head["sec"], head["nanosec"] = np.divmod(stamps_ns, NS_PER_S)
        rows[:, :IMU_HEAD.size] = head.view(np.uint8).reshape(n, IMU_HEAD.size)
        off = self.layout.accel_offset
        rows[:, off:off + ACCEL.size] = np.ascontiguousarray(accel, "<f8").view(np.uint8).reshape(n, ACCEL.size)
        blob = rows.tobytes()
        return [blob[i:i + size] for i in range(0, n * size, size)]


@dataclass(frozen=True)
class Decoded:
    """Samples decoded from raw records.

    Parameters
    ----------
    stamps_s : ndarray of float, shape (m,)
        Header stamps, s, as ``sec + nanosec * 1e-9`` (the same floats live and offline).
    stamps_ns : ndarray of int64, shape (m,)
        Header stamps, ns.
    xyz : ndarray of float, shape (m, 3)
        Linear acceleration, m/s^2.
    invalid : int
        Records (or batched messages) that could not be decoded and are left out.
    frame_id : str
        The first decoded record's frame id ("" for the batched stream).
    valid : ndarray of bool, shape (n,), or None
        Which of the ``n`` records were decoded, in their order; None when all were.
    problem : str
        Why the first invalid record was refused ("" when none was; ``valid`` says which it was).
    """

    stamps_s: FloatArray
    stamps_ns: IntArray
    xyz: FloatArray
    invalid: int = 0
    frame_id: str = ""
    valid: BoolArray | None = None
    problem: str = ""

    @classmethod
    def empty(cls, invalid: int = 0, problem: str = "") -> Decoded:
        """No samples.

        Parameters
        ----------
        invalid : int
            The records or messages refused.
        problem : str
            Why the first was.

        Returns
        -------
        Decoded
            No samples, ``invalid`` and ``problem`` as given.
        """
        return cls(np.zeros(0), np.zeros(0, np.int64), np.zeros((0, 3)), invalid, "", None, problem)


def decode_imu(records: RawRecords | Sequence[bytes], fallback: Fallback | None = None, *,
               fixed_layout: bool = True) -> Decoded:
    """Decode serialised ``sensor_msgs/Imu`` records (CDR), in their order.

    Parameters
    ----------
    records : RawRecords or sequence of bytes
        The records (a bag topic's, or a block a node took).
    fallback : callable, optional
        Deserialiser of a record not of the fixed little-endian layout; without one such a record is invalid.
    fixed_layout : bool
        False sends every record to ``fallback`` (the reference the benchmark compares with).

    Returns
    -------
    Decoded
        The samples of the records that could be decoded; ``invalid`` counts the others.

    Notes
    -----
    Records of the fixed little-endian layout (:class:`pantomon_core.io.cdr.ImuLayout`; any frame id: records are
    grouped by size) are viewed with numpy, without Python work per record; only the others cost a call of
    ``fallback`` each.
    """
    recs = records if isinstance(records, RawRecords) else RawRecords.from_blobs(range(len(records)), records)
    n = len(recs)
    if n == 0:
        return Decoded.empty()
    uniform = _view_uniform(recs) if fixed_layout else None
    if uniform is not None:
        return _decoded(*uniform, _frame_id(recs, 0))
    sec = np.zeros(n, np.int64)
    nsec = np.zeros(n, np.int64)
    xyz = np.zeros((n, 3))
    fixed = _view_fixed(recs, sec, nsec, xyz) if fixed_layout else np.zeros(n, bool)
    if fixed.all():
        return _decoded(sec, nsec, xyz, _frame_id(recs, 0))
    good = fixed.copy()
    frame_ids: dict[int, str] = {}
    problem = ""
    for i in np.flatnonzero(~fixed).tolist():
        if fallback is None:
            problem = problem or f"not a little-endian CDR sensor_msgs/Imu of {int(recs.sizes[i])} bytes"
            continue
        try:
            sample = fallback(recs.blob(i))
        except Exception as exc:  # a deserialiser of any kind: the record is counted, its reason kept
            problem = problem or f"{type(exc).__name__}: {exc}"
            continue
        frame_ids[i] = sample.frame_id
        sec[i], nsec[i], xyz[i] = sample.sec, sample.nanosec, (sample.x, sample.y, sample.z)
        good[i] = True
    invalid = int(n - np.count_nonzero(good))
    decoded_first = int(np.argmax(good))
    if not good.any():
        frame_id = ""
    else:
        frame_id = frame_ids[decoded_first] if decoded_first in frame_ids else _frame_id(recs, decoded_first)
    if invalid:
        sec, nsec, xyz = sec[good], nsec[good], xyz[good]
    return _decoded(sec, nsec, xyz, frame_id, invalid, good if invalid else None, problem)


def _decoded(sec: IntArray, nsec: IntArray, xyz: FloatArray, frame_id: str, invalid: int = 0,
             valid: BoolArray | None = None, problem: str = "") -> Decoded:
    return Decoded(sec + nsec * 1e-9, sec * NS_PER_S + nsec, xyz, invalid, frame_id, valid, problem)


def _view_uniform(recs: RawRecords) -> tuple[IntArray, IntArray, FloatArray] | None:
    """``(sec, nanosec, xyz)`` of records all of one fixed little-endian layout, or None when they are not.

    That is one frame id's length: the usual case, a topic's records.
    """
    size = int(recs.sizes[0])
    if size < IMU_HEAD.size or not np.all(recs.sizes == size):
        return None
    head = recs.columns(0, IMU_HEAD.size).view(IMU_HEAD_DTYPE).reshape(-1)
    length = head["frame_id_length"]
    first = int(length[0])
    if (first == 0 or imu_record_size(first) != size or not np.all(length == first)
            or not np.all(head["representation"] == CDR_LE_REPRESENTATION)):
        return None
    xyz = recs.columns(size - ACCEL_FROM_END, ACCEL.size).view("<f8").reshape(-1, 3)
    return head["sec"].astype(np.int64), head["nanosec"].astype(np.int64), xyz


def _view_fixed(recs: RawRecords, sec: IntArray, nsec: IntArray, xyz: FloatArray) -> BoolArray:
    """Fill ``sec``, ``nsec`` and ``xyz`` for the records of the fixed little-endian layout, viewed with numpy.

    Returns which records those are.
    """
    n = len(recs)
    rows = np.flatnonzero(recs.sizes >= IMU_HEAD.size)
    part = recs if rows.shape[0] == n else recs.select(rows)
    head = part.columns(0, IMU_HEAD.size).view(IMU_HEAD_DTYPE).reshape(-1)
    length = head["frame_id_length"].astype(np.int64)
    ok = (head["representation"] == CDR_LE_REPRESENTATION) & (length > 0) & (part.sizes == imu_record_size(length))
    fixed = np.zeros(n, bool)
    fixed[rows[ok]] = True
    sec[rows[ok]], nsec[rows[ok]] = head["sec"][ok], head["nanosec"][ok]
    for size in np.unique(recs.sizes[fixed]).tolist():
        # records of one size have one layout (their frame ids differ at most within the alignment padding)
        at = np.flatnonzero(fixed & (recs.sizes == size))
        xyz[at] = recs.select(at).columns(size - ACCEL_FROM_END, ACCEL.size).view("<f8").reshape(-1, 3)
    return fixed


def _frame_id(recs: RawRecords, i: int) -> str:
    """Record ``i``'s frame id, read from the fixed layout."""
    raw = recs.blob(i)
    found = imu_frame_id(raw)
    if found is not None:
        return found
    (_, _, _, length) = IMU_HEAD.unpack_from(raw)
    return raw[IMU_HEAD.size:IMU_HEAD.size + max(length - 1, 0)].decode("utf-8", "replace")


def encode_batch(stamps_ns: IntArray, accel: FloatArray) -> tuple[list[tuple[str, int, int]], list[float]]:
    """A block of samples as a batched stream's message.

    Parameters
    ----------
    stamps_ns : ndarray of int64, shape (n,)
        The stamps, ns since the epoch.
    accel : ndarray of float, shape (n, 3)
        The linear accelerations (x, y, z), m/s^2.

    Returns
    -------
    dims : list of (str, int, int)
        The ``Float64MultiArray`` layout's dims, ``(label, size, stride)``.
    data : list of float, length 5 n
        The rows ``[sec, nanosec, x, y, z]``, row-major.
    """
    stamps_ns = np.asarray(stamps_ns, np.int64)
    n = int(stamps_ns.shape[0])
    rows = np.empty((n, 5))
    rows[:, 0] = stamps_ns // NS_PER_S
    rows[:, 1] = stamps_ns % NS_PER_S
    rows[:, 2:] = accel
    return [("samples", n, 5 * n), (BATCH_COLUMNS, 5, 5)], rows.reshape(-1).tolist()


_U32 = struct.Struct("<I")
_DIM_SIZES = struct.Struct("<II")
"""``MultiArrayDimension.size`` and ``stride``."""
_MULTI_ARRAY_MAX_DIMS = 64


def decode_float64_multi_array(raw: bytes) -> tuple[list[tuple[str, int, int]], list[float]] | None:
    """The layout and data of a serialised ``std_msgs/Float64MultiArray``.

    Parameters
    ----------
    raw : bytes
        The record, in the plain little-endian CDR of rclpy's serialiser.

    Returns
    -------
    tuple of (list of (str, int, int), list of float), or None
        The layout's dims ``(label, size, stride)`` and the data; None for anything but that plain layout
        (another encoding, trailing bytes, a label not UTF-8, implausible sizes): the caller then uses rclpy's
        deserialiser, which decides.
    """
    start = len(CDR_LE)
    if len(raw) < start + 3 * _U32.size or raw[:start] != CDR_LE:
        return None

    def aligned(pos: int, to: int) -> int:  # CDR aligns relative to the data after the encapsulation
        return pos + (-(pos - start) % to)

    try:
        (n_dims,) = _U32.unpack_from(raw, start)
        if n_dims > _MULTI_ARRAY_MAX_DIMS:
            return None
        pos = start + _U32.size
        dims = []
        for _ in range(n_dims):
            (n_chars,) = _U32.unpack_from(raw, pos)
            pos += _U32.size
            end = pos + n_chars
            if n_chars == 0 or end > len(raw) or raw[end - 1] != 0:
                return None
            label = raw[pos:end - 1].decode("utf-8")
            pos = aligned(end, _U32.size)
            size, stride = _DIM_SIZES.unpack_from(raw, pos)
            pos += _DIM_SIZES.size
            dims.append((label, size, stride))
        pos += _U32.size  # layout.data_offset
        (n,) = _U32.unpack_from(raw, pos)
        pos = aligned(pos + _U32.size, 8)
        if pos + 8 * n != len(raw):
            return None
        data = list(struct.unpack_from(f"<{n}d", raw, pos))
    except (struct.error, UnicodeDecodeError):
        return None
    return dims, data


def decode_batch(dims: Sequence[tuple[str, int, int]], data: Sequence[float] | FloatArray) -> Decoded:
    """The samples of a batched stream's message.

    Parameters
    ----------
    dims : sequence of (str, int, int)
        The message's layout dims, ``(label, size, stride)``.
    data : sequence of float or ndarray of float, shape (5 n,)
        Its data: rows ``[sec, nanosec, x, y, z]`` (accelerations in m/s^2).

    Returns
    -------
    Decoded
        The samples; a message of another layout, or of non-finite values, is invalid (``invalid == 1``, no
        samples, ``problem`` saying why).
    """
    if len(dims) != 2 or dims[1][0] != BATCH_COLUMNS or dims[1][1] != 5:
        return Decoded.empty(1, "not the batched stream's layout")
    n = int(dims[0][1])
    arr = np.asarray(data, float)
    if arr.shape != (5 * n,) or not np.all(np.isfinite(arr)):
        return Decoded.empty(1, "data of another length, or not finite")
    rows = arr.reshape(n, 5)
    sec = rows[:, 0].astype(np.int64)
    nsec = rows[:, 1].astype(np.int64)
    if np.any(rows[:, 0] != sec) or np.any(rows[:, 1] != nsec) or np.any((nsec < 0) | (nsec >= NS_PER_S)):
        return Decoded.empty(1, "stamps not whole seconds and nanoseconds")
    return _decoded(sec, nsec, rows[:, 2:].copy(), "")


__all__ = ["BATCH_COLUMNS", "BATCH_SUFFIX", "Decoded", "Fallback", "ImuEncoder", "ImuSample",
           "batch_topic", "decode_batch", "decode_float64_multi_array", "decode_imu", "encode_batch"]
