"""The one Imu codec of the bags and the nodes (pantomon_core.io.imu_codec) against the serialisers of rosbags and
rclpy (the independent references), and the batched stream."""

from __future__ import annotations

import numpy as np
import pytest

from pantomon_core.io.bag import imu_message, typestore
from pantomon_core.io.bag.typesys import imu_sample
from pantomon_core.io.cdr import IMU_TYPE
from pantomon_core.io.imu_codec import (
    ImuEncoder,
    ImuSample,
    batch_topic,
    decode_batch,
    decode_float64_multi_array,
    decode_imu,
    encode_batch,
)
from pantomon_core.io.records import RawRecords
from pantomon_core.rig.commands import command_dims

T0 = 1_765_000_000 * 1_000_000_000
STORE = typestore()


def _stamps(n: int, rate_hz: float = 500.0, start_ns: int = T0) -> np.ndarray:
    return start_ns + np.round(np.arange(n) * 1e9 / rate_hz).astype(np.int64)


def test_imu_records_round_trip_and_match_rclpy_serialisation() -> None:
    stamps = _stamps(7)
    acc = np.column_stack([np.arange(7.0), -np.arange(7.0), 9.80665 + 0.01 * np.arange(7)])
    records = ImuEncoder("pantograph_frame_accel", 1e-4).encode(stamps, acc)
    d = decode_imu(records)
    assert d.invalid == 0 and d.frame_id == "pantograph_frame_accel"
    assert np.array_equal(d.stamps_ns, stamps)
    assert np.array_equal(d.xyz, acc)
    assert np.array_equal(d.stamps_s, (stamps // 10**9) + (stamps % 10**9) * 1e-9)
    rclpy_ser = pytest.importorskip("rclpy.serialization")
    from sensor_msgs.msg import Imu

    m = rclpy_ser.deserialize_message(records[3], Imu)
    assert m.header.frame_id == "pantograph_frame_accel" and m.linear_acceleration.z == acc[3, 2]
    assert m.orientation_covariance[0] == -1.0 and m.angular_velocity_covariance[0] == -1.0
    assert decode_imu([rclpy_ser.serialize_message(m)]).stamps_ns[0] == stamps[3]  # (padding bytes may differ)


def test_imu_decoding_mixed_frame_ids_and_garbage() -> None:
    a = ImuEncoder("a").encode(_stamps(2), np.ones((2, 3)))
    b = ImuEncoder("a_much_longer_frame_id").encode(_stamps(2, start_ns=T0 + 10**9), 2 * np.ones((2, 3)))
    d = decode_imu([a[0], b[0], b"\x00\x01\x00\x00garbage", a[1], b[1]])
    assert d.invalid == 1 and d.stamps_ns.shape == (4,)
    assert list(d.xyz[:, 0]) == [1.0, 2.0, 1.0, 2.0]
    assert d.frame_id == "a" and d.valid is not None and d.valid.tolist() == [True, True, False, True, True]
    assert d.problem == "not a little-endian CDR sensor_msgs/Imu of 11 bytes"
    fallback = decode_imu([b"\x00\x00\x00\x00big endian?"],
                          fallback=lambda raw: ImuSample("imu_be", 1, 2, 3.0, 4.0, 5.0))
    assert fallback.invalid == 0 and fallback.stamps_ns[0] == 1_000_000_002 and fallback.frame_id == "imu_be"
    assert fallback.valid is None and fallback.xyz.tolist() == [[3.0, 4.0, 5.0]]
    no_frame = decode_imu([b"\x00\x00be"], fallback=lambda raw: ImuSample("", 1, 2, 3.0, 4.0, 5.0))
    assert no_frame.frame_id == "" and no_frame.invalid == 0  # (a short record: its frame id is the fallback's)

    def refuses(raw: bytes) -> ImuSample:
        raise ValueError("not an Imu")

    refused = decode_imu([a[0], b"\x00\x00\x00\x00big endian?"], fallback=refuses)
    assert refused.invalid == 1 and refused.stamps_ns.tolist() == [_stamps(1)[0]]
    assert refused.problem == "ValueError: not an Imu"


def test_batched_stream_round_trip_and_refusals() -> None:
    stamps = _stamps(5)
    acc = np.random.default_rng(0).normal(size=(5, 3))
    dims, data = encode_batch(stamps, acc)
    d = decode_batch(dims, data)
    assert d.invalid == 0 and np.array_equal(d.stamps_ns, stamps) and np.array_equal(d.xyz, acc)
    assert batch_topic("/pantograph/accel/frame") == "/pantograph/accel/frame/batch"
    assert decode_batch(dims[:1], data).invalid == 1                      # another layout
    assert decode_batch(dims, data[:-1]).invalid == 1                     # truncated
    bad = list(data)
    bad[3] = float("nan")
    assert decode_batch(dims, bad).invalid == 1                           # non-finite
    bad = list(data)
    bad[1] = 0.5                                                          # a fractional nanosecond
    assert decode_batch(dims, bad).invalid == 1


def test_imu_encoder_reuses_its_rows_and_gives_rosbags_serialisation() -> None:
    enc = ImuEncoder("pantograph_head_accel", 2.5e-5)
    rng = np.random.default_rng(1)
    earlier: list[tuple[list[bytes], list[bytes]]] = []
    for i, n in enumerate([10, 10, 3, 10, 1, 10]):
        stamps = _stamps(n, 1000.0, T0 + i * 10**9 - 1)  # nanoseconds carry into the next second
        acc = rng.normal(size=(n, 3))
        got = enc.encode(stamps, acc)
        want = [bytes(STORE.serialize_cdr(imu_message(STORE, s // 10**9, s % 10**9, "pantograph_head_accel", a,
                                                      2.5e-5), IMU_TYPE))
                for s, a in zip(stamps.tolist(), acc, strict=True)]
        assert got == want
        earlier.append((got, list(want)))
    assert all(got == want for got, want in earlier)  # records handed out are never changed by later calls
    assert enc.encode(np.zeros(0, np.int64), np.zeros((0, 3))) == []


def _cdr_multi_array(dims: list[tuple[str, int, int]], data: list[float]) -> bytes:
    """Little-endian CDR of a Float64MultiArray, written out by hand (as rclpy's serialiser lays it out)."""
    import struct

    out = bytearray(b"\x00\x01\x00\x00") + struct.pack("<I", len(dims))
    for label, size, stride in dims:
        raw = label.encode() + b"\x00"
        out += struct.pack("<I", len(raw)) + raw
        out += bytes(-(len(out) - 4) % 4) + struct.pack("<II", size, stride)
    out += struct.pack("<II", 0, len(data))  # data_offset, then the length of data
    out += bytes(-(len(out) - 4) % 8) + struct.pack(f"<{len(data)}d", *data)
    return bytes(out)


def test_float64_multi_array_decoded_without_message_objects() -> None:
    dims = command_dims(1_765_000_000_123_456_789)
    raw = _cdr_multi_array(dims, [1.0, 0.01, -0.02, 0.0])
    assert decode_float64_multi_array(raw) == (dims, [1.0, 0.01, -0.02, 0.0])
    assert decode_float64_multi_array(_cdr_multi_array([], [])) == ([], [])
    b_dims, b_data = encode_batch(_stamps(3), np.ones((3, 3)))
    assert decode_float64_multi_array(_cdr_multi_array(b_dims, b_data)) == (b_dims, b_data)
    # anything else is left to rclpy's deserialiser
    assert decode_float64_multi_array(b"\x00\x00\x00\x00" + raw[4:]) is None   # big-endian
    assert decode_float64_multi_array(raw[:-8]) is None                        # truncated
    assert decode_float64_multi_array(raw + bytes(8)) is None                  # trailing bytes
    assert decode_float64_multi_array(raw[:8] + b"\xff\xff\xff\xff" + raw[12:]) is None  # a label too long
    assert decode_float64_multi_array(_cdr_multi_array([("ab", 1, 1)], []).replace(b"ab", b"\xff\xfe")) is None
    assert decode_float64_multi_array(b"\x00\x01\x00\x00") is None
    rclpy_ser = pytest.importorskip("rclpy.serialization")
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension

    for m_dims, m_data in ((dims, [1.0, 0.01, -0.02, 0.0]), (command_dims(None), [0.0] * 4), ([], []),
                           (b_dims, b_data), ([("", 0, 0), ("x" * 7, 1, 2)], [float("nan"), -1e300])):
        msg = Float64MultiArray()
        msg.layout.dim = [MultiArrayDimension(label=lb, size=sz, stride=st) for lb, sz, st in m_dims]
        msg.data = m_data
        ser = rclpy_ser.serialize_message(msg)
        got = decode_float64_multi_array(ser)
        assert got is not None and got[0] == m_dims
        np.testing.assert_array_equal(got[1], m_data)
        back = rclpy_ser.deserialize_message(ser, Float64MultiArray)
        assert got[0] == [(d.label, d.size, d.stride) for d in back.layout.dim]


def test_encoded_records_decode_with_rosbags() -> None:
    stamps = np.array([0, 999_999_999, 1_765_000_000_123_456_789], np.int64)
    accel = np.array([[0.1, -0.2, 9.8], [1e-300, -0.0, 123.456], [np.pi, np.e, -1.0]])
    records = ImuEncoder("some_frame", accel_variance=0.25).encode(stamps, accel)
    for rec, stamp, a in zip(records, stamps, accel, strict=True):
        m = STORE.deserialize_cdr(rec, IMU_TYPE)
        assert m.header.frame_id == "some_frame"
        assert m.header.stamp.sec == stamp // 1_000_000_000 and m.header.stamp.nanosec == stamp % 1_000_000_000
        assert (m.linear_acceleration.x, m.linear_acceleration.y, m.linear_acceleration.z) == tuple(a)
        assert m.orientation_covariance[0] == -1.0 and m.linear_acceleration_covariance[4] == 0.25
    # the fixed-layout view and rosbags' deserialiser (every record through the fallback) agree
    fast = decode_imu(records, imu_sample)
    generic = decode_imu(records, imu_sample, fixed_layout=False)
    np.testing.assert_array_equal(fast.xyz, accel)
    np.testing.assert_array_equal(fast.stamps_ns, stamps)
    np.testing.assert_allclose(fast.stamps_s, stamps * 1e-9, rtol=1e-15)
    for field in ("stamps_s", "stamps_ns", "xyz"):
        np.testing.assert_array_equal(getattr(fast, field), getattr(generic, field))
    assert fast.frame_id == generic.frame_id == "some_frame"
    # records of other sizes (another frame id) and of another byte order, one decoding
    other = bytes(STORE.serialize_cdr(imu_message(STORE, 5, 6, "a_much_longer_frame_id", (1.0, 2.0, 3.0)), IMU_TYPE))
    big = bytes(STORE.serialize_cdr(imu_message(STORE, 7, 8, "be", (4.0, 5.0, 6.0)), IMU_TYPE, little_endian=False))
    mixed = decode_imu([records[0], other, big], imu_sample)
    np.testing.assert_array_equal(mixed.xyz, [accel[0], [1.0, 2.0, 3.0], [4.0, 5.0, 6.0]])
    assert mixed.stamps_ns.tolist() == [0, 5_000_000_006, 7_000_000_008] and mixed.invalid == 0
    assert mixed.stamps_s[1] == pytest.approx(5.000000006)
    assert decode_imu([big]).invalid == 1  # without a fallback a big-endian record is not read
    empty = decode_imu([], imu_sample)
    assert empty.xyz.shape == (0, 3) and empty.invalid == 0


def test_records_left_in_their_buffers_decode_as_the_records_themselves() -> None:
    """A bag's records stay in the chunks they were read into (interleaved with other records); decoding them
    there gives what decoding the records alone gives."""
    a = ImuEncoder("imu_a").encode(_stamps(5), np.arange(15.0).reshape(5, 3))
    b = ImuEncoder("imu_with_a_longer_name").encode(_stamps(3, start_ns=T0 + 10**9), -np.ones((3, 3)))
    order = [a[0], b[0], a[1], a[2], b[1], a[3], b[2], a[4]]
    chunk = b"".join(b"\xee" * 7 + r for r in order)  # other bytes between the records, as in an mcap chunk
    offsets = np.cumsum([7 + (len(r) if i else 0) for i, r in enumerate([b"", *order[:-1]])]).astype(np.int64)
    sizes = np.array([len(r) for r in order], np.int64)
    records = RawRecords.in_buffer(np.frombuffer(chunk, np.uint8), np.arange(8, dtype=np.int64), offsets, sizes)
    assert records.blobs() == order
    viewed, alone = decode_imu(records), decode_imu(order)
    for field in ("stamps_s", "stamps_ns", "xyz"):
        np.testing.assert_array_equal(getattr(viewed, field), getattr(alone, field))
    assert viewed.frame_id == alone.frame_id == "imu_a" and viewed.invalid == 0
    assert viewed.xyz[:, 0].tolist() == [0.0, -1.0, 3.0, 6.0, -1.0, 9.0, -1.0, 12.0]
