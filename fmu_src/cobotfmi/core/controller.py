"""The path-following law of section III (eqs. 34-40), in task space.

:class:`PathFollowingLaw` turns the configuration R, the allowed direction T and
the law's state (s_p, s_p') into the feedback-linearising command (kappa N, s_p'')
with an outer loop y'' = nu placed by two poles per unit path length
(:func:`gains_from_poles`). The derivation, with the closed form of M^-1 and the
bound on |T . T_p| near the singularity, is in ``docs/core.md``.

Two outer loops (:data:`OUTER_LOOPS`): the paper's nu = -k_p dR - k_d dR', and the
loop with integral action nu = -k_i z - k_p dR - k_d dR' on the extra state z with
z' = dR (prime: d/ds, s the travelled path length), placed by three poles
(:func:`integral_gains_from_poles`); derivation, defaults and anti-windup in
``docs/integral.md``.
"""

import cmath
import math

import numpy as np

from .errors import ControllerDesignError


#: Relative tolerance below which two poles count as one repeated (or conjugate) pole.
REPEATED_POLE_TOLERANCE = 1e-9

#: The outer loops a controller can run: the paper's (eq. 40 with nu = -k_p dR - k_d dR')
#: and the one with integral action on z' = dR (``docs/integral.md``).
OUTER_LOOPS = ("paper", "integral")

#: Default poles of each outer loop per unit path length (1/m): the paper's double pole
#: at -2, and a triple pole at -2 for the integral loop (``docs/integral.md``).
DEFAULT_POLES = {"paper": (-2.0, -2.0), "integral": (-2.0, -2.0, -2.0)}


def check_outer_loop(outer_loop):
    """Return ``outer_loop`` if it names an outer loop of :data:`OUTER_LOOPS`.

    Raises
    ------
    ControllerDesignError
        Naming the value and the choices.
    """
    if not isinstance(outer_loop, str) or outer_loop not in OUTER_LOOPS:
        raise ControllerDesignError(
            f"outer_loop = {outer_loop!r}; expected one of {list(OUTER_LOOPS)}")
    return outer_loop


def _stable_poles(poles, words, count, wrong_count):
    """``poles`` as ``count`` finite complex numbers in the open left half-plane (1/m).

    ``words`` spells the count in the messages; ``wrong_count(n)`` is the message for n
    poles. Raises :class:`ControllerDesignError` naming what was wrong.
    """
    if isinstance(poles, (str, bytes)):
        raise ControllerDesignError(f"poles must be {words} numbers (1/m), got {poles!r}")
    try:
        p = [complex(x) for x in poles]
    except (TypeError, ValueError):
        raise ControllerDesignError(f"poles must be {words} numbers (1/m), got {poles!r}") from None
    if len(p) != count:
        raise ControllerDesignError(wrong_count(len(p)))
    if not all(cmath.isfinite(x) for x in p):
        raise ControllerDesignError(f"poles must be finite, got {poles!r}")
    unstable = [x for x in p if not x.real < 0.0]
    if unstable:
        raise ControllerDesignError(
            f"poles must lie in the open left half-plane (real part < 0, in 1/m) for the "
            f"error to decay along the path; got {format_poles(unstable)}")
    return p


def check_pole_pair(poles):
    """Validate one pole pair per axis and return it in a canonical form.

    Parameters
    ----------
    poles : sequence of two numbers
        Closed-loop poles per unit path length (1/m).

    Returns
    -------
    tuple of two complex
        Real poles with zero imaginary part in decreasing order (slowest first); a
        complex pair as exact conjugates, positive imaginary part first.

    Raises
    ------
    ControllerDesignError
        If there are not exactly two finite poles in the open left half-plane, or
        complex poles are not a conjugate pair.
    """
    p = _stable_poles(poles, "two", 2, lambda count: (
        f"each axis of y'' = nu is second order and needs exactly 2 poles, got {count}: "
        f"{poles!r} (the same pair is placed on every axis)"))
    scale = max(1.0, abs(p[0]), abs(p[1]))
    if p[0].imag != 0.0 or p[1].imag != 0.0:
        if abs(p[0] - p[1].conjugate()) > REPEATED_POLE_TOLERANCE * scale or p[0].imag == 0.0:
            raise ControllerDesignError(
                f"complex poles must come as a conjugate pair sigma +/- i omega, got "
                f"{format_poles(p)}")
        upper = complex(0.5 * (p[0].real + p[1].real), abs(0.5 * (p[0].imag - p[1].imag)))
        return upper, upper.conjugate()
    a, b = sorted((p[0].real, p[1].real), reverse=True)
    return complex(a), complex(b)


def format_poles(poles):
    """Poles as text for messages, e.g. "[-2, -1+0.5j]" (1/m)."""
    return "[" + ", ".join(format_pole(p) for p in poles) + "]"


def format_pole(p):
    """One pole as text for messages: "-2" or "-1+0.5j"."""
    p = complex(p)
    if p.imag == 0.0:
        return f"{p.real:.6g}"
    return f"{p.real:.6g}{p.imag:+.6g}j"


