"""Distributions of the vertical charge (paper section 4, Figs. 4 and 5).

- :class:`ChargeDistribution`: ``P(f)`` of the rescaled charge ``f = C/<C(z)>``
  over a depth range, normalised so that ``int P df = int f P df = 1`` (Fig. 4), with
  the stretched-exponential tail fit of eq. (10) (:meth:`ChargeDistribution.tail_fit`);
- :class:`ChargeFluctuations`: ``sigma_f(z)``, the standard deviation of ``f`` in
  each layer (section 4, "the first moment sigma_f");
- :class:`RedistributionDistribution`: ``Pi(q~)`` of the redistribution fractions
  ``q~1 = q1/C``, ``q~2 = q2/C`` (Fig. 5);
- :func:`mean_field_pdf`: the q-model mean field ``P_MF(f) = 4 f exp(-2 f)``, eq. (9).

Conventions: ``C = q1 + q2`` is the charge a bead passes down (eq. 2, docs/file-format.md);
``<C(z)>`` is the mean over the beads of layer ``z`` of the same network
(:attr:`granlp.Networks.f`).  In a slab under a uniform lid the layer total is
exact (lid plus weight above), so this is also the ensemble mean.  Charges are in
units of the bead weight; ``f``, ``q~`` and ``P`` are dimensionless.
"""

import numpy as np

from .._docstrings import fill_doc
from .base import DEFAULT_GROUPS, Observable, _axes, _reference_line, depth_rows
from .fits import fit_stretched_tail, resolve_window

__all__ = [
    "ChargeDistribution",
    "ChargeFluctuations",
    "RedistributionDistribution",
    "mean_field_pdf",
    "mean_field_cdf",
    "DEFAULT_F_EDGES",
]

#: Default bins of ``f``: width 0.05 on [0, 10].
DEFAULT_F_EDGES = np.linspace(0.0, 10.0, 201)


@fill_doc
def mean_field_pdf(f):
    """q-model mean field of Liu et al. for N = 2, ``P_MF(f) = 4 f exp(-2 f)`` (eq. 9).

    %(rescaled_f)s

    Returns
    -------
    numpy.ndarray
        ``P_MF(f)``, same shape as ``f`` (0 for ``f < 0``).
    """
    f = np.asarray(f, dtype=float)
    return np.where(f >= 0, 4.0 * f * np.exp(-2.0 * f), 0.0)


@fill_doc
def mean_field_cdf(f):
    """Cumulative of :func:`mean_field_pdf`: ``1 - (1 + 2f) exp(-2f)`` for ``f >= 0``.

    %(rescaled_f)s

    Returns
    -------
    numpy.ndarray
        Same shape as ``f``.
    """
    f = np.asarray(f, dtype=float)
    return np.where(f >= 0, 1.0 - (1.0 + 2.0 * f) * np.exp(-2.0 * f), 0.0)


def _hist_rows(values, edges):
    """Per-row histogram of ``values`` (n, m), NaN skipped.

    The last bin is closed on the right.  Returns ``counts (n, nb)``, ``under``,
    ``over``, ``valid`` (n,), all int64.
    """
    values = np.asarray(values, dtype=float)
    n = values.shape[0]
    v = values.reshape(n, -1)
    nb = len(edges) - 1
    ok = np.isfinite(v)
    j = np.searchsorted(edges, v, side="right") - 1
    j = np.where(v == edges[-1], nb - 1, j)
    j = np.where(ok, j, -2)
    # -1: under, nb: over, -2: invalid
    code = np.where(j == -2, nb + 2, np.where(j < 0, nb, np.where(j >= nb, nb + 1, j)))
    rows = np.broadcast_to(np.arange(n)[:, None], v.shape)
    full = np.zeros((n, nb + 3), dtype=np.int64)
    np.add.at(full, (rows.ravel(), code.ravel()), 1)
    return full[:, :nb], full[:, nb], full[:, nb + 1], ok.sum(axis=1).astype(np.int64)


