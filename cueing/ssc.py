"""The thesis's Sensor-State Controller in split loops (its Figure 3.6) or cascade loops, causal and discrete.

The controller closes a loop on the vestibular response: the error
``e = s_ref - s_sim`` between the vehicle's and the simulator's sensor-states drives three
channels:

1. **Translational**: the otolith error, high-passed by ``s^2/(s^2 + 2 zeta wn s + wn^2)``,
   times a proportional gain, gives the rotation centre's acceleration. A position washout
   spring ``-wn_w^2 x - 2 zeta_w wn_w v`` brings the platform back to neutral. The thesis
   leaves this open: a high-passed error does not by itself return the platform to centre.
2. **Tilt**: the otolith error x, y, low-passed by ``wn^2/(s^2 + 2 zeta wn s + wn^2)``, through
   a PD, gives a tilt rate. It is saturated below the canal threshold and the tilt angle is
   limited. An x error pitches nose-up (negative pitch rate), a y error rolls right-side-up.
3. **Rotational**: the canal error, high-passed, times a proportional gain, gives an angular
   rate. Its angles wash out to neutral with a first-order spring.

Gains are *loop gains*, dimensionless or in rad/s. They are divided by the model's band gain
(``|H(j 1 rad/s)|``), so a change of vestibular model keeps their physical meaning:
- ``trans_gain`` L1: the command is ``L1 / G_oto * HP(e)`` [m/s^2];
- ``tilt_bandwidth`` wt [rad/s]: the tilt rate is ``wt / (g G_oto) * (LP(e) + td dLP(e)/dt)``;
- ``rot_gain`` L3: the rate is ``L3 / G_scc * HP(e)`` [rad/s].

The simulator's sensor-state at step k is computed from the platform state at k, which the
commands of step k-1 produced, so there is no algebraic loop. The head motion includes the
tangential and centripetal terms of rotating about a point other than the head. After the loop,
the reported simulator sensor-states are recomputed from the commanded trajectory, exactly as for
any other algorithm.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from cueing.filters import SosState, discretize, second_order_highpass, second_order_lowpass
from cueing.motion import VehicleMotion
from cueing.simulator import (
    CueingRun,
    SimulatorSetup,
    centre_poses,
    pose_head_motion,
    simulator_sensor_states,
)
from cueing.vestibular import GRAVITY_M_S2, SensorStepper, VestibularModel, sensor_states
from kinematics import rpy_to_matrix

FloatArray = NDArray[np.float64]


class Plant(Protocol):
    """The controlled platform, stepped at the cueing rate (cascade loops)."""

    def reset(self) -> None:
        """Back to the neutral pose at rest."""

    def step(self, pose: FloatArray) -> FloatArray:
        """Command a pose for the next period; return the pose reached at its end."""


@dataclass(frozen=True)
class SSCParams:
    """Parameters of the Sensor-State Controller (SI; defaults in data/cueing/ssc.toml).

    Attributes
    ----------
    trans_gain : (3,) ndarray
        Loop gain L1 of the translational channel per axis.
    trans_scale : float
        Extra multiplier on L1 (the stroke-use scaling knob).
    trans_hp_wn_rad_s, trans_hp_zeta : (3,) ndarray
        High-pass on the otolith error.
    washout_wn_rad_s, washout_zeta : (3,) ndarray
        Position washout spring.
    tilt_lp_wn_rad_s, tilt_lp_zeta : (2,) ndarray
        Low-pass on the otolith error x, y.
    tilt_bandwidth_rad_s : (2,) ndarray
        Proportional loop bandwidth of the tilt channel.
    tilt_deriv_s : (2,) ndarray
        Derivative time of the tilt PD.
    tilt_rate_max_rad_s : float
        Saturation of the tilt rate.
    tilt_max_rad : float
        Largest tilt angle.
    rot_gain : (3,) ndarray
        Loop gain L3 of the rotational channel.
    rot_hp_wn_rad_s, rot_hp_zeta : (3,) ndarray
        High-pass on the canal error.
    rot_washout_rad_s : (3,) ndarray
        Return rate of the rotational channel's angles.
    """

    trans_gain: FloatArray
    trans_scale: float
    trans_hp_wn_rad_s: FloatArray
    trans_hp_zeta: FloatArray
    washout_wn_rad_s: FloatArray
    washout_zeta: FloatArray
    tilt_lp_wn_rad_s: FloatArray
    tilt_lp_zeta: FloatArray
    tilt_bandwidth_rad_s: FloatArray
    tilt_deriv_s: FloatArray
    tilt_rate_max_rad_s: float
    tilt_max_rad: float
    rot_gain: FloatArray
    rot_hp_wn_rad_s: FloatArray
    rot_hp_zeta: FloatArray
    rot_washout_rad_s: FloatArray

    def with_trans_scale(self, value: float) -> SSCParams:
        """A copy with another translational gain multiplier."""
        return SSCParams(**{**asdict(self), "trans_scale": float(value)})


def sensor_state_controller(motion: VehicleMotion, params: SSCParams, setup: SimulatorSetup,
                            model: VestibularModel, plant: Plant | None = None) -> CueingRun:
    """Run the Sensor-State Controller on a uniformly sampled head motion.

    Split loops (the default) close the loop on the commanded motion, as if the platform were
    ideal. Cascade loops (``plant`` given, the thesis's third configuration) close it on the
    platform's actual motion: each commanded pose goes to the plant, and the simulator
    sensor-state is computed from the poses it reaches (head position differenced twice, body
    rate from successive attitudes), which adds the servo lag and a sample of estimation delay.

    Parameters
    ----------
    motion : VehicleMotion
        Vehicle motion at the passenger's head, uniform time grid.
    params : SSCParams
        Controller parameters.
    setup : SimulatorSetup
        Head and rotation centre on the platform.
    model : VestibularModel
        Vestibular model, used inside the loop and for the reported sensor-states.
    plant : Plant, optional
        The controlled platform for cascade loops.

    Returns
    -------
    run : CueingRun
        Commanded motion and sensor-states; in cascade loops the head motion and simulator
        sensor-states are those of the actual poses (``actual_poses``).
    """
    dt = motion.dt_s
    t = motion.time_s
    n = t.size
    g = GRAVITY_M_S2
    s_ref = sensor_states(model, motion.specific_force, motion.angular_rate, dt)
    g_oto, g_scc = model.band_gains()

    k1 = [float(params.trans_scale * params.trans_gain[i] / g_oto[i]) for i in range(3)]
    hp1 = [SosState(discretize(second_order_highpass(params.trans_hp_wn_rad_s[i], params.trans_hp_zeta[i]), dt))
           for i in range(3)]
    ww = [float(params.washout_wn_rad_s[i]) for i in range(3)]
    wz = [float(params.washout_zeta[i]) for i in range(3)]
    lp2 = [SosState(discretize(second_order_lowpass(params.tilt_lp_wn_rad_s[i], params.tilt_lp_zeta[i]), dt))
           for i in range(2)]
    kp2 = [float(params.tilt_bandwidth_rad_s[i] / (g * g_oto[i])) for i in range(2)]
    td2 = [float(params.tilt_deriv_s[i]) for i in range(2)]
    k3 = [float(params.rot_gain[i] / g_scc[i]) for i in range(3)]
    hp3 = [SosState(discretize(second_order_highpass(params.rot_hp_wn_rad_s[i], params.rot_hp_zeta[i]), dt))
           for i in range(3)]
    rw = [float(params.rot_washout_rad_s[i]) for i in range(3)]
    rate_max = float(params.tilt_rate_max_rad_s)
    tilt_max = float(params.tilt_max_rad)
    lx, ly, lz = (float(v) for v in setup.lever_m)
    stepper = SensorStepper(model, dt)
    sref = s_ref.tolist()

    pos = np.empty((n, 3))
    att = np.empty((n, 3))
    acc = np.empty((n, 3))
    tilt_out = np.empty((n, 2))
    x = [0.0, 0.0, 0.0]
    v = [0.0, 0.0, 0.0]
    a = [0.0, 0.0, 0.0]
    tilt = [0.0, 0.0]  # roll, pitch from channel 2
    tilt_rate = [0.0, 0.0]
    hf = [0.0, 0.0, 0.0]  # roll, pitch, yaw from channel 3
    hf_rate = [0.0, 0.0, 0.0]
    w_prev = [0.0, 0.0, 0.0]
    e_lp_prev = [0.0, 0.0]
    actual = np.empty((n, 6))
    if plant is not None:
        plant.reset()
        R_prev = rpy_to_matrix(setup.home_pose[None, 3:])[0]
        h0 = setup.home_pose[:3] + R_prev @ setup.head_m
        hp_prev = (h0, h0)
    for k in range(n):
        roll = tilt[0] + hf[0]
        pitch = tilt[1] + hf[1]
        yaw = hf[2]
        dr = tilt_rate[0] + hf_rate[0]
        dp = tilt_rate[1] + hf_rate[1]
        dy = hf_rate[2]
        sr, cr = math.sin(roll), math.cos(roll)
        sp, cp = math.sin(pitch), math.cos(pitch)
        sy, cy = math.sin(yaw), math.cos(yaw)
        # Angular velocity in base coordinates from Euler rates (R = Rz Ry Rx).
        wx = dr * cp * cy - dp * sy
        wy = dr * cp * sy + dp * cy
        wzz = dy - dr * sp
        ax_, ay_, az_ = (wx - w_prev[0]) / dt, (wy - w_prev[1]) / dt, (wzz - w_prev[2]) / dt
        w_prev[0], w_prev[1], w_prev[2] = wx, wy, wzz
        r00, r01, r02 = cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr
        r10, r11, r12 = sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr
        r20, r21, r22 = -sp, cp * sr, cp * cr
        rx = r00 * lx + r01 * ly + r02 * lz
        ry = r10 * lx + r11 * ly + r12 * lz
        rz = r20 * lx + r21 * ly + r22 * lz
        # w x r and w x (w x r)
        cx, cy_, cz = wy * rz - wzz * ry, wzz * rx - wx * rz, wx * ry - wy * rx
        hx = a[0] + (ay_ * rz - az_ * ry) + (wy * cz - wzz * cy_)
        hy = a[1] + (az_ * rx - ax_ * rz) + (wzz * cx - wx * cz)
        hz = a[2] + (ax_ * ry - ay_ * rx) + (wx * cy_ - wy * cx) + g
        fx = r00 * hx + r10 * hy + r20 * hz
        fy = r01 * hx + r11 * hy + r21 * hz
        fz = r02 * hx + r12 * hy + r22 * hz
        bx = r00 * wx + r10 * wy + r20 * wzz
        by = r01 * wx + r11 * wy + r21 * wzz
        bz = r02 * wx + r12 * wy + r22 * wzz
        if plant is not None:
            # Cascade loops: what the platform actually did, estimated from the poses it reached.
            cmd = centre_poses(np.array([x]), np.array([[roll, pitch, yaw]]), setup)[0]
            reached = plant.step(cmd)
            actual[k] = reached
            Ra = rpy_to_matrix(reached[None, 3:])[0]
            hp = reached[:3] + Ra @ setup.head_m
            acc_h = (hp - 2.0 * hp_prev[0] + hp_prev[1]) / (dt * dt) if k >= 2 else np.zeros(3)
            dR = R_prev.T @ Ra
            w_b = np.array([dR[2, 1] - dR[1, 2], dR[0, 2] - dR[2, 0], dR[1, 0] - dR[0, 1]]) / (2.0 * dt)
            fx, fy, fz = Ra.T @ (acc_h + np.array([0.0, 0.0, g]))
            bx, by, bz = w_b
            hp_prev = (hp, hp_prev[0])
            R_prev = Ra
        s = stepper.step(fx, fy, fz, bx, by, bz)
        ref = sref[k]

        for i in range(3):
            e = ref[i] - s[i]
            a[i] = k1[i] * hp1[i].step(e) - ww[i] * ww[i] * x[i] - 2.0 * wz[i] * ww[i] * v[i]
        for i in range(2):
            e_lp = lp2[i].step(ref[i] - s[i])
            u = kp2[i] * (e_lp + td2[i] * (e_lp - e_lp_prev[i]) / dt)
            e_lp_prev[i] = e_lp
            # x error -> nose-up (negative pitch); y error -> positive roll.
            rate = -u if i == 0 else u
            rate = min(max(rate, -rate_max), rate_max)
            axis = 1 if i == 0 else 0
            nxt = tilt[axis] + rate * dt
            if nxt > tilt_max:
                rate = (tilt_max - tilt[axis]) / dt
            elif nxt < -tilt_max:
                rate = (-tilt_max - tilt[axis]) / dt
            tilt_rate[axis] = rate
        for i in range(3):
            hf_rate[i] = k3[i] * hp3[i].step(ref[3 + i] - s[3 + i]) - rw[i] * hf[i]

        acc[k] = a
        for i in range(3):
            v[i] += a[i] * dt
            x[i] += v[i] * dt
            hf[i] += hf_rate[i] * dt
        tilt[0] += tilt_rate[0] * dt
        tilt[1] += tilt_rate[1] * dt
        pos[k] = x
        att[k] = (tilt[0] + hf[0], tilt[1] + hf[1], hf[2])
        tilt_out[k] = tilt

    params_out = {key: (val.tolist() if isinstance(val, np.ndarray) else val) for key, val in asdict(params).items()}
    if plant is None:
        f_h, w_h, s_sim = simulator_sensor_states(t, att, acc, setup, model)
        return CueingRun("ssc", t, pos, att, acc, f_h, w_h, s_ref, s_sim, tilt_out, params_out)
    f_h, w_h = pose_head_motion(t, actual, setup.head_m)
    s_sim = sensor_states(model, f_h, w_h, dt)
    return CueingRun("ssc-cascade", t, pos, att, acc, f_h, w_h, s_ref, s_sim, tilt_out, params_out, actual)
