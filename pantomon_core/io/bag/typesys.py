"""The message definitions of ROS 2 Jazzy (rosbags' typestore), loaded once and only where they are needed.

That is where a message is built or read generically: loading them takes a fifth of a second, which reading a
bag's fixed-layout records never pays.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import TYPE_CHECKING, Any

import numpy as np

from pantomon_core.errors import BagError
from pantomon_core.io.cdr import IMU_TYPE, STRING_TYPE, decode_string
from pantomon_core.io.imu_codec import ImuSample

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

_STORE: list[Typestore] = []


def typestore() -> Typestore:
    """The Jazzy message definitions.

    Returns
    -------
    rosbags.typesys.store.Typestore
        rosbags' typestore of ROS 2 Jazzy, loaded on the first call.
    """
    if not _STORE:
        from rosbags.typesys import Stores, get_typestore

        _STORE.append(get_typestore(Stores.ROS2_JAZZY))
    return _STORE[0]


def imu_message(store: Typestore, sec: int, nanosec: int, frame_id: str, accel: Iterable[float],
                accel_variance: float = 0.0) -> Any:
    """A ``sensor_msgs/Imu`` message with unknown orientation and angular velocity (``covariance[0] = -1``).

    Parameters
    ----------
    store : rosbags.typesys.store.Typestore
        The message definitions (:func:`typestore`).
    sec : int
        ``header.stamp.sec``, s.
    nanosec : int
        ``header.stamp.nanosec``, ns.
    frame_id : str
        ``header.frame_id``.
    accel : iterable of float, length 3
        The linear acceleration (x, y, z), m/s^2.
    accel_variance : float
        The variance of each of its components, m^2/s^4, on the diagonal of its covariance.

    Returns
    -------
    object
        The message, of rosbags' ``sensor_msgs/msg/Imu`` class.
    """
    t = store.types
    ax, ay, az = accel
    unknown = np.zeros(9)
    unknown[0] = -1.0
    return t[IMU_TYPE](
        header=t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec),
                                         frame_id=frame_id),
        orientation=t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
        orientation_covariance=unknown.copy(),
        angular_velocity=t["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
        angular_velocity_covariance=unknown.copy(),
        linear_acceleration=t["geometry_msgs/msg/Vector3"](x=float(ax), y=float(ay), z=float(az)),
        linear_acceleration_covariance=np.diag([accel_variance] * 3).reshape(9),
    )


def imu_sample(raw: bytes) -> ImuSample:
    """One Imu record of any CDR encoding, deserialised by rosbags.

    Parameters
    ----------
    raw : bytes
        The serialised record.

    Returns
    -------
    pantomon_core.io.imu_codec.ImuSample
        Its frame id, stamp and linear acceleration, m/s^2.

    Notes
    -----
    The bags' fallback of :func:`pantomon_core.io.imu_codec.decode_imu`: it raises what rosbags raises for a
    record it cannot read, which the codec counts.
    """
    m: Any = typestore().deserialize_cdr(raw, IMU_TYPE)
    la = m.linear_acceleration
    return ImuSample(str(m.header.frame_id), int(m.header.stamp.sec), int(m.header.stamp.nanosec), float(la.x),
                     float(la.y), float(la.z))


def string_text(raw: bytes) -> str:
    """The text of a ``std_msgs/String`` record of any CDR encoding.

    Parameters
    ----------
    raw : bytes
        The serialised record.

    Returns
    -------
    str
        The message's ``data``.

    Raises
    ------
    BagError
        The record is not a String record rosbags can read (its ``SerdeError`` the cause).

    Notes
    -----
    Little-endian records are read directly (:func:`pantomon_core.io.cdr.decode_string`), others deserialised by
    rosbags.
    """
    text = decode_string(raw)
    if text is not None:
        return text
    store = typestore()
    from rosbags.serde import SerdeError  # (loaded with the typestore)

    try:
        m: Any = store.deserialize_cdr(raw, STRING_TYPE)
    except SerdeError as err:
        raise BagError(f"not a {STRING_TYPE} record: {err}") from err
    return str(m.data)


__all__ = ["imu_message", "imu_sample", "string_text", "typestore"]
