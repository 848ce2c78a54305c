"""The derived Jacobians against the paper's hand-derived ones, eqs. (43)-(46), (49), (50)."""

import math

import numpy as np
import pytest

from cobotfmi.cobots import JIB, SCOOTER
from cobotfmi.core.geometry import signed_curvature, tangent_and_curvature
from cobotfmi.core.transforms import (coupling_acceleration, coupling_curvature_from_joint,
                                      coupling_velocity, joint_curvature, joint_tangent)

from conftest import random_motion


@pytest.fixture
def jib_samples(rng):
    out = []
    for _ in range(20):
        r, a = rng.uniform(0.3, 3.0), rng.uniform(-math.pi, math.pi)
        out.append(np.array([r * math.cos(a), r * math.sin(a)]))
    return out


def test_jib_joint_jacobian_eq_43(jib_samples):
    kin = JIB.kinematics()
    for R in jib_samples:
        x, y = R
        r = math.hypot(x, y)
        J = np.array([[r * x, r * y], [-y, x]]) / r**2
        np.testing.assert_allclose(kin.joint_jacobian(R), J, atol=1e-12)


@pytest.mark.parametrize("rho", [1.0, 0.25, 3.0])
def test_jib_transmission_matrix_eq_44(rho):
    """D_1 = diag(1/rho, 1): theta_1 = r/rho, theta_2 = theta (reading notes, item 3)."""
    kin = JIB.kinematics({"rho": rho})
    np.testing.assert_allclose(kin.transmission_matrices([1.0, 0.3])[0], np.diag([1 / rho, 1.0]))
    np.testing.assert_allclose(kin.transmission_derivatives([1.0, 0.3]), 0.0)


def test_jib_hessians_eqs_45_46(jib_samples, rng):
    """T^T dJ/dR T = [T^T H11 T, T^T H12 T] with the printed H11, H12."""
    kin = JIB.kinematics()
    for R in jib_samples:
        x, y = R
        r = math.hypot(x, y)
        H11 = np.array([[y * y, -x * y], [-x * y, x * x]]) / r**3
        H12 = np.array([[2 * x * y, y * y - x * x], [y * y - x * x, -2 * x * y]]) / r**4
        dJ = kin.joint_jacobian_derivative(R)
        np.testing.assert_allclose(dJ[0], H11, atol=1e-12)
        np.testing.assert_allclose(dJ[1], H12, atol=1e-12)
        T, _ = random_motion(rng, 2)
        h = np.einsum("ijk,j,k->i", dJ, T, T)
        np.testing.assert_allclose(h, [T @ H11 @ T, T @ H12 @ T], atol=1e-12)


def test_scooter_jacobians_eq_49_and_hessians_eq_50(rng):
    kin = SCOOTER.kinematics()
    l = np.array(kin.parameters).reshape(3, 2)
    for _ in range(20):
        R = np.array([*rng.uniform(-2, 2, 2), rng.uniform(-math.pi, math.pi)])
        s, c = math.sin(R[2]), math.cos(R[2])
        J = kin.joint_jacobian(R)
        dJ = kin.joint_jacobian_derivative(R)
        for i, (l1, l2) in enumerate(l):
            J_i = np.array([[1, 0, -l1 * s - l2 * c], [0, 1, l1 * c - l2 * s]])
            np.testing.assert_allclose(J[2 * i:2 * i + 2], J_i, atol=1e-12)
            H_i1 = np.zeros((3, 3))
            H_i1[2, 2] = -l1 * c + l2 * s
            H_i2 = np.zeros((3, 3))
            H_i2[2, 2] = -l1 * s - l2 * c
            np.testing.assert_allclose(dJ[2 * i], H_i1, atol=1e-12)
            np.testing.assert_allclose(dJ[2 * i + 1], H_i2, atol=1e-12)
            D = kin.transmission_matrices(kin.joint_coordinates(R))[i]
            expected = np.zeros((2, 6))
            expected[:, 2 * i:2 * i + 2] = np.eye(2)
            np.testing.assert_allclose(D, expected)


def test_printed_eq_15_holds_for_constant_transmissions(jib_samples, rng):
    """For the jib (constant D_1) the printed eq. (15), without a dD/dq term, is exact."""
    kin = JIB.kinematics({"rho": 0.7})
    for R in jib_samples:
        T, kN = random_motion(rng, 2)
        J, dJ = kin.joint_jacobian(R), kin.joint_jacobian_derivative(R)
        T_J, _ = joint_tangent(J, T)
        kN_J = joint_curvature(J, dJ, T, kN)
        D = kin.transmission_matrices(kin.joint_coordinates(R))[0]
        kn_1 = coupling_curvature_from_joint(D, T_J, kN_J)
        # the direct route that the steering rates use (eqs. 16-19)
        J_1 = kin.coupling_jacobians(R)[0]
        velocity = coupling_velocity(J_1, T)
        acceleration = coupling_acceleration(J_1, kin.coupling_second_terms(R, T)[0], kN)
        t_1, kn_direct = tangent_and_curvature(np.array(velocity), np.array(acceleration))
        np.testing.assert_allclose(kn_1, kn_direct, atol=1e-10)
        assert signed_curvature(t_1, kn_1) == pytest.approx(
            signed_curvature(velocity, acceleration), rel=1e-10, abs=1e-12)
