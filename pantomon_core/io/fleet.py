"""The fleet store: every judged test of every pantograph.

It is an embedded SQLite file (a path) or a PostgreSQL database (a ``postgresql://`` URL, for an operator whose rigs
share one store).

One row per judged test (:class:`TestRecord`): the unit (the pantograph's serial) and the test id, the test's start,
the verdict and its reason, the fault's kind, severity and uncertainty, the identified parameters (c_p N s/m, k_p
N/m, k_s N/m, m_s kg) with their relative 1-sigma uncertainties, the z of each and the threshold, the baseline it
was judged against (kind, digest, description), where it came from (a bag's path, or the live judge) with the
digest of that source, and the software version. Opening a store to write creates it (an empty or missing file)
or migrates it to the current schema; opening it to read (``open_store(..., read_only=True)``: ``pantomon history``,
``pantomon report --db``) creates, migrates, locks and writes nothing, and reads a store of an older schema as it
is. :meth:`FleetStore.history` gives a unit's tests in time order, :meth:`FleetStore.healthy_history` only those
judged HEALTHY (DEGRADED, FAULTY and UNKNOWN tests never join it); a stored test that cannot be read back (a
damaged row) is named with its unit and test (:class:`DamagedRecordError`) and refuses its unit's history only.
:meth:`FleetStore.check` is the full check (``pantomon store check``).

Schema versions (table ``schema_version``, one row; :data:`MIGRATIONS`, all pending ones in one transaction):

1. ``store_info`` (what the database is: ``application = pantomon fleet store``), ``tests`` (one row per test,
   unique by ``digest``), an index by unit and time.
2. ``tests.sigmas`` and ``tests.covariance`` (the parameters' uncertainties; NULL on rows written at version 1:
   such tests join no history), ``tests.duplicate_of``,
   and one test kept once by its identity: unique (``unit_id``, ``test_id``, ``started_s``) among the rows that are
   no duplicate (rows of version 1 that repeat an earlier row's identity are marked ``duplicate_of`` it, never
   deleted).

The same test is kept once: a second record with the digest of one stored (the same bag, however named or
copied: :func:`bag_digest`; the same live test) or, for a named unit, with the identity of one stored (the test
recorded live and then from its bag) is not written, and :meth:`FleetStore.record` returns False.

Concurrency: each write is one transaction. SQLite: WAL journal, ``BEGIN IMMEDIATE`` (one writer at a time, the
others wait up to :data:`BUSY_TIMEOUT_S`), readers never blocked; PostgreSQL: transactions and the unique
constraints (a concurrent duplicate waits for the first and is then skipped), an advisory lock around migrations.

A file that is not an SQLite database (corrupt, or another kind of file), an SQLite database that fails its full
integrity check (``PRAGMA integrity_check``, on every opening: about 60 ms for 20 000 tests), or one that holds
other tables than a pantomon store's is refused (:class:`StoreError`) before anything is written: the file is left
as it was. So is a store of a newer schema than this software's. A PostgreSQL address is printed without its
password (:mod:`pantomon_core.io.store_address`).
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import math
import os
import re
import sqlite3
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

from pantomon_core.errors import DamagedRecordError, MessageError, StoreError
from pantomon_core.io.events import TestIdentity, check_unit_id, test_identity
from pantomon_core.io.store_address import is_postgres, redact, scrub
from pantomon_core.model.params import FITTED

SCHEMA_VERSION = 2
"""The schema this software writes; older stores are migrated when opened, newer ones refused."""
APPLICATION = "pantomon fleet store"
SQLITE_APPLICATION_ID = 0x50544D4E
"""``PRAGMA application_id`` of a pantomon store file (``PTMN``)."""
SQLITE_MAGIC = b"SQLite format 3\x00"
BUSY_TIMEOUT_S = 30.0
"""How long a writer waits for another's transaction (SQLite's busy timeout), s."""
PG_SCHEMA = "pantomon"
"""The PostgreSQL schema (namespace) the store's tables live in, inside the URL's database."""
PG_MIGRATION_LOCK = 0x50544D4E
"""The advisory lock key that serialises migrations of a PostgreSQL store."""
PG_CONNECT_TIMEOUT_S = 10
HEALTHY = "HEALTHY"
"""The verdict word of a healthy test (:class:`pantomon_core.method.verdict.Verdict`): the healthy history."""


def _iso(seconds: float) -> str:
    return _dt.datetime.fromtimestamp(seconds, _dt.UTC).isoformat(timespec="milliseconds").replace("+00:00", "Z")


def _now_iso() -> str:
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds").replace("+00:00", "Z")


@dataclass(frozen=True)
class TestRecord:
    """One judged test as the store keeps it.

    Parameters
    ----------
    unit_id : str or None
        The pantograph's serial; None: not named (such a test is in no unit's history).
    test_id : str
        The test's id (its events'; a bag without events: the bag's name).
    started_s : float
        The test's start, s since the epoch (UTC; ROS time of its start event).
    verdict : str
        HEALTHY, DEGRADED, FAULTY or UNKNOWN.
    reason : str
        Why.
    fault_type : str or None
        The fault found (DEGRADED, FAULTY); None when there is none.
    fault_severity : float or None
        Its severity, a fraction; None when there is none or it was not estimated.
    fault_uncertainty : float or None
        The severity's 95 % half-width; None likewise.
    params : mapping of str to float
        The identified c_p (N s/m), k_p (N/m), k_s (N/m) and m_s (kg); empty when not identified.
    sigmas : mapping of str to float
        Their relative 1-sigma uncertainties from the test's noise; empty: unknown.
    covariance : sequence of sequence of float, shape (4, 4)
        Their relative covariance in the order c_p, k_p, k_s, m_s; empty: unknown.
    z : mapping of str to float
        Each parameter's z against the baseline.
    threshold : float or None
        The detection threshold on it; None: not judged.
    baseline_kind : str
        The baseline judged against: ``model``, ``recordings``, ``unit_history``, ...
    baseline_digest : str
        A digest of its numbers.
    baseline : str
        It in words.
    source : str
        Where the test came from: a bag's path, or ``live:<node>``.
    digest : str
        ``sha256:...`` of the source (:func:`bag_digest`; a live test: of its samples), the test's key.
    software_version : str
        pantomon's version that judged it.
    recorded : str or None
        When the store took it (ISO 8601 UTC; set by the store); None: not stored yet.

    Raises
    ------
    StoreError
        An invalid unit id, no test id, digest or verdict, a start that is no time, or values or a covariance
        that are not finite numbers.
    """

    unit_id: str | None
    test_id: str
    started_s: float
    verdict: str
    reason: str = ""
    fault_type: str | None = None
    fault_severity: float | None = None
    fault_uncertainty: float | None = None
    params: Mapping[str, float] = field(default_factory=dict)
    sigmas: Mapping[str, float] = field(default_factory=dict)
    covariance: Sequence[Sequence[float]] = ()
    z: Mapping[str, float] = field(default_factory=dict)
    threshold: float | None = None
    baseline_kind: str = ""
    baseline_digest: str = ""
    baseline: str = ""
    source: str = ""
    digest: str = ""
    software_version: str = ""
    recorded: str | None = None

    def __post_init__(self) -> None:
        """Refuse an invalid record (see Raises)."""
        try:
            if self.unit_id is not None:
                check_unit_id(self.unit_id)
        except MessageError as exc:
            raise StoreError(f"test record: {exc}") from exc
        if not self.test_id:
            raise StoreError("test record: no test id")
        if not self.digest:
            raise StoreError(f"test record {self.test_id}: no digest")
        if not self.verdict:
            raise StoreError(f"test record {self.test_id}: no verdict")
        if not (isinstance(self.started_s, (int, float)) and math.isfinite(self.started_s)):
            raise StoreError(f"test record {self.test_id}: start {self.started_s!r} is no time")
        for name in ("params", "sigmas", "z"):
            values: Mapping[str, float] = getattr(self, name)
            bad = [k for k, v in values.items() if not (isinstance(v, (int, float)) and math.isfinite(v))]
            if bad:
                raise StoreError(f"test record {self.test_id}: {name} of {', '.join(bad)} not finite numbers")
        if self.covariance and not (len(self.covariance) == len(FITTED)
                                    and all(len(row) == len(FITTED) for row in self.covariance)
                                    and all(math.isfinite(x) for row in self.covariance for x in row)):
            raise StoreError(f"test record {self.test_id}: the covariance must be {len(FITTED)} x {len(FITTED)} "
                             "finite numbers")
        for name in ("fault_severity", "fault_uncertainty", "threshold"):
            v = getattr(self, name)
            if v is not None and not math.isfinite(v):
                raise StoreError(f"test record {self.test_id}: {name} {v!r} not a finite number")

    @property
    def started(self) -> str:
        """The test's start, ISO 8601 UTC (milliseconds)."""
        return _iso(self.started_s)

    @property
    def healthy(self) -> bool:
        """Whether the test was judged HEALTHY."""
        return self.verdict == HEALTHY

    def fault(self) -> dict[str, Any] | None:
        """The fault as a verdict message carries it.

        Returns
        -------
        dict of str to object or None
            ``type``, ``severity`` and ``uncertainty``; None when the test has no fault.
        """
        if self.fault_type is None:
            return None
        return {"type": self.fault_type, "severity": self.fault_severity, "uncertainty": self.fault_uncertainty}

    def as_dict(self) -> dict[str, Any]:
        """The record as JSON.

        Returns
        -------
        dict of str to object
            What ``pantomon history --json`` prints of it.
        """
        return {"test_id": self.test_id, "unit_id": self.unit_id, "time": self.started, "time_s": self.started_s,
                "verdict": self.verdict, "fault": self.fault(), "reason": self.reason, "params": dict(self.params),
                "sigmas": dict(self.sigmas), "covariance": [list(row) for row in self.covariance] or None,
                "z": dict(self.z), "threshold": self.threshold,
                "baseline": {"kind": self.baseline_kind, "digest": self.baseline_digest,
                             "description": self.baseline},
                "source": self.source, "digest": self.digest, "software_version": self.software_version,
                "recorded": self.recorded}


