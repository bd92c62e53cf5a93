"""The few numerical routines the app took from scipy.stats and scipy.optimize, without them.

Why this module exists: importing ``scipy.stats`` or ``scipy.optimize`` pulls in scipy.linalg,
scipy.sparse, scipy.spatial, scipy.integrate, scipy.interpolate, scipy.fft, scipy.ndimage and
scipy.signal (some 400 modules). That made the PyInstaller bundle about 30 MB larger and the
start-up seconds slower, for one root finder, one bounded 1-D minimiser and three one-line
distribution functions. The app therefore imports only ``scipy.special`` from scipy; everything
else it needs is here:

* :func:`brentq` is a line-by-line port of scipy's C ``brentq`` (scipy/optimize/Zeros/brentq.c,
  Brent 1973), with scipy's argument checks, stopping rule and steps, so it visits the same points
  and returns the same root as ``scipy.optimize.brentq``.
* :func:`minimize_bounded` is a port of scipy's ``_minimize_scalar_bounded`` (what
  ``scipy.optimize.minimize_scalar(method="bounded")`` runs), with the same golden-section and
  parabolic steps and tolerances; it returns ``res.x``.
* :func:`norm_pdf`, :func:`norm_ppf` and :func:`chi2_sf` compute exactly what
  ``scipy.stats.norm.pdf``, ``scipy.stats.norm.ppf`` and ``scipy.stats.chi2.sf`` compute (the same
  formulas and the same ``scipy.special`` kernels), including their edge values.

The tests compare each of them with scipy itself (tests/test_analysis_numerics.py), and a
subprocess test checks that the app's modules never load scipy.stats, scipy.optimize & co.

The ports follow SciPy's code, which is distributed under the BSD 3-Clause licence:

    Copyright (c) 2001-2002 Enthought, Inc. 2003, SciPy Developers.
    All rights reserved.

    Redistribution and use in source and binary forms, with or without modification, are permitted
    provided that the following conditions are met:
    1. Redistributions of source code must retain the above copyright notice, this list of
       conditions and the following disclaimer.
    2. Redistributions in binary form must reproduce the above copyright notice, this list of
       conditions and the following disclaimer in the documentation and/or other materials
       provided with the distribution.
    3. Neither the name of the copyright holder nor the names of its contributors may be used to
       endorse or promote products derived from this software without specific prior written
       permission.

    THIS SOFTWARE IS PROVIDED BY THE COPYRIGHT HOLDERS AND CONTRIBUTORS "AS IS" AND ANY EXPRESS OR
    IMPLIED WARRANTIES, INCLUDING, BUT NOT LIMITED TO, THE IMPLIED WARRANTIES OF MERCHANTABILITY AND
    FITNESS FOR A PARTICULAR PURPOSE ARE DISCLAIMED. IN NO EVENT SHALL THE COPYRIGHT HOLDER OR
    CONTRIBUTORS BE LIABLE FOR ANY DIRECT, INDIRECT, INCIDENTAL, SPECIAL, EXEMPLARY, OR
    CONSEQUENTIAL DAMAGES (INCLUDING, BUT NOT LIMITED TO, PROCUREMENT OF SUBSTITUTE GOODS OR
    SERVICES; LOSS OF USE, DATA, OR PROFITS; OR BUSINESS INTERRUPTION) HOWEVER CAUSED AND ON ANY
    THEORY OF LIABILITY, WHETHER IN CONTRACT, STRICT LIABILITY, OR TORT (INCLUDING NEGLIGENCE OR
    OTHERWISE) ARISING IN ANY WAY OUT OF THE USE OF THIS SOFTWARE, EVEN IF ADVISED OF THE
    POSSIBILITY OF SUCH DAMAGE.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike
from scipy import special

__all__ = [
    "BRENTQ_RTOL",
    "BRENTQ_XTOL",
    "ConvergenceError",
    "brentq",
    "chi2_sf",
    "minimize_bounded",
    "norm_pdf",
    "norm_ppf",
]

#: scipy.optimize.brentq's defaults (scipy/optimize/_zeros_py.py: _xtol, _rtol).
BRENTQ_XTOL = 2e-12
BRENTQ_RTOL = 4.0 * float(np.finfo(float).eps)

_SQRT_2PI = math.sqrt(2.0 * math.pi)  # scipy.stats._continuous_distns._norm_pdf_C


class ConvergenceError(RuntimeError):
    """The iteration limit was reached before the tolerance was met (scipy raises RuntimeError)."""


def _value(f: Callable[[float], float], x: float) -> float:
    """f(x) as a C double, refusing NaN (scipy's _wrap_nan_raise, then PyFloat_AsDouble)."""
    fx = float(f(x))
    if math.isnan(fx):
        raise ValueError(f"The function value at x={x} is NaN; solver cannot continue.")
    return fx


def _signbit(v: float) -> bool:
    return math.copysign(1.0, v) < 0.0


def _cmin(u: float, v: float) -> float:
    """C's MIN(u, v) = u < v ? u : v (differs from min() when u is NaN)."""
    return u if u < v else v


def brentq(
    f: Callable[[float], float],
    a: float,
    b: float,
    *,
    xtol: float = BRENTQ_XTOL,
    rtol: float = BRENTQ_RTOL,
    maxiter: int = 100,
) -> float:
    """Root of ``f`` in the sign-changing bracket [a, b] by Brent's method (brentq).

    A faithful port of scipy.optimize.brentq (scipy/optimize/Zeros/brentq.c): same bracket
    handling, inverse quadratic extrapolation / secant / bisection choices and stopping rule
    ``|(xblk - xcur)/2| < (xtol + rtol*|xcur|)/2``, so it evaluates ``f`` at the same points and
    returns the same root. Raises ValueError when f(a) and f(b) have the same sign, when ``f``
    returns NaN, or for invalid tolerances; :class:`ConvergenceError` (a RuntimeError, like
    scipy's) when ``maxiter`` iterations do not meet the tolerance.
    """
    maxiter = int(maxiter)
    if xtol <= 0:
        raise ValueError(f"xtol too small ({xtol:g} <= 0)")
    if rtol < BRENTQ_RTOL:
        raise ValueError(f"rtol too small ({rtol:g} < {BRENTQ_RTOL:g})")
    if maxiter < 0:
        raise ValueError("maxiter should be > 0")
    xtol, rtol = float(xtol), float(rtol)

    xpre, xcur = float(a), float(b)
    xblk = fblk = spre = scur = 0.0
    fpre = _value(f, xpre)
    fcur = _value(f, xcur)
    if fpre == 0:
        return xpre
    if fcur == 0:
        return xcur
    if _signbit(fpre) == _signbit(fcur):
        raise ValueError("f(a) and f(b) must have different signs")

    for _ in range(maxiter):
        if fpre != 0 and fcur != 0 and _signbit(fpre) != _signbit(fcur):
            xblk, fblk = xpre, fpre
            spre = scur = xcur - xpre
        if abs(fblk) < abs(fcur):
            xpre, xcur, xblk = xcur, xblk, xcur
            fpre, fcur, fblk = fcur, fblk, fcur

        delta = (xtol + rtol * abs(xcur)) / 2
        sbis = (xblk - xcur) / 2
        if fcur == 0 or abs(sbis) < delta:
            return xcur

        if abs(spre) > delta and abs(fcur) < abs(fpre):
            if xpre == xblk:
                # interpolate
                stry = -fcur * (xcur - xpre) / (fcur - fpre)
            else:
                # extrapolate
                dpre = (fpre - fcur) / (xpre - xcur)
                dblk = (fblk - fcur) / (xblk - xcur)
                stry = -fcur * (fblk * dblk - fpre * dpre) / (dblk * dpre * (fblk - fpre))
            if 2 * abs(stry) < _cmin(abs(spre), 3 * abs(sbis) - delta):
                # good short step
                spre, scur = scur, stry
            else:
                # bisect
                spre = scur = sbis
        else:
            # bisect
            spre = scur = sbis

        xpre, fpre = xcur, fcur
        if abs(scur) > delta:
            xcur += scur
        else:
            xcur += delta if sbis > 0 else -delta
        fcur = _value(f, xcur)

    raise ConvergenceError(f"Failed to converge after {maxiter} iterations (last estimate {xcur!r}).")


def minimize_bounded(
    f: Callable[[float], float],
    lo: float,
    hi: float,
    *,
    xatol: float = 1e-5,
    maxiter: int = 500,
) -> float:
    """x minimising ``f`` on [lo, hi]: Brent's bounded golden-section/parabolic search.

    A port of scipy.optimize._optimize._minimize_scalar_bounded, i.e.
    ``minimize_scalar(f, bounds=(lo, hi), method="bounded", options={"xatol": xatol,
    "maxiter": maxiter}).x``, step for step. As in scipy, reaching ``maxiter`` function
    evaluations or a NaN is not an error: the best point so far is returned.
    """
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise ValueError("Optimization bounds must be finite scalars.")
    if lo > hi:
        raise ValueError("The lower bound exceeds the upper bound.")
    maxfun = maxiter

    def sign(v: float) -> float:  # np.sign(v) + (v == 0): never 0
        return 1.0 if v >= 0 else (-1.0 if v < 0 else math.nan)

    sqrt_eps = math.sqrt(2.2e-16)
    golden_mean = 0.5 * (3.0 - math.sqrt(5.0))
    a, b = float(lo), float(hi)
    fulc = a + golden_mean * (b - a)
    nfc, xf = fulc, fulc
    rat = e = 0.0
    x = xf
    fx = float(f(x))
    num = 1

    ffulc = fnfc = fx
    xm = 0.5 * (a + b)
    tol1 = sqrt_eps * abs(xf) + xatol / 3.0
    tol2 = 2.0 * tol1

    while abs(xf - xm) > (tol2 - 0.5 * (b - a)):
        golden = True
        # Check for parabolic fit
        if abs(e) > tol1:
            golden = False
            r = (xf - nfc) * (fx - ffulc)
            q = (xf - fulc) * (fx - fnfc)
            p = (xf - fulc) * q - (xf - nfc) * r
            q = 2.0 * (q - r)
            if q > 0.0:
                p = -p
            q = abs(q)
            r = e
            e = rat

            # Check for acceptability of parabola
            if abs(p) < abs(0.5 * q * r) and p > q * (a - xf) and p < q * (b - xf):
                rat = (p + 0.0) / q
                x = xf + rat
                if ((x - a) < tol2) or ((b - x) < tol2):
                    rat = tol1 * sign(xm - xf)
            else:  # do a golden-section step
                golden = True

        if golden:  # do a golden-section step
            e = a - xf if xf >= xm else b - xf
            rat = golden_mean * e

        step = abs(rat)
        if not (step >= tol1 or math.isnan(step)):  # np.maximum(|rat|, tol1): NaN wins
            step = tol1
        x = xf + sign(rat) * step
        fu = float(f(x))
        num += 1

        if fu <= fx:
            if x >= xf:
                a = xf
            else:
                b = xf
            fulc, ffulc = nfc, fnfc
            nfc, fnfc = xf, fx
            xf, fx = x, fu
        else:
            if x < xf:
                a = x
            else:
                b = x
            if (fu <= fnfc) or (nfc == xf):
                fulc, ffulc = nfc, fnfc
                nfc, fnfc = x, fu
            elif (fu <= ffulc) or (fulc == xf) or (fulc == nfc):
                fulc, ffulc = x, fu

        xm = 0.5 * (a + b)
        tol1 = sqrt_eps * abs(xf) + xatol / 3.0
        tol2 = 2.0 * tol1

        if num >= maxfun:
            break

    return xf


def norm_pdf(x: ArrayLike, loc: float = 0.0, scale: float = 1.0) -> np.ndarray | np.float64:
    """scipy.stats.norm.pdf(x, loc, scale): exp(-z²/2)/sqrt(2π)/scale with z = (x - loc)/scale.

    NaN where x is NaN or scale <= 0, as scipy. A scalar x gives a numpy scalar.
    """
    x = np.asarray(x, dtype=np.float64)
    if not scale > 0:
        out = np.full(x.shape, np.nan)
    else:
        z = np.asarray((x - loc) / scale)
        out = np.exp(-(z**2) / 2.0) / _SQRT_2PI / scale
    return out[()] if out.ndim == 0 else out


def norm_ppf(q: ArrayLike, loc: float = 0.0, scale: float = 1.0) -> np.ndarray | np.float64:
    """scipy.stats.norm.ppf(q, loc, scale): ndtri(q)*scale + loc (-inf at 0, inf at 1, NaN outside).

    NaN everywhere for scale <= 0 or a NaN loc, as scipy.
    """
    q = np.asarray(q, dtype=np.float64)
    if not (scale > 0 and loc == loc):
        out = np.full(q.shape, np.nan)
    else:
        out = np.asarray(special.ndtri(q) * scale + loc, dtype=np.float64)
        out[~((q >= 0) & (q <= 1))] = np.nan
    return out[()] if out.ndim == 0 else out


def chi2_sf(x: ArrayLike, df: float) -> np.ndarray | np.float64:
    """scipy.stats.chi2.sf(x, df) = special.chdtrc(df, x): 1 for x <= 0, NaN for NaN x or df <= 0."""
    x = np.asarray(x, dtype=np.float64)
    if not df > 0:
        out = np.full(x.shape, np.nan)
    else:
        out = np.zeros(x.shape)
        inside = (x > 0) & (x < np.inf)
        out[inside] = special.chdtrc(df, x[inside])
        out[x <= 0] = 1.0
        out[np.isnan(x)] = np.nan
    return out[()] if out.ndim == 0 else out
