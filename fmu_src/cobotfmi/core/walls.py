"""Virtual walls for force-driven cobots, two-dimensional task spaces only.

A wall is a curve given like a path (line, circle, spline open or closed;
:func:`cobotfmi.core.paths.make_path`) plus the side that is free, ``"left"`` or
``"right"`` of the wall's own direction of increasing s. With the left normal
n_left = (-t_y, t_x) of the unit tangent t and sigma_w = +1 (left) or -1 (right),
at the closest point s* the signed distance is d = sigma_w n_left(s*).(R - R_w(s*))
(> 0 in the free region), the inward normal n_in = sigma_w n_left(s*).

Anticipation: the steering-rate limit L bounds the curvature towards the free side
to kappa_max (:func:`largest_curvature`); contact begins at the trigger distance
d_trig = max(a_s/|p_fast|, (1 - c)/kappa_max) + |v| h_last a_s
(:func:`trigger_distance`), with a_s = m.n_out the approach sine of the direction of
motion m and c = sqrt(1 - a_s^2). :class:`WallModes` is the mode machine
(free <-> contact, hysteresis on the operator force n_in.F). Derivations in
``docs/force.md``.
"""

import math

import numpy as np

from .controller import check_pole_pair, format_poles, gains_from_poles
from .errors import ControllerDesignError, CobotValueError
from .force import check_positive
from .loop import finish_steering_rates
from .paths import make_path

FREE_SIDES = ("left", "right")
#: delta (m): the clearance filter holds h_k >= -delta (:meth:`WallModes.clearance_filter`)
CLEARANCE_TOLERANCE = 1e-5
#: mode_active values
MODE_PATH, MODE_FREE, MODE_CONTACT = 0, 1, 2
MODE_NAMES = ("path", "free", "walls")


class WallPoint:
    """Where R is with respect to one wall: signed distance d (m, > 0 free), the
    closest wall length s (m), the inward normal n_in, the closest point and the
    wall's curvature towards the free side kappa_in = kN.n_in (1/m; > 0 where the wall
    bends round the free side, as inside a circle)."""

    __slots__ = ("distance", "s", "n_in", "point", "curvature", "tangent")

    def __init__(self, distance, s, n_in, point, curvature=0.0, tangent=None):
        self.distance = distance
        self.s = s
        self.n_in = n_in
        self.point = point
        self.curvature = curvature
        #: the wall's unit tangent t(s*) (its direction of increasing s)
        self.tangent = tangent


class Wall:
    """One virtual wall: a planar curve and its free side.

    Parameters
    ----------
    spec : dict
        A path specification (:func:`~cobotfmi.core.paths.make_path`) with the extra key
        ``free_side``: ``"left"`` or ``"right"`` of the wall's direction of increasing s.
    dimension : int
        The task-space dimension; must be 2.

    Raises
    ------
    CobotValueError
        For a task space that is not planar, a bad free_side or a bad path.
    """

    def __init__(self, spec, dimension=2):
        if dimension != 2:
            raise CobotValueError(
                f"virtual walls need a two-dimensional task space; this cobot's has dimension "
                f"{dimension}")
        spec = dict(spec)
        side = spec.pop("free_side", None)
        if side not in FREE_SIDES:
            raise CobotValueError(f"wall free_side = {side!r}; expected 'left' or 'right' of the "
                                  f"wall's direction of increasing s")
        self.spec = {**spec, "free_side": side}
        self.path = make_path(spec, dimension)
        self.free_side = side
        self.sigma = 1.0 if side == "left" else -1.0

    def locate(self, R):
        """The :class:`WallPoint` of R (closest point, signed distance, inward normal)."""
        s, _ = self.path.closest(R)
        p = self.path.point(s)
        n_in = self.sigma * np.array([-p.T[1], p.T[0]])
        return WallPoint(float(n_in @ (R - p.R)), s, n_in, p.R, float(p.kN @ n_in), p.T)

    def describe(self):
        return f"{self.spec['type']} wall, free on its {self.free_side}"


def make_walls(specs, dimension):
    """The :class:`Wall` objects of a list of wall specifications."""
    walls = []
    for k, spec in enumerate(specs or (), start=1):
        try:
            walls.append(Wall(spec, dimension))
        except CobotValueError as error:
            raise type(error)(f"wall {k}: {error}") from None
    return walls


