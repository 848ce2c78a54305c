"""A cobot at run time: its compiled kinematic maps plus its CVTs.

:class:`CobotKinematics` evaluates a generated kinematic-maps module (written by
:mod:`cobotfmi.architecture`, plain Python that needs nothing but math) and maps
between task, joint, coupling and steering space with the transformations of
:mod:`cobotfmi.core.transforms`: the allowed direction T from the steering angles,
the steering angles from T, coupling speeds and steering rates. The contents of a
generated module are listed in ``docs/core.md``.
"""

import math

import numpy as np

from .cvt import TangentMapCVT, TetrahedralCVT, Wheel
from .errors import ArchitectureError, CobotValueError, SingularConfigurationError
from .geometry import as_finite_vector, check_unit_tangent, signed_curvature
from .transforms import coupling_acceleration, coupling_velocity, orient, task_tangent_from_couplings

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


class AllowedDirection:
    """The allowed direction T computed from the steering angles (exact, not an estimate).

    Attributes
    ----------
    T : ndarray, shape (n,)
        Unit tangent in task space, oriented continuously.
    disagreement : float
        Smallest singular value of the stacked constraints (0 unless redundant).
    rank_margin : float
        The smallest singular value of A that is not the disagreement: the
        (n-1)-th, with unit t_i (near zero: the CVTs leave more than one direction
        free).
    """

    __slots__ = ("T", "disagreement", "rank_margin")

    def __init__(self, T, disagreement, rank_margin):
        self.T = T
        self.disagreement = disagreement
        self.rank_margin = rank_margin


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
        self.task_dimension = maps.TASK_DIMENSION
        self.joint_dimension = maps.JOINT_DIMENSION
        self.parameter_names = tuple(spec[0] for spec in maps.PARAMETERS)
        self.parameters = self._parameter_tuple(parameters or {})
        self.cvts = [make_cvt(spec, self.parameters) for spec in maps.CVTS]
        self.cvt_count = len(self.cvts)
        self.redundant = self.cvt_count >= self.task_dimension
        self._coupling_jacobians = maps.coupling_jacobians
        self._coupling_second_terms = maps.coupling_second_terms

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
        for value, message in zip(self.maps.parameter_margins(values),
                                   self.maps.PARAMETER_CONDITIONS):
            if not value > DOMAIN_TOLERANCE:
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
        try:
            R = as_finite_vector(R, "configuration R", self.task_dimension)
        except CobotValueError as error:
            raise CobotValueError(f"{self.name} {error}") from None
        for value, message in zip(self.maps.domain_margins(R, self.parameters),
                                   self.maps.DOMAIN):
            if not value > DOMAIN_TOLERANCE:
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
        return np.array([cvt.unit_tangent(angle) for cvt, angle in zip(self.cvts, phi)])

    def task_tangent(self, R, phi, reference=None):
        """Allowed direction T in task space from the steering angles (section II-E).

        T spans the null space of the rows (W t_i)^T J_i (eqs. 27-31 in task space,
        with J_i = D_i J by eq. 16); for a redundant cobot it is the least-squares
        null vector (reading notes, item 5). See
        :func:`~cobotfmi.core.transforms.task_tangent_from_couplings`.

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
        AllowedDirection

        Raises
        ------
        SingularConfigurationError
            If the CVT constraints leave more than one direction free (eq. 31).
        """
        J = self._coupling_jacobians(R, self.parameters)
        tangents = [cvt.unit_tangent(angle) for cvt, angle in zip(self.cvts, phi)]
        try:
            T, disagreement, rank_margin = task_tangent_from_couplings(tangents, J)
        except SingularConfigurationError as error:
            raise SingularConfigurationError(
                f"{self.name}: at steering angles {list(map(float, phi))}: {error}") from None
        if reference is None:
            reference = self._first_cvt_forward(tangents[0], J[0])
        return AllowedDirection(orient(T, reference), disagreement, rank_margin)

    @staticmethod
    def _first_cvt_forward(t_1, J_1):
        """J_1^T t_1: T agrees with it when the first CVT rolls forward (u_1 > 0)."""
        t1, t2 = t_1
        return [t1 * gx + t2 * gy for gx, gy in zip(*J_1)]

    def steering_angles(self, R, T, near=None):
        """Steering angles phi_i (rad) whose CVTs all roll forward along T.

        The inverse of :meth:`task_tangent`: t_i(phi_i) is parallel to +J_i T
        (eq. 17), so that u_i > 0 for a positive path speed.

        Parameters
        ----------
        near : ndarray, shape (p,), optional
            Choose each angle within pi of this one (for continuity).
        """
        T = check_unit_tangent(T, "T", self.task_dimension)
        J = self._coupling_jacobians(R, self.parameters)
        phi = np.empty(self.cvt_count)
        for i, cvt in enumerate(self.cvts):
            phi[i] = cvt.steering_angle(np.asarray(J[i]) @ T,
                                        None if near is None else near[i])
        return phi

    def coupling_speeds(self, R, T, s_dot, phi):
        """Signed coupling speeds u_i = t_i(phi_i)^T J_i T s_dot (text after eq. 26).

        Positive when CVT i moves along +t_i(phi_i); in coupling units per second.
        """
        J = self._coupling_jacobians(R, self.parameters)
        T = T.tolist()
        speeds = []
        for cvt, angle, J_i in zip(self.cvts, phi, J):
            t1, t2 = cvt.unit_tangent(angle)
            v1, v2 = coupling_velocity(J_i, T)
            speeds.append((t1 * v1 + t2 * v2) * s_dot)
        return np.array(speeds)

    def steering_rates(self, R, T, kN, s_dot, phi):
        """Steering rates phi_dot_i (rad/s) that realise the curvature kappa N.

        For each CVT: the coupling curve's derivatives r_i' = J_i T and
        r_i'' = h_i + J_i kappa N (eqs. 16-18,
        :func:`~cobotfmi.core.transforms.coupling_velocity`, ``coupling_acceleration``),
        its signed curvature kappa_i (eq. 19, :func:`~cobotfmi.core.geometry.signed_curvature`),
        the coupling speed u_i = t_i(phi_i)^T J_i T s_dot and the steering rate
        phi_dot_i = u_i kappa_i / (d beta_i / d phi_i) (eqs. 22, 26 corrected,
        :meth:`~cobotfmi.core.cvt.TangentMapCVT.steering_rate`), with u_i and kappa_i
        counted along +t_i(phi_i) (both change sign with the rolling sense).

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
        rates = np.zeros(self.cvt_count)
        for i, (cvt, angle, J_i, h_i) in enumerate(zip(self.cvts, phi, J, H)):
            velocity = coupling_velocity(J_i, T)
            ratio = math.hypot(*velocity)                     # |J_i T| = d s_i / d s
            if ratio < 1e-12:
                continue
            kappa = signed_curvature(velocity, coupling_acceleration(J_i, h_i, kN), ratio)
            t1, t2 = cvt._tangent(angle)                      # direction set by phi_i
            sense = 1.0 if t1 * velocity[0] + t2 * velocity[1] >= 0.0 else -1.0
            rates[i] = cvt.steering_rate(angle, sense * ratio * s_dot, sense * kappa)
        return rates

    def turning_rates(self, R, T, T_dot, s_dot, phi):
        """Steering rates phi_dot_i (rad/s) that turn the allowed direction at dT/dt.

        The map :meth:`steering_rates` uses, written for a commanded rate of turn
        T_dot = dT/dt (task units per length unit per s) instead of a curvature, so that
        it stays defined at s_dot = 0. The coupling curve r_i(t) has dr_i/dt = J_i T s_dot
        and d^2 r_i/dt^2 = s_dot^2 h_i + J_i T s_dot' + s_dot J_i T_dot (eqs. 16-18); the
        heading beta_i of its velocity turns at
        d beta_i/dt = [X x (s_dot h_i + J_i T_dot)] / |X|^2 with X = J_i T (eq. 19: the
        tangential term drops out of the cross product, and so does the sign of s_dot),
        and phi_dot_i = (d beta_i/dt) / (d beta_i / d phi_i) (eqs. 22, 26 corrected). With
        T_dot = s_dot kappa N this is exactly :meth:`steering_rates` (up to rounding):
        steering_rates(R, T, kN, s_dot, phi) == turning_rates(R, T, s_dot kN, s_dot, phi).
        The rates are affine in T_dot.

        A CVT with J_i T = 0 gets rate 0, as in :meth:`steering_rates`.

        Parameters
        ----------
        R : ndarray, shape (n,)
        T : ndarray, shape (n,)
            Unit allowed direction.
        T_dot : ndarray, shape (n,)
            Commanded dT/dt, perpendicular to T (1/s per unit of T).
        s_dot : float
            Speed along T (length unit/s), any sign, may be 0.
        phi : ndarray, shape (p,)
            Current steering angles (rad).
        """
        J = self._coupling_jacobians(R, self.parameters)
        H = self._coupling_second_terms(R, T, self.parameters)
        T, T_dot = T.tolist(), T_dot.tolist()
        rates = np.zeros(self.cvt_count)
        for i, (cvt, angle, J_i, h_i) in enumerate(zip(self.cvts, phi, J, H)):
            velocity = coupling_velocity(J_i, T)
            ratio = math.hypot(*velocity)
            if ratio < 1e-12:
                continue
            turning = coupling_acceleration(J_i, (s_dot * h_i[0], s_dot * h_i[1]), T_dot)
            heading_rate = (velocity[0] * turning[1] - velocity[1] * turning[0]) / (ratio * ratio)
            rates[i] = heading_rate / cvt.beta_rate(angle)
        return rates
