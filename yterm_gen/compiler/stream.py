"""Streamed contour data: the lines the host feeds, and whether the serial line carries them in time.

A streamed program keeps only the resident part on the card (setup, protections, home check,
logging, fault handlers, the watchdog); the contour records stay on the host, in
``<name>.contour.csv`` (the arrays strategy's format: DT exponent, sync state, one increment
column per leg), and ``ytgen run`` sends them while the program waits in contour mode. Each
record is one command line (:func:`feed_line`):

    [DT n;]CD a,b,c,d,e,f;YFT=<ticks>[;SB s|;CB s]

``YFT`` is the contour time the card then holds data for, in ``TIME`` ticks from the contour's
start (the first line also sets ``YC0=TIME;YFS=1``, the start and "feeding"). The card's watchdog
thread compares it with the contour's elapsed time: a feed that falls behind is a fault, stopped
by the card itself, whatever the host does. A sync toggle planned for segment ``i`` rides on
record ``i + 1``: that line is taken when segment ``i`` starts, as ``WC`` returns in an inline
program.

**Timing.** With a buffer of ``contour.buffer_segments`` records (1 on this generation), record
``k + 1`` can be taken only once record ``k`` has left the buffer (segment ``k`` started), and
must be there before segment ``k`` ends. What a card does with a record sent while its buffer is
full (``behaviour.contour_full``) sets the host's window: ``wait`` (it holds the reply until a
slot frees) lets the host send as soon as the previous record is taken, so the line's bytes can
travel during segment ``k - 1`` as well; ``refuse`` (it answers ``?``) makes the host wait for
the slot and resend. :func:`plan_feed` checks every record against the window the profile's
fact gives, with the line used at most ``serial.utilisation_max``. The serial line is full
duplex: the feed goes host to card, the log and the acknowledgements card to host, each direction
within the cap.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from yterm_gen.card import CardProfile
from yterm_gen.dmc.parse import split_top

#: Characters a host adds at most to a feed line for the heartbeat (``;YHB=nnn``).
HEARTBEAT_CHARS = 8


def feed_line(k: int, exponent: int, previous_exponent: int | None, args: str, covered_ticks: int,
              sync: tuple[int, int] | None) -> str:
    """Record ``k`` as the host sends it (without the carriage return).

    Parameters
    ----------
    k : int
        Record index (0 is the first: it also marks the contour's start).
    exponent, previous_exponent : int
        DT of this record and of the one before (``DT`` is sent when it changes).
    args : str
        The ``CD`` arguments: each leg's increment at its card axis.
    covered_ticks : int
        Contour time to the end of this record [TIME ticks].
    sync : (bit, state) or None
        A sync toggle to take with this line.
    """
    parts = []
    if exponent != previous_exponent:
        parts.append(f"DT {exponent}")
    parts.append("CD " + args)
    if k == 0:
        parts.append("YC0=TIME;YFS=1")
    parts.append(f"YFT={covered_ticks}")
    if sync is not None:
        parts.append(("SB " if sync[1] else "CB ") + str(sync[0]))
    return ";".join(parts)


@dataclass(frozen=True)
class FeedPlan:
    """The streamed contour's use of the serial line (recorded in the manifest and the budget)."""

    lines: list[str]
    chars_per_s: float
    acks_per_s: float
    worst_window_use: float
    worst_record: int
    window: str
    shortest_dt: int

    def as_dict(self) -> dict[str, object]:
        return {"records": len(self.lines), "chars_per_s": round(self.chars_per_s, 1),
                "ack_chars_per_s": round(self.acks_per_s, 1), "worst_window_use": round(self.worst_window_use, 4),
                "worst_record": self.worst_record, "window": self.window, "shortest_dt": self.shortest_dt,
                "longest_line": max(len(x) for x in self.lines)}


def feed_lines(exponents: NDArray[np.int64], args: list[str], toggles: dict[int, int], bit_sync: int,
               ticks_per_sample: float) -> list[str]:
    """Every record's line, in order (``args``: each record's ``CD`` arguments)."""
    ends = np.cumsum(1 << exponents.astype(np.int64))
    out = []
    prev = None
    for k in range(exponents.size):
        sync = (bit_sync, toggles[k - 1]) if k - 1 in toggles else None
        out.append(feed_line(k, int(exponents[k]), prev, args[k],
                             round(float(ends[k]) * ticks_per_sample), sync))
        prev = int(exponents[k])
    return out


def window_samples(exponents: NDArray[np.int64], profile: CardProfile) -> NDArray[np.int64]:
    """Servo samples the host has to deliver each record in (record 0: none needed)."""
    dur = (1 << exponents.astype(np.int64)).astype(np.int64)
    win = np.zeros(exponents.size, dtype=np.int64)
    # Record k+1 goes in while segment k plays; with a waiting card its bytes may also travel
    # while segment k-1 plays.
    win[1:] = dur[:-1]
    if profile["behaviour.contour_full"] == "wait":
        win[2:] += dur[:-2]
    return win


def plan_feed(exponents: NDArray[np.int64], args: list[str], toggles: dict[int, int], bit_sync: int,
              profile: CardProfile, duration_s: float, reply_line_chars: int = 0) -> FeedPlan:
    """The feed lines and their worst use of the window each must travel in.

    ``reply_line_chars`` is the longest line the card sends the host unasked (a streamed log
    line): an acknowledgement can wait behind one, and the host sends a record only once the
    previous one is acknowledged.
    """
    sp = profile["servo.sample_period"]
    lines = feed_lines(exponents, args, toggles, bit_sync, profile["timing.time_ticks_per_sample"])
    chars = np.array([len(x) + 1 + HEARTBEAT_CHARS for x in lines], dtype=float)
    win_s = window_samples(exponents, profile) * sp
    # The previous record's acknowledgement (one ':' per statement) travels back first.
    acks = np.array([len(split_top(x, ";")) for x in lines], dtype=float)
    need = (chars + np.concatenate([[0.0], acks[:-1]]) + reply_line_chars) / profile.chars_per_second
    use = np.zeros_like(need)
    use[1:] = need[1:] / win_s[1:]
    worst = int(np.argmax(use)) if use.size else 0
    return FeedPlan(lines, float(chars.sum() / duration_s), float(acks.sum() / duration_s), float(use.max(initial=0.0)),
                    worst, str(profile["behaviour.contour_full"]), int(exponents.min()))


def stream_dt_min(profile: CardProfile, line_chars: int, reply_line_chars: int = 0) -> int:
    """Shortest DT whose window carries a line of ``line_chars`` (after a reply that waited
    behind a line of ``reply_line_chars``) within the utilisation cap."""
    sp = profile["servo.sample_period"]
    need = ((line_chars + 1 + HEARTBEAT_CHARS + 4 + reply_line_chars) / profile.chars_per_second
            / profile["serial.utilisation_max"])
    per_window = 2 if profile["behaviour.contour_full"] == "wait" else 1
    exp = math.ceil(math.log2(max(need / (per_window * sp), 1.0)))
    return max(int(profile["contour.dt_min"]), min(exp, int(profile["contour.dt_max"])))
