"""How the card prints numbers: ``{Fn.m}``, ``VF``, ``PF``, ``MG`` defaults, the sign position.

Documented for the Galil family (see data/cards/smc2000.toml ``[format]`` for sources): n digits
before the point with leading zeros, m after it; a value that does not fit prints as the largest
that does (all nines); ``$`` formats print two's-complement hexadecimal behind a ``$``. Whether a
non-negative number carries a space where a negative one has its ``-`` is the profile fact
``format.sign_space``.
"""

from __future__ import annotations

import math


def fixed(value: float, digits: int, decimals: int, sign_space: bool, *, zeros: bool = True) -> str:
    """``value`` as ``{F digits.decimals}`` (leading zeros unless ``zeros`` is False)."""
    neg = value < 0 and round(abs(value), decimals) != 0
    mag = abs(value)
    top = 10.0**digits - 10.0**-decimals if decimals else 10.0**digits - 1
    mag = min(mag, top)  # overflow: the largest value the format holds
    body = f"{mag:.{decimals}f}"
    whole, _, frac = body.partition(".")
    if zeros:
        whole = whole.zfill(digits)
    elif digits == 0 and whole == "0" and decimals:
        whole = ""
    text = whole + ("." + frac if decimals else "")
    return ("-" if neg else (" " if sign_space else "")) + text


def hexadecimal(value: float, digits: int, decimals: int) -> str:
    """``value`` as ``{$ digits.decimals}``: two's complement of the 32.16 number."""
    raw = math.floor(value * 65536.0 + 0.5) & 0xFFFFFFFFFFFF
    whole = (raw >> 16) & ((1 << (4 * digits)) - 1) if digits else 0
    text = f"${whole:0{max(digits, 1)}X}"
    if decimals:
        frac = raw & 0xFFFF
        text += "." + f"{frac:04X}"[:decimals]
    return text


def plain(value: float, decimals: int, sign_space: bool) -> str:
    """A number printed by ``MG`` without a format: no leading zeros, ``decimals`` places."""
    neg = value < 0 and round(abs(value), decimals) != 0
    return ("-" if neg else (" " if sign_space else "")) + f"{abs(value):.{decimals}f}"
