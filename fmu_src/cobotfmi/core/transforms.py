"""Tangent and curvature transformations between the kinematic spaces (section II).

Notation (shapes for a task space of dimension n, a joint space of dimension N):

===========  =========  ==============================================================
T, kN        (n,)       unit tangent and curvature vector in task space C_T
J            (N, n)     joint Jacobian dq/dR of q = L(R), eq. (6)
dJ           (N, n, n)  its derivative, dJ[i, j, k] = d J_ij / d R_k, eq. (10)
T_J, kN_J    (N,)       unit tangent and curvature vector in joint space C_J
D_i          (2, N)     transmission matrix dM_i/dq of r_i = M_i(q), eq. (14)
J_i          (2, n)     coupling Jacobian dr_i/dR = D_i J, eq. (16)
dJ_i         (2, n, n)  its derivative with respect to R
t_i, kn_i    (2,)       unit tangent and curvature vector in coupling space Sigma_i
===========  =========  ==============================================================

The "inverse" transformations carry a task-space motion (T, kappa N) down to joint
and coupling spaces (eqs. 7, 9, 14, 15, 17, 18); the "forward" ones carry the
coupling tangents set by the steering angles up to joint and task space
(eqs. 27-31 and 33), or, for a redundant cobot, directly to task space by the null
vector of the stacked constraints (reading notes, item 5).
"""

import math

import numpy as np

from .errors import CobotValueError, SingularConfigurationError
from .geometry import cross2, normalize


def second_order_term(dJ, T):
    """The column T^T (dJ/dR) T of eq. (10).

    {T^T dJ/dR T}_i = sum_j sum_k dJ_ij/dR_k T_k T_j. It is the second derivative
    d^2 q / d s^2 of q(R(s)) along a straight line R(s) = R + s T.

    Parameters
    ----------
    dJ : ndarray, shape (m, n, n)
        dJ[i, j, k] = d J_ij / d R_k.
    T : ndarray, shape (n,)
    """
    return np.einsum("ijk,j,k->i", dJ, T, T)


def _unit_and_ratio(X, equation, what):
    """X/|X| and |X|: the tangent of a mapped curve and its speed ratio."""
    ratio = math.sqrt(float(X @ X))
    if not ratio > 0.0:
        raise SingularConfigurationError(f"{what} = 0: the motion does not move it ({equation})")
    return X / ratio, ratio


def _projected_curvature(t, ratio, X2):
    """(I - t t^T) X2 / ratio^2: eq. (8) applied to the second derivative X2 of a
    mapped curve whose first derivative has unit direction t and length ratio."""
    return (X2 - t * float(t @ X2)) / ratio**2


def joint_tangent(J, T):
    """Tangent transformation C_J <- C_T, eq. (7): T_J = J T / |J T|.

    Returns
    -------
    T_J : ndarray, shape (N,)
    speed_ratio : float
        |J T| = ds_J / ds, the joint-space speed per unit task-space path length.
    """
    return _unit_and_ratio(J @ T, "eq. 7", "J T")


def joint_curvature(J, dJ, T, kN):
    """Curvature transformation C_J <- C_T, eq. (9).

    kappa_J N_J = (I - T_J T_J^T) [T^T (dJ/dR) T + J kappa N] / |J T|^2.
    """
    T_J, ratio = joint_tangent(J, T)
    return _projected_curvature(T_J, ratio, second_order_term(dJ, T) + J @ kN)


def coupling_tangent_from_joint(D_i, T_J):
    """Tangent transformation Sigma_i <- C_J, eq. (14): t_i = D_i T_J / |D_i T_J|.

    Returns
    -------
    t_i : ndarray, shape (2,)
    speed_ratio : float
        |D_i T_J| = ds_i / ds_J.
    """
    return _unit_and_ratio(D_i @ T_J, "eq. 14", "D_i T_J")


def coupling_curvature_from_joint(D_i, T_J, kN_J, dD_i=None):
    """Curvature transformation Sigma_i <- C_J, eq. (15).

    kappa_i n_i = (I - t_i t_i^T) [T_J^T (dD_i/dq) T_J + D_i kappa_J N_J] / |D_i T_J|^2.

    The paper's eq. (15) is the case of a constant transmission matrix (dD_i/dq = 0,
    the usual case of gears and cable drives); ``dD_i`` (shape (2, N, N),
    [a, j, k] = d (D_i)_aj / d q_k) adds the term that a configuration-dependent
    D_i needs, exactly as eq. (9) does for J.
    """
    t_i, ratio = coupling_tangent_from_joint(D_i, T_J)
    X2 = D_i @ kN_J
    if dD_i is not None:
        X2 = X2 + second_order_term(dD_i, T_J)
    return _projected_curvature(t_i, ratio, X2)


def coupling_tangent(J_i, T):
    """Tangent transformation Sigma_i <- C_T, eq. (17): t_i = J_i T / |J_i T|.

    Returns
    -------
    t_i : ndarray, shape (2,)
    speed_ratio : float
        |J_i T| = ds_i / ds.
    """
    return _unit_and_ratio(J_i @ T, "eq. 17", "J_i T")


def coupling_curvature(J_i, dJ_i, T, kN):
    """Curvature transformation Sigma_i <- C_T, eq. (18).

    kappa_i n_i = (I - t_i t_i^T) [T^T (dJ_i/dR) T + J_i kappa N] / |J_i T|^2.
    """
    t_i, ratio = coupling_tangent(J_i, T)
    return _projected_curvature(t_i, ratio, second_order_term(dJ_i, T) + J_i @ kN)


