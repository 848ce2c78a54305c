"""Pre-planned paths S_P, parameterised by their arc length s_p (section III).

Every path gives, at a path length s_p, the reference point R_p, its unit tangent
T_p = dR_p/ds_p and its curvature vector kappa_p N_p = dT_p/ds_p (eqs. 2, 3), in
a task space of any dimension n. Closed paths wrap s_p modulo their length.

Paths: :class:`StraightLine`, :class:`Circle`, :class:`Helix` and :class:`Spline`
(a C2 cubic spline through waypoints, re-parameterised by true arc length).
:func:`make_path` builds one from a plain dictionary (as FMU parameters and scenario
files give them).
"""

import bisect
import math

import numpy as np

from .errors import PathDefinitionError
from .geometry import as_finite_vector, tangent_and_curvature


class PathPoint:
    """R_p, T_p and kappa_p N_p at one path length s_p."""

    __slots__ = ("s", "R", "T", "kN")

    def __init__(self, s, R, T, kN):
        self.s = s
        self.R = R
        self.T = T
        self.kN = kN


class Path:
    """Base class: a curve R_p(s_p) in n-dimensional task space."""

    #: Task-space dimension n.
    dimension = 0
    #: Total length (inf for unbounded paths).
    length = math.inf
    closed = False
    #: True when :meth:`closest` needs the previous answer as a guess to pick the right
    #: one of several local minima (the turns of a helix).
    closest_needs_guess = False

    def point(self, s):
        """R_p, T_p and kappa_p N_p at path length ``s`` (a :class:`PathPoint`)."""
        raise NotImplementedError

    def closest(self, R, s_guess=None):
        """The path length s of the point of S_P closest to R, and the distance.

        Returns
        -------
        s : float
        distance : float
        """
        raise NotImplementedError

    def _refine_closest(self, R, s):
        # Newton on f(s) = (R_p(s) - R) . T_p(s), f'(s) = 1 + (R_p(s) - R) . kN_p(s).
        for _ in range(30):
            p = self.point(s)
            d = p.R - R
            f = float(d @ p.T)
            fp = 1.0 + float(d @ p.kN)
            step = f / fp if fp > 0.1 else f
            s -= step
            if abs(step) < 1e-13:
                break
        p = self.point(s)
        return s, float(np.linalg.norm(p.R - R))


def _orthonormal_pair(e1, e2, n, name):
    e1 = as_finite_vector(e1, f"{name} first axis", n)
    e2 = as_finite_vector(e2, f"{name} second axis", n)
    n1 = np.linalg.norm(e1)
    if n1 == 0.0:
        raise PathDefinitionError(f"{name}: the first axis must be non-zero")
    e1 = e1 / n1
    e2 = e2 - e1 * (e1 @ e2)
    n2 = np.linalg.norm(e2)
    if n2 < 1e-12:
        raise PathDefinitionError(f"{name}: the two axes must not be parallel")
    return e1, e2 / n2


class StraightLine(Path):
    """R_p(s) = point + s d, with d = direction/|direction|."""

    def __init__(self, point, direction):
        self.origin = as_finite_vector(point, "line point")
        self.dimension = self.origin.shape[0]
        d = as_finite_vector(direction, "line direction", self.dimension)
        norm = np.linalg.norm(d)
        if norm == 0.0:
            raise PathDefinitionError("line direction must be non-zero")
        self.direction = d / norm
        self._zero = np.zeros(self.dimension)

    def point(self, s):
        return PathPoint(s, self.origin + s * self.direction, self.direction, self._zero)

    def closest(self, R, s_guess=None):
        d = R - self.origin
        s = float(d @ self.direction)
        return s, float(np.linalg.norm(d - s * self.direction))


class Circle(Path):
    """A circle of given radius about ``center`` in the plane of two axes,
    counter-clockwise from the first axis to the second:

    R_p(s) = c + a (cos(s/a) e1 + sin(s/a) e2).
    """

    closed = True

    def __init__(self, center, radius, axis1=None, axis2=None):
        self.center = as_finite_vector(center, "circle centre")
        n = self.dimension = self.center.shape[0]
        if not (math.isfinite(radius) and radius > 0.0):
            raise PathDefinitionError(f"circle radius must be positive and finite, got {radius}")
        self.radius = float(radius)
        self.e1, self.e2 = _orthonormal_pair(
            np.eye(n)[0] if axis1 is None else axis1,
            np.eye(n)[1] if axis2 is None else axis2, n, "circle")
        self.length = 2.0 * math.pi * self.radius

    def point(self, s):
        a = self.radius
        c, sn = math.cos(s / a), math.sin(s / a)
        radial = c * self.e1 + sn * self.e2
        return PathPoint(s, self.center + a * radial, -sn * self.e1 + c * self.e2, -radial / a)

    def closest(self, R, s_guess=None):
        d = R - self.center
        angle = math.atan2(float(d @ self.e2), float(d @ self.e1)) % (2.0 * math.pi)
        s = angle * self.radius
        return s, float(np.linalg.norm(self.point(s).R - R))


