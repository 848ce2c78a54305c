"""Force-driven cobots: task inertia, the energy state and free mode.

The operator applies a generalised task-space force F (N, or N m for an angle
coordinate) to a payload of task inertia M = diag(M_k) (kg for a length coordinate,
kg m^2 for an angle coordinate) with damping b (N s/m) along the motion. The cobot
moves along its allowed direction only, R' = v T, and its speed obeys the energy
balance d/dt (m_T v^2 / 2) = v T.F - b v^2 with m_T = T.M T. Integrated on the
energy state w = sqrt(m_T) v (:func:`cobotfmi.core.loop.integrate_force_motion`).

Free mode commands the turn of T that the free body M R'' = F - b R' would make:
a = M^-1 (F - b v T), a_perp = a - (T.a) T, T'_cmd = a_perp / v for |v| >= v0 and
a_perp / (sigma v0) below (sigma the sign of v, +1 at rest): a caster. The
derivations are in ``docs/force.md``.
"""

import math

import numpy as np

from .errors import CobotValueError
from .geometry import as_finite_vector
from .loop import finish_steering_rates

#: units of task coordinates that take the rotational inertia J (the rest take the mass)
ANGLE_UNITS = ("rad",)


def check_positive(value, name, unit):
    """``value`` as a float after checking it is finite and > 0."""
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise CobotValueError(f"{name} must be a number ({unit}), got {value!r}") from None
    if not (math.isfinite(value) and value > 0.0):
        raise CobotValueError(f"{name} must be finite and > 0 {unit}, got {value}")
    return value


def check_nonnegative(value, name, unit):
    """``value`` as a float after checking it is finite and >= 0."""
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise CobotValueError(f"{name} must be a number ({unit}), got {value!r}") from None
    if not (math.isfinite(value) and value >= 0.0):
        raise CobotValueError(f"{name} must be finite and >= 0 {unit}, got {value}")
    return value


def task_inertia(task_coordinates, mass, rotational_inertia=None):
    """Diagonal of the task inertia M: M_k = m for a length coordinate,
    J for an angle coordinate (unit rad).

    A point payload (jib, unicycle) has M = m I; the Scooter, a planar rigid body
    about its reference point, has M = diag(m, m, J).

    Parameters
    ----------
    task_coordinates : sequence of (name, unit, description)
        The architecture's ``TASK_COORDINATES`` (``kinematics.maps.TASK_COORDINATES``).
    mass : float
        m (kg), > 0.
    rotational_inertia : float, optional
        J (kg m^2), > 0; needed only when there is an angle coordinate.

    Returns
    -------
    ndarray, shape (n,)
        kg per length coordinate, kg m^2 per angle coordinate.

    Raises
    ------
    CobotValueError
        If the mass is not > 0, or J is needed and not > 0.
    """
    m = check_positive(mass, "mass", "kg")
    diagonal = []
    for name, unit, _ in task_coordinates:
        if unit in ANGLE_UNITS:
            if rotational_inertia is None:
                raise CobotValueError(
                    f"the task coordinate {name} is an angle ({unit}): a rotational_inertia "
                    f"J > 0 kg m^2 is needed")
            diagonal.append(check_positive(rotational_inertia, "rotational_inertia", "kg m^2"))
        else:
            diagonal.append(m)
    return np.array(diagonal)


def check_force(F, dimension, what="operator_force"):
    """F as a finite float array of ``dimension`` components (N or N m)."""
    return as_finite_vector(F, f"{what} (N, or N m per angle coordinate)", dimension)


def directional_inertia(T, M):
    """m_T = T.M T (kg): the inertia along the allowed direction."""
    return float(T @ (M * T))


def energy_state(T, M, v):
    """w = sqrt(m_T) v (sqrt(J)): kinetic energy E = w^2/2."""
    return math.sqrt(directional_inertia(T, M)) * v


def speed_from_energy_state(T, M, w):
    """v = w / sqrt(m_T) (length unit/s)."""
    return w / math.sqrt(directional_inertia(T, M))


