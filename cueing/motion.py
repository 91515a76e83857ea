"""Vehicle motion: the container, rigid-body transfer to the head, and the standard test motions.

Vehicle motion is specific force ``f = a - g`` [m/s^2] and angular velocity [rad/s] at a
reference point of the vehicle, in vehicle axes (x forward, y left, z up; at rest f_z = +9.81).
See docs/conventions.md.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from cueing.vestibular import GRAVITY_M_S2

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class VehicleMotion:
    """Specific force and angular velocity sampled in time.

    Attributes
    ----------
    time_s : (n,) ndarray
        Strictly increasing sample times [s].
    specific_force : (n, 3) ndarray
        Specific force, vehicle axes [m/s^2].
    angular_rate : (n, 3) ndarray
        Angular velocity, vehicle axes [rad/s].
    name : str
        Short name.
    description : str
        What the motion is and where its numbers come from.
    """

    time_s: FloatArray
    specific_force: FloatArray
    angular_rate: FloatArray
    name: str = "motion"
    description: str = ""

    def __post_init__(self) -> None:
        t = np.asarray(self.time_s, dtype=np.float64)
        f = np.asarray(self.specific_force, dtype=np.float64)
        w = np.asarray(self.angular_rate, dtype=np.float64)
        if t.ndim != 1 or f.shape != (t.size, 3) or w.shape != (t.size, 3):
            raise ValueError("time (n,), specific_force (n, 3) and angular_rate (n, 3) must agree")
        object.__setattr__(self, "time_s", t)
        object.__setattr__(self, "specific_force", f)
        object.__setattr__(self, "angular_rate", w)

    @property
    def dt_s(self) -> float:
        """Mean sample period [s]."""
        return float((self.time_s[-1] - self.time_s[0]) / max(self.time_s.size - 1, 1))

    @property
    def duration_s(self) -> float:
        """Duration [s]."""
        return float(self.time_s[-1] - self.time_s[0])


def resample(motion: VehicleMotion, dt_s: float) -> VehicleMotion:
    """Linear interpolation onto a uniform grid starting at the first sample.

    Parameters
    ----------
    motion : VehicleMotion
        Motion on any increasing time grid.
    dt_s : float
        New sample period [s].

    Returns
    -------
    motion : VehicleMotion
        Motion on ``t0 + k dt`` up to the last sample.
    """
    t0, t1 = motion.time_s[0], motion.time_s[-1]
    n = int(np.floor((t1 - t0) / dt_s + 1e-9)) + 1
    t = t0 + dt_s * np.arange(n)

    def interp(v: FloatArray) -> FloatArray:
        return np.column_stack([np.interp(t, motion.time_s, v[:, k]) for k in range(v.shape[1])])

    return replace(motion, time_s=t, specific_force=interp(motion.specific_force),
                   angular_rate=interp(motion.angular_rate))


def transfer_to_head(motion: VehicleMotion, offset_m: FloatArray) -> VehicleMotion:
    """Rigid-body transfer from the reference point to a point at a fixed body offset.

    ``f_H = f_P + dw/dt x r + w x (w x r)``; angular velocity is the same at every point.

    Parameters
    ----------
    motion : VehicleMotion
        Motion at the reference point.
    offset_m : (3,) ndarray
        Head position relative to the reference point, vehicle axes [m].

    Returns
    -------
    motion : VehicleMotion
        Motion at the head.
    """
    r = np.asarray(offset_m, dtype=np.float64)
    w = motion.angular_rate
    if not np.any(r) or not np.any(w):
        return motion
    wdot = np.gradient(w, motion.time_s, axis=0) if w.shape[0] > 1 else np.zeros_like(w)
    f = motion.specific_force + np.cross(wdot, r) + np.cross(w, np.cross(w, r))
    return replace(motion, specific_force=f)


def piecewise_linear(breakpoints: list[tuple[float, float]], t: FloatArray) -> FloatArray:
    """Piecewise-linear signal through breakpoints; a repeated time is a step.

    At a step time the signal takes the later value. Before the first and after the last
    breakpoint it holds the end values.

    Parameters
    ----------
    breakpoints : list of (time, value)
        Times non-decreasing [s].
    t : (n,) ndarray
        Sample times [s].

    Returns
    -------
    values : (n,) ndarray
        Signal at ``t``.
    """
    times = np.array([b[0] for b in breakpoints], dtype=np.float64)
    vals = np.array([b[1] for b in breakpoints], dtype=np.float64)
    if np.any(np.diff(times) < 0):
        raise ValueError("breakpoint times must not decrease")
    idx = np.clip(np.searchsorted(times, t, side="right") - 1, 0, times.size - 1)
    nxt = np.minimum(idx + 1, times.size - 1)
    span = times[nxt] - times[idx]
    frac = np.where(span > 0, (t - times[idx]) / np.where(span > 0, span, 1.0), 0.0)
    return vals[idx] + np.clip(frac, 0.0, 1.0) * (vals[nxt] - vals[idx])


def _from_accelerations(name: str, description: str, t: FloatArray, ax: FloatArray, ay: FloatArray,
                        wz: FloatArray | None = None) -> VehicleMotion:
    f = np.column_stack([ax, ay, np.full_like(t, GRAVITY_M_S2)])
    w = np.zeros((t.size, 3))
    if wz is not None:
        w[:, 2] = wz
    return VehicleMotion(t, f, w, name, description)


def _grid(duration_s: float, dt_s: float) -> FloatArray:
    return np.round(np.arange(round(duration_s / dt_s) + 1) * dt_s, 9)


TM1_AX = [(0.0, 5.0), (5.0, 5.0), (14.0, 1.0), (15.0, 0.0), (16.0, 0.0)]
TM1_AY = [(0.0, 0.0), (11.0, 0.0), (14.0, 4.0), (15.0, 4.0), (16.0, 0.0)]


def thesis_motion_1(dt_s: float = 0.01) -> VehicleMotion:
    """The thesis's test motion 1: straight-line acceleration into a left curve (0-16 s).

    Parameters
    ----------
    dt_s : float
        Sample period [s].

    Returns
    -------
    motion : VehicleMotion
        a_x steps to 5 m/s^2 at 0 s, holds to 5 s, falls linearly to 1 at 14 s and 0 at 15 s;
        a_y rises linearly from 0 at 11 s to 4 at 14 s, holds to 15 s, falls to 0 at 16 s.
        No rotation (the thesis's vehicle canal responses are zero).
    """
    t = _grid(16.0, dt_s)
    return _from_accelerations("tm1", "thesis test motion 1 (acceleration into a left curve), section 3.5.1",
                               t, piecewise_linear(TM1_AX, t), piecewise_linear(TM1_AY, t))


def thesis_motion_2(dt_s: float = 0.01, *, lateral_sign: float = -1.0, lateral_start_s: float = 2.5,
                  duration_s: float = 15.0) -> VehicleMotion:
    """The thesis's test motion 2: heavy braking into a right curve.

    Parameters
    ----------
    dt_s : float
        Sample period [s].
    lateral_sign : float
        Sign of the lateral acceleration: -1 for a right turn with y to the left (the thesis
        prints +10 m/s^2; see the reference notes, section 8.2).
    lateral_start_s : float
        When the lateral rise begins (not stated; 2.5 s assumed).
    duration_s : float
        Total duration (not stated after 10.5 s; 15 s assumed).

    Returns
    -------
    motion : VehicleMotion
        a_x ramps 0 to -10 m/s^2 over 0.5-1.5 s, holds to 2.5 s, rises to 0 at 5 s and 2.5 at
        6 s, holds, and steps to 0 at 10.5 s; a_y rises to 10 (times the sign) at 3 s, holds to
        5 s, falls to 6 at 6 s, holds to 9.5 s and falls to 0 at 10.5 s.
    """
    t = _grid(duration_s, dt_s)
    ax = [(0.0, 0.0), (0.5, 0.0), (1.5, -10.0), (2.5, -10.0), (5.0, 0.0), (6.0, 2.5), (10.5, 2.5),
          (10.5, 0.0), (duration_s, 0.0)]
    s = lateral_sign
    ay = [(0.0, 0.0), (lateral_start_s, 0.0), (3.0, 10.0 * s), (5.0, 10.0 * s), (6.0, 6.0 * s), (9.5, 6.0 * s),
          (10.5, 0.0), (duration_s, 0.0)]
    return _from_accelerations("tm2", "thesis test motion 2 (heavy braking into a right curve), section 3.5.1",
                               t, piecewise_linear(ax, t), piecewise_linear(ay, t))


def combined_sequence(dt_s: float = 0.01) -> VehicleMotion:
    """Test motion 1, one second at rest, then test motion 2 (starting at 17 s).

    Parameters
    ----------
    dt_s : float
        Sample period [s].

    Returns
    -------
    motion : VehicleMotion
        32 s of motion.
    """
    m1 = thesis_motion_1(dt_s)
    m2 = thesis_motion_2(dt_s)
    t = _grid(32.0, dt_s)
    f = np.tile([0.0, 0.0, GRAVITY_M_S2], (t.size, 1))
    f[: m1.time_s.size] = m1.specific_force
    k2 = round(17.0 / dt_s)
    f[k2 : k2 + m2.time_s.size] = m2.specific_force
    return VehicleMotion(t, f, np.zeros((t.size, 3)), "combined",
                         "thesis combined sequence: test motion 1, rest 16-17 s, test motion 2 from 17 s")


def surge_step(amplitude_m_s2: float = 1.0, dt_s: float = 0.01, duration_s: float = 10.0) -> VehicleMotion:
    """A forward acceleration step at t = 0 (the thesis's Figure 3.8 case for 1 m/s^2).

    Parameters
    ----------
    amplitude_m_s2 : float
        Step height [m/s^2].
    dt_s : float
        Sample period [s].
    duration_s : float
        Duration [s].

    Returns
    -------
    motion : VehicleMotion
        Constant forward acceleration from the first sample.
    """
    t = _grid(duration_s, dt_s)
    return _from_accelerations("surge-step", f"{amplitude_m_s2:g} m/s^2 surge step at t = 0 (thesis Figure 3.8)",
                               t, np.full_like(t, amplitude_m_s2), np.zeros_like(t))


def braking(dt_s: float = 0.01) -> VehicleMotion:
    """0.8 g braking: ramp in 0.5 s at 1 s, hold 3 s, release in 0.5 s, 8 s in all.

    Parameters
    ----------
    dt_s : float
        Sample period [s].

    Returns
    -------
    motion : VehicleMotion
        Braking manoeuvre.
    """
    t = _grid(8.0, dt_s)
    a = -0.8 * 9.80665
    ax = piecewise_linear([(0.0, 0.0), (1.0, 0.0), (1.5, a), (4.5, a), (5.0, 0.0), (8.0, 0.0)], t)
    return _from_accelerations("braking", "0.8 g braking, 0.5 s ramps, 3 s hold", t, ax, np.zeros_like(t))


def lane_change(dt_s: float = 0.01, *, speed_m_s: float = 20.0, peak_m_s2: float = 4.0) -> VehicleMotion:
    """Double lane change: one full sine of lateral acceleration out, one back (ISO 3888 style).

    Parameters
    ----------
    dt_s : float
        Sample period [s].
    speed_m_s : float
        Constant forward speed; the yaw rate is ``a_y / speed``.
    peak_m_s2 : float
        Peak lateral acceleration [m/s^2].

    Returns
    -------
    motion : VehicleMotion
        10 s with the manoeuvre between 1 and 7.5 s.
    """
    t = _grid(10.0, dt_s)
    ay = np.zeros_like(t)
    for start, sign in ((1.0, 1.0), (5.0, -1.0)):
        m = (t >= start) & (t <= start + 2.5)
        ay[m] = sign * peak_m_s2 * np.sin(2 * np.pi * (t[m] - start) / 2.5)
    return _from_accelerations("lane-change", f"double lane change at {speed_m_s:g} m/s, {peak_m_s2:g} m/s^2 peak",
                               t, np.zeros_like(t), ay, ay / speed_m_s)


def lateral_sines(dt_s: float = 0.01, *, amplitude_m_s2: float = 2.0) -> VehicleMotion:
    """Lateral sines at 0.1, 0.5 and 1 Hz, two periods each (0.5 Hz and 1 Hz: four), no rotation.

    Parameters
    ----------
    dt_s : float
        Sample period [s].
    amplitude_m_s2 : float
        Amplitude [m/s^2].

    Returns
    -------
    motion : VehicleMotion
        Concatenated sine segments with 1 s rests.
    """
    segs = [(0.1, 20.0), (0.5, 8.0), (1.0, 4.0)]
    duration = 1.0 + sum(d + 1.0 for _, d in segs)
    t = _grid(duration, dt_s)
    ay = np.zeros_like(t)
    start = 1.0
    for f_hz, d in segs:
        m = (t >= start) & (t < start + d)
        ay[m] = amplitude_m_s2 * np.sin(2 * np.pi * f_hz * (t[m] - start))
        start += d + 1.0
    return _from_accelerations("lateral-sines", f"lateral sines 0.1/0.5/1 Hz at {amplitude_m_s2:g} m/s^2",
                               t, np.zeros_like(t), ay)


def slalom(dt_s: float = 0.01, *, speed_m_s: float = 15.0, peak_m_s2: float = 5.0, period_s: float = 2.5) -> VehicleMotion:
    """Slalom: sinusoidal lateral acceleration with the matching yaw rate, 20 s.

    Parameters
    ----------
    dt_s : float
        Sample period [s].
    speed_m_s : float
        Forward speed; yaw rate is ``a_y / speed``.
    peak_m_s2 : float
        Peak lateral acceleration [m/s^2].
    period_s : float
        Period of one left-right cycle [s].

    Returns
    -------
    motion : VehicleMotion
        Slalom with smooth 2 s ramps in and out.
    """
    t = _grid(20.0, dt_s)
    env = np.clip(np.minimum(t, 20.0 - t) / 2.0, 0.0, 1.0)
    ay = peak_m_s2 * env * np.sin(2 * np.pi * t / period_s)
    return _from_accelerations("slalom", f"slalom at {speed_m_s:g} m/s, {peak_m_s2:g} m/s^2, {period_s:g} s period",
                               t, np.zeros_like(t), ay, ay / speed_m_s)


def long_drive(duration_s: float = 600.0, dt_s: float = 0.01, seed: int = 0) -> VehicleMotion:
    """A synthetic drive of random accelerations, brakings and curves (for benchmarks).

    Parameters
    ----------
    duration_s : float
        Duration [s].
    dt_s : float
        Sample period [s].
    seed : int
        Random seed (deterministic for a given seed).

    Returns
    -------
    motion : VehicleMotion
        Smooth piecewise-linear accelerations with yaw rate at 20 m/s: a_x in -3.6..2.7 m/s^2 and
        a_y in -4.5..4.5 m/s^2 at knots every 2 s. The knots are bounded, so a longer drive only
        meets more of the same combinations: the default cueing keeps every one inside the
        platform's limits (at +-4 and +-5 m/s^2 a 30-minute drive once asked 1678.5 N of a leg
        rated for 1676 N).
    """
    rng = np.random.default_rng(seed)
    t = _grid(duration_s, dt_s)
    knots = np.arange(0.0, duration_s + 2.0, 2.0)
    ax = piecewise_linear(list(zip(knots, 0.9 * rng.uniform(-4.0, 3.0, knots.size), strict=True)), t)
    ay = piecewise_linear(list(zip(knots, 0.9 * rng.uniform(-5.0, 5.0, knots.size), strict=True)), t)
    return _from_accelerations("long-drive", f"synthetic {duration_s:g} s drive, seed {seed}", t, ax, ay, ay / 20.0)


STANDARD_MOTIONS = {
    "tm1": thesis_motion_1,
    "tm2": thesis_motion_2,
    "combined": combined_sequence,
    "surge-step": surge_step,
    "braking": braking,
    "lane-change": lane_change,
    "lateral-sines": lateral_sines,
    "slalom": slalom,
}
