"""The linear error dynamics that feedback linearisation promises (eq. 40).

With y = dR and y'' = nu = -k_p y - k_d y' (derivatives with respect to the cobot's
path length s), each axis obeys x' = A x with x = [y, y'] and
A = [[0, 1], [-k_p, -k_d]], so x(s) = expm(A s) x(0). This module evaluates that
prediction in closed form with numpy (python-control designs and checks the same
loop in :mod:`cobotfmi.design`).
"""

import numpy as np


def predicted_error(s, dR0, dR_prime0, k_p, k_d):
    """dR(s) of y'' + k_d y' + k_p y = 0 from dR(0), dR'(0), per axis.

    Parameters
    ----------
    s : array_like, shape (m,)
        Path lengths (m).
    dR0, dR_prime0 : array_like, shape (n,)
    k_p, k_d : float

    Returns
    -------
    ndarray, shape (m, n)
    """
    s = np.asarray(s, dtype=float)[:, None]
    y0 = np.asarray(dR0, dtype=float)[None, :]
    v0 = np.asarray(dR_prime0, dtype=float)[None, :]
    roots = np.roots([1.0, k_d, k_p])
    if abs(roots[0] - roots[1]) < 1e-9 * max(1.0, abs(roots[0])):
        lam = roots[0].real
        return (y0 + (v0 - lam * y0) * s) * np.exp(lam * s)
    l1, l2 = roots
    c1 = (v0 - l2 * y0) / (l1 - l2)
    c2 = (l1 * y0 - v0) / (l1 - l2)
    return np.real(c1 * np.exp(l1 * s) + c2 * np.exp(l2 * s))