def free_body_turn_rate(T, v, F, M, b, v0):
    """Commanded dT/dt of free mode (1/s), and the free body's acceleration.

    a = M^-1 (F - b v T), a_perp = a - (T.a) T; T'_cmd = a_perp / v if |v| >= v0, else
    a_perp / (sigma v0) with sigma = +1 for v >= 0, -1 otherwise. For |v| >= v0 the
    cobot then moves exactly as the free body M R'' = F - b R' (R'' = v' T + v T' = a):
    the commanded curvature is kappa N = a_perp / v^2 = (M^-1 F)_perp / v^2.

    Parameters
    ----------
    T : ndarray, shape (n,)
    v : float
        Speed along T (length unit/s).
    F : ndarray, shape (n,)
        Operator force (N or N m).
    M : ndarray, shape (n,)
        Diagonal task inertia.
    b : float
        Damping (N s/m).
    v0 : float
        Caster speed (length unit/s), > 0.

    Returns
    -------
    T_dot : ndarray, shape (n,)
    a : ndarray, shape (n,)
        M^-1 (F - b v T) (task units/s^2).
    """
    a = (F - (b * v) * T) / M
    a_perp = a - T * float(T @ a)
    if abs(v) >= v0:
        return a_perp / v, a
    return a_perp / (v0 if v >= 0.0 else -v0), a


class FreeModeOutput:
    """Result of :meth:`FreeModeLaw.evaluate`: steering rates (rad/s), T, the commanded
    T_dot (1/s), whether a rate was clipped, and the CVT disagreement."""

    __slots__ = ("steering_rates", "T", "T_dot", "rate_limited", "disagreement")

    def __init__(self, steering_rates, T, T_dot, rate_limited, disagreement):
        self.steering_rates = steering_rates
        self.T = T
        self.T_dot = T_dot
        self.rate_limited = rate_limited
        self.disagreement = disagreement


class FreeModeLaw:
    """Free mode: the steering rates that make the cobot move as a free body.

    T'_cmd of :func:`free_body_turn_rate`, mapped to steering rates by
    :meth:`~cobotfmi.core.kinematics.CobotKinematics.turning_rates`, then the CVT
    agreement term and the rate clip exactly as in the path-following law
    (:func:`~cobotfmi.core.loop.finish_steering_rates`).

    Parameters
    ----------
    kinematics : CobotKinematics
    M : ndarray, shape (n,)
        Diagonal task inertia (:func:`task_inertia`).
    damping : float
        b (N s/m), >= 0.
    caster_speed : float
        v0 (length unit/s), > 0.
    agreement_gain : float
        1/length unit, redundant cobots only.
    steering_rate_limit : float
        rad/s; inf for none.
    """

    def __init__(self, kinematics, M, damping=0.0, caster_speed=0.05, agreement_gain=10.0,
                 steering_rate_limit=math.inf):
        self.kinematics = kinematics
        self.M = as_finite_vector(M, "task inertia M", kinematics.task_dimension)
        if not np.all(self.M > 0.0):
            raise CobotValueError(f"task inertia M must be > 0, got {self.M.tolist()}")
        self.damping = check_nonnegative(damping, "damping", "N s/m")
        self.caster_speed = check_positive(caster_speed, "caster_speed", "m/s")
        self.agreement_gain = check_nonnegative(agreement_gain, "agreement_gain", "1/m")
        if not steering_rate_limit > 0.0:
            raise CobotValueError(f"steering_rate_limit must be > 0 rad/s, got {steering_rate_limit}")
        self.steering_rate_limit = float(steering_rate_limit)

    def evaluate(self, R, phi, v, F, T_reference=None):
        """Free-mode steering rates at one instant (R, phi, speed v, force F)."""
        kin = self.kinematics
        estimate = kin.task_tangent(R, phi, T_reference)
        T = estimate.T
        T_dot, _ = free_body_turn_rate(T, v, F, self.M, self.damping, self.caster_speed)
        rates = kin.turning_rates(R, T, T_dot, v, phi)
        rates, limited = finish_steering_rates(kin, rates, R, T, phi, v, self.agreement_gain,
                                               self.steering_rate_limit)
        return FreeModeOutput(rates, T, T_dot, limited, estimate.disagreement)


# -- kinematic creep -----------------------------------------------------------------------

#: time step (s, scaled by 1 + |v| + max |phi_dot|) of the central difference for dT/dt
CREEP_TURN_STEP = 1e-6


def check_creep_stiffness(values, count):
    """The creep stiffnesses C_i (N/rad) as a float array of ``count``, or None when
    absent or all 0 (the rigid plant). Each C_i must be finite and >= 0."""
    if values is None:
        return None
    try:
        values = [float(values)] * count if np.ndim(values) == 0 else [float(c) for c in values]
    except (TypeError, ValueError):
        raise CobotValueError(f"creep_stiffness must be numbers (N/rad), got {values!r}") from None
    if len(values) != count:
        raise CobotValueError(
            f"creep_stiffness must have {count} entries (one per CVT, N/rad), got {len(values)}")
    for c in values:
        if not (math.isfinite(c) and c >= 0.0):
            raise CobotValueError(f"creep_stiffness must be finite and >= 0 N/rad, got {c}")
    if not any(values):
        return None
    return np.array(values)


