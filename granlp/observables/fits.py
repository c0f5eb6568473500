"""Fits used by the observables: the stretched-exponential tail and straight lines.

- :func:`fit_stretched_tail`: ``P(f) ~ A exp(-c f^alpha)`` on a stated window of
  ``f`` (paper eq. 10 and section 4, "an apparent alpha");
- :func:`fit_line`: weighted straight line (the loss kappa of section 6, the
  constitutive relation of eq. 14).

Both return plain numbers; the observables wrap them in a jackknife over groups of
networks for the error bars that are quoted (:mod:`granlp.observables.base`).
"""

from dataclasses import dataclass, field

import numpy as np

__all__ = ["fit_stretched_tail", "fit_line", "TailFit", "resolve_window"]


@dataclass
class TailFit:
    """Result of the tail fit ``P(f) = A exp(-c f^alpha)`` (paper eq. 10).

    Made by :func:`fit_stretched_tail` and :meth:`ChargeDistribution.tail_fit`.

    Parameters
    ----------
    alpha, alpha_err : float
        Exponent and its standard error (jackknife over groups of networks when
        obtained from an observable, else the least-squares covariance).
    c, c_err : float
        Scale ``c`` (dimensionless, ``f`` is dimensionless) and its error.
    log_a : float
        ``ln A``.
    window : tuple of float
        ``(f_lo, f_hi)``: the bins whose centres lie in this closed interval were fitted.
    n_bins : int
        Number of bins fitted.
    chi2_dof : float
        Reduced chi-square of the fit of ``ln P`` (Poisson weights); a value far above
        1 says that the functional form does not describe the window.
    fit_alpha_err : float
        Error of ``alpha`` from the least-squares covariance alone.
    method : str
        How the fit and its errors were made.
    """

    alpha: float
    alpha_err: float
    c: float
    c_err: float
    log_a: float
    window: tuple
    n_bins: int
    chi2_dof: float
    fit_alpha_err: float = float("nan")
    method: str = field(default="least squares on ln P, Poisson weights")

    def __str__(self):
        return (f"alpha = {self.alpha:.3f} +- {self.alpha_err:.3f}, c = {self.c:.3f} +- {self.c_err:.3f} "
                f"(window f in [{self.window[0]:.3g}, {self.window[1]:.3g}], {self.n_bins} bins, chi2/dof = {self.chi2_dof:.2f})")


def resolve_window(centers, counts, window, min_count=25):
    """The fit window actually used.

    ``window = (f_lo, f_hi)``; ``f_hi = None`` means up to the last bin centre whose
    count is at least ``min_count`` (a stated, data-independent rule).
    """
    lo, hi = window
    lo = float(lo)
    if hi is None:
        ok = np.flatnonzero(np.asarray(counts) >= min_count)
        hi = float(centers[ok[-1]]) if len(ok) else lo
    return lo, float(hi)


def fit_stretched_tail(centers, density, counts, window):
    """Fit ``ln P = ln A - c f^alpha`` on the bins of ``window``.

    Parameters
    ----------
    centers : array_like
        Bin centres ``f``.
    density : array_like
        ``P(f)`` on the bins.
    counts : array_like
        Raw counts per bin (weights: ``var(ln P) = 1/count``); bins with no count are
        skipped.
    window : (float, float)
        Closed interval of bin centres fitted.

    Returns
    -------
    TailFit
        ``alpha_err`` and ``c_err`` from the least-squares covariance.
    """
    from scipy.optimize import curve_fit

    x = np.asarray(centers, dtype=float)
    p = np.asarray(density, dtype=float)
    n = np.asarray(counts, dtype=float)
    sel = (x >= window[0]) & (x <= window[1]) & (n > 0) & (p > 0)
    x, y, n = x[sel], np.log(p[sel]), n[sel]
    nan = float("nan")
    if len(x) < 4:
        return TailFit(nan, nan, nan, nan, nan, tuple(window), int(len(x)), nan, nan)
    sigma = 1.0 / np.sqrt(n)

    def model(f, log_a, c, alpha):
        return log_a - c * f ** alpha

    # start: straight line of ln P against f (alpha = 1)
    slope, icpt = np.polyfit(x, y, 1, w=1 / sigma)
    p0 = (icpt, max(-slope, 1e-3), 1.0)
    try:
        popt, pcov = curve_fit(model, x, y, p0=p0, sigma=sigma, absolute_sigma=True,
                               bounds=([-np.inf, 1e-8, 0.05], [np.inf, np.inf, 10.0]), maxfev=20000)
    except (RuntimeError, ValueError):
        return TailFit(nan, nan, nan, nan, nan, tuple(window), int(len(x)), nan, nan)
    resid = (y - model(x, *popt)) / sigma
    dof = max(len(x) - 3, 1)
    err = np.sqrt(np.clip(np.diag(pcov), 0, None))
    return TailFit(float(popt[2]), float(err[2]), float(popt[1]), float(err[1]), float(popt[0]),
                   (float(window[0]), float(window[1])), int(len(x)), float(resid @ resid / dof), float(err[2]))


def fit_line(x, y, w=None):
    """Weighted least-squares line ``y = a + b x``.

    Returns
    -------
    a, b : float
        Intercept and slope (NaN with fewer than two finite points).

    Parameters
    ----------
    x, y : array_like
        Points; non-finite ones are skipped.
    w : array_like, optional
        Weights (default equal).
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    ok = np.isfinite(x) & np.isfinite(y)
    if w is not None:
        w = np.asarray(w, dtype=float)
        ok &= np.isfinite(w) & (w > 0)
    if ok.sum() < 2:
        return float("nan"), float("nan")
    A = np.stack([np.ones(ok.sum()), x[ok]], axis=1)
    b = y[ok]
    if w is not None:
        s = np.sqrt(w[ok])
        A = A * s[:, None]
        b = b * s
    coef, *_ = np.linalg.lstsq(A, b, rcond=None)
    return float(coef[0]), float(coef[1])