TestRecord.__test__ = False  # type: ignore[attr-defined]


# --- what a bag gives a record ---------------------------------------------------------------------------------
def bag_digest(path: str | Path) -> str:
    """The digest of a bag's content: a bag copied or renamed keeps it.

    Parameters
    ----------
    path : str or pathlib.Path
        The bag: its directory, or a bare storage file (``.mcap``, ``.db3``).

    Returns
    -------
    str
        ``sha256:<hex>``: for a bag directory, of its files (recursively) in the order of their paths relative to
        it, each as its relative POSIX path, a NUL, its size in bytes in decimal, a NUL and its bytes; for a bare
        storage file, of its bytes.

    Raises
    ------
    StoreError
        The bag cannot be read.
    """
    bag = Path(path)
    h = hashlib.sha256()
    try:
        if bag.is_dir():
            files = sorted((p for p in bag.rglob("*") if p.is_file()), key=lambda p: p.relative_to(bag).as_posix())
            for f in files:
                h.update(f.relative_to(bag).as_posix().encode("utf-8") + b"\0")
                h.update(str(f.stat().st_size).encode("ascii") + b"\0")
                _hash_file(h, f)
        else:
            _hash_file(h, bag)
    except OSError as exc:
        raise StoreError(f"{bag}: cannot read the bag to take its digest: {exc.strerror or exc}") from exc
    return f"sha256:{h.hexdigest()}"


def _hash_file(h: Any, path: Path) -> None:
    with path.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)


