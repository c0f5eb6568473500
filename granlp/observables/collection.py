"""The collection parameter ``<beta>(f)`` (paper section 4, Figs. 7 and 9).

``beta = (q2 - q1)/(Q2 - Q1)`` for a bead receiving ``Q1`` (upper-left) and ``Q2``
(upper-right) and passing ``q1`` (lower-right) and ``q2`` (lower-left) down
(docs/file-format.md).  In these conventions it equals eq. (11),
``beta = -1 + 2 t Sigma/(Q1 - Q2)`` with ``Sigma = S1 + S2`` and ``t = tan 60``, and
the redistribution fraction is ``q~1 = 1/2 - beta/2 (Q2 - Q1)/C`` (docs/file-format.md corrects
the sign printed in the paper).  A frictionless bead has ``beta = 1``: each diagonal
carries its charge straight through.  ``beta > 1`` is a collection, ``0 < beta < 1`` a
redistribution, ``beta < 0`` an anti-collection (Fig. 6).
"""

import numpy as np

from .base import DEFAULT_GROUPS, Observable, _axes, depth_rows

__all__ = ["CollectionProfile", "beta_eq11", "DEFAULT_BETA_EDGES"]

#: Default bins of ``f`` for ``<beta>(f)``: width 0.2 centred on 0.2, 0.4, ..., so that
#: ``f = 1`` and ``f = 3`` are bin centres; the first bin is [0, 0.1].
DEFAULT_BETA_EDGES = np.concatenate([[0.0], np.arange(0.1, 8.0, 0.2)])


def beta_eq11(networks):
    """``beta`` from the horizontal charge, eq. (11): ``-1 + 2 t (S1 + S2)/(Q1 - Q2)``.

    NaN where ``Q1 = Q2``.  Equal to :meth:`granlp.Networks.beta` up to rounding.

    Parameters
    ----------
    networks : Networks
        Any networks.

    Returns
    -------
    numpy.ndarray, shape (n, depth, width)
        Dimensionless ``beta`` of every bead.
    """
    from ..equations import TAN

    Q1, Q2, S1, S2 = networks.incoming()
    d = Q1 - Q2
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(d != 0, -1.0 + 2.0 * TAN * (S1 + S2) / d, np.nan)


