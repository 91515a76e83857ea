"""Inverse kinematics and the Jacobian, vectorised over time (see docs/conventions.md)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from kinematics.geometry import PlatformGeometry
from kinematics.rotation import rpy_to_matrix

FloatArray = NDArray[np.float64]


def _as_poses(pose: FloatArray) -> FloatArray:
    p = np.asarray(pose, dtype=np.float64)
    if p.ndim == 1:
        p = p[None, :]
    if p.ndim != 2 or p.shape[1] != 6:
        raise ValueError(f"poses must have shape (n, 6), got {p.shape}")
    return p


def leg_vectors_rt(t: FloatArray, R: FloatArray, geom: PlatformGeometry) -> FloatArray:
    """Leg vectors from base joint to top joint for positions and rotation matrices.

    Parameters
    ----------
    t : (n, 3) ndarray
        Position of the top-platform frame origin in the base frame [m].
    R : (n, 3, 3) ndarray
        Attitude of the top platform.
    geom : PlatformGeometry
        Joint coordinates [m].

    Returns
    -------
    v : (n, 6, 3) ndarray
        Leg vectors in base coordinates [m].
    """
    # R @ p_i + t - b_i, written per component so that each operation is a flat (n, 6) array op.
    p = geom.top_joints
    b = geom.base_joints
    out = np.empty((t.shape[0], 6, 3))
    for c in range(3):
        out[:, :, c] = (
            R[:, c, 0, None] * p[:, 0] + R[:, c, 1, None] * p[:, 1] + R[:, c, 2, None] * p[:, 2]
        ) + (t[:, c, None] - b[:, c])
    return out


def leg_vectors(pose: FloatArray, geom: PlatformGeometry) -> FloatArray:
    """Leg vectors for poses.

    Parameters
    ----------
    pose : (n, 6) ndarray
        Poses [m, m, m, rad, rad, rad]; see docs/conventions.md.
    geom : PlatformGeometry
        Joint coordinates [m].

    Returns
    -------
    v : (n, 6, 3) ndarray
        Leg vectors, base joint to top joint, base coordinates [m].
    """
    p = _as_poses(pose)
    return leg_vectors_rt(p[:, :3], rpy_to_matrix(p[:, 3:]), geom)


def leg_lengths(pose: FloatArray, geom: PlatformGeometry) -> FloatArray:
    """Inverse kinematics: leg lengths for poses.

    Parameters
    ----------
    pose : (n, 6) ndarray
        Poses [m, m, m, rad, rad, rad]; see docs/conventions.md.
    geom : PlatformGeometry
        Joint coordinates [m].

    Returns
    -------
    lengths : (n, 6) ndarray
        Leg lengths, joint centre to joint centre [m].
    """
    p = _as_poses(pose)
    R = rpy_to_matrix(p[:, 3:])
    pt = geom.top_joints
    b = geom.base_joints
    sq = np.zeros((p.shape[0], 6))
    for c in range(3):
        comp = R[:, c, 0, None] * pt[:, 0] + R[:, c, 1, None] * pt[:, 1]
        if np.any(pt[:, 2]):
            comp += R[:, c, 2, None] * pt[:, 2]
        comp += p[:, c, None] - b[:, c]
        sq += comp * comp
    return np.sqrt(sq)


def jacobian_rt(t: FloatArray, R: FloatArray, geom: PlatformGeometry) -> tuple[FloatArray, FloatArray]:
    """Inverse Jacobian mapping platform twist to leg rates.

    ``dl/dt = J @ [v; w]`` with v the velocity of the top-platform origin and w the angular
    velocity, both in base coordinates. Row i is ``[u_i, (R p_i) x u_i]``.

    Parameters
    ----------
    t : (n, 3) ndarray
        Positions [m].
    R : (n, 3, 3) ndarray
        Attitudes.
    geom : PlatformGeometry
        Joint coordinates [m].

    Returns
    -------
    J : (n, 6, 6) ndarray
        Jacobian [1 for the first three columns, m for the last three].
    lengths : (n, 6) ndarray
        Leg lengths [m].
    """
    n = t.shape[0]
    J = np.empty((n, 6, 6))
    lengths = np.empty((n, 6))
    # Component-wise, legs along the first axis and samples along the second, so that every
    # operation runs over the samples in one stretch, in blocks that stay in the cache
    # (measured for 60 000 samples: 24-38 ms with samples first, where each inner loop covers
    # six legs; 25 ms so in one block, 12 ms in blocks of 4 096); the same numbers to the bit.
    for lo in range(0, n, _JACOBIAN_BLOCK):
        hi = min(n, lo + _JACOBIAN_BLOCK)
        J[lo:hi], lengths[lo:hi] = _jacobian_block(t[lo:hi], R[lo:hi], geom)
    return J, lengths


#: Samples per block of :func:`jacobian_rt`.
_JACOBIAN_BLOCK = 4096


def _jacobian_block(t: FloatArray, R: FloatArray, geom: PlatformGeometry) -> tuple[FloatArray, FloatArray]:
    """:func:`jacobian_rt` of a block, as ``(n, 6, 6)`` and ``(n, 6)`` views of (leg, sample) arrays."""
    pt = geom.top_joints
    b = geom.base_joints
    Rc = [[np.ascontiguousarray(R[:, c, k]) for k in range(3)] for c in range(3)]
    rp = [pt[:, 0, None] * Rc[c][0] + pt[:, 1, None] * Rc[c][1] + pt[:, 2, None] * Rc[c][2] for c in range(3)]
    v = [rp[c] + (np.ascontiguousarray(t[:, c]) - b[:, c, None]) for c in range(3)]
    lengths = np.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    inv = 1.0 / lengths
    u = [v[c] * inv for c in range(3)]
    JT = np.empty((6, 6, t.shape[0]))  # column, leg, sample
    JT[0], JT[1], JT[2] = u
    JT[3] = rp[1] * u[2] - rp[2] * u[1]
    JT[4] = rp[2] * u[0] - rp[0] * u[2]
    JT[5] = rp[0] * u[1] - rp[1] * u[0]
    return JT.transpose(2, 1, 0), lengths.T


def jacobian(pose: FloatArray, geom: PlatformGeometry) -> FloatArray:
    """Inverse Jacobian for poses; see :func:`jacobian_rt`.

    Parameters
    ----------
    pose : (n, 6) ndarray
        Poses [m, m, m, rad, rad, rad].
    geom : PlatformGeometry
        Joint coordinates [m].

    Returns
    -------
    J : (n, 6, 6) ndarray
        Jacobian rows ``[u_i, (R p_i) x u_i]``.
    """
    p = _as_poses(pose)
    return jacobian_rt(p[:, :3], rpy_to_matrix(p[:, 3:]), geom)[0]


def condition_2norm(A: FloatArray) -> FloatArray:
    """Exact 2-norm condition numbers from the eigenvalues of ``A^T A``.

    Parameters
    ----------
    A : (n, m, m) ndarray
        Matrices.

    Returns
    -------
    cond : (n,) ndarray
        ``sigma_max / sigma_min`` (inf where singular).
    """
    if A.shape[0] == 0:
        return np.zeros(0)
    e = np.linalg.eigvalsh(np.transpose(A, (0, 2, 1)) @ A)
    with np.errstate(divide="ignore", invalid="ignore"):
        c = np.sqrt(e[:, -1] / e[:, 0])
    return np.where(e[:, 0] > 0, c, np.inf)


def scaled_condition(J: FloatArray, length_scale_m: float) -> FloatArray:
    """Condition number of the Jacobian with its rotation columns divided by a length.

    Parameters
    ----------
    J : (n, 6, 6) ndarray
        Jacobians from :func:`jacobian`.
    length_scale_m : float
        Length that makes the rotation columns dimensionless, usually the top-joint radius [m].

    Returns
    -------
    cond : (n,) ndarray
        2-norm condition numbers (inf where singular).
    """
    Js = np.array(J, dtype=np.float64, copy=True)
    Js[:, :, 3:] /= length_scale_m
    return condition_2norm(Js)


def near_singular(Js: FloatArray, threshold: float) -> NDArray[np.bool_]:
    """Matrices whose 2-norm condition number exceeds a threshold, decided cheaply.

    Uses the Frobenius condition number, which satisfies ``k2 <= kF <= m k2`` for m x m
    matrices, and computes the exact 2-norm value only where that bound cannot decide.

    Parameters
    ----------
    Js : (n, m, m) ndarray
        Matrices (already scaled).
    threshold : float
        Condition number above which a matrix counts as near-singular.

    Returns
    -------
    flag : (n,) ndarray of bool
        True where ``cond_2 > threshold``.
    """
    if Js.shape[0] > _JACOBIAN_BLOCK:  # in blocks that stay in the cache
        return np.concatenate([near_singular(Js[lo:lo + _JACOBIAN_BLOCK], threshold)
                               for lo in range(0, Js.shape[0], _JACOBIAN_BLOCK)])
    m = Js.shape[-1]
    with np.errstate(invalid="ignore"):  # 0 * inf for an all-zero matrix: decided exactly below
        kf = np.sqrt(np.einsum("nij,nij->n", Js, Js) * _inverse_frobenius_sq(Js))
    # The bound is computed to about 1e-10 where it matters (the Gram matrix squares a condition
    # number of 1e3); a band a thousand times wider goes to the exact value, so the decision is
    # that of cond_2 itself.
    flag = np.isfinite(kf) & (kf > m * threshold * (1.0 + 1e-7))
    unsure = np.flatnonzero(~np.isfinite(kf) | (~flag & (kf > threshold * (1.0 - 1e-7))))
    if unsure.size:
        flag[unsure] = condition_2norm(Js[unsure]) > threshold
    return flag


def _inverse_frobenius_sq(A: FloatArray) -> FloatArray:
    """``||A^-1||_F^2`` of every matrix, as ``trace((A^T A)^-1)`` by a Cholesky factor ``L`` of the
    Gram matrix and ``||L^-1||_F^2``, written out over the matrices' entries (inf where the
    factor breaks down: singular, or nearly so).

    The reason for writing it was measured: ``np.linalg.inv`` of 60 000 6x6 Jacobians took 82 ms,
    most of a direct kinematics' near-singularity test; this takes about 15 ms.
    """
    n, m, _ = A.shape
    G = np.matmul(A.transpose(0, 2, 1), A)
    g = [[np.ascontiguousarray(G[:, i, j]) for j in range(i + 1)] for i in range(m)]
    L: list[list[FloatArray]] = [[] for _ in range(m)]
    ok = np.ones(n, dtype=bool)
    for j in range(m):
        d = g[j][j] - sum((L[j][k] * L[j][k] for k in range(j)), np.zeros(n))
        ok &= d > 0.0
        ljj = np.sqrt(np.where(d > 0.0, d, 1.0))
        for i in range(j, m):
            if i == j:
                L[j].append(ljj)
            else:
                L[i].append((g[i][j] - sum((L[i][k] * L[j][k] for k in range(j)), np.zeros(n))) / ljj)
    total = np.zeros(n)
    for j in range(m):  # column j of M = L^-1, from its diagonal down
        col = {j: 1.0 / L[j][j]}
        total += col[j] * col[j]
        for i in range(j + 1, m):
            col[i] = -sum((L[i][k] * col[k] for k in range(j, i)), np.zeros(n)) / L[i][i]
            total += col[i] * col[i]
    total[~ok] = np.inf
    return total
