"""What the fleet store's tests share (tests/core/io/test_fleet.py, test_fleet_reading.py, tests/cli/test_cli_store.py):
records as the CLI writes them, a store of schema version 1, a throwaway PostgreSQL server and a database on it for
each test, a read-only directory, and the damage a store's index or row can take."""

from __future__ import annotations

import json
import os
import pwd
import shutil
import sqlite3
import subprocess
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

from pantomon_core.io.fleet import MIGRATIONS, SQLITE, TestRecord, open_store
from pantomon_core.model.params import PantographParams

T0 = 1_767_254_400.0  # 2026-01-01T08:00:00Z
NOMINAL = PantographParams()
COV = ((2.0e-4, 1.0e-5, 0.0, 0.0), (1.0e-5, 1.9e-4, 0.0, 5.0e-5), (0.0, 0.0, 3.7e-5, 0.0),
       (0.0, 5.0e-5, 0.0, 2.6e-4))


def rec(name: str, unit: str | None = "PX-1", verdict: str = "HEALTHY", day: float = 0.0, digest: str | None = None,
        scale: float = 1.0, **kw: object) -> TestRecord:
    """A record as the CLI writes one: the nominal parameters (c_p scaled), 1 % uncertainties."""
    fields: dict[str, object] = dict(
        unit_id=unit, test_id=name, started_s=T0 + 86400.0 * day, verdict=verdict, reason=f"{verdict.lower()} test",
        params={"c_p": NOMINAL.c_p * scale, "k_p": NOMINAL.k_p, "k_s": NOMINAL.k_s, "m_s": NOMINAL.m_s},
        sigmas={"c_p": 0.014, "k_p": 0.0138, "k_s": 0.0061, "m_s": 0.016}, covariance=COV,
        z={"c_p": 0.3, "k_p": -0.1, "k_s": 0.0, "m_s": 0.2}, threshold=2.94, baseline_kind="model",
        baseline_digest="0123456789abcdef", baseline="model baseline", source=f"bags/{name}",
        digest=digest or f"sha256:{name}", software_version="test")
    if verdict in ("DEGRADED", "FAULTY"):
        fields |= {"fault_type": "dashpot_leak", "fault_severity": 1 - scale, "fault_uncertainty": 0.025}
    fields |= kw
    return TestRecord(**fields)  # type: ignore[arg-type]


def _v1_row(r: TestRecord) -> tuple[object, ...]:
    return (r.unit_id, r.test_id, r.started_s, r.started, r.verdict, r.reason, r.fault_type, r.fault_severity,
            r.fault_uncertainty, json.dumps(dict(r.params)), json.dumps(dict(r.z)), r.threshold, r.baseline_kind,
            r.baseline_digest, r.baseline, r.source, r.digest, r.software_version, "2025-06-01T00:00:00Z")


V1_INSERT = ("INSERT INTO tests (unit_id, test_id, started_s, started, verdict, reason, fault_type, fault_severity, "
             "fault_uncertainty, params, z, threshold, baseline_kind, baseline_digest, baseline, source, digest, "
             "software_version, recorded) VALUES ({})")


def _v1_rows() -> list[TestRecord]:
    # t2 was recorded twice at version 1 (its bag and live: another digest, the same identity)
    return [rec("t1", day=1), rec("t2", day=2), rec("t2", day=2, digest="sha256:t2-live"), rec("t3", day=3)]


def _full_store(path: Path) -> bytes:
    with open_store(path) as store:
        for i in range(300):
            store.record(rec(f"t{i}", day=i, reason="a long reason " * 20))
    return path.read_bytes()


def _unavailable(why: str) -> None:
    message = f"PostgreSQL cannot be run for the fleet store's tests: {why} (bash tools/postgres.sh installs it)"
    if os.environ.get("CI"):
        pytest.fail(message)
    pytest.skip(message)


def _pg_bindir() -> Path | None:
    found = shutil.which("initdb")
    if found:
        return Path(found).resolve().parent
    dirs = sorted(Path("/usr/lib/postgresql").glob("*/bin/initdb"), key=lambda p: int(p.parts[-3]))
    return dirs[-1].parent if dirs else None