class CollectionProfile(Observable):
    """``<beta>`` as a function of the rescaled charge ``f`` of the bead (Fig. 7).

    Only beads with a significant charge difference on the top,
    ``|Q1 - Q2| / (Q1 + Q2) > cut`` (the paper's ``cut = 0.1``), enter, to avoid the
    divergence of ``beta`` at ``Q1 = Q2``; ``f = C/<C(z)>`` is the bead's own
    rescaled charge (``C = q1 + q2 = Q1 + Q2 + w``).

    Parameters
    ----------
    edges : array_like, optional
        Bins in ``f`` (default :data:`DEFAULT_BETA_EDGES`).
    depth : "bottom-half", "all", int or (z_min, z_max)
        Layers used (default ``"bottom-half"`` as in Figs. 7 and 9).
    cut : float
        Threshold on ``|Q1 - Q2|/(Q1 + Q2)`` (default 0.1).
    %(groups)s
    """

    name = "beta"
    CONFIG = ("edges", "depth", "cut")

    def __init__(self, edges=None, depth="bottom-half", cut=0.1, groups=DEFAULT_GROUPS):
        super().__init__(groups)
        self.edges = np.asarray(DEFAULT_BETA_EDGES if edges is None else edges, dtype=float)
        self.depth = depth
        self.cut = float(cut)

    @property
    def centers(self):
        """Bin centres in ``f``, shape (bins,)."""
        return 0.5 * (self.edges[1:] + self.edges[:-1])

    def _spec(self, geometry):
        nb = len(self.edges) - 1
        return {"count": ((nb,), np.int64), "sum": ((nb,), float), "sum2": ((nb,), float),
                "kept": ((), np.int64), "beads": ((), np.int64)}

    def _contributions(self, networks):
        n = len(networks)
        rows = depth_rows(self.depth, networks.geometry.depth)
        Q1, Q2, _, _ = (a[:, rows] for a in networks.incoming())
        beta = np.asarray(networks.beta[:, rows])
        f = networks.f[:, rows]
        m = np.broadcast_to(networks.geometry.mask[rows], f.shape)
        tot = Q1 + Q2
        with np.errstate(invalid="ignore", divide="ignore"):
            keep = m & (tot > 0) & (np.abs(Q1 - Q2) > self.cut * tot) & np.isfinite(beta) & np.isfinite(f)
        nb = len(self.edges) - 1
        j = np.searchsorted(self.edges, f, side="right") - 1
        keep &= (j >= 0) & (j < nb)
        rows_idx = np.broadcast_to(np.arange(n)[:, None, None], f.shape)
        count = np.zeros((n, nb), dtype=np.int64)
        s1 = np.zeros((n, nb))
        s2 = np.zeros((n, nb))
        r, jj, b = rows_idx[keep], j[keep], beta[keep]
        np.add.at(count, (r, jj), 1)
        np.add.at(s1, (r, jj), b)
        np.add.at(s2, (r, jj), b * b)
        return {"count": count, "sum": s1, "sum2": s2, "kept": keep.sum(axis=(1, 2)), "beads": m.sum(axis=(1, 2))}

    def mean(self):
        """``<beta>`` per bin of ``f`` (NaN in empty bins).

        Returns
        -------
        Estimate
            Shape (bins,), dimensionless.
        """
        return self._jackknife(lambda s: s["sum"] / s["count"])

    def std(self):
        """Standard deviation of ``beta`` per bin (the paper: "of the order of 1").

        Returns
        -------
        Estimate
            Shape (bins,), dimensionless.
        """
        return self._jackknife(lambda s: np.sqrt(np.maximum(s["sum2"] / s["count"] - (s["sum"] / s["count"]) ** 2, 0.0)))

    def overall(self):
        """``<beta>`` over all kept beads, whatever their ``f``.

        Returns
        -------
        Estimate
            A scalar, dimensionless.
        """
        return self._jackknife(lambda s: s["sum"].sum() / s["count"].sum())

    def kept_fraction(self):
        """Fraction of the beads of the depth range that pass the cut.

        Returns
        -------
        float
            Between 0 and 1.
        """
        self._require()
        return float(self.state["kept"].sum() / self.state["beads"].sum())

    def at(self, f):
        """``<beta>`` in the bin containing ``f`` (e.g. ``at(1)``, ``at(3)``).

        Parameters
        ----------
        f : float
            Rescaled charge.

        Returns
        -------
        Estimate
            A scalar, dimensionless.
        """
        j = int(np.searchsorted(self.edges, f, side="right") - 1)
        if not 0 <= j < len(self.edges) - 1:
            raise ValueError(f"f = {f} is outside the bins")
        return self.mean()[j]

    def plot(self, ax=None, min_count=10, **kwargs):
        """``<beta>(f)`` with error bars.

        Parameters
        ----------
        ax : matplotlib.axes.Axes, optional
            Axes to draw on (default: a new figure); one call per ensemble.
        min_count : int
            Bins with fewer beads are not drawn.
        %(errorbar_returns)s
            With a dotted line at ``beta = 1`` (frictionless), drawn once per Axes.
        """
        ax = _axes(ax)
        m, e = self.mean()
        ok = self.state["count"].sum(axis=0) >= min_count
        ax.errorbar(self.centers[ok], m[ok], yerr=e[ok], fmt=kwargs.pop("fmt", "o-"), ms=kwargs.pop("ms", 3), **kwargs)
        if not any(line.get_gid() == "granlp-beta-1" for line in ax.lines):
            ax.axhline(1.0, color="k", lw=0.5, ls=":").set_gid("granlp-beta-1")
        ax.set_xlabel(r"$f = C/\langle C(z)\rangle$")
        ax.set_ylabel(r"$\langle\beta\rangle$")
        return ax