class _Histogram(Observable):
    """Shared machinery: a per-network histogram of one bead quantity."""

    CONFIG = ("edges", "depth")

    def __init__(self, edges, depth, groups):
        super().__init__(groups)
        self.edges = np.asarray(edges, dtype=float)
        if self.edges.ndim != 1 or len(self.edges) < 2 or np.any(np.diff(self.edges) <= 0):
            raise ValueError("edges must be an increasing 1-D array of at least two bin edges")
        self.depth = depth

    @property
    def centers(self):
        """Bin centres."""
        return 0.5 * (self.edges[1:] + self.edges[:-1])

    @property
    def widths(self):
        return np.diff(self.edges)

    def _spec(self, geometry=None):
        nb = len(self.edges) - 1
        i8 = np.int64
        return {"counts": ((nb,), i8), "under": ((), i8), "over": ((), i8), "beads": ((), i8),
                "sum": ((), float), "sum2": ((), float)}

    def _from_values(self, values):
        counts, under, over, valid = _hist_rows(values, self.edges)
        v = np.asarray(values, dtype=float).reshape(len(values), -1)
        return {"counts": counts, "under": under, "over": over, "beads": valid,
                "sum": np.nansum(v, axis=1), "sum2": np.nansum(v * v, axis=1)}

    def accumulate_values(self, values, start=None):
        """Accumulate raw values instead of networks.

        Parameters
        ----------
        values : array_like, shape (n, m)
            Row ``k`` holds the ``m`` values of one independent unit (one network);
            NaN entries are skipped.  Used on synthetic inputs (tests, q-model checks).
        start : int, optional
            Global index of the first row (see :meth:`Observable.accumulate`).
        """
        values = np.asarray(values, dtype=float)
        if values.ndim == 1:
            values = values[None]
        if self.state is None:
            spec = self._spec()
            self.state = {k: np.zeros((self.groups,) + tuple(s), dtype=dt) for k, (s, dt) in spec.items()}
            self.state["_n"] = np.zeros(self.groups, dtype=np.int64)
        self._add(self._from_values(values), len(values), start)
        return self

    # -- estimates ------------------------------------------------------------
    def pdf(self):
        """Probability density on the bins, normalised by *all* accumulated values.

        Returns
        -------
        Estimate
            ``P`` per bin (values outside the bins count in the normalisation, so
            ``sum P * width`` is the fraction inside the bins).
        """
        w = self.widths
        return self._jackknife(lambda s: s["counts"] / (s["beads"] * w))

    def total_counts(self):
        """Raw counts per bin, summed over all groups."""
        self._require()
        return self.state["counts"].sum(axis=0)

    def mean(self):
        """Mean of the accumulated values (exact, not binned)."""
        return self._jackknife(lambda s: s["sum"] / s["beads"])

    def std(self):
        """Standard deviation of the accumulated values (pooled over all beads)."""
        return self._jackknife(lambda s: np.sqrt(np.maximum(s["sum2"] / s["beads"] - (s["sum"] / s["beads"]) ** 2, 0.0)))

    def ks_distance(self, cdf):
        """Kolmogorov distance between the binned empirical CDF and ``cdf``.

        Evaluated at the bin edges: ``max_j |F_emp(e_j) - cdf(e_j)|``.  A lower bound
        of the unbinned distance, tight when the bins are narrow.
        """
        self._require()
        s = {k: v.sum(axis=0) for k, v in self.state.items()}
        F = (s["under"] + np.concatenate([[0], np.cumsum(s["counts"])])) / s["beads"]
        return float(np.max(np.abs(F - cdf(self.edges))))

    def fraction_outside(self):
        """Fraction of values below the first or above the last edge."""
        self._require()
        s = {k: v.sum(axis=0) for k, v in self.state.items()}
        return float((s["under"] + s["over"]) / s["beads"])


