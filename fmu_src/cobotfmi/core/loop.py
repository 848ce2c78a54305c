"""The two halves of the closed loop of Fig. 7: the steering law and the cobot's motion.

:class:`SteeringLaw` forms T from the measured steering angles phi and the
configuration R (forward tangent transformation), the command kappa N of the
path-following law (section III) and the steering rates phi_dot (eqs. 17-19, 22,
26). :class:`CobotMotion` is the cobot in steering space: it integrates phi from
phi_dot and R from R_dot = T s_dot (:func:`integrate_motion`). The reference
simulator and the FMUs both use them.
"""

import math

import numpy as np

from .errors import CobotValueError, SingularConfigurationError
from .geometry import as_finite_vector


class SteeringOutput:
    """Result of :meth:`SteeringLaw.evaluate`.

    Attributes
    ----------
    steering_rates : ndarray, shape (p,)
        phi_dot (rad/s).
    T : ndarray, shape (n,)
        Allowed direction computed from phi.
    command : ControlCommand
    disagreement : float
        Smallest singular value of the CVT constraints (0 unless redundant).
    s_p_rate, progress_ratio_rate : float
        d s_p/dt = v s_dot and dv/dt = s_p'' s_dot, with v = d s_p / d s_T the
        progress ratio (see :meth:`SteeringLaw.evaluate`): the law's own state
        equations (dynamic extension).
    rate_limited : bool
        True when a steering rate was clipped to the limit.
    integral_rate : ndarray or None
        Integral outer loop: dz/dt = |s_dot| dR, or 0 while the command is limited
        (conditional integration, ``docs/integral.md``); None for the paper's loop.
    """

    __slots__ = ("steering_rates", "T", "command", "disagreement", "s_p_rate",
                 "progress_ratio_rate", "rate_limited", "integral_rate")

    def __init__(self, steering_rates, T, command, disagreement, s_p_rate, progress_ratio_rate,
                 rate_limited, integral_rate=None):
        self.steering_rates = steering_rates
        self.T = T
        self.command = command
        self.disagreement = disagreement
        self.s_p_rate = s_p_rate
        self.progress_ratio_rate = progress_ratio_rate
        self.rate_limited = rate_limited
        self.integral_rate = integral_rate

    @property
    def integrating(self):
        """True when the integral state integrates over the coming step: the integral loop
        with neither the singularity bound nor the steering-rate limit active."""
        return self.integral_rate is not None and not (self.command.limited or self.rate_limited)


