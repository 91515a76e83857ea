"""The simulated platform: six servo axes of the tuning model, their loads, and direct kinematics.

This is the "platform model" of the thesis's Table 3.2: a commanded pose goes through inverse
kinematics to encoder counts, is interpolated to the servo rate as the card's contour would do,
and drives six :class:`~yterm_gen.servo.model.AxisSimulator` axes (card PID, DAC clip, motor,
screw, reflected load) under the platform's inverse-dynamics load torques
(:class:`~yterm_gen.servo.load.PlatformLoad`). The quantised encoder readings go back through
direct kinematics to the pose the passenger actually feels.

It serves two purposes: the Sensor-State Controller in cascade loops closes its loop on it
(``cueing.ssc.Plant``), and ``simulate --platform-model`` scores every algorithm on the motion
the platform would actually make.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from kinematics import leg_lengths, rpy_to_matrix
from kinematics.fk import newton_solve
from kinematics.rotation import matrix_to_rpy
from yterm_gen.card import CardProfile
from yterm_gen.errors import InputError
from yterm_gen.platform import Platform
from yterm_gen.servo.load import PlatformLoad
from yterm_gen.servo.model import AxisSimulator, CardGains, axis_parameters

FloatArray = NDArray[np.float64]


class ServoPlatform:
    """The platform stepped at the cueing rate, with the servo loops inside.

    Parameters
    ----------
    platform : Platform
        Geometry, encoder, actuators, masses.
    profile : CardProfile
        Servo sample period, DAC, gain scale.
    gains : CardGains
        Card gains of every axis.
    step_s : float
        Cueing sample period; a whole number of servo periods.
    passenger : str
        Passenger case of the load (``min``, ``nominal``, ``max``).
    equivalent_mass_kg : float
        Leg mass carried in each axis's inertia (the emulator's default).
    load_period_samples : int
        Servo samples between load updates.
    """

    def __init__(self, platform: Platform, profile: CardProfile, gains: CardGains, step_s: float, *,
                 passenger: str = "max", equivalent_mass_kg: float = 45.0, load_period_samples: int = 10) -> None:
        self.platform = platform
        self.T = float(profile["servo.sample_period"])
        self.step_s = float(step_s)
        if not step_s >= self.T:
            raise InputError(f"the cueing period {step_s * 1e3:g} ms is shorter than the servo period "
                             f"({self.T * 1e3:g} ms)")
        self.gains = gains
        self.params = axis_parameters(platform, profile)
        self.m_eq = equivalent_mass_kg
        self.passenger = passenger
        self.load_period = load_period_samples
        geom = platform.geometry
        self._home_counts = platform.encoder.to_counts(leg_lengths(geom.home_pose, geom))[0]
        self.reset()

    def reset(self) -> None:
        """Back to the neutral pose at rest."""
        geom = self.platform.geometry
        self.axes = [AxisSimulator(self.gains, self.params, self.m_eq) for _ in range(6)]
        self.load = PlatformLoad(self.platform, self.passenger, self.load_period, self.T, self.m_eq)
        self._cmd = self._home_counts.copy()
        self._torque = np.zeros(6)
        self._n = 0
        self._k = 0
        self._t = geom.home_pose[None, :3].copy()
        self._R = rpy_to_matrix(geom.home_pose[None, 3:])
        self.peak_error_counts = 0.0

    def step(self, pose: FloatArray) -> FloatArray:
        """Command a pose for the next cueing period; the pose reached at its end.

        Parameters
        ----------
        pose : (6,) ndarray
            Commanded top-platform pose [m, m, m, rad, rad, rad].

        Returns
        -------
        pose : (6,) ndarray
            Pose from the encoder readings through direct kinematics.
        """
        geom = self.platform.geometry
        target = self.platform.encoder.to_counts(leg_lengths(np.asarray(pose, dtype=np.float64)[None], geom))[0]
        start = self._cmd
        # The servo samples that fall in this cueing period (10 ms is 10.24 samples of 976.5625 us):
        # each commands the pose interpolated at its own time.
        t0 = self._k * self.step_s
        self._k += 1
        while (self._n + 1) * self.T <= self._k * self.step_s + 1e-12:
            c = start + (target - start) * (((self._n + 1) * self.T - t0) / self.step_s)
            if self._n % self.load_period == 0:
                self._torque = self.load.update(c)
            self._n += 1
            rel = c - self._home_counts
            for k, ax in enumerate(self.axes):
                e, _ = ax.step(float(rel[k]), float(self._torque[k]))
                self.peak_error_counts = max(self.peak_error_counts, abs(e))
        self._cmd = target
        counts = self._home_counts + np.array([ax.counts for ax in self.axes], dtype=np.float64)
        L = self.platform.encoder.to_lengths(counts[None])
        self._t, self._R, _, _, _ = newton_solve(L, geom, self._t, self._R, tol_m=1e-10, max_iter=6)
        return np.concatenate([self._t[0], matrix_to_rpy(self._R)[0]])

    def respond(self, poses: FloatArray) -> FloatArray:
        """The poses reached, sample by sample, for a commanded trajectory (from rest at neutral).

        Parameters
        ----------
        poses : (n, 6) ndarray
            Commanded poses at the cueing rate.

        Returns
        -------
        actual : (n, 6) ndarray
            Poses reached at the end of each period.
        """
        self.reset()
        return np.array([self.step(p) for p in poses])
