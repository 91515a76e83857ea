"""Loading and validating TOML data files made of labelled quantities.

A quantity is written as an inline table that carries its value, unit, status and an optional
note::

    base_radius = { value = 0.402, unit = "m", status = "thesis" }

Loading checks every key against a schema (unknown and missing keys are errors), converts the
value to SI from any unit of the expected dimension, and checks its shape. A value marked
``estimate`` must say why in its note. Errors are :class:`~yterm_gen.errors.ConfigError` with one
line naming the file and the key.
"""

from __future__ import annotations

import difflib
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from yterm_gen.errors import ConfigError

#: Units accepted per dimension, with their factor to the SI unit (the first entry).
UNITS: dict[str, dict[str, float]] = {
    "length": {"m": 1.0, "mm": 1e-3, "in": 0.0254},
    "angle": {"rad": 1.0, "deg": math.pi / 180.0},
    "mass": {"kg": 1.0},
    "inertia": {"kg*m^2": 1.0},
    "angular_speed": {"rad/s": 1.0, "rpm": 2.0 * math.pi / 60.0, "deg/s": math.pi / 180.0},
    "angular_acceleration": {"rad/s^2": 1.0, "deg/s^2": math.pi / 180.0},
    "speed": {"m/s": 1.0},
    "acceleration": {"m/s^2": 1.0},
    "torque": {"N*m": 1.0},
    "force": {"N": 1.0},
    "current": {"A": 1.0},
    "voltage": {"V": 1.0},
    "torque_constant": {"N*m/A": 1.0},
    "damping": {"N*m*s/rad": 1.0},
    "amplifier_gain": {"A/V": 1.0, "N*m/V": 1.0},
    "counts_per_rev": {"counts/rev": 1.0},
    "counts": {"counts": 1.0},
    "time": {"s": 1.0, "ms": 1e-3},
    "frequency": {"Hz": 1.0},
    "baud": {"baud": 1.0},
    "dimensionless": {"1": 1.0},
    "otolith_gain": {"spikes/s per m/s^2": 1.0, "spikes/s per g": 1.0 / 9.80665, "1 per m/s^2": 1.0},
    "canal_gain": {"spikes/s per rad/s": 1.0, "spikes/s per deg/s": 180.0 / math.pi, "1 per rad/s": 1.0},
    "response": {"spikes/s": 1.0, "1": 1.0},
    "sensitivity": {"V/g": 1.0 / 9.80665, "V/(m/s^2)": 1.0, "V/(deg/s)": 180.0 / math.pi, "V/(rad/s)": 1.0, "V": 1.0},
    "ppm": {"ppm": 1e-6},
    "index": {"index": 1.0},
    "axis": {"axis": 1.0},
    "text": {"text": 1.0},
}


@dataclass(frozen=True)
class Field:
    """Schema entry for one quantity.

    Attributes
    ----------
    dimension : str
        Key of :data:`UNITS`.
    shape : tuple of int
        Expected shape of the value; ``()`` for a scalar.
    required : bool
        Whether the key must be present.
    kind : str
        ``"float"``, ``"int"`` or ``"str"``.
    """

    dimension: str
    shape: tuple[int, ...] = ()
    required: bool = True
    kind: str = "float"