def signed_curvature(t_i, kn_i):
    """Signed curvature kappa_i = d beta_i / d s_i of a planar curve, eq. (19).

    For a unit tangent t and curvature vector kappa n = dt/ds, d beta/ds = t x kappa n.
    """
    return cross2(t_i, kn_i)


def constraint_matrix(tangents, transmissions):
    """The stacked constraints of eq. (29): rows (W t_i)^T D_i.

    With W the 90-degree rotation of eq. (27), each row says that D_i T_J is
    parallel to t_i, eq. (28). Passing the coupling Jacobians J_i instead of the D_i
    gives the same constraints on the task-space tangent T (by eq. 16).

    Parameters
    ----------
    tangents : sequence of ndarray, shape (2,)
        The coupling tangents t_i.
    transmissions : sequence of ndarray, shape (2, N)
        The matching D_i (or J_i).

    Returns
    -------
    A : ndarray, shape (p, N)
    """
    t = np.asarray(tangents, dtype=float)
    D = np.asarray(transmissions, dtype=float)
    return -t[:, 1, None] * D[:, 0, :] + t[:, 0, None] * D[:, 1, :]


def cofactor_vector(A):
    """The cofactor vector Lambda of eq. (30), corrected, with A Lambda = 0.

    For A of shape (N-1, N), Lambda_k = (-1)^(k+1) det(A without column k),
    k = 1..N (reading notes, item 4). Lambda spans the null space of A when A has
    full row rank (Lambda is then non-zero).
    """
    rows, columns = A.shape
    if rows != columns - 1:
        raise CobotValueError(
            f"the cofactor vector needs an (N-1) x N matrix, got shape {A.shape}")
    if columns == 2:
        return np.array([A[0, 1], -A[0, 0]])
    return np.array([(-1) ** k * np.linalg.det(np.delete(A, k, axis=1))
                     for k in range(columns)])


def joint_tangent_from_couplings(tangents, transmissions):
    """Forward tangent transformation Sigma_i -> C_J, eqs. (27)-(31).

    T_J = Lambda / |Lambda| for the non-redundant case (n - 1 CVTs, N = n). The sign
    of the result is that of the cofactor vector; orient it with :func:`orient`.

    Raises
    ------
    SingularConfigurationError
        If the constraints are dependent (Lambda = 0).
    """
    Lam = cofactor_vector(constraint_matrix(tangents, transmissions))
    norm = math.sqrt(float(Lam @ Lam))
    if not norm > 1e-300:
        raise SingularConfigurationError(
            "the CVT constraints are dependent (cofactor vector Lambda = 0, eq. 31): "
            "the allowed direction is not unique")
    return Lam / norm


def task_tangent_from_joint(J, T_J):
    """Forward tangent transformation C_J -> C_T, eq. (33), for a square J.

    T = J^-1 T_J / |J^-1 T_J|.
    """
    try:
        X = np.linalg.solve(J, T_J)
    except np.linalg.LinAlgError as error:
        raise SingularConfigurationError(f"the joint Jacobian J is singular (eq. 33): {error}")
    return normalize(X, "J^-1 T_J")


def task_tangent_from_couplings(tangents, coupling_jacobians):
    """Task-space tangent T from the coupling tangents, for any number of CVTs.

    T spans the null space of A, whose rows are (W t_i)^T J_i (reading notes,
    item 5). With n - 1 CVTs this is the cofactor vector of eq. (30); with more
    (a redundant cobot such as Scooter) it is the right singular vector of A for its
    smallest singular value: the least-squares answer when the CVTs disagree.

    Returns
    -------
    T : ndarray, shape (n,)
        A unit null vector of A (its sign is arbitrary; see :func:`orient`).
    disagreement : float
        The smallest singular value of A when A has n or more rows (zero when the
        CVTs agree on one allowed direction), else 0.
    margin : float
        The next-smallest singular value: how far the constraints are from leaving
        more than one direction free (a small margin means a singular set-up, such as
        two coincident wheel axes).
    """
    A = constraint_matrix(tangents, coupling_jacobians)
    rows, n = A.shape
    if rows < n - 1:
        raise CobotValueError(
            f"{rows} CVT constraints cannot fix a direction in a {n}-dimensional task space")
    if rows == 1 and n == 2:
        # One CVT in a plane: the cofactor vector of eq. (30) is the null vector.
        Lam = np.array([A[0, 1], -A[0, 0]])
        norm = math.sqrt(float(Lam @ Lam))
        if not norm > 0.0:
            raise SingularConfigurationError(
                "the CVT constraint is degenerate (W t_1)^T J_1 = 0: no allowed direction")
        return Lam / norm, 0.0, norm
    _, singular_values, Vt = np.linalg.svd(A)
    if rows >= n:
        disagreement = float(singular_values[n - 1])
        margin = float(singular_values[n - 2]) if n >= 2 else math.inf
    else:
        disagreement = 0.0
        margin = float(singular_values[n - 2])
    return Vt[n - 1], disagreement, margin


def orient(T, reference):
    """Return T or -T, whichever has a non-negative inner product with ``reference``.

    A null vector has no sign (reading notes, item 7): the allowed direction is kept
    continuous along the motion by agreeing with the previous one.
    """
    return -T if float(T @ reference) < 0.0 else T