def bag_identity(path: str | Path, unit_id: str | None = None) -> TestIdentity:
    """Which test a bag holds (:func:`pantomon_core.io.events.test_identity`).

    Parameters
    ----------
    path : str or pathlib.Path
        The bag.
    unit_id : str, optional
        The unit, for a bag whose events name none.

    Returns
    -------
    TestIdentity
        Its start event's test id and stamp, else the bag's name and its first message's time; its unit from its
        events, else ``unit_id``.

    Raises
    ------
    BagError
        The bag cannot be read.
    pantomon_core.errors.AnalysisError
        Its events name another unit than ``unit_id``, or several.
    """
    from rosbags.rosbag2 import Reader

    from pantomon_core.errors import BagError
    from pantomon_core.io.bag import read_bag
    from pantomon_core.io.topics import TEST_EVENTS_TOPIC

    bag = Path(path)
    contents = read_bag(bag, [], TEST_EVENTS_TOPIC)
    try:
        with Reader(bag) as reader:
            start_s = reader.start_time * 1e-9 if reader.message_count else 0.0
    except Exception as exc:  # rosbags raises many kinds for a corrupt bag
        raise BagError(f"{bag}: cannot read bag ({type(exc).__name__}: {exc})") from exc
    name = bag.name[:-len(bag.suffix)] if bag.is_file() and bag.suffix else bag.name
    return test_identity(contents.events, name or "bag", start_s, unit_id, where=str(bag))


# --- the schema ------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class _Dialect:
    name: str
    id_column: str
    real: str
    integer: str

    def sql(self, query: str) -> str:
        """``?`` placeholders as the driver takes them."""
        return query if self.name == "sqlite" else query.replace("?", "%s")


SQLITE = _Dialect("sqlite", "INTEGER PRIMARY KEY", "REAL", "INTEGER")
POSTGRES = _Dialect("postgresql", "BIGINT GENERATED BY DEFAULT AS IDENTITY PRIMARY KEY", "DOUBLE PRECISION",
                    "BIGINT")

_SAME_IDENTITY = ("SELECT MIN(o.id) FROM tests o WHERE o.unit_id = tests.unit_id AND o.test_id = tests.test_id "
                  "AND o.started_s = tests.started_s")


def _v1(d: _Dialect) -> list[str]:
    return [
        "CREATE TABLE store_info (key TEXT PRIMARY KEY, value TEXT NOT NULL)",
        f"INSERT INTO store_info (key, value) VALUES ('application', '{APPLICATION}')",
        "CREATE TABLE schema_version (version INTEGER NOT NULL, migrated TEXT NOT NULL)",
        "INSERT INTO schema_version (version, migrated) VALUES (1, '')",
        f"CREATE TABLE tests (id {d.id_column}, unit_id TEXT, test_id TEXT NOT NULL, started_s {d.real} NOT NULL, "
        f"started TEXT NOT NULL, verdict TEXT NOT NULL, reason TEXT NOT NULL, fault_type TEXT, "
        f"fault_severity {d.real}, fault_uncertainty {d.real}, params TEXT NOT NULL, z TEXT NOT NULL, "
        f"threshold {d.real}, baseline_kind TEXT NOT NULL, baseline_digest TEXT NOT NULL, baseline TEXT NOT NULL, "
        "source TEXT NOT NULL, digest TEXT NOT NULL UNIQUE, software_version TEXT NOT NULL, recorded TEXT NOT NULL)",
        "CREATE INDEX tests_unit_time ON tests (unit_id, started_s)",
    ]


def _v2(d: _Dialect) -> list[str]:
    return [
        "ALTER TABLE tests ADD COLUMN sigmas TEXT",
        "ALTER TABLE tests ADD COLUMN covariance TEXT",
        f"ALTER TABLE tests ADD COLUMN duplicate_of {d.integer}",
        f"UPDATE tests SET duplicate_of = ({_SAME_IDENTITY}) WHERE unit_id IS NOT NULL AND id > ({_SAME_IDENTITY})",
        "CREATE UNIQUE INDEX tests_identity ON tests (unit_id, test_id, started_s) WHERE duplicate_of IS NULL",
    ]


MIGRATIONS = {1: _v1, 2: _v2}
"""Version -> the statements that bring a store of the version before to it (for a dialect)."""

_COLUMNS = ("unit_id", "test_id", "started_s", "started", "verdict", "reason", "fault_type", "fault_severity",
            "fault_uncertainty", "params", "z", "threshold", "baseline_kind", "baseline_digest", "baseline", "source",
            "digest", "software_version", "recorded", "sigmas", "covariance")
_ADDED_IN = {"sigmas": 2, "covariance": 2}
"""The columns a later schema version added: NULL when a store of an earlier version is read as it is."""
_NOT_DUPLICATE = {1: f"NOT (unit_id IS NOT NULL AND id > ({_SAME_IDENTITY}))", 2: "duplicate_of IS NULL"}
"""Per schema version: the rows that are no repeat of an earlier one's identity (version 1 marks none)."""


def _select(version: int) -> str:
    columns = [c if version >= _ADDED_IN.get(c, 1) else f"NULL AS {c}" for c in _COLUMNS]
    return f"SELECT id, {', '.join(columns)} FROM tests"


def _json(values: Mapping[str, float]) -> str:
    return json.dumps({str(k): float(v) for k, v in values.items()}, sort_keys=True, allow_nan=False)


def _row(rec: TestRecord, recorded: str) -> tuple[Any, ...]:
    return (rec.unit_id, rec.test_id, float(rec.started_s), rec.started, rec.verdict, rec.reason, rec.fault_type,
            rec.fault_severity, rec.fault_uncertainty, _json(rec.params), _json(rec.z), rec.threshold,
            rec.baseline_kind, rec.baseline_digest, rec.baseline, rec.source, rec.digest, rec.software_version,
            recorded, _json(rec.sigmas),
            json.dumps([[float(x) for x in row] for row in rec.covariance], allow_nan=False) if rec.covariance
            else None)


def _mapping(text: Any, column: str) -> dict[str, float]:
    if text is None:
        return {}
    try:
        data = json.loads(text)
        return {str(k): float(v) for k, v in data.items()}
    except (ValueError, TypeError, AttributeError) as exc:
        raise ValueError(f"its {column} are not a JSON object of numbers ({exc})") from exc


