"""The little-endian CDR layouts (XCDR1, the encoding rclpy and rosbag2 write) of the two messages pantomon reads and
writes in bulk: ``sensor_msgs/Imu`` and ``std_msgs/String``.

An Imu record's layout is fixed once its frame id is known, so samples are written by patching a template and read
by viewing columns, without one Python object per message; a String is a length and its bytes. rosbags' typestore
(de)serialises the same bytes (the tests compare them), but loading it takes a fifth of a second, which
``pantomon analyse`` of a bag cannot afford; it is still used for every other message and for records of another
encoding (big-endian).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

CDR_LE = b"\x00\x01\x00\x00"
"""The encapsulation header of little-endian CDR."""

_HEADER_BEFORE_STRING = 16
"""Encapsulation (4), stamp sec (4) and nanosec (4), the frame id's length (4)."""
ACCEL_AFTER_STRING = 200
"""From the first float64 after the frame id to linear_acceleration.x: quaternion (32), orientation covariance
(72), angular velocity (24), its covariance (72)."""
SIZE_AFTER_STRING = 296
"""... plus linear acceleration (24) and its covariance (72)."""


def aligned_after_string(frame_id_bytes: int) -> int:
    """Offset of the first float64 after a header whose frame id takes ``frame_id_bytes`` bytes with its NUL (CDR
    aligns to 8 relative to the data after the 4-byte encapsulation header)."""
    end = _HEADER_BEFORE_STRING + frame_id_bytes
    return 4 + -(-(end - 4) // 8) * 8


@dataclass(frozen=True)
class ImuLayout:
    """Where the stamp and linear acceleration sit in a serialised Imu record of a given frame id, and the record
    with zero stamp and acceleration (unknown orientation and angular velocity: ``covariance[0] = -1``; the
    acceleration variance on the diagonal of its covariance)."""

    size: int
    template: bytes
    accel_offset: int  # byte offset of linear_acceleration.x in the record (3 float64 follow)

    @classmethod
    def for_frame_id(cls, frame_id: str, accel_variance: float = 0.0) -> ImuLayout:
        name = frame_id.encode("utf-8") + b"\x00"
        first_double = aligned_after_string(len(name))
        head = CDR_LE + struct.pack("<iiI", 0, 0, len(name)) + name
        head += bytes(first_double - len(head))
        unknown = struct.pack("<9d", -1.0, *([0.0] * 8))
        body = (struct.pack("<4d", 0.0, 0.0, 0.0, 1.0) + unknown + struct.pack("<3d", 0.0, 0.0, 0.0) + unknown
                + struct.pack("<3d", 0.0, 0.0, 0.0)
                + struct.pack("<9d", accel_variance, 0, 0, 0, accel_variance, 0, 0, 0, accel_variance))
        template = head + body
        return cls(size=len(template), template=template, accel_offset=first_double + ACCEL_AFTER_STRING)


def imu_frame_id(raw: bytes | memoryview) -> str | None:
    """The frame id of a little-endian Imu record, or None when the record is not one (another encoding, cut
    short)."""
    data = bytes(raw[:_HEADER_BEFORE_STRING])
    if len(data) < _HEADER_BEFORE_STRING or data[:2] != CDR_LE[:2]:
        return None
    (n,) = struct.unpack_from("<I", data, 12)
    if n == 0 or len(raw) != aligned_after_string(n) + SIZE_AFTER_STRING:
        return None
    name = bytes(raw[_HEADER_BEFORE_STRING:_HEADER_BEFORE_STRING + n])
    if name[-1:] != b"\x00":
        return None
    return name[:-1].decode("utf-8", "replace")


def encode_string(text: str) -> bytes:
    """A ``std_msgs/String`` record."""
    data = text.encode("utf-8") + b"\x00"
    return CDR_LE + struct.pack("<I", len(data)) + data


def decode_string(raw: bytes | memoryview) -> str | None:
    """The text of a little-endian ``std_msgs/String`` record, or None when the record is not one."""
    data = bytes(raw)
    if len(data) < 9 or data[:2] != CDR_LE[:2]:
        return None
    (n,) = struct.unpack_from("<I", data, 4)
    end = 8 + n
    # the record may end with up to 3 bytes of alignment padding
    if n == 0 or not end <= len(data) <= end + 3 or data[end - 1] != 0:
        return None
    try:
        return data[8:end - 1].decode("utf-8")
    except UnicodeDecodeError:
        return None


__all__ = ["ACCEL_AFTER_STRING", "CDR_LE", "SIZE_AFTER_STRING", "ImuLayout", "aligned_after_string",
           "decode_string", "encode_string", "imu_frame_id"]
