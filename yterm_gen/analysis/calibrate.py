"""IMU calibration from static tilts (the thesis calibrated on a milling machine's tilting table).

At rest on a table tilted by roll and pitch, an accelerometer axis reads gravity's component:
the specific force in the IMU's axes is ``f = R^T (0, 0, g)`` with ``R = Ry(pitch) Rx(roll)``
(conventions.md). Each accelerometer channel is ``volts = bias + sensitivity * f_axis``; bias and
sensitivity follow by linear least squares over the positions, with the residuals reported.
A gyro at rest reads its bias; its sensitivity cannot be seen on a tilt table and keeps the DAQ
map's nominal value.

Input: a CSV with ``roll (deg)`` and ``pitch (deg)`` (or rad) and, per DAQ channel, its mean
reading at that position as ``<column> (V)``. Output: the DAQ map with the fitted values (status
``measured``, the residual in the note), for ``ytgen analyze --daq-config``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from kinematics import rpy_to_matrix
from yterm_gen.config import read_toml, toml_value
from yterm_gen.daq_config import DaqSetup
from yterm_gen.errors import InputError
from yterm_gen.tables import read_table

G_M_S2 = 9.81  # the conventions' resting specific force
MIN_SPAN_G = 0.05  # least change of an axis's gravity component over the positions, in g


@dataclass(frozen=True)
class ChannelFit:
    """Fitted bias and sensitivity of one channel (SI: V and V per m/s^2 or V per rad/s)."""

    name: str
    quantity: str
    bias_v: float
    sensitivity: float
    residual_rms_v: float
    residual_max_v: float
    sensitivity_fitted: bool
    sensitivity_se: float


def fit_tilts(path: Path, daq: DaqSetup) -> list[ChannelFit]:
    """Fit every IMU channel of the DAQ map whose column is in the tilt file.

    Parameters
    ----------
    path : Path
        Tilt CSV (see the module notes).
    daq : DaqSetup
        The DAQ map (column names, quantities, nominal gyro sensitivities).

    Returns
    -------
    fits : list of ChannelFit
        One per calibrated channel.
    """
    table = read_table(path)
    roll = table.column("roll", "angle")
    pitch = table.column("pitch", "angle")
    n = roll.size
    R = rpy_to_matrix(np.column_stack([roll, pitch, np.zeros(n)]))
    f = np.einsum("nji,j->ni", R, np.array([0.0, 0.0, G_M_S2]))
    fits = []
    for ch in daq.channels:
        if ch.quantity == "sync" or not table.has(ch.column):
            continue
        v = table.column(ch.column, "voltage")
        if ch.quantity.startswith("specific_force"):
            x = f[:, "xyz".index(ch.quantity[-1])]
            if n < 3 or np.ptp(x) < MIN_SPAN_G * G_M_S2:
                raise InputError(f"{path}: the tilts move {ch.column}'s axis through {np.ptp(x):.2f} m/s^2 of "
                                 f"gravity; at least 3 positions spanning {MIN_SPAN_G} g or more are needed to fit it")
            A = np.column_stack([np.ones(n), x])
            (bias, sens), *_ = np.linalg.lstsq(A, v, rcond=None)
            res = v - A @ np.array([bias, sens])
            fitted = True
            dof = max(n - 2, 1)
            se = float(np.sqrt(np.sum(res**2) / dof / np.sum((x - x.mean()) ** 2)))
            nominal = abs(float(ch.sensitivity))
            if not (abs(sens) > 10.0 * se and 0.1 * nominal <= abs(sens) <= 10.0 * nominal):
                raise InputError(f"{path}: column {ch.column} does not follow the tilts: fitted sensitivity "
                                 f"{sens:.3g} V/(m/s^2) (standard error {se:.2g}) against a nominal {nominal:.3g}; "
                                 "is the sensor connected and is this its column? nothing was written")
        else:
            bias, sens, fitted = float(np.mean(v)), ch.sensitivity, False
            res = v - bias
            se = float("nan")
        fits.append(ChannelFit(ch.name, ch.quantity, float(bias), float(sens), float(np.sqrt(np.mean(res**2))),
                               float(np.abs(res).max()), fitted, se))
    if not fits:
        raise InputError(f"{path}: no column of the DAQ map ({', '.join(c.column for c in daq.channels)}) is in it")
    return fits


def calibrated_daq_toml(daq: DaqSetup, fits: list[ChannelFit], tilt_file: str) -> str:
    """The DAQ map as TOML with the fitted channels replaced (status ``measured``)."""
    raw: dict[str, Any] = read_toml(daq.path)
    by_name = {f.name: f for f in fits}
    out = [f"# DAQ map calibrated by ytgen calibrate from {tilt_file}; fitted values have status \"measured\".",
           f"schema = {toml_value(raw['schema'])}", f"description = {toml_value(raw.get('description', ''))}", ""]

    def entry(q: dict[str, Any]) -> str:
        return "{ " + ", ".join(f"{k} = {toml_value(v)}" for k, v in q.items()) + " }"

    for section in ("daq", "imu"):
        out += [f"[{section}]", *(f"{k} = {entry(v)}" for k, v in raw[section].items()), ""]
    for name, table in raw["channels"].items():
        table = dict(table)
        fit = by_name.get(name)
        if fit is not None:
            note = f"fitted on {tilt_file}: residual {fit.residual_rms_v:.2e} V rms"
            if fit.sensitivity_fitted:
                note += f", sensitivity standard error {fit.sensitivity_se:.2e} V/(m/s^2)"
            table["bias"] = {"value": fit.bias_v, "unit": "V", "status": "measured", "note": note}
            if fit.sensitivity_fitted:
                table["sensitivity"] = {"value": fit.sensitivity, "unit": "V/(m/s^2)", "status": "measured",
                                        "note": note}
        out += [f"[channels.{name}]", *(f"{k} = {entry(v)}" for k, v in table.items()), ""]
    return "\n".join(out)
