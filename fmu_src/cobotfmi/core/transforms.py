"""Tangent and curvature transformations between the kinematic spaces (section II).

One function per formula. Shapes for a task space of dimension n and a joint space
of dimension N: T, kN (n,) in task space; J (N, n) = dq/dR (eq. 6) and dJ (N, n, n)
its derivative; T_J, kN_J (N,) in joint space; D_i (2, N) = dM_i/dq (eq. 14);
J_i (2, n) = D_i J (eq. 16) and dJ_i (2, n, n); t_i, kn_i (2,) in coupling space.

What the running cobot calls (:mod:`cobotfmi.core.kinematics`):
:func:`coupling_velocity`, :func:`coupling_acceleration` and
:func:`~cobotfmi.core.geometry.signed_curvature` (eqs. 16-19); :func:`constraint_matrix`,
:func:`task_tangent_from_couplings` and :func:`null_vector` with its scalar
specialisations (eqs. 27-31); :func:`orient`.
These take the generated maps' nested tuples (or arrays) and work in Python scalars,
which is faster than numpy for vectors of two or three elements. The joint-space
route (eqs. 7, 9, 14, 15, 33) is the paper's way to the same results; the tests
check that both routes agree. Design notes: ``docs/core.md``.
"""

import math

import numpy as np

from .errors import CobotValueError, SingularConfigurationError
from .geometry import normalize, tangent_and_curvature


def second_order_term(dJ, T):
    """The column T^T (dJ/dR) T of eq. (10), shape (m,).

    {T^T dJ/dR T}_i = sum_j sum_k dJ_ij/dR_k T_k T_j: the second derivative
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


# -- the joint-space route, C_T -> C_J -> Sigma_i (eqs. 7, 9, 14, 15) ---------------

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

    kappa_J N_J = (I - T_J T_J^T) [T^T (dJ/dR) T + J kappa N] / |J T|^2: the curvature
    of q(s) from its derivatives J T and T^T (dJ/dR) T + J kappa N (eqs. 1-3, 8).
    """
    joint_tangent(J, T)  # raises when J T = 0
    return tangent_and_curvature(J @ T, second_order_term(dJ, T) + J @ kN)[1]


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
    """Curvature transformation Sigma_i <- C_J, eq. (15), corrected.

    kappa_i n_i = (I - t_i t_i^T) [T_J^T (dD_i/dq) T_J + D_i kappa_J N_J] / |D_i T_J|^2.

    The paper's eq. (15) is the case of a constant transmission matrix (dD_i/dq = 0,
    the usual case of gears and cable drives); ``dD_i`` (shape (2, N, N),
    [a, j, k] = d (D_i)_aj / d q_k) adds the term that a configuration-dependent
    D_i needs, exactly as eq. (9) does for J.
    """
    coupling_tangent_from_joint(D_i, T_J)  # raises when D_i T_J = 0
    X2 = D_i @ kN_J
    if dD_i is not None:
        X2 = X2 + second_order_term(dD_i, T_J)
    return tangent_and_curvature(D_i @ T_J, X2)[1]


# -- the direct route, C_T -> Sigma_i (eqs. 16-19), in scalars ----------------------

def coupling_velocity(J_i, T):
    """r_i' = J_i T = dr_i/ds, the coupling curve's velocity per unit task-space path
    length (eqs. 16, 17): its direction is t_i of eq. (17), its length the speed
    ratio |J_i T| = ds_i/ds.

    Parameters
    ----------
    J_i : pair of sequences of n floats
        The rows of the coupling Jacobian J_i.
    T : sequence of n floats
        Unit tangent in task space (a list is fastest).

    Returns
    -------
    tuple of two floats
        In coupling units per length unit.
    """
    row_x, row_y = J_i
    return (sum(a * b for a, b in zip(row_x, T)), sum(a * b for a, b in zip(row_y, T)))


