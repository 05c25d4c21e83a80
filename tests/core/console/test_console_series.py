"""The console's curves (ROS-free): the min/max envelope and the strided points against brute force, and the
page's way of applying deltas (written here as the page's script applies them) giving back every curve exactly."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pantomon_core.console.series import Curve, MinMaxCurve, PointCurve, rounded


class Page:
    """A page's copy of one curve, updated as console.js's applyCurve does."""

    def __init__(self) -> None:
        self.rev: int | None = None
        self.offset = 0
        self.cols: list[list[Any]] = []

    def apply(self, d: dict[str, Any]) -> None:
        if self.rev != d["rev"]:
            self.rev, self.offset, self.cols = d["rev"], d["offset"], [[] for _ in d["cols"]]
        drop = d["offset"] - self.offset
        if drop > 0:
            self.cols = [c[drop:] for c in self.cols]
            self.offset = d["offset"]
        keep = d["from"] - self.offset
        self.cols = [c[:max(0, keep)] + list(add) for c, add in zip(self.cols, d["cols"], strict=True)]


class Sender:
    """What the console's state remembers of a curve between two frames."""

    def __init__(self, curve: Curve) -> None:
        self.curve = curve
        self.rev: int | None = None
        self.end = 0

    def delta(self) -> dict[str, Any]:
        d = self.curve.delta(self.rev, self.end)
        self.rev, self.end = self.curve.rev, self.curve.stable_end
        return d


def _expected(curve: Curve) -> list[list[Any]]:
    return [rounded(curve.column(n), dec) for n, dec in zip(curve.names, curve.decimals, strict=True)]


def _brute_envelope(t: np.ndarray, y: np.ndarray, t0: float, width: float) -> dict[int, tuple[float, float]]:
    out: dict[int, tuple[float, float]] = {}
    for ti, yi in zip(t, y, strict=True):
        k = int(np.floor((ti - t0) / width))
        lo, hi = out.get(k, (np.inf, -np.inf))
        out[k] = (min(lo, yi), max(hi, yi))
    return out


def test_the_envelope_keeps_each_buckets_extremes_and_doubles_past_its_points() -> None:
    rng = np.random.default_rng(4)
    t = 100.0 + np.arange(30_000) / 1000.0  # 30 s at 1 kHz
    y = 9.81 + np.sin(2 * np.pi * 3.1 * t) * np.exp(-(t - 100) / 8) + 0.01 * rng.standard_normal(t.size)
    curve = MinMaxCurve(bucket_s=0.01, max_points=1000)
    curve.start(100.0)
    revs = {curve.rev}
    edges = np.sort(rng.choice(np.arange(1, t.size), 400, replace=False))
    for block in np.split(np.arange(t.size), edges):
        curve.add(t[block], y[block])
        revs.add(curve.rev)
    # 3000 buckets of 10 ms do not fit 1000: 40 ms buckets (750 of them), the curve drawn anew at each doubling
    assert curve.bucket_s == pytest.approx(0.04) and len(curve) == 750 and len(revs) == 3
    brute = _brute_envelope(t, y, 100.0, 0.04)
    starts, lows, highs = curve.column("t_s"), curve.column("low"), curve.column("high")
    assert sorted(brute) == [round(s / 0.04) for s in starts]
    assert np.allclose(lows, [brute[round(s / 0.04)][0] for s in starts], rtol=0, atol=0)
    assert np.allclose(highs, [brute[round(s / 0.04)][1] for s in starts], rtol=0, atol=0)
    assert highs.max() == y.max() and lows.min() == y.min()  # no peak lost to the screen's decimation


def test_samples_out_of_order_within_a_block_land_in_their_buckets() -> None:
    curve = MinMaxCurve(bucket_s=0.01, max_points=1000)
    curve.start(0.0)
    t = np.arange(200) / 1000.0
    y = np.cos(40 * t)
    order = np.arange(200)
    order[[37, 58]] = order[[58, 37]]  # two samples of different buckets swapped
    curve.add(t[order], y[order])
    brute = _brute_envelope(t, y, 0.0, 0.01)
    assert [round(s / 0.01) for s in curve.column("t_s")] == sorted(brute)
    assert curve.column("low").tolist() == [brute[k][0] for k in sorted(brute)]
    assert curve.column("high").tolist() == [brute[k][1] for k in sorted(brute)]


