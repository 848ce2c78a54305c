"""Tolerances of the parity checks between the native C runtime and the numpy core.

The two sides compute each formula in the same order, but never bit for bit the same on
every CPU: numpy's ``a @ b`` and ``np.linalg.norm`` call BLAS (OpenBLAS picks a kernel per
CPU, with or without fused multiply-adds, summing in its own order), the C sums in index
order without contraction. A parity check therefore compares to a stated tolerance:

* :func:`assert_close_ulp`, a few units in the last place, for a short formula (a dot
  product of a few terms, a closed-form map). ``scale`` names the magnitude the rounding
  errors are relative to where a result cancels: a dot product of unit vectors that comes
  out near 0 is exact only to the ulp of its terms, 1.
* :func:`assert_close_relative`, relative 1e-14 of ``max(scale, |value|)``, for a result
  that is a long sum, an iteration (Newton, Jacobi rotations, Runge-Kutta substeps) or a
  chain of such.

Equal infinities and NaN against NaN count as equal. Bit identity stays only where C is
compared with C (an FMU state round trip, a rebuild from the shipped sources).
"""

import numpy as np

#: units in the last place a short formula may differ by
ULPS = 4
#: relative agreement of a long sum or an iteration
RELATIVE = 1e-14


def _deviation(actual, expected, allowed):
    """(worst |actual - expected| / allowed, its index) over the non-identical entries."""
    actual, expected = np.asarray(actual, dtype=float), np.asarray(expected, dtype=float)
    assert actual.shape == expected.shape, f"shapes differ: {actual.shape} and {expected.shape}"
    same = (actual == expected) | (np.isnan(actual) & np.isnan(expected))
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = np.where(same, 0.0, np.abs(actual - expected) / np.broadcast_to(allowed, actual.shape))
    ratio = np.where(np.isnan(ratio), np.inf, ratio)   # inf against a number, NaN against one
    if ratio.size == 0:
        return 0.0, ()
    worst = np.unravel_index(int(np.argmax(ratio)), ratio.shape)
    return float(ratio[worst]), worst


def ulp_allowance(actual, expected, ulps=ULPS, scale=None):
    """ulps * ulp(max(|actual|, |expected|, scale)), elementwise."""
    actual, expected = np.abs(np.asarray(actual, dtype=float)), np.abs(np.asarray(expected, dtype=float))
    magnitude = np.maximum(actual, expected)
    if scale is not None:
        magnitude = np.maximum(magnitude, np.abs(np.asarray(scale, dtype=float)))
    magnitude = np.where(np.isfinite(magnitude), magnitude, 0.0)
    return ulps * np.spacing(magnitude)


def assert_close_ulp(actual, expected, ulps=ULPS, scale=None, what="value"):
    """Assert |actual - expected| <= ulps ulp of max(|actual|, |expected|, scale), elementwise.

    Parameters
    ----------
    actual, expected : float or array_like
        The C result and the numpy result.
    ulps : int
        Units in the last place allowed (default 4).
    scale : float or array_like, optional
        The magnitude of the terms the result was computed from, where it can cancel.
    what : str
        Names the compared quantity in the failure message.
    """
    ratio, where = _deviation(actual, expected, ulp_allowance(actual, expected, ulps, scale))
    assert ratio <= 1.0, (f"{what}: C and numpy differ by {ratio * ulps:.3g} ulp at {where} "
                          f"(allowed {ulps})\nC      {np.asarray(actual).tolist()}\n"
                          f"numpy  {np.asarray(expected).tolist()}")


def assert_close_relative(actual, expected, relative=RELATIVE, scale=1.0, what="value"):
    """Assert |actual - expected| <= relative * max(|actual|, |expected|, scale), elementwise.

    For a long sum or an iteration; ``scale`` (default 1) keeps a result near 0 from
    demanding more than its terms carry.
    """
    a, e = np.abs(np.asarray(actual, dtype=float)), np.abs(np.asarray(expected, dtype=float))
    magnitude = np.maximum(np.maximum(a, e), np.abs(np.asarray(scale, dtype=float)))
    magnitude = np.where(np.isfinite(magnitude), magnitude, 1.0)
    ratio, where = _deviation(actual, expected, relative * magnitude)
    assert ratio <= 1.0, (f"{what}: C and numpy differ by {ratio * relative:.3g} relative at {where} "
                          f"(allowed {relative:.3g})\nC      {np.asarray(actual).tolist()}\n"
                          f"numpy  {np.asarray(expected).tolist()}")