def coupling_acceleration(J_i, h_i, kN):
    """r_i'' = h_i + J_i kappa N = d^2 r_i/ds^2, the bracket of eq. (18).

    The second derivative of the coupling curve r_i(s) = M_i(L(R(s))) for a task-space
    curve with curvature vector kappa N, with h_i = T^T (dJ_i/dR) T (eq. 10, the
    generated ``coupling_second_terms``). With :func:`coupling_velocity` it gives the
    signed curvature of eq. (19) by :func:`~cobotfmi.core.geometry.signed_curvature`
    (the projection of eq. 18 drops out of it), and the curvature vector of eq. (18)
    by :func:`~cobotfmi.core.geometry.tangent_and_curvature`.

    Returns
    -------
    tuple of two floats
        In coupling units per length unit squared.
    """
    (row_x, row_y), (h_x, h_y) = J_i, h_i
    return (h_x + sum(a * b for a, b in zip(row_x, kN)), h_y + sum(a * b for a, b in zip(row_y, kN)))


# -- the forward route, Sigma_i -> C_T (eqs. 27-31, 33) -----------------------------

def constraint_matrix(tangents, transmissions):
    """The stacked constraints of eq. (29): rows a_i = (W t_i)^T D_i.

    With W the 90-degree rotation of eq. (27), each row says that D_i T_J is
    parallel to t_i, eq. (28). Passing the coupling Jacobians J_i instead of the D_i
    gives the same constraints on the task-space tangent T (by eq. 16).

    Parameters
    ----------
    tangents : sequence of pairs of floats
        The coupling tangents t_i.
    transmissions : sequence of pairs of rows
        The matching D_i (or J_i), shape (2, N) each.

    Returns
    -------
    A : list of lists of floats, shape (p, N)
    """
    return [[t1 * gy - t2 * gx for gx, gy in zip(row_x, row_y)]
            for (t1, t2), (row_x, row_y) in zip(tangents, transmissions)]


def cofactor_vector(A):
    """The cofactor vector Lambda of eq. (30), corrected, with A Lambda = 0.

    For A of shape (N-1, N), Lambda_k = (-1)^(k+1) det(A without column k),
    k = 1..N (reading notes, item 4): (a_12, -a_11) for N = 2, the cross product
    a_1 x a_2 for N = 3, determinants beyond. Lambda spans the null space of A when A
    has full row rank (Lambda is then non-zero).

    Returns
    -------
    tuple of N floats
    """
    rows, columns = len(A), len(A[0])
    if rows != columns - 1:
        raise CobotValueError(
            f"the cofactor vector needs an (N-1) x N matrix, got shape ({rows}, {columns})")
    if columns == 2:
        (a0, a1), = A
        return (a1, -a0)
    if columns == 3:
        (a0, a1, a2), (b0, b1, b2) = A
        return (a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0)
    A = np.asarray(A, dtype=float)
    return tuple(float((-1) ** k * np.linalg.det(np.delete(A, k, axis=1))) for k in range(columns))


def null_vector(A):
    """A unit null vector of the constraint matrix A (eq. 29), least squares if p >= n.

    With n - 1 rows (n = 2, 3) it is the normalised cofactor vector of eq. (30); for
    three rows in three dimensions the adjugate iteration of
    :func:`_adjugate_null_vector`; otherwise, and wherever that iteration does not
    converge, the right singular vector of A for its smallest singular value (reading
    notes, item 5). The tests hold the scalar routes to the SVD.

    Parameters
    ----------
    A : sequence of p rows of n floats

    Returns
    -------
    T : list of n floats
        The unit null vector; its sign is arbitrary (see :func:`orient`).
    disagreement : float
        The smallest singular value of A when p >= n (zero when the CVTs agree on
        one allowed direction), else 0.
    rank_margin : float
        The smallest singular value that is not the disagreement (the (n-1)-th):
        how far the constraints are from leaving more than one direction free.

    Raises
    ------
    SingularConfigurationError
        If the constraints leave more than one direction free (Lambda = 0, eq. 31).
    """
    rows, n = len(A), len(A[0])
    if rows < n - 1:
        raise CobotValueError(
            f"{rows} CVT constraints cannot fix a direction in a {n}-dimensional task space")
    if rows == n - 1 and n in (2, 3):
        return _cofactor_null_vector(A)
    if rows == 3 and n == 3:
        found = _adjugate_null_vector(A)
        if found is not None:
            return found
    return _svd_null_vector(A)