class SteeringLaw:
    """The path-following law carried down to steering rates for one cobot (Fig. 7, left).

    Parameters
    ----------
    kinematics : CobotKinematics
    path_following : PathFollowingLaw
    agreement_gain : float
        For a redundant cobot, the low-level controller that keeps the CVTs agreeing
        on one allowed direction (section IV-B): each steering angle is also driven
        towards the one its CVT would have for the consensus T, at this rate per unit
        path length (1/m). Zero when the CVTs agree, so it does not change the
        linearised loop. Ignored for non-redundant cobots.
    steering_rate_limit : float
        Largest |phi_dot| (rad/s) commanded; inf for none.
    """

    def __init__(self, kinematics, path_following, agreement_gain=10.0,
                 steering_rate_limit=math.inf):
        if not (agreement_gain >= 0.0 and math.isfinite(agreement_gain)):
            raise CobotValueError(f"agreement_gain must be finite and >= 0, got {agreement_gain}")
        if not steering_rate_limit > 0.0:
            raise CobotValueError(f"steering_rate_limit must be > 0 rad/s, got {steering_rate_limit}")
        if path_following.path.dimension != kinematics.task_dimension:
            raise CobotValueError(
                f"the path is {path_following.path.dimension}-dimensional but the "
                f"{kinematics.name} task space has dimension {kinematics.task_dimension}")
        self.kinematics = kinematics
        self.path_following = path_following
        self.agreement_gain = float(agreement_gain)
        self.steering_rate_limit = float(steering_rate_limit)

    def evaluate(self, R, phi, s_dot, s_p, progress_ratio, T_reference=None, z=None):
        """Steering rates and controller-state derivatives at one instant.

        The command is formed along the direction of motion sign(s_dot) T with
        s_p' = ds_p/ds = sign(s_dot) v, where v = ``progress_ratio`` = ds_p/ds_T is the
        law's state along the signed path length s_T (continuous when the operator
        reverses; see ``docs/core.md``). Its equations are d s_p/dt = v s_dot and
        dv/dt = s_p'' s_dot.

        Parameters
        ----------
        R : ndarray, shape (n,)
        phi : ndarray, shape (p,)
            Steering angles (rad).
        s_dot : float
            Path speed along T (length unit/s); negative when pushed backwards.
        s_p : float
            Reference path length (length unit).
        progress_ratio : float
            v = d s_p / d s_T (1).
        T_reference : ndarray, optional
            Previous allowed direction, for the orientation of T.
        z : ndarray, shape (n,), optional
            Integral outer loop: its state z (task units x length unit); None: 0.
        """
        kin = self.kinematics
        estimate = kin.task_tangent(R, phi, T_reference)
        T = estimate.T
        if s_dot < 0.0:  # the direction of motion is -T
            command = self.path_following.command(R, -T, s_p, -progress_ratio, z)
        else:
            command = self.path_following.command(R, T, s_p, progress_ratio, z)
        rates = kin.steering_rates(R, T, command.kN, s_dot, phi)
        rates, limited = finish_steering_rates(kin, rates, R, T, phi, s_dot, self.agreement_gain,
                                               self.steering_rate_limit)
        integral_rate = None
        if self.path_following.integral:  # z' = dR along the travelled s: dz/dt = |s_dot| dR
            integral_rate = (np.zeros_like(command.dR) if command.limited or limited
                             else abs(s_dot) * command.dR)
        return SteeringOutput(rates, T, command, estimate.disagreement, progress_ratio * s_dot,
                              command.s_p_ddot * s_dot, limited, integral_rate)

    def agreement_errors(self, R, T, phi):
        """phi_i* - phi_i (rad), with phi_i* the steering angle that makes CVT i agree
        with T (rolling in the same sense as now)."""
        return agreement_errors(self.kinematics, R, T, phi)


def finish_steering_rates(kinematics, rates, R, T, phi, s_dot, agreement_gain, limit):
    """The last two stages of every steering law: for a redundant cobot the CVT
    agreement term (agreement_gain |s_dot| (phi_i* - phi_i), section IV-B), then the
    clip to the steering-rate limit (rad/s). Returns (rates, limited)."""
    if kinematics.redundant and agreement_gain > 0.0:
        rates = rates + (agreement_gain * abs(s_dot)) * agreement_errors(kinematics, R, T, phi)
    limited = False
    if limit < math.inf and np.any(np.abs(rates) > limit):
        rates = np.clip(rates, -limit, limit)
        limited = True
    return rates, limited


def agreement_errors(kin, R, T, phi):
    """phi_i* - phi_i (rad), with phi_i* the steering angle that makes CVT i agree
    with T (rolling in the same sense as now)."""
    J = kin.coupling_jacobians(R)
    errors = np.zeros(kin.cvt_count)
    for i, cvt in enumerate(kin.cvts):
        direction = J[i] @ T
        if math.hypot(direction[0], direction[1]) < 1e-12:
            continue
        t_phi = cvt.tangent(phi[i])
        if float(t_phi @ direction) < 0.0:
            direction = -direction
        errors[i] = cvt.steering_angle(direction, near=phi[i]) - phi[i]
    return errors