def direction_sign(v):
    """sigma = +1 for v >= 0, -1 otherwise: the direction of motion is sigma T."""
    return 1.0 if v >= 0.0 else -1.0


def approach_sine(T, v, n_in):
    """a_s = m.n_out with m = sigma T (> 0: moving towards the wall)."""
    return -direction_sign(v) * float(T @ n_in)


def turn_direction(T, n_in):
    """N_turn: the unit vector perpendicular to T on the free side (n_in minus its T
    component, normalised; the left normal of T when n_in is parallel to T)."""
    N = n_in - T * float(T @ n_in)
    norm = math.hypot(N[0], N[1])
    if norm < 1e-12:
        return np.array([-T[1], T[0]])
    return N / norm


def largest_curvature(kinematics, R, T, phi, v, n_in, limit):
    """kappa_max towards the free side of a wall with inward normal n_in
    (:func:`largest_curvature_towards` along N_turn = :func:`turn_direction`)."""
    return largest_curvature_towards(kinematics, R, T, phi, v, turn_direction(T, n_in), limit)


def largest_curvature_towards(kinematics, R, T, phi, v, N, limit):
    """kappa_max (1/m): the largest curvature towards the unit vector N (perpendicular
    to T) the steering-rate limit L allows at speed v.

    The steering rates are affine in T_dot: with r0 = turning_rates(T_dot = 0) and
    r1 = turning_rates(T_dot = v N) - r0, a turn at curvature k needs r0 + k r1;
    kappa_max is the largest k >= 0 with |r0 + k r1|_inf <= L (inf when L is inf or
    r1 = 0, 0 when even k = 0 violates it).
    """
    if not limit < math.inf:
        return math.inf
    r0 = kinematics.turning_rates(R, T, np.zeros(2), v, phi)
    r1 = kinematics.turning_rates(R, T, v * N, v, phi) - r0
    upper, lower = math.inf, 0.0
    for a, b in zip(r0.tolist(), r1.tolist()):
        if b == 0.0:
            if abs(a) > limit:
                return 0.0
            continue
        k1, k2 = (-limit - a) / b, (limit - a) / b
        lower, upper = max(lower, min(k1, k2)), min(upper, max(k1, k2))
    if upper < lower:
        return 0.0
    return upper


def trigger_distance(a_s, kappa_max, p_fast, v, h_last):
    """d_trig = max(a_s/|p_fast|, (1 - c)/kappa_max) + |v| h_last a_s (m), c = sqrt(1 - a_s^2).

    a_s/|p_fast|: the linearised wall law (normal error y(0) = d, y'(0) = -a_s per unit
    path length, real poles p_slow >= p_fast) does not cross the wall iff
    d >= a_s/|p_fast|. (1 - c)/kappa_max: the normal travel of a turn to the wall's
    direction at the largest curvature. |v| h_last a_s: the normal travel over one
    communication step before the next check. Taken at a_s clipped to >= 0 (so that
    it is continuous and 0 when moving away).
    """
    a_s = min(max(a_s, 0.0), 1.0)
    return max(a_s / abs(p_fast), turn_distance(a_s, kappa_max)) + abs(v) * h_last * a_s


def turn_distance(a_s, kappa_max):
    """(1 - c)/kappa_max (m), c = sqrt(1 - a_s^2): the normal travel of a turn from
    approach sine a_s (clipped to [0, 1]) to the wall's direction at curvature
    kappa_max (0 for kappa_max = inf; inf for kappa_max = 0 while approaching)."""
    a_s = min(max(a_s, 0.0), 1.0)
    if kappa_max == math.inf or a_s == 0.0:
        return 0.0
    if not kappa_max > 0.0:
        return math.inf
    c = math.sqrt(max(0.0, 1.0 - a_s * a_s))
    # 1 - c = a_s^2 / (1 + c), without cancellation at small a_s
    return a_s * a_s / ((1.0 + c) * kappa_max)


