"""Running a compiled program on the card and collecting what it logs.

The card must hold exactly the manifest's program (the file's hash matches the manifest and the
card's listing matches the file). Then ``XQ #RUN`` starts it. Every streamed line is kept with a
host timestamp. The run ends on ``YTGEN DONE``, on a fault message, or at a deadline. Ctrl-C or
any error stops motion under control with the servos on (``ST``), and the record says what the card
reports afterwards. After the run, the
logging arrays (if the program logged to arrays) are uploaded with ``QU``.
"""

from __future__ import annotations

import hashlib
import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from yterm_gen.errors import InputError, YtgenError
from yterm_gen.link.client import CardClient, CardLinkError
from yterm_gen.link.upload import program_lines, verify

FAULT_MESSAGES = ("YTGEN POSERR", "YTGEN LIMIT", "YTGEN CMDERR", "YTGEN NOT AT NEUTRAL", "YTGEN NO CONTOUR DATA")


class RunError(YtgenError):
    """The run did not complete (fault, timeout, interruption); the card was stopped."""


@dataclass
class LogCapture:
    """Assembles unsolicited bytes into lines stamped with the host clock."""

    lines: list[tuple[float, str]] = field(default_factory=list)
    _buf: bytearray = field(default_factory=bytearray)
    t0: float = field(default_factory=time.monotonic)

    def feed(self, data: bytes) -> None:
        """Bytes from the card (MSB already stripped)."""
        for b in data:
            if b == 10:
                self.lines.append((time.monotonic() - self.t0, self._buf.decode("ascii", "replace").rstrip("\r")))
                self._buf.clear()
            else:
                self._buf.append(b)

    def text(self) -> str:
        """``card.log``: host time [s] TAB line."""
        return "".join(f"{t:.4f}\t{line}\n" for t, line in self.lines)


def load_manifest(path: Path) -> tuple[dict[str, Any], Path, str]:
    """Read a manifest and check that its program file is the one it describes.

    Parameters
    ----------
    path : Path
        ``<name>.manifest.json``.

    Returns
    -------
    manifest : dict
        The manifest.
    program : Path
        The program file beside it.
    text : str
        The program text.
    """
    try:
        manifest = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise InputError(f"{path}: not a readable manifest ({exc})") from None
    if manifest.get("schema") != "ytgen-manifest/1":
        raise InputError(f"{path}: not a ytgen manifest (schema {manifest.get('schema')!r})")
    program = path.parent / manifest["program"]["file"]
    try:
        data = program.read_bytes()
    except OSError:
        raise InputError(f"{program}: the manifest's program file is missing") from None
    if hashlib.sha256(data).hexdigest() != manifest["program"]["sha256"]:
        raise InputError(f"{program}: does not match its manifest (sha256 differs); recompile")
    return manifest, program, data.decode("ascii")


def emergency_stop(client: CardClient, axes: str) -> list[str]:
    """Stop motion under control and leave the servos on; report what the card says afterwards.

    ``ST`` decelerates every axis at its DC and ends contour mode; the motors stay on and hold, since
    the ball screws back-drive and a motor turned off lets its leg sink under the platform. The
    report says what the card reports after the stop (motion flags, motors that are off), not
    what was attempted. ``axes`` are the legs' card axes (the manifest's).
    """
    said = []
    try:
        client.send("ST")
        said.append("ST: ok")
    except YtgenError as exc:
        said.append(f"ST: {exc}")
        return said
    try:
        moving = 1.0
        for _ in range(50):
            moving = client.query_number("MG " + "|".join(f"_BG{a}" for a in axes))
            if moving == 0:
                break
            client.poll(0.05)
        said.append("stopped" if moving == 0 else "still moving after 2.5 s")
        off = [a for a in axes if client.query_number(f"MG _MO{a}") != 0]
        said.append(f"motors off: {''.join(off)}" if off else "servo on, holding")
    except YtgenError as exc:
        said.append(f"state after the stop unknown: {exc}")
    return said


def expected_duration(manifest: dict[str, Any]) -> float:
    """Contour time plus the lead-in and the return [s]."""
    contour = manifest["contour"]["end_sample"] * manifest["card_profile"]["sample_period_s"]
    return float(contour + 2.0 * manifest["moves"]["lead"]["time_s"])


