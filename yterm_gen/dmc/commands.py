"""The commands of the card language that ytgen knows, with the shape of their arguments.

Argument shapes:

* ``none``: no arguments;
* ``axes``: optional axis letters (``BG ABCDEF``; empty means all);
* ``values``: comma-separated positional values per axis, or the ``KPA=12.9`` form;
* ``label``: a label, optionally followed by ``,expression`` (``JP``) or ``,thread`` (``XQ``);
* ``message``: strings and expressions with formats (``MG``);
* ``arrays``: array names with ``[]`` (``RA``) or a dimension (``DM NAME[n]``);
* ``list``: comma-separated expressions of any form;
* ``text``: anything up to the end of the statement (download and listing commands).

Commands outside this table are reported by the linter and answered with ``?`` (TC 1) by the
emulator. Newer-firmware conveniences (apostrophe comments, ``CD n=m``, ``_CM``, ``DT -1``, ``TK``,
``LZ``, ``ST*``, ``DA*``) are deliberately absent until a probe confirms them on the card.
"""

from __future__ import annotations

COMMANDS: dict[str, str] = {
    "AB": "list",      # abort motion (AB 1: motion only)
    "AC": "values",    # acceleration, counts/s^2
    "AM": "axes",      # wait for the profiler to finish (after motion)
    "BG": "axes",      # begin motion
    "BL": "values",    # reverse software limit, counts
    "CB": "list",      # clear output bit
    "CD": "values",    # contour data: increments per axis over the current DT
    "CM": "axes",      # contour mode
    "CN": "list",      # configure switches
    "CW": "list",      # copyright / unsolicited-character handling
    "DA": "arrays",    # deallocate arrays
    "DC": "values",    # deceleration, counts/s^2
    "DL": "text",      # download program
    "DM": "arrays",    # dimension array
    "DP": "values",    # define position, counts
    "DT": "list",      # contour segment exponent, 2^n samples; 0 ends contour mode
    "EN": "none",      # end program or subroutine
    "EO": "list",      # echo on/off
    "ER": "values",    # position-error limit, counts
    "FL": "values",    # forward software limit, counts
    "HX": "list",      # halt thread
    "JP": "label",     # jump, optionally on a condition
    "JS": "label",     # jump to subroutine
    "KD": "values",    # derivative gain
    "KI": "values",    # integral gain
    "KP": "values",    # proportional gain
    "LA": "none",      # list arrays
    "LS": "text",      # list program
    "MC": "axes",      # wait for in-position
    "MG": "message",   # message
    "MO": "axes",      # motor off
    "NO": "text",      # no operation (a comment; the compiler strips comments, the card accepts it)
    "OB": "list",      # output bit from an expression
    "OE": "values",    # off on error
    "OP": "list",      # output port
    "PA": "values",    # position absolute
    "PF": "list",      # position format
    "PL": "values",    # pole (low-pass)
    "PR": "values",    # position relative
    "QU": "text",      # upload array
    "RA": "arrays",    # record arrays
    "RC": "list",      # record: period exponent and samples
    "RD": "list",      # record data sources
    "RE": "none",      # return from error routine
    "RI": "none",      # return from interrupt routine
    "SB": "list",      # set output bit
    "SC": "axes",      # tell stop code
    "SH": "axes",      # servo here
    "SP": "values",    # speed, counts/s
    "ST": "axes",      # stop motion
    "TB": "none",      # tell status byte
    "TC": "list",      # tell error code
    "TE": "axes",      # tell error
    "TL": "values",    # torque limit, volts
    "TM": "list",      # sample time
    "TP": "axes",      # tell position
    "TS": "axes",      # tell switches
    "TT": "axes",      # tell torque
    "VF": "list",      # variable format
    "WC": "none",      # wait for contour segment
    "WT": "list",      # wait, ms
    "XQ": "label",     # execute program at label in a thread
    "ZS": "list",      # zero the subroutine stack (an automatic subroutine that must not return)
}

#: Commands that end a block for flow analysis.
BLOCK_ENDS = frozenset({"JP", "EN", "RE", "RI"})

#: Commands whose single-axis assignment form exists (``KPA=12.9``).
AXIS_ASSIGNABLE = frozenset(k for k, v in COMMANDS.items() if v == "values")

#: Operands (read-only) that take an axis letter: ``_TPA``.
AXIS_OPERANDS = frozenset({"TP", "TE", "TT", "SH", "DE", "RL", "TS", "SC", "NO", "TV", "KP", "KD", "KI",
                           "TL", "ER", "SP", "AC", "DC", "BG", "FL", "BL", "MO", "OE", "LF", "LR", "RP"})
#: Operands without axis letter: ``_TC``, ``_RD``, ``_HX0``.
PLAIN_OPERANDS = frozenset({"TC", "RD", "RC", "TI", "OP", "HX", "DA", "DM", "DL", "UL", "ED"})

#: Functions ``@NAME[x]``.
FUNCTIONS = frozenset({"ABS", "SIN", "COS", "SQR", "INT", "FRAC", "RND", "IN", "OUT", "AN", "COM"})

#: Operators, and their conventional precedence class (for the precedence lint only; the card
#: evaluates strictly left to right).
OPERATOR_CLASS = {"*": 2, "/": 2, "+": 1, "-": 1, "=": 0, "<": 0, ">": 0, "<=": 0, ">=": 0, "<>": 0,
                  "&": -1, "|": -1}
