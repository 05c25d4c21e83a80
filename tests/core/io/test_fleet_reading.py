"""Reading a fleet store only reads (pantomon_core.io.fleet, ``open_store(..., read_only=True)``): an empty file
or database is no store and stays as it was, a store of schema version 1 is read as it is and migrated only by
``migrate_store``, a read-only file in a read-only directory is read, and nothing is created, migrated, locked or
written; the full integrity check finds a damaged index (named with the row's unit and test), a damaged row is
named with its unit and test and refuses its unit's history only. The same on a real PostgreSQL server (a
read-only transaction; a keyword/value address)."""

from __future__ import annotations

import hashlib
import sqlite3
from pathlib import Path

import pytest
from fleet_stores import (
    V1_INSERT,
    _v1_row,
    _v1_rows,
    damage_index,
    damage_row,
    pg_url,
    postgres_server,
    read_only,
    rec,
    side_files,
    v1_store,
)

from pantomon_core.errors import DamagedRecordError, StoreError
from pantomon_core.io.fleet import MIGRATIONS, POSTGRES, SCHEMA_VERSION, migrate_store, open_store
from pantomon_core.method.baseline import model_baseline
from pantomon_core.method.fleet_judgement import unit_baseline
from pantomon_core.model.params import PantographParams

__all__ = ["pg_url", "postgres_server"]  # the server fixtures of tests/fleet_stores.py, used here
T_LATER = 2_000_000_000.0


def digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


# --- SQLite ----------------------------------------------------------------------------------------------------
def test_reading_an_empty_file_finds_no_store_and_leaves_it_empty(tmp_path: Path) -> None:
    db = tmp_path / "e.db"
    db.touch()
    with pytest.raises(StoreError, match=r"no fleet store in .*e\.db: an empty file \(left unchanged\)"):
        open_store(db, read_only=True)
    assert db.stat().st_size == 0 and side_files(db) == []
    with pytest.raises(StoreError, match="no fleet store at"):
        open_store(tmp_path / "missing.db", read_only=True)
    assert not (tmp_path / "missing.db").exists()
    sqlite3.connect(tmp_path / "tables.db").execute("PRAGMA user_version = 1")  # an SQLite file without tables
    with pytest.raises(StoreError, match="no fleet store in .*an SQLite database without its tables"):
        open_store(tmp_path / "tables.db", read_only=True)


def test_a_version_1_store_is_read_as_it_is_and_migrated_only_on_demand(tmp_path: Path) -> None:
    db = v1_store(tmp_path / "v1.db")
    before = digest(db)
    with open_store(db, read_only=True) as store:
        assert store.schema_version == 1 and store.migrated_from is None
        history = store.history("PX-1")
        assert [r.test_id for r in history] == ["t1", "t2", "t3"]  # t2's repeat left out, as version 2 marks it
        assert history[1].digest == "sha256:t2" and history[0].sigmas == {} and history[0].covariance == ()
        assert store.count() == 3 and store.units() == ["PX-1"]
        assert [r.test_id for r in store.healthy_history("PX-1", before_s=history[2].started_s)] == ["t1", "t2"]
        with pytest.raises(StoreError, match="opened only to read"):
            store.record(rec("t9", day=9))
    assert digest(db) == before
    conn = sqlite3.connect(db)
    assert conn.execute("SELECT version FROM schema_version").fetchall() == [(1,)]
    conn.close()
    assert migrate_store(db) == (1, SCHEMA_VERSION)
    assert migrate_store(db) == (SCHEMA_VERSION, SCHEMA_VERSION)
    with open_store(db, read_only=True) as store:
        assert store.schema_version == SCHEMA_VERSION and len(store.history("PX-1")) == 3


def test_a_store_opened_to_write_says_it_migrated(tmp_path: Path) -> None:
    db = v1_store(tmp_path / "v1.db")
    with open_store(db) as store:
        assert (store.migrated_from, store.schema_version) == (1, SCHEMA_VERSION)
    with open_store(db) as store:
        assert store.migrated_from is None


def test_a_read_only_store_in_a_read_only_directory_is_read(tmp_path: Path) -> None:
    shared = tmp_path / "shared"
    shared.mkdir()
    db = shared / "fleet.db"
    with open_store(db) as store:
        for i in range(3):
            store.record(rec(f"t{i}", day=i))
    assert side_files(db) == []  # the writer closed it: no write-ahead log left
    before = digest(db)
    with read_only(shared):
        with open_store(db, read_only=True) as store:
            assert [r.test_id for r in store.history("PX-1")] == ["t0", "t1", "t2"]
            assert store.check().ok
        with pytest.raises(StoreError, match="is read-only to this process .*: it can be read"):  # to write
            open_store(db)
    assert digest(db) == before and side_files(db) == []


