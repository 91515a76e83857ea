from __future__ import annotations

import numpy as np
import pytest
from helpers import random_feasible_poses
from scipy.optimize import least_squares

from kinematics import (
    forward_kinematics,
    forward_kinematics_trajectory,
    jacobian,
    leg_lengths,
    leg_vectors,
    rpy_to_matrix,
)
from kinematics.fk import newton_solve
from yterm_gen.platform import Platform

D = np.radians
WORKSPACE = (0.15, 0.15, 0.10, D(20), D(20), D(20))


def test_home_geometry_matches_reference(platform: Platform) -> None:
    g = platform.geometry
    L = leg_lengths(g.home_pose, g)[0]
    np.testing.assert_allclose(L, 1.0945, atol=1e-6)
    np.testing.assert_allclose(g.base_joints[0], [0.3959, -0.0698, 0.0], atol=1e-4)
    np.testing.assert_allclose(g.base_joints[3], [-0.2584, 0.3079, 0.0], atol=1e-4)
    assert set(g.shared_top) == {(0, 5), (1, 2), (3, 4)}


def test_ik_matches_an_independent_formula(platform: Platform) -> None:
    g = platform.geometry
    poses = random_feasible_poses(platform, 200, WORKSPACE, seed=4)
    R = rpy_to_matrix(poses[:, 3:])
    for k in range(0, poses.shape[0], 37):
        for i in range(6):
            top = poses[k, :3] + R[k] @ g.top_joints[i]
            assert np.linalg.norm(top - g.base_joints[i]) == pytest.approx(leg_lengths(poses[k], g)[0, i], abs=1e-12)
    v = leg_vectors(poses, g)
    np.testing.assert_allclose(np.linalg.norm(v, axis=2), leg_lengths(poses, g), atol=1e-14)


def test_jacobian_against_finite_differences(platform: Platform) -> None:
    g = platform.geometry
    poses = random_feasible_poses(platform, 50, WORKSPACE, seed=5)
    h = 1e-7
    for pose in poses[:20]:
        J = jacobian(pose, g)[0]
        R = rpy_to_matrix(pose[None, 3:])[0]
        num = np.empty((6, 6))
        for k in range(6):
            twist = np.zeros(6)
            twist[k] = h
            # Perturb the position directly and the attitude by a base-frame rotation.
            from kinematics.rotation import so3_exp

            Rp = so3_exp(twist[None, 3:])[0] @ R
            Rm = so3_exp(-twist[None, 3:])[0] @ R
            tp, tm = pose[:3] + twist[:3], pose[:3] - twist[:3]
            Lp = np.linalg.norm(tp + (Rp @ g.top_joints.T).T - g.base_joints, axis=1)
            Lm = np.linalg.norm(tm + (Rm @ g.top_joints.T).T - g.base_joints, axis=1)
            num[:, k] = (Lp - Lm) / (2 * h)
        np.testing.assert_allclose(J, num, atol=1e-7)


@pytest.mark.parametrize("which", ["platform", "platform_b"])
def test_ik_fk_round_trip_thousands_of_poses(which: str, request: pytest.FixtureRequest) -> None:
    plat: Platform = request.getfixturevalue(which)
    poses = random_feasible_poses(plat, 6000, (0.1, 0.1, 0.06, D(12), D(12), D(12)), seed=6)
    assert poses.shape[0] > 3000
    result = forward_kinematics(leg_lengths(poses, plat.geometry), plat.geometry)
    assert result.converged.all()
    assert result.residual_m.max() < 1e-9
    np.testing.assert_allclose(result.poses, poses, atol=5e-8)
    assert not result.jump.any()


def test_fk_cold_start_reaches_one_micrometre_in_four_iterations(platform: Platform) -> None:
    g = platform.geometry
    poses = random_feasible_poses(platform, 20000, (0.15, 0.15, 0.15, D(20), D(20), D(20)), seed=7)
    L = leg_lengths(poses, g)
    n = poses.shape[0]
    home = np.broadcast_to(g.home_pose, (n, 6))
    t, _R, _, _, _ = newton_solve(L, g, home[:, :3], rpy_to_matrix(home[:, 3:]), tol_m=0.0, max_iter=4)
    pos_err = np.linalg.norm(t - poses[:, :3], axis=1)
    assert pos_err.max() < 1e-6
    result = forward_kinematics(L, g)
    assert result.iterations.max() <= 5
    assert np.median(result.iterations) <= 4


def test_fk_warm_start_along_1khz_trajectory_two_iterations(platform: Platform) -> None:
    g = platform.geometry
    t = np.arange(0.0, 3.0, 0.001)
    poses = np.tile(g.home_pose, (t.size, 1))
    poses[:, 0] += 0.08 * np.sin(2 * np.pi * 0.7 * t)
    poses[:, 2] += 0.05 * np.sin(2 * np.pi * 1.1 * t)
    poses[:, 3] += D(8) * np.sin(2 * np.pi * 0.9 * t)
    poses[:, 5] += D(10) * np.sin(2 * np.pi * 0.4 * t)
    result = forward_kinematics_trajectory(leg_lengths(poses, g), g, time_s=t, speed_max_m_s=4.0)
    assert result.converged.all()
    assert result.iterations[1:].max() <= 2
    np.testing.assert_allclose(result.poses, poses, atol=1e-8)
    assert result.failures == 0


