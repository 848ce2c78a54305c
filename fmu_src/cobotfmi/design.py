"""Outer-loop design with python-control, continuous and sampled in path length.

Places the poles of the linearised error chain y'' = nu (eq. 40; derivatives d/ds,
s the travelled path length) with python-control (:func:`design_outer_loop`), and
predicts what a zero-order hold of the controller's output over Delta s = s_dot h does
to that loop and to the CVT agreement loop of redundant cobots
(:func:`predict_sampled_data`). Design notes: ``docs/analysis.md``.

Units: poles and decay rates per unit path length (1/m), k_p in 1/m^2, k_d in 1/m,
Delta s in m. Host only: no FMU imports python-control.
"""

import math
import warnings
from dataclasses import dataclass

import control
import numpy as np
from scipy.optimize import brentq

from .core.controller import (REPEATED_POLE_TOLERANCE, check_pole_pair, check_pole_triple,
                              format_pole, format_poles)
from .core.errors import ControllerDesignError

#: Relative tolerance to which the placed closed-loop poles must equal the desired
#: ones. A double pole per axis makes A - B K defective (a Jordan block), whose
#: eigenvalues a numerical eigensolver returns only to about sqrt(machine epsilon)
#: (1.5e-8); 1e-6 leaves margin for that and is still far below any physical effect.
POLE_TOLERANCE = 1e-6

#: Default threshold for "the sampled poles have moved": 10 % of |p|.
SHIFT_THRESHOLD = 0.1


# -- the plant ------------------------------------------------------------------------


def double_integrator_chain(n=2):
    """The linearised error system y'' = nu of eq. (40) as a python-control model.

    Parameters
    ----------
    n : int
        Task-space dimension (number of axes).

    Returns
    -------
    control.StateSpace
        States ``dR[k]`` (m) then ``dR'[k]`` (1), inputs ``nu[k]`` (1/m), outputs
        the full state. The independent variable is the path length s (m), not time.
    """
    n = _check_dimension(n)
    zero, eye = np.zeros((n, n)), np.eye(n)
    A = np.block([[zero, eye], [zero, zero]])
    B = np.vstack([zero, eye])
    states = [f"dR[{k}]" for k in range(1, n + 1)] + [f"dR'[{k}]" for k in range(1, n + 1)]
    return control.ss(A, B, np.eye(2 * n), np.zeros((2 * n, n)), states=states,
                      inputs=[f"nu[{k}]" for k in range(1, n + 1)], outputs=states,
                      name=f"double_integrator_{n}")


# -- pole checks ----------------------------------------------------------------------


def _check_dimension(n):
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ControllerDesignError(
            f"the task-space dimension n must be a positive integer, got {n!r}")
    return int(n)


def poles_from_damping(damping, natural_rate):
    """The pole pair of lambda^2 + 2 zeta omega lambda + omega^2.

    Parameters
    ----------
    damping : float
        Damping ratio zeta (1), > 0: below 1 a complex pair, 1 a double pole, above
        1 two real poles.
    natural_rate : float
        Natural rate omega per unit path length (1/m), > 0.

    Returns
    -------
    tuple of two complex
        In the canonical form of :func:`check_pole_pair`.
    """
    try:
        zeta, omega = float(damping), float(natural_rate)
    except (TypeError, ValueError):
        raise ControllerDesignError(
            f"damping and natural_rate must be numbers, got {damping!r} and {natural_rate!r}"
        ) from None
    if not (math.isfinite(zeta) and zeta > 0.0):
        raise ControllerDesignError(
            f"damping ratio must be finite and > 0 for a stable loop, got {damping!r}")
    if not (math.isfinite(omega) and omega > 0.0):
        raise ControllerDesignError(
            f"natural_rate must be finite and > 0 (1/m), got {natural_rate!r}")
    if zeta < 1.0:
        root = omega * math.sqrt(1.0 - zeta * zeta)
        return check_pole_pair([complex(-zeta * omega, root), complex(-zeta * omega, -root)])
    root = omega * math.sqrt(zeta * zeta - 1.0)
    return check_pole_pair([-zeta * omega + root, -zeta * omega - root])


def _is_repeated(poles):
    a, b = poles
    return abs(a - b) <= REPEATED_POLE_TOLERANCE * max(1.0, abs(a))


