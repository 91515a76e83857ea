"""Template filling and line packing: from program parts to the card's text and its annotated twin.

Template syntax (files in templates/ or ``--templates DIR``): one program line per line;
``{{key}}`` is replaced by the compiler; a line that is only ``{{key}}`` may become several
lines; text after ``'`` (outside a string) is a comment that stays in the annotated twin and is
stripped from the program sent to the card.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

from yterm_gen.errors import ConfigError

TEMPLATE_FILES = ("main.dmc", "setup.dmc", "handlers.dmc", "log_stream.dmc", "log_arrays.dmc", "home.dmc")
_PLACE = re.compile(r"\{\{([a-z_]+)\}\}")


@dataclass(frozen=True)
class Line:
    """One program line with the comment that explains it (for the annotated twin)."""

    code: str
    comment: str = ""


def load_templates(folder: Path) -> dict[str, str]:
    """Read every template file from a folder.

    Parameters
    ----------
    folder : Path
        Folder with the files of :data:`TEMPLATE_FILES`.

    Returns
    -------
    templates : dict of str to str
        File name to text.
    """
    out = {}
    for name in TEMPLATE_FILES:
        path = folder / name
        try:
            out[name] = path.read_text(encoding="ascii")
        except FileNotFoundError:
            raise ConfigError(f"{path}: template missing (a template folder needs {', '.join(TEMPLATE_FILES)})") from None
        except UnicodeDecodeError:
            raise ConfigError(f"{path}: templates must be ASCII") from None
    return out


def _split_comment(raw: str) -> tuple[str, str]:
    quote = False
    for i, ch in enumerate(raw):
        if ch == '"':
            quote = not quote
        elif ch == "'" and not quote:
            return raw[:i].rstrip(), raw[i + 1 :].strip()
    return raw.rstrip(), ""


def fill(template: str, values: dict[str, str | list[Line]], source: str) -> list[Line]:
    """Fill a template.

    Parameters
    ----------
    template : str
        Template text.
    values : dict
        Placeholder values: text for inline use, a list of lines for a line of its own.
    source : str
        Template name for messages.

    Returns
    -------
    lines : list of Line
        Program lines; a full-line comment becomes a comment-only line (empty code), kept in
        the annotated twin only.
    """
    out: list[Line] = []

    def text_of(key: str, number: int) -> str:
        val = values.get(key)
        if not isinstance(val, str):
            raise ConfigError(f"{source}: line {number}: placeholder {{{{{key}}}}} "
                              + ("is unknown" if val is None else "must stand on a line of its own"))
        return val

    for number, raw in enumerate(template.splitlines(), start=1):
        code, comment = _split_comment(raw)
        comment = _PLACE.sub(lambda m, n=number: text_of(m.group(1), n), comment)
        if not code.strip():
            if comment:
                out.append(Line("", comment))
            continue
        whole = _PLACE.fullmatch(code.strip())
        if whole:
            key = whole.group(1)
            if key not in values:
                raise ConfigError(f"{source}: line {number}: unknown placeholder {{{{{key}}}}}")
            block = values[key]
            if isinstance(block, str):
                block = [Line(block)] if block else []
            if block and comment:
                block = [Line(block[0].code, f"{comment} {block[0].comment}".strip()), *block[1:]]
            out.extend(block)
            continue
        out.append(Line(_PLACE.sub(lambda m, n=number: text_of(m.group(1), n), code), comment))
    return out


def pack(statements: list[str], line_chars: int) -> list[Line]:
    """Join statements with ``;`` into as few lines as the line limit allows.

    Parameters
    ----------
    statements : list of str
        Statements in order; a statement longer than the limit gets a line of its own (the
        linter then reports it).
    line_chars : int
        Line limit without terminator.

    Returns
    -------
    lines : list of Line
        Packed lines.
    """
    out: list[Line] = []
    cur = ""
    for s in statements:
        if not cur:
            cur = s
        elif len(cur) + 1 + len(s) <= line_chars:
            cur = f"{cur};{s}"
        else:
            out.append(Line(cur))
            cur = s
    if cur:
        out.append(Line(cur))
    return out


def card_text(lines: list[Line]) -> str:
    """The program as sent to the card: code only, upper case, CR line ends, no blank lines."""
    return "".join(f"{ln.code}\r" for ln in lines if ln.code)


def annotated_text(lines: list[Line], header: list[str]) -> str:
    """The human-readable twin: numbered card lines with their comments (not for download)."""
    out = [f"' {h}" for h in header]
    number = 0
    for ln in lines:
        if not ln.code:
            out.append(f"      ' {ln.comment}")
            continue
        number += 1
        out.append(f"{number:4d}  {ln.code}" + (f"    ' {ln.comment}" if ln.comment else ""))
    return "\n".join(out) + "\n"


def fmt_number(x: float) -> str:
    """Shortest exact-enough decimal for the card (at most 4 decimals, no exponent)."""
    if float(x).is_integer():
        return str(int(x))
    return f"{x:.4f}".rstrip("0").rstrip(".")
