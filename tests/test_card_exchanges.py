"""The emulator against documented exchanges with cards of this generation, byte for byte."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

from yterm_gen.emulator.protocol_ytsim import build_model

CORPUS = tomllib.loads((Path(__file__).parent / "fixtures" / "card_exchanges.toml").read_text())["exchange"]


@pytest.mark.parametrize("entry", CORPUS, ids=[e["name"] for e in CORPUS])
def test_documented_exchange(entry: dict) -> None:  # type: ignore[type-arg]
    assert entry.get("source"), "every entry names its source"
    model = build_model({"servo": "0", "state": "power-up"})
    for line in entry["send"][:-1]:
        model.receive(line.encode("ascii") + b"\r")
        model.tick(0.01)
        model.read()
    model.receive(entry["send"][-1].encode("ascii") + b"\r")
    model.tick(0.01)
    assert model.read().decode("ascii") == entry["reply"]


def test_corpus_marks_what_it_could_not_source() -> None:
    unsourced = [e["name"] for e in CORPUS if e.get("status") == "unsourced"]
    assert all(e.get("note") for e in CORPUS if e.get("status") == "unsourced")
    assert len(unsourced) < len(CORPUS) / 4
