"""The card's error codes: Galil's TC table and the situation each refusal stands for.

Commands refuse with a *situation* (``unknown_command``, ``contour_range``, ...); the code the
card reports for it, and its ``TC1`` text, come from ``data/cards/smc2000-tc.toml``, whose
statuses say which mappings the documentation states and which are inferred.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from functools import lru_cache

from yterm_gen.resources import data_path


class CardError(Exception):
    """A command the card refuses (``?``): the situation and, for logs, what was refused."""

    def __init__(self, situation: str, detail: str = "") -> None:
        super().__init__(detail or situation)
        self.situation = situation


@dataclass(frozen=True)
class CodeTable:
    """Codes and texts, and the code of each situation."""

    texts: dict[int, str]
    situations: dict[str, int]

    def code(self, situation: str) -> int:
        """The TC code of a situation."""
        return self.situations[situation]

    def text(self, code: int) -> str:
        """The ``TC1`` text of a code (code 0: no error)."""
        return self.texts.get(code, "Unknown error" if code else "")


@lru_cache(maxsize=1)
def code_table() -> CodeTable:
    """The bundled table (data/cards/smc2000-tc.toml)."""
    with data_path("cards", "smc2000-tc.toml").open("rb") as fh:
        raw = tomllib.load(fh)
    return CodeTable({int(k): str(v) for k, v in raw["codes"].items()},
                     {k: int(v["code"]) for k, v in raw["situations"].items()})
