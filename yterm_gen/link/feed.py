"""The host's contour feeder for a streamed program (``ytgen compile --data stream``).

The resident program prints ``YTGEN FEED`` once it is in contour mode at the first point; from
then the host sends one record per command line (the lines of
:mod:`yterm_gen.compiler.stream`) and ends with ``YFS=0;YFE=1``.

**Pacing** follows the card, not a clock: a record is sent as soon as the previous one has been
acknowledged. A card that holds its reply while its buffer is full (``behaviour.contour_full =
wait``) acknowledges a record when it takes it, so the host is always exactly one record ahead
of the buffer; a card that refuses (``?``) is asked again, a few milliseconds later, until it
takes the record. Either way a record is never lost or sent twice, and nothing depends on which
answer the card gives.

**Margin.** Record ``k`` must be in the card before segment ``k - 1`` ends. The contour's start
is estimated from the acknowledgements themselves (a record can be taken no earlier than the
segment before it starts, so ``ack_k - start_{k-1}`` bounds the start from above; the smallest
over the last records follows the card's clock without drifting), and each record's margin is
``start_k - arrival_k``, its arrival being when it was sent plus its line time: how long before
the card would have run dry it was there. (Its acknowledgement may come later, behind a log
line the card is printing; the compiler plans for that wait.) A record that arrives after its
deadline means the card starved (it held position, or raised error 42): that is a fault, and
the run takes its controlled stop. The card's own watchdog catches the same from its
side (``YFT``), also when the host is gone.

A live source (a real-time cueing input) drives the feeder the same way: any iterator of
:class:`Record` works; the records' durations are what the margins are measured against.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from yterm_gen.errors import InputError, YtgenError


@dataclass(frozen=True)
class Record:
    """One contour record as the host sends it: its line and its duration [s]."""

    line: str
    duration_s: float


class FeedError(YtgenError):
    """The feed fell behind the card (a record taken after its deadline) or the card would not take it."""


@dataclass
class FeedResult:
    """What the feed measured."""

    records: int = 0
    margins_s: list[float] = field(default_factory=list)
    ack_s: list[float] = field(default_factory=list)
    retries: int = 0
    late: int = 0

    def summary(self) -> dict[str, Any]:
        import numpy as np

        m = np.array(self.margins_s[1:]) if len(self.margins_s) > 1 else np.zeros(0)
        return {"records": self.records, "retries": self.retries, "late": self.late,
                "margin_min_s": float(m.min()) if m.size else None,
                "margin_p01_s": float(np.percentile(m, 1)) if m.size else None,
                "margin_median_s": float(np.median(m)) if m.size else None}

    def csv(self) -> str:
        """``feed.csv``: each record's acknowledgement time (from the first) and margin."""
        t0 = self.ack_s[0] if self.ack_s else 0.0
        rows = "".join(f"{k},{a - t0:.4f},{m:.4f}\n" for k, (a, m) in enumerate(zip(self.ack_s, self.margins_s,
                                                                                       strict=True)))
        return "record (1),ack time (s),margin (s)\n" + rows


def records_from_manifest(manifest: dict[str, Any], folder: Path) -> Iterator[Record]:
    """The records of a streamed program's contour file (checked against the manifest's hash).

    Parameters
    ----------
    manifest : dict
        The program's manifest.
    folder : Path
        Where the manifest (and so the contour file) is.

    Returns
    -------
    records : iterator of Record
        In order.
    """
    import hashlib

    data = manifest["contour"]["data"]
    path = folder / data["file"]
    try:
        raw = path.read_bytes()
    except OSError:
        raise InputError(f"{path}: the streamed program's contour file is missing") from None
    if hashlib.sha256(raw).hexdigest() != data["sha256"]:
        raise InputError(f"{path}: does not match its manifest (sha256 differs); recompile")
    return _records(raw.decode("ascii"), manifest)


def _records(text: str, manifest: dict[str, Any]) -> Iterator[Record]:
    """The records of a contour file, as the compiler planned them (:func:`feed_lines`)."""
    import numpy as np

    from yterm_gen.compiler.stream import feed_lines
    from yterm_gen.link.upload import parse_contour_data

    _, cols = parse_contour_data(text)
    exponents, states, increments = np.asarray(cols[0]), cols[1], cols[2:]
    legs = manifest["platform"]["card_axes"]
    # The card's axis order is alphabetical; CD takes each leg's increment at its axis.
    position = {a: "ABCDEFGH".index(a) for a in legs}
    args = []
    for k in range(exponents.size):
        fields = [""] * (max(position.values()) + 1)
        for leg, axis in enumerate(legs):
            fields[position[axis]] = str(increments[leg][k])
        args.append(",".join(fields))
    # A sync toggle planned at a segment: where the state changes (it starts low).
    toggles = {k: st for k, st in enumerate(states) if st != (states[k - 1] if k else 0)}
    lines = feed_lines(exponents, args, toggles, int(manifest["sync"]["bit_sync"]),
                       float(manifest["card_profile"]["time_ticks_per_sample"]))
    sp = float(manifest["card_profile"]["sample_period_s"])
    return iter([Record(line, (1 << int(e)) * sp) for line, e in zip(lines, exponents, strict=True)])


