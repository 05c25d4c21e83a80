"""The fleet store on the command line: `pantomon simulate --unit-id --start`, `pantomon analyse --unit-id --db`
(in the order of the tests' times, each unit against its own history once it has enough healthy tests),
`pantomon history` (JSON, table, plot) and `pantomon report --db`; a bag of another unit refused."""

from __future__ import annotations

import datetime as dt
import json
import shutil
from pathlib import Path
from typing import Any

import pytest

from pantomon_cli.main import main
from pantomon_core.io.bag import read_bag
from pantomon_core.io.fleet import open_store
from pantomon_core.model.params import PantographParams

UNIT = "PX-1"
LEAK = 0.035
COMMON = ["--rate", "1000", "--duration", "30", "--noise", "0.02"]


def day(i: int) -> str:
    return f"2026-01-{i:02d}T08:00:00Z"


@pytest.fixture(scope="module")
def bags(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Four healthy tests of PX-1 a day apart (1 kHz), then a 3.5 % dashpot leak of it; a test of PX-2 and a bag
    with no unit (200 Hz)."""
    d = tmp_path_factory.mktemp("unit_bags")
    specs: dict[str, list[str]] = {f"h{i}": [*COMMON, "--seed", str(i), "--unit-id", UNIT, "--test-id", f"t{i}",
                                             "--start", day(i)] for i in range(1, 5)}
    specs["leak"] = [*COMMON, "--seed", "9", "--unit-id", UNIT, "--test-id", "t5", "--start", day(6),
                     "--fault", f"dashpot_leak={LEAK}"]
    small = ["--rate", "200", "--duration", "20", "--noise", "0.02"]
    specs["other"] = [*small, "--seed", "11", "--unit-id", "PX-2", "--test-id", "o1", "--start", day(9)]
    specs["anon"] = [*small, "--seed", "12", "--test-id", "a1", "--start", day(10)]
    out = {}
    for name, args in specs.items():
        out[name] = d / f"{name}.bag"
        assert main(["simulate", "--out", str(out[name]), *args]) == 0
    return out


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    capsys.readouterr()
    code = main(list(argv))
    captured = capsys.readouterr()
    return code, captured.out, captured.err


@pytest.fixture(scope="module")
def judged(bags: dict[str, Path], tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[dict[str, Any]]]:
    """`pantomon analyse --db --min-history 3` of PX-1's five tests, given out of time order: the store and the
    JSON lines."""
    import contextlib
    import io

    db = tmp_path_factory.mktemp("store") / "fleet.db"
    order = ["leak", "h3", "h1", "h4", "h2"]
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        code = main(["analyse", *(str(bags[n]) for n in order), "--unit-id", UNIT, "--db", str(db), "--json",
                     "--min-history", "3"])
    assert code == 0
    return db, [json.loads(line) for line in out.getvalue().splitlines()]


def test_simulate_names_the_unit_and_the_start(bags: dict[str, Path]) -> None:
    events = read_bag(bags["h2"], [], "/pantomon/test_events").events
    assert [e["event"] for e in events] == ["start", "release", "end"]
    assert {e["unit_id"] for e in events} == {UNIT} and {e["test_id"] for e in events} == {"t2"}
    assert events[0]["stamp_s"] == dt.datetime(2026, 1, 2, 8, tzinfo=dt.UTC).timestamp()
    assert events[1]["stamp_s"] == pytest.approx(events[0]["stamp_s"] + 2.0)
    assert all("unit_id" not in e for e in read_bag(bags["anon"], [], "/pantomon/test_events").events)


def test_analyse_db_judges_in_time_order_against_the_units_history(judged: tuple[Path, list[dict[str, Any]]]
                                                                    ) -> None:
    _, lines = judged
    assert [d["test_id"] for d in lines] == [f"t{i}" for i in range(1, 6)]  # by time, not as given
    assert [d["time"] for d in lines][:2] == ["2026-01-01T08:00:00.000Z", "2026-01-02T08:00:00.000Z"]
    assert all(d["unit_id"] == UNIT and d["recorded"] is True for d in lines)
    assert [d["verdict"] for d in lines] == ["HEALTHY"] * 4 + ["DEGRADED"]
    kinds = [(d["baseline"]["kind"], d["baseline"].get("n_tests")) for d in lines]
    assert kinds == [("model", None)] * 3 + [("unit_history", 3), ("unit_history", 4)]
    leak = lines[-1]
    assert leak["fault"]["type"] == "dashpot_leak"
    assert 0.015 < leak["fault"]["severity"] < 0.06
    assert leak["bag"].endswith("leak.bag")


def test_the_same_leak_is_missed_against_the_fleet(bags: dict[str, Path], capsys: pytest.CaptureFixture[str]
                                                   ) -> None:
    code, out, _ = run(capsys, "analyse", str(bags["leak"]), "--unit-id", UNIT, "--json")
    assert code == 0
    d = json.loads(out)
    assert d["verdict"] == "HEALTHY" and d["baseline"]["kind"] == "model"
    assert (d["unit_id"], d["test_id"], d["time"]) == (UNIT, "t5", "2026-01-06T08:00:00.000Z")
    assert "recorded" not in d


def test_history_json_lists_the_units_tests_in_time_order(judged: tuple[Path, list[dict[str, Any]]],
                                                          capsys: pytest.CaptureFixture[str]) -> None:
    db, lines = judged
    code, out, _ = run(capsys, "history", UNIT, "--db", str(db), "--json")
    assert code == 0
    tests = json.loads(out)
    assert [t["test_id"] for t in tests] == [f"t{i}" for i in range(1, 6)]
    assert all({"test_id", "time", "verdict", "fault", "params", "sigmas", "z", "baseline"} <= set(t) for t in tests)
    assert [t["time_s"] for t in tests] == sorted(t["time_s"] for t in tests)
    assert [t["verdict"] for t in tests] == [d["verdict"] for d in lines]
    assert tests[-1]["fault"]["severity"] == pytest.approx(lines[-1]["fault"]["severity"])
    assert tests[-1]["params"] == lines[-1]["identification"]["params"]
    healthy_cp = [t["params"]["c_p"] for t in tests[:4]]
    assert sum(healthy_cp) / 4 == pytest.approx(PantographParams().c_p, rel=0.01)
    assert tests[-1]["params"]["c_p"] / (sum(healthy_cp) / 4) == pytest.approx(1 - LEAK, abs=0.02)
    assert [t["baseline"]["kind"] for t in tests] == ["model"] * 3 + ["unit_history"] * 2
    assert all(t["digest"].startswith("sha256:") and t["source"].endswith(".bag") for t in tests)


def test_history_table_and_plot(judged: tuple[Path, list[dict[str, Any]]], tmp_path: Path,
                                capsys: pytest.CaptureFixture[str]) -> None:
    db, _ = judged
    png = tmp_path / "px1.png"
    code, out, _ = run(capsys, "history", UNIT, "--db", str(db), "--plot", str(png), "--min-history", "3")
    assert code == 0
    rows = [line for line in out.splitlines() if line.startswith("2026-01-")]
    assert len(rows) == 5 and "DEGRADED" in rows[-1] and "dashpot_leak" in rows[-1]
    assert "5 test(s)" in out and "4 HEALTHY" in out
    assert "its next test is judged against: unit_history baseline: 4 healthy tests of unit PX-1" in out
    data = png.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000
    code, out, _ = run(capsys, "history", "PX-9", "--db", str(db))
    assert code == 0 and "no tests of unit PX-9" in out


def test_the_same_tests_again_are_not_recorded_twice(bags: dict[str, Path], judged: tuple[Path, list[Any]],
                                                     tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    db = tmp_path / "again.db"
    shutil.copy(judged[0], db)
    code, out, _ = run(capsys, "analyse", str(bags["h2"]), str(bags["leak"]), "--db", str(db), "--json",
                       "--min-history", "3")
    assert code == 0
    again = [json.loads(line) for line in out.splitlines()]
    assert [d["recorded"] for d in again] == [False, False]
    assert again[0]["recorded_as"] == str(bags["h2"])
    assert again[0]["baseline"]["kind"] == "model"  # judged as the first time: only t1 came before it
    assert again[1]["baseline"]["n_tests"] == 4 and again[1]["verdict"] == "DEGRADED"  # itself never in it
    with open_store(db) as store:
        assert store.count() == 5


def test_a_bag_of_another_unit_is_refused(bags: dict[str, Path], judged: tuple[Path, list[Any]], tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    db = tmp_path / "refuse.db"
    shutil.copy(judged[0], db)
    code, out, err = run(capsys, "analyse", str(bags["other"]), str(bags["anon"]), "--unit-id", UNIT, "--db",
                         str(db), "--json", "--min-history", "3")
    assert code == 2
    assert "other.bag: its test events name unit PX-2, not PX-1: refused" in err
    assert "Traceback" not in err
    (anon,) = [json.loads(line) for line in out.splitlines()]  # the other bags go on
    assert (anon["test_id"], anon["unit_id"], anon["recorded"]) == ("a1", UNIT, True)
    assert anon["baseline"]["kind"] == "unit_history"  # an unnamed bag takes --unit-id: PX-1's history
    with open_store(db) as store:
        assert store.count() == 6 and store.history("PX-2") == []
    code, _, err = run(capsys, "analyse", str(bags["other"]), "--unit-id", UNIT)
    assert code == 2 and "not PX-1: refused" in err


def test_a_corrupt_store_is_refused_in_one_line(bags: dict[str, Path], tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    db = tmp_path / "corrupt.db"
    db.write_bytes(b"\x00\x01not a database" * 500)
    before = db.read_bytes()
    for argv in (["analyse", str(bags["h1"]), "--db", str(db)], ["history", UNIT, "--db", str(db)]):
        code, _, err = run(capsys, *argv)
        assert code == 2
        assert err.count("\n") == 1 and "is not a pantomon fleet store" in err and "Traceback" not in err
    assert db.read_bytes() == before
    code, _, err = run(capsys, "history", UNIT, "--db", str(tmp_path / "missing.db"))
    assert code == 2 and "no fleet store at" in err


def test_report_shows_the_units_history(bags: dict[str, Path], judged: tuple[Path, list[Any]], tmp_path: Path,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "report.html"
    code, stdout, _ = run(capsys, "report", str(bags["leak"]), "--db", str(judged[0]), "--out", str(out),
                          "--jobs", "1", "--min-history", "3")
    assert code == 0 and "1 DEGRADED" in stdout  # judged against its unit's history, as analyse --db did
    page = out.read_text()
    assert "Unit PX-1: its history" in page
    assert page.count("<tr><td>2026-01-") == 5
    assert 'alt="parameters of unit PX-1 over time"' in page
