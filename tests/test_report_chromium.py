"""The HTML report in headless Chromium: no console errors, a non-blank full-page screenshot.

Skipped when /usr/bin/chromium is absent (Debian: ``apt-get install -y chromium``). The
page's Content-Security-Policy makes any attempted fetch a console error, so "no console
message" also means "nothing was loaded from outside the file".
"""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest
from isoplan.runner.cli import main
from test_report_synthetic import synthetic_run

CHROMIUM = Path("/usr/bin/chromium")
FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--no-first-run",
    "--disable-component-update",
    "--disable-sync",
    "--enable-logging=stderr",
    "--v=0",
]
CONSOLE = re.compile(r":CONSOLE[:(]\d+\)?\] (.*)")

pytestmark = pytest.mark.skipif(not CHROMIUM.exists(), reason="needs Debian's chromium")


def screenshot(page: Path, png: Path, profile: Path, size: str = "1200,14000") -> list[str]:
    """Render ``page`` at half scale into ``png``; return the console messages logged."""
    proc = subprocess.run(
        [
            str(CHROMIUM),
            *FLAGS,
            f"--user-data-dir={profile}",
            f"--window-size={size}",
            "--force-device-scale-factor=0.5",
            f"--screenshot={png}",
            page.resolve().as_uri(),
        ],  # fmt: skip
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert png.exists(), proc.stderr[-2000:]
    return [m.group(1) for m in CONSOLE.finditer(proc.stderr)]


def test_harness_sees_console_errors_and_blocked_fetches(tmp_path: Path) -> None:
    """The check below can fail: a page with a script error and an external image is caught."""
    from isoplan.runner.report.html import CSP

    page = tmp_path / "bad.html"
    page.write_text(
        f'<!DOCTYPE html><html><head><meta http-equiv="Content-Security-Policy" content="{CSP}">'
        '</head><body><img src="https://example.invalid/x.png"><p>x</p></body></html>',
        encoding="utf-8",
    )
    messages = screenshot(page, tmp_path / "bad.png", tmp_path / "profile", "400,300")
    assert any("Content Security Policy" in m for m in messages), messages


def test_report_renders_without_console_errors(tmp_path: Path) -> None:
    import numpy as np
    from PIL import Image

    db = tmp_path / "s.db"
    synthetic_run(db)
    assert main(["report", "last", "--store", str(db), "--out", str(tmp_path / "out")]) == 0
    png = tmp_path / "report.png"
    messages = screenshot(tmp_path / "out" / "report.html", png, tmp_path / "profile")
    assert messages == []
    with Image.open(png) as im:
        grey = np.asarray(im.convert("L"))
    assert grey.shape == (7000, 600)
    # a long page of tables and plots: far from blank, with ink down to the clause 10 plots
    assert np.unique(grey).size > 50
    assert grey[4500:6000].min() < 100


def test_diff_page_renders_without_console_errors(tmp_path: Path) -> None:
    db = tmp_path / "s.db"
    a = synthetic_run(db, seed=1)
    b = synthetic_run(db, seed=2, pose_shift=0.02)
    page = tmp_path / "diff.html"
    assert main(["diff", a, b, "--store", str(db), "--html", str(page)]) == 1
    messages = screenshot(page, tmp_path / "diff.png", tmp_path / "profile", "1200,1600")
    assert messages == []
