"""Writing a simulated test to a bag exactly as the live graph publishes it.

Accelerometers on clocks of their own (:attr:`pantomon_core.rig.simulation.Recording.frame_stamps_s`) are written
with their own stamps, each message received (its log time) no earlier than its stamp and in the order taken, as a
recorder receives a driver's messages.
"""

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
    """Write a simulated test to a new bag as the live graph publishes it.

    Parameters
    ----------
    recording : pantomon_core.rig.simulation.Recording
        The simulated test: the two accelerometers' specific forces, m/s^2, at their stamps, s.
    path : str or pathlib.Path
        The bag to create (it must not exist).
    storage : str
        ``mcap`` or ``sqlite3``.
    test_id : str
        The test's id in its events.
    start_ns : int
        The first sample's stamp, ns since the epoch.
    with_events : bool
        Whether to write the test events (start, release, end).
    with_commands : bool
        Whether to write the shaker commands at :data:`COMMAND_RATE_HZ`.
    unit_id : str or None
        The pantograph's unit id in the start event; None: no unit named.

    Returns
    -------
    pathlib.Path
        The bag written.

    Raises
    ------
    pantomon_core.errors.MessageError
        ``test_id`` or ``unit_id`` is not valid in a test event (refused before any bag exists).
    pantomon_core.errors.BagError
        The bag exists already or cannot be created.
    """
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