@pytest.fixture(scope="module")
def postgres_server() -> Iterator[str]:
    """A throwaway PostgreSQL server on a unix socket in a temporary directory (run as the postgres user when this
    runs as root); yields its base URL (no database), stops it and removes it after the module."""
    try:
        import psycopg
    except ImportError:
        _unavailable("psycopg is not installed (the fleet extra)")
    bindir = _pg_bindir()
    if bindir is None:
        _unavailable("no initdb found")
    assert bindir is not None
    tmp = Path(tempfile.mkdtemp(prefix="pantomon-pg-", dir="/tmp"))  # short: a socket path has at most 107 bytes
    as_user: list[str] = []
    if os.geteuid() == 0:
        try:
            user = pwd.getpwnam("postgres")
        except KeyError:
            shutil.rmtree(tmp)
            _unavailable("running as root, and there is no postgres user to run the server as")
        runuser = shutil.which("runuser") or "/usr/sbin/runuser"
        as_user = [runuser, "-u", "postgres", "--"]
        os.chown(tmp, user.pw_uid, user.pw_gid)
    data, log = tmp / "data", tmp / "server.log"

    def run(cmd: list[str]) -> None:
        proc = subprocess.run([*as_user, *cmd], capture_output=True, text=True, timeout=120, check=False, cwd=tmp)
        if proc.returncode != 0:
            shutil.rmtree(tmp, ignore_errors=True)
            _unavailable(f"{Path(cmd[0]).name} failed: {(proc.stderr or proc.stdout).strip()[-500:]}")

    run([str(bindir / "initdb"), "-D", str(data), "-A", "trust", "-U", "pantomon", "--no-sync", "-E", "UTF8",
         "--locale=C"])
    run([str(bindir / "pg_ctl"), "-D", str(data), "-l", str(log), "-w", "-t", "60", "-o",
         f"-k {tmp} -c listen_addresses='' -c fsync=off -c full_page_writes=off", "start"])
    try:
        base = f"postgresql://pantomon@/{{db}}?host={tmp}"
        with psycopg.connect(base.format(db="postgres"), autocommit=True) as conn:
            conn.execute("SELECT 1")
        yield base
    finally:
        subprocess.run([*as_user, str(bindir / "pg_ctl"), "-D", str(data), "-m", "immediate", "-w", "stop"],
                       capture_output=True, timeout=60, check=False, cwd=tmp)
        shutil.rmtree(tmp, ignore_errors=True)


@pytest.fixture
def pg_url(postgres_server: str, request: pytest.FixtureRequest) -> str:
    """A new, empty database on the server for one test."""
    import psycopg

    name = "fleet_" + "".join(c if c.isalnum() else "_" for c in request.node.name.lower())[:50]
    with psycopg.connect(postgres_server.format(db="postgres"), autocommit=True) as conn:
        conn.execute(f'DROP DATABASE IF EXISTS "{name}"')
        conn.execute(f'CREATE DATABASE "{name}"')
    return postgres_server.format(db=name)


def side_files(db: Path) -> list[str]:
    return sorted(p.name for p in db.parent.iterdir() if p.name.startswith(db.name) and p != db)


@contextmanager
def read_only(directory: Path) -> Iterator[Path]:
    """``directory`` and its files read-only to this process, as on a read-only mount (root: immutable)."""
    files = [p for p in directory.iterdir() if p.is_file()]
    if os.geteuid() == 0:
        paths = [*map(str, files), str(directory)]
        subprocess.run(["chattr", "+i", *paths], check=True, capture_output=True)
        try:
            yield directory
        finally:
            subprocess.run(["chattr", "-i", *paths], check=True, capture_output=True)
    else:
        for f in files:
            f.chmod(0o444)
        directory.chmod(0o555)
        try:
            yield directory
        finally:
            directory.chmod(0o755)
            for f in files:
                f.chmod(0o644)


def v1_store(db: Path) -> Path:
    conn = sqlite3.connect(db)
    for statement in MIGRATIONS[1](SQLITE):
        conn.execute(statement)
    for r in _v1_rows():
        conn.execute(V1_INSERT.format(", ".join("?" * 19)), _v1_row(r))
    conn.commit()
    conn.close()
    return db


def damage_index(db: Path, row_id: int) -> None:
    """Leave ``row_id`` out of the index by unit and time, as a damaged index page does: the index rebuilt
    without it, then its definition put back without rebuilding it."""
    conn = sqlite3.connect(db, isolation_level=None)
    sql = conn.execute("SELECT sql FROM sqlite_master WHERE name = 'tests_unit_time'").fetchone()[0]
    version = conn.execute("PRAGMA schema_version").fetchone()[0]
    conn.execute("PRAGMA writable_schema = ON")
    conn.execute("UPDATE sqlite_master SET sql = ? WHERE name = 'tests_unit_time'", (f"{sql} WHERE id != {row_id}",))
    conn.execute(f"PRAGMA schema_version = {version + 1}")
    conn.close()
    conn = sqlite3.connect(db, isolation_level=None)
    conn.execute("REINDEX tests_unit_time")
    version = conn.execute("PRAGMA schema_version").fetchone()[0]
    conn.execute("PRAGMA writable_schema = ON")
    conn.execute("UPDATE sqlite_master SET sql = ? WHERE name = 'tests_unit_time'", (sql,))
    conn.execute(f"PRAGMA schema_version = {version + 1}")
    conn.close()


def damage_row(db: Path, test_id: str, column: str = "params", value: object = "{not json") -> None:
    conn = sqlite3.connect(db)
    conn.execute(f"UPDATE tests SET {column} = ? WHERE test_id = ?", (value, test_id))
    conn.commit()
    conn.close()
