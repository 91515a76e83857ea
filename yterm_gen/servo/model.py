"""One actuator axis: the card's digital PID, DAC, amplifier, motor, screw, load and encoder.

Every parameter comes from the platform file and the card profile (:func:`axis_parameters`).
The same model serves the robust tuning (``ytgen tune``) and the card emulator.

Signal chain, per servo sample T:

    error e [counts] -> card filter D(z) [DAC LSB] -> DAC (16 bit, clipped at +-TL) [V]
    -> amplifier in torque mode [N m per V] -> motor + screw + load: J dw/dt = tau - c w - tau_load
    -> angle [rad] -> encoder [counts] (quantised)

The card filter is the Galil form ``D(z) = K (z - A)/z + C z/(z - 1)`` with ``K = g (KP + KD)``,
``A = KD / (KP + KD)``, ``C = g KI / 8`` (g is the profile's gain scale: 4 on the 16-bit family,
which gives C = KI/2). Its continuous equivalent is ``P + D s + I/s`` with ``P = g KP``,
``D = g T KD``, ``I = C/T``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from yterm_gen.card import CardProfile
from yterm_gen.platform import Platform

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]


@dataclass(frozen=True)
class AxisParameters:
    """Physical parameters of one axis (SI), with where the uncertain ones came from.

    Attributes
    ----------
    sample_period_s : float
        Servo sample period T.
    gain_scale : float
        Card filter scale g.
    dac_v_per_lsb : float
        DAC gain [V per LSB].
    dac_lsb_max : float
        Largest DAC code magnitude.
    torque_per_volt : float
        Amplifier and motor: torque per DAC volt [N m / V].
    torque_per_volt_note : str
        How it was read from the amplifier gain's unit.
    rotor_inertia, screw_inertia : float
        [kg m^2].
    friction : float
        Viscous friction at the motor shaft [N m s / rad].
    lead_m : float
        Screw lead [m / rev].
    counts_per_rad : float
        Encoder counts per motor radian.
    torque_limit_v : float
        DAC clip [V] (the card's TL).
    coulomb_friction : float
        Coulomb (dry) friction at the motor shaft [N m]; 0 until identified.
    current_torque_limit : float
        The torque at the amplifier's current limit, ``Kt x current limit`` [N m].
    amplifier_bandwidth_hz : float
        The amplifier's current-loop bandwidth [Hz], a first-order lag on the torque; infinite
        for an ideal amplifier.
    delay_samples : int
        Whole servo samples from the DAC code to the torque, beyond the one-sample hold.
    """

    sample_period_s: float
    gain_scale: float
    dac_v_per_lsb: float
    dac_lsb_max: float
    torque_per_volt: float
    torque_per_volt_note: str
    rotor_inertia: float
    screw_inertia: float
    friction: float
    lead_m: float
    counts_per_rad: float
    torque_limit_v: float
    coulomb_friction: float = 0.0
    current_torque_limit: float = math.inf
    amplifier_bandwidth_hz: float = math.inf
    delay_samples: int = 0

    def inertia(self, load_mass_kg: float | FloatArray) -> float | FloatArray:
        """Total inertia at the motor shaft for a load mass on the leg [kg m^2]."""
        return self.rotor_inertia + self.screw_inertia + load_mass_kg * (self.lead_m / (2.0 * math.pi)) ** 2

    @property
    def torque_per_lsb(self) -> float:
        """Motor torque per DAC LSB [N m]."""
        return self.dac_v_per_lsb * self.torque_per_volt


def axis_parameters(platform: Platform, profile: CardProfile, torque_limit_v: float | None = None) -> AxisParameters:
    """The axis model of a platform on a card.

    The amplifier gain is read in the unit the platform file states: ``A/V`` is multiplied by the
    motor's torque constant, ``N*m/V`` is taken as torque per volt directly.

    Parameters
    ----------
    platform : Platform
        Motor, screw and amplifier data.
    profile : CardProfile
        Sample period, gain scale, DAC.
    torque_limit_v : float, optional
        DAC clip; the profile's maximum when omitted.

    Returns
    -------
    params : AxisParameters
        The axis.
    """
    gain = float(platform.amplifier_gain.value)
    unit = platform.amplifier_gain.given_unit
    if unit == "A/V":
        tpv = gain * platform.motor_torque_constant_n_m_a
        note = (f"{gain:g} A/V x Kt {platform.motor_torque_constant_n_m_a:g} N m/A "
                f"({platform.amplifier_gain.status}; if the gain is really N m/V the plant gain is "
                f"{1.0 / platform.motor_torque_constant_n_m_a:.2f} times higher)")
    else:
        tpv = gain
        note = f"{gain:g} N m/V ({platform.amplifier_gain.status})"
    a = platform.actuator
    bits = profile["servo.dac_bits"]
    rng = profile["servo.dac_range_v"]
    return AxisParameters(
        sample_period_s=profile["servo.sample_period"],
        gain_scale=profile["servo.gain_scale"],
        dac_v_per_lsb=2.0 * rng / 2**bits,
        dac_lsb_max=2 ** (bits - 1) - 1,
        torque_per_volt=tpv,
        torque_per_volt_note=note,
        rotor_inertia=a.rotor_inertia_kg_m2,
        screw_inertia=a.screw_inertia_kg_m2,
        friction=a.viscous_friction_n_m_s,
        lead_m=a.lead_m,
        counts_per_rad=platform.encoder.counts_per_rev / (2.0 * math.pi),
        torque_limit_v=profile["servo.torque_limit_max_v"] if torque_limit_v is None else torque_limit_v,
        coulomb_friction=platform.coulomb_friction_n_m,
        current_torque_limit=platform.motor_torque_constant_n_m_a * platform.amplifier_current_limit_a,
        amplifier_bandwidth_hz=platform.amplifier_bandwidth_hz,
        delay_samples=round(platform.amplifier_delay_s / profile["servo.sample_period"]),
    )


class UnitProblem(NamedTuple):
    """Gains that cannot be card units (:meth:`CardGains.unit_problem`)."""

    message: str
    #: The card-unit KD probably meant (the thesis's conversion, K_D / 1 ms), if one is.
    kd: float | None


@dataclass(frozen=True)
class CardGains:
    """Card-unit filter gains (as typed at the card: ``KP 12.9``)."""

    kp: float
    kd: float
    ki: float = 0.0

    def filter(self, params: AxisParameters) -> tuple[float, float, float]:
        """``K, A, C`` of ``D(z) = K (z - A)/z + C z/(z - 1)`` (C from ``g KI / 8``)."""
        s = self.kp + self.kd
        if s <= 0:
            raise ValueError("KP + KD must be positive")
        return params.gain_scale * s, self.kd / s, params.gain_scale * self.ki / 8.0

    def continuous(self, params: AxisParameters) -> tuple[float, float, float]:
        """``P`` [LSB/count], ``D`` [LSB s/count], ``I`` [LSB/(count s)] of the equivalent PID."""
        g, T = params.gain_scale, params.sample_period_s
        return g * self.kp, g * T * self.kd, g * self.ki / (8.0 * T)

    def unit_problem(self, profile: CardProfile) -> UnitProblem | None:
        """Why these cannot be card-unit gains, naming the unit probably meant; None when plausible.

        Card units (as typed at the card): KP per count, KD per count per servo sample. The
        thesis's own units put K_D in seconds (0.29 for the card's KD 290): a KD between 0 and 1
        with a KP above 1 is a derivative time typed for a derivative gain, and the card would run
        the axis with almost no damping (a KD of 0, no derivative action, is left alone).

        Parameters
        ----------
        profile : CardProfile
            The card's gain ranges (``servo.kp_max``, ``servo.kd_max``) and sample period.

        Returns
        -------
        problem : UnitProblem or None
            The sentence, and the card-unit KD probably meant (None for gains beyond the ranges).
        """
        kp_max, kd_max, period = profile["servo.kp_max"], profile["servo.kd_max"], profile["servo.sample_period"]
        if self.kp > kp_max or self.kd > kd_max:
            return UnitProblem(f"KP {self.kp:g}, KD {self.kd:g} exceed the card's ranges (KP <= {kp_max:g}, "
                               f"KD <= {kd_max:g}); card units are expected", None)
        if 0.0 < self.kd < 1.0 <= self.kp:
            return UnitProblem(f"KD {self.kd:g} with KP {self.kp:g} looks like the thesis's units (K_D in seconds): in "
                               f"card units KD = K_D / T = {self.kd / period:.4g} at T = {period * 1e6:.4g} us (the "
                               f"thesis used K_D / 1 ms = {self.kd * 1000:.4g})", self.kd * 1000)
        return None

    @staticmethod
    def from_continuous(p: float, d: float, params: AxisParameters, i: float = 0.0) -> CardGains:
        """Card gains for a continuous PID in LSB/count (the inverse of :meth:`continuous`)."""
        g, T = params.gain_scale, params.sample_period_s
        return CardGains(p / g, d / (g * T), 8.0 * T * i / g)


def plant(params: AxisParameters, load_mass_kg: float | FloatArray, s: ComplexArray) -> ComplexArray:
    """Torque to encoder counts, ``K_E / (s (J s + c))``.

    Parameters
    ----------
    params : AxisParameters
        The axis.
    load_mass_kg : float or ndarray
        Load mass(es) on the leg [kg]; broadcast against ``s``.
    s : ndarray of complex
        Complex frequencies.

    Returns
    -------
    P : ndarray of complex
        Response [counts per N m].
    """
    J = params.inertia(load_mass_kg)
    return params.counts_per_rad / (s * (J * s + params.friction))


def controller(gains: CardGains, params: AxisParameters, s: ComplexArray) -> ComplexArray:
    """Continuous controller from counts of error to motor torque: ``K_DAC K_tpv (P + D s + I/s)``.

    Parameters
    ----------
    gains : CardGains
        Card gains.
    params : AxisParameters
        The axis.
    s : ndarray of complex
        Complex frequencies.

    Returns
    -------
    C : ndarray of complex
        Response [N m per count].
    """
    p, d, i = gains.continuous(params)
    return params.torque_per_lsb * (p + d * s + (i / s if i else 0.0))


def filter_z(gains: CardGains, params: AxisParameters, z: ComplexArray) -> ComplexArray:
    """The card's digital filter ``D(z)`` [LSB per count]."""
    K, A, C = gains.filter(params)
    out = K * (z - A) / z
    if C:
        out = out + C * z / (z - 1.0)
    return out


