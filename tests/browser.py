"""Reports in a real browser: headless Chromium screenshots of every HTML report ytgen writes.

Used by tests/test_reports_in_browser.py (skipped where Chromium is not installed), and by a
person who wants to look::

    .venv/bin/python tests/browser.py OUT/

writes OUT/<report>.png for the simulate, analyze and tune reports of the bundled examples.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

CHROMIUM_NAMES = ("chromium", "chromium-browser", "google-chrome")
#: Flags for a sandboxed machine with a closed network (no first-run, no background traffic).
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync", "--hide-scrollbars"]


def chromium() -> str | None:
    """Path of a Chromium on this machine, or None."""
    return next((p for p in map(shutil.which, CHROMIUM_NAMES) if p), None)


def screenshot(page: Path, png: Path, *, width: int = 1200, height: int = 6000) -> Path:
    """A screenshot of a local HTML page as Chromium renders it."""
    exe = chromium()
    if exe is None:
        raise RuntimeError("no Chromium on this machine (Debian: apt-get install chromium)")
    with tempfile.TemporaryDirectory() as profile:
        subprocess.run([exe, *FLAGS, f"--user-data-dir={profile}", f"--window-size={width},{height}",
                        f"--screenshot={png}", page.resolve().as_uri()], check=True, capture_output=True, timeout=180)
    return png


def reports(folder: Path) -> dict[str, Path]:
    """Write the simulate, analyze, tune and compile reports of bundled examples into ``folder``."""
    from click.testing import CliRunner

    from yterm_gen import api
    from yterm_gen.cli import main

    out = {}
    sim = api.simulate("combined", ["cwa", "ssc"])
    sim.write(folder / "simulate")
    out["simulate"] = folder / "simulate" / "report.html"
    program = api.compile_motion("tm1", report=True)
    program.write(folder / "build")
    out["compile"] = folder / "build" / "tm1.report.html"
    api.run_emulated(program, folder / "run")
    api.analyze(folder / "run").write(folder / "analyze", windows=[(4.0, 8.0)])
    out["analyze"] = folder / "analyze" / "index.html"
    result = CliRunner().invoke(main, ["tune", "-o", str(folder / "tune")])
    if result.exit_code != 0:
        raise RuntimeError(result.output)
    out["tune"] = folder / "tune" / "report.html"
    return out


if __name__ == "__main__":
    target = Path(sys.argv[1] if len(sys.argv) > 1 else "screenshots")
    target.mkdir(parents=True, exist_ok=True)
    for name, page in reports(target / "pages").items():
        sys.stdout.write(f"{screenshot(page, target / f'{name}.png')}\n")
