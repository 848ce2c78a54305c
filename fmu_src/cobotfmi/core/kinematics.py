"""A cobot at run time: its compiled kinematic maps plus its CVTs.

The maps come from a *generated* module (see :mod:`cobotfmi.architecture`, which
derives them symbolically from a declaration and prints them as plain Python), so
this module needs nothing but numpy. A generated module defines:

``NAME``, ``TASK_DIMENSION`` (n), ``JOINT_DIMENSION`` (N), ``CVT_COUNT`` (p)
``TASK_COORDINATES``, ``JOINT_COORDINATES``: tuples of (name, unit, description)
``PARAMETERS``: tuple of (name, default, unit, description, min, max)
``CVTS``: tuple of CVT specifications (kind, name, coupling unit, [t map, dt map])
``DOMAIN``, ``PARAMETER_CONDITIONS``: messages for the margins below
``LENGTH_UNIT``: the unit of task-space path length
functions of the configuration R and the parameter tuple p:
``joint_map`` (N,), ``joint_jacobian`` (N, n), ``joint_jacobian_derivative`` (N, n, n),
``transmission`` (p, 2, N) and ``transmission_derivative`` (p, 2, N, N) (functions
of q), ``coupling_map`` (p, 2),
``coupling_jacobians`` (p, 2, n), ``coupling_hessians`` (p, 2, n, n),
``coupling_second_terms(R, T, p)`` (p, 2), ``domain_margins`` and ``parameter_margins(p)``
(tuples that must be positive).
"""

import math

import numpy as np

from .cvt import TangentMapCVT, TetrahedralCVT, Wheel
from .errors import ArchitectureError, SingularConfigurationError
from .geometry import as_finite_vector, check_unit_tangent
from .transforms import orient, task_tangent_from_couplings

#: Domain margins at or below this value count as outside the domain.
DOMAIN_TOLERANCE = 1e-12


def make_cvt(spec, parameters=()):
    """Build a CVT object from a generated specification tuple (a tangent map's
    functions take the architecture's parameter values as their second argument)."""
    kind, name = spec[0], spec[1]
    if kind == "wheel":
        return Wheel(name=name)
    if kind == "tetrahedral":
        return TetrahedralCVT(name=name)
    if kind == "tangent_map":
        tangent, derivative = spec[3], spec[4]
        return TangentMapCVT(lambda phi: tangent(phi, parameters),
                             lambda phi: derivative(phi, parameters), name=name, coupling_unit=spec[2])
    raise ArchitectureError(f"unknown CVT kind {kind!r}; expected 'wheel', 'tetrahedral' "
                            "or 'tangent_map'")


class TangentEstimate:
    """The allowed direction T computed from the steering angles.

    Attributes
    ----------
    T : ndarray, shape (n,)
        Unit tangent in task space, oriented continuously.
    disagreement : float
        Smallest singular value of the stacked constraints (0 unless redundant).
    margin : float
        The smallest singular value of A that is not the disagreement: the
        (n-1)-th, with unit t_i (near zero: the CVTs leave more than one direction
        free).
    """

    __slots__ = ("T", "disagreement", "margin")

    def __init__(self, T, disagreement, margin):
        self.T = T
        self.disagreement = disagreement
        self.margin = margin


