"""Direct (forward) kinematics: poses from leg lengths by Newton iteration on SE(3).

Unknowns are the position t and the attitude R. Each step solves ``J [dt; dw] = L - |v(t, R)|``
with the analytic Jacobian of :func:`kinematics.ik.jacobian_rt` and updates
``t <- t + dt``, ``R <- exp([dw]x) R``: quadratic convergence and no Euler-angle singularity in
the update. Euler angles appear only in the output. A step that increases the residual is halved
(backtracking). Iteration stops on the largest leg residual in metres.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from numpy.typing import NDArray

from kinematics.geometry import PlatformGeometry
from kinematics.ik import condition_2norm, jacobian_rt, near_singular
from kinematics.rotation import matrix_to_rpy, rpy_to_matrix, so3_exp

FloatArray = NDArray[np.float64]

#: Scaled condition number above which a pose is reported as near-singular.
NEAR_SINGULAR_COND = 1.0e3


@dataclass(frozen=True)
class FKResult:
    """Result of direct kinematics for n samples.

    Attributes
    ----------
    poses : (n, 6) ndarray
        Poses [m, m, m, rad, rad, rad].
    iterations : (n,) ndarray of int
        Newton steps (Jacobian solves) taken per sample.
    residual_m : (n,) ndarray
        Largest absolute leg-length residual at the returned pose [m].
    converged : (n,) ndarray of bool
        True where ``residual_m < tol_m`` was reached within the iteration cap.
    near_singular : (n,) ndarray of bool
        Scaled condition number of the Jacobian above ``NEAR_SINGULAR_COND``.
    jump : (n,) ndarray of bool
        Solution moved farther from its starting guess than the allowed step, which indicates
        convergence to another assembly mode (only flagged when a step bound is given).
    """

    poses: FloatArray
    iterations: NDArray[np.int64]
    residual_m: FloatArray
    converged: NDArray[np.bool_]
    near_singular: NDArray[np.bool_]
    jump: NDArray[np.bool_]
    scaled_jacobian: FloatArray = field(repr=False)

    @cached_property
    def condition(self) -> FloatArray:
        """Scaled 2-norm condition number of the Jacobian at each returned pose (computed on demand)."""
        return condition_2norm(self.scaled_jacobian)

    @property
    def failed(self) -> NDArray[np.bool_]:
        """Per sample: did not converge, is near-singular, or jumped."""
        return ~self.converged | self.near_singular | self.jump

    @property
    def failures(self) -> int:
        """Number of samples that did not converge, are near-singular, or jumped."""
        return int(np.count_nonzero(self.failed))


def _check_lengths(lengths: FloatArray) -> FloatArray:
    L = np.asarray(lengths, dtype=np.float64)
    if L.ndim == 1:
        L = L[None, :]
    if L.ndim != 2 or L.shape[1] != 6:
        raise ValueError(f"leg lengths must have shape (n, 6), got {L.shape}")
    if not np.all(np.isfinite(L)) or np.any(L <= 0):
        raise ValueError("leg lengths must be finite and positive")
    return L


#: Samples per block of :func:`newton_solve` (measured on 60 000 samples from commanded poses:
#: 0.28 s at once, 0.19 s in blocks of 4 096, whose arrays stay in the cache).
_NEWTON_BLOCK = 4096


def newton_solve(
    lengths: FloatArray,
    geom: PlatformGeometry,
    t0: FloatArray,
    R0: FloatArray,
    *,
    tol_m: float = 1e-9,
    max_iter: int = 12,
) -> tuple[FloatArray, FloatArray, NDArray[np.int64], FloatArray, FloatArray]:
    """Batched Newton iteration from given starting points.

    Parameters
    ----------
    lengths : (n, 6) ndarray
        Target leg lengths [m].
    geom : PlatformGeometry
        Joint coordinates [m].
    t0 : (n, 3) ndarray
        Starting positions [m].
    R0 : (n, 3, 3) ndarray
        Starting attitudes.
    tol_m : float
        Stop when the largest leg residual is below this [m].
    max_iter : int
        Cap on Newton steps per sample.

    Returns
    -------
    t : (n, 3) ndarray
        Positions [m].
    R : (n, 3, 3) ndarray
        Attitudes.
    iterations : (n,) ndarray of int
        Steps taken per sample.
    residual_m : (n,) ndarray
        Largest absolute residual [m].
    J : (n, 6, 6) ndarray
        Jacobian at the returned poses.
    """
    n = lengths.shape[0]
    if n > _NEWTON_BLOCK:
        # Samples are independent: in blocks that stay in the cache, to the same numbers.
        out = (np.empty((n, 3)), np.empty((n, 3, 3)), np.empty(n, dtype=np.int64), np.empty(n), np.empty((n, 6, 6)))
        for lo in range(0, n, _NEWTON_BLOCK):
            hi = min(n, lo + _NEWTON_BLOCK)
            part = newton_solve(lengths[lo:hi], geom, t0[lo:hi], R0[lo:hi], tol_m=tol_m, max_iter=max_iter)
            for whole, block in zip(out, part, strict=True):
                whole[lo:hi] = block
        return out
    t = np.array(t0, dtype=np.float64, copy=True)
    R = np.array(R0, dtype=np.float64, copy=True)
    iterations = np.zeros(n, dtype=np.int64)
    J, L = jacobian_rt(t, R, geom)
    r = lengths - L
    res = np.max(np.abs(r), axis=1)
    active = np.flatnonzero(res >= tol_m)
    for _ in range(max_iter):
        if active.size == 0:
            break
        try:
            delta = np.linalg.solve(J[active], r[active][:, :, None])[:, :, 0]
        except np.linalg.LinAlgError:
            delta = _lstsq(J[active], r[active])
        iterations[active] += 1
        ta, Ra, res_a = t[active], R[active], res[active]
        scale = np.ones(active.size)
        for _halving in range(8):
            t_new = ta + scale[:, None] * delta[:, :3]
            R_new = so3_exp(scale[:, None] * delta[:, 3:]) @ Ra
            J_new, L_new = jacobian_rt(t_new, R_new, geom)
            r_new = lengths[active] - L_new
            res_new = np.max(np.abs(r_new), axis=1)
            worse = res_new > res_a
            if not np.any(worse):
                break
            scale = np.where(worse, 0.5 * scale, scale)
            # Accept the better samples now; only the worse ones are retried with a shorter step.
            if _halving == 7:
                break
        t[active], R[active], J[active], r[active], res[active] = t_new, R_new, J_new, r_new, res_new
        active = active[res_new >= tol_m]
    return t, R, iterations, res, J


def _lstsq(J: FloatArray, r: FloatArray) -> FloatArray:
    out = np.empty_like(r)
    for k in range(J.shape[0]):
        out[k] = np.linalg.lstsq(J[k], r[k], rcond=None)[0]
    return out


def forward_kinematics(
    lengths: FloatArray,
    geom: PlatformGeometry,
    guess: FloatArray | None = None,
    *,
    tol_m: float = 1e-9,
    max_iter: int = 12,
    max_step_m: float | None = None,
) -> FKResult:
    """Direct kinematics for a batch of independent samples.

    Parameters
    ----------
    lengths : (n, 6) ndarray
        Leg lengths [m].
    geom : PlatformGeometry
        Joint coordinates [m].
    guess : (n, 6) or (6,) ndarray, optional
        Starting poses (for example the commanded poses); the home pose when omitted (cold start).
    tol_m : float
        Residual at which a sample counts as solved [m].
    max_iter : int
        Cap on Newton steps per sample.
    max_step_m : float, optional
        Flag a jump where the solution's position is farther than this from its guess [m].

    Returns
    -------
    result : FKResult
        Poses, iterations, residuals and diagnostics.
    """
    L = _check_lengths(lengths)
    n = L.shape[0]
    g = geom.home_pose if guess is None else np.asarray(guess, dtype=np.float64)
    g = np.broadcast_to(g, (n, 6)) if g.ndim == 1 else g
    if g.shape != (n, 6):
        raise ValueError(f"guess must have shape ({n}, 6), got {g.shape}")
    t, R, it, res, J = newton_solve(L, geom, g[:, :3], rpy_to_matrix(g[:, 3:]), tol_m=tol_m, max_iter=max_iter)
    return _result(t, R, it, res, J, tol_m, geom, g[:, :3], max_step_m)


def _result(
    t: FloatArray,
    R: FloatArray,
    it: NDArray[np.int64],
    res: FloatArray,
    J: FloatArray,
    tol_m: float,
    geom: PlatformGeometry,
    start: FloatArray,
    max_step_m: float | None,
) -> FKResult:
    Js = J  # scaled in place: the solver's Jacobian is not used after this
    Js[:, :, 3:] /= geom.top_radius_m
    near = near_singular(Js, NEAR_SINGULAR_COND)
    if max_step_m is None:
        jump = np.zeros(t.shape[0], dtype=bool)
    else:
        jump = np.linalg.norm(t - start, axis=1) > max_step_m
    poses = np.concatenate([t, matrix_to_rpy(R)], axis=1)
    return FKResult(poses, it, res, res < tol_m, near, jump, Js)


_SEQUENTIAL_MAX = 64
_STRIDE = 16


def _sequential(
    L: FloatArray, geom: PlatformGeometry, start: FloatArray, tol_m: float, max_iter: int
) -> tuple[FloatArray, FloatArray, NDArray[np.int64], FloatArray, FloatArray, FloatArray]:
    """Each sample from the previous solution (the first from ``start``); a failure is retried cold."""
    n = L.shape[0]
    t_prev = start[None, :3].copy()
    R_prev = rpy_to_matrix(start[None, 3:])
    T = np.empty((n, 3))
    Rs = np.empty((n, 3, 3))
    its = np.empty(n, dtype=np.int64)
    res = np.empty(n)
    starts = np.empty((n, 3))
    Jt = np.empty((n, 6, 6))
    home_t = geom.home_pose[None, :3]
    home_R = rpy_to_matrix(geom.home_pose[None, 3:])
    for k in range(n):
        starts[k] = t_prev[0]
        t1, R1, it1, r1, J1 = newton_solve(L[k : k + 1], geom, t_prev, R_prev, tol_m=tol_m, max_iter=max_iter)
        if r1[0] >= tol_m:
            t2, R2, it2, r2, J2 = newton_solve(L[k : k + 1], geom, home_t, home_R, tol_m=tol_m, max_iter=max_iter)
            it1 = it1 + it2
            if r2[0] < r1[0]:
                t1, R1, r1, J1 = t2, R2, r2, J2
        T[k], Rs[k], its[k], res[k], Jt[k] = t1[0], R1[0], it1[0], r1[0], J1[0]
        t_prev, R_prev = t1, R1
    return T, Rs, its, res, Jt, starts


def forward_kinematics_trajectory(
    lengths: FloatArray,
    geom: PlatformGeometry,
    initial: FloatArray | None = None,
    *,
    time_s: FloatArray | None = None,
    speed_max_m_s: float | None = None,
    tol_m: float = 1e-9,
    max_iter: int = 12,
) -> FKResult:
    """Direct kinematics along a trajectory, warm-started from nearby solutions, batched.

    Up to 64 samples: each starts from the previous solution, the first from ``initial`` (the
    home pose when omitted). Longer trajectories: keyframes every 16 samples are solved that way
    (recursively), then all samples at once, each from the keyframe poses interpolated to it; a
    sample that does not converge from there is retried from its predecessor's solution, then
    cold from home. Where ``time_s`` and ``speed_max_m_s`` are given, a
    solution that moved faster than the speed bound allows (times 2, plus 1 mm) is flagged as a
    jump to another assembly mode.

    Parameters
    ----------
    lengths : (n, 6) ndarray
        Leg lengths [m], in time order.
    geom : PlatformGeometry
        Joint coordinates [m].
    initial : (6,) ndarray, optional
        Starting guess for the first sample.
    time_s : (n,) ndarray, optional
        Sample times [s], for jump detection.
    speed_max_m_s : float, optional
        Largest credible speed of any top joint [m/s], for jump detection.
    tol_m : float
        Residual at which a sample counts as solved [m].
    max_iter : int
        Cap on Newton steps per sample.

    Returns
    -------
    result : FKResult
        Poses, iterations, residuals and diagnostics.
    """
    L = _check_lengths(lengths)
    n = L.shape[0]
    start = geom.home_pose if initial is None else np.asarray(initial, dtype=np.float64)
    if n <= _SEQUENTIAL_MAX:
        T, Rs, its, res, Jt, starts = _sequential(L, geom, start, tol_m, max_iter)
    else:
        # Keyframes every _STRIDE samples are solved as a trajectory of their own (recursively),
        # then every sample at once from the keyframe poses interpolated to it; what does not
        # converge from there is redone one by one from its predecessor, then cold.
        key = np.unique(np.concatenate([np.arange(0, n, _STRIDE), [n - 1]]))
        kf = forward_kinematics_trajectory(L[key], geom, start, tol_m=tol_m, max_iter=max_iter)
        guess = np.column_stack([np.interp(np.arange(n), key, kf.poses[:, j]) for j in range(6)])
        T, Rs, its, res, Jt = newton_solve(L, geom, guess[:, :3], rpy_to_matrix(guess[:, 3:]), tol_m=tol_m,
                                           max_iter=max_iter)
        starts = guess[:, :3].copy()
        for k in np.flatnonzero(res >= tol_m):
            prev = np.concatenate([T[k - 1], matrix_to_rpy(Rs[k - 1 : k])[0]]) if k else start
            t1, R1, it1, r1, J1, _ = _sequential(L[k : k + 1], geom, prev, tol_m, max_iter)
            if r1[0] < res[k]:
                T[k], Rs[k], res[k], Jt[k] = t1[0], R1[0], r1[0], J1[0]
            its[k] += it1[0]
    result = _result(T, Rs, its, res, Jt, tol_m, geom, starts, None)
    if time_s is not None and speed_max_m_s is not None and n > 1:
        dt = np.diff(np.asarray(time_s, dtype=np.float64))
        step = np.linalg.norm(np.diff(T, axis=0), axis=1)
        jump = np.concatenate([[False], step > 2.0 * speed_max_m_s * dt + 1e-3])
        result = FKResult(
            result.poses, result.iterations, result.residual_m, result.converged,
            result.near_singular, jump, result.scaled_jacobian,
        )
    return result
