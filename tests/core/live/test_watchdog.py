"""The live graph's watchdogs on a clock the test drives: when the phase-space node counts as lost, when it is back,
and what the watching node's own descheduling must not be mistaken for."""

from __future__ import annotations

from pantomon_core.live.watchdog import DESCHEDULED_S, PhaseWatchdog, SilenceWatchdog


class FakeClock:
    def __init__(self) -> None:
        self.now_s = 100.0

    def __call__(self) -> float:
        return self.now_s


def polled(dog: PhaseWatchdog, clock: FakeClock, until_s: float, step_s: float = 0.1) -> list[str]:
    """Poll every ``step_s`` until ``until_s``; the texts of the notices given."""
    texts = []
    while clock.now_s < until_s - 1e-9:
        clock.now_s += step_s
        notice = dog.poll(watching=True)
        if notice is not None:
            texts.append(notice.text)
    return texts


def test_silence_watchdog_expires_only_past_its_timeout() -> None:
    dog = SilenceWatchdog(1.0)
    assert not dog.expired(1.0) and dog.expired(1.001)
    assert not SilenceWatchdog(0.0).expired(1e9)  # 0: never


def test_heartbeats_within_the_timeout_keep_the_test_clean() -> None:
    clock = FakeClock()
    dog = PhaseWatchdog(1.5, clock)
    dog.start()
    for _ in range(50):
        clock.now_s += 0.1
        assert dog.heartbeat("session-a") is None
        assert dog.poll(watching=True) is None
    cover = dog.finish()
    assert cover.lost is None and not cover.restarted and cover.session == "session-a"


def test_silence_past_the_timeout_is_lost_on_the_second_poll_and_names_the_silence() -> None:
    clock = FakeClock()
    dog = PhaseWatchdog(1.5, clock)
    dog.start()
    dog.heartbeat("session-a")
    assert polled(dog, clock, clock.now_s + 1.5) == []
    clock.now_s += 0.1
    assert dog.poll(watching=True) is None  # first poll past the timeout: only suspect
    clock.now_s += 0.1
    notice = dog.poll(watching=True)
    assert notice is not None and notice.level == "error"
    assert "no heartbeat for 1.7 s, timeout 1.5 s" in notice.text
    assert dog.finish().lost == notice.text


def test_the_same_process_coming_back_clears_the_loss() -> None:
    clock = FakeClock()
    dog = PhaseWatchdog(1.0, clock)
    dog.start()
    dog.heartbeat("session-a")
    assert len(polled(dog, clock, clock.now_s + 1.5)) == 1
    back = dog.heartbeat("session-a")
    assert back is not None and back.level == "warning" and "is back" in back.text
    assert dog.finish().lost is None


def test_a_restarted_process_during_the_test_keeps_the_loss() -> None:
    clock = FakeClock()
    dog = PhaseWatchdog(1.0, clock)
    dog.start()
    dog.heartbeat("session-a")
    polled(dog, clock, clock.now_s + 1.5)
    notice = dog.heartbeat("session-b")
    assert notice is not None and "restarted while the test ran" in notice.text
    assert dog.heartbeat("session-b") is None  # said once
    cover = dog.finish()
    assert cover.restarted and cover.lost is not None and cover.session == "session-a"


def test_the_watching_node_descheduled_is_not_a_silent_phase_node() -> None:
    clock = FakeClock()
    dog = PhaseWatchdog(1.0, clock)
    dog.start()
    dog.heartbeat("session-a")
    clock.now_s += 0.1
    assert dog.poll(watching=True) is None
    clock.now_s += 3.0  # the judge itself was off the CPU for 3 s: longer than the timeout
    assert polled(dog, clock, clock.now_s + 0.2) == []  # two polls before the waiting heartbeats are taken
    assert dog.heartbeat("session-a") is None
    assert polled(dog, clock, clock.now_s + 0.5) == []
    assert dog.finish().lost is None
    assert DESCHEDULED_S < 1.0


def test_not_watching_or_no_timeout_reports_nothing() -> None:
    clock = FakeClock()
    dog = PhaseWatchdog(1.0, clock)
    dog.start()
    clock.now_s += 5.0
    assert dog.poll(watching=False) is None
    off = PhaseWatchdog(0.0, clock)
    off.start()
    assert polled(off, clock, clock.now_s + 5.0) == []


def test_the_silence_named_reads_above_the_timeout_just_past_it() -> None:
    clock = FakeClock()
    dog = PhaseWatchdog(1.5, clock)
    dog.start()
    dog.heartbeat("session-a")
    assert polled(dog, clock, clock.now_s + 1.5, step_s=0.5) == []
    clock.now_s += 0.01
    assert dog.poll(watching=True) is None  # suspect
    clock.now_s += 0.01
    notice = dog.poll(watching=True)
    assert notice is not None and "no heartbeat for 1.52 s, timeout 1.5 s" in notice.text
