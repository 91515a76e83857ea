"""Time-series figures as SVG text: columns of panels sharing the time axis, for the reports.

Written here for a measured reason: the simulate report's seven matplotlib figures took 0.85 s to
draw and matplotlib 0.3 s to import, against a target of 1.0 s for the whole command; these
figures need lines, shaded bands, ticks, labels and a legend, nothing more. An SVG is text: the
same input gives the same bytes, and a browser draws it at any zoom.
"""

from __future__ import annotations

import html
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

#: matplotlib's default colour cycle, so that the reports keep their colours.
CYCLE = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f",
         "#bcbd22", "#17becf")
FONT = "DejaVu Sans, Arial, sans-serif"
#: The reports' figure width [px].
WIDTH_PX = 1000


def screen_stride(n: int, width_px: int = WIDTH_PX) -> slice:
    """Every k-th sample, so that a line across a figure ``width_px`` pixels wide has at most two
    points a pixel: what a screen shows (a 10-minute run at 100 Hz is 60 000 samples across
    1 000 pixels). Figures only; the tables and the summary keep every sample."""
    return slice(None, None, max(1, -(-n // (2 * width_px))))


def envelope(x: FloatArray, y: FloatArray, width_px: int = WIDTH_PX) -> tuple[FloatArray, FloatArray]:
    """A line decimated for a figure ``width_px`` wide without losing its extremes: in each of
    ``width_px`` bins its smallest and its largest sample, in time order (a 30-minute run's one
    bad second stays visible, which every k-th sample would skip). A bin holding a sample that is
    not a number gives a gap (missing data stays visible too, a pixel wide at least)."""
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    n = y.size
    k = -(-n // width_px) if n else 1
    if k <= 2:
        return x, y
    bins = -(-n // k)
    pad = bins * k - n
    yy = np.concatenate([y, np.full(pad, np.nan)]).reshape(bins, k)
    finite = np.isfinite(yy)
    lo = np.argmin(np.where(finite, yy, np.inf), axis=1)
    hi = np.argmax(np.where(finite, yy, -np.inf), axis=1)
    first, second = np.minimum(lo, hi), np.maximum(lo, hi)
    base = np.arange(bins) * k
    idx = np.column_stack([base + first, base + second]).ravel()
    whole = finite.all(axis=1)
    if pad:  # the last bin's padding is not missing data
        whole[-1] = finite[-1, : k - pad].all()
    ys = np.where(np.repeat(whole, 2), y[idx], np.nan)
    return x[idx], ys


@dataclass
class Line:
    """A line through ``(x, y)``."""

    x: FloatArray
    y: FloatArray
    color: str
    label: str = ""
    width: float = 1.2
    dash: str = ""  # SVG stroke-dasharray, e.g. "5,3"


@dataclass
class Band:
    """The region between ``lo`` and ``hi`` where ``where`` holds, shaded."""

    x: FloatArray
    lo: FloatArray
    hi: FloatArray
    where: NDArray[np.bool_]
    color: str
    label: str = ""
    opacity: float = 0.3


@dataclass
class Panel:
    """One panel: what it draws, its value label and an optional title."""

    items: list[Line | Band] = field(default_factory=list)
    ylabel: str = ""
    title: str = ""


def nice_ticks(lo: float, hi: float, target: int = 5) -> tuple[list[float], int]:
    """Round tick values covering ``lo..hi`` (steps of 1, 2, 2.5 or 5 times a power of ten) and
    the decimals their labels need."""
    span = hi - lo
    raw = span / max(1, target)
    power = 10.0 ** math.floor(math.log10(raw))
    step = next(m * power for m in (1.0, 2.0, 2.5, 5.0, 10.0) if m * power >= raw)
    first = math.ceil(lo / step - 1e-9) * step
    ticks = [first + i * step for i in range(int((hi - first) / step + 1e-9) + 1)]
    decimals = max(0, -math.floor(math.log10(step) + 1e-9)) + (1 if step / power == 2.5 else 0)
    return [0.0 if abs(t) < step * 1e-9 else t for t in ticks], decimals


def _range(values: list[FloatArray]) -> tuple[float, float]:
    finite = [v[np.isfinite(v)] for v in values if v.size]
    finite = [v for v in finite if v.size]
    if not finite:
        return -1.0, 1.0
    lo = min(float(v.min()) for v in finite)
    hi = max(float(v.max()) for v in finite)
    if hi - lo < 1e-12 * max(1.0, abs(hi)):
        pad = max(1.0, abs(hi)) * 0.05 or 1.0
        return lo - pad, hi + pad
    pad = 0.05 * (hi - lo)
    return lo - pad, hi + pad


def _points(xs: FloatArray, ys: FloatArray) -> str:
    return " ".join(f"{x:.1f},{y:.1f}" for x, y in zip(xs.tolist(), ys.tolist(), strict=True))


def _runs(mask: NDArray[np.bool_]) -> list[tuple[int, int]]:
    """Start and end (exclusive) of each run of True."""
    m = np.concatenate([[False], mask.astype(bool), [False]])
    edges = np.flatnonzero(m[1:] != m[:-1])
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def figure(panels: Sequence[Panel], *, xlabel: str, legend: Sequence[Line | Band], alt: str,
           width_px: int = WIDTH_PX, panel_px: int = 150, titled: bool = False) -> str:
    """A column of panels sharing the x axis, as an ``<img>`` holding the SVG (data URI).

    Parameters
    ----------
    panels : sequence of Panel
        Top to bottom.
    xlabel : str
        Label of the shared axis, under the last panel.
    legend : sequence of Line or Band
        Items shown in the legend above the panels (their labels and styles).
    alt : str
        Text alternative of the figure.
    width_px, panel_px : int
        Figure width and each panel's plotting height [px].
    titled : bool
        Leave room for each panel's title.

    Returns
    -------
    img : str
        An ``<img>`` element.
    """
    import base64

    left, right, bottom = 78, 18, 44
    top = 46 if titled else 34
    gap = 34 if titled else 12
    height = top + bottom + len(panels) * panel_px + (len(panels) - 1) * gap
    plot_w = width_px - left - right
    xs_all = [it.x for p in panels for it in p.items if it.x.size]
    x0, x1 = (float(min(v[0] for v in xs_all)), float(max(v[-1] for v in xs_all))) if xs_all else (0.0, 1.0)
    if x1 <= x0:
        x1 = x0 + 1.0
    xticks, xdec = nice_ticks(x0, x1, 8)
    out = [(f'<svg xmlns="http://www.w3.org/2000/svg" width="{width_px}" height="{height}" '
           f'viewBox="0 0 {width_px} {height}" font-family="{FONT}" font-size="11">'),
           f'<rect width="{width_px}" height="{height}" fill="white"/>']

    def px(x: FloatArray | float) -> FloatArray | float:
        return left + (np.asarray(x, dtype=np.float64) - x0) / (x1 - x0) * plot_w

    for i, panel in enumerate(panels):
        ytop = top + i * (panel_px + gap)
        values = []
        for it in panel.items:
            values += [it.y] if isinstance(it, Line) else [it.lo[it.where], it.hi[it.where]]
        y0, y1 = _range(values)
        yticks, ydec = nice_ticks(y0, y1, 4)

        def py(y: FloatArray | float, ytop: int = ytop, y0: float = y0, y1: float = y1) -> FloatArray | float:
            return ytop + panel_px - (np.asarray(y, dtype=np.float64) - y0) / (y1 - y0) * panel_px

        clip = f"c{i}"
        out.append(f'<clipPath id="{clip}"><rect x="{left}" y="{ytop}" width="{plot_w}" height="{panel_px}"/></clipPath>')
        for t in yticks:
            y = float(py(t))
            out.append(f'<line x1="{left}" x2="{left + plot_w}" y1="{y:.1f}" y2="{y:.1f}" stroke="#e6e6e6"/>'
                       f'<text x="{left - 5}" y="{y + 4:.1f}" text-anchor="end">{t:.{ydec}f}</text>')
        for t in xticks:
            x = float(px(t))
            out.append(f'<line x1="{x:.1f}" x2="{x:.1f}" y1="{ytop}" y2="{ytop + panel_px}" stroke="#e6e6e6"/>')
            if i == len(panels) - 1:
                out.append(f'<text x="{x:.1f}" y="{ytop + panel_px + 15}" text-anchor="middle">{t:.{xdec}f}</text>')
        out.append(f'<g clip-path="url(#{clip})">')
        for it in panel.items:
            if isinstance(it, Band):
                for a, b in _runs(it.where & np.isfinite(it.lo) & np.isfinite(it.hi)):
                    xs = px(it.x[a:b])
                    poly = _points(np.concatenate([xs, xs[::-1]]),
                                   np.concatenate([py(it.hi[a:b]), py(it.lo[a:b])[::-1]]))
                    out.append(f'<polygon points="{poly}" fill="{it.color}" fill-opacity="{it.opacity}"/>')
        for it in panel.items:
            if isinstance(it, Line) and it.x.size:
                dash = f' stroke-dasharray="{it.dash}"' if it.dash else ""
                for a, b in _runs(np.isfinite(it.y)):  # a gap where the values are not numbers
                    out.append(f'<polyline points="{_points(px(it.x[a:b]), py(it.y[a:b]))}" fill="none" '
                               f'stroke="{it.color}" stroke-width="{it.width}"{dash} stroke-linejoin="round"/>')
        out.append("</g>")
        out.append(f'<rect x="{left}" y="{ytop}" width="{plot_w}" height="{panel_px}" fill="none" stroke="#333"/>')
        if panel.ylabel:
            cy = ytop + panel_px / 2
            out.append(f'<text transform="translate({16},{cy:.1f}) rotate(-90)" text-anchor="middle">'
                       f'{html.escape(panel.ylabel)}</text>')
        if panel.title:
            out.append(f'<text x="{left + plot_w / 2:.1f}" y="{ytop - 8}" text-anchor="middle" font-size="11">'
                       f'{html.escape(panel.title)}</text>')
    out.append(f'<text x="{left + plot_w / 2:.1f}" y="{height - 8}" text-anchor="middle" font-size="12">'
               f'{html.escape(xlabel)}</text>')
    # The legend: swatches and labels in one row above the panels, centred.
    widths = [36 + 6.8 * len(it.label) for it in legend]  # about 6.5 px a character at 11 px
    x = left + (plot_w - sum(widths)) / 2
    for it, w in zip(legend, widths, strict=True):
        if isinstance(it, Band):
            out.append(f'<rect x="{x:.1f}" y="9" width="22" height="10" fill="{it.color}" fill-opacity="{it.opacity}"/>')
        else:
            dash = f' stroke-dasharray="{it.dash}"' if it.dash else ""
            out.append(f'<line x1="{x:.1f}" x2="{x + 22:.1f}" y1="14" y2="14" stroke="{it.color}" '
                       f'stroke-width="{max(it.width, 1.5)}"{dash}/>')
        out.append(f'<text x="{x + 27:.1f}" y="18">{html.escape(it.label)}</text>')
        x += w
    out.append("</svg>")
    data = base64.b64encode("".join(out).encode("utf-8")).decode("ascii")
    return f'<img alt="{html.escape(alt)}" width="{width_px}" height="{height}" src="data:image/svg+xml;base64,{data}">'
