"""Tests of several releases: the plan and its checks, the exciter's run and its numbered events, the releases told
apart in a recording, the joint identification against independent references, the judgement of a recording of
several releases, and the live looks across releases (ROS-free)."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy.linalg import expm

from pantomon_core.errors import AnalysisError, ShakerLimitError
from pantomon_core.io import messages
from pantomon_core.io.events import ReleaseSpan, release_instants, release_spans, run_event
from pantomon_core.live.judge_loop import FinalOut, FirmOut, JudgeLoop
from pantomon_core.live.judging import judge_segment, load_judge_baseline
from pantomon_core.live.segmenter import Segmenter
from pantomon_core.live.watchdog import PhaseCover
from pantomon_core.method import early
from pantomon_core.method.identification import identify_joint
from pantomon_core.method.pipeline import judge_recording
from pantomon_core.method.reconstruction import InitialStatePrior
from pantomon_core.method.releases import analyse_releases, cut, fit_release
from pantomon_core.model.faults import Fault, apply_faults
from pantomon_core.model.lumped import state_matrix
from pantomon_core.model.params import PantographParams
from pantomon_core.rig.accelerometer import AccelerometerModel
from pantomon_core.rig.arming import plan_from_settings
from pantomon_core.rig.commands import ShakerMode
from pantomon_core.rig.plan import REST_MEASURED_S, TestPlan, TestRun, die_out_s, settle_needed_s
from pantomon_core.rig.shaker import Release
from pantomon_core.rig.simulation import Recording, SimulationConfig, simulate_test
from pantomon_ros.parameters import EXCITER

T0 = 10_000_000_000  # ns
NOISE = 0.02
RATE = 1000.0


def _plan(releases: int = 3, settle_s: float = 15.0, response_s: float = 15.0, hold_s: float = 1.0,
          params: PantographParams | None = None) -> TestPlan:
    return TestPlan(Release(0.02, hold_s), approach_s=5.0, response_s=response_s, releases=releases,
                    settle_s=settle_s, **({} if params is None else {"params": params}))


def _simulate(plan: TestPlan, faults: tuple[str, ...] = (), seed: int = 1, noise: float = NOISE) -> Recording:
    sensor = AccelerometerModel.with_noise_std(noise, RATE)
    plant = apply_faults(plan.params, [Fault.parse(f) for f in faults])
    return simulate_test(plant, plan, SimulationConfig(rate_hz=RATE, duration_s=plan.duration_s, seed=seed,
                                                       frame_sensor=sensor, head_sensor=sensor))


def _events(r: Recording, test_id: str = "rel-1", t0_s: float = 5000.0) -> list[dict[str, Any]]:
    assert r.plan is not None
    out = [messages.test_event(test_id, "start", t0_s, r.plan.describe())]
    out += [messages.test_event(test_id, "release", t0_s + t, release=j)
            for j, t in enumerate(r.release_times_s, 1)]
    out.append(messages.test_event(test_id, "end", t0_s + float(r.t_s[-1])))
    return out


def _judge(r: Recording, events: list[dict[str, Any]], t0_s: float = 5000.0, early_rule: bool = True) -> Any:
    t = t0_s + r.t_s
    return judge_recording(t, r.frame_specific_force, t, r.head_specific_force, events, early=early_rule)


# --- the plan ---------------------------------------------------------------------------------------------------

def test_a_plan_of_three_releases_repeats_approach_hold_release_and_settle() -> None:
    plan = _plan(3, settle_s=15.0, response_s=20.0, hold_s=2.0)
    assert plan.release_times_s == pytest.approx((7.0, 29.0, 51.0))
    assert plan.duration_s == pytest.approx(71.0) and plan.engaged_until_s == pytest.approx(51.0)
    t = np.arange(0.0, plan.duration_s, 0.01)
    cmd = plan.commands(t)
    engaged = cmd.mode != ShakerMode.RELEASED
    # engaged during each approach and hold, released from each release for its settle (and the last response)
    for start, release in ((0.0, 7.0), (22.0, 29.0), (44.0, 51.0)):
        inside = (t >= start + 0.005) & (t < release - 0.005)
        assert engaged[inside].all()
        assert not engaged[(t > release + 0.005) & (t < release + 14.9)].any()
    # each approach climbs from rest to the same hold command, each hold holds it
    for start in (0.0, 22.0, 44.0):
        assert plan.command_at(start).position_m == pytest.approx(0.0, abs=1e-12)
        assert plan.command_at(start + 6.0).position_m == pytest.approx(plan.hold_command_m, rel=1e-12)
    assert plan.describe() == {"kind": "release", "amplitude_m": 0.02, "hold_s": 2.0, "approach_s": 5.0,
                               "releases": 3, "settle_s": 15.0}
    plan.check()


def test_a_single_release_plan_is_described_as_before() -> None:
    plan = TestPlan(Release(0.02, 3.0), approach_s=5.0, response_s=75.0)
    assert plan.describe() == {"kind": "release", "amplitude_m": 0.02, "hold_s": 3.0, "approach_s": 5.0}
    assert plan.release_times_s == (8.0,) and plan.duration_s == 83.0


def test_the_settle_is_checked_against_the_model_die_out_and_bad_plans_are_refused() -> None:
    with pytest.raises(ShakerLimitError, match="settle of 8 s .* too short.*at least 11 s"):
        _plan(2, settle_s=8.0).check()
    with pytest.raises(ShakerLimitError, match="approach must last more than 0 s"):
        TestPlan(Release(0.02, 1.0), approach_s=0.0, releases=2)
    with pytest.raises(ShakerLimitError, match="1 to 20 releases"):
        _plan(21)
    from pantomon_core.rig.shaker import Impulse

    with pytest.raises(ShakerLimitError, match="only a release test"):
        TestPlan(Impulse(), releases=2)
    # a leaking unit's model dies out more slowly: its plan needs a longer settle
    leaky = apply_faults(PantographParams(), [Fault.parse("dashpot_leak=0.5")]).params
    assert settle_needed_s(leaky, Release(0.02, 1.0)) > 15.0
    with pytest.raises(ShakerLimitError, match="too short"):
        _plan(2, params=leaky).check()


@pytest.mark.parametrize("fault", [None, "dashpot_leak=0.5", "head_spring_loss=0.5"])
@pytest.mark.parametrize("head_offset", [1.0, 0.0])
def test_die_out_bounds_the_free_response_from_above(fault: str | None, head_offset: float) -> None:
    """Against the free response stepped by scipy's matrix exponential: it stays below 1e-4 of the preload from the
    die-out time on, and is still above it less than a second before."""
    p = PantographParams() if fault is None else apply_faults(PantographParams(), [Fault.parse(fault)]).params
    z0 = np.array([0.02, 0.02 * head_offset, 0.0, 0.0])
    dt = 1e-3
    step = expm(state_matrix(p) * dt)
    z = np.empty((60_000, 4))
    z[0] = z0
    for i in range(1, z.shape[0]):
        z[i] = step @ z[i - 1]
    last_above = dt * float(np.flatnonzero(np.max(np.abs(z[:, :2]), axis=1) > 1e-4 * 0.02)[-1])
    bound = die_out_s(p, z0)
    assert last_above <= bound < last_above + 1.0
    assert settle_needed_s(p, Release(0.02, 1.0, head_offset)) == pytest.approx(bound + REST_MEASURED_S)


def test_the_run_sends_every_release_at_its_instant_and_numbers_its_events() -> None:
    plan = _plan(3, settle_s=12.0, response_s=4.0, hold_s=0.5)
    run = TestRun("t", plan, T0, command_rate_hz=200.0)
    sent = run.commands_until(run.end_ns)
    releases = [s for s, c in sent if c.mode == ShakerMode.RELEASED and s in run.release_times_ns]
    assert releases == [T0 + round(r * 1e9) for r in (5.5, 23.0, 40.5)]
    # engaged at 200 Hz again from each approach's start
    stamps = np.array([s for s, c in sent if c.mode == ShakerMode.POSITION])
    assert stamps.min() == T0 and np.any(stamps == T0 + round(17.5e9)) and np.any(stamps == T0 + round(35e9))
    due = run.events_due(run.end_ns)
    assert due == [("release", r) for r in run.release_times_ns] + [("end", run.end_ns)]
    numbered = [run_event(run, name, stamp)["release"] for name, stamp in due if name == "release"]
    assert numbered == [1, 2, 3]
    assert "release" not in run_event(run, "end", run.end_ns)
    one = TestRun("u", TestPlan(Release(0.02, 0.5), approach_s=1.0, response_s=3.0), T0)
    assert "release" not in run_event(one, "release", one.release_times_ns[0])  # as it always was


def test_the_exciter_parameters_configure_several_releases_and_refuse_a_short_settle() -> None:
    settings: dict[str, Any] = {p.name: p.default for p in EXCITER}
    settings |= {"excitation.releases": 3, "excitation.settle_s": 15.0}
    plan = plan_from_settings(settings)
    assert plan.releases == 3 and plan.settle_s == 15.0 and len(plan.release_times_s) == 3
    with pytest.raises(ShakerLimitError, match="too short"):
        plan_from_settings(settings | {"excitation.settle_s": 5.0})
    with pytest.raises(Exception, match="only a release test"):
        plan_from_settings(settings | {"excitation.kind": "impulse"})
    assert plan_from_settings({p.name: p.default for p in EXCITER}).releases == 1


# --- the releases in a recording --------------------------------------------------------------------------------

def test_release_instants_by_number_old_recordings_and_lost_events() -> None:
    def release(t: float, n: int | None = None) -> dict[str, Any]:
        return messages.test_event("x", "release", t, release=n)

    start3 = messages.test_event("x", "start", 0.0, {"kind": "release", "hold_s": 1.0, "approach_s": 5.0,
                                                       "releases": 3, "settle_s": 15.0})
    end = messages.test_event("x", "end", 80.0)
    assert release_instants([release(6.0)]) == (6.0,)  # a recording of one release, as before: no number
    assert release_instants([start3, release(48.0, 3), release(6.0, 1), release(27.0, 2), release(27.0, 2),
                             end]) == (6.0, 27.0, 48.0)  # by number; one heard twice counts once
    with pytest.raises(AnalysisError, match="lack release 2"):
        release_instants([release(6.0, 1), release(48.0, 3)])
    with pytest.raises(AnalysisError, match="planned 3 releases, its events hold 2"):
        release_instants([start3, release(6.0, 1), release(27.0, 2), end])
    with pytest.raises(AnalysisError, match="two instants"):
        release_instants([release(6.0, 1), release(7.0, 1)])
    spans = release_spans([start3, release(6.0, 1), release(27.0, 2), release(48.0, 3), end], 0.0, 80.0)
    assert [(s.start_s, s.release_s, s.end_s) for s in spans] == [(0.0, 6.0, 21.0), (21.0, 27.0, 42.0),
                                                                  (42.0, 48.0, 80.0)]
    with pytest.raises(AnalysisError, match="does not state the hold"):
        release_spans([release(6.0, 1), release(27.0, 2)], 0.0, 80.0)


def test_an_unnumbered_release_event_is_judged_as_a_numbered_one() -> None:
    r = _simulate(TestPlan(Release(0.02, 1.0), response_s=20.0), seed=3)
    numbered = _events(r)  # (a writer that numbers even a single release)
    old = [{k: v for k, v in e.items() if k != "release"} for e in numbered]
    assert "release" in numbered[1] and "release" not in old[1]
    assert _judge(r, numbered, early_rule=False).as_dict() == _judge(r, old, early_rule=False).as_dict()


# --- the joint identification -----------------------------------------------------------------------------------

def _releases_fitted(r: Recording) -> list[Any]:
    t = 5000.0 + r.t_s
    spans = release_spans(_events(r), float(t[0]), float(t[-1]))
    prior = InitialStatePrior.from_plan(0.02)
    return [fit_release(t, r.frame_specific_force[:, 2], r.head_specific_force[:, 2], s, PantographParams(), prior)
            for s in spans]


def test_the_joint_fit_of_noise_free_releases_is_the_truth_and_each_release_keeps_its_own_state() -> None:
    truth = PantographParams().replace(c_p=PantographParams().c_p * 0.97, k_s=PantographParams().k_s * 1.01)
    plan = _plan(3)  # planned on the nominal model, run on a unit off it
    fitted = _releases_fitted(simulate_test(apply_faults(truth), plan,
                                            SimulationConfig(rate_hz=RATE, duration_s=plan.duration_s)))
    singles = [f.identification for f in fitted]
    assert all(s is not None for s in singles)
    joint = identify_joint([f.data for f in fitted], PantographParams(), [s.initial_displacement_m for s in singles],
                           singles, [InitialStatePrior.from_plan(0.02)] * 3)
    for name in ("c_p", "k_p", "k_s", "m_s"):
        assert getattr(joint.params, name) == pytest.approx(getattr(truth, name), rel=2e-4), name
    assert len(joint.releases) == 3 and len(joint.solution) == 4 + 5 * 3
    for part in joint.releases:
        assert part.initial_displacement_m == pytest.approx((0.02, 0.02), abs=2e-6)
        assert part.initial_prior == "fused"
    one = joint.release(2)
    assert one.solution[:4] == joint.solution[:4] and one.solution[4:] == joint.solution[9:14]


def test_the_joint_covariance_is_the_releases_information_added() -> None:
    """Independent reference: the releases' nuisance unknowns are their own, so the shared parameters' information
    is the sum of each release's own (the inverse of its covariance, from its fit alone); and with k alike releases
    the 1-sigma falls as 1/sqrt(k)."""
    fitted = _releases_fitted(_simulate(_plan(3), seed=11))
    singles = [f.identification for f in fitted]
    joint = identify_joint([f.data for f in fitted], PantographParams(), [s.initial_displacement_m for s in singles],
                           singles, [InitialStatePrior.from_plan(0.02)] * 3)
    added = np.linalg.inv(sum(np.linalg.inv(s.relative_cov) for s in singles))
    assert np.sqrt(np.diag(joint.relative_cov)) == pytest.approx(np.sqrt(np.diag(added)), rel=0.03)
    single_std = np.mean([s.relative_std for s in singles], axis=0)
    assert joint.relative_std == pytest.approx(single_std / np.sqrt(3), rel=0.05)
    assert 0.9 < joint.fit_ratio < 1.1


def test_the_joint_estimates_scatter_as_their_covariance_says() -> None:
    """Over noise seeds of one unit (two releases each): the joint c_p and k_s scatter as the reported 1-sigma
    says (an independent check of the sandwich across releases)."""
    plan = _plan(2, settle_s=12.0, response_s=12.0)
    estimates, stds = [], []
    for seed in range(16):
        fitted = _releases_fitted(_simulate(plan, seed=100 + seed))
        singles = [f.identification for f in fitted]
        joint = identify_joint([f.data for f in fitted], PantographParams(),
                               [s.initial_displacement_m for s in singles], singles,
                               [InitialStatePrior.from_plan(0.02)] * 2)
        estimates.append(np.log([joint.params.c_p, joint.params.k_s]))
        stds.append(joint.relative_std[[0, 2]])
    scatter = np.std(estimates, axis=0, ddof=1)
    reported = np.sqrt(np.mean(np.square(stds), axis=0))
    # 16 seeds: the sample std is known to about 18 % (1 sigma)
    assert scatter == pytest.approx(reported, rel=0.45)
    assert np.mean(estimates, axis=0) == pytest.approx(np.log([PantographParams().c_p, PantographParams().k_s]),
                                                       abs=3 * reported.max() / np.sqrt(16))


# --- a recording of several releases judged ---------------------------------------------------------------------

def test_a_recording_of_three_releases_is_judged_on_all_of_them() -> None:
    r = _simulate(_plan(3), seed=5)
    result = _judge(r, _events(r))
    d = result.as_dict()
    assert d["verdict"] == "HEALTHY", d["reason"]
    assert "3 of 3 releases judged together" in d["reason"]
    assert d["identification"]["releases"] == 3 and [x["release"] for x in d["releases"]] == [1, 2, 3]
    assert all(x["used"] and x["initial_state_prior"] == "fused" for x in d["releases"])
    single = np.array([list(x["relative_std"].values()) for x in d["releases"]]).mean(axis=0)
    assert np.array(list(d["identification"]["relative_std"].values())) == pytest.approx(single / np.sqrt(3),
                                                                                         rel=0.06)
    assert d["decided_release"] == 3  # HEALTHY is firm in the last release only
    assert d["test"]["release_s"] == pytest.approx(6.0, abs=1e-3)  # the first release's reconstruction


def test_a_small_leak_one_release_misses_three_releases_find() -> None:
    """A 2.5 % leak against the model's own (noise-only) baseline: one release's c_p is known to 0.6 % (z about 4 at
    the threshold's edge), three releases' to 0.34 % (z about 7)."""
    from pantomon_core.method.baseline import model_baseline

    baseline = model_baseline(PantographParams(), unit_spread=1e-6)
    r = _simulate(_plan(3), faults=("dashpot_leak=0.025",), seed=8)
    t = 5000.0 + r.t_s
    three = judge_recording(t, r.frame_specific_force, t, r.head_specific_force, _events(r), baseline=baseline,
                            early=False)
    assert three.verdict == "DEGRADED" and three.fault is not None and three.fault.type == "dashpot_leak"
    assert three.fault.severity == pytest.approx(0.025, abs=0.012)
    assert three.decision is not None and abs(three.decision.z["c_p"]) > 5.5


def test_a_release_that_does_not_start_from_rest_is_left_out_and_said_so() -> None:
    """A 90 % leak still rings 15 s after a release (the settle the healthy model needs): its response has not died
    out by the next approach, and the next release's hold is not quiet. The first is identified on its hold's
    gravity and noise, the second left out, and the reason says so: FAULTY, never UNKNOWN or HEALTHY."""
    plan = _plan(2, settle_s=15.0, response_s=40.0)
    r = _simulate(plan, faults=("dashpot_leak=0.9",), seed=2)
    fitted = _releases_fitted(r)
    assert fitted[0].identification is not None and "never settles" in fitted[0].note
    assert fitted[1].identification is None and "did not start from rest" in fitted[1].error
    t = r.t_s
    events = _events(r, t0_s=0.0)
    spans = release_spans(events, float(t[0]), float(t[-1]))
    result = analyse_releases(t, r.frame_specific_force[:, 2], r.head_specific_force[:, 2], spans,
                              prior=InitialStatePrior.from_events(events))
    assert result.verdict == "FAULTY" and result.fault is not None and result.fault.type == "dashpot_leak"
    assert result.fault.severity == pytest.approx(0.9, abs=0.02)
    assert "one of 2 releases judged together" in result.reason
    assert "release 2 left out" in result.reason and "no phase plots" in result.reason
    assert result.decided_release == 1
    # the recording as a whole: the shaker re-engaged the still ringing frame (a jolt of tens of m/s^2, which the
    # validation reads as an excessive release): UNKNOWN, repeat the test, never HEALTHY
    assert _judge(r, _events(r)).verdict in ("UNKNOWN", "FAULTY")


def test_cut_takes_a_release_span_and_the_last_to_the_end() -> None:
    t = np.arange(0.0, 10.0, 0.5)
    a, b = cut(t, ReleaseSpan(1, 1.0, 0.0, 4.0), t * 2)
    assert a.tolist() == [0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5] and b.tolist() == (a * 2).tolist()
    (last,) = cut(t, ReleaseSpan(2, 5.0, 4.0, 9.5))
    assert last[0] == 4.0 and last[-1] == 9.5


def test_simulate_and_analyse_several_releases_from_the_command_line(tmp_path: Path) -> None:
    bag = tmp_path / "r2"
    pantomon = [sys.executable, "-m", "pantomon_cli"]
    made = subprocess.run([*pantomon, "simulate", "--out", str(bag), "--releases", "2", "--hold", "1", "--noise",
                           "0.02", "--seed", "4", "--duration", "40"], capture_output=True, text=True, check=False)
    assert made.returncode == 0, made.stderr
    assert "(2 releases)" in made.stdout
    out = subprocess.run([*pantomon, "analyse", str(bag), "--json"], capture_output=True, text=True, check=False)
    assert out.returncode == 0, out.stderr
    d = json.loads(out.stdout)
    assert d["verdict"] == "HEALTHY" and d["identification"]["releases"] == 2
    bad = subprocess.run([*pantomon, "simulate", "--out", str(tmp_path / "x"), "--releases", "2", "--approach", "0"],
                         capture_output=True, text=True, check=False)
    assert bad.returncode == 2 and "approach must last more than 0 s" in bad.stderr and "Traceback" not in bad.stderr


# --- live: looks across the releases as they come ---------------------------------------------------------------

def test_the_live_judge_looks_across_releases_and_its_final_replay_reuses_them(monkeypatch: pytest.MonkeyPatch
                                                                               ) -> None:
    judge = load_judge_baseline("")
    r = _simulate(_plan(2, settle_s=12.0, response_s=12.0), seed=21)
    stamps = 5000.0 + r.t_s
    events = _events(r, "live-2")
    segmenter = Segmenter(auto=False)
    segmenter.on_event(events[0])
    loop = JudgeLoop(judge, processes=False)
    loop.test_started()
    early.forget_looks()
    outs: list[FirmOut | FinalOut] = []
    releases = [e for e in events if e["event"] == "release"]
    step = 100  # 0.1 s blocks
    for k in range(0, stamps.shape[0], step):
        while releases and stamps[k] >= releases[0]["stamp_s"]:
            segmenter.on_event(releases.pop(0))
        segmenter.add_block("frame", stamps[k:k + step], r.frame_specific_force[k:k + step])
        segmenter.add_block("head", stamps[k:k + step], r.head_specific_force[k:k + step])
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:  # a judge that keeps up
            outs += loop.poll(segmenter)
            if loop._look is None:
                break
            time.sleep(0.002)
    firm = [o for o in outs if isinstance(o, FirmOut)]
    assert len(firm) == 1 and firm[0].look.key == ("HEALTHY", None)
    assert firm[0].look.release == 2  # healthy is firm only in the last release
    finished = segmenter.on_event(events[-1])
    assert finished is not None
    calls: list[int] = []

    def counted(*args: Any, **kwargs: Any) -> Any:
        calls.append(1)
        return identify_joint(*args, **kwargs)

    monkeypatch.setattr(early, "identify_joint", counted)
    loop.finished(finished, PhaseCover())
    deadline = time.monotonic() + 60
    while not any(isinstance(o, FinalOut) for o in outs) and time.monotonic() < deadline:
        outs += loop.poll(segmenter)
        time.sleep(0.01)
    loop.shutdown()
    final = next(o for o in outs if isinstance(o, FinalOut)).judged
    assert final.verdict == "HEALTHY", final.reason
    assert calls == []  # every look across the releases was taken live
    early.forget_looks()
    alone = judge_segment(finished, judge.baseline, judge.params)
    assert calls  # taken afresh
    assert final.analysis == alone.analysis
    assert final.decided_after_s == firm[0].look.after_release_s
    assert final.analysis is not None and final.analysis["decided_release"] == 2


def test_a_leak_is_firm_in_the_first_release_of_several() -> None:
    judge = load_judge_baseline("")
    r = _simulate(_plan(3), faults=("dashpot_leak=0.5",), seed=6)
    assert r.plan is not None
    t = 5000.0 + r.t_s
    spans = release_spans(_events(r), float(t[0]), float(t[-1]))
    shifted = [ReleaseSpan(s.number, s.release_s - t[0], s.start_s - t[0], s.end_s - t[0]) for s in spans]
    rule = early.replay_releases(t - t[0], r.frame_specific_force[:, 2], r.head_specific_force[:, 2], shifted,
                                 judge.params, judge.baseline)
    assert rule.firm is not None and rule.firm.key == ("FAULTY", "dashpot_leak") and rule.firm.release == 1


def test_the_command_lines_settle_default_is_the_plans() -> None:
    from pantomon_cli import simulate
    from pantomon_core.rig import plan

    assert simulate.DEFAULT_SETTLE_S == plan.DEFAULT_SETTLE_S
