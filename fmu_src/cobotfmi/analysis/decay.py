"""Fit the decay of a simulated error dR(s) with the modes of the designed loop.

Units: path length s and errors dR in m, poles and decay rates in 1/m.
"""

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from ..core.errors import CobotValueError

#: The decay fit uses the samples from s = 0 until |dR| first drops below this
#: fraction of its largest value (well above the integrators' errors, ~1e-9 m).
NOISE_FLOOR = 1e-6


@dataclass
class DecayFit:
    """A fit of the simulated error to the modes of the designed loop.

    The model has the structure of the design, each axis with its own coefficients:
    e^{sigma s} (c0 + c1 s) for a double pole, c1 e^{sigma1 s} + c2 e^{sigma2 s}
    for two real poles, e^{sigma s} (c1 cos omega s + c2 sin omega s) for a complex
    pair. The rates are fitted by least squares on residuals relative to |dR|, so every
    decade of the decay counts alike.

    Attributes
    ----------
    poles : ndarray of complex, shape (2,)
        Fitted poles (1/m).
    decay_rate : float
        Largest real part of the fitted poles (1/m).
    design_decay_rate : float
        Largest real part of the designed poles (1/m).
    window : (float, float)
        Range of s used (m).
    samples : int
    relative_residual : float
        RMS of |dR - model| / |dR| over the window (1).
    """

    poles: np.ndarray
    decay_rate: float
    design_decay_rate: float
    window: tuple
    samples: int
    relative_residual: float

    @property
    def relative_error(self):
        """|decay_rate - design_decay_rate| / |design_decay_rate| (1)."""
        return abs(self.decay_rate - self.design_decay_rate) / abs(self.design_decay_rate)


def _mode_basis(structure, params, s):
    if structure == "double":
        e = np.exp(params[0] * s)
        return np.stack([e, s * e], axis=1)
    if structure == "real":
        return np.stack([np.exp(params[0] * s), np.exp(params[1] * s)], axis=1)
    e = np.exp(params[0] * s)
    return np.stack([e * np.cos(params[1] * s), e * np.sin(params[1] * s)], axis=1)


def _mode_poles(structure, params):
    if structure == "double":
        return np.array([params[0], params[0]], dtype=complex)
    if structure == "real":
        return np.array(sorted(params, reverse=True), dtype=complex)
    return np.array([complex(params[0], abs(params[1])), complex(params[0], -abs(params[1]))])


def fit_window(s, dR, noise_floor=NOISE_FLOOR):
    """Samples from s = 0 until |dR| first falls below noise_floor * max |dR|.

    Returns
    -------
    slice
    """
    magnitude = np.linalg.norm(np.asarray(dR, float), axis=1)
    floor = noise_floor * magnitude.max()
    below = np.nonzero(magnitude < floor)[0]
    end = int(below[0]) if below.size else magnitude.size
    return slice(0, end)


def fit_error_decay(s, dR, design, noise_floor=NOISE_FLOOR):
    """Fit the decay of a simulated error dR(s) with the modes of ``design``.

    Parameters
    ----------
    s : array_like, shape (m,)
        Travelled path length (m).
    dR : array_like, shape (m, n)
        Simulated configuration error (m).
    design : OuterLoopDesign
    noise_floor : float
        Relative level below which samples are left out (see :func:`fit_window`).

    Returns
    -------
    DecayFit
    """
    s = np.asarray(s, dtype=float)
    dR = np.asarray(dR, dtype=float)
    window = fit_window(s, dR, noise_floor)
    s_w, y_w = s[window], dR[window]
    if s_w.size < 6:
        raise CobotValueError(
            f"only {s_w.size} samples lie above the noise floor; need at least 6 to fit a decay")
    weight = 1.0 / np.linalg.norm(y_w, axis=1)
    structure = design.structure
    p = design.poles
    if structure == "double":
        start = [p[0].real]
    elif structure == "real":
        start = [p[0].real, p[1].real]
    else:
        start = [p[0].real, abs(p[0].imag)]

    def residual(params):
        basis = _mode_basis(structure, params, s_w) * weight[:, None]
        target = y_w * weight[:, None]
        coefficients, *_ = np.linalg.lstsq(basis, target, rcond=None)
        return (basis @ coefficients - target).ravel()

    solution = least_squares(residual, start, x_scale=np.abs(start), xtol=1e-14, ftol=1e-14,
                             gtol=1e-14)
    poles = _mode_poles(structure, solution.x)
    per_sample = residual(solution.x).reshape(-1, dR.shape[1])
    rms = float(np.sqrt(np.mean(np.sum(per_sample ** 2, axis=1))))
    return DecayFit(poles, float(poles.real.max()), design.decay_rate,
                    (float(s_w[0]), float(s_w[-1])), int(s_w.size), rms)
