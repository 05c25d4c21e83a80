"""Writing a simulated test to a bag exactly as the live graph publishes it.

Accelerometers on clocks of their own (:attr:`pantomon_core.rig.simulation.Recording.frame_stamps_s`) are written
with their own stamps, each message received (its log time) no earlier than its stamp and in the order taken, as a
recorder receives a driver's messages."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pantomon_core.io import messages
from pantomon_core.io.bag import BagWriter
from pantomon_core.io.cdr import FLOAT64_ARRAY_TYPE
from pantomon_core.io.topics import (
    FRAME_ACCEL_FRAME_ID,
    FRAME_ACCEL_TOPIC,
    HEAD_ACCEL_FRAME_ID,
    HEAD_ACCEL_TOPIC,
    SHAKER_COMMAND_LAYOUT,
    SHAKER_COMMAND_TOPIC,
    TEST_EVENTS_TOPIC,
)
from pantomon_core.rig.simulation import Recording

DEFAULT_START_NS = 1_765_000_000 * 1_000_000_000
"""Stamp of a simulated recording's first sample (a fixed epoch, so recordings are reproducible)."""

COMMAND_RATE_HZ = 200.0


def write_recording(recording: Recording, path: str | Path, storage: str = "mcap", test_id: str = "sim-0001",
                    start_ns: int = DEFAULT_START_NS, with_events: bool = True, with_commands: bool = True,
                    unit_id: str | None = None) -> Path:
    """Write the two accelerometer topics, the shaker commands and the test events (of the pantograph
    ``unit_id``, when given) to a new bag; the first sample is stamped ``start_ns`` (ns since the epoch)."""
    out = Path(path)
    rate = recording.rate_hz
    stamps = start_ns + np.round(recording.t_s * 1e9).astype(np.int64)
    var_f = float(np.max(recording.config.frame_sensor.noise_std(rate)) ** 2)
    var_h = float(np.max(recording.config.head_sensor.noise_std(rate)) ** 2)
    # the events first: a bad test id is refused before any bag exists
    events: list[tuple[int, str]] = []
    if with_events:
        exc = recording.plan.describe() if recording.plan is not None else recording.excitation.describe()
        t0 = start_ns * 1e-9
        releases = recording.release_times_s or (() if recording.release_s is None else (recording.release_s,))
        numbered = len(releases) > 1  # one release is described as it always was (older readers refuse a number)
        instants = [("start", 0.0, None), *(("release", when, j if numbered else None)
                                            for j, when in enumerate(releases, 1)),
                    ("end", float(recording.t_s[-1]), None)]
        for name, when, number in instants:
            msg = messages.test_event(test_id, name, t0 + when, exc if name == "start" else None,
                                      unit_id=unit_id, release=number)
            events.append((start_ns + round(when * 1e9), messages.encode("test_event", msg)))
    with BagWriter(out, storage) as bag:
        store = bag.store
        if recording.frame_stamps_s is None and recording.head_stamps_s is None:
            bag.write_imu_batch(FRAME_ACCEL_TOPIC, FRAME_ACCEL_FRAME_ID, stamps, recording.frame_specific_force,
                                var_f)
            bag.write_imu_batch(HEAD_ACCEL_TOPIC, HEAD_ACCEL_FRAME_ID, stamps, recording.head_specific_force,
                                var_h)
        else:
            for role, topic, frame_id, values, var in (
                    ("frame", FRAME_ACCEL_TOPIC, FRAME_ACCEL_FRAME_ID, recording.frame_specific_force, var_f),
                    ("head", HEAD_ACCEL_TOPIC, HEAD_ACCEL_FRAME_ID, recording.head_specific_force, var_h)):
                own = start_ns + np.round(recording.stamps(role) * 1e9).astype(np.int64)
                received = np.maximum.accumulate(own)  # in the order taken, none before its stamp
                bag.write_imu_batch(topic, frame_id, own, values, var, received_ns=received)
        if with_commands:
            t = store.types
            layout = t["std_msgs/msg/MultiArrayLayout"](
                dim=[t["std_msgs/msg/MultiArrayDimension"](label=",".join(SHAKER_COMMAND_LAYOUT), size=4,
                                                           stride=4)],
                data_offset=0,
            )
            step = max(1, round(rate / COMMAND_RATE_HZ))
            c = recording.commands
            for i in range(0, recording.t_s.shape[0], step):
                data = np.array([c.mode[i], c.position_m[i], c.velocity_mps[i], c.force_n[i]], float)
                bag.write(SHAKER_COMMAND_TOPIC, FLOAT64_ARRAY_TYPE, int(stamps[i]),
                          t[FLOAT64_ARRAY_TYPE](layout=layout, data=data))
        for stamp_ns, text in events:
            bag.write_string(TEST_EVENTS_TOPIC, stamp_ns, text)
    return out