def fastest_real_pole(poles):
    """p_fast, the faster (more negative) of two real outer-loop poles (1/m).

    Raises
    ------
    ControllerDesignError
        For complex poles (a wall needs a non-oscillating approach).
    """
    p1, p2 = check_pole_pair(poles)
    if p1.imag != 0.0:
        raise ControllerDesignError(
            f"virtual walls need two real outer-loop poles (a complex pair overshoots into "
            f"the wall), got {format_poles((p1, p2))}")
    return min(p1.real, p2.real)


def wall_normal_curvature(distance, slope, kappa_in):
    """q = m^T H m (1/m): the second derivative of the wall distance d along a straight
    motion m, H the Hessian of d at distance d from a wall of curvature kappa_in
    towards the free side, slope = m.n_in = d' (so (m.t)^2 = 1 - slope^2 in the plane):

        H = -kappa_in / (1 - kappa_in d) t t^T,   q = -kappa_in (1 - slope^2) / (1 - kappa_in d).

    0 on a line; -(m.t)^2 / rho at radius rho inside a circle, +(m.t)^2 / rho outside.
    The denominator is > 0 for the closest point of a smooth wall (d < 1/kappa_in); it
    is taken at 1e-9 at the least.
    """
    return -kappa_in * (1.0 - slope * slope) / max(1.0 - kappa_in * distance, 1e-9)


def turn_side(T, primary, secondary, threshold):
    """N: the unit vector perpendicular to T along which the wall laws turn.

    The component of the primary wall's inward normal perpendicular to T, normalised,
    when its length is at least ``threshold``; below it (the primary wall met nearly
    head-on, where either side would do for that wall alone) the side of the secondary
    wall's inward normal (the nearest other wall: at a corner the turn leads away from
    both); then the primary's side if not exactly head-on; then the left normal of T.
    Tie rule: a component of length exactly ``threshold`` is the primary's side.
    """
    N = primary - T * float(T @ primary)
    norm = math.hypot(N[0], N[1])
    if norm >= threshold or secondary is None:
        if norm > 1e-12:
            return N / norm
    else:
        N2 = secondary - T * float(T @ secondary)
        norm2 = math.hypot(N2[0], N2[1])
        if norm2 > 1e-12:
            return N2 / norm2
        if norm > 1e-12:
            return N / norm
    return np.array([-T[1], T[0]])


def contact_turn(where, T, v, k_p, k_d, threshold, N):
    """T_dot (1/s) of the wall-distance law in contact, its margin and whether it was
    bounded.

    Along the direction of motion m = sigma T the wall distance has d' = m.n_in and
    d'' = beta (N.n_in) + q per unit travelled length when m turns at curvature beta
    towards N (q :func:`wall_normal_curvature`). With N the normalised component of
    n_in perpendicular to T, N.n_in = eps = |n_in - (T.n_in) T|, and

        beta = (-k_p d - k_d d' - q) / eps

    makes d'' = -k_p d - k_d d' exactly: d(s) is the solution of the outer loop's
    linear equation per unit travelled length, on lines, circles and splines, from
    either side. Below eps = ``threshold`` (nearly head-on) beta takes eps = threshold
    and N is the given side (:func:`turn_side`): bounded, ``limited``. T_dot = v beta N.
    """
    sigma = direction_sign(v)
    g = where.n_in
    gT = float(T @ g)
    slope = sigma * gT
    eps = math.hypot(g[0] - T[0] * gT, g[1] - T[1] * gT)
    target = (-k_p * where.distance - k_d * slope
              - wall_normal_curvature(where.distance, slope, where.curvature))
    limited = not eps >= threshold
    beta = target / (threshold if limited else eps)
    return (v * beta) * N, eps, limited


def corner_turn(T, v, n_j, n_k, gain):
    """T_dot (1/s) at a corner of walls j and k no turn can round: the direction of
    motion m = sigma T turns towards the corner's outward bisector
    b = -(n_j + n_k)/|n_j + n_k| (the side of b that m is on), m' = gain (b - (m.b) m)
    per unit travelled length: the cobot goes straight through the corner, and the way
    back, -m, leads away from both walls at once. 0 for opposite walls (n_j + n_k = 0)."""
    b = -(n_j + n_k)
    norm = math.hypot(b[0], b[1])
    if not norm > 1e-12:
        return np.zeros(2)
    b = b / norm
    m = direction_sign(v) * T
    if float(m @ b) < 0.0:
        b = -b
    return (v * gain) * (b - m * float(m @ b))


