"""Every transformation of section II against finite differences, in every cobot.

A curve with unit tangent T and curvature vector kN at s = 0 is
R(s) = R + s T + s^2/2 kN (R' = T, R'' = kN, and |R'| = 1 + O(s^2)). Its images
q(s) = L(R(s)) and r_i(s) = M_i(q(s)) are differentiated numerically and their
tangent and curvature compared with the closed-form transformations.
"""

import math

import numpy as np
import pytest

from cobotfmi.core import transforms as tf
from cobotfmi.core.geometry import cross2, tangent_and_curvature

from conftest import random_motion

SAMPLES = 25
H = 1e-4


def numeric_tangent_curvature(f, R, T, kN, h=H):
    """Tangent and curvature at s = 0 of f(R + s T + s^2/2 kN), by central differences."""
    curve = lambda s: np.asarray(f(R + s * T + 0.5 * s * s * kN), dtype=float)
    f_p, f_0, f_m = curve(h), curve(0.0), curve(-h)
    d1 = (f_p - f_m) / (2 * h)
    d2 = (f_p - 2 * f_0 + f_m) / (h * h)
    return tangent_and_curvature(d1, d2)


def test_jacobians_match_finite_differences(cobot, rng):
    name, architecture, kin, sample = cobot
    for _ in range(SAMPLES):
        R = sample(rng)
        J = kin.joint_jacobian(R)
        dJ = kin.joint_jacobian_derivative(R)
        Ji = kin.coupling_jacobians(R)
        dJi = kin.coupling_jacobian_derivatives(R)
        for k in range(kin.n):
            e = np.zeros(kin.n)
            e[k] = 1e-6
            dq = (kin.joint_coordinates(R + e) - kin.joint_coordinates(R - e)) / 2e-6
            np.testing.assert_allclose(J[:, k], dq, atol=1e-7, err_msg=f"{name}: J column {k}")
            dJk = (kin.joint_jacobian(R + e) - kin.joint_jacobian(R - e)) / 2e-6
            np.testing.assert_allclose(dJ[:, :, k], dJk, atol=1e-6, err_msg=f"{name}: dJ/dR_{k}")
            dr = (kin.coupling_coordinates(R + e) - kin.coupling_coordinates(R - e)) / 2e-6
            np.testing.assert_allclose(Ji[:, :, k], dr, atol=1e-7, err_msg=f"{name}: J_i column {k}")
            dJik = (kin.coupling_jacobians(R + e) - kin.coupling_jacobians(R - e)) / 2e-6
            np.testing.assert_allclose(dJi[..., k], dJik, atol=1e-6)


def test_coupling_jacobian_is_transmission_times_joint_jacobian(cobot, rng):
    """Eq. (16): J_i = D_i J."""
    name, architecture, kin, sample = cobot
    for _ in range(SAMPLES):
        R = sample(rng)
        D = kin.transmission_matrices(kin.joint_coordinates(R))
        J = kin.joint_jacobian(R)
        np.testing.assert_allclose(kin.coupling_jacobians(R), D @ J, atol=1e-12)


def test_second_order_term_matches_hessians(cobot, rng):
    """Eq. (10): the generated h_i equals the einsum of the generated Hessians."""
    name, architecture, kin, sample = cobot
    for _ in range(SAMPLES):
        R = sample(rng)
        T, _ = random_motion(rng, kin.n)
        h = kin.coupling_second_terms(R, T)
        H = kin.coupling_jacobian_derivatives(R)
        for i in range(kin.p):
            np.testing.assert_allclose(h[i], tf.second_order_term(H[i], T), atol=1e-10)


def test_joint_tangent_and_curvature_eqs_7_9(cobot, rng):
    name, architecture, kin, sample = cobot
    for _ in range(SAMPLES):
        R = sample(rng)
        T, kN = random_motion(rng, kin.n)
        J, dJ = kin.joint_jacobian(R), kin.joint_jacobian_derivative(R)
        T_J, _ = tf.joint_tangent(J, T)
        kN_J = tf.joint_curvature(J, dJ, T, kN)
        T_num, kN_num = numeric_tangent_curvature(kin.joint_coordinates, R, T, kN)
        np.testing.assert_allclose(T_J, T_num, atol=1e-7, err_msg=f"{name}: eq. (7)")
        np.testing.assert_allclose(kN_J, kN_num, atol=2e-5 * (1 + np.abs(kN_num).max()),
                                   err_msg=f"{name}: eq. (9)")


