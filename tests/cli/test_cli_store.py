"""The fleet store on the command line, each case of docs/bad-input.md ("The fleet store") with its command and the
line it prints: a malformed or secret-holding address, the read verbs only reading (an empty file, a version-1
store, a read-only store), a damaged index or row, ``--db ""``, ``--plot`` where it cannot be written, a bag
recorded under another unit, and ``pantomon store check`` / ``migrate``."""

from __future__ import annotations

import hashlib
import json
import sqlite3
from pathlib import Path

import pytest
from fleet_stores import damage_index, damage_row, read_only, side_files, v1_store

from pantomon_cli.main import main
from pantomon_core.io.fleet import SCHEMA_VERSION

SECRET = "s3cret"


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    capsys.readouterr()
    code = main(list(argv))
    out, err = capsys.readouterr()
    assert "Traceback" not in out + err
    return code, out, err


def refused(capsys: pytest.CaptureFixture[str], *argv: str) -> str:
    """The one line a refused command prints (exit code 2, nothing on stdout)."""
    code, out, err = run(capsys, *argv)
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1, (code, out, err)
    return lines[0]


def digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def bags(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Short tests: three of unit PX-1, two of PX-2, one naming no unit (test id a1)."""
    d = tmp_path_factory.mktemp("store_bags")
    out = {}
    specs = {f"px1_{i}": ["--unit-id", "PX-1", "--test-id", f"t{i}"] for i in range(3)}
    specs |= {f"px2_{i}": ["--unit-id", "PX-2", "--test-id", f"u{i}"] for i in range(2)}
    specs["anon"] = ["--test-id", "a1"]
    for k, (name, extra) in enumerate(specs.items()):
        out[name] = d / f"{name}.bag"
        assert main(["simulate", "--out", str(out[name]), "--duration", "12", "--rate", "200", "--noise", "0.01",
                     "--seed", str(k), "--start", f"2026-02-{k + 1:02d}T08:00:00Z", *extra]) == 0
    return out


@pytest.fixture
def store(bags: dict[str, Path], tmp_path: Path) -> Path:
    db = tmp_path / "fleet.db"
    assert main(["analyse", *(str(b) for n, b in bags.items() if n != "anon"), "--db", str(db), "--json"]) == 0
    return db


def test_a_malformed_address_is_refused_in_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    line = refused(capsys, "history", "X", "--db", "postgresql://[bad")
    assert line == ('pantomon history: error: --db: cannot reach the fleet store postgresql://[bad: end of string '
                    'reached when looking for matching "]" in IPv6 host address in URI: "postgresql://[bad"')


@pytest.mark.parametrize("address", [
    f"postgresql://pantomon:{SECRET}@/fleet?host=/nonexistent/run",
    f"postgresql://pantomon@/fleet?host=/nonexistent/run&password={SECRET}",
    f"postgresql://pantomon@/fleet?host=/nonexistent/run&pass%77ord={SECRET}",
    f"host=/nonexistent/run dbname=fleet password='{SECRET}'",
    f"postgresql://pantomon:{SECRET}@[bad",
    f"host=/nonexistent/run password={SECRET} nonsense",
])
def test_a_password_in_the_address_is_never_printed(capsys: pytest.CaptureFixture[str], address: str) -> None:
    line = refused(capsys, "history", "X", "--db", address)
    assert SECRET not in line and "***" in line, line
    assert line.startswith("pantomon history: error: --db: cannot reach the fleet store ")


def test_history_of_an_empty_file_says_there_is_no_store_and_leaves_it(capsys: pytest.CaptureFixture[str],
                                                                        tmp_path: Path) -> None:
    db = tmp_path / "e.db"
    db.touch()
    line = refused(capsys, "history", "D1", "--db", str(db))
    assert line == (f"pantomon history: error: --db: no fleet store in {db}: an empty file (left unchanged); a store "
                    "is made by `pantomon analyse --db` or the health judge's fleet_db")
    assert db.stat().st_size == 0 and side_files(db) == []


def test_history_and_report_read_a_version_1_store_as_it_is(capsys: pytest.CaptureFixture[str], tmp_path: Path,
                                                            bags: dict[str, Path]) -> None:
    db = v1_store(tmp_path / "v1.db")
    before = digest(db)
    code, out, _ = run(capsys, "history", "PX-1", "--db", str(db), "--json")
    assert code == 0 and [t["test_id"] for t in json.loads(out)] == ["t1", "t2", "t3"]
    code, out, _ = run(capsys, "report", str(bags["anon"]), "--db", str(db), "--out", str(tmp_path / "r.html"))
    assert code == 0, out
    assert digest(db) == before
    code, out, _ = run(capsys, "store", "check", "--db", str(db))
    assert code == 0 and out.splitlines()[0] == (
        f"fleet store {db}: schema version 1 (older than this pantomon's {SCHEMA_VERSION}: read as it is; "
        f"`pantomon store migrate --db {db}` migrates it), 3 test(s) of 1 unit(s)")
    code, out, _ = run(capsys, "store", "migrate", "--db", str(db))
    assert code == 0 and out.strip() == (f"fleet store {db} migrated from schema version 1 to {SCHEMA_VERSION} (in one "
                                         "transaction; a pantomon older than this one now refuses it as newer)")
    code, out, _ = run(capsys, "store", "migrate", "--db", str(db))
    assert out.strip() == f"fleet store {db} is at schema version {SCHEMA_VERSION} already: nothing to migrate"


def test_history_reads_a_read_only_store(capsys: pytest.CaptureFixture[str], store: Path) -> None:
    before = digest(store)
    with read_only(store.parent):
        code, out, err = run(capsys, "history", "PX-1", "--db", str(store))
        assert code == 0, err
        assert out.splitlines()[0] == f"unit PX-1: 3 test(s) in {store}, 3 HEALTHY"
        code, out, _ = run(capsys, "store", "check", "--db", str(store))
        assert code == 0 and "intact" in out
    assert digest(store) == before


def test_a_damaged_index_is_refused_with_the_row_named(capsys: pytest.CaptureFixture[str], store: Path) -> None:
    damage_index(store, 2)
    line = refused(capsys, "history", "PX-1", "--db", str(store))
    assert line.startswith(f"pantomon history: error: --db: fleet store {store} is damaged (integrity check: row 2 "
                           "missing from index tests_unit_time (test t1 of unit PX-1); ")
    assert line.endswith(f"); refused, the file is left unchanged (`pantomon store check --db {store}` lists the "
                         "damage)")
    code, out, _ = run(capsys, "store", "check", "--db", str(store))
    assert code == 1
    assert "  integrity check: row 2 missing from index tests_unit_time (test t1 of unit PX-1)" in out.splitlines()


def test_a_damaged_row_is_named_and_the_other_units_are_read(capsys: pytest.CaptureFixture[str], store: Path,
                                                             bags: dict[str, Path]) -> None:
    conn = sqlite3.connect(store)
    row = conn.execute("SELECT id, started FROM tests WHERE test_id = 'u1'").fetchone()
    conn.close()
    damage_row(store, "u1", "sigmas", "[")
    line = refused(capsys, "history", "PX-2", "--db", str(store))
    assert line.startswith(f"pantomon history: error: fleet store {store}: test u1 of unit PX-2 (row {row[0]}, "
                           f"started {row[1]}): its sigmas are not a JSON object of numbers")
    assert line.endswith(f"the history of unit PX-2 cannot be read until it is repaired (`pantomon store check "
                         f"--db {store}` lists every damaged row; the other units are read)")
    code, out, _ = run(capsys, "history", "PX-1", "--db", str(store), "--min-history", "2")
    assert code == 0
    assert "left out, damaged in the store: unit PX-2 (its test u1)" in out
    # analyse: the damaged unit's test refused (the row named), the other unit's judged and recorded
    code, out, err = run(capsys, "analyse", str(bags["px2_0"]), str(bags["px1_0"]), "--db", str(store), "--json")
    assert code == 2 and [json.loads(line)["test_id"] for line in out.splitlines()] == ["t0"]
    assert err.count("\n") == 1 and "test u1 of unit PX-2" in err
    code, out, _ = run(capsys, "store", "check", "--db", str(store))
    assert code == 1 and f"  damaged: test u1 of unit PX-2 (row {row[0]}, started {row[1]}): its sigmas" in out


def test_analyse_with_an_empty_db_is_refused(capsys: pytest.CaptureFixture[str], bags: dict[str, Path]) -> None:
    assert refused(capsys, "analyse", str(bags["anon"]), "--db", "") == \
        "pantomon analyse: error: argument --db: empty; expected a value"


@pytest.mark.parametrize("where", ["missing directory", "read-only directory", "wrong extension", "a directory"])
def test_history_plot_where_it_cannot_be_written(capsys: pytest.CaptureFixture[str], store: Path, tmp_path: Path,
                                                 where: str) -> None:
    target = {"missing directory": "/nonexistent/d/x.png", "read-only directory": str(tmp_path / "ro" / "x.png"),
              "wrong extension": str(tmp_path / "x.txt"), "a directory": str(tmp_path)}[where]
    expected = {"missing directory": "/nonexistent/d/x.png: no directory /nonexistent/d",
                "read-only directory": f"{target}: the directory {tmp_path / 'ro'} is not writable",
                "wrong extension": f"{target}: expected a file name ending in .png",
                "a directory": f"{target} is a directory; expected a file name ending in .png"}[where]
    (tmp_path / "ro").mkdir()
    (tmp_path / "ro" / "keep").write_text("")
    with read_only(tmp_path / "ro"):
        line = refused(capsys, "history", "PX-1", "--db", str(store), "--plot", target)
    assert line == f"pantomon history: error: argument --plot: {expected}"
    assert not Path(f"{tmp_path}.png").exists() and not (tmp_path / "x.txt").exists()


def test_a_bag_recorded_under_another_unit_says_so(capsys: pytest.CaptureFixture[str], bags: dict[str, Path],
                                                   tmp_path: Path) -> None:
    db = tmp_path / "fleet.db"
    bag = bags["anon"]
    code, out, _ = run(capsys, "analyse", str(bag), "--unit-id", "PX-7", "--db", str(db))
    assert code == 0 and "  store: recorded: unit PX-7, test a1 at " in out
    code, out, _ = run(capsys, "analyse", str(bag), "--unit-id", "PX-8", "--db", str(db))
    assert code == 0
    line = next(line for line in out.splitlines() if line.startswith("  store: "))
    assert line.startswith(f"  store: already in the store as test a1 of unit PX-7 (from {bag}), not recorded again; "
                           "the store keeps it as unit PX-7's test, not as unit PX-8's: unit PX-8, test a1 at ")
    code, out, _ = run(capsys, "analyse", str(bag), "--unit-id", "PX-8", "--db", str(db), "--json")
    d = json.loads(out)
    assert (d["recorded"], d["recorded_as"], d["recorded_as_unit_id"], d["recorded_as_test_id"]) == \
        (False, str(bag), "PX-7", "a1")
    code, out, _ = run(capsys, "analyse", str(bag), "--unit-id", "PX-7", "--db", str(db))
    line = next(line for line in out.splitlines() if line.startswith("  store: "))
    assert line.startswith(f"  store: already in the store as test a1 of unit PX-7 (from {bag}), not recorded again: ")
    assert "keeps it as" not in line


def test_store_check_of_an_intact_store(capsys: pytest.CaptureFixture[str], store: Path) -> None:
    code, out, _ = run(capsys, "store", "check", "--db", str(store))
    assert code == 0
    assert out.splitlines() == [f"fleet store {store}: schema version {SCHEMA_VERSION}, 5 test(s) of 2 unit(s)",
                                "intact: the integrity check passes, every test reads back, each is kept once"]


def test_store_verbs_refuse_what_is_no_store(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    assert refused(capsys, "store", "migrate", "--db", str(tmp_path / "none.db")) == \
        f"pantomon store: error: --db: no fleet store at {tmp_path / 'none.db'}"
    assert not (tmp_path / "none.db").exists()
    (tmp_path / "notes.txt").write_text("x")
    assert "is not a pantomon fleet store: not an SQLite database" in \
        refused(capsys, "store", "check", "--db", str(tmp_path / "notes.txt"))