class CobotMotion:
    """The cobot model in steering space (Fig. 7, right).

    State: configuration R (task units) and steering angles phi (rad). Inputs, held
    constant over a step: steering rates phi_dot (rad/s) and the operator's path
    speed s_dot. Over a step of length h, phi(t) = phi + phi_dot (t - t0) exactly and
    R_dot = T(R, phi(t)) s_dot is integrated by classical Runge-Kutta (fourth order)
    in substeps; the first stage of each is the T of the state it starts from,
    evaluated at the end of the step before. T keeps its orientation continuous.

    The number of substeps follows the motion of each step (:func:`substeps_for`): at
    least ``substeps``, and enough that none turns the steering by more than
    MAX_TURN_PER_SUBSTEP rad nor travels more than MAX_TRAVEL_PER_SUBSTEP length units,
    so that the answer does not depend on the step h beyond 1e-6 length units per
    length unit travelled (measured: 3e-12 m over 1 m for steps of 1 ms to 0.25 s,
    tests/faults/test_fmu_faults.py). A substep whose chord reaches the edge of the
    domain (the jib's axis r = 0) raises SingularConfigurationError.

    Parameters
    ----------
    kinematics : CobotKinematics
    R0 : array_like, shape (n,)
    phi0 : array_like, shape (p,)
    substeps : int
        The least number of Runge-Kutta steps per step.
    """

    def __init__(self, kinematics, R0, phi0, substeps=1):
        self.kinematics = kinematics
        self.R = kinematics.check_configuration(R0)
        self.phi = as_finite_vector(phi0, "initial steering angles phi", kinematics.cvt_count)
        if not (isinstance(substeps, int) and substeps >= 1):
            raise CobotValueError(f"substeps must be a positive integer, got {substeps!r}")
        self.substeps = substeps
        estimate = kinematics.task_tangent(self.R, self.phi)
        self.T = estimate.T
        self.disagreement = estimate.disagreement

    def step(self, h, steering_rates, s_dot):
        """Advance the state by h seconds with the inputs held constant."""
        substeps = substeps_for(h, steering_rates, s_dot, self.substeps,
                                self.kinematics.maps.LENGTH_UNIT)
        self.R, self.phi, estimate = integrate_motion(
            self.kinematics, self.R, self.phi, self.T, steering_rates, s_dot, h, substeps)
        self.T = estimate.T
        self.disagreement = estimate.disagreement