def match_poles(actual, desired):
    """Pair every desired pole with a distinct actual pole, nearest first.

    Parameters
    ----------
    actual, desired : sequence of complex
        Equally many poles (1/m).

    Returns
    -------
    ndarray of complex
        ``actual`` reordered so that element i belongs to ``desired[i]``.
    """
    actual = [complex(x) for x in actual]
    return np.array([actual[j] for j in _match_indices(actual, desired)], dtype=complex)


def _match_indices(actual, desired):
    """Index into ``actual`` for every desired pole (greedy, nearest pair first)."""
    actual = [complex(x) for x in actual]
    desired = [complex(x) for x in desired]
    if len(actual) != len(desired):
        raise ControllerDesignError(
            f"cannot match {len(actual)} poles with {len(desired)} desired ones")
    pairs = sorted((abs(a - d), i, j) for j, a in enumerate(actual) for i, d in enumerate(desired))
    chosen = [None] * len(desired)
    used = set()
    for _, i, j in pairs:
        if chosen[i] is None and j not in used:
            chosen[i] = j
            used.add(j)
    return chosen


def relative_pole_errors(actual, desired):
    """|actual_i - desired_i| / |desired_i| after :func:`match_poles` (1)."""
    desired = np.asarray([complex(x) for x in desired])
    matched = match_poles(actual, desired)
    return np.abs(matched - desired) / np.abs(desired)


# -- the design ------------------------------------------------------------------------


@dataclass(frozen=True)
class OuterLoopDesign:
    """An outer loop nu = -K [dR; dR'] placed with python-control.

    Attributes
    ----------
    poles : tuple of two complex
        Desired poles per axis (1/m), canonical form of :func:`check_pole_pair`.
    n : int
        Task-space dimension.
    K : ndarray, shape (n, 2n)
        State-feedback gain of the chain, [k_p I, k_d I] (1/m^2 and 1/m blocks).
    k_p : float
        Position gain (1/m^2).
    k_d : float
        Velocity gain (1/m).
    axis_gain : ndarray, shape (1, 2)
        [k_p, k_d]: the gain of one axis.
    plant : control.StateSpace
        The chain y'' = nu (:func:`double_integrator_chain`).
    closed_loop : control.StateSpace
        x' = (A - B K) x + B w, y = dR: input w an additive disturbance on nu (1/m),
        output the configuration error (m).
    closed_loop_poles : ndarray of complex, shape (2n,)
        Eigenvalues of A - B K as python-control computes them (1/m).
    pole_error : float
        Largest relative distance between a placed and a desired pole (1).
    method : str
        ``"acker"`` (Ackermann per axis, K = [k_p, k_d] kron I) or ``"place"``
        (``control.place`` on the whole 2n-state chain).
    """

    poles: tuple
    n: int
    K: np.ndarray
    k_p: float
    k_d: float
    axis_gain: np.ndarray
    plant: object
    closed_loop: object
    closed_loop_poles: np.ndarray
    pole_error: float
    method: str

    @property
    def decay_rate(self):
        """Slowest designed decay rate: the largest real part of the poles (1/m, < 0)."""
        return max(p.real for p in self.poles)

    @property
    def structure(self):
        """``"double"`` (one repeated real pole), ``"real"`` or ``"complex"``."""
        if self.poles[0].imag != 0.0:
            return "complex"
        return "double" if _is_repeated(self.poles) else "real"

    def describe(self):
        """One line: poles, gains and the method."""
        return (f"poles {format_poles(self.poles)} 1/m per axis, k_p = {self.k_p:.6g} 1/m^2, "
                f"k_d = {self.k_d:.6g} 1/m (python-control {self.method}, n = {self.n})")