class Feeder:
    """Send records at the pace the card takes them, measuring each one's margin.

    Parameters
    ----------
    client : CardClient
        The open link (its unsolicited output keeps going to the run's capture).
    heartbeat : str
        The watchdog renewal (``YHB=n``), added to a record's line every ``heartbeat_s``.
    clock : callable
        Host time [s] (the emulated card's clock in virtual-time tests).
    faulted : callable
        True once the card has reported a fault (the feed stops at once).
    progress : callable, optional
        Called with the contour time fed so far [s].
    stall : callable, optional
        Fault injection for tests: called with the record index before it is sent.
    retry_s : float
        Pause before asking a refusing card again.
    wait : callable, optional
        How to pause (``time.sleep`` by default).
    char_time_s : float
        Line time of one character [s] (10 bits at the baud rate).
    """

    def __init__(self, client: Any, heartbeat: str, clock: Callable[[], float], faulted: Callable[[], bool],
                 progress: Callable[[float], None] | None = None, stall: Callable[[int], None] | None = None,
                 heartbeat_s: float = 0.2, retry_s: float = 0.005, wait: Callable[[float], None] | None = None,
                 char_time_s: float = 10.0 / 19200) -> None:
        self.client = client
        self.heartbeat = heartbeat
        self.heartbeat_s = heartbeat_s
        self.clock = clock
        self.faulted = faulted
        self.progress = progress
        self.stall = stall
        self.retry_s = retry_s
        self.wait = wait or time.sleep
        self.char_time_s = char_time_s
        self.result = FeedResult()

    def run(self, records: Iterable[Record]) -> FeedResult:
        """Feed every record, then end the feed (``YFS=0;YFE=1``); raises :class:`FeedError` on a
        late record and stops at once (returning what was fed) when the card reports a fault."""
        from yterm_gen.link.client import CardCommandError

        res = self.result
        starts = 0.0          # contour time at the start of the current record [s]
        prev_duration = 0.0
        anchors: deque[float] = deque(maxlen=64)
        beat = -1e9
        for k, rec in enumerate(records):
            if self.faulted():
                return res
            if self.stall is not None:
                self.stall(k)
            line = rec.line
            if self.clock() - beat >= self.heartbeat_s:
                line += ";" + self.heartbeat
                beat = self.clock()
            # The first record has no deadline yet: it starts the contour when taken.
            give_up = (min(anchors) + starts if k else self.clock()) + 2.0
            while True:
                arrival = self.clock() + (len(line) + 1) * self.char_time_s
                try:
                    self.client.send(line)
                    break
                except CardCommandError:
                    # A card that refuses a record while its buffer is full: ask again shortly.
                    res.retries += 1
                    if self.faulted():
                        return res
                    self.wait(self.retry_s)
                    if self.clock() > give_up:
                        raise FeedError(f"the card has not taken record {k} for 2 s past its deadline") from None
            ack = self.clock()
            # Record k can be taken no earlier than record k-1 started playing.
            if k == 0:
                anchors.append(ack)
            else:
                anchors.append(ack - (starts - prev_duration))
            t0 = min(anchors)
            margin = (t0 + starts) - arrival if k else prev_duration
            res.records += 1
            res.ack_s.append(ack)
            res.margins_s.append(margin)
            if k and margin < 0.0:
                res.late += 1
                raise FeedError(f"record {k} was taken {-margin * 1000:.1f} ms after the card ran out of contour data "
                                "(it held position or stopped): the feed fell behind")
            starts += rec.duration_s
            prev_duration = rec.duration_s
            if self.progress is not None:
                self.progress(starts)
        if not self.faulted():
            self.client.send("YFS=0;YFE=1;" + self.heartbeat)
        return res


def check_records(records: Iterable[Record], profile: Any) -> list[tuple[int, str]]:
    """What is wrong with a streamed contour's records (``ytgen check``): each line must parse
    as card commands, keep within the card's line length, use a DT in range and increments
    within the ``CD`` range, and cover ever more contour time. Returns (record, problem) pairs."""
    from yterm_gen.dmc.parse import ParseError, parse_statement, split_top

    problems: list[tuple[int, str]] = []
    covered = -1
    for k, rec in enumerate(records):
        if len(rec.line) > profile["program.line_chars"]:
            problems.append((k, f"{len(rec.line)} characters; the card takes {profile['program.line_chars']}"))
        for part in split_top(rec.line, ";"):
            try:
                stmt = parse_statement(part, 0)
            except ParseError as exc:
                problems.append((k, f"{part!r} does not parse ({exc})"))
                continue
            if stmt.name == "DT":
                exp = int(stmt.args)
                if not profile["contour.dt_min"] <= exp <= profile["contour.dt_max"]:
                    problems.append((k, (f"DT {exp} outside {profile.describe('contour.dt_min')}.."
                                         f"{profile['contour.dt_max']}")))
            elif stmt.name == "CD":
                values = [int(v) for v in stmt.args.split(",") if v.strip()]
                if any(abs(v) > profile["contour.increment_max"] for v in values):
                    problems.append((k, f"CD increment beyond {profile.describe('contour.increment_max')}"))
            elif part.startswith("YFT="):
                value = int(part[4:])
                if value <= covered:
                    problems.append((k, f"YFT {value} does not advance (previous {covered})"))
                covered = value
    return problems