def discrete_loop_poles(gains: CardGains, params: AxisParameters, load_mass_kg: float, extra_delay: int = 0) -> ComplexArray:
    """Closed-loop poles of the sampled loop: card filter, ZOH, plant, optional extra delay.

    The plant ``K_E / (s (J s + c))`` under a zero-order hold is, with ``a = c/J`` and
    ``q = exp(-a T)``, ``G(z) = (K_E / c) [ (T - (1 - q)/a) z + ((1 - q)/a - T q) ] / ((z - 1)(z - q))``.

    Parameters
    ----------
    gains : CardGains
        Card gains.
    params : AxisParameters
        The axis.
    load_mass_kg : float
        Load mass [kg].
    extra_delay : int
        Additional samples of delay (computation, amplifier).

    Returns
    -------
    poles : ndarray of complex
        Roots of the characteristic polynomial.
    """
    T = params.sample_period_s
    J = float(params.inertia(load_mass_kg))
    c = params.friction
    a = c / J
    q = math.exp(-a * T)
    kg = params.counts_per_rad / c * params.torque_per_lsb
    b1 = kg * (T - (1.0 - q) / a)
    b0 = kg * ((1.0 - q) / a - T * q)
    num_g = np.array([b1, b0])
    den_g = np.polymul([1.0, -1.0], [1.0, -q])
    K, A, C = gains.filter(params)
    if C:
        # D(z) = K (z - A)/z + C z/(z - 1) = [K (z - A)(z - 1) + C z^2] / (z (z - 1))
        num_d = np.polyadd(K * np.polymul([1.0, -A], [1.0, -1.0]), [C, 0.0, 0.0])
        den_d = np.array([1.0, -1.0, 0.0])
    else:
        num_d = K * np.array([1.0, -A])
        den_d = np.array([1.0, 0.0])
    num = np.polymul(num_d, num_g)
    den = np.polymul(np.polymul(den_d, den_g), np.concatenate([[1.0], np.zeros(extra_delay)]))
    char = np.polyadd(den, np.concatenate([np.zeros(den.size - num.size), num]))
    return np.roots(char)


