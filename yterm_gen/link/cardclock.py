"""The card's clock as the host sees it: ``TIME`` read over the link, tied to the host's clock.

The card's margins (the watchdog's, a streamed contour's feed check) run on the card's clock, which
need not be the host's: an emulator at ``--speed 10`` runs ten card seconds per host second, a real
card a little off the host's crystal. Each reading of ``MG TIME``
is placed at the middle of its round trip; the rate is the slope between the latest reading and
the newest one at least :attr:`CardClock.MIN_BASELINE_S` host seconds older (a 2 ms round trip over
half a second is 0.4 %; between readings the error grows with that). Until two readings that far
apart exist, the card is taken to run at the host's rate. The rate is measured again and again,
not once: an emulator on a busy host falls behind its ``--speed`` (it drops card time rather than
stop serving the line; measured at --speed 10 on this two-core machine: 8.1 to 9.0 card seconds
per host second from one 0.2 s to the next). ``ytgen run`` paces its heartbeats in card seconds
with it (the card's watchdog counts card time) and says when the card runs at another rate than
the host; the streamed feed keeps its margins in host seconds, right at the card's real speed.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable
from typing import Any

from yterm_gen.errors import YtgenError


class CardReset(YtgenError):
    """The card's clock went back during the run: it powered up again (a reset behind the link)."""


class CardClock:
    """Card seconds from host seconds, calibrated by ``MG TIME`` readings.

    Parameters
    ----------
    client : CardClient
        The open link.
    ticks_per_s : float
        ``TIME`` ticks per card second (the card profile's ticks per sample over the sample period).
    host : callable
        Host clock [s] (``time.monotonic``; the emulated card's in virtual-time tests).
    """

    #: Shortest baseline [host s] before the measured rate replaces the nominal one.
    MIN_BASELINE_S = 0.5

    def __init__(self, client: Any, ticks_per_s: float, host: Callable[[], float] = time.monotonic) -> None:
        self.client = client
        self.ticks_per_s = ticks_per_s
        self.host = host
        self.readings: deque[tuple[float, float]] = deque(maxlen=64)
        self._ratio = 1.0

    def read(self, tries: int = 1) -> float:
        """Read ``TIME`` [ticks]; raises :class:`CardReset` when it went back.

        With ``tries`` above 1, of that many readings the one with the shortest round trip is kept
        (as NTP does): the tick is read somewhere between asking and hearing, and a busy host
        stretches that window.
        """
        best: tuple[float, float, float] | None = None
        for _ in range(tries):
            t0 = self.host()
            value = self.client.query_number("MG TIME")
            t1 = self.host()
            if best is None or t1 - t0 < best[0]:
                best = (t1 - t0, value, 0.5 * (t0 + t1))
        assert best is not None
        return self.note(best[1], best[2])

    def note(self, ticks: float, host_s: float) -> float:
        """A reading of ``TIME`` made elsewhere (a streamed contour's polls read it with the
        ring's counters): ``ticks`` at host time ``host_s`` (the middle of its round trip). Raises
        :class:`CardReset` when the clock went back; returns ``ticks``."""
        if self.readings and ticks < self.readings[-1][1]:
            raise CardReset(f"the card's clock went back from {self.readings[-1][1]:.0f} to {ticks:.0f} ticks during "
                            "the run: the card was reset or powered up again behind the link")
        self.readings.append((host_s, ticks))
        self._ratio = self._measured_ratio()
        return ticks

    def _measured_ratio(self) -> float:
        h1, t1 = self.readings[-1]
        base = next(((h, t) for h, t in reversed(self.readings) if h1 - h >= self.MIN_BASELINE_S), None)
        if base is None:
            return self._ratio
        return (t1 - base[1]) / self.ticks_per_s / (h1 - base[0])

    @property
    def ratio(self) -> float:
        """Card seconds per host second (1 until the baseline is long enough)."""
        return self._ratio

    def now(self) -> float:
        """The card's time now [card s], from the latest reading and the rate."""
        if not self.readings:
            return self.host()
        h, ticks = self.readings[-1]
        return ticks / self.ticks_per_s + (self.host() - h) * self.ratio

    def host_seconds(self, card_s: float) -> float:
        """Host seconds that ``card_s`` card seconds take."""
        return card_s / self.ratio