def design_outer_loop(poles=None, damping=None, natural_rate=None, n=2, method="acker"):
    """Place the poles of the n-axis chain y'' = nu with python-control.

    Give either ``poles`` or both ``damping`` and ``natural_rate``.

    Parameters
    ----------
    poles : sequence of two numbers, optional
        Closed-loop poles per axis (1/m): two negative reals or a conjugate pair with
        negative real part. The same pair is placed on every axis (the controller
        FMUs implement nu = -k_p dR - k_d dR' with scalar gains).
    damping : float, optional
        Damping ratio zeta (1), > 0.
    natural_rate : float, optional
        Natural rate omega (1/m), > 0.
    n : int
        Task-space dimension (2 for the jib, 3 for Scooter).
    method : {"acker", "place"}
        ``"acker"``: ``control.acker`` on one axis (handles repeated poles), K =
        [k_p, k_d] kron I_n. ``"place"``: ``control.place`` on the whole 2n-state,
        n-input chain; it cannot place a pole more than rank(B) = n times, so it
        refuses a double pole per axis.

    Returns
    -------
    OuterLoopDesign

    Raises
    ------
    ControllerDesignError
        For poles outside the open left half-plane, non-conjugate complex poles, a
        wrong number of poles, both or neither of ``poles`` and ``damping`` given,
        a double pole with ``method="place"``, or placed poles that miss the desired
        ones by more than :data:`POLE_TOLERANCE`.

    Examples
    --------
    >>> design = design_outer_loop(poles=[-2, -2], n=2)
    >>> design.k_p, design.k_d
    (4.0, 4.0)
    """
    n = _check_dimension(n)
    pair = _desired_pair(poles, damping, natural_rate)
    plant = double_integrator_chain(n)
    if method == "acker":
        axis_gain = _acker_gain(pair)
        K = np.kron(axis_gain, np.eye(n))
    elif method == "place":
        K, axis_gain = _place_gain(plant, pair, n)
    else:
        raise ControllerDesignError(f"method must be 'acker' or 'place', got {method!r}")
    k_p, k_d = float(axis_gain[0, 0]), float(axis_gain[0, 1])
    closed_loop = _closed_loop(plant, K, n)
    placed = np.asarray(control.poles(closed_loop), dtype=complex)
    error = float(relative_pole_errors(placed, list(pair) * n).max())
    if error > POLE_TOLERANCE:
        raise ControllerDesignError(
            f"python-control placed the poles {format_poles(placed)}, which miss the desired "
            f"{format_poles(pair)} (x {n}) by {error:.3g} (relative), more than {POLE_TOLERANCE}")
    return OuterLoopDesign(pair, n, K, k_p, k_d, axis_gain, plant, closed_loop, placed, error,
                           method)


def _desired_pair(poles, damping, natural_rate):
    """The pole pair (1/m) from ``poles`` or from ``damping`` and ``natural_rate``."""
    if poles is not None and (damping is not None or natural_rate is not None):
        raise ControllerDesignError(
            "give either poles or (damping, natural_rate), not both: got poles="
            f"{poles!r}, damping={damping!r}, natural_rate={natural_rate!r}")
    if poles is not None:
        return check_pole_pair(poles)
    if damping is None and natural_rate is None:
        raise ControllerDesignError(
            "give the desired poles (1/m) or a damping ratio and a natural rate (1/m)")
    if damping is None or natural_rate is None:
        raise ControllerDesignError(
            f"damping and natural_rate go together; got damping={damping!r}, "
            f"natural_rate={natural_rate!r}")
    return poles_from_damping(damping, natural_rate)


def _acker_gain(pair):
    """[k_p, k_d] of one axis by ``control.acker`` (shape (1, 2))."""
    axis = double_integrator_chain(1)
    axis_gain = np.real(np.asarray(control.acker(axis.A, axis.B, list(pair)), dtype=complex))
    return np.asarray(axis_gain, dtype=float).reshape(1, 2)


def _place_gain(plant, pair, n):
    """K of the whole 2n-state chain by ``control.place``, and its [k_p, k_d]."""
    if _is_repeated(pair):
        raise ControllerDesignError(
            f"control.place cannot place the pole {format_pole(pair[0])} {2 * n} times "
            f"with only rank(B) = {n} inputs (a double pole per axis); use method='acker'")
    with warnings.catch_warnings():
        # scipy's YT algorithm warns when it cannot further improve the robustness of
        # the eigenvector choice; the poles are placed regardless and checked after.
        warnings.filterwarnings("ignore", message="Convergence was not reached")
        K = np.asarray(control.place(plant.A, plant.B, list(pair) * n), dtype=float)
    k_p = float(np.mean(np.diag(K[:, :n])))
    k_d = float(np.mean(np.diag(K[:, n:])))
    axis_gain = np.array([[k_p, k_d]])
    structured = np.kron(axis_gain, np.eye(n))
    if np.abs(K - structured).max() > 1e-9 * max(1.0, np.abs(K).max()):
        raise ControllerDesignError(
            f"control.place returned a coupled gain that is not [k_p I, k_d I]:\n{K}\n"
            "the controller FMUs implement only scalar k_p, k_d; use method='acker'")
    return K, axis_gain