class CobotKinematics:
    """Kinematics of one cobot: maps between task, joint, coupling and steering space.

    Parameters
    ----------
    maps : module
        A generated kinematic-maps module (see the module docstring).
    parameters : dict, optional
        Values of the architecture's parameters by name; defaults otherwise.

    Raises
    ------
    ArchitectureError
        On an unknown parameter name, a value outside its [min, max], or a violated
        parameter condition (for example two coincident Scooter wheels).
    """

    def __init__(self, maps, parameters=None):
        self.maps = maps
        self.name = maps.NAME
        self.n = maps.TASK_DIMENSION
        self.N = maps.JOINT_DIMENSION
        self.parameter_names = tuple(spec[0] for spec in maps.PARAMETERS)
        self.parameters = self._parameter_tuple(parameters or {})
        self.cvts = [make_cvt(spec, self.parameters) for spec in maps.CVTS]
        self.p = len(self.cvts)
        self.redundant = self.p >= self.n
        self._coupling_jacobians = maps.coupling_jacobians
        self._coupling_second_terms = maps.coupling_second_terms
        self._unit_tangent_maps = all(isinstance(c, Wheel) for c in self.cvts)
        self._fast_null_vector = self.p == self.n - 1 and self.n in (2, 3)
        self._fast_redundant_3 = self.p == 3 and self.n == 3

    def _parameter_tuple(self, given):
        unknown = sorted(set(given) - set(self.parameter_names))
        if unknown:
            raise ArchitectureError(
                f"{self.name}: unknown parameter(s) {unknown}; expected some of "
                f"{list(self.parameter_names)}")
        values = []
        for name, default, unit, _description, low, high in self.maps.PARAMETERS:
            value = float(given.get(name, default))
            if not math.isfinite(value):
                raise ArchitectureError(f"{self.name}: parameter {name} must be finite, got {value}")
            if (low is not None and value < low) or (high is not None and value > high):
                raise ArchitectureError(
                    f"{self.name}: parameter {name} = {value} {unit} is outside its range "
                    f"[{low}, {high}]")
            values.append(value)
        values = tuple(values)
        for margin, message in zip(self.maps.parameter_margins(values),
                                   self.maps.PARAMETER_CONDITIONS):
            if not margin > DOMAIN_TOLERANCE:
                raise ArchitectureError(f"{self.name}: invalid parameters: {message}")
        return values

    # -- configuration-level maps -------------------------------------------------

    def check_configuration(self, R):
        """Return R as a float array after checking it is finite and in the domain.

        Raises
        ------
        SingularConfigurationError
            If R is outside the domain of the kinematic maps (e.g. the jib at r = 0).
        """
        R = as_finite_vector(R, f"{self.name} configuration R", self.n)
        for margin, message in zip(self.maps.domain_margins(R, self.parameters),
                                   self.maps.DOMAIN):
            if not margin > DOMAIN_TOLERANCE:
                raise SingularConfigurationError(
                    f"{self.name}: configuration R = {R.tolist()} is singular: {message}")
        return R

    def joint_coordinates(self, R):
        """q = L(R), eq. (5)."""
        return np.array(self.maps.joint_map(R, self.parameters))

    def coupling_coordinates(self, R):
        """r_i = M_i(L(R)), eq. (12), shape (p, 2)."""
        return np.array(self.maps.coupling_map(R, self.parameters))

    def joint_jacobian(self, R):
        """J = dL/dR, eq. (6), shape (N, n)."""
        return np.array(self.maps.joint_jacobian(R, self.parameters))

    def joint_jacobian_derivative(self, R):
        """dJ/dR with [i, j, k] = d J_ij / d R_k, eq. (10), shape (N, n, n)."""
        return np.array(self.maps.joint_jacobian_derivative(R, self.parameters))

    def transmission_matrices(self, q):
        """D_i = dM_i/dq, eq. (14), shape (p, 2, N)."""
        return np.array(self.maps.transmission(q, self.parameters))

    def transmission_derivatives(self, q):
        """dD_i/dq with [i, a, j, k] = d (D_i)_aj / d q_k, shape (p, 2, N, N)."""
        return np.array(self.maps.transmission_derivative(q, self.parameters))

    def coupling_jacobians(self, R):
        """J_i = dr_i/dR = D_i J, eq. (16), shape (p, 2, n)."""
        return np.array(self._coupling_jacobians(R, self.parameters))

    def coupling_jacobian_derivatives(self, R):
        """dJ_i/dR with [i, a, j, k] = d (J_i)_aj / d R_k, shape (p, 2, n, n)."""
        return np.array(self.maps.coupling_hessians(R, self.parameters))

    def coupling_second_terms(self, R, T):
        """h_i = T^T (dJ_i/dR) T of eqs. (10), (18), shape (p, 2)."""
        return np.array(self._coupling_second_terms(R, T, self.parameters))

    # -- steering space -----------------------------------------------------------

    def coupling_tangents(self, phi):
        """t_i(phi_i) for every CVT, shape (p, 2) (eq. 25 for a tetrahedral CVT)."""
        return np.array([cvt._tangent(angle) for cvt, angle in zip(self.cvts, phi)], dtype=float) \
            / self._tangent_norms(phi)

    def _tangent_norms(self, phi):
        if self._unit_tangent_maps:
            return 1.0
        return np.array([[math.hypot(*cvt._tangent(angle))] for cvt, angle in zip(self.cvts, phi)])

    def task_tangent(self, R, phi, reference=None):
        """Allowed direction T in task space from the steering angles (section II-E).

        T spans the null space of the rows (W t_i)^T J_i (eqs. 27-31 in task space,
        with J_i = D_i J by eq. 16); for a redundant cobot it is the least-squares
        null vector (reading notes, item 5).

        Parameters
        ----------
        R : ndarray, shape (n,)
        phi : ndarray, shape (p,)
            Steering angles (rad).
        reference : ndarray, shape (n,), optional
            The previous allowed direction: T is oriented to agree with it. Without
            one, T is oriented so that the first CVT rolls forward (u_1 > 0).

        Returns
        -------
        TangentEstimate
        """
        J = self._coupling_jacobians(R, self.parameters)
        if self._fast_null_vector:
            return self._task_tangent_cofactor(J, phi, reference)
        if self._fast_redundant_3:
            return self._task_tangent_adjugate(J, phi, reference)
        J = np.array(J)
        tangents = self.coupling_tangents(phi)
        T, disagreement, margin = task_tangent_from_couplings(tangents, J)
        if reference is None:
            reference = J[0].T @ tangents[0]
        return TangentEstimate(orient(T, reference), disagreement, margin)

    def _task_tangent_cofactor(self, J, phi, reference):
        """:meth:`task_tangent` for n - 1 CVTs in n = 2 or 3 dimensions, in scalars.

        The constraint rows a_i = (W t_i)^T J_i (eqs. 27-29) have the cofactor vector
        of eq. (30) as null vector: (a_12, -a_11) for n = 2 and the cross product
        a_1 x a_2 for n = 3. The margin is the smallest singular value of A (with unit
        t_i), as for the SVD route.
        """
        rows = []
        first = None
        for cvt, angle, (row_x, row_y) in zip(self.cvts, phi, J):
            t1, t2 = cvt._tangent(angle)
            length = math.hypot(t1, t2)
            t1, t2 = t1 / length, t2 / length
            rows.append([t1 * gy - t2 * gx for gx, gy in zip(row_x, row_y)])
            if first is None:
                first = (t1, t2, row_x, row_y)
        if self.n == 2:
            (a0, a1), = rows
            lam = (a1, -a0)
            margin = math.hypot(a0, a1)  # the singular value of the 1 x 2 matrix A
        else:
            (a0, a1, a2), (b0, b1, b2) = rows
            lam = (a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0)
            aa, bb, ab = a0 * a0 + a1 * a1 + a2 * a2, b0 * b0 + b1 * b1 + b2 * b2, a0 * b0 + a1 * b1 + a2 * b2
            # smaller singular value of the 2 x 3 matrix A: eigenvalues of [[aa, ab], [ab, bb]]
            margin = math.sqrt(max(0.5 * (aa + bb - math.hypot(aa - bb, 2.0 * ab)), 0.0))
        norm = math.sqrt(sum(c * c for c in lam))
        if not norm > 1e-300:
            raise SingularConfigurationError(
                f"{self.name}: the CVT constraints are dependent at steering angles "
                f"{list(map(float, phi))}: the allowed direction is not unique (eq. 31)")
        T = np.array(lam) / norm
        if reference is None:
            t1, t2, row_x, row_y = first
            reference = np.array([t1 * gx + t2 * gy for gx, gy in zip(row_x, row_y)])
        return TangentEstimate(orient(T, reference), 0.0, margin)

    def _task_tangent_adjugate(self, J, phi, reference):
        """:meth:`task_tangent` for three CVTs in a 3-D task space (Scooter), in scalars.

        The least-squares null vector of A (rows a_i = (W t_i)^T J_i) is the eigenvector
        of S = A^T A for its smallest eigenvalue. When A is close to rank 2 (the CVTs
        nearly agree) the adjugate adj(S) = det(S) S^-1 has the eigenvalues lambda_1
        lambda_2 > lambda_1 lambda_3 > lambda_2 lambda_3 with the same eigenvectors, so
        power iteration on it converges to n by the factor (sigma_3/sigma_2)^2 per step
        (one step suffices when the CVTs agree to 1e-4), from v, the sum of the rows'
        pairwise cross products (each exactly n when the CVTs agree). The disagreement sigma_3 is
        |A n|; the margin sigma_2 follows from the invariants of S. Where the iteration
        does not converge (CVTs far from agreeing, or a degenerate set-up) the SVD of
        :func:`~cobotfmi.core.transforms.task_tangent_from_couplings` decides.
        """
        rows = []
        for cvt, angle, (row_x, row_y) in zip(self.cvts, phi, J):
            t1, t2 = cvt._tangent(angle)
            norm = math.hypot(t1, t2)
            rows.append([(t1 * gy - t2 * gx) / norm for gx, gy in zip(row_x, row_y)])
        (a0, a1, a2), (b0, b1, b2), (c0, c1, c2) = rows
        crosses = [(a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0),
                   (b1 * c2 - b2 * c1, b2 * c0 - b0 * c2, b0 * c1 - b1 * c0),
                   (c1 * a2 - c2 * a1, c2 * a0 - c0 * a2, c0 * a1 - c1 * a0)]
        largest = max(crosses, key=lambda c: c[0] * c[0] + c[1] * c[1] + c[2] * c[2])
        v = [0.0, 0.0, 0.0]
        for c in crosses:
            sign = 1.0 if c[0] * largest[0] + c[1] * largest[1] + c[2] * largest[2] >= 0.0 else -1.0
            v = [v[k] + sign * c[k] for k in range(3)]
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
        x = v
        change = math.inf
        for _ in range(8):  # power iteration on adj(S): error ratio (sigma_3/sigma_2)^2 each
            y = [adj[i][0] * x[0] + adj[i][1] * x[1] + adj[i][2] * x[2] for i in range(3)]
            norm = math.sqrt(y[0] * y[0] + y[1] * y[1] + y[2] * y[2])
            if not norm > 1e-300:
                break
            y = [c / norm for c in y]
            change = abs(y[0] - x[0]) + abs(y[1] - x[1]) + abs(y[2] - x[2]) if x is not v else math.inf
            x = y
            if change < 1e-15:
                break
        if not change < 1e-12:
            # The CVTs disagree so much (or leave so much free) that the iteration has
            # not converged: take the SVD's answer.
            J = np.array(J)
            T, disagreement, margin = task_tangent_from_couplings(self.coupling_tangents(phi), J)
            if reference is None:
                reference = J[0].T @ self.coupling_tangents(phi)[0]
            return TangentEstimate(orient(T, reference), disagreement, margin)
        T = np.array(x)
        residual = [r[0] * T[0] + r[1] * T[1] + r[2] * T[2] for r in rows]
        disagreement = math.sqrt(sum(r * r for r in residual))
        trace = S[0][0] + S[1][1] + S[2][2]
        pairs = adj[0][0] + adj[1][1] + adj[2][2]        # lambda_1 l_2 + l_1 l_3 + l_2 l_3
        lam3 = disagreement * disagreement
        total, product = trace - lam3, pairs - lam3 * (trace - lam3)
        lam2 = 0.5 * (total - math.sqrt(max(total * total - 4.0 * product, 0.0)))
        if reference is None:
            t1, t2 = self.cvts[0]._tangent(phi[0])
            (row_x, row_y) = J[0]
            reference = np.array([t1 * gx + t2 * gy for gx, gy in zip(row_x, row_y)])
        return TangentEstimate(orient(T, reference), disagreement, math.sqrt(max(lam2, 0.0)))

    def steering_angles(self, R, T, near=None):
        """Steering angles phi_i (rad) whose CVTs all roll forward along T.

        The inverse of :meth:`task_tangent`: t_i(phi_i) is parallel to +J_i T
        (eq. 17), so that u_i > 0 for a positive path speed.

        Parameters
        ----------
        near : ndarray, shape (p,), optional
            Choose each angle within pi of this one (for continuity).
        """
        T = check_unit_tangent(T, "T", self.n)
        J = self._coupling_jacobians(R, self.parameters)
        phi = np.empty(self.p)
        for i, cvt in enumerate(self.cvts):
            phi[i] = cvt.steering_angle(np.asarray(J[i]) @ T,
                                        None if near is None else near[i])
        return phi

    def coupling_speeds(self, R, T, s_dot, phi):
        """Signed coupling speeds u_i = t_i(phi_i)^T J_i T s_dot (text after eq. 26).

        Positive when CVT i moves along +t_i(phi_i); in coupling units per second.
        """
        J = np.array(self._coupling_jacobians(R, self.parameters))
        tangents = self.coupling_tangents(phi)
        return np.einsum("ia,iaj,j->i", tangents, J, T) * s_dot

    def steering_rates(self, R, T, kN, s_dot, phi):
        """Steering rates phi_dot_i (rad/s) that realise the curvature kappa N.

        For each CVT: t_i = J_i T / |J_i T| (eq. 17); kappa_i n_i from eq. (18); its
        signed curvature kappa_i = t_i x kappa_i n_i (eq. 19), in which the projection
        of eq. (18) drops out: kappa_i = t_i x [h_i + J_i kappa N] / |J_i T|^2; the
        coupling speed u_i = t_i(phi_i)^T J_i T s_dot; and finally
        phi_dot_i = u_i kappa_i / (d beta_i / d phi_i) (eqs. 22, 26 corrected), with
        kappa_i counted along +t_i(phi_i) (its sign flips with the rolling sense).

        A CVT that does not move (J_i T = 0, e.g. a Scooter wheel at the centre of
        rotation) has no defined coupling curvature; its steering rate is 0.

        Parameters
        ----------
        R : ndarray, shape (n,)
        T : ndarray, shape (n,)
            Unit allowed direction, oriented so that R_dot = T s_dot.
        kN : ndarray, shape (n,)
            Desired curvature vector, perpendicular to T (1/length unit; the
            architecture's ``LENGTH_UNIT``, m for the paper's cobots).
        s_dot : float
            Path speed (length unit/s).
        phi : ndarray, shape (p,)
            Current steering angles (rad).
        """
        J = self._coupling_jacobians(R, self.parameters)
        H = self._coupling_second_terms(R, T, self.parameters)
        T, kN = T.tolist(), kN.tolist()
        rates = np.zeros(self.p)
        for i, (cvt, angle, (row_x, row_y), (h_x, h_y)) in enumerate(zip(self.cvts, phi, J, H)):
            # r_i' = J_i T (eq. 17 numerator) and r_i'' = h_i + J_i kappa N (eq. 18 bracket)
            r1x = sum(a * b for a, b in zip(row_x, T))
            r1y = sum(a * b for a, b in zip(row_y, T))
            r2x = h_x + sum(a * b for a, b in zip(row_x, kN))
            r2y = h_y + sum(a * b for a, b in zip(row_y, kN))
            ratio = math.hypot(r1x, r1y)                      # |J_i T| = d s_i / d s
            if ratio < 1e-12:
                continue
            kappa = (r1x * r2y - r1y * r2x) / ratio**3         # t_i x kappa_i n_i, eqs. (18), (19)
            t1, t2 = cvt._tangent(angle)                       # direction set by phi_i
            sense = 1.0 if t1 * r1x + t2 * r1y >= 0.0 else -1.0
            u = sense * ratio * s_dot                          # signed coupling speed u_i
            rates[i] = u * (sense * kappa) / cvt.beta_rate(angle)   # eqs. (22), (26) corrected
        return rates
