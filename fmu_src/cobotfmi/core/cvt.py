"""CVT models in steering space (paper section II-D).

A CVT (or a steered wheel) is described by its tangent map t(phi), the direction
in its coupling space that the steering angle phi allows; its angle beta(phi)
(eqs. 19, 24), the rate d beta / d phi and the steering rate (eqs. 22, 26,
corrected) all follow from that map. Design notes: ``docs/core.md``.
"""

import math

import numpy as np

from .errors import CobotValueError
from .geometry import cross2

TWO_PI = 2.0 * math.pi


def wrap_angle(angle):
    """Wrap an angle (rad) to the interval [-pi, pi)."""
    return (angle + math.pi) % TWO_PI - math.pi


class TangentMapCVT:
    """A CVT defined only by its tangent map t(phi), eq. (25) style.

    Parameters
    ----------
    tangent : callable
        ``tangent(phi) -> (t1, t2)``: the allowed direction in the coupling space for
        steering angle ``phi`` (rad). Need not be normalised; it is normalised here.
        It must be 2 pi periodic and turn once, monotonically, as phi goes round.
    tangent_derivative : callable
        ``tangent_derivative(phi) -> (dt1/dphi, dt2/dphi)`` of the same (unnormalised) map.
    name : str
        A name for messages and FMU variable descriptions.
    coupling_unit : str
        The unit of the coupling-space coordinates ("m" for a wheel, "rad" for a
        rotational CVT).
    """

    def __init__(self, tangent, tangent_derivative, name="cvt", coupling_unit="rad"):
        self._tangent = tangent
        self._tangent_derivative = tangent_derivative
        self.name = name
        self.coupling_unit = coupling_unit

    def __repr__(self):
        return f"{type(self).__name__}(name={self.name!r})"

    def unit_tangent(self, phi):
        """Unit allowed direction t(phi) in the coupling space, as two floats."""
        t1, t2 = self._tangent(phi)
        length = math.hypot(t1, t2)
        return (t1 / length, t2 / length)

    def tangent(self, phi):
        """Unit allowed direction t(phi) in the coupling space, shape (2,)."""
        return np.array(self.unit_tangent(phi))

    def beta(self, phi):
        """Angle beta (rad) of t(phi) from the first coupling axis, eqs. (19), (24)."""
        t = self._tangent(phi)
        return math.atan2(t[1], t[0])

    def beta_rate(self, phi):
        """d beta / d phi (dimensionless), derived from the tangent map.

        For X(phi) = t(phi) unnormalised, beta = atan2(X2, X1) and
        d beta / d phi = (X x dX/dphi) / |X|^2.
        """
        X = self._tangent(phi)
        dX = self._tangent_derivative(phi)
        return cross2(X, dX) / (X[0] * X[0] + X[1] * X[1])

    def steering_rate(self, phi, u, kappa):
        """Steering rate phi_dot (rad/s) for coupling speed u and curvature kappa.

        Eqs. (22) and (26), corrected: phi_dot = u kappa / (d beta / d phi), with
        d beta / d phi from this CVT's own tangent map (so that the sign error of the
        printed eq. 26 cannot recur; reading notes, item 1).

        Parameters
        ----------
        phi : float
            Steering angle (rad).
        u : float
            Signed coupling-space speed (coupling unit/s), positive along +t(phi).
        kappa : float
            Signed curvature d beta / d s_i (rad per coupling unit) of the coupling
            curve traversed along +t(phi).
        """
        return u * kappa / self.beta_rate(phi)

    def steering_angle(self, direction, near=None):
        """A steering angle phi (rad) with t(phi) parallel to +direction.

        Parameters
        ----------
        direction : array_like, shape (2,)
            A non-zero direction in the coupling space.
        near : float, optional
            Of the angles phi + 2 pi k that qualify, return the one closest to ``near``.
        """
        d = np.asarray(direction, dtype=float)
        if d.shape != (2,) or not np.all(np.isfinite(d)) or not (d @ d > 0.0):
            raise CobotValueError(
                f"{self.name}: direction must be a finite non-zero 2-vector, got {d.tolist()}")
        phi = self._solve_angle(math.atan2(d[1], d[0]))
        if near is not None:
            phi = near + wrap_angle(phi - near)
        return phi

    def _solve_angle(self, beta_target):
        # Generic inverse of beta(phi): coarse search over one turn, then Newton.
        grid = np.linspace(-math.pi, math.pi, 361)
        errors = [abs(wrap_angle(self.beta(g) - beta_target)) for g in grid]
        phi = float(grid[int(np.argmin(errors))])
        for _ in range(50):
            step = wrap_angle(self.beta(phi) - beta_target) / self.beta_rate(phi)
            phi -= step
            if abs(step) < 1e-15:
                break
        return phi


class Wheel(TangentMapCVT):
    """A steered wheel rolling on a plane, eqs. (19)-(22).

    The coupling space is spanned by the contact point's fixed-frame coordinates
    (x_i, y_i) in m, and the steering angle phi_i is the wheel heading in the fixed
    frame (eq. 20: tan phi_i = y_i_dot / x_i_dot), so t(phi) = (cos phi, sin phi),
    beta = phi (eq. 21) and phi_dot = u kappa (eq. 22).
    """

    def __init__(self, name="wheel"):
        super().__init__(self._map, self._map_derivative, name=name, coupling_unit="m")

    @staticmethod
    def _map(phi):
        return (math.cos(phi), math.sin(phi))

    @staticmethod
    def _map_derivative(phi):
        return (-math.sin(phi), math.cos(phi))

    def beta_rate(self, phi):
        return 1.0

    def _solve_angle(self, beta_target):
        return beta_target


SQRT2 = math.sqrt(2.0)


class TetrahedralCVT(TangentMapCVT):
    """The tetrahedral (spherical) CVT, eqs. (23)-(26).

    The coupling space is spanned by the drive-roller angles (theta_1, theta_2) in
    rad. Its tangent map is eq. (25):

        t(phi) = [sin phi - sqrt2 cos phi, sin phi + sqrt2 cos phi] / sqrt(2 + 2 cos^2 phi),

    so t(phi + pi) = -t(phi) and beta decreases monotonically by 2 pi per turn:
    d beta / d phi = -sqrt2 / (1 + cos^2 phi). The printed eq. (26) has the
    reciprocal with the opposite sign; this class uses the derived one (reading
    notes, item 1). The transmission ratio omega_2/omega_1 = tan beta is the inverse
    of the printed eq. (23) (reading notes, item 2); only the tangent map matters.
    """

    def __init__(self, name="tetrahedral CVT"):
        super().__init__(self._map, self._map_derivative, name=name, coupling_unit="rad")

    @staticmethod
    def _map(phi):
        s, c = math.sin(phi), math.cos(phi)
        return (s - SQRT2 * c, s + SQRT2 * c)

    @staticmethod
    def _map_derivative(phi):
        s, c = math.sin(phi), math.cos(phi)
        return (c + SQRT2 * s, c - SQRT2 * s)

    def beta_rate(self, phi):
        c = math.cos(phi)
        return -SQRT2 / (1.0 + c * c)

    def _solve_angle(self, beta_target):
        # t1 + t2 ~ 2 sin(phi), t2 - t1 ~ 2 sqrt2 cos(phi).
        t1, t2 = math.cos(beta_target), math.sin(beta_target)
        return math.atan2(t1 + t2, (t2 - t1) / SQRT2)