@dataclass(frozen=True)
class Quantity:
    """A validated value in SI units with its provenance.

    Attributes
    ----------
    value : float, int, str or ndarray
        Value converted to the SI unit of its dimension.
    unit : str
        The SI unit the value is now in.
    status : str
        Provenance label.
    note : str
        Free-text note (why an estimate, where a value comes from).
    given_unit : str
        The unit written in the file.
    """

    value: Any
    unit: str
    status: str
    note: str
    given_unit: str

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready form: value (lists for arrays), unit, status, note."""
        v = self.value.tolist() if isinstance(self.value, np.ndarray) else self.value
        return {"value": v, "unit": self.unit, "status": self.status, "note": self.note}


def read_toml(path: Path) -> dict[str, Any]:
    """Parse a TOML file, turning I/O and syntax errors into one-line ConfigErrors.

    Parameters
    ----------
    path : Path
        File to read.

    Returns
    -------
    data : dict
        Parsed document.
    """
    try:
        with path.open("rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ConfigError(f"{path}: file not found") from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read ({exc.strerror})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML ({exc})") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path}: not a TOML file (byte {exc.start} is not UTF-8 text)") from None


def _suggest(key: str, known: list[str]) -> str:
    close = difflib.get_close_matches(key, known, n=1)
    return f" (did you mean '{close[0]}'?)" if close else ""


def check_keys(table: Mapping[str, Any], allowed: list[str], where: str, path: Path) -> None:
    """Reject keys not in ``allowed``, suggesting the nearest known key.

    Parameters
    ----------
    table : mapping
        Parsed TOML table.
    allowed : list of str
        Known keys.
    where : str
        Dotted name of the table for the message (empty at top level).
    path : Path
        File name for the message.
    """
    for key in table:
        if key not in allowed:
            name = f"{where}.{key}" if where else key
            raise ConfigError(f"{path}: unknown key '{name}'{_suggest(key, allowed)}")


def parse_quantity(raw: Any, spec: Field, name: str, path: Path, statuses: frozenset[str]) -> Quantity:
    """Validate one quantity table and convert it to SI.

    Parameters
    ----------
    raw : Any
        The parsed inline table.
    spec : Field
        What the key must hold.
    name : str
        Dotted key name for messages.
    path : Path
        File name for messages.
    statuses : frozenset of str
        Allowed status labels.

    Returns
    -------
    quantity : Quantity
        Validated value.
    """
    if not isinstance(raw, dict):
        raise ConfigError(f"{path}: key '{name}' must be a table {{ value = ..., unit = ..., status = ... }}")
    check_keys(raw, ["value", "unit", "status", "note"], name, path)
    for part in ("value", "unit", "status"):
        if part not in raw:
            raise ConfigError(f"{path}: key '{name}' lacks '{part}'")
    units = UNITS[spec.dimension]
    unit = raw["unit"]
    if unit not in units:
        raise ConfigError(
            f"{path}: key '{name}' has unit '{unit}'; expected {spec.dimension} in one of {', '.join(units)}"
        )
    status = raw["status"]
    if status not in statuses:
        raise ConfigError(f"{path}: key '{name}' has status '{status}'; expected one of {', '.join(sorted(statuses))}")
    note = raw.get("note", "")
    if not isinstance(note, str):
        raise ConfigError(f"{path}: key '{name}': note must be text")
    if status == "estimate" and not note.strip():
        raise ConfigError(f"{path}: key '{name}' is an estimate and must say why in its note")
    value = raw["value"]
    if spec.kind == "str":
        arr = np.asarray(value, dtype=object)
        if arr.shape != spec.shape or not all(isinstance(v, str) for v in arr.flat):
            raise ConfigError(f"{path}: key '{name}' must be text of shape {spec.shape or 'scalar'}")
        out: Any = value
    else:
        items = value if isinstance(value, list) else [value]
        if not all(isinstance(v, int | float) and not isinstance(v, bool) for v in items):
            raise ConfigError(f"{path}: key '{name}' must be numeric (a number, not text), got {value!r}")
        try:
            arr = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError):
            raise ConfigError(f"{path}: key '{name}' must be numeric, got {value!r}") from None
        if isinstance(value, bool) or arr.shape != spec.shape:
            want = "a number" if not spec.shape else f"a list of shape {spec.shape}"
            raise ConfigError(f"{path}: key '{name}' must be {want}, got {value!r}")
        if not np.all(np.isfinite(arr)):
            raise ConfigError(f"{path}: key '{name}' must be finite")
        if spec.kind == "int" and not np.all(arr == np.round(arr)):
            raise ConfigError(f"{path}: key '{name}' must be whole numbers, got {value!r}")
        arr = arr * units[unit]
        if spec.kind == "int":
            out = int(arr) if not spec.shape else arr.astype(np.int64)
        else:
            out = float(arr) if not spec.shape else arr
    si_unit = next(iter(units))
    if spec.dimension == "amplifier_gain":
        si_unit = unit  # two different physical meanings; kept as written, see the platform docs
    return Quantity(out, si_unit, status, note, unit)


def parse_section(
    raw: Mapping[str, Any],
    schema: Mapping[str, Field],
    where: str,
    path: Path,
    statuses: frozenset[str],
) -> dict[str, Quantity]:
    """Validate one table of quantities against its schema.

    Parameters
    ----------
    raw : mapping
        Parsed TOML table.
    schema : mapping of str to Field
        Expected keys.
    where : str
        Dotted table name for messages.
    path : Path
        File name for messages.
    statuses : frozenset of str
        Allowed status labels.

    Returns
    -------
    quantities : dict of str to Quantity
        Present keys (optional keys that are absent are left out).
    """
    if not isinstance(raw, Mapping):
        raise ConfigError(f"{path}: '{where}' must be a table")
    check_keys(raw, list(schema), where, path)
    out: dict[str, Quantity] = {}
    for key, spec in schema.items():
        name = f"{where}.{key}"
        if key not in raw:
            if spec.required:
                raise ConfigError(f"{path}: missing key '{name}'")
            continue
        out[key] = parse_quantity(raw[key], spec, name, path, statuses)
    return out


def toml_value(v: Any) -> str:
    """A TOML literal for a bool, number, string, or a list or inline table of those."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return repr(int(v))
    if isinstance(v, float):
        return repr(float(v))  # a numpy float64 too (its own repr is not TOML)
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {toml_value(x)}" for k, x in v.items()) + " }"
    text = str(v).replace("\\", "\\\\").replace('"', '\\"')
    return '"' + "".join(c if 32 <= ord(c) != 127 else f"\\u{ord(c):04x}" for c in text) + '"'