def _matrix(text: Any, column: str) -> tuple[tuple[float, ...], ...]:
    if text is None:
        return ()
    try:
        return tuple(tuple(float(x) for x in row) for row in json.loads(text))
    except (ValueError, TypeError) as exc:
        raise ValueError(f"its {column} is not a JSON matrix of numbers ({exc})") from exc


def _optional(x: Any, column: str) -> float | None:
    if x is None:
        return None
    try:
        return float(x)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"its {column} {x!r} is not a number") from exc


@dataclass(frozen=True)
class DamagedRow:
    """A stored test that cannot be read back.

    Parameters
    ----------
    row_id : int
        Its row.
    unit_id : str or None
        Its unit, as far as it can be read.
    test_id : str
        Its test id, likewise.
    started : str
        Its start (ISO 8601), likewise; empty: unreadable.
    what : str
        What is wrong with it.
    """

    row_id: int
    unit_id: str | None
    test_id: str
    started: str
    what: str

    def describe(self) -> str:
        """The damaged row in words.

        Returns
        -------
        str
            ``test T of unit U (row N, started ...): what``.
        """
        unit = f"unit {self.unit_id}" if self.unit_id is not None else "no unit"
        return f"test {self.test_id} of {unit} (row {self.row_id}, started {self.started or '?'}): {self.what}"


def _decode(row: Sequence[Any]) -> TestRecord | DamagedRow:
    """A stored row (its id, then :data:`_COLUMNS`) as a record, or what is damaged in it."""
    row_id, v = int(row[0]), dict(zip(_COLUMNS, row[1:], strict=True))
    try:
        for column in ("unit_id", "test_id", "verdict", "reason", "baseline_kind", "baseline_digest", "baseline",
                       "source", "digest", "software_version", "recorded", "fault_type"):
            if v[column] is not None and not isinstance(v[column], str):
                raise ValueError(f"its {column} {v[column]!r} is not text")
        return TestRecord(
            unit_id=v["unit_id"], test_id=v["test_id"], started_s=float(v["started_s"]), verdict=v["verdict"],
            reason=v["reason"], fault_type=v["fault_type"],
            fault_severity=_optional(v["fault_severity"], "fault_severity"),
            fault_uncertainty=_optional(v["fault_uncertainty"], "fault_uncertainty"),
            params=_mapping(v["params"], "params"), sigmas=_mapping(v["sigmas"], "sigmas"),
            covariance=_matrix(v["covariance"], "covariance"), z=_mapping(v["z"], "z"),
            threshold=_optional(v["threshold"], "threshold"), baseline_kind=v["baseline_kind"],
            baseline_digest=v["baseline_digest"], baseline=v["baseline"], source=v["source"], digest=v["digest"],
            software_version=v["software_version"], recorded=v["recorded"])
    except (ValueError, TypeError, StoreError) as exc:
        what = " ".join(str(exc).split()).removeprefix(f"test record {v['test_id']}: ")
        return DamagedRow(row_id, v["unit_id"] if isinstance(v["unit_id"], str) else None, str(v["test_id"]),
                          v["started"] if isinstance(v["started"], str) else "", what)


@dataclass(frozen=True)
class StoreCheck:
    """What :meth:`FleetStore.check` found.

    Parameters
    ----------
    location : str
        The store, in words.
    schema_version : int
        Its schema version.
    tests : int
        How many tests it holds.
    units : int
        Of how many units.
    problems : tuple of str
        Each problem in words; none: intact.
    """

    location: str
    schema_version: int
    tests: int
    units: int
    problems: tuple[str, ...]

    @property
    def ok(self) -> bool:
        """Whether the store is intact (no problem found)."""
        return not self.problems


CHECK_MAX_PROBLEMS = 100
"""At most this many problems are listed by a check (SQLite's integrity check stops there too)."""


