"""The little-endian CDR layouts of the two messages pantomon reads and writes in bulk, and its message types' names.

The layouts are XCDR1's, the encoding rclpy and rosbag2 write, of ``sensor_msgs/Imu`` and ``std_msgs/String``.
An Imu record's layout is fixed once its frame id is known, so samples are written by patching a template and read
by viewing columns (:mod:`pantomon_core.io.imu_codec`), without one Python object per message; a String is a length
and its bytes. rosbags' typestore (de)serialises the same bytes (the tests compare them), but loading it takes a
fifth of a second, which ``pantomon analyse`` of a bag cannot afford; it is still used for every other message and
for records of another encoding (big-endian).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import NamedTuple, TypeVar

import numpy as np

from pantomon_core.typing import IntArray

IMU_TYPE = "sensor_msgs/msg/Imu"
STRING_TYPE = "std_msgs/msg/String"
FLOAT64_ARRAY_TYPE = "std_msgs/msg/Float64MultiArray"

CDR_LE = b"\x00\x01\x00\x00"
"""The encapsulation header of little-endian CDR: representation 0x0001, options 0."""

IMU_HEAD = struct.Struct("<4siII")
"""The start of an Imu record: encapsulation, ``header.stamp.sec``, ``header.stamp.nanosec``, the length of
``header.frame_id`` with its NUL (the frame id's bytes follow)."""
IMU_HEAD_DTYPE = np.dtype([("representation", ">u2"), ("options", "<u2"), ("sec", "<i4"), ("nanosec", "<u4"),
                           ("frame_id_length", "<u4")])
""":data:`IMU_HEAD` as a numpy record, to view the heads of many records at once."""
IMU_BODY = struct.Struct("<4d9d3d9d3d9d")
"""An Imu record after its frame id (aligned to 8): orientation (x, y, z, w) and its covariance, angular velocity
and its covariance, linear acceleration and its covariance."""
ACCEL_AFTER_STRING = struct.calcsize("<4d9d3d9d")
"""From the first float64 after the frame id to ``linear_acceleration.x`` (200 bytes)."""
SIZE_AFTER_STRING = IMU_BODY.size
"""From the first float64 after the frame id to the end of the record (296 bytes)."""
ACCEL = struct.Struct("<3d")
"""``linear_acceleration`` (x, y, z), m/s^2."""

STRING_HEAD = struct.Struct("<4sI")
"""The start of a String record: encapsulation, the length of ``data`` with its NUL (the bytes follow)."""

CDR_LE_REPRESENTATION = 0x0001
""":data:`CDR_LE`'s representation identifier (big-endian in the header, as every CDR representation id)."""


class ImuHead(NamedTuple):
    """:data:`IMU_HEAD` unpacked.

    Parameters
    ----------
    encapsulation : bytes
        The 4-byte encapsulation header (:data:`CDR_LE` for little-endian CDR).
    sec : int
        ``header.stamp.sec``, s.
    nanosec : int
        ``header.stamp.nanosec``, ns.
    frame_id_length : int
        The length of ``header.frame_id`` in bytes, its NUL included.
    """

    encapsulation: bytes
    sec: int
    nanosec: int
    frame_id_length: int


ACCEL_FROM_END = SIZE_AFTER_STRING - ACCEL_AFTER_STRING
"""From ``linear_acceleration.x`` to the end of an Imu record (96 bytes): its offset is the record's size less this."""

Length = TypeVar("Length", int, IntArray)


def aligned_after_string(frame_id_bytes: Length) -> Length:
    """The offset of the first float64 after an Imu record's header.

    Parameters
    ----------
    frame_id_bytes : int or ndarray of int64, shape (n,)
        The length of the frame id in bytes, its NUL included.

    Returns
    -------
    int or ndarray of int64, shape (n,)
        The byte offset in the record, as ``frame_id_bytes`` is given.

    Notes
    -----
    CDR aligns a float64 to 8 bytes relative to the data after the 4-byte encapsulation header.
    """
    data = len(CDR_LE)
    after = IMU_HEAD.size - data + frame_id_bytes
    return data + -(-after // 8) * 8


def imu_record_size(frame_id_bytes: Length) -> Length:
    """The size of an Imu record.

    Parameters
    ----------
    frame_id_bytes : int or ndarray of int64, shape (n,)
        The length of the record's frame id in bytes, its NUL included.

    Returns
    -------
    int or ndarray of int64, shape (n,)
        The record's size in bytes, as ``frame_id_bytes`` is given.
    """
    return aligned_after_string(frame_id_bytes) + SIZE_AFTER_STRING


@dataclass(frozen=True)
class ImuLayout:
    """Where the stamp and linear acceleration sit in a serialised Imu record of a given frame id.

    Parameters
    ----------
    size : int
        The record's size, bytes.
    template : bytes
        The record with zero stamp and acceleration (unknown orientation and angular velocity:
        ``covariance[0] = -1``; the acceleration variance on the diagonal of its covariance).
    accel_offset : int
        The byte offset of ``linear_acceleration.x`` in the record (:data:`ACCEL` follows).
    """

    size: int
    template: bytes
    accel_offset: int

    @classmethod
    def for_frame_id(cls, frame_id: str, accel_variance: float = 0.0) -> ImuLayout:
        """The layout of the records of one frame id.

        Parameters
        ----------
        frame_id : str
            The records' ``header.frame_id``.
        accel_variance : float
            The variance of each acceleration component, m^2/s^4, on the diagonal of the template's covariance.

        Returns
        -------
        ImuLayout
            The layout, with its template record.
        """
        name = frame_id.encode("utf-8") + b"\x00"
        first_double = aligned_after_string(len(name))
        head = IMU_HEAD.pack(CDR_LE, 0, 0, len(name)) + name
        head += bytes(first_double - len(head))
        unknown = (-1.0, *([0.0] * 8))
        v = accel_variance
        body = IMU_BODY.pack(0.0, 0.0, 0.0, 1.0, *unknown, 0.0, 0.0, 0.0, *unknown, 0.0, 0.0, 0.0,
                             v, 0, 0, 0, v, 0, 0, 0, v)
        template = head + body
        return cls(size=len(template), template=template, accel_offset=first_double + ACCEL_AFTER_STRING)


def imu_frame_id(raw: bytes | memoryview) -> str | None:
    """The frame id of a little-endian Imu record.

    Parameters
    ----------
    raw : bytes or memoryview
        The serialised record.

    Returns
    -------
    str or None
        The frame id; None when the record is not a little-endian Imu record (another encoding, cut short, a
        length that does not fit the record's size, no NUL).
    """
    if len(raw) < IMU_HEAD.size:
        return None
    head = ImuHead._make(IMU_HEAD.unpack_from(raw))
    n = head.frame_id_length
    if head.encapsulation[:2] != CDR_LE[:2] or n == 0 or len(raw) != imu_record_size(n):
        return None
    name = bytes(raw[IMU_HEAD.size:IMU_HEAD.size + n])
    if name[-1:] != b"\x00":
        return None
    return name[:-1].decode("utf-8", "replace")


def encode_string(text: str) -> bytes:
    """A ``std_msgs/String`` record.

    Parameters
    ----------
    text : str
        The message's ``data``.

    Returns
    -------
    bytes
        The little-endian CDR record.
    """
    data = text.encode("utf-8") + b"\x00"
    return STRING_HEAD.pack(CDR_LE, len(data)) + data


def decode_string(raw: bytes | memoryview) -> str | None:
    """The text of a little-endian ``std_msgs/String`` record.

    Parameters
    ----------
    raw : bytes or memoryview
        The serialised record.

    Returns
    -------
    str or None
        The message's ``data``; None when the record is not a little-endian String record (another encoding,
        cut short, a length that does not fit, no NUL, not UTF-8).

    Examples
    --------
    >>> decode_string(encode_string("start")), decode_string(bytes(4))
    ('start', None)
    """
    data = bytes(raw)
    if len(data) < STRING_HEAD.size + 1:
        return None
    encapsulation, n = STRING_HEAD.unpack_from(data)
    end = STRING_HEAD.size + n
    # the record may end with up to 3 bytes of alignment padding
    if encapsulation[:2] != CDR_LE[:2] or n == 0 or not end <= len(data) <= end + 3 or data[end - 1] != 0:
        return None
    try:
        return data[STRING_HEAD.size:end - 1].decode("utf-8")
    except UnicodeDecodeError:
        return None


__all__ = ["ACCEL", "ACCEL_AFTER_STRING", "ACCEL_FROM_END", "CDR_LE", "CDR_LE_REPRESENTATION", "FLOAT64_ARRAY_TYPE",
           "IMU_BODY", "IMU_HEAD", "IMU_HEAD_DTYPE", "IMU_TYPE", "SIZE_AFTER_STRING", "STRING_HEAD", "STRING_TYPE",
           "ImuHead", "ImuLayout", "aligned_after_string", "decode_string", "encode_string", "imu_frame_id",
           "imu_record_size"]
