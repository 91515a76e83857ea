"""Shared by the benchmarks: an emulated card taken through the lab's procedure (home, then run).

Not a benchmark itself (it prints nothing). The emulator knows nothing of ytgen's programs: a
card is homed by running the homing program on it, as on the real card (docs/safety.md).
"""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any

from yterm_gen.card import default_card_path
from yterm_gen.compiler.build import Compiled, CompileOptions, compile_homing
from yterm_gen.compiler.gains import default_gains_path
from yterm_gen.emulator.model import CardModel
from yterm_gen.link.client import CardClient
from yterm_gen.link.run import run_program
from yterm_gen.link.upload import upload
from yterm_gen.resources import default_platform_path, resource_dir


def card_clock(model: CardModel) -> Any:
    """The emulated card's own clock (deadlines and heartbeats on the virtual-time port)."""
    return lambda: model.sample * model.dt


def run_compiled(client: CardClient, model: CardModel, res: Compiled) -> dict[str, Any]:
    """Upload a compiled program and run it with ``ytgen run``'s own code; returns its result."""
    with tempfile.TemporaryDirectory() as tmp:
        for name, content in res.files.items():
            (Path(tmp) / name).write_bytes(content)
        upload(client, res.files[f"{res.name}.dmc"].decode("ascii"), park=res.manifest["park"])
        return run_program(client, Path(tmp) / f"{res.name}.manifest.json", confirm=lambda: True,
                           clock=card_clock(model))


def home(client: CardClient, model: CardModel) -> None:
    """Run the bundled platform's homing program."""
    opts = CompileOptions(default_platform_path(), default_card_path(), default_gains_path(), resource_dir("templates"))
    out = run_compiled(client, model, compile_homing(opts))
    if out["status"] != "done":
        raise RuntimeError(f"homing failed: {out['status']}")
