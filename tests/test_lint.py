"""ytgen check: what the review of the emitted programs found the linter missing."""

from __future__ import annotations

import pytest

from yterm_gen.card import default_card_path, load_card_profile
from yterm_gen.compiler.park import register_spans
from yterm_gen.dmc.lint import lint
from yterm_gen.platform import load_platform
from yterm_gen.resources import default_platform_path

PROFILE = load_card_profile(default_card_path())


#: What the bundled platform's registers can read, as ytgen check takes them.
REGISTERS = register_spans(load_platform(default_platform_path()))


def codes(program: str) -> set[str]:
    return {f.code for f in lint(program.replace("\n", "\r"), PROFILE, registers=REGISTERS) if f.severity == "error"}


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


@pytest.mark.parametrize("body", [
    "V=2147483647+1",
    "V=_TPA*16126",                                      # a register times a speed
    "V=TIME*2",
    "YDA=@ABS[_RPA-100000]\nYSA=((YDA*16126)/2)+4031",  # the fault stop's old formula
    "V=1/_BGA",                                          # a divisor that can be 0
    "W=_TPA-_TPB\nV=100/W",
    "V=YHOST*2",                                         # set by the host only: anything
])
def test_number_range_catches(body: str) -> None:
    """A value that can leave the card's 32-bit range, or a division by what can be 0, is refused."""
    assert "number-range" in codes(f"#A\nV=0\n{body}\nEN\n")


@pytest.mark.parametrize("body", [
    "V=TIME-YT0\nYT0=TIME",
    "YDM=1\nYDM=((YDM+_TPA)+@ABS[YDM-_TPA])/2\nYDM=((YDM+_TPB)+@ABS[YDM-_TPB])/2\nV=_TPA/YDM",  # a running max
    "YTA=((_TPA+108063)-@ABS[_TPA-108063])/2\nV=YTA*2",   # a min
    "YR=(((_TPA/300000)+1)-@ABS[(_TPA/300000)-1])/2\nYS=(YR*16126)+1",
    "YN=0\nYN=YN+1\nJP #A,YN<100",                     # a counter
    "V=_TTA*1000",
])
def test_number_range_accepts(body: str) -> None:
    assert "number-range" not in codes(f"#A\nV=0\n{body}\nEN\n")


def test_number_range_names_the_line_and_value() -> None:
    found = [f for f in lint("#A\rYDA=@ABS[_RPA-100000]\rYSA=YDA*16126\rEN\r", PROFILE, registers=REGISTERS)
             if f.code == "number-range"]
    assert [f.line for f in found] == [3]
    assert "(YDA*16126)" in found[0].message and "e+09" in found[0].message