def test_reading_changes_nothing_and_blocks_no_writer(tmp_path: Path) -> None:
    db = tmp_path / "fleet.db"
    with open_store(db) as store:
        store.record(rec("t1"))
    before, mtime = digest(db), db.stat().st_mtime_ns
    with open_store(db, read_only=True) as store:
        assert len(store.history("PX-1")) == 1
    assert (digest(db), db.stat().st_mtime_ns) == (before, mtime)
    with open_store(db, read_only=True) as store:
        with open_store(db) as writer:  # a writer is not kept waiting by a reader
            assert writer.record(rec("t2", day=1))
        assert [r.test_id for r in store.history("PX-1")] == ["t1", "t2"]


def test_a_damaged_index_is_found_named_and_refused(tmp_path: Path) -> None:
    db = tmp_path / "fleet.db"
    with open_store(db) as store:
        for i in range(1, 11):
            store.record(rec(f"t{i}", day=i))
    damage_index(db, 5)
    conn = sqlite3.connect(db)
    assert conn.execute("PRAGMA quick_check").fetchall() == [("ok",)]  # what opening checked before
    assert len(conn.execute("SELECT id FROM tests WHERE unit_id = 'PX-1' ORDER BY started_s").fetchall()) == 9
    conn.close()
    before = digest(db)
    for read in (True, False):
        with pytest.raises(StoreError, match=r"is damaged \(integrity check: row 5 missing from index "
                                             r"tests_unit_time \(test t5 of unit PX-1\)"):
            open_store(db, read_only=read)
    assert digest(db) == before
    with open_store(db, read_only=True, verify=False) as store:
        found = store.check()
    assert not found.ok and found.tests == 10 and found.units == 1
    assert any("row 5 missing from index tests_unit_time (test t5 of unit PX-1)" in p for p in found.problems)


def test_a_damaged_row_is_named_and_the_other_units_are_read(tmp_path: Path) -> None:
    db = tmp_path / "fleet.db"
    with open_store(db) as store:
        for i in range(5):
            store.record(rec(f"a{i}", unit="PX-1", day=i, scale=1 + 0.002 * i))
        for i in range(3):
            store.record(rec(f"b{i}", unit="PX-2", day=i, scale=1 - 0.002 * i))
    damage_row(db, "b1")
    with open_store(db, read_only=True) as store:
        with pytest.raises(DamagedRecordError) as info:
            store.history("PX-2")
        assert (info.value.unit_id, info.value.test_id) == ("PX-2", "b1")
        assert "test b1 of unit PX-2 (row 7, started 2026-01-02T08:00:00.000Z): its params are not a JSON object" \
            in str(info.value)
        assert "pantomon store check" in str(info.value)
        assert [r.test_id for r in store.history("PX-1")] == [f"a{i}" for i in range(5)]
        used = unit_baseline(store, "PX-1", T_LATER, model_baseline(PantographParams()), "model", min_history=5)
        assert used.tests == 5
        assert "left out, damaged in the store: unit PX-2 (its test b1)" in used.description
        found = store.check()
    assert found.problems == ("damaged: test b1 of unit PX-2 (row 7, started 2026-01-02T08:00:00.000Z): its params "
                              "are not a JSON object of numbers (Expecting property name enclosed in double quotes: "
                              "line 1 column 2 (char 1))",)


@pytest.mark.parametrize(("column", "value", "what"), [
    ("started_s", "yesterday", "could not convert string to float"),
    ("covariance", "[[1, 2], [3]]", "the covariance must be 4 x 4"),
    ("z", '{"c_p": "high"}', "its z are not a JSON object of numbers"),
    ("threshold", "x", "its threshold 'x' is not a number"),
    ("verdict", b"\x00\x01", "its verdict b'\\x00\\x01' is not text"),
    ("unit_id", "PX 1", "expected 1 to 64 letters"),
])
def test_each_kind_of_damage_is_named(tmp_path: Path, column: str, value: object, what: str) -> None:
    db = tmp_path / "fleet.db"
    with open_store(db) as store:
        store.record(rec("t1"))
        store.record(rec("t2", day=1))
    damage_row(db, "t2", column, value)
    with open_store(db, read_only=True) as store:
        found = store.check()
    assert len(found.problems) == 1 and "damaged: test t2 of " in found.problems[0], found.problems
    assert what in found.problems[0], found.problems[0]


