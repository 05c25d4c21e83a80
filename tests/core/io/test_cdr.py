"""The hand-written CDR layouts against rosbags' serialiser (the independent reference)."""

from __future__ import annotations

import struct

import pytest

from pantomon_core.io.bag import imu_message, typestore
from pantomon_core.io.cdr import IMU_TYPE, STRING_TYPE, ImuLayout, decode_string, encode_string, imu_frame_id

STORE = typestore()
FRAME_IDS = ("", "a", "imu", "xxxxxxx", "xxxxxxxx", "pantograph_frame_accel", "caf\u00e9")


@pytest.mark.parametrize("frame_id", FRAME_IDS)
@pytest.mark.parametrize("variance", [0.0, 0.25])
def test_imu_template_is_rosbags_serialisation(frame_id: str, variance: float) -> None:
    reference = bytes(STORE.serialize_cdr(imu_message(STORE, 0, 0, frame_id, (0.0, 0.0, 0.0), variance), IMU_TYPE))
    layout = ImuLayout.for_frame_id(frame_id, variance)
    assert layout.template == reference
    patched = bytearray(layout.template)
    patched[layout.accel_offset:layout.accel_offset + 8] = struct.pack("<d", 1.5)
    message = STORE.deserialize_cdr(bytes(patched), IMU_TYPE)
    assert message.linear_acceleration.x == 1.5
    assert imu_frame_id(reference) == frame_id


def test_imu_frame_id_refuses_what_is_not_an_imu_record() -> None:
    good = ImuLayout.for_frame_id("imu").template
    assert imu_frame_id(good[:-1]) is None
    assert imu_frame_id(b"\x00\x00" + good[2:]) is None  # big-endian
    assert imu_frame_id(b"") is None


@pytest.mark.parametrize("text", ["", "a", "abcd", '{"event": "start", "test_id": "t-1"}', "\u00e9\u00e8"])
def test_string_is_rosbags_serialisation(text: str) -> None:
    reference = bytes(STORE.serialize_cdr(STORE.types[STRING_TYPE](data=text), STRING_TYPE))
    assert encode_string(text) == reference
    assert decode_string(reference) == text
    assert decode_string(reference + b"\x00\x00") == text  # alignment padding a writer may add


def test_decode_string_refuses_broken_records() -> None:
    good = encode_string("hello")
    assert decode_string(good[:-1]) is None
    assert decode_string(b"\x00\x00" + good[2:]) is None
    assert decode_string(good[:4] + (500).to_bytes(4, "little") + good[8:]) is None
    assert decode_string(good[:8] + b"\xff\xfe\x00") is None
