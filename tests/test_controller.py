"""The path-following controller, eqs. (34)-(40): feedback linearisation and design."""

import math

import numpy as np
import pytest

from cobotfmi.core.controller import PathFollowingLaw, gains_from_poles, linearizing_input
from cobotfmi.core.errors import ControllerDesignError
from cobotfmi.core.paths import Circle

from conftest import random_unit


@pytest.mark.parametrize("n", [2, 3, 5])
def test_linearizing_input_gives_y_double_prime_equal_nu(n, rng):
    """With kN and s_p'' from eqs. (36), (37), (39), eq. (34) gives dR'' = nu (40)."""
    for _ in range(50):
        T, T_p = random_unit(rng, n), random_unit(rng, n)
        if abs(T @ T_p) < 0.1:
            continue
        kN_p = rng.normal(size=n)
        kN_p -= T_p * (T_p @ kN_p)
        s_p_prime = rng.uniform(-2, 2)
        nu = rng.normal(size=n)
        kN, s_p_ddot, singularity_margin, limited = linearizing_input(T, T_p, kN_p, s_p_prime, nu)
        assert not limited and singularity_margin == pytest.approx(T @ T_p)
        assert abs(kN @ T) < 1e-12, "kappa N must be perpendicular to T"
        y_ddot = kN - s_p_ddot * T_p - s_p_prime**2 * kN_p  # eq. (34)
        np.testing.assert_allclose(y_ddot, nu, atol=1e-10)
        # the same through the matrix form U = M^-1 (nu - b), eqs. (38), (39)
        M = np.eye(n) - np.outer(T, T) - np.outer(T_p, T)
        U = np.linalg.solve(M, nu + s_p_prime**2 * kN_p)
        assert np.linalg.det(M) == pytest.approx(-(T @ T_p))
        assert s_p_ddot == pytest.approx(T @ U)
        np.testing.assert_allclose(kN, U - T * (T @ U), atol=1e-9)


@pytest.mark.parametrize("singularity_margin", [0.01, -0.01, 0.0], ids=["just-positive", "just-negative", "zero"])
def test_singularity_is_detected_and_the_command_bounded(singularity_margin):
    """Below the threshold |T . T_p| is replaced by the threshold with the sign of
    T . T_p: s_p'' = -(T . w) / (sign(c) threshold), and kappa N follows eq. (37)."""
    threshold = 0.05
    T = np.array([1.0, 0.0])
    T_p = np.array([singularity_margin, math.sqrt(1.0 - singularity_margin**2)])
    nu = np.array([0.7, -0.4])
    kN_p = np.array([0.3, 0.0]) - T_p * (T_p @ np.array([0.3, 0.0]))
    kN, s_p_ddot, c, limited = linearizing_input(T, T_p, kN_p, 1.2, nu, threshold)
    w = nu + 1.2**2 * kN_p
    assert limited and c == pytest.approx(singularity_margin)
    assert s_p_ddot == pytest.approx(-(T @ w) / math.copysign(threshold, singularity_margin))
    v = w + s_p_ddot * T_p
    np.testing.assert_allclose(kN, v - T * (T @ v), atol=1e-12)
    assert np.all(np.isfinite(kN))


@pytest.mark.parametrize("poles, gains", [([-2, -2], (4.0, 4.0)), ([-1, -3], (3.0, 4.0)),
                                          ([-1 + 2j, -1 - 2j], (5.0, 2.0))],
                         ids=["double", "distinct", "complex"])
def test_gains_from_poles(poles, gains):
    assert gains_from_poles(poles) == pytest.approx(gains)
    k_p, k_d = gains
    np.testing.assert_allclose(sorted(np.roots([1, k_d, k_p]), key=lambda z: (z.real, z.imag)),
                               sorted(np.array(poles, dtype=complex), key=lambda z: (z.real, z.imag)))


@pytest.mark.parametrize("poles, match", [([-2, 1], "left half-plane"), ([0, -1], "left half-plane"),
                                          ([-1 + 1j, -1 + 1j], "conjugate pair"), ([-1], "exactly 2"),
                                          ([-1, float("nan")], "finite"), ("ab", "two numbers")],
                         ids=["unstable", "marginal", "not-conjugate", "one-pole", "nan", "text"])
def test_bad_poles_are_rejected(poles, match):
    with pytest.raises(ControllerDesignError, match=match):
        gains_from_poles(poles)


def test_controller_initial_state_defaults():
    controller = PathFollowingLaw(Circle([0.0, 0.0], 1.0))
    s_p, s_p_prime = controller.initial_state(np.array([0.0, 2.0]), np.array([1.0, 0.0]))
    assert s_p == pytest.approx(math.pi / 2)
    assert s_p_prime == pytest.approx(-1.0)