class AxisSimulator:
    """The axis stepped at the servo period: card filter, DAC with clip, ZOH torque, exact mechanics.

    Parameters
    ----------
    gains : CardGains
        Card gains.
    params : AxisParameters
        The axis.
    load_mass_kg : float
        Load mass on the leg [kg] (reflected into the inertia).
    extra_delay : int, optional
        Samples between the filter output and the torque (computation delay); the parameters'
        ``delay_samples`` when omitted.
    """

    def __init__(self, gains: CardGains, params: AxisParameters, load_mass_kg: float,
                 extra_delay: int | None = None) -> None:
        if extra_delay is None:
            extra_delay = params.delay_samples
        self.p = params
        self.K, self.A, self.C = gains.filter(params)
        self.J = float(params.inertia(load_mass_kg))
        a = params.friction / self.J
        T = params.sample_period_s
        self._q = math.exp(-a * T)
        self._a = a
        self.angle = 0.0
        self.speed = 0.0
        self._e_prev = 0.0
        self._integral = 0.0
        self._queue = [0.0] * extra_delay
        self.clip_lsb = min(params.dac_lsb_max, params.torque_limit_v / params.dac_v_per_lsb)
        # The amplifier: its current limit, and its bandwidth as a first-order lag per sample.
        self._tau_max = params.current_torque_limit
        bw = params.amplifier_bandwidth_hz
        self._lag = 1.0 if not math.isfinite(bw) else 1.0 - math.exp(-2.0 * math.pi * bw * T)
        self._tau = 0.0

    @property
    def counts(self) -> int:
        """Encoder reading (quantised)."""
        return math.floor(self.angle * self.p.counts_per_rad + 0.5)

    def step(self, command_counts: float, load_torque_n_m: float = 0.0) -> tuple[float, float]:
        """Advance one servo sample.

        Parameters
        ----------
        command_counts : float
            Commanded position for this sample [counts].
        load_torque_n_m : float
            External torque opposing the motor over the sample [N m].

        Returns
        -------
        error, dac_lsb : float
            Position error used by the filter [counts] and the DAC output [LSB].
        """
        e = command_counts - self.counts
        self._integral += e
        u = self.K * (e - self.A * self._e_prev) + self.C * self._integral
        self._e_prev = e
        u = max(-self.clip_lsb, min(self.clip_lsb, u))
        u = float(round(u))
        if self._queue:
            self._queue.append(u)
            u_applied = self._queue.pop(0)
        else:
            u_applied = u
        self._advance(self._amplifier(u_applied * self.p.torque_per_lsb) - load_torque_n_m)
        return e, u

    def _amplifier(self, torque: float) -> float:
        """The motor torque the amplifier delivers for a commanded one: clipped at its current
        limit, lagged by its bandwidth (exactly the command for an ideal amplifier)."""
        torque = max(-self._tau_max, min(self._tau_max, torque))
        if self._lag < 1.0:
            torque = self._tau + self._lag * (torque - self._tau)
        self._tau = torque
        return torque

    def coast(self, load_torque_n_m: float = 0.0) -> None:
        """Advance one sample with the motor off: only the load turns the screw (it back-drives).

        The filter's memory is cleared, as the card does when the servo is switched on again.
        """
        self._e_prev = 0.0
        self._integral = 0.0
        self._queue = [0.0] * len(self._queue)
        self._tau = 0.0
        self._advance(-load_torque_n_m)

    def _advance(self, tau: float) -> None:
        # Exact solution of J w' = tau - c w (- Coulomb friction) over one sample with constant tau.
        T = self.p.sample_period_s
        w0 = self.speed
        dry = self.p.coulomb_friction
        if dry > 0.0:
            if w0 == 0.0 and abs(tau) <= dry:
                return  # stuck: the torque does not break the dry friction
            tau -= math.copysign(dry, w0 if w0 != 0.0 else tau)
        w_inf = tau / self.p.friction
        w1 = w_inf + (w0 - w_inf) * self._q
        if dry > 0.0 and w0 != 0.0 and w1 * w0 < 0.0:
            # The shaft stops inside the sample (friction opposes motion, it cannot reverse it):
            # advance to the instant the speed reaches 0 and stick there.
            t_stop = -math.log(-w_inf / (w0 - w_inf)) / self._a
            self.angle += w_inf * t_stop + (w0 - w_inf) * (1.0 - math.exp(-self._a * t_stop)) / self._a
            self.speed = 0.0
            return
        self.speed = w1
        self.angle += w_inf * T + (w0 - w_inf) * (1.0 - self._q) / self._a