def _cofactor_null_vector(A):
    """:func:`null_vector` for an (n-1) x n matrix, n = 2 or 3, by eq. (30).

    The rank margin is the smallest singular value of A: |a_1| for n = 2, and for
    n = 3 the square root of the smaller eigenvalue of the Gram matrix of the rows.
    """
    lam = cofactor_vector(A)
    if len(lam) == 2:
        (a0, a1), = A
        rank_margin = math.hypot(a0, a1)  # the singular value of the 1 x 2 matrix A
    else:
        (a0, a1, a2), (b0, b1, b2) = A
        aa, bb, ab = a0 * a0 + a1 * a1 + a2 * a2, b0 * b0 + b1 * b1 + b2 * b2, a0 * b0 + a1 * b1 + a2 * b2
        # smaller singular value of the 2 x 3 matrix A: eigenvalues of [[aa, ab], [ab, bb]]
        rank_margin = math.sqrt(max(0.5 * (aa + bb - math.hypot(aa - bb, 2.0 * ab)), 0.0))
    norm = math.sqrt(sum(c * c for c in lam))
    if not norm > 1e-300:
        raise SingularConfigurationError(
            "the CVT constraints are dependent (cofactor vector Lambda = 0, eq. 31): "
            "the allowed direction is not unique")
    return [c / norm for c in lam], 0.0, rank_margin


def _gram_and_adjugate(A):
    """S = A^T A and its adjugate adj(S) = det(S) S^-1 for three rows of three."""
    (a0, a1, a2), (b0, b1, b2), (c0, c1, c2) = A
    S = [[a0 * a0 + b0 * b0 + c0 * c0, a0 * a1 + b0 * b1 + c0 * c1, a0 * a2 + b0 * b2 + c0 * c2],
         [0.0, a1 * a1 + b1 * b1 + c1 * c1, a1 * a2 + b1 * b2 + c1 * c2],
         [0.0, 0.0, a2 * a2 + b2 * b2 + c2 * c2]]
    S[1][0], S[2][0], S[2][1] = S[0][1], S[0][2], S[1][2]
    adj = [[S[1][1] * S[2][2] - S[1][2] * S[2][1], S[0][2] * S[2][1] - S[0][1] * S[2][2],
            S[0][1] * S[1][2] - S[0][2] * S[1][1]],
           [S[1][2] * S[2][0] - S[1][0] * S[2][2], S[0][0] * S[2][2] - S[0][2] * S[2][0],
            S[0][2] * S[1][0] - S[0][0] * S[1][2]],
           [S[1][0] * S[2][1] - S[1][1] * S[2][0], S[0][1] * S[2][0] - S[0][0] * S[2][1],
            S[0][0] * S[1][1] - S[0][1] * S[1][0]]]
    return S, adj


def _pairwise_cross_sum(A):
    """The sum of the rows' pairwise cross products, each signed to agree with the
    largest: exactly the null vector (times a scale) when the rows have rank 2."""
    a, b, c = A
    crosses = [cofactor_vector((a, b)), cofactor_vector((b, c)), cofactor_vector((c, a))]
    largest = max(crosses, key=lambda x: x[0] * x[0] + x[1] * x[1] + x[2] * x[2])
    v = [0.0, 0.0, 0.0]
    for x in crosses:
        sign = 1.0 if x[0] * largest[0] + x[1] * largest[1] + x[2] * largest[2] >= 0.0 else -1.0
        v = [v[k] + sign * x[k] for k in range(3)]
    return v


