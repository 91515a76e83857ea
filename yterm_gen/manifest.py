"""Checking a manifest where it enters: every key a command uses, with its type and range.

A manifest is ytgen's own output, but it comes back from disk, possibly edited or from another
version: ``ytgen run``, ``upload`` and ``analyze`` check the keys they use before using any, so
that a missing or wrong-typed key is one line naming it, never a traceback or a wrong stop.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

from yterm_gen.errors import InputError


def _number(positive: bool = False, whole: bool = False) -> Callable[[Any], str | None]:
    def check(v: Any) -> str | None:
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            return "a finite number"
        if whole and v != int(v):
            return "a whole number"
        if positive and v <= 0:
            return "a number > 0"
        return None
    return check


def _text(v: Any) -> str | None:
    return None if isinstance(v, str) and v else "non-empty text"


def _numbers(n: int | None = None, whole: bool = False) -> Callable[[Any], str | None]:
    def check(v: Any) -> str | None:
        want = f"a list of {n} numbers" if n else "a list of numbers"
        if not isinstance(v, list) or (n is not None and len(v) != n):
            return want
        if not all(_number(whole=whole)(x) is None for x in v):
            return want + (" (whole)" if whole else "")
        return None
    return check


def _axes(v: Any) -> str | None:
    ok = isinstance(v, list) and len(v) == 6 and all(isinstance(a, str) and len(a) == 1 and a.isalpha() for a in v)
    return None if ok else "six axis letters"


def _list(v: Any) -> str | None:
    return None if isinstance(v, list) else "a list"


def _table(v: Any) -> str | None:
    return None if isinstance(v, dict) else "a table"


COMMON = {
    "name": _text, "program.file": _text, "program.sha256": _text,
    "platform.card_axes": _axes, "card_profile.sample_period_s": _number(positive=True),
}
PARK = {
    "park.park": _numbers(6, whole=True), "park.zone_top": _numbers(6, whole=True),
    "park.tolerance_counts": _number(positive=True, whole=True), "park.home_key": _number(whole=True),
    "park.flag": _text, "park.watchdog_s": _number(positive=True), "park.heartbeat": _number(positive=True, whole=True),
    "park.stop_s": _number(positive=True), "park.landing_s": _number(positive=True),
    "start_label": _text, "end_message": _text,
}
MOTION = {
    "contour.end_sample": _number(whole=True), "moves.lead.time_s": _number(), "logging": _table,
    "contour.segment_start_samples": _numbers(whole=True), "contour.boundary_counts": _list,
}
ANALYSIS = {
    "platform.sha256": _text, "platform.file": _text, "logging.columns": _list,
    "contour.segment_start_samples": _numbers(whole=True), "contour.end_sample": _number(whole=True),
    "contour.boundary_counts": _list, "sync.toggles": _list, "sync.latency_samples": _number(whole=True),
    "card_profile.time_ticks_per_sample": _number(positive=True),
}


def check_manifest(doc: Any, path: Path, use: str) -> None:
    """Raise InputError naming the first key ``use`` needs that is missing or of the wrong kind.

    Parameters
    ----------
    doc : Any
        The parsed manifest.
    path : Path
        Its file, for the message.
    use : str
        ``run`` (a motion or the homing program on the card), ``upload`` or ``analysis``.
    """
    if not isinstance(doc, dict) or doc.get("schema") != "ytgen-manifest/1":
        schema = doc.get("schema") if isinstance(doc, dict) else None
        raise InputError(f"{path}: not a ytgen manifest (schema {schema!r}, expected 'ytgen-manifest/1')")
    spec = dict(COMMON)
    if use in ("run", "upload"):
        spec.update(PARK)
        if doc.get("kind", "motion") == "motion":
            spec.update(MOTION)
        else:
            spec["expected_s"] = _number(positive=True)
    if use == "analysis":
        spec.update(ANALYSIS)
    for key, check in spec.items():
        node: Any = doc
        for part in key.split("."):
            if not isinstance(node, dict) or part not in node:
                raise InputError(f"{path}: missing key '{key}'"
                                 + ("; compiled by an older ytgen? recompile" if key.startswith("park") else ""))
            node = node[part]
        problem = check(node)
        if problem:
            raise InputError(f"{path}: key '{key}' must be {problem}, got {node!r}"[:300])


def manifest_json(manifest: dict[str, Any]) -> str:
    """A manifest as its file holds it: compact JSON with sorted keys and a final newline.

    Long numeric series (the cueing reference, kept as arrays while compiling) are written
    straight to text, row by row, as ``json`` would write the same numbers as lists: a long
    motion's manifest never exists as millions of Python floats at once.
    """
    import json

    import numpy as np

    arrays: list[Any] = []

    def placeholder(value: Any) -> Any:
        if isinstance(value, np.ndarray):
            arrays.append(value)
            return f"\x00array{len(arrays) - 1}\x00"
        raise TypeError(f"{type(value).__name__} is not JSON serialisable")

    text = json.dumps(manifest, sort_keys=True, separators=(",", ":"), default=placeholder)

    for i, arr in enumerate(arrays):
        if not np.isfinite(arr).all() or arr.ndim > 2:
            body = json.dumps(arr.tolist(), separators=(",", ":"))[1:-1]
        elif arr.ndim == 1:
            body = ",".join(map(repr, arr.tolist()))  # as json writes a float: its repr
        else:
            row = "[" + ",".join(["%r"] * arr.shape[1]) + "]"
            body = ",".join(row % tuple(r) for r in arr.tolist())
        text = text.replace(f'"\\u0000array{i}\\u0000"', "[" + body + "]", 1)
    return text + "\n"