class ChargeDistribution(_Histogram):
    """``P(f)`` of the rescaled charge ``f = C/<C(z)>`` over a depth range (paper Fig. 4).

    Normalisation: ``P`` is a probability density in ``f``, so ``int P df = 1``;
    since ``f`` has mean exactly 1 in each layer, ``int f P df = 1`` too (the
    paper's normalisation, chosen to compare with eq. 9).  :meth:`normalisation`
    returns both integrals as computed on the bins.

    Parameters
    ----------
    edges : array_like, optional
        Bin edges in ``f`` (default :data:`DEFAULT_F_EDGES`, width 0.05 on [0, 10]).
    depth : "bottom-half", "all", int or (z_min, z_max)
        Layers used (default ``"bottom-half"``, ``z >= depth // 2``, as the paper's
        Fig. 4); see :func:`granlp.observables.base.depth_rows`.
    %(groups)s

    Notes
    -----
    Only beads that exist (geometry mask) are counted.  Beads with ``<C(z)> = 0``
    (a layer without charge) give NaN and are skipped.
    """

    name = "f"

    def __init__(self, edges=None, depth="bottom-half", groups=DEFAULT_GROUPS):
        super().__init__(DEFAULT_F_EDGES if edges is None else edges, depth, groups)

    def _contributions(self, networks):
        rows = depth_rows(self.depth, networks.geometry.depth)
        f = networks.f[:, rows, :]
        return self._from_values(f.reshape(len(networks), -1))

    def normalisation(self):
        """``(int P df, int f P df)`` on the bins (both 1 up to the bins' range and width).

        Returns
        -------
        (float, float)
            ``int P df`` and ``int f P df``.
        """
        P = self.pdf().value
        w = self.widths
        return float(np.sum(P * w)), float(np.sum(self.centers * P * w))

    def sigma_f(self):
        """``sigma_f``: the standard deviation of ``f`` over the depth range.

        Pooled over every bead of the layers of ``depth`` and every network (exact,
        not binned; the same as :meth:`std`).

        Returns
        -------
        Estimate
            A scalar with its jackknife error; dimensionless.  Per layer:
            :meth:`ChargeFluctuations.sigma_f`.
        """
        return self.std()

    def tail_fit(self, window=(1.5, None), min_count=25):
        """Fit the tail to ``P(f) = A exp(-c f^alpha)`` (eq. 10, "an apparent alpha").

        Parameters
        ----------
        window : (float, float or None)
            Bins whose centres lie in ``[f_lo, f_hi]`` are fitted.  ``f_hi = None``:
            up to the last bin with at least ``min_count`` counts (resolved once on
            the full data, then kept fixed for the jackknife replicates).  Default
            ``(1.5, None)``.  The window used is reported in the result; the
            apparent alpha depends on it, so always quote it.
        min_count : int
            See ``window``.

        Returns
        -------
        TailFit
            ``alpha_err`` and ``c_err`` are delete-one-group jackknife errors;
            ``fit_alpha_err`` is the least-squares error for comparison.
        """
        self._require()
        centers, w = self.centers, self.widths
        counts = self.total_counts()
        win = resolve_window(centers, counts, window, min_count)
        s_all = {k: v.sum(axis=0) for k, v in self.state.items()}
        full = fit_stretched_tail(centers, s_all["counts"] / (s_all["beads"] * w), s_all["counts"], win)

        def alpha_c(s):
            r = fit_stretched_tail(centers, s["counts"] / (s["beads"] * w), s["counts"], win)
            return np.array([r.alpha, r.c])

        est = self._jackknife(alpha_c)
        full.alpha_err = float(est.error[0])
        full.c_err = float(est.error[1])
        full.method = "least squares on ln P (Poisson weights); errors: delete-one-group jackknife"
        return full

    def plot(self, ax=None, mean_field=True, log=True, **kwargs):
        """``P(f)`` with error bars on a log-linear scale (Fig. 4).

        Parameters
        ----------
        ax : matplotlib.axes.Axes, optional
            Axes to draw on (default: a new figure).  Several ensembles can be drawn
            on one Axes, one call each: the mean field is drawn once.
        mean_field : bool
            Overlay eq. (9), ``4 f exp(-2 f)`` (dashed), once per Axes, down to
            the smallest ``P`` of the data (so that the data set the axis limits).
        log : bool
            Logarithmic ``P`` axis (default).
        **kwargs
            Passed to :meth:`matplotlib.axes.Axes.errorbar` (``label``, ``fmt``,
            ``ms``, ...).

        Returns
        -------
        matplotlib.axes.Axes
        """
        ax = _axes(ax)
        P, err = self.pdf()
        ok = P > 0
        ax.errorbar(self.centers[ok], P[ok], yerr=err[ok], fmt=kwargs.pop("fmt", "o"), ms=kwargs.pop("ms", 3), **kwargs)
        if mean_field and ok.any():
            # drawn where it is above the smallest value shown, so that it does not
            # stretch the log axis far below the data (4 f exp(-2f) = 8e-8 at f = 10)
            f = np.linspace(0, self.edges[-1], 400)
            pmf = mean_field_pdf(f)
            keep = (pmf >= P[ok].min()) | (f <= 1.0)
            f, pmf = f[keep], pmf[keep]
            _reference_line(ax, "granlp-mean-field", f, pmf, "k--", lw=1, label=r"$4f\,e^{-2f}$ (eq. 9)")
        if log:
            ax.set_yscale("log")
        ax.set_xlabel(r"$f = C/\langle C(z)\rangle$")
        ax.set_ylabel(r"$P(f)$")
        return ax