def _closed_loop(plant, K, n):
    """x' = (A - B K) x + B w, y = dR, as a python-control model."""
    A_cl = plant.A - plant.B @ K
    C_y = np.hstack([np.eye(n), np.zeros((n, n))])
    return control.ss(A_cl, plant.B, C_y, np.zeros((n, n)), states=plant.state_labels,
                      inputs=[f"w[{k}]" for k in range(1, n + 1)],
                      outputs=[f"dR[{k}]" for k in range(1, n + 1)],
                      name=f"outer_loop_{n}")


# -- sampled data -----------------------------------------------------------------------


def _check_path_step(path_step):
    try:
        d = float(path_step)
    except (TypeError, ValueError):
        raise ControllerDesignError(f"path step Delta s must be a number (m), got {path_step!r}") \
            from None
    if not (math.isfinite(d) and d > 0.0):
        raise ControllerDesignError(
            f"path step Delta s must be finite and > 0 (m), got {path_step!r}")
    return d


def sampled_closed_loop(design, path_step):
    """The outer loop with its input held over each path step (zero-order hold).

    Parameters
    ----------
    design : OuterLoopDesign
    path_step : float
        Delta s = s_dot h (m): the path length travelled during one communication step.

    Returns
    -------
    control.StateSpace
        Discrete-time (dt = Delta s) x[k+1] = (Phi - Gamma K) x[k], with Phi, Gamma
        from ``control.c2d(design.plant, Delta_s, 'zoh')``; output dR (m).
    """
    d = _check_path_step(path_step)
    discrete = control.c2d(design.plant, d, "zoh")
    n = design.n
    A = discrete.A - discrete.B @ design.K
    C_y = np.hstack([np.eye(n), np.zeros((n, n))])
    return control.ss(A, discrete.B, C_y, np.zeros((n, n)), d)


def sampled_poles(design, path_step):
    """Eigenvalues z of Phi - Gamma K for one axis (every axis has the same pair).

    Parameters
    ----------
    design : OuterLoopDesign
    path_step : float
        Delta s (m).

    Returns
    -------
    ndarray of complex, shape (2,)
        Discrete closed-loop poles (1), in the order of ``design.poles`` after matching
        their mapped values :func:`mapped_poles` to the design.
    """
    d = _check_path_step(path_step)
    axis = control.c2d(double_integrator_chain(1), d, "zoh")
    z = np.linalg.eigvals(axis.A - axis.B @ design.axis_gain).astype(complex)
    return z[_match_indices(np.log(z) / d, design.poles)]


def mapped_poles(design, path_step):
    """The discrete poles mapped back to the s-plane: log(z) / Delta s (1/m).

    Principal branch of the logarithm; a pole on the negative real axis maps to
    imaginary part pi / Delta s. Returned in the order of ``design.poles``.
    """
    d = _check_path_step(path_step)
    return np.log(sampled_poles(design, d)) / d


def pole_shift(design, path_step):
    """How far sampling moves the poles: max_i |log(z_i)/Delta s - p_i| / |p_i| (1).

    z_i are the discrete poles at ``path_step``, matched to the design poles p_i.
    """
    mapped = mapped_poles(design, path_step)
    desired = np.array(design.poles, dtype=complex)
    return float(np.max(np.abs(mapped - desired) / np.abs(desired)))


def spectral_radius(design, path_step):
    """max |z| of the sampled outer loop at ``path_step`` (1); < 1 is stable."""
    return float(np.max(np.abs(sampled_poles(design, path_step))))


def sampled_decay_rate(design, path_step):
    """log(spectral radius) / Delta s: the slowest decay per unit path length (1/m)."""
    d = _check_path_step(path_step)
    return math.log(spectral_radius(design, d)) / d


def agreement_pole(agreement_gain, path_step):
    """Discrete pole of the CVT agreement loop e' = -g e, held over Delta s (1).

    Computed with python-control: the integrator e' = w discretised by
    ``control.c2d(..., 'zoh')`` and closed with w = -g e, giving z = 1 - g Delta s.

    Parameters
    ----------
    agreement_gain : float
        g (1/m), >= 0.
    path_step : float
        Delta s (m).
    """
    g = float(agreement_gain)
    d = _check_path_step(path_step)
    integrator = control.c2d(control.ss([[0.0]], [[1.0]], [[1.0]], [[0.0]]), d, "zoh")
    return complex(np.linalg.eigvals(integrator.A - integrator.B * g)[0])