def constraint_force(kinematics, R, phi, T, v, steering_rates, F, M, b):
    """Constraint reaction F_c = M R'' - F + b R' (N, or N m) of the force-driven cobot.

    R'' = v' T + v T' with T' = dT/dt by a central difference of
    ``task_tangent`` along (R' = v T, phi' = steering_rates) and v' from the energy
    balance, m_T v' = T.F - b v - v T.M T' (``docs/force.md``, kinematic creep).
    F_c is returned projected normal to T (T.F_c = 0 exactly in the continuous motion).
    """
    eps = CREEP_TURN_STEP / (1.0 + abs(v) + float(np.max(np.abs(steering_rates))))
    Tp = kinematics.task_tangent(R + (eps * v) * T, phi + eps * steering_rates, T).T
    Tm = kinematics.task_tangent(R - (eps * v) * T, phi - eps * steering_rates, T).T
    T_dot = (Tp - Tm) / (2.0 * eps)
    m_T = float(T @ (M * T))
    v_dot = (float(T @ F) - b * v - v * float(T @ (M * T_dot))) / m_T
    Fc = M * (v_dot * T + v * T_dot) - F + (b * v) * T
    return Fc - T * float(T @ Fc)


def lateral_forces(kinematics, R, phi, T, Fc, stiffness=None):
    """Lateral force lambda_i (N per coupling unit) each CVT carries: F_c = A^T lambda.

    Row i of A is a_i = n_i^T J_i with n_i = (-t_i2, t_i1) the coupling-space normal of
    CVT i (the direction of increasing beta_i). For p = n - 1 CVTs lambda is unique;
    for a redundant cobot it is the split of least creep energy sum lambda_i^2 / C_i,
    lambda = K A (A^T K A + T T^T)^-1 F_c with K = diag(C_i) (K = I if a C_i is 0).
    """
    J = kinematics.coupling_jacobians(R)
    A = np.empty((kinematics.cvt_count, kinematics.task_dimension))
    for i, (cvt, angle) in enumerate(zip(kinematics.cvts, phi)):
        t1, t2 = cvt.unit_tangent(angle)
        A[i] = -t2 * J[i][0] + t1 * J[i][1]
    K = np.ones(kinematics.cvt_count)
    if stiffness is not None and np.all(stiffness > 0.0):
        K = np.array(stiffness, dtype=float)
    G = A.T @ (K[:, None] * A) + np.outer(T, T)
    return K * (A @ np.linalg.solve(G, Fc))


def creep_angles(kinematics, R, phi, T, v, lam, stiffness):
    """Creep delta_i (rad of steering angle) of every CVT under its lateral force.

    The coupling direction turns by alpha_i = -sign(u_i) lambda_i / C_i (the contact
    slips against the force it carries, as a tyre at slip angle alpha under cornering
    stiffness C_i), i.e. delta_i = alpha_i / (d beta_i / d phi_i); 0 where C_i = 0.
    """
    u = kinematics.coupling_speeds(R, T, 1.0 if v >= 0.0 else -1.0, phi)
    delta = np.zeros(kinematics.cvt_count)
    for i, (cvt, angle) in enumerate(zip(kinematics.cvts, phi)):
        if stiffness[i] > 0.0:
            sense = 1.0 if u[i] >= 0.0 else -1.0
            delta[i] = -sense * lam[i] / stiffness[i] / cvt.beta_rate(angle)
    return delta


def creep_step(kinematics, R, phi, T, v, steering_rates, F, M, b, previous, stiffness):
    """The creep held over the next step and the allowed direction it starts on.

    F_c (:func:`constraint_force`) and lambda (:func:`lateral_forces`) at the realised
    angles phi + previous (the creep of the last step, on which T is), then
    delta = :func:`creep_angles`, one fixed-point pass per communication step.

    Parameters
    ----------
    phi : ndarray, shape (p,)
        Steering angles without creep (with any constant sideslip), rad.
    T : ndarray, shape (n,)
        The allowed direction at phi + previous.
    previous : ndarray, shape (p,)
        The creep of the last step (rad).
    stiffness : ndarray, shape (p,)
        C_i (N/rad), 0 for a rigid CVT.

    Returns
    -------
    delta, lam : ndarray, shape (p,)
    T_start : ndarray, shape (n,)
        T(R, phi + delta), oriented like T.
    """
    realised = phi + previous
    Fc = constraint_force(kinematics, R, realised, T, v, steering_rates, F, M, b)
    lam = lateral_forces(kinematics, R, realised, T, Fc, stiffness)
    delta = creep_angles(kinematics, R, realised, T, v, lam, stiffness)
    return delta, lam, kinematics.task_tangent(R, phi + delta, T).T
