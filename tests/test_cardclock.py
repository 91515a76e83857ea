"""The card's clock as the host reads it (yterm_gen/link/cardclock.py)."""

from __future__ import annotations

import pytest

from yterm_gen.link.cardclock import CardClock, CardReset


class _Card:
    """A card whose TIME runs ``rate`` card seconds per host second at 1024 ticks per card second,
    read over a link with a 2 ms round trip."""

    def __init__(self, rate: float) -> None:
        self.host = 100.0
        self.rate = rate
        self.offset = 5000.0

    def clock(self) -> float:
        return self.host

    def query_number(self, command: str) -> float:
        assert command == "MG TIME"
        self.host += 0.001
        ticks = self.offset + (self.host - 100.0) * self.rate * 1024.0
        self.host += 0.001
        return float(int(ticks))


def test_the_rate_is_measured_and_followed() -> None:
    card = _Card(8.5)
    cc = CardClock(card, 1024.0, card.clock)
    cc.read()
    assert cc.ratio == 1.0  # no baseline yet: the host's rate
    card.host += 0.3
    cc.read()
    assert cc.ratio == 1.0  # 0.3 s is not enough
    card.host += 0.4
    cc.read()
    assert cc.ratio == pytest.approx(8.5, rel=2e-3)
    assert cc.host_seconds(0.2) == pytest.approx(0.2 / 8.5, rel=2e-3)
    card.host += 0.1
    true = (card.offset + (card.host - 100.0) * 8.5 * 1024.0) / 1024.0
    assert cc.now() == pytest.approx(true, abs=2e-3)
    # The card slows down (an emulator on a busy host): the rate follows within a baseline.
    card.offset += (card.host - 100.0) * (8.5 - 6.0) * 1024.0
    card.rate = 6.0
    for _ in range(8):
        card.host += 0.1
        cc.read()
    assert cc.ratio == pytest.approx(6.0, rel=1e-2)


def test_a_clock_that_goes_back_is_a_reset_card() -> None:
    card = _Card(1.0)
    cc = CardClock(card, 1024.0, card.clock)
    cc.read()
    card.offset = 0.0
    card.host = 100.0
    with pytest.raises(CardReset, match="clock went back"):
        cc.read()


def test_of_several_readings_the_quickest_is_kept() -> None:
    card = _Card(1.0)
    trips = iter([0.030, 0.002, 0.015])

    def query(command: str) -> float:
        trip = next(trips)
        card.host += trip / 2
        ticks = card.offset + (card.host - 100.0) * 1024.0
        card.host += trip / 2
        return float(int(ticks))

    card.query_number = query  # type: ignore[method-assign]
    cc = CardClock(card, 1024.0, card.clock)
    cc.read(tries=3)
    (h, ticks), = cc.readings
    assert h == pytest.approx(100.0 + 0.030 + 0.001) and len(cc.readings) == 1
    assert ticks == int(5000.0 + (h - 100.0) * 1024.0)