# --- the store -------------------------------------------------------------------------------------------------
class FleetStore:
    """A fleet store (see the module docstring); use :func:`open_store`.

    A context manager (closes on exit); one store object per thread. Its ``location`` is where it is, in words (a
    PostgreSQL address without its password); ``schema_version`` the schema it is at (a store read as it is may
    be at an older one); ``migrated_from`` the schema version it was migrated from when it was opened (None: it was
    not).

    Parameters
    ----------
    read_only : bool
        Opened only to read: nothing is created, migrated or written, and :meth:`record` refuses.
    """

    dialect: _Dialect
    location: str
    _secret_source: str = ""

    _driver_errors: tuple[type[Exception], ...] = ()
    """What the database driver raises (sqlite3's, psycopg's errors): a store's failure, said as a StoreError."""

    def __init__(self, read_only: bool = False) -> None:
        self.schema_version = 0
        self.read_only = read_only
        self.migrated_from: int | None = None

    # --- the driver -----------------------------------------------------------------------------------------
    def _execute(self, query: str, args: Sequence[Any] = ()) -> Any:
        raise NotImplementedError

    @contextmanager
    def _transaction(self) -> Iterator[None]:
        raise NotImplementedError
        yield  # pragma: no cover

    def close(self) -> None:
        """Close the store's connection (each kind of store its own).

        Raises
        ------
        NotImplementedError
            On the base class: a kind of store closes its own connection.
        """
        raise NotImplementedError

    def __enter__(self) -> FleetStore:
        """The store itself, closed on exit."""
        return self

    def __exit__(self, *exc: object) -> None:
        """Close the store, whether or not an exception ended the block."""
        self.close()

    def _fetch(self, query: str, args: Sequence[Any] = ()) -> list[tuple[Any, ...]]:
        return [tuple(r) for r in self._execute(self.dialect.sql(query), args).fetchall()]

    def _words(self, exc: BaseException) -> str:
        """A driver's error in one line, with no secret of the store's address in it."""
        text = " ".join(str(exc).split()) or type(exc).__name__
        return scrub(text, self._secret_source) if self._secret_source else text

    # --- schema ---------------------------------------------------------------------------------------------
    def _migrate(self, found: int) -> None:
        """Bring the store (inside the caller's transaction) from version ``found`` to :data:`SCHEMA_VERSION`."""
        for version in range(found + 1, SCHEMA_VERSION + 1):
            for statement in MIGRATIONS[version](self.dialect):
                self._execute(statement)
            self._execute(self.dialect.sql("UPDATE schema_version SET version = ?, migrated = ?"),
                          (version, _now_iso()))
        if found > 0:
            self.migrated_from = found
        self.schema_version = SCHEMA_VERSION

    def _refuse_newer(self, version: int) -> None:
        if version > SCHEMA_VERSION:
            raise StoreError(f"fleet store {self.location} has schema version {version}, newer than this pantomon's "
                             f"({SCHEMA_VERSION}): use a newer pantomon (the store is left unchanged)")

    def _refuse_none(self, found: int, what: str) -> None:
        """Reading: a database without a store's tables is no store (nothing is created)."""
        if found == 0:
            raise StoreError(f"no fleet store in {self.location} ({what}); a store is made by `pantomon analyse "
                             "--db` or the health judge's fleet_db (left unchanged)")

    # --- writing --------------------------------------------------------------------------------------------
    def record(self, rec: TestRecord) -> bool:
        """Keep one judged test, in one transaction.

        Parameters
        ----------
        rec : TestRecord
            The test.

        Returns
        -------
        bool
            True when it is new; False when the store holds it already (the same digest, or the same unit, test id
            and start): nothing is then written.

        Raises
        ------
        StoreError
            The store was opened only to read, or cannot be written (the driver's error in words).
        """
        if self.read_only:
            raise StoreError(f"fleet store {self.location} was opened only to read: test {rec.test_id} not recorded")
        query = (f"INSERT INTO tests ({', '.join(_COLUMNS)}) VALUES ({', '.join('?' * len(_COLUMNS))}) "
                 "ON CONFLICT DO NOTHING")
        failures: tuple[type[Exception], ...] = (*self._driver_errors, ValueError)  # (a value JSON cannot hold)
        try:
            with self._transaction():
                cur = self._execute(self.dialect.sql(query), _row(rec, _now_iso()))
                return bool(cur.rowcount == 1)
        except failures as exc:
            raise StoreError(f"fleet store {self.location}: cannot record test {rec.test_id}: "
                             f"{type(exc).__name__}: {self._words(exc)}") from exc

    # --- reading --------------------------------------------------------------------------------------------
    def _read(self, query: str, args: Sequence[Any] = ()) -> list[tuple[Any, ...]]:
        try:
            return self._fetch(query, args)
        except self._driver_errors as exc:
            raise StoreError(f"fleet store {self.location}: cannot read it: {type(exc).__name__}: "
                             f"{self._words(exc)}") from exc

    def _rows(self, where: str, args: Sequence[Any]) -> list[TestRecord | DamagedRow]:
        live = _NOT_DUPLICATE[min(self.schema_version, SCHEMA_VERSION)]
        rows = self._read(f"{_select(self.schema_version)} WHERE {live} AND {where} ORDER BY started_s, id", args)
        return [_decode(r) for r in rows]

    def _records(self, where: str, args: Sequence[Any]) -> list[TestRecord]:
        out = []
        for r in self._rows(where, args):
            if isinstance(r, DamagedRow):
                raise DamagedRecordError(
                    f"fleet store {self.location}: {r.describe()}; the history of "
                    f"{'unit ' + r.unit_id if r.unit_id is not None else 'its tests'} cannot be read until it is "
                    f"repaired (`pantomon store check --db {self.location}` lists every damaged row; the other "
                    "units are read)", r.unit_id, r.test_id)
            out.append(r)
        return out

    def history(self, unit_id: str) -> list[TestRecord]:
        """Every test of a unit.

        Parameters
        ----------
        unit_id : str
            The unit.

        Returns
        -------
        list of TestRecord
            Its tests, in the order of their start times.

        Raises
        ------
        pantomon_core.errors.DamagedRecordError
            One of them cannot be read back (named with its unit and test).
        StoreError
            The store cannot be read.
        """
        return self._records("unit_id = ?", (unit_id,))

    def healthy_history(self, unit_id: str, before_s: float | None = None) -> list[TestRecord]:
        """A unit's tests judged HEALTHY: what its own history baseline is made of.

        Parameters
        ----------
        unit_id : str
            The unit.
        before_s : float, optional
            Only tests started before this, s since the epoch; None: all.

        Returns
        -------
        list of TestRecord
            Those tests, in time order.

        Raises
        ------
        pantomon_core.errors.DamagedRecordError
            One of them cannot be read back (named with its unit and test).
        StoreError
            The store cannot be read.
        """
        if before_s is None:
            return self._records("unit_id = ? AND verdict = ?", (unit_id, HEALTHY))
        return self._records("unit_id = ? AND verdict = ? AND started_s < ?", (unit_id, HEALTHY, float(before_s)))

    def existing(self, rec: TestRecord) -> TestRecord | None:
        """The stored record a test repeats.

        Parameters
        ----------
        rec : TestRecord
            The test.

        Returns
        -------
        TestRecord or None
            The stored record of the same digest, or of the same unit, test id and start; None when there is none.

        Raises
        ------
        pantomon_core.errors.StoreError
            The store cannot be read, or that record cannot be read back.
        """
        found = self._records("(digest = ? OR (unit_id = ? AND test_id = ? AND started_s = ?))",
                              (rec.digest, rec.unit_id, rec.test_id, float(rec.started_s)))
        return found[0] if found else None

    def units(self) -> list[str]:
        """The units the store holds tests of.

        Returns
        -------
        list of str
            Their ids, sorted.

        Raises
        ------
        pantomon_core.errors.StoreError
            The store cannot be read.
        """
        return [str(r[0]) for r in self._read("SELECT DISTINCT unit_id FROM tests WHERE unit_id IS NOT NULL "
                                              "ORDER BY unit_id")]

    def count(self) -> int:
        """How many tests the store holds.

        Returns
        -------
        int
            The tests, duplicates left out.

        Raises
        ------
        pantomon_core.errors.StoreError
            The store cannot be read.
        """
        live = _NOT_DUPLICATE[min(self.schema_version, SCHEMA_VERSION)]
        return int(self._read(f"SELECT COUNT(*) FROM tests WHERE {live}")[0][0])

    # --- checking -------------------------------------------------------------------------------------------
    def _storage_problems(self) -> list[str]:
        """What the database's own check finds wrong with its pages and indexes (none by default)."""
        return []

    def check(self) -> StoreCheck:
        """The full check of the store.

        Returns
        -------
        StoreCheck
            What the database's own check (SQLite: ``PRAGMA integrity_check``) found, every stored test read back
            (each damaged one named with its unit and test), and each test kept once (no two with one identity).
        """
        problems = self._storage_problems()
        tests = units = 0
        try:
            damaged = [r for r in self._rows("1 = 1", ()) if isinstance(r, DamagedRow)]
            problems += [f"damaged: {r.describe()}" for r in damaged]
            live = _NOT_DUPLICATE[min(self.schema_version, SCHEMA_VERSION)]
            for unit, test, started, n in self._read(
                    f"SELECT unit_id, test_id, started, COUNT(*) FROM tests WHERE unit_id IS NOT NULL AND {live} "
                    "GROUP BY unit_id, test_id, started HAVING COUNT(*) > 1 ORDER BY unit_id, test_id"):
                problems.append(f"kept {n} times: test {test} of unit {unit} started {started}")
            tests, units = self.count(), len(self.units())
        except StoreError as exc:  # the table itself cannot be read through: what the database's check said
            problems.append(f"the stored tests cannot be read ({exc})")
        return StoreCheck(self.location, self.schema_version, tests, units, tuple(problems[:CHECK_MAX_PROBLEMS]))