def run_program(client: CardClient, manifest_path: Path, *, confirm: Callable[[], bool],
                progress: Callable[[float, float], None] | None = None, timeout_s: float | None = None,
                clock: Callable[[], float] = time.monotonic) -> dict[str, Any]:
    """Verify, start, watch and collect one run.

    Parameters
    ----------
    client : CardClient
        Open link.
    manifest_path : Path
        The compiled program's manifest.
    confirm : callable
        Asked once before anything moves; False cancels.
    progress : callable, optional
        Called with (elapsed, expected) seconds while the run goes on.
    timeout_s : float, optional
        Deadline; twice the expected duration plus 30 s by default.
    clock : callable
        Time source for the deadline.

    Returns
    -------
    result : dict
        ``card.log`` text, arrays CSV text (or None), the manifest and the run record.
    """
    manifest, _, text = load_manifest(manifest_path)
    lines = program_lines(text)
    verify(client, lines)
    data = manifest["contour"].get("data", {})
    if data.get("strategy") == "arrays":
        from yterm_gen.link.upload import read_contour_data, verify_arrays

        data_path = manifest_path.parent / data["file"]
        if hashlib.sha256(data_path.read_bytes()).hexdigest() != data["sha256"]:
            raise InputError(f"{data_path}: does not match its manifest (sha256 differs)")
        verify_arrays(client, *read_contour_data(data_path))
    if not confirm():
        raise RunError("cancelled before start; nothing moved")
    capture = LogCapture()
    axes = "".join(manifest["platform"]["card_axes"])
    client.on_unsolicited = capture.feed
    expected = expected_duration(manifest)
    deadline = clock() + (timeout_s if timeout_s is not None else 2.0 * expected + 30.0)
    record: dict[str, Any] = {"schema": "ytgen-run/1", "manifest": manifest_path.name,
                              "program_sha256": manifest["program"]["sha256"], "expected_s": expected,
                              "started_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), "errors": []}
    t_start = clock()
    status = "running"
    try:
        client.send("XQ #RUN")
        while True:
            client.poll(0.02)
            joined = "\n".join(line for _, line in capture.lines[-5:])
            if "YTGEN DONE" in joined:
                status = "done"
                break
            fault = next((m for m in FAULT_MESSAGES if m in joined), None)
            if fault:
                status = f"fault: {fault}"
                record["errors"].append(fault)
                record["stop"] = emergency_stop(client, axes)
                break
            if clock() > deadline:
                status = "timeout"
                record["stop"] = emergency_stop(client, axes)
                break
            if progress is not None:
                progress(clock() - t_start, expected)
    except KeyboardInterrupt:
        record["stop"] = emergency_stop(client, axes)
        status = "interrupted"
    except (CardLinkError, YtgenError) as exc:
        record["errors"].append(str(exc))
        record["stop"] = emergency_stop(client, axes)
        status = "link error"
    finally:
        client.on_unsolicited = None
    record["duration_s"] = clock() - t_start
    record["status"] = status
    record["log_lines"] = len(capture.lines)
    arrays_csv = None
    log = manifest["logging"]
    if status == "done" and log["strategy"] in ("arrays", "record") and log["arrays"]:
        arrays_csv = _collect_arrays(client, log)
    return {"card.log": capture.text(), "arrays.csv": arrays_csv, "manifest": manifest, "run": record,
            "status": status}


def _collect_arrays(client: CardClient, log: dict[str, Any]) -> str:
    cols = []
    for name in log["arrays"]:
        values = client.query(f"QU {name}[],0,{log['samples'] - 1},1")
        cols.append([float(v) for v in values.split(",")])
    headers = ["time (card ticks)" if c == "time" else f"{c} (counts)" for c in log["columns"]]
    if log["strategy"] == "record":
        # The recorder samples every 2^n servo periods from RC on: its sample index is the clock.
        headers = ["sample (1)", *headers]
        cols = [[float(k) for k in range(len(cols[0]))], *cols]
    rows = zip(*cols, strict=True)
    return ",".join(headers) + "\n" + "".join(",".join(f"{v:g}" for v in r) + "\n" for r in rows)
