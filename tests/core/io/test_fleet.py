"""The fleet store (pantomon_core.io.fleet): round trip, migrations from an empty file and from schema version 1,
two writer processes at once, corrupt and foreign files (refused, never changed), the same test twice (kept once);
the same on a real PostgreSQL server this module starts; the unit-history baseline chosen from the store; and the
live judge's records (pantomon_core.live)."""

from __future__ import annotations

import json
import multiprocessing
import shutil
import sqlite3
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from fleet_stores import COV, NOMINAL, T0, V1_INSERT, _full_store, _v1_row, _v1_rows, pg_url, postgres_server, rec

from pantomon_core.errors import StoreError
from pantomon_core.io import messages
from pantomon_core.io.events import run_event, test_unit
from pantomon_core.io.fleet import (
    MIGRATIONS,
    POSTGRES,
    SCHEMA_VERSION,
    SQLITE,
    SQLITE_APPLICATION_ID,
    TestRecord,
    bag_digest,
    open_store,
)
from pantomon_core.live.segmenter import Segment
from pantomon_core.method.baseline import model_baseline
from pantomon_core.method.fleet_judgement import UNIT_HISTORY, unit_baseline

__all__ = ["pg_url", "postgres_server"]  # the server fixtures of tests/fleet_stores.py, used here

def without_recorded(r: TestRecord) -> TestRecord:
    return TestRecord(**{**r.__dict__, "recorded": None})


# --- SQLite --------------------------------------------------------------------------------------------------
def test_round_trip_in_time_order_and_the_healthy_history(tmp_path: Path) -> None:
    db = tmp_path / "fleet.db"
    written = [rec("t3", day=3), rec("t1", day=1), rec("leak", verdict="DEGRADED", day=2, scale=0.95),
               rec("t4", verdict="UNKNOWN", day=4, params={}, sigmas={}, covariance=(), z={}, threshold=None),
               rec("other", unit="PX-2", day=0), rec("anon", unit=None, day=5)]
    with open_store(db) as store:
        assert store.schema_version == SCHEMA_VERSION
        assert [store.record(r) for r in written] == [True] * 6
        history = store.history("PX-1")
        assert [r.test_id for r in history] == ["t1", "leak", "t3", "t4"]  # by start time, not by writing
        assert without_recorded(history[1]) == written[2]
        assert without_recorded(history[0]) == written[1]
        assert history[1].fault() == {"type": "dashpot_leak", "severity": pytest.approx(0.05), "uncertainty": 0.025}
        assert history[1].params["c_p"] == pytest.approx(0.95 * NOMINAL.c_p, rel=1e-15)
        assert history[1].covariance == COV
        assert history[0].started == "2026-01-02T08:00:00.000Z"
        assert history[0].recorded is not None and history[0].recorded.endswith("Z")
        assert [r.test_id for r in store.healthy_history("PX-1")] == ["t1", "t3"]  # DEGRADED, UNKNOWN never
        assert [r.test_id for r in store.healthy_history("PX-1", before_s=T0 + 86400 * 3)] == ["t1"]
        assert store.units() == ["PX-1", "PX-2"]
        assert store.count() == 6
    with open_store(db, create=False) as again:  # reopened: the same records
        assert [without_recorded(r) for r in again.history("PX-1")] == [written[i] for i in (1, 2, 0, 3)]
        as_json = again.history("PX-1")[1].as_dict()
    assert {"test_id", "time", "verdict", "fault", "params"} <= set(as_json)
    assert json.loads(json.dumps(as_json))["fault"]["type"] == "dashpot_leak"