def gains_from_poles(poles):
    """Outer-loop gains (k_p, k_d) of nu = -k_p dR - k_d dR' for one pole pair.

    Each axis of y'' = nu then has the characteristic polynomial
    lambda^2 + k_d lambda + k_p = (lambda - p1)(lambda - p2). This closed form runs
    inside the controller FMUs; :func:`cobotfmi.design.design_outer_loop` places the
    same poles with python-control and the tests hold the two to 1e-12.

    Parameters
    ----------
    poles : sequence of two numbers
        Closed-loop poles per unit path length (1/m): two real numbers, or a complex
        conjugate pair, all with negative real part (see :func:`check_pole_pair`).

    Returns
    -------
    k_p : float
        Position gain (1/m^2).
    k_d : float
        Velocity gain (1/m).

    Raises
    ------
    ControllerDesignError
        If the poles are not two, not finite, not a conjugate pair, or not in the open
        left half-plane.

    Examples
    --------
    >>> gains_from_poles([-2, -2])
    (4.0, 4.0)
    """
    p1, p2 = check_pole_pair(poles)
    return float((p1 * p2).real), float(-(p1 + p2).real)


def check_pole_triple(poles):
    """Validate the three poles of the integral outer loop and return them canonically.

    Parameters
    ----------
    poles : sequence of three numbers
        Closed-loop poles per unit path length (1/m).

    Returns
    -------
    tuple of three complex
        Three real poles in decreasing order (slowest first), or a complex conjugate
        pair (positive imaginary part first, exact conjugates) followed by the real pole.

    Raises
    ------
    ControllerDesignError
        If there are not exactly three finite poles in the open left half-plane, or the
        complex ones are not one conjugate pair.
    """
    p = _stable_poles(poles, "three", 3, lambda count: (
        f"each axis of the integral outer loop (z' = dR, y'' = nu) is third order and needs "
        f"exactly 3 poles, got {count}: {poles!r} (the same poles are placed on every axis)"))
    real = [x for x in p if x.imag == 0.0]
    pair = [x for x in p if x.imag != 0.0]
    if len(pair) == 0:
        a, b, c = sorted((x.real for x in real), reverse=True)
        return complex(a), complex(b), complex(c)
    if len(pair) != 2:
        raise ControllerDesignError(
            f"complex poles must come as a conjugate pair sigma +/- i omega, got {format_poles(p)}")
    upper, lower = check_pole_pair(pair)
    return upper, lower, real[0]


def integral_gains_from_poles(poles):
    """Gains (k_i, k_p, k_d) of the integral outer loop nu = -k_i z - k_p dR - k_d dR'.

    With z' = dR each axis has the characteristic polynomial
    lambda^3 + k_d lambda^2 + k_p lambda + k_i = (lambda - p1)(lambda - p2)(lambda - p3)
    (``docs/integral.md``; the issue's k0, k1, k2 are k_i, k_p, k_d). This closed form
    runs inside the controller FMUs; :func:`cobotfmi.design.design_integral_loop` places
    the same poles with python-control.

    Parameters
    ----------
    poles : sequence of three numbers
        Closed-loop poles per unit path length (1/m), see :func:`check_pole_triple`.

    Returns
    -------
    k_i : float
        Integral gain (1/m^3).
    k_p : float
        Position gain (1/m^2).
    k_d : float
        Velocity gain (1/m).

    Raises
    ------
    ControllerDesignError
        If the poles are not three, not finite, not in the open left half-plane, or the
        complex ones not a conjugate pair.

    Examples
    --------
    >>> integral_gains_from_poles([-2, -2, -2])
    (8.0, 12.0, 6.0)
    """
    p1, p2, p3 = check_pole_triple(poles)
    pair = p1 * p2
    return (float(-(pair * p3).real), float((pair + (p1 + p2) * p3).real),
            float(-(p1 + p2 + p3).real))


class ControlCommand:
    """What the controller computes at one instant.

    Attributes
    ----------
    kN : ndarray, shape (n,)
        Commanded curvature vector kappa N (1/m), perpendicular to T, eq. (37).
    s_p_ddot : float
        s_p'' = d^2 s_p / d s^2 (1/m), eq. (36).
    R_p, T_p, kN_p : ndarray
        The reference point, tangent and curvature vector at s_p.
    dR, dR_prime : ndarray
        Configuration error and its path derivative, eq. (34).
    singularity_margin : float
        c = T . T_p (det M = -T . T_p; the law is singular at 0).
    limited : bool
        True when |T . T_p| was below the threshold and the command was bounded.
    """

    __slots__ = ("kN", "s_p_ddot", "R_p", "T_p", "kN_p", "dR", "dR_prime", "singularity_margin",
                 "limited")

    def __init__(self, kN, s_p_ddot, R_p, T_p, kN_p, dR, dR_prime, singularity_margin, limited):
        self.kN = kN
        self.s_p_ddot = s_p_ddot
        self.R_p = R_p
        self.T_p = T_p
        self.kN_p = kN_p
        self.dR = dR
        self.dR_prime = dR_prime
        self.singularity_margin = singularity_margin
        self.limited = limited


