"""Every transformation of section II against finite differences, in every cobot.

The direct route (eqs. 16-19, 27-31) is tested through the functions that the
running cobot calls; the paper's joint-space route (eqs. 7, 9, 14, 15, 33) against
finite differences and the direct route.

A curve with unit tangent T and curvature vector kN at s = 0 is
R(s) = R + s T + s^2/2 kN (R' = T, R'' = kN, and |R'| = 1 + O(s^2)). Its images
q(s) = L(R(s)) and r_i(s) = M_i(q(s)) are differentiated numerically and their
tangent and curvature compared with the closed-form transformations.
"""

import math

import numpy as np
import pytest

from cobotfmi.core import transforms as tf
from cobotfmi.core.geometry import cross2, signed_curvature, tangent_and_curvature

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
        for k in range(kin.task_dimension):
            e = np.zeros(kin.task_dimension)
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
        T, _ = random_motion(rng, kin.task_dimension)
        h = kin.coupling_second_terms(R, T)
        H = kin.coupling_jacobian_derivatives(R)
        for i in range(kin.cvt_count):
            np.testing.assert_allclose(h[i], tf.second_order_term(H[i], T), atol=1e-10)


def test_joint_tangent_and_curvature_eqs_7_9(cobot, rng):
    name, architecture, kin, sample = cobot
    for _ in range(SAMPLES):
        R = sample(rng)
        T, kN = random_motion(rng, kin.task_dimension)
        J, dJ = kin.joint_jacobian(R), kin.joint_jacobian_derivative(R)
        T_J, _ = tf.joint_tangent(J, T)
        kN_J = tf.joint_curvature(J, dJ, T, kN)
        T_num, kN_num = numeric_tangent_curvature(kin.joint_coordinates, R, T, kN)
        np.testing.assert_allclose(T_J, T_num, atol=1e-7, err_msg=f"{name}: eq. (7)")
        np.testing.assert_allclose(kN_J, kN_num, atol=2e-5 * (1 + np.abs(kN_num).max()),
                                   err_msg=f"{name}: eq. (9)")


def test_coupling_tangent_and_curvature_eqs_14_to_19(cobot, rng):
    """The coupling curve's derivatives that the steering rates use (eqs. 16-18) and
    its signed curvature (eq. 19), and the chain (7), (9) -> (14), (15), agree with
    finite differences of r_i(s)."""
    name, architecture, kin, sample = cobot
    for _ in range(SAMPLES):
        R = sample(rng)
        T, kN = random_motion(rng, kin.task_dimension)
        J, dJ = kin.joint_jacobian(R), kin.joint_jacobian_derivative(R)
        T_J, _ = tf.joint_tangent(J, T)
        kN_J = tf.joint_curvature(J, dJ, T, kN)
        q = kin.joint_coordinates(R)
        D, dD = kin.transmission_matrices(q), kin.transmission_derivatives(q)
        Ji, h = kin.coupling_jacobians(R), kin.coupling_second_terms(R, T)
        for i in range(kin.cvt_count):
            t_num, kn_num = numeric_tangent_curvature(lambda X: kin.coupling_coordinates(X)[i], R, T, kN)
            tol = 2e-5 * (1 + np.abs(kn_num).max())
            velocity = tf.coupling_velocity(Ji[i], T.tolist())
            acceleration = tf.coupling_acceleration(Ji[i], h[i], kN.tolist())
            t_i, kn_i = tangent_and_curvature(np.array(velocity), np.array(acceleration))
            np.testing.assert_allclose(t_i, t_num, atol=1e-7, err_msg=f"{name}: eq. (17), CVT {i}")
            np.testing.assert_allclose(kn_i, kn_num, atol=tol, err_msg=f"{name}: eq. (18), CVT {i}")
            np.testing.assert_allclose(tf.coupling_tangent_from_joint(D[i], T_J)[0], t_i, atol=1e-10,
                                       err_msg=f"{name}: eq. (14)")
            np.testing.assert_allclose(tf.coupling_curvature_from_joint(D[i], T_J, kN_J, dD[i]), kn_i,
                                       atol=1e-8 * (1 + np.abs(kn_i).max()), err_msg=f"{name}: eq. (15)")
            # eq. (19): signed curvature is the rate of the tangent's angle
            beta = lambda s: math.atan2(*np.asarray(
                kin.coupling_jacobians(R + s * T + 0.5 * s * s * kN)[i] @ (T + s * kN))[::-1])
            ds_i = np.linalg.norm(np.asarray(Ji[i]) @ T)
            kappa_num = (beta(H) - beta(-H)) / (2 * H) / ds_i
            assert signed_curvature(velocity, acceleration) == pytest.approx(kappa_num, abs=tol)