# --- PostgreSQL ------------------------------------------------------------------------------------------------
def _schemas(url: str) -> list[str]:
    import psycopg

    with psycopg.connect(url) as conn:
        return [str(r[0]) for r in conn.execute("SELECT schema_name FROM information_schema.schemata")]


def test_postgresql_reading_an_empty_database_creates_nothing(pg_url: str) -> None:
    with pytest.raises(StoreError, match="no fleet store in .*the database has no pantomon schema"):
        open_store(pg_url, read_only=True)
    assert "pantomon" not in _schemas(pg_url)


def test_postgresql_reads_in_a_read_only_transaction(pg_url: str) -> None:
    with open_store(pg_url) as store:
        store.record(rec("t1"))
    with open_store(pg_url, read_only=True) as store:
        assert store._fetch("SHOW transaction_read_only") == [("on",)]
        assert [r.test_id for r in store.history("PX-1")] == ["t1"]
        with pytest.raises(StoreError, match="opened only to read"):
            store.record(rec("t2", day=1))
        with pytest.raises(Exception, match="read-only transaction"):
            store._execute("CREATE TABLE pantomon.x (y int)")
        assert store.check().ok


def test_postgresql_version_1_is_read_as_it_is(pg_url: str) -> None:
    import psycopg

    with psycopg.connect(pg_url, autocommit=True) as conn, conn.transaction():
        conn.execute("CREATE SCHEMA pantomon")
        conn.execute("SET search_path TO pantomon")
        for statement in MIGRATIONS[1](POSTGRES):
            conn.execute(statement)
        for r in _v1_rows():
            conn.execute(V1_INSERT.format(", ".join(["%s"] * 19)), _v1_row(r))
    with open_store(pg_url, read_only=True) as store:
        assert store.schema_version == 1
        assert [r.test_id for r in store.history("PX-1")] == ["t1", "t2", "t3"]
    with psycopg.connect(pg_url) as conn:
        assert conn.execute("SELECT version FROM pantomon.schema_version").fetchall() == [(1,)]
    assert migrate_store(pg_url) == (1, SCHEMA_VERSION)


def test_postgresql_keyword_value_address_and_a_damaged_row(pg_url: str) -> None:
    import urllib.parse

    import psycopg

    parts = urllib.parse.urlsplit(pg_url)
    host = urllib.parse.parse_qs(parts.query)["host"][0]
    address = f"host={host} dbname={parts.path.lstrip('/')} user=pantomon password='not-used by trust'"
    with open_store(address) as store:
        assert store.location == f"host={host} dbname={parts.path.lstrip('/')} user=pantomon password=***"
        store.record(rec("t1"))
        store.record(rec("t2", day=1, unit="PX-2"))
    with psycopg.connect(pg_url, autocommit=True) as conn:
        conn.execute("UPDATE pantomon.tests SET z = '[1, 2]' WHERE test_id = 't2'")
    with open_store(address, read_only=True) as store:
        assert [r.test_id for r in store.history("PX-1")] == ["t1"]
        with pytest.raises(DamagedRecordError, match="test t2 of unit PX-2"):
            store.history("PX-2")
        problems = store.check().problems
    assert len(problems) == 1 and problems[0].startswith("damaged: test t2 of unit PX-2 (row 2, started ")


def test_the_check_of_a_corrupt_file_lists_what_it_cannot_read(tmp_path: Path) -> None:
    from fleet_stores import _full_store

    data = bytearray(_full_store(tmp_path / "whole.db"))
    middle = len(data) // 2 // 4096 * 4096
    garbled, truncated = tmp_path / "garbled.db", tmp_path / "truncated.db"
    garbled.write_bytes(bytes(data[:middle]) + b"\xff" * 4096 + bytes(data[middle + 4096:]))
    truncated.write_bytes(bytes(data[:middle]))
    for db in (garbled, truncated):
        before = digest(db)
        for read in (True, False):
            with pytest.raises(StoreError, match="is (corrupt|damaged)"):
                open_store(db, read_only=read)
        assert digest(db) == before
    with open_store(garbled, read_only=True, verify=False) as store:
        found = store.check()
    assert found.problems[0] == "integrity check: the file is corrupt (database disk image is malformed)"
    assert found.problems[1].startswith("the stored tests cannot be read (")
    with pytest.raises(StoreError, match="is corrupt .database disk image is malformed"):
        open_store(truncated, read_only=True, verify=False)
