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


#: The cueing reference's series, in the columns of its side file (``<name>.reference.npy``).
REFERENCE_SERIES = (("time_s", 1), ("vehicle_head_specific_force", 3), ("vehicle_head_angular_rate", 3),
                    ("s_ref", 6), ("s_sim", 6))


def split_reference(manifest: dict[str, Any], name: str) -> tuple[str, bytes] | None:
    """Move the cueing reference's series out of a manifest into a binary side file.

    The series (for a 10-minute drive, 9 of the manifest's 9.4 MB as JSON) become one ``.npy``
    array of float64, one row per cueing sample and the columns of :data:`REFERENCE_SERIES`; the
    manifest keeps the file's name, its sha256, its shape and the column layout. ``.npy`` is
    numpy's own format (``numpy.load``), written without a timestamp, so the same input gives
    the same bytes.

    Parameters
    ----------
    manifest : dict
        A compiled manifest whose ``cueing.reference`` holds the series (changed in place).
    name : str
        The program's name.

    Returns
    -------
    side : (str, bytes) or None
        The side file's name and content; None without a cueing reference.
    """
    import hashlib
    import io

    import numpy as np

    ref = (manifest.get("cueing") or {}).get("reference")
    if not ref or "file" in ref:
        return None
    cols = [np.asarray(ref.pop(key), dtype=np.float64).reshape(-1, width) for key, width in REFERENCE_SERIES]
    table = np.ascontiguousarray(np.hstack(cols))
    buf = io.BytesIO()
    np.save(buf, table, allow_pickle=False)
    data = buf.getvalue()
    file = f"{name}.reference.npy"
    ref.update({"file": file, "sha256": hashlib.sha256(data).hexdigest(), "rows": int(table.shape[0]),
                "columns": [[key, width] for key, width in REFERENCE_SERIES]})  # in file order
    return file, data


def side_files(manifest: dict[str, Any], folder: Path, path: Path,
               files: dict[str, bytes] | None = None) -> dict[str, bytes]:
    """The side files a manifest names (the cueing reference), read from ``folder`` (or taken
    from ``files``, a compilation's outputs by name) and checked against their sha256; what
    ``ytgen run`` keeps beside the manifest in a run folder.

    Raises InputError naming the file when one is missing or differs.
    """
    import hashlib

    out: dict[str, bytes] = {}
    ref = (manifest.get("cueing") or {}).get("reference")
    if isinstance(ref, dict) and "file" in ref:
        if not isinstance(ref["file"], str) or not isinstance(ref.get("sha256"), str):
            raise InputError(f"{path}: key 'cueing.reference' must name its file and sha256")
        side = folder / Path(ref["file"]).name
        try:
            data = files[side.name] if files is not None and side.name in files else side.read_bytes()
        except OSError:
            raise InputError(f"{side}: the manifest's cueing reference file is missing (it is written "
                             "beside the manifest; copy both)") from None
        if hashlib.sha256(data).hexdigest() != ref["sha256"]:
            raise InputError(f"{side}: does not match its manifest (sha256 differs); recompile")
        out[side.name] = data
    return out


def reference_series(manifest: dict[str, Any], folder: Path, path: Path) -> dict[str, Any] | None:
    """The cueing reference's series by name (``time_s`` (n,), ``s_ref`` (n, 6), ...), from the
    side file in ``folder`` or, in a manifest written before the side file, from the manifest
    itself; None without a cueing reference."""
    import io

    import numpy as np

    ref = (manifest.get("cueing") or {}).get("reference")
    if not ref:
        return None
    if "file" not in ref:
        return {key: np.asarray(ref[key], dtype=np.float64) for key, _ in REFERENCE_SERIES if key in ref}
    data = side_files(manifest, folder, path)[Path(ref["file"]).name]
    try:
        table = np.load(io.BytesIO(data), allow_pickle=False)
    except ValueError as exc:
        raise InputError(f"{folder / Path(ref['file']).name}: not a numpy array file ({exc})") from None
    layout = ref.get("columns")
    if (not isinstance(layout, list) or not all(isinstance(c, list) and len(c) == 2 and isinstance(c[0], str)
                                                and isinstance(c[1], int) and c[1] > 0 for c in layout)):
        raise InputError(f"{path}: key 'cueing.reference.columns' must be a list of [name, width]")
    width_of = dict(REFERENCE_SERIES)
    missing = [k for k in ("time_s", "s_ref", "s_sim") if width_of[k] != dict(map(tuple, layout)).get(k)]
    if missing:
        raise InputError(f"{path}: key 'cueing.reference.columns' lacks {', '.join(missing)} (or their widths)")
    total = sum(w for _, w in layout)
    if table.ndim != 2 or table.shape != (ref.get("rows"), total):
        raise InputError(f"{folder / Path(ref['file']).name}: shape {table.shape}, expected "
                         f"({ref.get('rows')}, {total})")
    out: dict[str, Any] = {}
    col = 0
    for key, width in layout:
        part = table[:, col:col + width]
        out[key] = part[:, 0].copy() if width == 1 else part.copy()
        col += width
    return out