def _first_crossing(function, level, scale, what):
    """Smallest x > 0 with function(x) = level, scanning up from function(0+) < level."""
    grid = np.geomspace(1e-9, 1e3, 481) * scale
    previous = grid[0]
    if not function(previous) < level:
        raise ControllerDesignError(f"{what} is already at {level} at Delta s = {previous:.3g} m")
    for x in grid[1:]:
        if function(x) >= level:
            return brentq(lambda t: function(t) - level, previous, x, xtol=1e-14 * x, rtol=1e-12)
        previous = x
    return math.inf


@dataclass(frozen=True)
class SampledDataPrediction:
    """What holding the controller's output over a path step Delta s does to the loop.

    Attributes
    ----------
    design : OuterLoopDesign
    stability_limit : float
        Largest Delta s (m) below which the sampled outer loop is stable (spectral
        radius of Phi - Gamma K < 1 for every smaller step).
    shift_limit : float
        Smallest Delta s (m) at which :func:`pole_shift` reaches ``shift_threshold``.
    shift_threshold : float
        Relative pole movement that counts as "moved" (1).
    agreement_gain : float
        g of the CVT agreement loop (1/m); 0 for a non-redundant cobot.
    agreement_limit : float
        Largest Delta s (m) with |1 - g Delta s| < 1, i.e. 2 / g; inf without one.
    """

    design: OuterLoopDesign
    stability_limit: float
    shift_limit: float
    shift_threshold: float
    agreement_gain: float
    agreement_limit: float

    @property
    def governing_limit(self):
        """The smaller of the two stability limits (m)."""
        return min(self.stability_limit, self.agreement_limit)

    @property
    def governing_loop(self):
        """Which loop sets :attr:`governing_limit`: "outer loop" or "agreement loop"."""
        return "agreement loop" if self.agreement_limit < self.stability_limit else "outer loop"

    def spectral_radius(self, path_step):
        """max |z| over the outer loop and (if any) the agreement loop at ``path_step`` (1)."""
        rho = spectral_radius(self.design, path_step)
        if self.agreement_gain > 0.0:
            rho = max(rho, abs(agreement_pole(self.agreement_gain, path_step)))
        return rho


def predict_sampled_data(design, agreement_gain=0.0, shift_threshold=SHIFT_THRESHOLD):
    """Stability and pole-movement limits on the path step Delta s.

    Parameters
    ----------
    design : OuterLoopDesign
    agreement_gain : float
        CVT agreement gain g (1/m) of a redundant cobot; 0 for none.
    shift_threshold : float
        Relative pole movement that counts as "moved" (1), in (0, 1).

    Returns
    -------
    SampledDataPrediction
    """
    g = float(agreement_gain)
    if not (math.isfinite(g) and g >= 0.0):
        raise ControllerDesignError(
            f"agreement_gain must be finite and >= 0 (1/m), got {agreement_gain!r}")
    if not (0.0 < shift_threshold < 1.0):
        raise ControllerDesignError(f"shift_threshold must lie in (0, 1), got {shift_threshold!r}")
    scale = 1.0 / max(abs(p) for p in design.poles)
    stability = _first_crossing(lambda d: spectral_radius(design, d), 1.0, scale,
                                "the spectral radius")
    shift = _first_crossing(lambda d: pole_shift(design, d), shift_threshold, scale,
                            "the pole shift")
    agreement = math.inf
    if g > 0.0:
        agreement = _first_crossing(lambda d: abs(agreement_pole(g, d)), 1.0, 1.0 / g,
                                    "the agreement pole")
    return SampledDataPrediction(design, stability, shift, float(shift_threshold), g, agreement)


def zoh_spectral_radius(k_p, k_d, path_step):
    """Spectral radius (1) of one axis of the outer loop held over ``path_step``: the
    eigenvalues of Phi - Gamma K with Phi, Gamma of :func:`zoh_transition` and
    K = [k_p, k_d] (what :func:`spectral_radius` gives from python-control, in closed
    form)."""
    Phi, Gamma = zoh_transition(path_step)
    return float(np.max(np.abs(np.linalg.eigvals(Phi - Gamma @ np.array([[k_p, k_d]])))))