def test_fk_against_scipy_least_squares(platform: Platform) -> None:
    g = platform.geometry
    poses = random_feasible_poses(platform, 60, WORKSPACE, seed=8)[:25]
    L = leg_lengths(poses, g)
    ours = forward_kinematics(L, g).poses
    for k in range(poses.shape[0]):
        sol = least_squares(lambda p, k=k: leg_lengths(p, g)[0] - L[k], g.home_pose, method="lm",
                            xtol=1e-15, ftol=1e-15, gtol=1e-15)
        np.testing.assert_allclose(ours[k], sol.x, atol=1e-8)


def test_encoder_quantisation_floor(platform: Platform) -> None:
    """Counts quantise lengths to 1.24 um: the pose error stays at the micrometre level."""
    g = platform.geometry
    enc = platform.encoder
    poses = random_feasible_poses(platform, 2000, WORKSPACE, seed=9)
    counts = enc.to_counts_int(leg_lengths(poses, g))
    result = forward_kinematics(enc.to_lengths(counts), g)
    err_pos = np.abs(result.poses[:, :3] - poses[:, :3]).max()
    err_ang = np.abs(result.poses[:, 3:] - poses[:, 3:]).max()
    assert 1e-7 < err_pos < 1e-5
    assert err_ang < 3e-5


def test_encoder_round_trip_and_scale(platform: Platform) -> None:
    enc = platform.encoder
    assert enc.counts_per_m == pytest.approx(806299.2, abs=0.1)
    L = np.full((1, 6), 0.936 + 0.01)  # 10 mm above the lower stop, where homing defines 100000
    np.testing.assert_allclose(enc.to_counts(L), 100000 + 8062.992, atol=1e-3)
    np.testing.assert_allclose(enc.to_lengths(enc.to_counts(L)), L, atol=1e-15)


def test_arrangement_b_is_worse_conditioned(platform: Platform, platform_b: Platform) -> None:
    from kinematics import scaled_condition

    ca = scaled_condition(jacobian(platform.geometry.home_pose, platform.geometry), platform.geometry.top_radius_m)[0]
    cb = scaled_condition(jacobian(platform_b.geometry.home_pose, platform_b.geometry), platform_b.geometry.top_radius_m)[0]
    assert ca == pytest.approx(4.82, abs=0.01)
    assert cb == pytest.approx(22.1, abs=0.1)


def test_fk_flags_a_solution_far_from_its_guess(platform: Platform) -> None:
    g = platform.geometry
    pose = g.home_pose + np.array([0.12, 0.0, 0.0, 0.0, 0.0, 0.0])
    L = leg_lengths(pose, g)
    assert forward_kinematics(L, g, max_step_m=0.02).jump.all()
    assert not forward_kinematics(L, g, max_step_m=0.5).jump.any()
    assert not forward_kinematics(L, g).jump.any()


def test_fk_trajectory_flags_a_length_glitch(platform: Platform) -> None:
    g = platform.geometry
    t = np.arange(0.0, 0.5, 0.01)
    poses = np.tile(g.home_pose, (t.size, 1))
    poses[:, 0] = 0.02 * np.sin(2 * np.pi * t)
    L = leg_lengths(poses, g)
    L[25] = leg_lengths(g.home_pose + np.array([0.2, 0.0, 0.0, 0.0, 0.0, 0.0]), g)[0]
    result = forward_kinematics_trajectory(L, g, time_s=t, speed_max_m_s=1.0)
    assert result.jump[25] and result.jump[26]
    assert np.count_nonzero(result.jump) == 2


def test_fk_rejects_bad_lengths(platform: Platform) -> None:
    with pytest.raises(ValueError, match="finite and positive"):
        forward_kinematics(np.full((2, 6), np.nan), platform.geometry)
    with pytest.raises(ValueError, match="shape"):
        forward_kinematics(np.ones((2, 5)), platform.geometry)


def test_near_singular_decides_as_the_exact_condition_number_does() -> None:
    from kinematics.ik import _inverse_frobenius_sq, condition_2norm, near_singular

    rng = np.random.default_rng(11)
    n = 3000
    U, _, Vt = np.linalg.svd(rng.normal(size=(n, 6, 6)))
    # Condition numbers from 10 to 1e6, a tenth of them within 1e-6 of the threshold either side.
    cond = 10.0 ** rng.uniform(1.0, 6.0, n)
    cond[: n // 10] = 1000.0 * (1.0 + rng.uniform(-1e-6, 1e-6, n // 10))
    sv = np.ones((n, 6))
    sv[:, 1:5] = rng.uniform(0.2, 1.0, (n, 4))
    sv[:, 5] = 1.0 / cond
    A = U @ (sv[:, :, None] * Vt)
    A[7] = 0.0                      # all zero
    A[8, :, 2] = A[8, :, 3]         # two equal columns: singular
    flags = near_singular(A, 1000.0)
    np.testing.assert_array_equal(flags, condition_2norm(A) > 1000.0)
    assert flags[7] and flags[8] and 0 < flags.sum() < n
    well = cond < 1e4
    well[[7, 8]] = False
    inv = np.linalg.inv(A[well])
    np.testing.assert_allclose(_inverse_frobenius_sq(A[well]), np.einsum("nij,nij->n", inv, inv), rtol=1e-8)