def test_forward_transformation_inverts_steering_angles(cobot, rng):
    """tangent -> steering angles -> tangent gives T back (sections II-D, II-E)."""
    name, architecture, kin, sample = cobot
    for _ in range(SAMPLES):
        R = sample(rng)
        T, _ = random_motion(rng, kin.task_dimension)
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
    """Eq. (30), corrected: A Lambda = 0 for (N-1) x N matrices of several sizes (the
    scalar forms for N = 2, 3 and the determinants beyond)."""
    for N in (2, 3, 4, 6):
        A = rng.normal(size=(N - 1, N))
        Lam = np.array(tf.cofactor_vector(A.tolist()))
        np.testing.assert_allclose(A @ Lam, 0.0, atol=1e-12)
        assert np.linalg.norm(Lam) > 0.0


def test_steering_rates_realise_the_commanded_curvature(cobot, rng):
    """The whole curvature chain (eqs. 17-19, 22, 26): steering at phi_dot while moving
    at s_dot along T turns the forward tangent at dT/dt = kN s_dot."""
    name, architecture, kin, sample = cobot
    dt = 1e-6
    for _ in range(SAMPLES):
        R = sample(rng)
        T, kN = random_motion(rng, kin.task_dimension)
        phi = kin.steering_angles(R, T) + np.pi * rng.integers(0, 2, kin.cvt_count)  # some CVTs reversed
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
        T, _ = random_motion(rng, kin.task_dimension)
        phi = rng.uniform(-math.pi, math.pi, kin.cvt_count)
        V_J = kin.joint_jacobian(R) @ T * 1.3
        D = kin.transmission_matrices(kin.joint_coordinates(R))
        t = kin.coupling_tangents(phi)
        expected = [t[i] @ D[i] @ V_J for i in range(kin.cvt_count)]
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
        A = tf.constraint_matrix(kin.coupling_tangents(phi), J)
        T_svd, disagreement, rank_margin = tf._svd_null_vector(A)
        T_svd = tf.orient(T_svd, T)
        np.testing.assert_allclose(estimate.T, T_svd, atol=1e-9)
        assert estimate.disagreement == pytest.approx(disagreement, rel=1e-6, abs=1e-12)
        assert estimate.rank_margin == pytest.approx(rank_margin, rel=1e-6)


def test_scalar_null_vectors_equal_the_svd(cobot, rng):
    """The null vector, disagreement and rank margin of the running (scalar) routes are
    the SVD's, for the constraint matrix with unit coupling tangents."""
    name, architecture, kin, sample = cobot
    for _ in range(SAMPLES):
        R = sample(rng)
        phi = rng.uniform(-math.pi, math.pi, kin.cvt_count)
        estimate = kin.task_tangent(R, phi)
        A = tf.constraint_matrix(kin.coupling_tangents(phi), kin.coupling_jacobians(R))
        T_svd, disagreement, rank_margin = tf._svd_null_vector(A)
        np.testing.assert_allclose(estimate.T, tf.orient(T_svd, estimate.T), atol=1e-9, err_msg=name)
        assert estimate.disagreement == pytest.approx(disagreement, abs=1e-9), name
        assert estimate.rank_margin == pytest.approx(rank_margin, rel=1e-9), name
