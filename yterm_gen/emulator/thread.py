"""One program thread of the emulated card: where it is, its subroutine stack, what it waits for.

Its own module so that the interpreter (which starts and halts threads) and the card model (which
runs them) both import it, and neither imports the other's module to reach it.
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class Thread:
    """One program thread."""

    pc: int
    stack: list[int] = field(default_factory=list)
    wait_until: float = -1.0
    wait: str = ""