def test_coupling_tangent_and_curvature_eqs_14_to_18(cobot, rng):
    """Eqs. (17), (18) directly, and the chain (7), (9) -> (14), (15), agree with
    finite differences of r_i(s)."""
    name, architecture, kin, sample = cobot
    for _ in range(SAMPLES):
        R = sample(rng)
        T, kN = random_motion(rng, kin.n)
        J, dJ = kin.joint_jacobian(R), kin.joint_jacobian_derivative(R)
        T_J, _ = tf.joint_tangent(J, T)
        kN_J = tf.joint_curvature(J, dJ, T, kN)
        D = kin.transmission_matrices(kin.joint_coordinates(R))
        Ji, dJi = kin.coupling_jacobians(R), kin.coupling_jacobian_derivatives(R)
        for i in range(kin.p):
            t_num, kn_num = numeric_tangent_curvature(lambda X: kin.coupling_coordinates(X)[i], R, T, kN)
            t_i, _ = tf.coupling_tangent(Ji[i], T)
            kn_i = tf.coupling_curvature(Ji[i], dJi[i], T, kN)
            tol = 2e-5 * (1 + np.abs(kn_num).max())
            np.testing.assert_allclose(t_i, t_num, atol=1e-7, err_msg=f"{name}: eq. (17), CVT {i}")
            np.testing.assert_allclose(kn_i, kn_num, atol=tol, err_msg=f"{name}: eq. (18), CVT {i}")
            np.testing.assert_allclose(tf.coupling_tangent_from_joint(D[i], T_J)[0], t_i, atol=1e-10,
                                       err_msg=f"{name}: eq. (14)")
            dD = kin.transmission_derivatives(kin.joint_coordinates(R))
            np.testing.assert_allclose(tf.coupling_curvature_from_joint(D[i], T_J, kN_J, dD[i]), kn_i,
                                       atol=1e-8 * (1 + np.abs(kn_i).max()), err_msg=f"{name}: eq. (15)")
            # eq. (19): signed curvature is the rate of the tangent's angle
            beta = lambda s: math.atan2(*np.asarray(
                kin.coupling_jacobians(R + s * T + 0.5 * s * s * kN)[i] @ (T + s * kN))[::-1])
            ds_i = np.linalg.norm(Ji[i] @ T)
            kappa_num = (beta(H) - beta(-H)) / (2 * H) / ds_i
            assert tf.signed_curvature(t_i, kn_i) == pytest.approx(kappa_num, abs=tol)


def test_forward_transformation_inverts_steering_angles(cobot, rng):
    """tangent -> steering angles -> tangent gives T back (sections II-D, II-E)."""
    name, architecture, kin, sample = cobot
    for _ in range(SAMPLES):
        R = sample(rng)
        T, _ = random_motion(rng, kin.n)
        phi = kin.steering_angles(R, T)
        estimate = kin.task_tangent(R, phi)
        np.testing.assert_allclose(estimate.T, T, atol=1e-9, err_msg=f"{name}: T -> phi -> T")
        assert estimate.disagreement < 1e-9
        # every CVT rolls forward: u_i > 0 for a positive path speed
        assert np.all(kin.coupling_speeds(R, T, 1.0, phi) > 0.0)


def test_joint_space_forward_route_eqs_27_to_33(rng):
    """For the non-redundant jib, T from the joint-space cofactor vector (eqs. 27-31)
    and the inverse Jacobian (eq. 33) equals the task-space null vector."""
    from cobotfmi.cobots import JIB
    kin = JIB.kinematics()
    for _ in range(SAMPLES):
        r, a = rng.uniform(0.4, 3.0), rng.uniform(-math.pi, math.pi)
        R = np.array([r * math.cos(a), r * math.sin(a)])
        phi = rng.uniform(-math.pi, math.pi, 1)
        q = kin.joint_coordinates(R)
        D = kin.transmission_matrices(q)
        t = kin.coupling_tangents(phi)
        T_J = tf.joint_tangent_from_couplings(t, D)
        # eq. (28): D_i T_J is parallel to t_i
        assert abs(cross2(D[0] @ T_J, t[0])) < 1e-12
        T = tf.task_tangent_from_joint(kin.joint_jacobian(R), T_J)
        T_task = kin.task_tangent(R, phi, reference=T).T
        np.testing.assert_allclose(T_task, T, atol=1e-12)