class ContactCommand:
    """The wall law's command in contact, in the form of the path-following command the
    FMU outputs read: R_p the wall's closest point, T_p its tangent, dR = R - R_p,
    singularity_margin eps = |n_in perpendicular to T|, limited (eps below the
    threshold); kN the commanded curvature vector (1/m); s_p'' = 0 (no reference state)."""

    __slots__ = ("kN", "s_p_ddot", "R_p", "T_p", "kN_p", "dR", "dR_prime", "singularity_margin",
                 "limited")

    def __init__(self, kN, R_p, T_p, dR, singularity_margin, limited):
        self.kN = kN
        self.s_p_ddot = 0.0
        self.R_p = R_p
        self.T_p = T_p
        self.kN_p = np.zeros_like(R_p)
        self.dR = dR
        self.dR_prime = np.zeros_like(R_p)
        self.singularity_margin = singularity_margin
        self.limited = limited


class WallSteering:
    """The steering of walls mode at one instant: rates (rad/s), T, T_dot (1/s), the
    command in contact (None in free mode), whether a rate was clipped or the
    clearance filter acted, the CVT disagreement; s_p_rate = progress_ratio_rate = 0
    (the wall law has no state of its own)."""

    __slots__ = ("steering_rates", "T", "T_dot", "command", "rate_limited", "guarded",
                 "disagreement", "s_p_rate", "progress_ratio_rate")

    def __init__(self, steering_rates, T, T_dot, command, rate_limited, guarded, disagreement):
        self.steering_rates = steering_rates
        self.T = T
        self.T_dot = T_dot
        self.command = command
        self.rate_limited = rate_limited
        self.guarded = guarded
        self.disagreement = disagreement
        self.s_p_rate = 0.0
        self.progress_ratio_rate = 0.0


class WallCheck:
    """One wall's figures at one instant: WallPoint, approach sine a_s, kappa_max,
    trigger distance (m) and the inward force n_in.F (N)."""

    __slots__ = ("where", "approach", "kappa_max", "trigger", "inward_force")

    def __init__(self, where, approach, kappa_max, trigger, inward_force):
        self.where = where
        self.approach = approach
        self.kappa_max = kappa_max
        self.trigger = trigger
        self.inward_force = inward_force


class ModeDecision:
    """The mode for the current inputs: ``mode`` MODE_FREE or MODE_CONTACT, the wall
    index (-1 in free mode), the wall law state (s_p, progress_ratio), whether this
    decision enters contact, the contact count including it, and the checks."""

    __slots__ = ("mode", "wall", "s_p", "progress_ratio", "entered", "released",
                 "contact_count", "checks", "corner")

    def __init__(self, mode, wall, s_p, progress_ratio, entered, released, contact_count, checks,
                 corner=-1):
        #: in contact: the second wall of a corner that cannot be rounded (-1: none)
        self.corner = corner
        self.mode = mode
        self.wall = wall
        self.s_p = s_p
        self.progress_ratio = progress_ratio
        self.entered = entered
        self.released = released
        self.contact_count = contact_count
        self.checks = checks

    @property
    def wall_distance(self):
        """d of the nearest wall (m); inf without walls."""
        return min((c.where.distance for c in self.checks), default=math.inf)


