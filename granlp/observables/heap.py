"""Vertical charge at the base of the 30 degree heap (paper section 7, Figs. 12 and 13).

The heap is :func:`granlp.heap` (bottom row of ``base`` beads on the floor, each row
above 3 beads shorter).  The charge a bottom bead passes to the floor is
``C = q1 + q2`` (units of the bead weight); its position is ``x = i + z/2``
(docs/file-format.md), measured here from the centre of the bottom row.  The total over the
bottom row is exactly the weight of the heap (plus any lid).

Whether the mean profile shows a dip at the centre, and how it compares with the
frictionless heap, are results the paper withholds: :meth:`HeapBaseCharge.dip`
measures the centre-minus-shoulder difference with its error, for a stated choice of
centre and shoulder regions; nothing here assumes the answer.
"""

import numpy as np

from .base import DEFAULT_GROUPS, Observable, _axes

__all__ = ["HeapBaseCharge"]


class HeapBaseCharge(Observable):
    """Mean charge on the floor under each bottom bead of a heap (Fig. 13).

    Parameters
    ----------
    %(groups)s
    """

    name = "heap"

    def __init__(self, groups=DEFAULT_GROUPS):
        super().__init__(groups)

    def _spec(self, geometry):
        W = geometry.width
        return {"sum": ((W,), float), "sum2": ((W,), float)}

    def _contributions(self, networks):
        C = networks.charge[:, -1, :] * networks.geometry.mask[-1]
        return {"sum": C, "sum2": C * C}

    def x(self):
        """Positions of the bottom beads relative to the centre of the bottom row
        (bead diameters); NaN where no bead exists.

        Returns
        -------
        numpy.ndarray, shape (width,)
            Bead diameters.
        """
        self._require()
        g = self.geometry
        m = g.mask[-1]
        x = g.x()[-1].astype(float)
        xc = x[m].mean()
        return np.where(m, x - xc, np.nan)

    def _on_floor(self, moment):
        """Jackknife estimate of ``moment(mean, mean of squares)`` under each bottom bead, NaN off the heap."""
        m = self.geometry.mask[-1] if self.geometry is not None else None
        return self._jackknife(lambda s: np.where(m, moment(s["sum"] / s["_n"], s["sum2"] / s["_n"]), np.nan))

    def profile(self):
        """Mean charge ``<C(x)>`` on the floor, shape (width,); NaN off the heap.

        Returns
        -------
        Estimate
            Shape (width,), units of the bead weight.
        """
        return self._on_floor(lambda mean, mean2: mean)

    def fluctuation(self):
        """Standard deviation of the charge under each bottom bead, network to network.

        Returns
        -------
        Estimate
            Shape (width,), units of the bead weight; NaN off the heap.
        """
        return self._on_floor(lambda mean, mean2: np.sqrt(np.maximum(mean2 - mean ** 2, 0)))

    def total(self):
        """Mean total charge on the floor (equals the heap's weight plus lid, exactly).

        Returns
        -------
        Estimate
            A scalar, units of the bead weight.
        """
        return self._jackknife(lambda s: s["sum"].sum() / s["_n"])

    def dip(self, center=None, shoulder=None):
        """Centre minus shoulder of the mean profile (negative: a dip).

        Parameters
        ----------
        center : float, optional
            Half-width (bead diameters) of the central region ``|x| <= center``;
            default ``base / 20`` (at least 1).
        shoulder : (float, float), optional
            The shoulder region ``a < |x| <= b``; default ``(center, base / 7)``,
            inside the plateau of the frictionless heap (which ends near
            ``|x| = base / 6``).

        Returns
        -------
        Estimate
            ``mean C(center) - mean C(shoulder)``, units of the bead weight.  Each
            region's mean is the average of its even-``x`` and odd-``x`` bead means:
            the frictionless heap's floor charge alternates between two values from
            one bead to the next, and this weighting makes its dip exactly 0.
        """
        self._require()
        base = int(self.geometry.mask[-1].sum())
        a = max(base / 20.0, 1.0) if center is None else float(center)
        lo, hi = (a, max(base / 7.0, a + 2)) if shoulder is None else shoulder
        x = self.x()
        ax = np.abs(x)
        parity = np.where(np.isfinite(x), np.round(np.nan_to_num(x)) % 2, -1)
        cen = ax <= a
        sho = (ax > lo) & (ax <= hi)
        classes = []
        for region in (cen, sho):
            cl = [region & (parity == k) for k in (0, 1)]
            cl = [c for c in cl if c.any()]
            if not cl:
                raise ValueError("empty centre or shoulder region")
            classes.append(cl)

        def f(s):
            m = s["sum"] / s["_n"]
            c, sh = (np.mean([m[k].mean() for k in cl]) for cl in classes)
            return c - sh

        return self._jackknife(f)

    def plot(self, ax=None, **kwargs):
        """Mean floor charge against the position (Fig. 13); returns the Axes.

        %(plain_plot)s
        """
        ax = _axes(ax)
        x = self.x()
        p, e = self.profile()
        ok = np.isfinite(x)
        ax.errorbar(x[ok], p[ok], yerr=e[ok], fmt=kwargs.pop("fmt", "-"), **kwargs)
        ax.set_xlabel("horizontal position $x$ (bead diameters, from the centre)")
        ax.set_ylabel(r"$\langle C\rangle$ at the base (bead weights)")
        return ax