class Helix(Path):
    """A circular helix: R_p(sigma) = c + a (cos sigma e1 + sin sigma e2) + b sigma e3,
    with arc length s = sqrt(a^2 + b^2) sigma.

    Parameters
    ----------
    center : array_like, shape (n,), n >= 3
        The point at sigma = 0 minus a e1.
    radius : float
        a > 0.
    rise_per_radian : float
        b (task units per radian of sigma); the pitch per turn is 2 pi b.
    """

    closest_needs_guess = True

    def __init__(self, center, radius, rise_per_radian, axis1=None, axis2=None, axis3=None):
        self.center = as_finite_vector(center, "helix centre")
        n = self.dimension = self.center.shape[0]
        if n < 3:
            raise PathDefinitionError(f"a helix needs a task space of dimension >= 3, got {n}")
        if not (math.isfinite(radius) and radius > 0.0):
            raise PathDefinitionError(f"helix radius must be positive and finite, got {radius}")
        if not math.isfinite(rise_per_radian):
            raise PathDefinitionError("helix rise per radian must be finite")
        eye = np.eye(n)
        self.e1, self.e2 = _orthonormal_pair(eye[0] if axis1 is None else axis1,
                                             eye[1] if axis2 is None else axis2, n, "helix")
        e3 = as_finite_vector(eye[2] if axis3 is None else axis3, "helix third axis", n)
        e3 = e3 - self.e1 * (self.e1 @ e3) - self.e2 * (self.e2 @ e3)
        if np.linalg.norm(e3) < 1e-12:
            raise PathDefinitionError("helix: the third axis must not lie in the plane of the first two")
        self.e3 = e3 / np.linalg.norm(e3)
        self.radius = float(radius)
        self.rise = float(rise_per_radian)
        self.speed = math.hypot(self.radius, self.rise)  # ds/dsigma

    def point(self, s):
        sigma = s / self.speed
        a, b, L = self.radius, self.rise, self.speed
        c, sn = math.cos(sigma), math.sin(sigma)
        radial = c * self.e1 + sn * self.e2
        R = self.center + a * radial + b * sigma * self.e3
        T = (a * (-sn * self.e1 + c * self.e2) + b * self.e3) / L
        kN = -a * radial / (L * L)
        return PathPoint(s, R, T, kN)

    def closest(self, R, s_guess=None):
        if s_guess is None:
            # Start from the turn whose height matches R along the axis.
            d = R - self.center
            angle = math.atan2(float(d @ self.e2), float(d @ self.e1))
            if self.rise != 0.0:
                turns = round((float(d @ self.e3) / self.rise - angle) / (2.0 * math.pi))
                angle += 2.0 * math.pi * turns
            candidates = [angle + 2.0 * math.pi * k for k in (-1, 0, 1)]
            best = min((self._refine_closest(R, c * self.speed) for c in candidates),
                       key=lambda sd: sd[1])
            return best
        return self._refine_closest(R, s_guess)