def _adjugate_null_vector(A):
    """:func:`null_vector` for three rows in three dimensions (Scooter), in scalars.

    The least-squares null vector of A is the eigenvector of S = A^T A for its
    smallest eigenvalue. The adjugate adj(S) has the eigenvalues l1 l2 > l1 l3 > l2 l3
    with the same eigenvectors, so power iteration on it, started from the sum of the
    rows' pairwise cross products, converges by the factor (sigma_3/sigma_2)^2 per
    step (one step when the CVTs agree to 1e-4). The disagreement sigma_3 is |A T|;
    the rank margin sigma_2 follows from the invariants of S. Returns None where the
    iteration has not converged to 1e-12 (CVTs far from agreeing, or a degenerate
    set-up): the SVD decides there.
    """
    S, adj = _gram_and_adjugate(A)
    x = start = _pairwise_cross_sum(A)
    change = math.inf
    for _ in range(8):
        y = [adj[i][0] * x[0] + adj[i][1] * x[1] + adj[i][2] * x[2] for i in range(3)]
        norm = math.sqrt(y[0] * y[0] + y[1] * y[1] + y[2] * y[2])
        if not norm > 1e-300:
            break
        y = [c / norm for c in y]
        change = abs(y[0] - x[0]) + abs(y[1] - x[1]) + abs(y[2] - x[2]) if x is not start else math.inf
        x = y
        if change < 1e-15:
            break
    if not change < 1e-12:
        return None
    T = x
    residual = [r[0] * T[0] + r[1] * T[1] + r[2] * T[2] for r in A]
    disagreement = math.sqrt(sum(r * r for r in residual))
    trace = S[0][0] + S[1][1] + S[2][2]
    pairs = adj[0][0] + adj[1][1] + adj[2][2]        # l1 l2 + l1 l3 + l2 l3
    lam3 = disagreement * disagreement
    total, product = trace - lam3, pairs - lam3 * (trace - lam3)
    lam2 = 0.5 * (total - math.sqrt(max(total * total - 4.0 * product, 0.0)))
    return T, disagreement, math.sqrt(max(lam2, 0.0))


def _svd_null_vector(A):
    """:func:`null_vector` for any shape, by the singular value decomposition."""
    A = np.asarray(A, dtype=float)
    rows, n = A.shape
    _, singular_values, Vt = np.linalg.svd(A)
    if rows >= n:
        disagreement = float(singular_values[n - 1])
        rank_margin = float(singular_values[n - 2]) if n >= 2 else math.inf
    else:
        disagreement = 0.0
        rank_margin = float(singular_values[n - 2])
    return Vt[n - 1].tolist(), disagreement, rank_margin


def joint_tangent_from_couplings(tangents, transmissions):
    """Forward tangent transformation Sigma_i -> C_J, eqs. (27)-(31).

    T_J = Lambda / |Lambda| for the non-redundant case (n - 1 CVTs, N = n), by
    :func:`null_vector`. Its sign is arbitrary; orient it with :func:`orient`.

    Raises
    ------
    SingularConfigurationError
        If the constraints are dependent (Lambda = 0).
    """
    return np.array(null_vector(constraint_matrix(tangents, transmissions))[0])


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
    """Forward tangent transformation Sigma_i -> C_T, for any number of CVTs.

    T spans the null space of A, whose rows are (W t_i)^T J_i (eq. 29 in task space
    by eq. 16; reading notes, item 5): see :func:`null_vector`, which returns
    (T, disagreement, rank_margin).
    """
    return null_vector(constraint_matrix(tangents, coupling_jacobians))


def orient(T, reference):
    """Return T or -T, whichever has a non-negative inner product with ``reference``.

    A null vector has no sign (reading notes, item 7): the allowed direction is kept
    continuous along the motion by agreeing with the previous one.

    Parameters
    ----------
    T, reference : sequences of n floats (lists are fastest) or ndarrays

    Returns
    -------
    ndarray, shape (n,)
    """
    if isinstance(T, np.ndarray):
        T = T.tolist()
    if isinstance(reference, np.ndarray):
        reference = reference.tolist()
    inner = 0.0
    for a, b in zip(T, reference):
        inner += a * b
    return np.array([-c for c in T] if inner < 0.0 else T)
