"""`pantomon report`: one self-contained HTML file, checked in a real headless browser (Debian's Chromium;
tools/setup.sh installs it where apt-get can)."""

from __future__ import annotations

import base64
import html
import io
import re
import shutil
import subprocess
from pathlib import Path

import matplotlib.image as mpimg
import numpy as np
import pytest

from pantomon_cli.main import main
from pantomon_core.report.html import ReportEntry, render_report

BAGS = Path(__file__).resolve().parents[2] / "bags"
CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync",
                  "--disable-dev-shm-usage", "--enable-logging=stderr", "--v=0"]


def _chromium() -> str | None:
    return shutil.which("chromium") or shutil.which("chromium-browser")


@pytest.fixture(scope="module")
def report(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("report") / "report.html"
    code = main(["report", str(BAGS / "healthy"), str(BAGS / "dashpot_leak_90"), str(BAGS / "hinge_friction_10"),
                 "--baseline", str(BAGS / "baseline.json"), "--out", str(out), "--title", "Depot test"])
    assert code == 0
    return out


def _images(text: str) -> list[bytes]:
    return [base64.b64decode(m) for m in re.findall(r'src="data:image/png;base64,([A-Za-z0-9+/=]+)"', text)]


def test_report_is_self_contained_and_complete(report: Path) -> None:
    text = report.read_text(encoding="utf-8")
    assert text.startswith("<!DOCTYPE html>") and text.rstrip().endswith("</html>")
    # nothing fetched from anywhere: no scripts, no external links or sources
    assert "<script" not in text and "http://" not in text and "https://" not in text
    assert not re.search(r'(src|href)="(?!data:|#)', text)
    # one figure per test, each a PNG that decodes
    images = _images(text)
    assert len(images) == 3
    for png in images:
        img = mpimg.imread(io.BytesIO(png), format="png")
        assert img.shape[0] > 300 and img.shape[1] > 300
    plain = html.unescape(re.sub(r"<[^>]+>", " ", text))
    for needle in ("Summary", "HEALTHY", "FAULTY", "dashpot_leak", "nonlinear", "Frequency-shift comparison",
                   "Phase-plot indices", "A–B", "α–β", "healthy reference (mm)", "discrepancy (%)",
                   "Identified parameters against the baseline", "Baseline", "recordings", "healthy_seed3",
                   "software version", "Depot test"):
        assert needle in plain, needle
    # the three verdicts, in the summary and in each section
    assert re.findall(r'data-verdict="(\w+)"', text) == ["HEALTHY", "FAULTY", "FAULTY"]


def test_report_of_an_unreadable_bag_still_written(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "r.html"
    assert main(["report", str(BAGS / "healthy"), str(tmp_path / "missing"), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "no such bag" in err and len(err.strip().splitlines()) == 1
    text = out.read_text(encoding="utf-8")
    assert "no such bag" in text and "ERROR" in text and 'data-verdict="HEALTHY"' in text
    # the model baseline's provenance when no baseline file was given
    assert "model" in text
    # an existing report is not replaced without --force
    assert main(["report", str(BAGS / "healthy"), "--out", str(out)]) == 2
    assert "exists already" in capsys.readouterr().err


def test_render_without_results_or_figures() -> None:
    text = render_report([ReportEntry("x", {"verdict": "UNKNOWN", "reason": "too short <b>", "dofs": {}}),
                          ReportEntry("y", None, None, "y: cannot read bag")], generated="2026-01-01T00:00:00")
    assert "too short &lt;b&gt;" in text and "y: cannot read bag" in text
    assert "model, default parameters" in text  # no baseline in the result
    assert "<img" not in text


@pytest.mark.skipif(_chromium() is None, reason="no chromium (tools/setup.sh installs Debian's package)")
def test_report_in_headless_chromium(report: Path, tmp_path: Path) -> None:
    browser = _chromium()
    assert browser is not None
    flags = [*CHROMIUM_FLAGS, f"--user-data-dir={tmp_path / 'profile'}"]
    url = report.resolve().as_uri()
    dom = subprocess.run([browser, *flags, "--dump-dom", url], capture_output=True, text=True, timeout=120,
                         check=False)
    assert dom.returncode == 0, dom.stderr[-2000:]
    # the page loaded without errors: no console message, no failed resource
    log = dom.stderr
    assert not re.search(r"CONSOLE|Uncaught|Failed to load resource|net::ERR_", log), log[-2000:]
    # the browser's DOM holds the verdicts and the figures
    assert re.findall(r'data-verdict="(\w+)"', dom.stdout) == ["HEALTHY", "FAULTY", "FAULTY"]
    assert dom.stdout.count("data:image/png;base64,") == 3
    assert "<title>Depot test</title>" in dom.stdout
    # rendered: the verdict badges show in their colours (HEALTHY green, FAULTY red)
    shot = tmp_path / "shot.png"
    res = subprocess.run([browser, *flags, "--window-size=1280,1600", f"--screenshot={shot}", url],
                         capture_output=True, text=True, timeout=120, check=False)
    assert res.returncode == 0 and shot.exists(), res.stderr[-2000:]
    img = (mpimg.imread(shot)[:, :, :3] * 255).round().astype(int)
    assert img.shape[:2] == (1600, 1280)

    def has(rgb: tuple[int, int, int]) -> bool:
        return bool(np.any(np.all(np.abs(img - np.array(rgb)) <= 3, axis=2)))

    assert has((0x2E, 0x7D, 0x32)) and has((0xC6, 0x28, 0x28))
    # and it is not a blank page
    assert img.std() > 10
