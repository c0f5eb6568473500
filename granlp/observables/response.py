"""Response to a localized overload (paper section 6, Figs. 10 and 11).

Set-up: a slab without gravity (``w = 0``) under a uniform lid ``C0`` on every top
bead except bead ``i0``, which bears ``C0 + dC0`` (``granlp.slab(..., lid=C0,
overload=(i0, dC0), weight=0)``).  The mean charge field ``<C(z, i)>`` over the
ensemble shows the excess propagating along the two 60 degree "light rays" from the
overloaded bead: the lower-right ray is the beads ``(z, i0)``, the lower-left ray the
beads ``(z, i0 - z)`` (docs/file-format.md indices; ``x = i + z/2``).  Without friction each ray
carries exactly ``dC0/2`` without loss.

The loss: ``C_max(z)``, the maximum over a layer of the mean charge, decays
linearly with the depth; ``kappa = -dC_max/dz`` (units of charge per layer, the
same units as ``C0``; positive for a loss) is the slope of a straight-line fit over a
stated window of layers.  The paper writes ``kappa = d(C_max)/dz`` and plots it
against ``dC0/C0`` (Fig. 11b); granlp reports the loss as a positive number.
"""

import numpy as np

from .base import DEFAULT_GROUPS, Observable, _axes
from .fits import fit_line

__all__ = ["OverloadResponse"]


