"""Program download (``DL``) with verification by listing (``LS``). Upload cannot cause motion.

The design (docs/safety.md): the motors are off for the whole download (the platform rests on
its park, where a leg goes anyway when its motor is off), and no ytgen program contains ``SH``,
so that no line of a download that broke, run as an immediate command, can start motion: with
the motors off the card refuses every move. The download is also watched: in download mode the
card sends nothing until the closing backslash, so any byte it sends before then means that it
is executing lines instead of storing them, and the download stops there. The listing then
verifies every line.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from yterm_gen.link.client import CardClient, CardLinkError


def program_lines(text: str) -> list[str]:
    """The lines of a program file as the card stores them (CR, LF or CR LF ends; no blanks)."""
    return [ln for ln in text.replace("\r\n", "\r").replace("\n", "\r").split("\r") if ln.strip()]


def close_download(client: CardClient) -> None:
    """Close any half-finished download and turn echo off."""
    client.write(b"\\\r")
    client.drain()  # the backslash answers '?' (or ':' mid-download); wait until the line is quiet
    client.send("EO0")


def halt_threads(client: CardClient, threads: int) -> None:
    """Halt every thread and stop all motion."""
    client.send(";".join(f"HX{n}" for n in range(threads)))
    client.send("ST")


def halt(client: CardClient, threads: int) -> None:
    """Close any half-finished download, echo off, halt every thread and stop all motion."""
    close_download(client)
    halt_threads(client, threads)


def away_from_park(client: CardClient, axes: str, park: dict[str, Any]) -> tuple[list[int], list[str]]:
    """Every leg's register, and ``"<axis> <counts from park>"`` for each leg off its park."""
    pos = [int(client.query_number(f"MG _TP{a}")) for a in axes]
    away = [f"{a} {p - q:+d}" for a, p, q in zip(axes, pos, park["park"], strict=True)
            if abs(p - q) > park["tolerance_counts"]]
    return pos, away


def motors_off_for_download(client: CardClient, axes: str, park: dict[str, Any] | None) -> str:
    """Make sure every motor is off before a download; return what was done.

    Motors that are on are turned off only if every leg reads its park (the platform rests on
    its stops, so nothing sinks); otherwise the upload is refused before anything is sent.
    """
    on = [a for a in axes if client.query_number(f"MG _MO{a}") == 0]
    if not on:
        return "motors already off"
    if park is None:
        raise CardLinkError(f"motors {''.join(on)} are on and this program has no manifest to say where the park "
                            "is; park the platform (its motors off on the stops) before uploading; nothing was sent")
    _, away = away_from_park(client, axes, park)
    if away:
        raise CardLinkError("motors " + "".join(on) + " are on and the platform is not on its park (counts from it: "
                            + ", ".join(away) + "); a download needs the motors off, which would drop it; stop "
                            "and park it first (docs/safety.md); nothing was sent")
    client.send(f"ST {axes}")
    client.send(f"MO {axes}")
    return f"motors {''.join(on)} turned off on the park"


def download(client: CardClient, lines: list[str], *, pause_s: float = 0.0,
             progress: Callable[[int, int], None] | None = None) -> None:
    """Send ``DL``, the lines, and the terminating backslash; expect one ``:``.

    Parameters
    ----------
    client : CardClient
        Open link.
    lines : list of str
        Program lines.
    pause_s : float
        Pause after each line (a card without working handshake needs about 10 ms).
    progress : callable, optional
        Called with (lines sent, total).
    """
    if any("\\" in ln for ln in lines):
        raise CardLinkError("the program contains a backslash, which would end the download early")
    client.write(b"DL\r")
    # In download mode the card answers nothing until the closing backslash: silence confirms it.
    answer = client.drain(quiet_reads=3, max_reads=50)
    if answer:
        raise DownloadBroken(f"the card answered DL with {answer[:20]!r}: it is not downloading; nothing else "
                             "was sent")
    for i, line in enumerate(lines, start=1):
        client.write(line.encode("ascii") + b"\r")
        if pause_s:
            time.sleep(pause_s)
        stray = client.stray()
        if stray:
            raise DownloadBroken(f"the card answered during the download, at line {i} ({stray[:20]!r}): it left "
                                 "download mode and ran the lines since as commands, with the motors off; the "
                                 "download was stopped there")
        if progress is not None:
            progress(i, len(lines))
    client.write(b"\\")
    try:
        client._reply("DL", 1)
    except Exception as exc:
        code, text = client.tell_code()
        raise CardLinkError(f"the card refused the download: TC1 {code} {text}") from exc


class DownloadBroken(CardLinkError):
    """The card showed that it was not storing the lines sent."""