T = TypeVar("T")


def _when_free(step: Callable[[], T], timeout_s: float = BUSY_TIMEOUT_S) -> T:
    """``step()``, tried again while SQLite reports the database locked or busy, for up to ``timeout_s``.

    That is what its busy timeout does not cover: a change of journal mode, a read while another connection
    changes it.
    """
    deadline = time.monotonic() + timeout_s
    delay = 0.005
    while True:
        try:
            return step()
        except sqlite3.OperationalError as exc:
            text = str(exc).lower()
            if ("locked" not in text and "busy" not in text) or time.monotonic() > deadline:
                raise
        time.sleep(delay)
        delay = min(0.1, 2 * delay)


_ROW_IN_CHECK = re.compile(r"\brow (\d+)\b")


class SqliteStore(FleetStore):
    """A store in one SQLite file (see the module docstring).

    Parameters
    ----------
    path : str or pathlib.Path
        The file.
    create : bool
        Create it when missing or empty (to write).
    read_only : bool
        Open it only to read.
    verify : bool
        Run SQLite's full integrity check first (off only for :meth:`FleetStore.check`, which lists what it
        finds).

    Raises
    ------
    StoreError
        Corrupt, damaged, not a pantomon store, of a newer schema, missing (to read, or ``create=False``),
        read-only (to write); with the reason (nothing is written then).

    Notes
    -----
    Opened to write, it is created when missing or empty, switched to the WAL journal and migrated; opened to
    read (``read_only``), it is opened with ``mode=ro`` (a file in a directory this process cannot write, of a
    store whose last writer closed it, as ``immutable``: SQLite cannot keep its shared-memory index there) and
    nothing is changed. Either way its full integrity check runs first (``verify``), and a store that fails it is
    refused with the damage named.
    """

    dialect = SQLITE
    _driver_errors = (sqlite3.Error,)

    def __init__(self, path: str | Path, create: bool = True, read_only: bool = False, verify: bool = True) -> None:
        super().__init__(read_only)
        self.path = Path(path)
        self.location = redact(str(self.path))
        self._secret_source = str(self.path)
        self.immutable = False
        self._check_file(create and not read_only)
        try:
            self.conn = self._connect_read() if read_only else sqlite3.connect(
                self.path, timeout=BUSY_TIMEOUT_S, isolation_level=None)
        except sqlite3.OperationalError as exc:
            raise StoreError(f"cannot open fleet store {self.location}: {self._words(exc)}") from exc
        except sqlite3.DatabaseError as exc:
            raise StoreError(f"fleet store {self.location} is corrupt ({self._words(exc)}); refused, the file is left "
                             "unchanged") from exc
        try:
            self._open(verify)
        except BaseException:
            self.conn.close()
            raise

    def _check_file(self, create: bool) -> None:
        p = self.path
        if not p.exists():
            if not create:
                raise StoreError(f"no fleet store at {self.location}")
            if not p.parent.is_dir():
                raise StoreError(f"cannot create fleet store {self.location}: no directory {p.parent}")
            return
        if not p.is_file():
            raise StoreError(f"fleet store {self.location} is not a file")
        try:
            with p.open("rb") as f:
                head = f.read(len(SQLITE_MAGIC))
        except OSError as exc:
            raise StoreError(f"cannot read fleet store {self.location}: {exc.strerror or exc}") from exc
        if not head and self.read_only:
            raise StoreError(f"no fleet store in {self.location}: an empty file (left unchanged); a store is made by "
                             "`pantomon analyse --db` or the health judge's fleet_db")
        if head and head != SQLITE_MAGIC:
            raise StoreError(f"{self.location} is not a pantomon fleet store: not an SQLite database (corrupt, or "
                             "another kind of file); refused, the file is left unchanged")

    def _connect_read(self) -> sqlite3.Connection:
        """A read-only connection (see the class docstring)."""
        uri = self.path.absolute().as_uri()
        conn = sqlite3.connect(f"{uri}?mode=ro", uri=True, timeout=BUSY_TIMEOUT_S, isolation_level=None)
        try:
            _when_free(lambda: conn.execute("SELECT COUNT(*) FROM sqlite_master").fetchone())
            return conn
        except sqlite3.OperationalError as exc:
            conn.close()
            text = str(exc).lower()
            if "readonly" not in text and "unable to open" not in text:
                raise
            wal = self.path.with_name(self.path.name + "-wal")
            if wal.exists() and wal.stat().st_size > 0:
                raise StoreError(f"fleet store {self.location} cannot be read from here: its write-ahead log "
                                 f"{wal.name} holds changes not yet in the file, and SQLite needs to write beside it "
                                 "to read them (the directory is read-only to this process)") from exc
        self.immutable = True
        return sqlite3.connect(f"{uri}?immutable=1", uri=True, isolation_level=None)

    def _integrity(self, limit: int = CHECK_MAX_PROBLEMS) -> list[str]:
        """SQLite's full integrity check, each problem with the unit and test of the row it names."""
        found = _when_free(lambda: [str(r[0]) for r in
                                    self.conn.execute(f"PRAGMA integrity_check({int(limit)})").fetchall()])
        if found == ["ok"]:
            return []
        out = []
        for line in found:
            m = _ROW_IN_CHECK.search(line)
            if m is not None:
                try:
                    row = self.conn.execute("SELECT unit_id, test_id FROM tests NOT INDEXED WHERE rowid = ?",
                                            (int(m.group(1)),)).fetchone()
                except sqlite3.Error:
                    row = None
                if row is not None:
                    line += f" (test {row[1]} of {'unit ' + str(row[0]) if row[0] is not None else 'no unit'})"
            out.append(line)
        return out

    def _storage_problems(self) -> list[str]:
        try:
            return [f"integrity check: {p}" for p in self._integrity()]
        except sqlite3.DatabaseError as exc:
            return [f"integrity check: the file is corrupt ({self._words(exc)})"]

    def _open(self, verify: bool) -> None:
        where = self.location
        try:  # reads only: a corrupt or foreign file is refused before anything is written
            problems = self._integrity(3) if verify else []
            if problems:
                raise StoreError(f"fleet store {where} is damaged (integrity check: {'; '.join(problems)}); refused, "
                                 f"the file is left unchanged (`pantomon store check --db {where}` lists the damage)")
            app = int(_when_free(lambda: self.conn.execute("PRAGMA application_id").fetchone()[0]))
            found = _when_free(self._found_version)
        except sqlite3.OperationalError as exc:
            self._refuse_read_only(exc)
            raise StoreError(f"fleet store {where} cannot be read: {self._words(exc)}") from exc
        except sqlite3.DatabaseError as exc:
            raise StoreError(f"fleet store {where} is corrupt ({self._words(exc)}); refused, the file is left "
                             "unchanged") from exc
        if app not in (0, SQLITE_APPLICATION_ID):
            raise StoreError(f"{where} is not a pantomon fleet store (an SQLite database of another application, id "
                             f"{app:#x}); refused, the file is left unchanged")
        self._refuse_newer(found)
        self.schema_version = found
        if self.read_only:
            self._refuse_none(found, "an SQLite database without its tables")
            return
        try:
            if str(self.conn.execute("PRAGMA journal_mode").fetchone()[0]).lower() != "wal":
                # switching needs the file to itself: another process opening it at the same moment is waited for
                _when_free(lambda: self.conn.execute("PRAGMA journal_mode=WAL").fetchone())
            if found < SCHEMA_VERSION:
                with self._transaction():
                    again = self._found_version()  # another process may have migrated it meanwhile
                    self._refuse_newer(again)
                    if again < SCHEMA_VERSION:
                        self.conn.execute(f"PRAGMA application_id = {SQLITE_APPLICATION_ID}")
                        self._migrate(again)
                    self.schema_version = SCHEMA_VERSION
        except sqlite3.Error as exc:
            self._refuse_read_only(exc)
            raise StoreError(f"fleet store {where}: cannot set it up: {self._words(exc)}") from exc

    def _refuse_read_only(self, exc: sqlite3.Error) -> None:
        """Opening to write a store this process may only read (a read-only file or directory): say so."""
        text = self._words(exc)
        writable = os.access(self.path, os.W_OK) and os.access(self.path.absolute().parent, os.W_OK | os.X_OK)
        if not self.read_only and ("readonly" in text.lower() or "unable to open" in text.lower()) and not writable:
            raise StoreError(f"fleet store {self.location} is read-only to this process ({text}): it can be read "
                             "(`pantomon history`, `pantomon report --db`), not written") from exc

    def _found_version(self) -> int:
        tables = {str(r[0]) for r in self.conn.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
        return _version_of(self, tables)

    def _execute(self, query: str, args: Sequence[Any] = ()) -> Any:
        return self.conn.execute(query, tuple(args))

    @contextmanager
    def _transaction(self) -> Iterator[None]:
        self.conn.execute("BEGIN IMMEDIATE")
        try:
            yield
        except BaseException:
            self.conn.execute("ROLLBACK")
            raise
        self.conn.execute("COMMIT")

    def close(self) -> None:
        """Close the file's connection."""
        self.conn.close()


def _version_of(store: FleetStore, tables: set[str]) -> int:
    """The schema version of a store whose tables are ``tables`` (0: none, a new store).

    Refuses a database that is not a pantomon store.
    """
    if not tables:
        return 0
    if not {"store_info", "schema_version", "tests"} <= tables:
        shown = ", ".join(sorted(tables)[:6])
        raise StoreError(f"{store.location} is not a pantomon fleet store (it holds the tables {shown}); refused, "
                         "left unchanged")
    app = store._fetch("SELECT value FROM store_info WHERE key = 'application'")
    if not app or app[0][0] != APPLICATION:
        raise StoreError(f"{store.location} is not a pantomon fleet store (store_info names "
                         f"{app[0][0] if app else 'no application'}); refused, left unchanged")
    rows = store._fetch("SELECT version FROM schema_version")
    if len(rows) != 1 or not isinstance(rows[0][0], int):
        raise StoreError(f"fleet store {store.location} is corrupt: its schema_version table holds {len(rows)} rows")
    return int(rows[0][0])


class PostgresStore(FleetStore):
    """A store in a PostgreSQL database (its tables in the schema :data:`PG_SCHEMA`).

    Through psycopg 3 (the ``fleet`` extra), imported only here.

    Parameters
    ----------
    address : str
        A libpq URI or keyword/value string (:mod:`pantomon_core.io.store_address`).
    read_only : bool
        Open it only to read: its session's transactions are read only (``SET SESSION CHARACTERISTICS AS
        TRANSACTION READ ONLY``), and nothing is created, migrated or locked.

    Raises
    ------
    StoreError
        psycopg missing, the server unreachable, no store there (to read), of a newer schema, or it cannot be set
        up; with the reason and no secret of the address.
    """

    dialect = POSTGRES

    def __init__(self, address: str, read_only: bool = False) -> None:
        super().__init__(read_only)
        self.location = redact(address)
        self._secret_source = address
        try:
            import psycopg
        except ImportError as exc:
            raise StoreError("a PostgreSQL fleet store needs psycopg 3: pip install 'pantomon[fleet]'") from exc
        self._driver_errors = (psycopg.Error,)
        try:
            self.conn = psycopg.connect(address, autocommit=True, connect_timeout=PG_CONNECT_TIMEOUT_S)
        except psycopg.Error as exc:
            lines = str(exc).strip().splitlines()
            first = scrub(" ".join(lines[0].split()), address) if lines else type(exc).__name__
            raise StoreError(f"cannot reach the fleet store {self.location}: {first}") from exc
        try:
            self._open()
        except BaseException:
            self.conn.close()
            raise

    def _open(self) -> None:
        try:
            if self.read_only:
                self.conn.execute("SET SESSION CHARACTERISTICS AS TRANSACTION READ ONLY")
            self.conn.execute(f"SET search_path TO {PG_SCHEMA}")
            found = self._found_version()
            self._refuse_newer(found)
            self.schema_version = found
            if self.read_only:
                self._refuse_none(found, f"the database has no {PG_SCHEMA} schema with a store's tables")
                return
            if found < SCHEMA_VERSION:
                with self._transaction():
                    self.conn.execute("SELECT pg_advisory_xact_lock(%s)", (PG_MIGRATION_LOCK,))
                    self.conn.execute(f"CREATE SCHEMA IF NOT EXISTS {PG_SCHEMA}")
                    again = self._found_version()
                    self._refuse_newer(again)
                    if again < SCHEMA_VERSION:
                        self._migrate(again)
                    self.schema_version = SCHEMA_VERSION
        except self._driver_errors as exc:
            raise StoreError(f"fleet store {self.location}: cannot set it up: {self._words(exc)}") from exc

    def _found_version(self) -> int:
        rows = self.conn.execute("SELECT table_name FROM information_schema.tables WHERE table_schema = %s",
                                 (PG_SCHEMA,)).fetchall()
        return _version_of(self, {str(r[0]) for r in rows})

    def _execute(self, query: str, args: Sequence[Any] = ()) -> Any:
        return self.conn.execute(query, tuple(args))

    @contextmanager
    def _transaction(self) -> Iterator[None]:
        with self.conn.transaction():
            yield

    def close(self) -> None:
        """Close the database connection."""
        self.conn.close()


def is_url(location: str | Path) -> bool:
    """Whether a store's address is a PostgreSQL database's, not a file's path.

    Parameters
    ----------
    location : str or pathlib.Path
        The address.

    Returns
    -------
    bool
        True for a ``postgresql://`` URI or a libpq keyword/value string
        (:func:`pantomon_core.io.store_address.is_postgres`).
    """
    return is_postgres(location)


def open_store(location: str | Path, create: bool = True, read_only: bool = False, verify: bool = True
               ) -> FleetStore:
    """The fleet store at an address.

    Parameters
    ----------
    location : str or pathlib.Path
        An SQLite file's path or a PostgreSQL address (a ``postgresql://`` URI or a libpq keyword/value string).
    create : bool
        To write: create an SQLite file when missing or empty.
    read_only : bool
        Only to read: nothing is created, migrated, locked or written; a store of an older schema is read as it
        is. Else (to write) the store is migrated to the current schema (:attr:`FleetStore.migrated_from` says
        from which).
    verify : bool
        SQLite's full integrity check first (off only for :meth:`FleetStore.check`, which lists what it finds).

    Returns
    -------
    FleetStore
        The open store, a context manager.

    Raises
    ------
    StoreError
        An empty address; corrupt, damaged, not a pantomon store, of a newer schema, missing (to read, or
        ``create=False``), read-only (to write), or unreachable; with the reason (nothing is written then).
    """
    if not str(location).strip():
        raise StoreError("no fleet store given: an empty address (an SQLite file's path, or a postgresql:// URL)")
    if is_postgres(location):
        return PostgresStore(str(location), read_only)
    return SqliteStore(location, create, read_only, verify)


def migrate_store(location: str | Path) -> tuple[int, int]:
    """Bring a store to the current schema, in one transaction.

    Parameters
    ----------
    location : str or pathlib.Path
        The store's address.

    Returns
    -------
    before : int
        The schema version it was at.
    after : int
        The version it is at now.

    Raises
    ------
    pantomon_core.errors.StoreError
        As :func:`open_store` (a missing store is not created).
    """
    with open_store(location, read_only=True) as store:
        before = store.schema_version
    if before == SCHEMA_VERSION:
        return before, before
    with open_store(location, create=False) as store:
        return before, store.schema_version


__all__ = ["APPLICATION", "MIGRATIONS", "SCHEMA_VERSION", "DamagedRow", "FleetStore", "PostgresStore", "SqliteStore",
           "StoreCheck", "TestRecord", "bag_digest", "bag_identity", "is_url", "migrate_store", "open_store",
           "redact"]
