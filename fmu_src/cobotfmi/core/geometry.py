"""Curve geometry (paper section II-A): input checks for vectors, the unit tangent
and curvature vector of a curve in any dimension (eqs. 1-3, 8), and the signed
curvature of a planar curve (eq. 19)."""

import math

import numpy as np

from .errors import CobotValueError, InvalidTangentError

#: Tolerance on |T| - 1 for vectors that must be unit tangents.
UNIT_TOLERANCE = 1e-6


def as_finite_vector(value, name, size=None):
    """Return ``value`` as a 1-D float array, checking that it is finite.

    Parameters
    ----------
    value : array_like
        The vector.
    name : str
        Its name, used in the error message.
    size : int, optional
        The expected number of elements.

    Raises
    ------
    CobotValueError
        If the value is not a finite vector of the expected size.
    """
    array = np.asarray(value, dtype=float)
    if array.ndim != 1 or (size is not None and array.shape[0] != size):
        expected = f"a vector of {size} elements" if size is not None else "a 1-D vector"
        raise CobotValueError(f"{name} must be {expected}, got shape {array.shape}")
    if not all(map(math.isfinite, array.tolist())):
        raise CobotValueError(f"{name} must be finite, got {array.tolist()}")
    return array


def check_unit_tangent(T, name="T", size=None, tolerance=UNIT_TOLERANCE):
    """Return ``T`` as an array after checking that it is a finite unit vector.

    Raises
    ------
    InvalidTangentError
        If T contains NaN or infinity, or if | |T| - 1 | exceeds ``tolerance``.
    """
    array = np.asarray(T, dtype=float)
    if array.ndim != 1 or (size is not None and array.shape[0] != size):
        expected = f"a vector of {size} elements" if size is not None else "a 1-D vector"
        raise InvalidTangentError(f"{name} must be {expected}, got shape {array.shape}")
    if not np.all(np.isfinite(array)):
        raise InvalidTangentError(f"{name} must be finite, got {array.tolist()}")
    norm = math.sqrt(float(array @ array))
    if abs(norm - 1.0) > tolerance:
        raise InvalidTangentError(
            f"{name} must be a unit vector (|{name}| = 1 within {tolerance:g}), "
            f"got |{name}| = {norm:.9g}"
        )
    return array


def normalize(X, name="vector"):
    """Return X/|X|.

    Raises
    ------
    CobotValueError
        If X is zero or not finite.
    """
    norm = math.sqrt(float(X @ X))
    if not (norm > 0.0 and math.isfinite(norm)):
        raise CobotValueError(f"cannot normalise {name} = {np.asarray(X).tolist()}: "
                              "expected a finite, non-zero vector")
    return X / norm


def normalized_derivative(X, dX):
    """Derivative of A = X/|X| given the derivative dX of X, eq. (8).

    A' = (I - A A^T) X' / |X|.

    Returns
    -------
    A, dA : ndarray
        The unit vector and its derivative (with respect to the same parameter as dX).
    """
    norm = math.sqrt(float(X @ X))
    A = X / norm
    dA = (dX - A * float(A @ dX)) / norm
    return A, dA


def tangent_and_curvature(dR_du, d2R_du2):
    """Unit tangent T and curvature vector kappa N of a curve, eqs. (1)-(3).

    For a curve R(u) with any regular parameter u, ds/du = |dR/du| (eq. 1),
    T = dR/ds (eq. 2) and kappa N = dT/ds (eq. 3) = (I - T T^T) R_uu / |R_u|^2.

    Parameters
    ----------
    dR_du, d2R_du2 : ndarray, shape (n,)
        First and second derivatives of R with respect to u.

    Returns
    -------
    T : ndarray, shape (n,)
        Unit tangent (dimensionless).
    kN : ndarray, shape (n,)
        Curvature vector, in 1/(unit of R).
    """
    speed = math.sqrt(float(dR_du @ dR_du))
    T, dT_du = normalized_derivative(dR_du, d2R_du2)
    return T, dT_du / speed


def cross2(a, b):
    """The scalar cross product a x b = a1 b2 - a2 b1 of two planar vectors."""
    return a[0] * b[1] - a[1] * b[0]


def signed_curvature(velocity, acceleration, speed=None):
    """Signed curvature kappa = d beta / d s of a planar curve, eq. (19).

    For a curve r(u) with any regular parameter u, X = dr/du and X' = d^2r/du^2:
    kappa = (X x X') / |X|^3, which is t x kappa n (eq. 19) with the curvature
    vector kappa n = (I - t t^T) X' / |X|^2 of eqs. (3), (8); the projection drops
    out of the cross product. Positive when the curve turns counter-clockwise.

    Parameters
    ----------
    velocity, acceleration : pairs of floats
        X and X'.
    speed : float, optional
        |X| if the caller has it already.
    """
    if speed is None:
        speed = math.hypot(velocity[0], velocity[1])
    return (velocity[0] * acceleration[1] - velocity[1] * acceleration[0]) / speed**3  # X x X'
