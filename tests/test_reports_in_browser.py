"""Every HTML report, rendered by headless Chromium: it draws, its figures decode at a readable
size, its tables carry units. What a reader trips on in the figures (titles, labels, legends) was
checked by eye on these screenshots (``tests/browser.py OUT/`` writes them). Skipped without
Chromium."""

from __future__ import annotations

import base64
import io
import re
from pathlib import Path
from xml.etree import ElementTree

import numpy as np
import pytest
from browser import chromium, reports, screenshot

pytestmark = pytest.mark.skipif(chromium() is None, reason="no Chromium on this machine (apt-get install chromium)")


@pytest.mark.slow
def test_reports_render_in_chromium(tmp_path: Path) -> None:
    from PIL import Image

    for name, page in reports(tmp_path / "pages").items():
        html = page.read_text()
        images = re.findall(r'<img alt="([^"]*)"[^>]* src="data:image/(png|svg\+xml);base64,([^"]+)"', html)
        assert images, name
        for alt, kind, data in images:
            raw = base64.b64decode(data)
            if kind == "png":
                size = Image.open(io.BytesIO(raw)).size
            else:
                root = ElementTree.fromstring(raw)  # the SVG parses, and says its size
                size = (int(root.get("width")), int(root.get("height")))
            assert alt and size[0] >= 600 and size[1] >= 200, (name, alt, size)
        png = screenshot(page, tmp_path / f"{name}.png")
        shot = np.asarray(Image.open(png).convert("L"), dtype=float)
        ink = shot < 200  # anything darker than the page background
        rows = np.flatnonzero(ink.any(axis=1))
        assert rows.size and rows[-1] > 800, (name, "the page draws less than a screen")
        assert ink.mean() > 0.01, (name, "the page is nearly blank")
    sim = (tmp_path / "pages" / "simulate" / "report.html").read_text()
    assert "MAG false (spikes)" in sim and "VAR false (spikes/s)" in sim
    # The analysis has the simulate report's classes, and its detail window after the whole run.
    ana = (tmp_path / "pages" / "analyze" / "index.html").read_text()
    assert "MAG spurious (spikes)" in ana and "VAR missing (spikes/s)" in ana
    assert ana.index("<h2>The whole run") < ana.index("<h2>Detail, 4 to 8 s</h2>")
    assert ana.count("from home.</p>") == 2  # the pose from home, as simulate draws it
    tune = (tmp_path / "pages" / "tune" / "report.html").read_text()
    assert "smallest gamma (pointwise)" not in tune or "= inf" not in tune
