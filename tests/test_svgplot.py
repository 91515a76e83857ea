"""The reports' SVG figures: ticks, shaded runs, gaps, escaping, determinism."""

from __future__ import annotations

import base64
import re
from xml.etree import ElementTree

import numpy as np
import pytest

from yterm_gen.svgplot import Band, Line, Panel, figure, nice_ticks

SVG = "{http://www.w3.org/2000/svg}"


def _svg(img: str) -> ElementTree.Element:
    data = re.search(r'src="data:image/svg\+xml;base64,([^"]+)"', img)
    assert data is not None
    return ElementTree.fromstring(base64.b64decode(data.group(1)))


@pytest.mark.parametrize(("lo", "hi"), [(0.0, 32.0), (-63.2, 31.7), (-0.48, 0.27), (0.0, 600.0), (1e-4, 3e-4),
                                        (-0.1, 0.07)])
def test_ticks_are_round_and_cover_the_range(lo: float, hi: float) -> None:
    ticks, decimals = nice_ticks(lo, hi, 5)
    assert 2 <= len(ticks) <= 11
    assert ticks[0] >= lo - 1e-12 and ticks[-1] <= hi + 1e-12
    step = ticks[1] - ticks[0]
    mantissa = step / 10 ** np.floor(np.log10(step))
    assert any(abs(mantissa - m) < 1e-9 for m in (1.0, 2.0, 2.5, 5.0))
    labels = [f"{t:.{decimals}f}" for t in ticks]
    assert len(set(labels)) == len(labels)  # the labels tell the ticks apart


def test_bands_lines_gaps_and_escaping() -> None:
    t = np.linspace(0.0, 10.0, 201)
    y = np.sin(t)
    y[50:53] = np.nan
    where = (t > 1) & (t < 2) | (t > 5) & (t < 6)
    panels = [Panel([Band(t, y - 0.2, y + 0.2, where, "#d62728", "shaded"), Line(t, y, "black", "a < b & c")],
                    "value (unit)", "title <1>"),
              Panel([Line(t, np.full(t.size, 3.0), "#1f77b4", "flat")], "flat")]
    img = figure(panels, xlabel="time (s)", legend=panels[0].items, alt="test <fig>", width_px=800, panel_px=120,
                 titled=True)
    assert img == figure(panels, xlabel="time (s)", legend=panels[0].items, alt="test <fig>", width_px=800,
                         panel_px=120, titled=True)
    assert 'alt="test &lt;fig&gt;"' in img
    root = _svg(img)
    assert root.get("width") == "800"
    assert len(root.findall(f".//{SVG}polygon")) == 2          # one per shaded run
    assert len(root.findall(f".//{SVG}polyline")) == 3         # the sine, split at its gap, and the flat line
    texts = [e.text for e in root.iter(f"{SVG}text")]
    assert "a < b & c" in texts and "title <1>" in texts and "time (s)" in texts
    for line in root.iter(f"{SVG}polyline"):
        assert "nan" not in line.get("points")


def test_the_envelope_keeps_every_extreme_a_stride_would_skip() -> None:
    """A 30-minute trace at 100 Hz with one short spike: every k-th sample misses it, the envelope
    keeps it, with at most two points a pixel, in time order, and gaps where there are no numbers."""
    from yterm_gen.svgplot import envelope, screen_stride

    t = np.arange(0.0, 1800.0, 0.01)
    y = np.sin(t / 10.0)
    y[123457] = 25.0  # one sample
    y[50000:50100] = np.nan
    xs, ys = envelope(t, y, 1000)
    assert xs.size <= 2 * 1000 and np.all(np.diff(xs) >= 0)
    assert np.nanmax(ys) == 25.0 and np.nanmin(ys) == pytest.approx(-1.0, abs=1e-6)
    assert np.nanmax(y[screen_stride(y.size, 1000)]) < 2.0  # what the stride drew
    assert np.isnan(ys).any()  # the gap stays a gap
    short_x, _ = envelope(t[:1500], y[:1500], 1000)
    assert short_x.size == 1500  # nothing to thin