def linearizing_input(T, T_p, kN_p, s_p_prime, nu, singularity_threshold=0.05):
    """Feedback-linearising inputs (kappa N, s_p''), eqs. (36)-(39).

    With c = T . T_p and w = nu + (s_p')^2 kappa_p N_p, M^-1 in closed form gives
    s_p'' = -(T . w) / c and kappa N = (I - T T^T)(w + s_p'' T_p); |c| is bounded
    from below by ``singularity_threshold``.

    Returns
    -------
    kN : ndarray
    s_p_ddot : float
    singularity_margin : float
        c = T . T_p.
    limited : bool
        True when |c| < ``singularity_threshold`` and the bound was used.
    """
    c = float(T @ T_p)
    limited = abs(c) < singularity_threshold
    c_used = math.copysign(singularity_threshold, c) if limited else c
    w = nu + (s_p_prime * s_p_prime) * kN_p  # w = nu - b
    s_p_ddot = -float(T @ w) / c_used
    v = w + s_p_ddot * T_p
    kN = v - T * float(T @ v)
    return kN, s_p_ddot, c, limited


class PathFollowingLaw:
    """The path-following law of section III for a given path and outer loop.

    Parameters
    ----------
    path : cobotfmi.core.paths.Path
    poles : sequence of two (paper) or three (integral) numbers, optional
        Closed-loop poles per unit path length (default :data:`DEFAULT_POLES`).
    gains : (k_p, k_d) or (k_i, k_p, k_d), optional
        Instead of poles: the outer-loop gains directly.
    singularity_threshold : float
        Smallest |T . T_p| used in M^-1 (default 0.05).
    outer_loop : {"paper", "integral"}
        The paper's nu = -k_p dR - k_d dR', or nu = -k_i z - k_p dR - k_d dR' with the
        integral state z' = dR (``docs/integral.md``).
    """

    def __init__(self, path, poles=None, gains=None, singularity_threshold=0.05,
                 outer_loop="paper"):
        self.path = path
        self.outer_loop = check_outer_loop(outer_loop)
        if poles is None:
            poles = DEFAULT_POLES[outer_loop]
        #: integral gain k_i (1/m^3); 0 for the paper's loop
        self.k_i = 0.0
        if outer_loop == "paper":
            self.k_p, self.k_d = gains_from_poles(poles) if gains is None else map(float, gains)
            if not (self.k_p > 0.0 and self.k_d > 0.0):
                raise ControllerDesignError(
                    f"outer-loop gains must both be positive for a stable loop, got "
                    f"k_p = {self.k_p}, k_d = {self.k_d}")
        else:
            self.k_i, self.k_p, self.k_d = (integral_gains_from_poles(poles) if gains is None
                                            else map(float, gains))
            if not (self.k_i > 0.0 and self.k_p > 0.0 and self.k_d > 0.0
                    and self.k_d * self.k_p > self.k_i):
                raise ControllerDesignError(
                    f"integral outer-loop gains must be positive with k_d k_p > k_i (Hurwitz) "
                    f"for a stable loop, got k_i = {self.k_i}, k_p = {self.k_p}, k_d = {self.k_d}")
        if not (0.0 < singularity_threshold < 1.0):
            raise ControllerDesignError(
                f"singularity_threshold must lie in (0, 1), got {singularity_threshold}")
        self.singularity_threshold = float(singularity_threshold)

    @property
    def integral(self):
        """True for the outer loop with integral action."""
        return self.outer_loop == "integral"

    def command(self, R, T, s_p, s_p_prime, z=None):
        """The command for configuration R, direction of motion T, reference path
        length s_p and s_p' = ds_p/ds along the travelled path length, eqs. (34)-(40);
        with the integral loop also its state z (task units x length unit; None: 0)."""
        ref = self.path.point(s_p)
        dR = R - ref.R
        dR_prime = T - ref.T * s_p_prime
        if self.outer_loop == "paper" or z is None:
            nu = -self.k_p * dR - self.k_d * dR_prime
        else:
            nu = -self.k_i * z - self.k_p * dR - self.k_d * dR_prime
        kN, s_p_ddot, singularity_margin, limited = linearizing_input(
            T, ref.T, ref.kN, s_p_prime, nu, self.singularity_threshold)
        return ControlCommand(kN, s_p_ddot, ref.R, ref.T, ref.kN, dR, dR_prime,
                              singularity_margin, limited)

    def initial_state(self, R, T, s_p=None, progress_ratio=None):
        """Default s_p(0) (the closest point of the path to R) and
        ds_p/ds_T (0) = T . T_p."""
        if s_p is None:
            s_p, _ = self.path.closest(np.asarray(R, dtype=float))
        if progress_ratio is None:
            progress_ratio = float(np.asarray(T, dtype=float) @ self.path.point(s_p).T)
        return float(s_p), float(progress_ratio)