class OverloadResponse(Observable):
    """Mean charge field under a localized overload, and the loss ``kappa``.

    Parameters
    ----------
    %(groups)s

    Notes
    -----
    The overloaded bead ``i0`` and ``dC0`` are read from the geometry
    (``params["overload"]`` of :func:`granlp.slab`; else the top bead with the
    largest lid charge, ``dC0`` its excess over the median lid charge).
    """

    name = "response"

    def __init__(self, groups=DEFAULT_GROUPS):
        super().__init__(groups)

    def _spec(self, geometry):
        D, W = geometry.mask.shape
        return {"sum": ((D, W), float), "sum2": ((D, W), float)}

    def _contributions(self, networks):
        C = networks.charge
        return {"sum": C, "sum2": C * C}

    # -- geometry of the overload ----------------------------------------------
    def overload(self):
        """``(i0, C0, dC0)``: overloaded column, background lid charge and excess.

        Returns
        -------
        i0 : int
            Column of the overloaded top bead.
        C0 : float
            Lid charge of the other top beads (units of the bead weight).
        dC0 : float
            Excess charge on bead ``i0``.
        """
        self._require()
        g = self.geometry
        C0 = float(np.median(g.lid[g.mask[0]]))
        ov = g.params.get("overload") if isinstance(g.params, dict) else None
        if ov is not None:
            i0, dc = int(ov[0]), float(ov[1])
        else:
            i0 = int(np.argmax(g.lid))
            dc = float(g.lid[i0] - C0)
        return i0, C0, dc

    def background(self):
        """Charge per bead without the overload, per layer: ``(load(z) - dC0)/n(z)``.

        Returns
        -------
        numpy.ndarray, shape (depth,)
            Units of the bead weight.
        """
        g = self.geometry
        _, _, dc = self.overload()
        return (g.layer_load() - dc) / g.mask.sum(axis=1)

    def relative_x(self):
        """Horizontal position ``x = i + z/2`` relative to the overloaded bead, wrapped
        to ``[-W/2, W/2)`` in a cyclic slab; shape (depth, width), bead diameters.

        Returns
        -------
        numpy.ndarray, shape (depth, width)
            Bead diameters.
        """
        g = self.geometry
        i0, _, _ = self.overload()
        x = g.x() - i0
        if g.cyclic:
            W = g.width
            x = (x + W / 2) % W - W / 2
        return x

    # -- estimates -------------------------------------------------------------
    def mean_charge(self):
        """``<C(z, i)>``, shape (depth, width).

        Returns
        -------
        Estimate
            Shape (depth, width), units of the bead weight.
        """
        return self._jackknife(lambda s: s["sum"] / s["_n"])

    def excess(self):
        """``<C(z, i)> - background(z)``: the mean excess charge field.

        Returns
        -------
        Estimate
            Shape (depth, width), units of the bead weight.
        """
        bg = self.background()[:, None]
        return self._jackknife(lambda s: s["sum"] / s["_n"] - bg)

    def ray_charges(self):
        """Mean charge on the two rays, shape (depth, 2): column 0 the lower-right ray
        ``(z, i0)``, column 1 the lower-left ray ``(z, i0 - z)`` (wrapped).

        Returns
        -------
        Estimate
            Shape (depth, 2), units of the bead weight.
        """
        self._require()
        g = self.geometry
        i0, _, _ = self.overload()
        z = np.arange(g.depth)
        right = i0 + 0 * z
        left = (i0 - z) % g.width if g.cyclic else i0 - z
        ok = (left >= 0) & (left < g.width)
        left = np.where(ok, left, 0)

        def f(s):
            m = s["sum"] / s["_n"]
            return np.stack([m[z, right], np.where(ok, m[z, left], np.nan)], axis=1)

        return self._jackknife(f)

    def c_max(self):
        """``C_max(z)``: the maximum over each layer of the mean charge (Fig. 11a).

        Returns
        -------
        Estimate
            Shape (depth,), units of the bead weight.
        """
        return self._jackknife(lambda s: (s["sum"] / s["_n"]).max(axis=1))

    def default_window(self):
        """Layers fitted for ``kappa`` by default: ``2 <= z <= min(depth - 1, W//2 - 1)``.

        Layers 0 and 1 are left out: the top beads receive no horizontal force
        (``S1 = S2 = 0``), so they split their charge equally, ``q1 = q2 = C0'/2``, and
        each ray bead of layer 1 carries exactly ``C0 + dC0/2`` whatever the friction (the paper: the top-layer loss "depends solely on the way we press
        on the material"), and the first mixing step ``z = 1 -> 2`` is a jump, not
        part of the linear decay.  Below ``z ~ W/2`` the rays of a cyclic slab of
        width ``W`` come back within a few beads of each other.

        Returns
        -------
        (int, int)
            First and last layer fitted.
        """
        g = self.geometry
        hi = g.depth - 1 if not g.cyclic else min(g.depth - 1, g.width // 2 - 1)
        return (2, max(hi, 3))

    def kappa(self, window=None):
        """Loss per layer ``kappa = -dC_max/dz`` from a straight-line fit (section 6).

        Parameters
        ----------
        window : (int, int), optional
            Layers ``z_lo <= z <= z_hi`` fitted (default :meth:`default_window`).

        Returns
        -------
        Estimate
            ``kappa`` in units of the lid charge per layer, jackknife error.
        """
        self._require()
        lo, hi = self.default_window() if window is None else window
        z = np.arange(self.geometry.depth)
        sel = (z >= lo) & (z <= hi)

        def f(s):
            cmax = (s["sum"] / s["_n"]).max(axis=1)
            return -fit_line(z[sel], cmax[sel])[1]

        return self._jackknife(f)

    def plot_profile(self, z, ax=None, excess=False, **kwargs):
        """Mean charge at depth ``z`` against the horizontal position (Fig. 10b).

        Parameters
        ----------
        z : int
            The layer.
        %(ax)s
        excess : bool
            Draw the excess over the background instead of the charge.
        %(errorbar_returns)s
        """
        ax = _axes(ax)
        est = self.excess() if excess else self.mean_charge()
        x = self.relative_x()[z]
        o = np.argsort(x)
        ax.errorbar(x[o], est.value[z][o], yerr=est.error[z][o], fmt=kwargs.pop("fmt", "o-"), ms=kwargs.pop("ms", 3), **kwargs)
        ax.set_xlabel("horizontal distance $x$ (bead diameters)")
        ax.set_ylabel(r"$\langle C\rangle - $ background" if excess else r"$\langle C\rangle$ (units of lid charge)")
        return ax

    def plot_c_max(self, ax=None, window=None, **kwargs):
        """``C_max(z)`` with the straight-line fit giving ``kappa`` (Fig. 11a).

        Parameters
        ----------
        %(ax)s
        window : (int, int), optional
            Layers of the fit (default :meth:`default_window`).
        %(errorbar_returns)s
        """
        ax = _axes(ax)
        c, e = self.c_max()
        z = np.arange(len(c))
        ax.errorbar(z, c, yerr=e, fmt=kwargs.pop("fmt", "o"), ms=kwargs.pop("ms", 3), **kwargs)
        lo, hi = self.default_window() if window is None else window
        sel = (z >= lo) & (z <= hi)
        a, b = fit_line(z[sel], c[sel])
        ax.plot(z[sel], a + b * z[sel], "k-", lw=1, label=rf"$\kappa = {-b:.3g}$")
        ax.set_xlabel("depth $z$ (layers)")
        ax.set_ylabel(r"$C_{\max}(z)$")
        return ax