class Spline(Path):
    """A C2 cubic spline through waypoints, re-parameterised by true arc length.

    The spline X(u) interpolates the waypoints at their cumulative chord lengths u
    (natural end conditions for an open path, periodic for a closed one). Its arc
    length s(u) is integrated by Gauss-Legendre quadrature, and u(s) is tabulated
    finely and interpolated by quintic Hermite polynomials with the exact derivatives
    du/ds = 1/|X'| and d^2u/ds^2 = -(X' . X'')/|X'|^4, so R_p(s_p) = X(u(s_p)) has
    unit speed to about 1e-10. T_p and kappa_p N_p are those of the geometric curve at u, eqs. (1)-(3).

    An open path is continued beyond its ends by straight lines along its end tangents.

    Parameters
    ----------
    waypoints : array_like, shape (m, n)
        At least 3 distinct consecutive points (4 for a closed path: the three
        needed plus the return). A closed path whose last waypoint repeats the first
        drops the repetition.
    closed : bool
    """

    SAMPLES_PER_SEGMENT = 64

    def __init__(self, waypoints, closed=False):
        P = np.asarray(waypoints, dtype=float)
        if P.ndim != 2 or P.shape[1] < 2:
            raise PathDefinitionError(
                f"spline waypoints must be an (m, n) array with n >= 2, got shape {P.shape}")
        if not np.all(np.isfinite(P)):
            raise PathDefinitionError("spline waypoints must be finite")
        if closed and P.shape[0] > 1 and np.allclose(P[0], P[-1], rtol=0, atol=1e-12):
            P = P[:-1]
        needed = 3
        if P.shape[0] < needed:
            raise PathDefinitionError(
                f"a {'closed' if closed else 'open'} spline needs at least {needed} distinct "
                f"waypoints, got {P.shape[0]}")
        loop = np.vstack([P, P[:1]]) if closed else P
        chords = np.linalg.norm(np.diff(loop, axis=0), axis=1)
        repeated = np.flatnonzero(chords < 1e-12 * max(1.0, float(np.max(np.abs(P)))))
        if repeated.size:
            i = int(repeated[0])
            raise PathDefinitionError(
                f"spline waypoints {i + 1} and {(i + 1) % P.shape[0] + 1} coincide at "
                f"{P[i].tolist()}; expected distinct consecutive waypoints")
        self.waypoints = P
        self.closed = bool(closed)
        self.dimension = P.shape[1]
        self.knots = np.concatenate([[0.0], np.cumsum(chords)])
        self._points = loop
        self._second = self._second_derivatives(loop, np.diff(self.knots), closed)
        self._tabulate()

    @staticmethod
    def _second_derivatives(Y, h, closed):
        m = len(h)  # segments
        if closed:
            # Unknowns M_0..M_{m-1} (M_m = M_0), periodic conditions at every knot.
            A = np.zeros((m, m))
            rhs = np.zeros((m, Y.shape[1]))
            for i in range(m):
                hp, hn = h[i - 1], h[i]
                A[i, (i - 1) % m] += hp / 6.0
                A[i, i] += (hp + hn) / 3.0
                A[i, (i + 1) % m] += hn / 6.0
                Y_prev = Y[i - 1] if i > 0 else Y[m - 1]
                rhs[i] = (Y[i + 1] - Y[i]) / hn - (Y[i] - Y_prev) / hp
            M = np.linalg.solve(A, rhs)
            return np.vstack([M, M[:1]])
        A = np.zeros((m + 1, m + 1))
        rhs = np.zeros((m + 1, Y.shape[1]))
        A[0, 0] = A[m, m] = 1.0  # natural ends
        for i in range(1, m):
            A[i, i - 1] = h[i - 1] / 6.0
            A[i, i] = (h[i - 1] + h[i]) / 3.0
            A[i, i + 1] = h[i] / 6.0
            rhs[i] = (Y[i + 1] - Y[i]) / h[i] - (Y[i] - Y[i - 1]) / h[i - 1]
        return np.linalg.solve(A, rhs)

    def _local(self, u):
        """X, X', X'' at spline parameter u (inside the knot range)."""
        k = min(max(bisect.bisect_right(self.knots, u) - 1, 0), len(self.knots) - 2)
        u0, u1 = self.knots[k], self.knots[k + 1]
        h = u1 - u0
        a, b = (u1 - u) / h, (u - u0) / h
        Y0, Y1 = self._points[k], self._points[k + 1]
        M0, M1 = self._second[k], self._second[k + 1]
        X = a * Y0 + b * Y1 + ((a**3 - a) * M0 + (b**3 - b) * M1) * (h * h / 6.0)
        dX = (Y1 - Y0) / h + ((1.0 - 3.0 * a * a) * M0 + (3.0 * b * b - 1.0) * M1) * (h / 6.0)
        d2X = a * M0 + b * M1
        return X, dX, d2X

    def _speed(self, u):
        return float(np.linalg.norm(self._local(u)[1]))

    def _tabulate(self):
        nodes, weights = np.polynomial.legendre.leggauss(8)
        u_table = [0.0]
        s_table = [0.0]
        for k in range(len(self.knots) - 1):
            edges = np.linspace(self.knots[k], self.knots[k + 1], self.SAMPLES_PER_SEGMENT + 1)
            for u0, u1 in zip(edges[:-1], edges[1:]):
                mid, half = 0.5 * (u0 + u1), 0.5 * (u1 - u0)
                ds = half * sum(w * self._speed(mid + half * x) for x, w in zip(nodes, weights))
                u_table.append(u1)
                s_table.append(s_table[-1] + ds)
        self._u = np.array(u_table)
        self._s = np.array(s_table)
        first, second = [], []
        for u in self._u:
            _, dX, d2X = self._local(u)
            speed2 = float(dX @ dX)
            first.append(1.0 / math.sqrt(speed2))
            second.append(-float(dX @ d2X) / (speed2 * speed2))
        self._du_ds = first
        self._d2u_ds2 = second
        self._s_list = self._s.tolist()
        self._u_list = self._u.tolist()
        self.length = float(self._s[-1])
        self._start = self._local(0.0)
        self._end = self._local(self.knots[-1])

    def parameter_at(self, s):
        """The spline parameter u at arc length s (0 <= s <= length)."""
        j = min(max(bisect.bisect_right(self._s_list, s) - 1, 0), len(self._s_list) - 2)
        s0, s1 = self._s_list[j], self._s_list[j + 1]
        h = s1 - s0
        t = (s - s0) / h
        t2 = t * t
        t3 = t2 * t
        t4 = t3 * t
        t5 = t4 * t
        hh = h * h
        return ((1 - 10 * t3 + 15 * t4 - 6 * t5) * self._u_list[j]
                + (t - 6 * t3 + 8 * t4 - 3 * t5) * h * self._du_ds[j]
                + 0.5 * (t2 - 3 * t3 + 3 * t4 - t5) * hh * self._d2u_ds2[j]
                + (10 * t3 - 15 * t4 + 6 * t5) * self._u_list[j + 1]
                + (-4 * t3 + 7 * t4 - 3 * t5) * h * self._du_ds[j + 1]
                + 0.5 * (t3 - 2 * t4 + t5) * hh * self._d2u_ds2[j + 1])

    def point(self, s):
        if self.closed:
            s = s % self.length
        elif s < 0.0 or s > self.length:
            X, dX, _ = self._start if s < 0.0 else self._end
            T = dX / np.linalg.norm(dX)
            offset = s if s < 0.0 else s - self.length
            return PathPoint(s, X + offset * T, T, np.zeros(self.dimension))
        X, dX, d2X = self._local(self.parameter_at(s))
        T, kN = tangent_and_curvature(dX, d2X)
        return PathPoint(s, X, T, kN)

    def closest(self, R, s_guess=None):
        if s_guess is None:
            samples = self._s[::8]
            points = np.array([self.point(s).R for s in samples])
            s_guess = float(samples[int(np.argmin(np.linalg.norm(points - R, axis=1)))])
        s, distance = self._refine_closest(R, s_guess)
        if self.closed:
            s %= self.length
        return s, distance