class WallModes:
    """The mode machine and the steering of walls mode: free <-> contact with one wall
    at a time, every wall guarded at once (``docs/force.md``, "Virtual walls").

    Modes: free -> contact(j) when d_j <= d_trig_j, a_s,j > 0 and n_in,j.F <
    F_release/2 (the nearest such wall); contact(j) -> free when n_in,j.F > F_release;
    contact(j) -> contact(k), k != j, when wall k triggers as from free mode (the
    nearest such wall; a new contact, contact_count + 1): the wall ahead is
    anticipated while sliding along wall j.

    Steering: in free mode the free-body law, in contact with wall j the wall-distance
    law :func:`contact_turn` (d'' = -k_p d - k_d d' exactly); then, under a
    steering-rate limit, the clearance filter :meth:`clearance_filter` on every wall;
    then the CVT agreement and the rate clip.

    The decision (:meth:`decide`) depends on the committed state and the current
    inputs only; :meth:`commit` makes it the state (at the end of a communication
    step, or at an event of the reference engine).

    Parameters
    ----------
    kinematics : CobotKinematics
    walls : list of Wall
        At least one.
    poles : pair of real numbers
        Outer-loop poles (1/m) of the wall law.
    singularity_threshold : float
        The smallest eps = |n_in perpendicular to T| the wall law divides by.
    agreement_gain, steering_rate_limit
        As for the path-following steering law.
    release_force : float
        F_release (N), > 0.
    """

    def __init__(self, kinematics, walls, poles=(-2.0, -2.0), singularity_threshold=0.05,
                 agreement_gain=10.0, steering_rate_limit=math.inf, release_force=5.0):
        if kinematics.task_dimension != 2:
            raise CobotValueError(
                f"virtual walls need a two-dimensional task space; the {kinematics.name} task "
                f"space has dimension {kinematics.task_dimension}")
        if not walls:
            raise CobotValueError("mode 'walls' needs at least one wall, got none")
        self.kinematics = kinematics
        self.walls = list(walls)
        self.p_fast = fastest_real_pole(poles)
        self.k_p, self.k_d = gains_from_poles(poles)
        if not 0.0 < singularity_threshold < 1.0:
            raise ControllerDesignError(
                f"singularity_threshold must lie in (0, 1), got {singularity_threshold}")
        self.singularity_threshold = float(singularity_threshold)
        self.release_force = check_positive(release_force, "wall_release_force", "N")
        self.agreement_gain = float(agreement_gain)
        self.steering_rate_limit = float(steering_rate_limit)
        #: the clearance filter's rate gamma = 2 |p_fast| (1/m)
        self.clearance_rate = 2.0 * abs(self.p_fast)
        self.mode = MODE_FREE
        self.wall = -1
        self.contact_count = 0
        self.s_p = 0.0
        self.progress_ratio = 0.0
        self.h_last = 0.0

    def check_start(self, R):
        """Raise CobotValueError if R is not strictly on the free side of every wall."""
        for k, wall in enumerate(self.walls, start=1):
            d = wall.locate(R).distance
            if not d > 0.0:
                raise CobotValueError(
                    f"the start configuration R = {np.asarray(R).tolist()} is on the wrong side "
                    f"of wall {k} ({wall.describe()}): signed distance {d:.6g} m; expected > 0 "
                    f"(in the free region)")

    def check(self, j, R, T, phi, v, F, h_last=None):
        """The :class:`WallCheck` of wall j."""
        return self._check(self.walls[j].locate(R), R, T, phi, v, F, h_last)

    def _check(self, where, R, T, phi, v, F, h_last=None):
        a_s = approach_sine(T, v, where.n_in)
        kappa = largest_curvature(self.kinematics, R, T, phi, v, where.n_in,
                                  self.steering_rate_limit)
        trigger = trigger_distance(a_s, kappa, self.p_fast, v,
                                   self.h_last if h_last is None else h_last)
        return WallCheck(where, a_s, kappa, trigger, float(where.n_in @ F))

    def triggers(self, check):
        """True when a wall check calls for contact (tie rule: d = d_trig triggers)."""
        return (check.where.distance <= check.trigger and check.approach > 0.0
                and check.inward_force < 0.5 * self.release_force)

    def _nearest_trigger(self, checks, skip):
        """The most urgent wall that triggers, other than ``skip``: the smallest
        d - d_trig (the first of equal ones); -1 if none. With ``skip`` >= 0 (in contact
        with that wall) only a wall more urgent than it (strictly) counts: a hand-over
        needs the next wall to be nearer its trigger than the present one, so two walls
        met together at a corner do not hand over back and forth."""
        chosen, bound = -1, math.inf
        if skip >= 0:
            bound = checks[skip].where.distance - checks[skip].trigger
        for k, c in enumerate(checks):
            urgency = c.where.distance - c.trigger
            if k != skip and self.triggers(c) and urgency < bound:
                chosen, bound = k, urgency
        return chosen

    def decide(self, R, T, phi, v, F):
        """The :class:`ModeDecision` for the current inputs."""
        checks = [self.check(j, R, T, phi, v, F) for j in range(len(self.walls))]
        if self.mode == MODE_CONTACT:
            if checks[self.wall].inward_force > self.release_force:
                return ModeDecision(MODE_FREE, -1, 0.0, 0.0, False, True, self.contact_count,
                                    checks)
            j = self.wall
            corner = self.corner_of(j, R, T, phi, v, checks)
            k = -1 if corner >= 0 else self._nearest_trigger(checks, j)
            if k < 0:
                where = checks[j].where
                return ModeDecision(MODE_CONTACT, j, where.s, float(T @ where.tangent),
                                    False, False, self.contact_count, checks, corner)
        else:
            k = self._nearest_trigger(checks, -1)
            if k < 0:
                return ModeDecision(MODE_FREE, -1, 0.0, 0.0, False, False, self.contact_count,
                                    checks)
            corner = self.corner_of(k, R, T, phi, v, checks)
        where = checks[k].where
        return ModeDecision(MODE_CONTACT, k, where.s, float(T @ where.tangent), True, False,
                            self.contact_count + 1, checks, corner)

    def corner_of(self, j, R, T, phi, v, checks):
        """In contact with wall j: the other wall k of a corner no turn can round, or -1.

        k is the most urgent other wall that triggers (:meth:`triggers`). A wedge (the
        side wall k's law turns to, :func:`turn_side` with j second, has N.n_in,j < 0:
        turning away from k leads into j, as sliding into a corner of less than 90
        degrees) cannot be rounded by handing over. Otherwise the corner can be rounded
        when, on one side N of T, the disc a turn at the limit sweeps (radius
        rho = 1/kappa_max towards N, about C = R + rho N) clears both walls:
        min(d_j(C), d_k(C)) >= rho; without a steering-rate limit it always can.
        """
        limit = self.steering_rate_limit
        k, urgency = -1, math.inf
        for i, c in enumerate(checks):
            if i != j and self.triggers(c) and c.where.distance - c.trigger < urgency:
                k, urgency = i, c.where.distance - c.trigger
        if k < 0:
            return -1
        n_j = checks[j].where.n_in
        if float(turn_side(T, checks[k].where.n_in, n_j, self.singularity_threshold) @ n_j) < 0.0:
            return k  # a wedge: turning away from wall k leads into wall j
        if not limit < math.inf:
            return -1
        left = np.array([-T[1], T[0]])
        for N in (left, -left):
            kappa = largest_curvature_towards(self.kinematics, R, T, phi, v, N, limit)
            if kappa == math.inf:
                return -1
            if kappa > 0.0:
                rho = 1.0 / kappa
                C = R + rho * N
                if min(self.walls[j].locate(C).distance, self.walls[k].locate(C).distance) >= rho:
                    return -1
        return k


    def _nearest_other(self, checks, j):
        """The inward normal of the nearest wall other than j (None with one wall)."""
        chosen = -1
        for k, c in enumerate(checks):
            if k != j and (chosen < 0 or c.where.distance < checks[chosen].where.distance):
                chosen = k
        return None if chosen < 0 else checks[chosen].where.n_in

    def steering(self, decision, R, phi, v, T, T_dot_free, disagreement):
        """The :class:`WallSteering` of a decision at (R, phi, v) with T and the free-body
        T_dot (the free-mode law's, used in free mode).

        In contact with wall j: :func:`contact_turn` with the side :func:`turn_side` (j,
        then the nearest other wall). In free mode the free-body T_dot, and the side of
        the nearest approaching wall (a_s > 0; then the nearest other wall). Then
        :meth:`clearance_filter` (under a rate limit), the turning-rate map, the CVT
        agreement and the clip.
        """
        checks = decision.checks
        threshold = self.singularity_threshold
        command = None
        if decision.mode == MODE_CONTACT:
            j = decision.wall
            where = checks[j].where
            if decision.corner >= 0:
                T_dot = corner_turn(T, v, where.n_in, checks[decision.corner].where.n_in,
                                    abs(self.p_fast))
                N, margin, limited = None, 0.0, True
            else:
                N = turn_side(T, where.n_in, self._nearest_other(checks, j), threshold)
                T_dot, margin, limited = contact_turn(where, T, v, self.k_p, self.k_d, threshold,
                                                      N)
            speed = abs(v)
            kN = T_dot / (v * speed) if speed > 0.0 else np.zeros(2)
            command = ContactCommand(kN, where.point, where.tangent, R - where.point, margin,
                                     limited)
        else:
            T_dot = T_dot_free
            j = -1
            urgency = math.inf
            for k, c in enumerate(checks):  # the most urgent approaching wall (the first)
                if c.approach > 0.0 and c.where.distance - c.trigger < urgency:
                    j, urgency = k, c.where.distance - c.trigger
            N = None if j < 0 else turn_side(T, checks[j].where.n_in,
                                             self._nearest_other(checks, j), threshold)
        guarded = False
        if N is not None:
            T_dot, guarded = self.clearance_filter(R, T, phi, v, T_dot, N)
        kin = self.kinematics
        rates = kin.turning_rates(R, T, T_dot, v, phi)
        rates, limited = finish_steering_rates(kin, rates, R, T, phi, v, self.agreement_gain,
                                               self.steering_rate_limit)
        return WallSteering(rates, T, T_dot, command, limited or guarded, guarded, disagreement)

    def clearance_filter(self, R, T, phi, v, T_dot, N):
        """T_dot with its turn towards N raised where a wall's clearance needs it, and
        whether it was.

        Under a steering-rate limit the cobot turns towards N at curvature kappa_max at
        most (:func:`largest_curvature_towards`), radius rho = 1/kappa_max; the disc of
        radius rho about C = R + rho N is the set a turn at the limit sweeps. Its
        clearance from wall k is h_k = d_k(C) - rho (>= 0: the turn at the limit stays
        on the free side of wall k; exact for lines and circles from either side). Per
        unit travelled length, turning at beta towards N moves C at (1 - rho beta) m, so
        h_k' = -(1 - rho beta) a_k with a_k = -m.n_in,k(C). The filter keeps
        h_k' >= -gamma (h_k + delta) (gamma = 2 |p_fast|, delta = CLEARANCE_TOLERANCE)
        for every wall k with a_k > 0:

            beta >= kappa_max (1 - gamma (h_k + delta) / a_k),

        a turn at kappa_max at h_k = -delta, nothing where h_k is large; delta makes the
        bound go to -inf, not +inf, as a_k -> 0 on the wall (h_k ~ 0 within rounding),
        so it is continuous there and the cobot sliding along a wall does not switch
        between the bound and the wall law. T_dot = v beta N along N; only its N component is raised. Inactive
        without a limit or at v = 0.
        """
        limit = self.steering_rate_limit
        if not limit < math.inf or v == 0.0:
            return T_dot, False
        kappa = largest_curvature_towards(self.kinematics, R, T, phi, v, N, limit)
        if not 0.0 < kappa < math.inf:
            return T_dot, False
        rho = 1.0 / kappa
        C = R + rho * N
        m = direction_sign(v) * T
        lower = -math.inf
        for wall in self.walls:
            at = wall.locate(C)
            a_c = -float(m @ at.n_in)
            if a_c > 0.0:
                clearance = at.distance - rho + CLEARANCE_TOLERANCE
                lower = max(lower, kappa * (1.0 - self.clearance_rate * clearance / a_c))
        beta = float(T_dot @ N) / v
        if not beta < lower:
            return T_dot, False
        return T_dot + (v * (lower - beta)) * N, True

    def commit(self, decision):
        """Make a decision the committed mode (and the wall law's state)."""
        self.mode, self.wall = decision.mode, decision.wall
        self.contact_count = decision.contact_count
        self.s_p, self.progress_ratio = decision.s_p, decision.progress_ratio

    def get_state(self):
        return {"mode": self.mode, "wall": self.wall, "contact_count": self.contact_count,
                "s_p": self.s_p, "progress_ratio": self.progress_ratio, "h_last": self.h_last}

    def set_state(self, state):
        self.mode, self.wall = int(state["mode"]), int(state["wall"])
        self.contact_count = int(state["contact_count"])
        self.s_p, self.progress_ratio = float(state["s_p"]), float(state["progress_ratio"])
        self.h_last = float(state["h_last"])