class RedistributionDistribution(_Histogram):
    """``Pi(q~)`` of the redistribution fractions ``q~ = q/C`` (paper Fig. 5).

    Both fractions of every bead, ``q~1 = q1/C`` and ``q~2 = q2/C = 1 - q~1``, are
    pooled, so ``Pi`` is symmetric about 1/2; ``int Pi dq~ = 1`` on [0, 1].  The
    q-model of Liu et al. has ``Pi = 1`` (flat); the cut-off model of eq. (10) has
    ``Pi = 0`` outside ``[1 - q~max, q~max]``.

    Parameters
    ----------
    edges : array_like, optional
        Bins in ``q~`` (default 50 bins on [0, 1]).
    depth : "bottom-half", "all", int or (z_min, z_max)
        Layers used (default ``"bottom-half"``; Fig. 5 of the paper is the single
        layer ``z = 100`` of a 25 x 100 piling, ``depth=-1``).
    %(groups)s
    """

    name = "pi"

    def __init__(self, edges=None, depth="bottom-half", groups=DEFAULT_GROUPS):
        super().__init__(np.linspace(0.0, 1.0, 51) if edges is None else edges, depth, groups)

    def _contributions(self, networks):
        rows = depth_rows(self.depth, networks.geometry.depth)
        r1, r2 = networks.redistribution()
        m = networks.geometry.mask[rows]
        v1 = np.where(m, r1[:, rows, :], np.nan)
        v2 = np.where(m, r2[:, rows, :], np.nan)
        n = len(networks)
        return self._from_values(np.concatenate([v1.reshape(n, -1), v2.reshape(n, -1)], axis=1))

    def range(self):
        """Smallest and largest bin with a count: the observed support of ``Pi``.

        Returns
        -------
        (float, float)
            Lowest and highest edge of a non-empty bin.
        """
        c = self.total_counts()
        nz = np.flatnonzero(c)
        return float(self.edges[nz[0]]), float(self.edges[nz[-1] + 1])

    def plot(self, ax=None, flat=True, **kwargs):
        """``Pi(q~)`` with error bars (Fig. 5).

        Parameters
        ----------
        %(ax)s
        flat : bool
            Draw the q-model's ``Pi = 1`` (dashed), once per Axes.
        %(errorbar_returns)s
        """
        ax = _axes(ax)
        P, err = self.pdf()
        ax.errorbar(self.centers, P, yerr=err, fmt=kwargs.pop("fmt", "o-"), ms=kwargs.pop("ms", 3), **kwargs)
        if flat:
            _reference_line(ax, "granlp-qmodel-flat", [0.0, 1.0], [1.0, 1.0], color="k", ls="--", lw=1,
                            label=r"q-model $\Pi = 1$")
        ax.set_xlabel(r"$\tilde q = q/C$")
        ax.set_ylabel(r"$\Pi(\tilde q)$")
        return ax


class ChargeFluctuations(Observable):
    """``sigma_f(z)``: standard deviation of ``f = C/<C(z)>`` in each layer (section 4).

    ``sigma_f(z)^2 = <f^2>_z - <f>_z^2``, pooled over the beads of layer ``z`` of all
    networks (``<f>_z = 1`` exactly in a slab).  The paper notes that it saturates
    at a depth that grows when ``mu`` decreases, at a value of the order of 1.

    Parameters
    ----------
    %(groups)s
    """

    name = "sigma"

    def _spec(self, geometry):
        D = geometry.depth
        return {"beads": ((D,), np.int64), "sum": ((D,), float), "sum2": ((D,), float)}

    def _contributions(self, networks):
        f = networks.f
        ok = np.isfinite(f)
        f0 = np.where(ok, f, 0.0)
        return {"beads": ok.sum(axis=-1), "sum": f0.sum(axis=-1), "sum2": (f0 * f0).sum(axis=-1)}

    def sigma(self):
        """Older name of :meth:`sigma_f` (warns).

        Returns
        -------
        Estimate
            As :meth:`sigma_f`.
        """
        import warnings

        warnings.warn("ChargeFluctuations.sigma() is now sigma_f()", DeprecationWarning, stacklevel=2)
        return self.sigma_f()

    def sigma_f(self):
        """``sigma_f(z)``, the standard deviation of ``f`` in every layer.

        Returns
        -------
        Estimate
            Values and jackknife errors, shape (depth,); dimensionless.  The value
            pooled over a range of layers is :meth:`sigma_range` (or, with the
            distribution, :meth:`ChargeDistribution.sigma_f`).
        """
        return self._jackknife(lambda s: np.sqrt(np.maximum(s["sum2"] / s["beads"] - (s["sum"] / s["beads"]) ** 2, 0.0)))

    def sigma_range(self, depth="bottom-half"):
        """``sigma_f`` pooled over a depth range.

        Parameters
        ----------
        depth : "bottom-half", "all", int or (z_min, z_max)
            Layers pooled (default the bottom half), as in :func:`depth_rows`.

        Returns
        -------
        Estimate
            A scalar; the same number as ``ChargeDistribution(depth=depth).sigma_f()``
            on the same networks.
        """
        self._require()
        rows = depth_rows(depth, self.geometry.depth)

        def f(s):
            b, s1, s2 = s["beads"][rows].sum(), s["sum"][rows].sum(), s["sum2"][rows].sum()
            return np.sqrt(max(s2 / b - (s1 / b) ** 2, 0.0))

        return self._jackknife(f)

    def plot(self, ax=None, **kwargs):
        """``sigma_f`` against the depth ``z`` (layers); returns the Axes.

        %(errorbar_plot)s
        """
        ax = _axes(ax)
        s, e = self.sigma_f()
        z = np.arange(len(s))
        ax.errorbar(z, s, yerr=e, **kwargs)
        ax.set_xlabel("depth $z$ (layers)")
        ax.set_ylabel(r"$\sigma_f$")
        return ax
