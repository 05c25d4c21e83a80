"""A result with a figure that could not be computed (NaN, an infinity) is still written: as JSON null, in
``pantomon analyse --json`` and in the live judge's verdict message alike (JSON has no NaN nor infinity; the live
judge otherwise replaced the verdict by UNKNOWN "verdict message invalid", the command by an ERROR row)."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np

from pantomon_core.io import messages
from pantomon_core.live.judging import Judged
from pantomon_core.live.message_builders import final_verdict
from pantomon_core.method.analysis import analyse_signals, json_finite
from pantomon_core.model.faults import apply_faults
from pantomon_core.model.params import PantographParams
from pantomon_core.rig.accelerometer import AccelerometerModel
from pantomon_core.rig.shaker import Release
from pantomon_core.rig.simulation import SimulationConfig, simulate_test


def test_non_finite_numbers_become_null_at_any_depth() -> None:
    value = {"a": math.inf, "b": [1.5, -math.inf, {"c": math.nan, "d": np.float64(2.0)}], "e": (np.float32("nan"), 3),
             "f": "inf", "g": None, "h": 7}
    assert json_finite(value) == {"a": None, "b": [1.5, None, {"c": None, "d": 2.0}], "e": (None, 3), "f": "inf",
                                  "g": None, "h": 7}
    assert type(json_finite(value)["b"][2]["d"]) is float


def test_a_result_with_an_infinite_figure_is_written_and_published() -> None:
    sensor = AccelerometerModel.with_noise_std(0.02, 1000.0)
    rec = simulate_test(apply_faults(PantographParams(), []), Release(hold_s=1.0),
                        SimulationConfig(rate_hz=1000.0, duration_s=20.0, seed=3, frame_sensor=sensor,
                                         head_sensor=sensor))
    result = analyse_signals(rec.t_s, rec.frame_specific_force[:, 2], rec.head_specific_force[:, 2])
    assert result.identification is not None
    broken = replace(result, identification=replace(result.identification, fit_ratio=math.inf))
    d = broken.as_dict()
    assert d["identification"]["fit_ratio"] is None
    assert json.loads(json.dumps(d, allow_nan=False))["verdict"] == str(result.verdict)
    judged = Judged(verdict=result.verdict, reason=result.reason, fault=result.fault,
                    decided_after_s=result.decided_after_s, analysis=d)
    text = messages.encode("verdict", final_verdict("t-1", 1.0, "model", judged, 1000, 0.5))
    sent = messages.decode("verdict", text)
    assert sent["verdict"] == str(result.verdict) and sent["analysis"]["identification"]["fit_ratio"] is None
