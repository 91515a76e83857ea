"""ytgen check: what the review of the emitted programs found the linter missing."""

from __future__ import annotations

import pytest

from yterm_gen.card import default_card_path, load_card_profile
from yterm_gen.dmc.lint import lint

PROFILE = load_card_profile(default_card_path())


def codes(program: str) -> set[str]:
    return {f.code for f in lint(program.replace("\n", "\r"), PROFILE) if f.severity == "error"}


@pytest.mark.parametrize(("line", "code"), [
    ("QQ[10]=1", "array-index"),
    ("V=QQ[-1]", "array-index"),
    ("V=QQ[12]+1", "array-index"),
    ("DL", "dl-in-program"),
    ("V=@FOO[1]", "function"),
    ("V=_ZZA", "operand"),
    ("V=_TPQ", "operand"),
    ("MG _TPA,_TPB", "mg-glue"),
    ("MG -1{F7.0},-2{F7.0}", "mg-glue"),
    ("IF (V>1)", "unknown-command"),
    ("ENDIF", "unknown-command"),
    ("ELSE", "unknown-command"),
])
def test_catches(line: str, code: str) -> None:
    program = f"#A\nDM QQ[10]\nV=0\n{line}\nEN\n"
    assert code in codes(program)


@pytest.mark.parametrize("line", ['MG _TPA," ",_TPB', "QQ[9]=1", "V=_TPA+_BGA+_MOA+@RND[2.5]+@FRAC[2.5]+_HX0",
                                  "NO a note", "ZS", 'MG "YTGEN CMDERR"," ",_TC{F3.0}'])
def test_accepts(line: str) -> None:
    program = f"#A\nDM QQ[10]\nV=0\n{line}\nEN\n"
    assert codes(program) == set()


def test_endif_is_named_as_itself() -> None:
    found = lint("#A\rENDIF\rEN\r", PROFILE)
    assert any("ENDIF is not a command of this generation" in f.message for f in found)
    assert not any("EN takes no arguments" in f.message for f in found)
