"""CSV writing: the fixed formats every output table uses."""

from __future__ import annotations

import io

import numpy as np

from yterm_gen.tables import format_columns

ROWS = 1041


def test_format_columns_writes_what_numpy_savetxt_writes() -> None:
    rng = np.random.default_rng(1)
    n = 2 * ROWS + 17
    cols = [rng.normal(size=n) * 10.0 ** rng.integers(-3, 4, n) for _ in range(5)]
    cols[2][5] = np.nan
    cols[3][ROWS] = np.inf
    cols[4][-1] = -0.0
    cols.append(np.arange(float(n)))
    fmts = ["%.4f", "%.9f", "%.6f", "%.3e", "%.1f", "%d"]
    ref = io.StringIO()
    np.savetxt(ref, np.column_stack(cols), fmt=",".join(fmts), delimiter=",")
    text = format_columns([f"c{i}" for i in range(6)], cols, fmts)
    head, body = text.split("\n", 1)
    assert head == "c0,c1,c2,c3,c4,c5"
    assert body == ref.getvalue()
    assert body.count("\n") == n


def test_format_columns_single_column_and_no_rows() -> None:
    assert format_columns(["t (s)"], [np.array([0.5, 1.25])], ["%.2f"]) == "t (s)\n0.50\n1.25\n"
    assert format_columns(["t (s)"], [np.zeros(0)], ["%.2f"]) == "t (s)\n"


def _printf(cols: list[np.ndarray], fmts: list[str]) -> str:
    return "".join(",".join(f % v for f, v in zip(fmts, row, strict=True)) + "\n"
                   for row in zip(*(c.tolist() for c in cols), strict=True))


def test_fixed_point_columns_round_as_printf_does_at_and_near_half_way() -> None:
    rng = np.random.default_rng(7)
    n = 20000
    # Values of every magnitude; values at half-way points of each format (exact binary ties
    # such as 0.125 and 2.5, and decimal ones such as 0.0005 that are not exact in binary) and
    # one unit in the last place either side of them.
    base = rng.normal(size=n) * 10.0 ** rng.integers(-12, 7, n)
    halves = np.concatenate([(np.arange(-500, 500) + 0.5) / 10.0**d for d in (0, 1, 2, 3, 4, 6, 9)])
    near = np.concatenate([halves, np.nextafter(halves, np.inf), np.nextafter(halves, -np.inf)])
    values = np.concatenate([base, near, [0.0, -0.0, -1e-12, 1e-12, 4.4e6, -9.99999999e5, 123456789.0]])
    for fmt in ("%.0f", "%.1f", "%.2f", "%.3f", "%.4f", "%.6f", "%.9f"):
        cols = [values, -values]
        assert format_columns(["a", "b"], cols, [fmt, fmt]).split("\n", 1)[1] == _printf(cols, [fmt, fmt]), fmt


def test_format_columns_mixes_array_and_printf_columns() -> None:
    # Integers (some negative), values too large for the array path, non-finite values, an
    # exponent format and a float column given %d: each as printf writes it.
    n = 300
    rng = np.random.default_rng(3)
    ints = rng.integers(-10**12, 10**12, n)
    huge = rng.normal(size=n) * 1e9
    odd = rng.normal(size=n)
    odd[[3, 50, 51]] = [np.nan, np.inf, -np.inf]
    cols = [ints, huge, odd, rng.normal(size=n), np.arange(float(n)) + 0.75, ints.astype(np.int32)]
    fmts = ["%d", "%.9f", "%.6f", "%.3e", "%d", "%.2f"]
    assert format_columns(list("abcdef"), cols, fmts).split("\n", 1)[1] == _printf(cols, fmts)