def test_cofactor_vector_spans_null_space(rng):
    """Eq. (30), corrected: A Lambda = 0 for (N-1) x N matrices of several sizes."""
    for N in (2, 3, 4, 6):
        A = rng.normal(size=(N - 1, N))
        Lam = tf.cofactor_vector(A)
        np.testing.assert_allclose(A @ Lam, 0.0, atol=1e-12)
        assert np.linalg.norm(Lam) > 0.0


def test_steering_rates_realise_the_commanded_curvature(cobot, rng):
    """The whole curvature chain (eqs. 17-19, 22, 26): steering at phi_dot while moving
    at s_dot along T turns the forward tangent at dT/dt = kN s_dot."""
    name, architecture, kin, sample = cobot
    dt = 1e-6
    for _ in range(SAMPLES):
        R = sample(rng)
        T, kN = random_motion(rng, kin.n)
        phi = kin.steering_angles(R, T) + np.pi * rng.integers(0, 2, kin.p)  # some CVTs reversed
        s_dot = rng.choice([-1.0, 1.0]) * rng.uniform(0.2, 2.0)
        rates = kin.steering_rates(R, T, kN, s_dot, phi)
        T_plus = kin.task_tangent(R + T * s_dot * dt, phi + rates * dt, reference=T).T
        T_minus = kin.task_tangent(R - T * s_dot * dt, phi - rates * dt, reference=T).T
        dT_dt = (T_plus - T_minus) / (2 * dt)
        np.testing.assert_allclose(dT_dt, kN * s_dot, atol=1e-5 * (1 + np.abs(kN).max()),
                                   err_msg=f"{name}: steering rates")


def test_coupling_speed_is_transmission_of_joint_speed(cobot, rng):
    """u_i = t_i^T D_i V_J (text after eq. 26), with V_J = J T s_dot."""
    name, architecture, kin, sample = cobot
    for _ in range(SAMPLES):
        R = sample(rng)
        T, _ = random_motion(rng, kin.n)
        phi = rng.uniform(-math.pi, math.pi, kin.p)
        V_J = kin.joint_jacobian(R) @ T * 1.3
        D = kin.transmission_matrices(kin.joint_coordinates(R))
        t = kin.coupling_tangents(phi)
        expected = [t[i] @ D[i] @ V_J for i in range(kin.p)]
        np.testing.assert_allclose(kin.coupling_speeds(R, T, 1.3, phi), expected, atol=1e-12)


def test_scooter_tangent_matches_the_svd_when_the_wheels_disagree(rng):
    """The scalar adjugate route for three CVTs in 3-D equals the SVD's least-squares
    null vector, disagreement and margin, also when the wheels disagree, a little or
    (up to 1 rad) a lot."""
    from cobotfmi.cobots import SCOOTER
    kin = SCOOTER.kinematics()
    for _ in range(8 * SAMPLES):
        R = np.array([*rng.uniform(-2, 2, 2), rng.uniform(-math.pi, math.pi)])
        T, _ = random_motion(rng, 3)
        noise = rng.choice([0.0, 1e-6, 1e-3, 3e-2, 0.3, 1.0])
        phi = kin.steering_angles(R, T) + rng.normal(scale=noise, size=3)
        estimate = kin.task_tangent(R, phi, reference=T)
        J = kin.coupling_jacobians(R)
        T_svd, disagreement, margin = tf.task_tangent_from_couplings(kin.coupling_tangents(phi), J)
        T_svd = tf.orient(T_svd, T)
        np.testing.assert_allclose(estimate.T, T_svd, atol=1e-9)
        assert estimate.disagreement == pytest.approx(disagreement, rel=1e-6, abs=1e-12)
        assert estimate.margin == pytest.approx(margin, rel=1e-6)


def test_fast_margins_equal_the_svd(cobot, rng):
    """The margin of the scalar paths (n - 1 CVTs) is the SVD's smallest singular value
    of the constraint matrix with unit coupling tangents."""
    name, architecture, kin, sample = cobot
    for _ in range(SAMPLES):
        R = sample(rng)
        phi = rng.uniform(-math.pi, math.pi, kin.p)
        estimate = kin.task_tangent(R, phi)
        _, _, margin = tf.task_tangent_from_couplings(kin.coupling_tangents(phi), kin.coupling_jacobians(R))
        assert estimate.margin == pytest.approx(margin, rel=1e-9), name