def integrate_motion(kinematics, R, phi, T, steering_rates, s_dot, h, substeps=1):
    """The cobot's motion over h seconds with steering rates and path speed held.

    phi(t) = phi + phi_dot (t - t0) exactly; R_dot = T(R, phi(t)) s_dot by classical
    fourth-order Runge-Kutta in ``substeps`` steps. The first stage of each step is
    the T of the state it starts from (``T`` for the first), so T is evaluated four
    times per step.

    Parameters
    ----------
    kinematics : CobotKinematics
    R, phi, T : ndarray
        Configuration, steering angles (rad) and the allowed direction there.
    steering_rates : ndarray
        phi_dot (rad/s).
    s_dot : float
        Path speed (m/s).
    h : float
        Duration (s).

    Returns
    -------
    R, phi : ndarray
    estimate : AllowedDirection
        The allowed direction at the end, oriented continuously.
    """
    dt = h / substeps
    for _ in range(substeps):
        half = phi + steering_rates * (0.5 * dt)
        end = phi + steering_rates * dt
        k1 = T
        k2 = kinematics.task_tangent(R + (0.5 * dt * s_dot) * k1, half, T).T
        k3 = kinematics.task_tangent(R + (0.5 * dt * s_dot) * k2, half, T).T
        k4 = kinematics.task_tangent(R + (dt * s_dot) * k3, end, T).T
        phi = end
        start, R = R, R + (dt * s_dot / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        kinematics.check_configuration(R)
        _check_chord(kinematics, start, R)
        estimate = kinematics.task_tangent(R, phi, k4)
        T = estimate.T
    return R, phi, estimate


def motion_rates(kinematics, R, phi, T_reference, steering_rates, s_dot):
    """The right-hand side of the cobot's motion, as the stages of :func:`integrate_motion`
    evaluate it: R_dot = T(R, phi) s_dot (eq. 2), phi_dot = the steering rates.

    For a variable-step integrator (the model-exchange plant FMU integrates exactly this).

    Parameters
    ----------
    kinematics : CobotKinematics
    R, phi : ndarray
        Configuration and steering angles (rad).
    T_reference : ndarray or None
        The allowed direction T is oriented along it (continuity along the motion).
    steering_rates : ndarray
        phi_dot (rad/s).
    s_dot : float
        Path speed (length unit/s).

    Returns
    -------
    R_dot : ndarray
        Task velocity (length unit/s).
    phi_dot : ndarray
        Steering rates (rad/s).
    estimate : AllowedDirection
        T, disagreement and margin at (R, phi).
    """
    estimate = kinematics.task_tangent(R, phi, T_reference)
    return s_dot * estimate.T, np.array(steering_rates, dtype=float), estimate


#: substep bounds of :class:`CobotMotion`
MAX_TURN_PER_SUBSTEP = 0.01  # rad of steering
MAX_TRAVEL_PER_SUBSTEP = 0.01  # length units of the architecture
MAX_SUBSTEPS = 10000


def substeps_for(h, steering_rates, s_dot, least=1, length_unit="m"):
    """Runge-Kutta substeps for a step of ``h`` s with these inputs (see CobotMotion).

    Raises
    ------
    CobotValueError
        If h is not a positive finite time, or more than MAX_SUBSTEPS are needed.
    """
    if not (h > 0.0 and math.isfinite(h)):
        raise CobotValueError(f"the step h must be a positive finite time in s, got {h}")
    fastest = max((abs(float(rate)) for rate in steering_rates), default=0.0)
    needed = max(fastest * h / MAX_TURN_PER_SUBSTEP, abs(s_dot) * h / MAX_TRAVEL_PER_SUBSTEP,
                 float(least))
    if not needed <= MAX_SUBSTEPS:
        raise CobotValueError(
            f"operator_speed = {s_dot:g} {length_unit}/s and steering rates up to {fastest:g} rad/s "
            f"over a step of {h:g} s need {needed:.3g} Runge-Kutta substeps (each at most "
            f"{MAX_TURN_PER_SUBSTEP} rad of steering and {MAX_TRAVEL_PER_SUBSTEP} {length_unit} of "
            f"travel), more than {MAX_SUBSTEPS}; expected a step of at most "
            f"{h * MAX_SUBSTEPS / needed:.3g} s or slower inputs")
    # 1e-9 of slack: a step at a bound (1 m/s over 10 ms) takes the same substeps whatever
    # the last bit of h (libcosim's h from integer nanoseconds)
    return max(int(math.ceil(needed - 1e-9)), 1)


def _parabola_minimum(at_start, middle, at_end):
    """Least value of the parabola through (0, at_start), (1/2, middle), (1, at_end). Over
    a substep (at most MAX_TRAVEL_PER_SUBSTEP long) a smooth domain margin is that
    parabola to high accuracy, so a chord whose parabola stays above half its middle
    value needs no search (the jib circling its axis dips at every chord's middle)."""
    curvature = 2.0 * (at_start + at_end - 2.0 * middle)
    if not curvature > 0.0:
        return min(at_start, middle, at_end)
    slope = at_end - at_start
    return middle - slope * slope / (4.0 * curvature)


def _check_chord(kinematics, start, end, iterations=40):
    """Raise SingularConfigurationError if the chord from ``start`` to ``end`` reaches
    the edge of the domain: a domain margin (positive inside) smaller at the chord's
    midpoint than at both ends has its minimum along the chord found by golden section,
    and a minimum at or below DOMAIN_TOLERANCE is the edge."""
    from .kinematics import DOMAIN_TOLERANCE
    maps, parameters = kinematics.maps, kinematics.parameters

    def margins(lam):
        return maps.domain_margins(start + lam * (end - start), parameters)
    middle, at_start, at_end = margins(0.5), margins(0.0), margins(1.0)
    for index in [i for i, m in enumerate(middle) if m < min(at_start[i], at_end[i])
                  and (m <= DOMAIN_TOLERANCE
                       or _parabola_minimum(at_start[i], m, at_end[i]) < 0.5 * m)]:
        low, high, golden = 0.0, 1.0, (math.sqrt(5.0) - 1.0) / 2.0
        for _ in range(iterations):
            a, b = high - golden * (high - low), low + golden * (high - low)
            if margins(a)[index] < margins(b)[index]:
                high = b
            else:
                low = a
        lam = 0.5 * (low + high)
        margin = float(margins(lam)[index])
        if not margin > DOMAIN_TOLERANCE:
            closest = start + lam * (end - start)
            raise SingularConfigurationError(
                f"{kinematics.name}: the motion reached the edge of the domain within the step "
                f"(closest R = {np.round(closest, 9).tolist()}, margin {margin:.3g}, between R = "
                f"{start.tolist()} and {end.tolist()}): {maps.DOMAIN[index]}")


# -- force drive -------------------------------------------------------------------------

def force_substeps_for(h, steering_rates, v, F, M, least=1, length_unit="m"):
    """Runge-Kutta substeps for a force-driven step of ``h`` s: :func:`substeps_for` with
    the travel bound taken at |v| + h |F| / sqrt(min M_k), a bound on the speed over
    the step (|dw/dt| <= |F| / sqrt(T.M T) and damping only slows).

    Parameters
    ----------
    v : float
        Speed along T at the start (length unit/s).
    F : ndarray, shape (n,)
        Operator force (N, or N m per angle coordinate).
    M : ndarray, shape (n,)
        Diagonal of the task inertia (kg, or kg m^2 per angle coordinate).
    """
    if not (h > 0.0 and math.isfinite(h)):
        raise CobotValueError(f"the step h must be a positive finite time in s, got {h}")
    bound = abs(v) + h * math.sqrt(float(F @ F)) / math.sqrt(float(np.min(M)))
    return substeps_for(h, steering_rates, bound, least, length_unit)


def integrate_force_motion(kinematics, R, phi, T, steering_rates, F, M, b, w, W, D, h,
                           substeps=1):
    """The force-driven cobot over h seconds with steering rates and force F held.

    phi(t) = phi + phi_dot (t - t0) exactly. Classical fourth-order Runge-Kutta in
    ``substeps`` steps on (R, w, W, D), where w = sqrt(m_T) v is the energy state
    (kinetic energy E = w^2/2) and W, D the work of F and the damping loss (J); at
    every stage T = T(R, phi) (oriented like the T the substep starts from),
    m_T = T.M T, s = sqrt(m_T), v = w/s and

        R' = v T,   w' = (T.F - b v)/s,   W' = v T.F,   D' = b v^2

    (d/dt (m_T v^2/2) = v T.F - b v^2: the constraint forces do no work; see
    ``docs/force.md``). The first stage of each substep is the T of the state it
    starts from (``T`` for the first), as in :func:`integrate_motion`.

    Parameters
    ----------
    kinematics : CobotKinematics
    R, phi, T : ndarray
        Configuration, steering angles (rad) and the allowed direction there.
    steering_rates : ndarray
        phi_dot (rad/s).
    F : ndarray, shape (n,)
        Operator force (N, or N m per angle coordinate).
    M : ndarray, shape (n,)
        Diagonal of the task inertia (kg, or kg m^2).
    b : float
        Damping along the motion (N s/m).
    w, W, D : float
        Energy state (sqrt(J)), work (J) and dissipation (J) at the start.
    h : float
        Duration (s).

    Returns
    -------
    R, phi : ndarray
    w, W, D : float
    estimate : AllowedDirection
        The allowed direction at the end, oriented continuously.
    """
    dt = h / substeps

    def rates(T_stage, w_stage):
        s = math.sqrt(float(T_stage @ (M * T_stage)))
        v = w_stage / s
        TF = float(T_stage @ F)
        return v, (TF - b * v) / s, v * TF, b * v * v

    for _ in range(substeps):
        half = phi + steering_rates * (0.5 * dt)
        end = phi + steering_rates * dt
        T1 = T
        v1, a1, P1, L1 = rates(T1, w)
        T2 = kinematics.task_tangent(R + (0.5 * dt * v1) * T1, half, T).T
        v2, a2, P2, L2 = rates(T2, w + 0.5 * dt * a1)
        T3 = kinematics.task_tangent(R + (0.5 * dt * v2) * T2, half, T).T
        v3, a3, P3, L3 = rates(T3, w + 0.5 * dt * a2)
        T4 = kinematics.task_tangent(R + (dt * v3) * T3, end, T).T
        v4, a4, P4, L4 = rates(T4, w + dt * a3)
        phi = end
        start = R
        R = R + (dt / 6.0) * (v1 * T1 + (2.0 * v2) * T2 + (2.0 * v3) * T3 + v4 * T4)
        w = w + (dt / 6.0) * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
        W = W + (dt / 6.0) * (P1 + 2.0 * P2 + 2.0 * P3 + P4)
        D = D + (dt / 6.0) * (L1 + 2.0 * L2 + 2.0 * L3 + L4)
        kinematics.check_configuration(R)
        _check_chord(kinematics, start, R)
        estimate = kinematics.task_tangent(R, phi, T4)
        T = estimate.T
    return R, phi, w, W, D, estimate