def test_the_same_test_twice_is_kept_once(tmp_path: Path) -> None:
    with open_store(tmp_path / "fleet.db") as store:
        assert store.record(rec("t1"))
        assert not store.record(rec("t1"))  # the same bag again
        assert not store.record(rec("t1-copy", digest="sha256:t1"))  # the same bag under another name
        # the same unit, test id and start from another source (live, then its bag): one test
        assert not store.record(rec("t1", digest="sha256:live-of-t1", source="live:/health_judge"))
        same = store.existing(rec("t1", digest="sha256:live-of-t1"))
        assert same is not None and same.source == "bags/t1"
        assert store.record(rec("t1", day=1, digest="sha256:t1-next-day"))  # the same id a day later: another test
        # tests of no unit are told apart by their digest alone
        assert store.record(rec("a", unit=None, digest="sha256:a1")) and store.record(rec("a", unit=None,
                                                                                         digest="sha256:a2"))
        assert store.count() == 4


def test_a_new_store_from_a_missing_or_an_empty_file(tmp_path: Path) -> None:
    for db in (tmp_path / "missing.db", tmp_path / "empty.db"):
        if db.name == "empty.db":
            db.touch()
        with open_store(db) as store:
            assert store.record(rec("t1"))
        conn = sqlite3.connect(db)
        assert conn.execute("SELECT version FROM schema_version").fetchall() == [(SCHEMA_VERSION,)]
        assert conn.execute("SELECT value FROM store_info WHERE key = 'application'").fetchone() == \
            ("pantomon fleet store",)
        assert conn.execute("PRAGMA application_id").fetchone() == (SQLITE_APPLICATION_ID,)
        assert conn.execute("PRAGMA journal_mode").fetchone() == ("wal",)
        assert conn.execute("PRAGMA integrity_check").fetchone() == ("ok",)
        conn.close()
    with pytest.raises(StoreError, match="no fleet store at"):
        open_store(tmp_path / "nowhere.db", create=False)
    assert not (tmp_path / "nowhere.db").exists()
    with pytest.raises(StoreError, match="no directory"):
        open_store(tmp_path / "no" / "such" / "dir.db")


def test_migration_from_schema_version_1(tmp_path: Path) -> None:
    db = tmp_path / "v1.db"
    conn = sqlite3.connect(db)
    for statement in MIGRATIONS[1](SQLITE):
        conn.execute(statement)
    for r in _v1_rows():
        conn.execute(V1_INSERT.format(", ".join("?" * 19)), _v1_row(r))
    conn.commit()
    conn.close()
    with open_store(db) as store:
        assert store.schema_version == 2
        history = store.history("PX-1")
        assert [r.test_id for r in history] == ["t1", "t2", "t3"]  # the repeated t2 marked, not deleted
        assert history[1].digest == "sha256:t2"
        assert history[0].params["c_p"] == pytest.approx(NOMINAL.c_p) and history[0].sigmas == {}
        assert history[0].covariance == ()
        assert not store.record(rec("t3", day=3, digest="sha256:t3-live"))  # identity unique from version 2 on
        assert store.record(rec("t4", day=4))
        assert store.history("PX-1")[-1].sigmas["c_p"] == 0.014
        # tests of version 1 carry no uncertainties: they join no unit history
        prior = model_baseline(NOMINAL)
        assert unit_baseline(store, "PX-1", T0 + 86400 * 9, prior, "model", min_history=1).tests == 1
    conn = sqlite3.connect(db)
    assert conn.execute("SELECT COUNT(*) FROM tests").fetchone() == (5,)
    assert conn.execute("SELECT COUNT(*) FROM tests WHERE duplicate_of IS NOT NULL").fetchone() == (1,)
    assert conn.execute("SELECT version FROM schema_version").fetchone() == (2,)
    assert conn.execute("PRAGMA integrity_check").fetchone() == ("ok",)
    conn.close()


def test_a_store_of_a_newer_schema_is_refused_unchanged(tmp_path: Path) -> None:
    db = tmp_path / "future.db"
    with open_store(db) as store:
        store.record(rec("t1"))
    conn = sqlite3.connect(db)
    conn.execute("UPDATE schema_version SET version = 3")
    conn.commit()
    conn.close()
    before = db.read_bytes()
    with pytest.raises(StoreError, match="schema version 3, newer than this pantomon's"):
        open_store(db)
    assert db.read_bytes() == before