def test_a_rolling_envelope_keeps_only_its_window() -> None:
    curve = MinMaxCurve(bucket_s=0.02, max_points=100, window_s=2.0)
    t = np.arange(10_000) / 1000.0
    for block in np.array_split(np.arange(t.size), 97):
        curve.add(t[block], np.sin(t[block]))
    starts = curve.column("t_s")
    assert starts[-1] == pytest.approx(9.98) and starts[0] >= 9.98 - 2.0 - 1e-9
    assert curve.offset == 500 - len(curve)  # the absolute index of the first bucket kept
    assert curve.meta["mode"] == "idle"


def test_points_keep_every_strideth_and_halve_past_their_limit() -> None:
    curve = PointCurve(("x", "v"), (6, 6), stride=5, max_points=100)
    x = np.arange(2000, dtype=float)
    for block in np.array_split(x, 37):
        curve.add(block, -block)
    # 400 points at stride 5 do not fit 100: stride 20, every point an input whose index is a multiple of it
    assert curve.stride == 20 and len(curve) == 100
    assert np.array_equal(curve.column("x"), np.arange(0, 2000, 20)) and np.array_equal(curve.column("v"),
                                                                                         -curve.column("x"))


@settings(max_examples=60, deadline=None)
@given(blocks=st.lists(st.integers(1, 400), min_size=1, max_size=60), window=st.sampled_from([None, 1.5]),
       frames_every=st.integers(1, 4))
def test_the_page_rebuilds_every_envelope_from_its_deltas(blocks: list[int], window: float | None,
                                                          frames_every: int) -> None:
    curve = MinMaxCurve(bucket_s=0.01, max_points=120, window_s=window)
    sender, page = Sender(curve), Page()
    n = 0
    for i, size in enumerate(blocks):
        t = (n + np.arange(size)) / 1000.0
        curve.add(t, np.cos(37 * t) + 0.001 * (n + np.arange(size)) % 3)
        n += size
        if i % frames_every == 0:
            page.apply(sender.delta())
    page.apply(sender.delta())
    assert page.cols == _expected(curve)
    assert page.offset == curve.offset


@settings(max_examples=40, deadline=None)
@given(blocks=st.lists(st.integers(1, 300), min_size=1, max_size=40))
def test_the_page_rebuilds_every_point_curve_from_its_deltas(blocks: list[int]) -> None:
    curve = PointCurve(("x", "v"), (6, 5), stride=3, max_points=150)
    sender, page = Sender(curve), Page()
    n = 0
    for size in blocks:
        x = (n + np.arange(size)) * 1e-4
        curve.add(x, np.sin(x))
        n += size
        page.apply(sender.delta())
    assert page.cols == _expected(curve)


def test_a_delta_sends_only_what_the_page_lacks_and_a_new_revision_all_of_it() -> None:
    curve = PointCurve(("x", "v"), (3, 3), stride=1, max_points=1000)
    sender = Sender(curve)
    curve.add(np.arange(10.0), np.arange(10.0))
    first = sender.delta()
    assert first["from"] == 0 and len(first["cols"][0]) == 10
    curve.add(np.arange(10.0, 13.0), np.arange(10.0, 13.0))
    second = sender.delta()
    assert second["from"] == 10 and second["cols"][0] == [10.0, 11.0, 12.0]
    assert sender.delta()["cols"] == [[], []]
    curve.replace([np.array([1.0, 2.0]), np.array([3.0, np.nan])], labels=["A", "B"])
    again = sender.delta()
    assert again["rev"] == first["rev"] + 1 and again["from"] == 0
    assert again["cols"] == [[1.0, 2.0], [3.0, None]] and again["meta"] == {"labels": ["A", "B"]}  # NaN: JSON null
