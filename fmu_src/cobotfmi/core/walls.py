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

from .controller import PathFollowingLaw, check_pole_pair, format_poles
from .errors import ControllerDesignError, CobotValueError
from .force import check_positive
from .loop import SteeringLaw
from .paths import make_path

FREE_SIDES = ("left", "right")
#: mode_active values
MODE_PATH, MODE_FREE, MODE_CONTACT = 0, 1, 2
MODE_NAMES = ("path", "free", "walls")


class WallPoint:
    """Where R is with respect to one wall: signed distance d (m, > 0 free), the
    closest wall length s (m), the inward normal n_in and the closest point."""

    __slots__ = ("distance", "s", "n_in", "point")

    def __init__(self, distance, s, n_in, point):
        self.distance = distance
        self.s = s
        self.n_in = n_in
        self.point = point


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
        return WallPoint(float(n_in @ (R - p.R)), s, n_in, p.R)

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
    """kappa_max (1/m): the largest curvature towards the free side the steering-rate
    limit L allows at speed v.

    The steering rates are affine in T_dot: with r0 = turning_rates(T_dot = 0) and
    r1 = turning_rates(T_dot = v N_turn) - r0, a turn at curvature k needs r0 + k r1;
    kappa_max is the largest k >= 0 with |r0 + k r1|_inf <= L (inf when L is inf or
    r1 = 0, 0 when even k = 0 violates it).
    """
    if not limit < math.inf:
        return math.inf
    r0 = kinematics.turning_rates(R, T, np.zeros(2), v, phi)
    r1 = kinematics.turning_rates(R, T, v * turn_direction(T, n_in), v, phi) - r0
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
                 "contact_count", "checks")

    def __init__(self, mode, wall, s_p, progress_ratio, entered, released, contact_count, checks):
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
    """The mode machine of walls mode: free <-> contact with one wall.

    free -> contact(j) when d_j <= d_trig_j, a_s,j > 0 and n_in,j.F < F_release/2 (the
    nearest such wall); the wall law starts at the closest point with
    ds_p/ds_T = T.T_p. contact(j) -> free when n_in,j.F > F_release. In contact the
    steering is the path-following law with wall j as its path.

    The decision (:meth:`decide`) depends on the committed state and the current
    inputs only; :meth:`commit` makes it the state (at the end of a communication
    step, or at an event of the reference engine).

    Parameters
    ----------
    kinematics : CobotKinematics
    walls : list of Wall
    poles : pair of real numbers
        Outer-loop poles (1/m) of the wall law.
    singularity_threshold, agreement_gain, steering_rate_limit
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
        self.kinematics = kinematics
        self.walls = list(walls)
        self.p_fast = fastest_real_pole(poles)
        self.release_force = check_positive(release_force, "wall_release_force", "N")
        self.steering_rate_limit = float(steering_rate_limit)
        self.laws = [SteeringLaw(kinematics,
                                 PathFollowingLaw(w.path, poles=poles,
                                                  singularity_threshold=singularity_threshold),
                                 agreement_gain, steering_rate_limit) for w in self.walls]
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
        where = self.walls[j].locate(R)
        a_s = approach_sine(T, v, where.n_in)
        kappa = largest_curvature(self.kinematics, R, T, phi, v, where.n_in,
                                  self.steering_rate_limit)
        trigger = trigger_distance(a_s, kappa, self.p_fast, v,
                                   self.h_last if h_last is None else h_last)
        return WallCheck(where, a_s, kappa, trigger, float(where.n_in @ F))

    def triggers(self, check):
        """True when a wall check calls for contact."""
        return (check.where.distance <= check.trigger and check.approach > 0.0
                and check.inward_force < 0.5 * self.release_force)

    def decide(self, R, T, phi, v, F):
        """The :class:`ModeDecision` for the current inputs."""
        checks = [self.check(j, R, T, phi, v, F) for j in range(len(self.walls))]
        if self.mode == MODE_CONTACT:
            if checks[self.wall].inward_force > self.release_force:
                return ModeDecision(MODE_FREE, -1, 0.0, 0.0, False, True, self.contact_count,
                                    checks)
            return ModeDecision(MODE_CONTACT, self.wall, self.s_p, self.progress_ratio, False,
                                False, self.contact_count, checks)
        candidates = [j for j, c in enumerate(checks) if self.triggers(c)]
        if not candidates:
            return ModeDecision(MODE_FREE, -1, 0.0, 0.0, False, False, self.contact_count, checks)
        j = min(candidates, key=lambda k: checks[k].where.distance)
        s_p, progress_ratio = self.laws[j].path_following.initial_state(R, T)
        return ModeDecision(MODE_CONTACT, j, s_p, progress_ratio, True, False,
                            self.contact_count + 1, checks)

    def steer(self, j, s_p, progress_ratio, R, phi, v, F, T_reference):
        """The steering in contact with wall j: the path-following law with the wall as
        its path (state s_p, ds_p/ds_T), and the turn guard.

        Turn guard: while approaching (a_s > 0) with d <= (1 - c)/kappa_max +
        |v| h_last a_s, the wall law's own turn may be too slow once clipped (its
        outer loop pulls towards the wall from afar); the rates are then those of a
        turn towards the free side at kappa_max, which is tangent to the wall after
        exactly (1 - c)/kappa_max of normal travel. Inactive without a steering-rate
        limit. Returns (SteeringOutput, guarded).
        """
        out = self.laws[j].evaluate(R, phi, v, s_p, progress_ratio, T_reference)
        if not self.steering_rate_limit < math.inf:
            return out, False
        c = self.check(j, R, out.T, phi, v, F)
        if not (c.approach > 0.0 and c.where.distance <= turn_distance(c.approach, c.kappa_max)
                + abs(v) * self.h_last * c.approach) or c.kappa_max in (0.0, math.inf):
            return out, False
        N = turn_direction(out.T, c.where.n_in)
        rates = self.kinematics.turning_rates(R, out.T, (v * c.kappa_max) * N, v, phi)
        limit = self.steering_rate_limit
        out.steering_rates = np.clip(rates, -limit, limit)
        out.rate_limited = True
        return out, True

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
