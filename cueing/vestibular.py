"""Vestibular sensor models: otoliths and semicircular canals per head axis.

Otolith input is specific force at the head [m/s^2], head axes, **minus the 1 g at rest**:
the models output the *modulation* about the resting response, so a level head at rest reads 0.
Canal input is angular velocity of the head [rad/s], head axes (equivalent to the angular
acceleration form divided by s). Outputs are in the model's unit (spikes/s for afferent firing
rate models, dimensionless for perception models).

Forms:

* otolith ``K (ta s + 1) / ((tl s + 1)(ts s + 1))``;
* canal ``K tl ta s^2 (tlead s + 1) / ((tl s + 1)(ts s + 1)(ta s + 1))`` (K is the mid-band gain).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from cueing.filters import ZPK, FilterBank, discretize, sosfilt_causal

FloatArray = NDArray[np.float64]

GRAVITY_M_S2 = 9.81
#: Specific force of a level head at rest, head axes [m/s^2].
REST_SPECIFIC_FORCE = np.array([0.0, 0.0, GRAVITY_M_S2])
CHANNELS = ("oto_x", "oto_y", "oto_z", "scc_x", "scc_y", "scc_z")


def otolith_tf(gain: float, tau_a_s: float, tau_l_s: float, tau_s_s: float) -> ZPK:
    """Otolith transfer function ``K (ta s + 1) / ((tl s + 1)(ts s + 1))``.

    Parameters
    ----------
    gain : float
        Static gain K [output unit per m/s^2].
    tau_a_s, tau_l_s, tau_s_s : float
        Lead, long and short time constants [s].

    Returns
    -------
    tf : ZPK
        Specific force [m/s^2] to output.
    """
    if min(tau_a_s, tau_l_s, tau_s_s) <= 0:
        raise ValueError("otolith time constants must be positive")
    return ZPK([-1.0 / tau_a_s], [-1.0 / tau_l_s, -1.0 / tau_s_s], gain * tau_a_s / (tau_l_s * tau_s_s))


def canal_tf(gain: float, tau_l_s: float, tau_s_s: float, tau_a_s: float, tau_lead_s: float = 0.0) -> ZPK:
    """Canal transfer function from angular velocity, with adaptation and optional lead.

    ``K tl ta s^2 (tlead s + 1) / ((tl s + 1)(ts s + 1)(ta s + 1))``.

    Parameters
    ----------
    gain : float
        Mid-band gain K [output unit per rad/s].
    tau_l_s, tau_s_s, tau_a_s : float
        Long (cupula), short and adaptation time constants [s].
    tau_lead_s : float
        Lead time constant [s]; 0 for none.

    Returns
    -------
    tf : ZPK
        Angular velocity [rad/s] to output.
    """
    if min(tau_l_s, tau_s_s, tau_a_s) <= 0 or tau_lead_s < 0:
        raise ValueError("canal time constants must be positive (lead may be 0)")
    poles = [-1.0 / tau_l_s, -1.0 / tau_s_s, -1.0 / tau_a_s]
    if tau_lead_s > 0:
        return ZPK([0.0, 0.0, -1.0 / tau_lead_s], poles, gain * tau_lead_s / tau_s_s)
    return ZPK([0.0, 0.0], poles, gain / tau_s_s)


@dataclass(frozen=True)
class VestibularModel:
    """Six organ-axis transfer functions with thresholds and margins.

    Attributes
    ----------
    name : str
        Short name of the parameter set.
    otolith : tuple of 3 ZPK
        x, y, z otolith models (specific force modulation [m/s^2] to output).
    canal : tuple of 3 ZPK
        x, y, z canal models (angular velocity [rad/s] to output).
    output_unit : str
        ``"spikes/s"`` or ``"1"``.
    threshold_otolith_m_s2 : (3,) ndarray
        Psychophysical detection thresholds per axis [m/s^2].
    threshold_canal_rad_s : (3,) ndarray
        Psychophysical detection thresholds per axis [rad/s].
    margin_otolith, margin_canal : float
        Preset acceptable margins in the output unit (the thesis's 0.9 and 4.001 spikes/s).
    """

    name: str
    otolith: tuple[ZPK, ZPK, ZPK]
    canal: tuple[ZPK, ZPK, ZPK]
    output_unit: str
    threshold_otolith_m_s2: FloatArray
    threshold_canal_rad_s: FloatArray
    margin_otolith: float
    margin_canal: float

    def band_gains(self) -> tuple[FloatArray, FloatArray]:
        """Gains used to relate thresholds and margins.

        Returns
        -------
        otolith, canal : (3,) ndarray
            ``|H(j 1 rad/s)|`` of each otolith, and the canal gain at 1 rad/s.
        """
        w = np.array([1.0])
        oto = np.array([abs(h.freqresp(w)[0]) for h in self.otolith])
        scc = np.array([abs(h.freqresp(w)[0]) for h in self.canal])
        return oto, scc

    def derived_margins(self) -> tuple[FloatArray, FloatArray]:
        """Margins implied by the psychophysical thresholds through this model.

        Returns
        -------
        otolith, canal : (3,) ndarray
            Threshold times band gain, per axis, in the output unit.
        """
        oto, scc = self.band_gains()
        return self.threshold_otolith_m_s2 * oto, self.threshold_canal_rad_s * scc

    def implied_thresholds(self, margin_otolith: float, margin_canal: float) -> tuple[FloatArray, FloatArray]:
        """Stimulus thresholds that given margins mean through this model.

        Parameters
        ----------
        margin_otolith, margin_canal : float
            Margins in the output unit.

        Returns
        -------
        otolith_m_s2, canal_rad_s : (3,) ndarray
            Margin divided by band gain, per axis.
        """
        oto, scc = self.band_gains()
        return margin_otolith / oto, margin_canal / scc


#: Plausible ranges of detection thresholds (reference notes, section 6).
OTOLITH_THRESHOLD_RANGE_M_S2 = (0.05, 0.3)
CANAL_THRESHOLD_RANGE_RAD_S = (np.radians(1.0), np.radians(4.0))


def margin_warnings(model: VestibularModel, margin_otolith: float | FloatArray,
                    margin_canal: float | FloatArray) -> list[str]:
    """Warnings where margins imply detection thresholds outside the plausible ranges.

    Parameters
    ----------
    model : VestibularModel
        The model the margins are applied to.
    margin_otolith, margin_canal : float or (3,) ndarray
        Margins in the model's output unit (one, or per axis).

    Returns
    -------
    warnings : list of str
        One sentence per organ whose implied threshold leaves its range; empty when consistent.
    """
    out = []
    oto, scc = model.implied_thresholds(margin_otolith, margin_canal)
    lo, hi = OTOLITH_THRESHOLD_RANGE_M_S2
    if np.any(oto < lo) or np.any(oto > hi):
        out.append(f"otolith margin {_shown(margin_otolith)} {model.output_unit} means a threshold of "
                   f"{', '.join(f'{v:.3g}' for v in oto)} m/s^2 (x, y, z) with model {model.name}; "
                   f"plausible thresholds are {lo:g}..{hi:g} m/s^2")
    lo, hi = CANAL_THRESHOLD_RANGE_RAD_S
    if np.any(scc < lo) or np.any(scc > hi):
        out.append(f"canal margin {_shown(margin_canal)} {model.output_unit} means a threshold of "
                   f"{', '.join(f'{np.degrees(v):.3g}' for v in scc)} deg/s (x, y, z) with model {model.name}; "
                   f"plausible thresholds are {np.degrees(lo):g}..{np.degrees(hi):g} deg/s")
    return out


def _shown(margin: float | FloatArray) -> str:
    """A margin as text: one number when it is the same on every axis, else x, y, z."""
    m = np.atleast_1d(np.asarray(margin, dtype=np.float64))
    return f"{m[0]:g}" if np.all(m == m[0]) else "(" + ", ".join(f"{v:.3g}" for v in m) + ")"


def sensor_states(model: VestibularModel, specific_force: FloatArray, angular_rate: FloatArray,
                  dt_s: float) -> FloatArray:
    """Sensor-states of a head motion sampled at a fixed rate (causal, zero initial state).

    Parameters
    ----------
    model : VestibularModel
        Organ models.
    specific_force : (n, 3) ndarray
        Specific force at the head, head axes [m/s^2] (the resting 1 g is removed here).
    angular_rate : (n, 3) ndarray
        Head angular velocity, head axes [rad/s].
    dt_s : float
        Sample period [s].

    Returns
    -------
    s : (n, 6) ndarray
        Otolith x, y, z then canal x, y, z responses (modulation) in the model's unit.
    """
    f = np.asarray(specific_force, dtype=np.float64) - REST_SPECIFIC_FORCE
    w = np.asarray(angular_rate, dtype=np.float64)
    out = np.empty((f.shape[0], 6))
    for k in range(3):
        out[:, k] = sosfilt_causal(discretize(model.otolith[k], dt_s), f[:, k])
        out[:, 3 + k] = sosfilt_causal(discretize(model.canal[k], dt_s), w[:, k])
    return out


def organ_filters(model: VestibularModel, dt_s: float) -> FilterBank:
    """The six organ filters stepped together, one sample a call (for closed loops).

    Parameters
    ----------
    model : VestibularModel
        Organ models.
    dt_s : float
        Sample period [s].

    Returns
    -------
    bank : FilterBank
        Otolith x, y, z and canal x, y, z; ``bank.step`` takes the head specific force with the
        resting 1 g removed (``REST_SPECIFIC_FORCE``) and the head angular velocity [rad/s], and
        returns the six responses.
    """
    return FilterBank([discretize(h, dt_s) for h in (*model.otolith, *model.canal)])
