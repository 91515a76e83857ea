"""Rest at the edges: a trajectory that starts or ends moving gets a smooth lead-in or run-out.

A contour that starts or ends with the legs moving would start or stop them within one servo
sample: a jolt far beyond the acceleration limit. Where the input does not start (end) at rest,
a quintic per coordinate brings it from rest (to rest): position, velocity and acceleration
match the input at the junction; velocity and acceleration are zero at the far end. Its
duration grows until the legs' acceleration over it stays within ``accel_m_s2``. The limit
checks then run on the whole extended trajectory. See docs/compile.md.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

#: Below these leg speed [m/s] and acceleration [m/s^2] an edge counts as at rest.
REST_SPEED_M_S = 1e-4
REST_ACCEL_M_S2 = 0.02


@dataclass(frozen=True)
class Edges:
    """What was added: seconds before the input's first sample and after its last."""

    lead_in_s: float
    run_out_s: float


def _edge_state(t: FloatArray, x: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Position, velocity and acceleration at the first sample (one-sided differences)."""
    if t.size < 3:
        return x[0], (x[1] - x[0]) / (t[1] - t[0]), np.zeros_like(x[0])
    h0, h1 = t[1] - t[0], t[2] - t[1]
    v0 = (x[1] - x[0]) / h0
    v1 = (x[2] - x[1]) / h1
    a = 2.0 * (v1 - v0) / (h0 + h1)
    return x[0], v0 - 0.5 * a * h0, a


def _quintic(p0: FloatArray, v0: FloatArray, a0: FloatArray, duration: float, n: int) -> FloatArray:
    """Samples at -duration .. 0 (exclusive of 0) of a quintic from rest to (p0, v0, a0) at 0.

    The start position is chosen so that the way in is what a steady acceleration from rest
    would take: ``p0 - v0 T / 2 + a0 T^2 / 12``.
    """
    T = duration
    ps = p0 - 0.5 * v0 * T + a0 * T * T / 12.0
    # In s = (t + T) / T in [0, 1]: p(s) = ps + c3 s^3 + c4 s^4 + c5 s^5 (zero velocity and
    # acceleration at s = 0); the end conditions give c3, c4, c5.
    d, dv, da = p0 - ps, v0 * T, a0 * T * T
    c3 = 10.0 * d - 4.0 * dv + 0.5 * da
    c4 = -15.0 * d + 7.0 * dv - da
    c5 = 6.0 * d - 3.0 * dv + 0.5 * da
    s = (np.arange(n) / n)[:, None]
    return ps + c3 * s**3 + c4 * s**4 + c5 * s**5


def _lead_in(t: FloatArray, x: FloatArray, legs: Callable[[FloatArray], FloatArray], accel_m_s2: float,
             min_s: float) -> tuple[FloatArray, FloatArray, float]:
    L = legs(x[:3])
    _, lv, la = _edge_state(t[:3], L)
    if np.abs(lv).max() <= REST_SPEED_M_S and np.abs(la).max() <= REST_ACCEL_M_S2:
        return t, x, 0.0
    p0, v0, a0 = _edge_state(t[:3], x[:3])
    dt = float(min(t[1] - t[0], 0.01))
    duration = max(min_s, 1.875 * float(np.abs(lv).max()) / accel_m_s2)
    for _ in range(12):
        n = max(3, int(np.ceil(duration / dt)))
        duration = n * dt
        ramp = _quintic(p0, v0, a0, duration, n)
        tr = t[0] - duration + np.arange(n) * dt
        lr = legs(np.vstack([ramp, x[:2]]))
        acc = np.abs(np.diff(lr, 2, axis=0)).max() / (dt * dt)
        if acc <= max(accel_m_s2, float(np.abs(la).max()) * 1.001):
            break
        duration *= 1.5
    return np.concatenate([tr, t]), np.vstack([ramp, x]), duration


def rest_at_edges(t: FloatArray, x: FloatArray, legs: Callable[[FloatArray], FloatArray], *,
                  accel_m_s2: float, min_s: float = 0.25) -> tuple[FloatArray, FloatArray, Edges]:
    """Add a lead-in and a run-out where the trajectory does not start or end at rest.

    Parameters
    ----------
    t : (n,) ndarray
        Times [s], increasing, at least three samples.
    x : (n, k) ndarray
        Coordinates (pose columns or leg lengths).
    legs : callable
        Leg lengths (m, 6) of coordinates (m, k): rest and acceleration are judged on the legs.
    accel_m_s2 : float
        Largest leg acceleration the lead-in and run-out may use.
    min_s : float
        Shortest lead-in or run-out.

    Returns
    -------
    t, x : ndarray
        The extended trajectory; times keep the input's origin (the lead-in has negative times).
    edges : Edges
        Durations added at each end.
    """
    t1, x1, lead = _lead_in(t, x, legs, accel_m_s2, min_s)
    tr, xr, run = _lead_in(-t1[::-1], x1[::-1], legs, accel_m_s2, min_s)
    return -tr[::-1], xr[::-1], Edges(lead, run)