def make_path(spec, dimension=None):
    """Build a path from a dictionary.

    ``{"type": "line", "point": [...], "direction": [...]}``,
    ``{"type": "circle", "center": [...], "radius": a}``,
    ``{"type": "helix", "center": [...], "radius": a, "rise_per_radian": b}``,
    ``{"type": "spline", "waypoints": [[...], ...], "closed": bool}``.
    Optional ``axis1``, ``axis2`` (circle, helix) and ``axis3`` (helix).

    Raises
    ------
    PathDefinitionError
        On an unknown type, missing keys, or a dimension other than ``dimension``.
    """
    spec = dict(spec)
    kind = spec.pop("type", None)
    builders = {
        "line": (StraightLine, ("point", "direction"), ()),
        "circle": (Circle, ("center", "radius"), ("axis1", "axis2")),
        "helix": (Helix, ("center", "radius", "rise_per_radian"), ("axis1", "axis2", "axis3")),
        "spline": (Spline, ("waypoints",), ("closed",)),
    }
    if kind not in builders:
        raise PathDefinitionError(f"unknown path type {kind!r}; expected one of {sorted(builders)}")
    cls, required, optional = builders[kind]
    missing = [k for k in required if k not in spec]
    extra = sorted(set(spec) - set(required) - set(optional))
    if missing or extra:
        raise PathDefinitionError(
            f"{kind} path: missing {missing} / unexpected {extra}; expected keys "
            f"{list(required)} and optionally {list(optional)}")
    path = cls(**spec)
    if dimension is not None and path.dimension != dimension:
        raise PathDefinitionError(
            f"{kind} path is {path.dimension}-dimensional; the cobot's task space has "
            f"dimension {dimension}")
    return path