def listing(client: CardClient, expected_chars: int = 0) -> list[str]:
    """The program the card holds, from ``LS`` (``N line`` per line).

    The reply's deadline grows with the program (its time on the line, plus the client's
    timeout), so that a long listing is not cut short and a stalled one still ends.
    """
    out = []
    for row in client.send("LS", reply_chars=expected_chars):
        number, _, text = row.partition(" ")
        if not number.isdigit():
            raise CardLinkError(f"unexpected LS line {row!r}")
        out.append(text)
    return out


def verify(client: CardClient, lines: list[str]) -> None:
    """Compare the card's listing with what was sent; raise on the first difference."""
    held = listing(client, sum(len(ln) + 8 for ln in lines))
    for i, (sent, got) in enumerate(zip(lines, held, strict=False), start=1):
        if sent.strip() != got.strip():
            raise CardLinkError(f"verification failed at line {i}: the program file has {sent!r}, the card holds "
                                f"{got!r}")
    if len(held) != len(lines):
        raise CardLinkError(f"verification failed: the program file has {len(lines)} lines, the card holds {len(held)}")


def upload(client: CardClient, text: str, *, threads: int = 4, pause_s: float = 0.0,
           progress: Callable[[int, int], None] | None = None, axes: str = "ABCDEF",
           park: dict[str, Any] | None = None) -> int:
    """Motors off, halt, download and verify a program; return the number of lines.

    On any failure the half-finished download is closed, and if the program sets the homed flag
    (the homing program) the flag is cleared: a broken download may have run any of its lines.

    Parameters
    ----------
    client : CardClient
        Open link.
    text : str
        Program text.
    threads : int
        Threads to halt (the card profile's count).
    pause_s : float
        Pause after each line [s].
    progress : callable, optional
        Called with (lines sent, total).
    axes : str
        The legs' card axes, whose motors must be off.
    park : dict, optional
        The manifest's park (counts and tolerance): motors on at the park are turned off.

    Returns
    -------
    lines : int
        Lines downloaded and verified.
    """
    lines = program_lines(text)
    close_download(client)
    motors_off_for_download(client, axes, park)
    halt_threads(client, threads)
    try:
        download(client, lines, pause_s=pause_s, progress=progress)
        verify(client, lines)
    except CardLinkError:
        _after_failure(client, threads, lines)
        raise
    return len(lines)


def _after_failure(client: CardClient, threads: int, lines: list[str]) -> None:
    """Close the download, halt what a broken download may have started, clear a homed flag it may have set."""
    try:
        client.write(b"\\\r")
        client.drain()
        client.send(";".join(f"HX{n}" for n in range(threads)))
        if any("YHOMED=" in ln.replace(" ", "") for ln in lines):
            client.send("YHOMED=0")
    except CardLinkError:
        pass


def read_contour_data(path: Path) -> tuple[list[str], list[list[int]]]:
    """The arrays data file of a compiled program: names, then one column per array."""
    return parse_contour_data(path.read_text())


def parse_contour_data(text: str) -> tuple[list[str], list[list[int]]]:
    """A contour data file's text (the arrays and streamed strategies): names, then columns."""
    rows = [ln.split(",") for ln in text.splitlines() if ln.strip()]
    names = [h.split("(")[0].strip() for h in rows[0]]  # "QA (counts)": the array's name
    cols = [[int(r[j]) for r in rows[1:]] for j in range(len(names))]
    return names, cols


def download_arrays(client: CardClient, names: list[str], cols: list[list[int]], line_chars: int = 79) -> None:
    """Dimension the arrays, fill them with assignments, and verify them with ``QU``."""
    n = len(cols[0])
    for name in names:
        client.send(f"DM {name}[{n}]")
    for name, col in zip(names, cols, strict=True):
        stmts = [f"{name}[{i}]={v}" for i, v in enumerate(col)]
        line = ""
        for st in stmts:
            if line and len(line) + 1 + len(st) > line_chars:
                client.send(line)
                line = st
            else:
                line = f"{line};{st}" if line else st
        if line:
            client.send(line)
    verify_arrays(client, names, cols)


def verify_arrays(client: CardClient, names: list[str], cols: list[list[int]]) -> None:
    """Compare the card's arrays with the data file; raise on the first difference."""
    for name, col in zip(names, cols, strict=True):
        held = client.upload_array(name, len(col))
        for i, (want, got) in enumerate(zip(col, held, strict=False)):
            if abs(want - got) > 1e-6:
                raise CardLinkError(f"array verification failed at {name}[{i}]: sent {want}, the card holds {got:g}")
        if len(held) != len(col):
            raise CardLinkError(f"array verification failed: {name} holds {len(held)} values, {len(col)} sent")


def companion_data(program: Path) -> Path | None:
    """The contour data file of a program compiled with the arrays strategy, if its manifest says so."""
    import json

    manifest = program.with_name(program.stem + ".manifest.json")
    if not manifest.exists():
        return None
    data = json.loads(manifest.read_text()).get("contour", {}).get("data", {})
    if data.get("strategy") != "arrays":
        return None
    return program.with_name(data["file"])