def zoh_stability_limit(k_p, k_d):
    """:attr:`SampledDataPrediction.stability_limit` of the outer loop with gains
    K = [k_p, k_d] (m): the same scan and root finder as :func:`predict_sampled_data`,
    on :func:`zoh_spectral_radius` (no python-control: for the many pole pairs of a
    study's report)."""
    scale = 1.0 / max(abs(p) for p in np.roots([1.0, k_d, k_p]))
    return float(_first_crossing(lambda d: zoh_spectral_radius(k_p, k_d, d), 1.0, scale,
                                 "the spectral radius"))


def zoh_transition(path_step):
    """Phi, Gamma of one axis of y'' = nu held over ``path_step`` (closed form).

    Phi = [[1, d], [0, 1]], Gamma = [[d^2 / 2], [d]]: what ``control.c2d(..., 'zoh')``
    gives (the tests check it), without its cost, for runs whose Delta s changes at
    every step.
    """
    d = float(path_step)
    return np.array([[1.0, d], [0.0, 1.0]]), np.array([[0.5 * d * d], [d]])


# -- the outer loop with integral action (docs/integral.md) ----------------------------


def integrator_chain(n=2):
    """The augmented error system z' = dR, dR'' = nu per axis as a python-control model.

    Parameters
    ----------
    n : int
        Task-space dimension (number of axes).

    Returns
    -------
    control.StateSpace
        States ``z[k]`` (m^2), ``dR[k]`` (m), ``dR'[k]`` (1), in that order; inputs
        ``nu[k]`` (1/m); outputs the full state. Independent variable: the path length s.
    """
    n = _check_dimension(n)
    zero, eye = np.zeros((n, n)), np.eye(n)
    A = np.block([[zero, eye, zero], [zero, zero, eye], [zero, zero, zero]])
    B = np.vstack([zero, zero, eye])
    states = ([f"z[{k}]" for k in range(1, n + 1)] + [f"dR[{k}]" for k in range(1, n + 1)]
              + [f"dR'[{k}]" for k in range(1, n + 1)])
    return control.ss(A, B, np.eye(3 * n), np.zeros((3 * n, n)), states=states,
                      inputs=[f"nu[{k}]" for k in range(1, n + 1)], outputs=states,
                      name=f"integrator_chain_{n}")


@dataclass(frozen=True)
class IntegralLoopDesign:
    """The outer loop nu = -k_i z - k_p dR - k_d dR' placed with python-control.

    Attributes
    ----------
    poles : tuple of three complex
        Desired poles per axis (1/m), canonical form of :func:`check_pole_triple`.
    n : int
        Task-space dimension.
    K : ndarray, shape (n, 3n)
        [k_i I, k_p I, k_d I].
    k_i, k_p, k_d : float
        Gains (1/m^3, 1/m^2, 1/m).
    axis_gain : ndarray, shape (1, 3)
        [k_i, k_p, k_d] of one axis (``control.acker``).
    plant : control.StateSpace
        :func:`integrator_chain`.
    closed_loop : control.StateSpace
        x' = (A - B K) x + E d, y = dR: input d a constant additive error of the
        direction the plant moves along (dR' = q + d with q the controller's dR',
        docs/integral.md eq. I5, whose d' term a constant d does not have), E = k_d on
        dR''; output dR (m).
    closed_loop_poles : ndarray of complex, shape (3n,)
    pole_error : float
        Largest relative distance between a placed and a desired pole (1).
    """

    poles: tuple
    n: int
    K: np.ndarray
    k_i: float
    k_p: float
    k_d: float
    axis_gain: np.ndarray
    plant: object
    closed_loop: object
    closed_loop_poles: np.ndarray
    pole_error: float

    @property
    def decay_rate(self):
        """Slowest designed decay rate (1/m, < 0)."""
        return max(p.real for p in self.poles)

    def describe(self):
        """One line: poles and gains."""
        return (f"poles {format_poles(self.poles)} 1/m per axis, k_i = {self.k_i:.6g} 1/m^3, "
                f"k_p = {self.k_p:.6g} 1/m^2, k_d = {self.k_d:.6g} 1/m (python-control acker, "
                f"n = {self.n})")


#: A triple pole per axis makes A - B K a 3 x 3 Jordan block, whose eigenvalues an
#: eigensolver returns only to about the cube root of machine epsilon (6e-6).
INTEGRAL_POLE_TOLERANCE = 1e-4


