"""``ytgen probe``: read the card's identification and free resources into a card profile.

Only interrogations are sent: nothing is downloaded, nothing moves. Values the card answers are
written with status ``measured``; those it refuses keep the bundled profile's value and status.
The resource operands (``_DL``, ``_UL``, ``_DA``, ``_DM``) report what is *free*: probe a card
whose program and arrays are cleared (after ``DA*`` or power-up) for the totals.
"""

from __future__ import annotations

import time
from typing import Any

from yterm_gen.card import CardProfile, Limit
from yterm_gen.config import toml_value
from yterm_gen.errors import YtgenError
from yterm_gen.link.client import CardClient

RESOURCES = {"_DL": "program.labels", "_UL": "program.variables", "_DA": "arrays.count", "_DM": "arrays.elements"}
FEATURES = {"MG _CM": "contour buffer operand _CM (newer firmware, deep buffer)", "LZ 0": "leading-zero format LZ"}


def probe(client: CardClient, profile: CardProfile, port: str, baud: int) -> tuple[CardProfile, dict[str, Any]]:
    """Probe the card.

    Parameters
    ----------
    client : CardClient
        Open link.
    profile : CardProfile
        Profile to start from.
    port : str
        Port name, for the source note.
    baud : int
        Baud rate that worked (recorded as measured).

    Returns
    -------
    profile : CardProfile
        Updated profile.
    report : dict
        Firmware string, answered and refused probes.
    """
    stamp = time.strftime("%Y-%m-%d", time.gmtime())
    report: dict[str, Any] = {"port": port, "baud": baud, "answers": {}, "refused": [], "features": {}}
    try:
        report["firmware"] = client.query("\x12\x16")
    except YtgenError as exc:
        report["firmware"] = f"not answered ({exc})"
    entries = dict(profile.entries)
    source = f"ytgen probe on {port} at {baud} baud, {stamp}; firmware {report['firmware']}"
    for operand, key in RESOURCES.items():
        try:
            value = int(client.query_number(f"MG {operand}"))
        except YtgenError:
            report["refused"].append(operand)
            continue
        report["answers"][operand] = value
        entries[key] = Limit(value, "measured", f"{source}; {operand} (free at probe time)")
    entries["serial.baud"] = Limit(int(baud), "measured", source)
    for command, what in FEATURES.items():
        try:
            client.send(command)
            report["features"][what] = True
        except YtgenError:
            report["features"][what] = False
    return CardProfile(profile.name, profile.path, profile.sha256, entries), report


def profile_toml(profile: CardProfile, report: dict[str, Any]) -> str:
    """A complete card profile in the format of data/cards/smc2000.toml, after a probe."""
    return card_profile_toml(profile, [
        "Card profile written by ytgen probe; values with status \"measured\" were read from the card.",
        f"Firmware: {report['firmware']}",
        f"Refused probes: {', '.join(report['refused']) or 'none'}; features: "
        + ", ".join(f"{k}: {'yes' if v else 'no'}" for k, v in report["features"].items())])


def card_profile_toml(profile: CardProfile, comments: list[str]) -> str:
    """A complete card profile in the format of data/cards/smc2000.toml, behind comment lines."""
    out = [*(f"# {c}" for c in comments), 'schema = "ytgen-card/1"', f"card = {toml_value(profile.name)}", ""]
    sections: dict[str, list[str]] = {}
    for key, lim in profile.entries.items():
        section, _, name = key.partition(".")
        sections.setdefault(section, []).append(
            f"{name} = {{ value = {toml_value(lim.value)}, status = {toml_value(lim.status)}, "
            f"source = {toml_value(lim.source)} }}")
    for section, lines in sections.items():
        out += [f"[{section}]", *lines, ""]
    return "\n".join(out)