def _write_many(location: str, who: int, n: int, barrier: object) -> None:
    barrier.wait()  # type: ignore[attr-defined]
    with open_store(location) as store:  # both processes create (and migrate) the new store at once
        for i in range(n):
            assert store.record(rec(f"w{who}-{i}", day=who * 100 + i, scale=1.0 + 0.001 * i))
        for i in range(5):  # the same five tests from both: kept once
            store.record(rec(f"shared-{i}", day=1000 + i))


def _two_writers(location: str) -> None:
    ctx = multiprocessing.get_context("fork")
    barrier = ctx.Barrier(2)
    procs = [ctx.Process(target=_write_many, args=(location, who, 50, barrier)) for who in (1, 2)]
    for p in procs:
        p.start()
    for p in procs:
        p.join(120)
    assert [p.exitcode for p in procs] == [0, 0]
    with open_store(location) as store:
        history = store.history("PX-1")
        assert store.count() == 105
        assert sorted(r.test_id for r in history) == sorted(
            [f"w{w}-{i}" for w in (1, 2) for i in range(50)] + [f"shared-{i}" for i in range(5)])
        w1 = [r for r in history if r.test_id.startswith("w1-")]
        assert [r.params["c_p"] for r in w1] == pytest.approx([NOMINAL.c_p * (1 + 0.001 * i) for i in range(50)])


def test_two_writer_processes_at_once(tmp_path: Path) -> None:
    db = tmp_path / "shared.db"
    _two_writers(str(db))
    conn = sqlite3.connect(db)
    assert conn.execute("PRAGMA integrity_check").fetchone() == ("ok",)
    assert conn.execute("SELECT COUNT(*) FROM tests").fetchone() == (105,)
    conn.close()