def design_integral_loop(poles=(-2.0, -2.0, -2.0), n=2):
    """Place the three poles per axis of the chain z' = dR, dR'' = nu (docs/integral.md).

    Parameters
    ----------
    poles : sequence of three numbers
        Closed-loop poles per axis (1/m).
    n : int
        Task-space dimension.

    Returns
    -------
    IntegralLoopDesign

    Raises
    ------
    ControllerDesignError
        For poles :func:`check_pole_triple` refuses, or placed poles that miss the desired
        ones by more than :data:`INTEGRAL_POLE_TOLERANCE`.

    Examples
    --------
    >>> design = design_integral_loop((-2, -2, -2))
    >>> round(design.k_i, 9), round(design.k_p, 9), round(design.k_d, 9)
    (8.0, 12.0, 6.0)
    """
    n = _check_dimension(n)
    triple = check_pole_triple(poles)
    axis = integrator_chain(1)
    axis_gain = np.real(np.asarray(control.acker(axis.A, axis.B, list(triple)), dtype=complex))
    axis_gain = np.asarray(axis_gain, dtype=float).reshape(1, 3)
    K = np.kron(axis_gain, np.eye(n))
    plant = integrator_chain(n)
    A_cl = plant.A - plant.B @ K
    zero, eye = np.zeros((n, n)), np.eye(n)
    # d enters dR' = q + d (q the controller's dR'): dR'' = nu + d' with
    # nu = -k_i z - k_p dR - k_d (dR' - d); for a constant d the input is k_d d on dR''
    E = np.vstack([zero, zero, axis_gain[0, 2] * eye])
    C_y = np.hstack([zero, eye, zero])
    closed_loop = control.ss(A_cl, E, C_y, np.zeros((n, n)),
                             inputs=[f"d[{k}]" for k in range(1, n + 1)],
                             outputs=[f"dR[{k}]" for k in range(1, n + 1)],
                             name=f"integral_loop_{n}")
    placed = np.linalg.eigvals(A_cl).astype(complex)
    error = float(relative_pole_errors(placed, list(triple) * n).max())
    if error > INTEGRAL_POLE_TOLERANCE:
        raise ControllerDesignError(
            f"python-control placed the poles {format_poles(placed)}, which miss the desired "
            f"{format_poles(triple)} (x {n}) by {error:.3g} (relative), more than "
            f"{INTEGRAL_POLE_TOLERANCE}")
    k_i, k_p, k_d = (float(x) for x in axis_gain[0])
    return IntegralLoopDesign(triple, n, K, k_i, k_p, k_d, axis_gain, plant, closed_loop, placed,
                              error)


def integral_zoh_transition(path_step):
    """Phi, Gamma of one axis of the chain as the controller components run it.

    nu (the command) is held over Delta s = d (zero-order hold, ``control.c2d``), and z
    is advanced by z + d (dR + d dR' / 2), the rule of
    :meth:`~cobotfmi.core.components.SteeringComponent.advance`: the c2d model with the
    d^3/6 nu term of z's row dropped.
    """
    d = _check_path_step(path_step)
    discrete = control.c2d(integrator_chain(1), d, "zoh")
    Phi = np.asarray(discrete.A, dtype=float)
    Gamma = np.asarray(discrete.B, dtype=float).copy()
    Gamma[0, 0] = 0.0
    return Phi, Gamma


def integral_sampled_poles(design, path_step):
    """Eigenvalues of Phi - Gamma K for one axis of the integral loop (1)."""
    Phi, Gamma = integral_zoh_transition(path_step)
    return np.linalg.eigvals(Phi - Gamma @ design.axis_gain).astype(complex)


def integral_spectral_radius(design, path_step):
    """max |z| of the sampled integral loop at ``path_step`` (1); < 1 is stable."""
    return float(np.max(np.abs(integral_sampled_poles(design, path_step))))


def predict_integral_stability_limit(design):
    """The largest path step Delta s (m) below which the sampled integral loop is stable.

    Returns
    -------
    float
        The first Delta s at which :func:`integral_spectral_radius` reaches 1.
    """
    scale = 1.0 / max(abs(p) for p in design.poles)
    return _first_crossing(lambda d: integral_spectral_radius(design, d), 1.0, scale,
                           "the spectral radius")
