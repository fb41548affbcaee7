"""Compiled Gaussian-weighted local linear regression (`recon.polyline.local_linear_support`).

One pass over each output's window, with no (outputs x window x dims) temporaries: the
vectorised form of the same sums cost a tenth of a detection's time. Numba caches the compiled
code in ``NUMBA_CACHE_DIR``.
"""

from __future__ import annotations

import math

import numba
import numpy as np


@numba.njit(cache=True, nogil=True)
def local_linear_fit(
    s_in: np.ndarray,
    values: np.ndarray,
    weights: np.ndarray,
    s_out: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    sigma: float,
) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover - compiled
    """Fit at each ``s_out[o]`` from the inputs ``lo[o]:hi[o]``, (n_out, D), and the weights' sum.

    Where the window's points lie on one side only (the slope ill-posed) the fit is the
    weighted mean.
    """
    n_out, dims = s_out.shape[0], values.shape[1]
    fit = np.empty((n_out, dims))
    support = np.empty(n_out)
    t0 = np.empty(dims)
    t1 = np.empty(dims)
    for o in range(n_out):
        s0 = s1 = s2 = 0.0
        t0[:] = 0.0
        t1[:] = 0.0
        for i in range(lo[o], hi[o]):
            ds = s_in[i] - s_out[o]
            w = math.exp(-0.5 * (ds / sigma) ** 2) * weights[i]
            s0 += w
            s1 += w * ds
            s2 += w * ds * ds
            for d in range(dims):
                t0[d] += w * values[i, d]
                t1[d] += w * ds * values[i, d]
        det = s0 * s2 - s1 * s1
        if det > 1e-6 * max(s0 * s2, 1e-300):
            for d in range(dims):
                fit[o, d] = (s2 * t0[d] - s1 * t1[d]) / det
        else:
            for d in range(dims):
                fit[o, d] = t0[d] / max(s0, 1e-300)
        support[o] = s0
    return fit, support


@numba.njit(cache=True, nogil=True)
def local_quadratic_fit(
    s_in: np.ndarray,
    values: np.ndarray,
    weights: np.ndarray,
    s_out: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    sigma: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # pragma: no cover - compiled
    """Quadratic fit at each ``s_out[o]`` from the inputs ``lo[o]:hi[o]``, its support, and ok.

    Offsets are in sigmas. ``ok[o]`` is False where the window's moment matrix is too badly
    conditioned to fix a parabola (determinant below 1e-6 support^3); the fit there is left 0
    for the caller's local line.
    """
    n_out, dims = s_out.shape[0], values.shape[1]
    fit = np.zeros((n_out, dims))
    support = np.empty(n_out)
    ok = np.zeros(n_out, np.bool_)
    r0 = np.empty(dims)
    r1 = np.empty(dims)
    r2 = np.empty(dims)
    for o in range(n_out):
        m0 = m1 = m2 = m3 = m4 = 0.0
        r0[:] = 0.0
        r1[:] = 0.0
        r2[:] = 0.0
        for i in range(lo[o], hi[o]):
            ds = (s_in[i] - s_out[o]) / sigma
            w = math.exp(-0.5 * ds * ds) * weights[i]
            wd = w * ds
            wdd = wd * ds
            m0 += w
            m1 += wd
            m2 += wdd
            m3 += wdd * ds
            m4 += wdd * ds * ds
            for d in range(dims):
                r0[d] += w * values[i, d]
                r1[d] += wd * values[i, d]
                r2[d] += wdd * values[i, d]
        support[o] = m0
        # First row of the inverse moment matrix by cofactors, and its determinant.
        c00 = m2 * m4 - m3 * m3
        c01 = m2 * m3 - m1 * m4
        c02 = m1 * m3 - m2 * m2
        det = m0 * c00 + m1 * c01 + m2 * c02
        if det > 1e-6 * max(m0, 1e-300) ** 3:
            ok[o] = True
            for d in range(dims):
                fit[o, d] = (c00 * r0[d] + c01 * r1[d] + c02 * r2[d]) / det
    return fit, support, ok