@pytest.mark.parametrize("damage", ["random bytes", "truncated", "foreign sqlite", "text file"])
def test_a_corrupt_or_foreign_file_is_refused_and_left_unchanged(tmp_path: Path, damage: str) -> None:
    db = tmp_path / "store.db"
    if damage == "random bytes":
        db.write_bytes(np.random.default_rng(7).integers(0, 256, 20000, dtype=np.uint8).tobytes())
        match = "not an SQLite database"
    elif damage == "truncated":
        data = _full_store(tmp_path / "whole.db")
        assert len(data) > 100_000
        db.write_bytes(data[: len(data) // 2 // 4096 * 4096])
        match = "is corrupt"
    elif damage == "foreign sqlite":
        conn = sqlite3.connect(db)
        conn.execute("CREATE TABLE readings (t REAL, x REAL)")
        conn.execute("INSERT INTO readings VALUES (1.0, 2.0)")
        conn.commit()
        conn.close()
        match = "not a pantomon fleet store .*readings"
    else:
        db.write_text("unit,test\nPX-1,t1\n")
        match = "not an SQLite database"
    before = db.read_bytes()
    with pytest.raises(StoreError, match=match):
        open_store(db)
    assert db.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith("store.db")) == ["store.db"]


def test_bag_digest_is_of_the_content(tmp_path: Path) -> None:
    bag = tmp_path / "a.bag"
    bag.mkdir()
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: {}\n")
    (bag / "a.bag_0.mcap").write_bytes(b"\x89MCAP0\r\n" + bytes(range(256)) * 40)
    d = bag_digest(bag)
    assert d.startswith("sha256:") and len(d) == 7 + 64
    shutil.copytree(bag, tmp_path / "renamed.bag")
    assert bag_digest(tmp_path / "renamed.bag") == d
    data = bytearray((bag / "a.bag_0.mcap").read_bytes())
    data[100] ^= 1
    (tmp_path / "renamed.bag" / "a.bag_0.mcap").write_bytes(bytes(data))
    assert bag_digest(tmp_path / "renamed.bag") != d
    assert bag_digest(bag / "a.bag_0.mcap").startswith("sha256:")
    with pytest.raises(StoreError, match="cannot read the bag"):
        bag_digest(tmp_path / "missing.mcap")


def test_the_unit_history_baseline_from_the_store(tmp_path: Path) -> None:
    prior = model_baseline(NOMINAL)
    with open_store(tmp_path / "fleet.db") as store:
        for i in range(4):
            store.record(rec(f"h{i}", day=i, scale=1.0 + 0.002 * (i - 1.5)))
        store.record(rec("leak", verdict="FAULTY", day=4, scale=0.7))
        store.record(rec("other", unit="PX-2", day=4.5))
        fleet = unit_baseline(store, "PX-1", T0 + 86400 * 10, prior, "model baseline")
        assert not fleet.unit_history and fleet.baseline is prior  # 4 healthy tests: the FAULTY one never counts
        store.record(rec("h4", day=5))
        own = unit_baseline(store, "PX-1", T0 + 86400 * 10, prior, "model baseline")
        assert own.tests == 5 and own.baseline.kind == UNIT_HISTORY
        assert "5 healthy tests of unit PX-1" in own.description
        assert own.baseline.param_mean["c_p"] == pytest.approx(NOMINAL.c_p, rel=0.01)
        assert own.baseline.param_spread["c_p"] < 0.5 * prior.param_spread["c_p"]  # tighter than the fleet
        # a test before the fifth, or the fifth itself (by its digest), sees only four
        assert not unit_baseline(store, "PX-1", T0 + 86400 * 5, prior, "model").unit_history
        assert not unit_baseline(store, "PX-1", T0 + 86400 * 10, prior, "model",
                                 exclude_digest="sha256:h4").unit_history
        assert unit_baseline(store, "PX-1", T0 + 86400 * 10, prior, "model", min_history=6).tests == 0


def test_the_variation_is_also_measured_on_the_other_units(tmp_path: Path) -> None:
    """The store's other units' healthy tests (never the unit's own, nor a test after the one judged, nor a FAULTY
    one) measure the test-to-test variation beside the unit's history."""
    prior = model_baseline(NOMINAL)
    with open_store(tmp_path / "fleet.db") as store:
        for i in range(5):
            store.record(rec(f"h{i}", day=i))
        alone = unit_baseline(store, "PX-1", T0 + 86400 * 10, prior, "model")
        assert "other units" not in alone.description and "pooled_units" not in (alone.baseline.prior or {})
        for u, n in (("PX-2", 3), ("PX-3", 4), ("PX-4", 1)):  # PX-4: one test says nothing of the variation
            for i in range(n):
                store.record(rec(f"{u}-{i}", unit=u, day=i, scale=1.0 + 0.01 * (i - 1)))
        store.record(rec("PX-2-late", unit="PX-2", day=20, scale=1.3))
        store.record(rec("PX-3-leak", unit="PX-3", day=5, verdict="FAULTY", scale=0.7))
        pooled = unit_baseline(store, "PX-1", T0 + 86400 * 10, prior, "model")
        assert pooled.tests == 5
        assert "measured on 7 tests of 2 other units" in pooled.description
        assert pooled.baseline.prior is not None and pooled.baseline.prior["pooled_units"] == 2
        # the others' c_p scatters by 1 % against their 1.4 % noise: the pooled excess is negative on c_p (noise),
        # so the variation it measures stays below the stated one, and the unit's own mean is unchanged
        assert pooled.baseline.prior["pooled_variation"]["c_p"] < 0
        assert pooled.baseline.param_mean["c_p"] == pytest.approx(alone.baseline.param_mean["c_p"], rel=1e-9)
        assert pooled.baseline.param_spread["c_p"] <= alone.baseline.param_spread["c_p"]


# --- unit ids in test events ---------------------------------------------------------------------------------
def test_test_events_name_their_unit(tmp_path: Path) -> None:
    from pantomon_core.errors import AnalysisError, MessageError
    from pantomon_core.rig.plan import TestPlan, TestRun
    from pantomon_core.rig.shaker import Release

    run = TestRun("test-1", TestPlan(Release()), 5_000_000_000, unit_id="PX-1")
    event = run_event(run, "start", 5_000_000_000, {"kind": "release"})
    assert list(event)[:3] == ["event", "test_id", "unit_id"] and event["unit_id"] == "PX-1"
    assert event["stamp_s"] == 5.0
    messages.validate("test_event", event)
    assert "unit_id" not in run_event(TestRun("test-2", TestPlan(Release()), 0), "end", 0)
    assert test_unit([event]) == "PX-1"
    assert test_unit([event], "PX-1") == "PX-1"
    assert test_unit([{"event": "start"}], "PX-9") == "PX-9"
    with pytest.raises(AnalysisError, match="name unit PX-1, not PX-2: refused"):
        test_unit([event], "PX-2")
    with pytest.raises(MessageError, match="unit id 'PX 1'"):
        test_unit([], "PX 1")
    with pytest.raises(MessageError):
        messages.test_event("t", "start", 1.0, unit_id="bad/unit")


# --- the live judge ------------------------------------------------------------------------------------------
def _segment(unit: str | None, test_id: str, start_s: float, seed: int, leak: float = 0.0) -> Segment:
    from pantomon_core.model.faults import Fault, apply_faults
    from pantomon_core.rig.accelerometer import AccelerometerModel
    from pantomon_core.rig.shaker import Release
    from pantomon_core.rig.simulation import SimulationConfig, simulate_test

    sensor = AccelerometerModel.with_noise_std(0.02, 200.0)
    faults = [Fault.parse(f"dashpot_leak={leak}")] if leak else []
    r = simulate_test(apply_faults(NOMINAL, faults), Release(0.02, 2.0),
                      SimulationConfig(rate_hz=200.0, duration_s=30.0, seed=seed, frame_sensor=sensor,
                                       head_sensor=sensor))
    t = start_s + r.t_s
    events = tuple(messages.test_event(test_id, kind, stamp, {"kind": "release"} if kind == "start" else None,
                                       unit_id=unit)
                   for kind, stamp in (("start", t[0]), ("release", start_s + 2.0), ("end", t[-1])))
    return Segment(test_id, t, r.frame_specific_force, t.copy(), r.head_specific_force.copy(), start_s + 2.0,
                   start_s=float(t[0]), end_s=float(t[-1]), events=events)


def test_the_live_judge_records_each_final_verdict_and_uses_the_unit_history(tmp_path: Path) -> None:
    from pantomon_core.live.judge_loop import FinalOut, JudgeLoop
    from pantomon_core.live.judging import FleetConfig, load_judge_baseline, segment_digest
    from pantomon_core.live.message_builders import final_verdict
    from pantomon_core.live.segmenter import Segmenter
    from pantomon_core.live.watchdog import PhaseCover

    db = tmp_path / "live.db"
    loop = JudgeLoop(load_judge_baseline(), processes=False, firm_verdicts=False,
                     fleet=FleetConfig(str(db), min_history=1, source="live:/health_judge"))
    segs = [_segment("PX-7", "live-1", T0, seed=1), _segment("PX-7", "live-2", T0 + 86400, seed=2, leak=0.05),
            _segment("PX-7", "live-3", T0 + 2 * 86400, seed=3)]
    segs.append(replace(_segment("PX-7", "live-4", T0 + 3 * 86400, seed=4), aborted=True, reason="watchdog"))
    finals: list[FinalOut] = []
    for seg in segs:
        loop.finished(seg, PhaseCover())
        deadline = time.monotonic() + 60
        while len(finals) < segs.index(seg) + 1 and time.monotonic() < deadline:
            finals += [o for o in loop.poll(Segmenter()) if isinstance(o, FinalOut)]
            time.sleep(0.01)
    loop.shutdown()
    judged = [f.judged for f in finals]
    assert [j.verdict for j in judged] == ["HEALTHY", "DEGRADED", "HEALTHY", "UNKNOWN"]
    assert [j.store for j in judged] == ["recorded"] * 4
    assert [j.unit_id for j in judged] == ["PX-7"] * 4
    assert judged[0].baseline == ""  # no history yet: the judge's own baseline
    assert "1 healthy tests of unit PX-7" in judged[1].baseline  # the leak, against live-1 alone
    assert "1 healthy tests of unit PX-7" in judged[2].baseline  # the DEGRADED leak never joined the history
    msg = final_verdict("live-2", 1.0, "model baseline", judged[1], 6000, 0.5)
    assert list(msg)[:4] == ["verdict", "unit_id", "test_id", "fault"] and msg["unit_id"] == "PX-7"
    assert msg["baseline"].startswith("unit_history baseline")
    messages.validate("verdict", msg)
    with open_store(db) as store:
        history = store.history("PX-7")
        assert [(r.test_id, r.verdict, r.baseline_kind) for r in history] == [
            ("live-1", "HEALTHY", "model"), ("live-2", "DEGRADED", "unit_history"),
            ("live-3", "HEALTHY", "unit_history"), ("live-4", "UNKNOWN", "unit_history")]
        assert history[1].fault_type == "dashpot_leak" and 0.02 < (history[1].fault_severity or 0) < 0.08
        assert history[0].digest == segment_digest(segs[0])
        assert history[0].source == "live:/health_judge" and history[0].started_s == T0
        assert history[3].params == {} and "aborted" in history[3].reason


# --- PostgreSQL ----------------------------------------------------------------------------------------------


def test_postgresql_round_trip_and_the_same_test_twice(pg_url: str) -> None:
    written = [rec("t3", day=3), rec("t1", day=1), rec("leak", verdict="FAULTY", day=2, scale=0.7),
               rec("anon", unit=None)]
    with open_store(pg_url) as store:
        assert store.schema_version == SCHEMA_VERSION
        assert [store.record(r) for r in written] == [True] * 4
        assert not store.record(rec("t1", day=1))
        assert not store.record(rec("t1", day=1, digest="sha256:t1-live"))
        assert store.record(rec("t1", day=7, digest="sha256:t1-later"))
    with open_store(pg_url) as store:  # reopened: nothing to migrate, the same rows
        history = store.history("PX-1")
        assert [r.test_id for r in history] == ["t1", "leak", "t3", "t1"]
        assert without_recorded(history[1]) == written[2]
        assert history[0].started_s == T0 + 86400 and history[0].covariance == COV
        assert [r.test_id for r in store.healthy_history("PX-1", before_s=T0 + 86400 * 5)] == ["t1", "t3"]
        assert store.count() == 5 and store.units() == ["PX-1"]


def test_postgresql_migration_from_schema_version_1(pg_url: str) -> None:
    import psycopg

    with psycopg.connect(pg_url, autocommit=True) as conn, conn.transaction():
        conn.execute("CREATE SCHEMA pantomon")
        conn.execute("SET search_path TO pantomon")
        for statement in MIGRATIONS[1](POSTGRES):
            conn.execute(statement)
        for r in _v1_rows():
            conn.execute(V1_INSERT.format(", ".join(["%s"] * 19)), _v1_row(r))
    with open_store(pg_url) as store:
        assert store.schema_version == 2
        assert [r.test_id for r in store.history("PX-1")] == ["t1", "t2", "t3"]
        assert store.history("PX-1")[0].sigmas == {}
        assert not store.record(rec("t3", day=3, digest="sha256:t3-live"))
        assert store.record(rec("t4", day=4))
    with psycopg.connect(pg_url) as conn:
        assert conn.execute("SELECT version FROM pantomon.schema_version").fetchall() == [(2,)]
        assert conn.execute("SELECT COUNT(*) FROM pantomon.tests WHERE duplicate_of IS NOT NULL").fetchone() == (1,)


def test_postgresql_two_writer_processes_at_once(pg_url: str) -> None:
    _two_writers(pg_url)


def test_postgresql_refuses_what_is_not_a_store(pg_url: str, postgres_server: str) -> None:
    import psycopg

    with psycopg.connect(pg_url, autocommit=True) as conn:
        conn.execute("CREATE SCHEMA pantomon")
        conn.execute("CREATE TABLE pantomon.tests (x int)")
    with pytest.raises(StoreError, match="not a pantomon fleet store"):
        open_store(pg_url)
    with pytest.raises(StoreError, match=r"cannot reach the fleet store postgresql://pantomon:\*\*\*@"):
        open_store(postgres_server.format(db="no_such_db").replace("pantomon@", "pantomon:secret@"))


def test_the_live_looks_use_the_units_history_read_by_the_worker(tmp_path: Path) -> None:
    from pantomon_core.live.judge_loop import FinalOut, FirmOut, JudgeLoop
    from pantomon_core.live.judging import FleetConfig, load_judge_baseline
    from pantomon_core.live.message_builders import firm_verdict
    from pantomon_core.live.segmenter import Segmenter
    from pantomon_core.live.watchdog import PhaseCover

    db = tmp_path / "looks.db"
    with open_store(db) as store:
        store.record(rec("earlier", unit="PX-7", day=-1))
    loop = JudgeLoop(load_judge_baseline(), processes=False,
                     fleet=FleetConfig(str(db), min_history=1, source="live:/health_judge"))
    seg = _segment("PX-7", "live-9", T0, seed=5)
    segmenter = Segmenter(auto=False)
    start, release, end = seg.events
    segmenter.on_event(start)
    loop.test_started()
    outs: list[FirmOut | FinalOut] = []
    step = 50  # 0.25 s blocks at 200 Hz
    for k in range(0, seg.frame_t.shape[0], step):
        t = seg.frame_t[k:k + step]
        if release is not None and t[0] >= release["stamp_s"] and segmenter.release_s is None:
            segmenter.on_event(release)
        segmenter.add_block("frame", t, seg.frame_xyz[k:k + step])
        done = segmenter.add_block("head", seg.head_t[k:k + step], seg.head_xyz[k:k + step])
        assert done is None
        for _ in range(3):
            outs += loop.poll(segmenter)
            time.sleep(0.005)
        if any(isinstance(o, FirmOut) for o in outs):
            break
    firm = next(o for o in outs if isinstance(o, FirmOut))
    assert firm.unit_id == "PX-7"
    assert firm.baseline.startswith("unit_history baseline: 1 healthy tests of unit PX-7")
    assert firm.look.verdict == "HEALTHY"
    msg = firm_verdict(firm.test_id, 3.0, firm.baseline, firm.look, firm.unit_id)
    assert list(msg)[:4] == ["verdict", "unit_id", "test_id", "fault"]
    messages.validate("verdict", msg)
    segmenter.add_block("frame", seg.frame_t[k + step:], seg.frame_xyz[k + step:])
    segmenter.add_block("head", seg.head_t[k + step:], seg.head_xyz[k + step:])
    finished = segmenter.on_event(end)
    assert finished is not None
    loop.finished(finished, PhaseCover())
    deadline = time.monotonic() + 60
    while not any(isinstance(o, FinalOut) for o in outs) and time.monotonic() < deadline:
        outs += loop.poll(segmenter)
        time.sleep(0.01)
    loop.shutdown()
    final = next(o for o in outs if isinstance(o, FinalOut))
    assert (final.judged.verdict, final.judged.unit_id, final.judged.store) == ("HEALTHY", "PX-7", "recorded")
    assert final.judged.baseline == firm.baseline