def with_torque_limit(params: AxisParameters, volts: float) -> AxisParameters:
    """A copy with another DAC clip."""
    return replace(params, torque_limit_v=volts)


def amplifier_torque_per_volt(platform: Platform) -> dict[str, float]:
    """Motor torque per DAC volt under both readings of the amplifier gain's unit [N m / V].

    Parameters
    ----------
    platform : Platform
        Amplifier gain and motor torque constant.

    Returns
    -------
    per_volt : dict
        ``{"N*m/V": gain, "A/V": gain * Kt}``; only the stated reading once the gain is measured
        or identified (``ytgen identify`` decides the unit).
    """
    gain = float(platform.amplifier_gain.value)
    both = {"N*m/V": gain, "A/V": gain * platform.motor_torque_constant_n_m_a}
    if platform.amplifier_gain.status in ("measured", "identified"):
        unit = platform.amplifier_gain.given_unit
        return {unit: both[unit]}
    return both


def torque_limit(platform: Platform, profile: CardProfile) -> tuple[float, str]:
    """TL [V]: the DAC voltage of the peak actuator force, read with the conservative amplifier scaling.

    The larger torque-per-volt reading is used, so that neither reading lets a leg exceed its
    peak force rating (or the motor its peak torque).

    Parameters
    ----------
    platform : Platform
        Actuator ratings, amplifier, motor.
    profile : CardProfile
        TL resolution and maximum.

    Returns
    -------
    tl : float
        Torque limit [V], rounded down to the card's resolution.
    note : str
        How it was chosen (for the manifest).
    """
    a = platform.actuator
    torque_for_force = a.force_peak_n / (a.radians_per_metre * a.efficiency)
    torque = min(torque_for_force, a.motor_peak_torque_n_m)
    per_volt = max(amplifier_torque_per_volt(platform).values())
    res = profile["servo.torque_limit_resolution_v"]
    tl = min(math.floor(torque / per_volt / res) * res, profile["servo.torque_limit_max_v"])
    gain = float(platform.amplifier_gain.value)
    note = (f"{torque:.3f} N m (min of peak force {a.force_peak_n:g} N and motor peak torque) at "
            f"{per_volt:.3f} N m/V, the larger reading of amplifier gain {gain:g} "
            f"({platform.amplifier_gain.given_unit}, {platform.amplifier_gain.status})")
    return round(tl, 4), note


def drive_forces(platform: Platform, tl_v: float) -> dict[str, float]:
    """Leg force the drive gives at a torque limit, under both readings of the amplifier gain [N].

    Parameters
    ----------
    platform : Platform
        Amplifier, motor, screw.
    tl_v : float
        Torque limit (DAC clip) [V].

    Returns
    -------
    force : dict
        Per reading (``"N*m/V"``, ``"A/V"``), the leg force at full torque.
    """
    a = platform.actuator
    return {k: tl_v * v * a.radians_per_metre * a.efficiency for k, v in amplifier_torque_per_volt(platform).items()}
