"""Mean stress field (eq. 15) and the constitutive relation of eq. (14) (section 7, Fig. 14).

At each bead the stress is computed from the normal and tangential forces it
receives from above, ``N1, T1, N2, T2`` (docs/file-format.md, :func:`granlp.equations.stress`)::

    sxx = (N1 + N2)/4 - sqrt(3)/4 (T1 - T2)
    szz = 3/4 (N1 + N2) + sqrt(3)/4 (T1 - T2)
    sxz = sqrt(3)/4 (N1 - N2)

(compression positive, units of the bead weight per bead area as in the paper);
``StressField(definition="contact")`` uses the contact (Love-Weber) stress of the
same two forces instead (:func:`granlp.equations.contact_stress`): equal without
friction, of opposite tangential sign with it (docs/file-format.md's ``T`` against eq. 15's).  The
ensemble mean ``<s_ij>(z, i)`` is accumulated at every bead; the constitutive relation
is tested, as in Fig. 14, on ``sxx/szz`` against ``(sxz/szz)^2`` of the mean field,
one point per bead of a stated region.

Eq. (14) as printed, ``sxx = K szz + lambda sxz^2/szz + lambda' szz^2/szz + ...``, has
a last term identical to the first (``szz^2/szz = szz``), so ``K`` and ``lambda'``
cannot be told apart.  granlp fits by default the straight line the paper draws in
Fig. 14, ``sxx/szz = K + lambda (sxz/szz)^2``; with ``terms=("K", "lambda",
"lambda_prime")`` it adds ``lambda' (sxx/szz)^2``, i.e. reads the last term as
``lambda' sxx^2/szz``.  That reading is granlp's, not the paper's: quote it as such.
"""

from dataclasses import dataclass

import numpy as np

from .base import DEFAULT_GROUPS, Observable, _axes, depth_rows

__all__ = ["StressField", "ConstitutiveFit"]

_TERMS = ("K", "lambda", "lambda_prime")


@dataclass(eq=False)
class ConstitutiveFit:
    """Coefficients of the eq. (14) fit, with jackknife errors.

    ``fit["K"]`` is the coefficient's :class:`Estimate`.

    Parameters
    ----------
    coef : dict of str -> Estimate
        ``K``, ``lambda`` and (if fitted) ``lambda_prime``, dimensionless.
    terms : tuple of str
        The terms fitted.
    n_points : int
        Beads of the region used.
    region : str
        Description of the region.
    """

    coef: dict
    terms: tuple
    n_points: int
    region: str

    def __getitem__(self, k):
        return self.coef[k]

    def __repr__(self):
        s = ", ".join(f"{k} = {float(v.value):.4g} +- {float(v.error):.2g}" for k, v in self.coef.items())
        return f"ConstitutiveFit({s}; {self.n_points} points, {self.region})"


class StressField(Observable):
    """Ensemble mean of the stress tensor of eq. (15) at every bead.

    Parameters
    ----------
    %(groups)s
    definition : {"eq15", "contact"}
        ``"eq15"`` (default): eq. (15) as printed, with docs/file-format.md's ``N, T``;
        ``"contact"``: the contact (Love-Weber) stress of the received forces
        (:func:`granlp.equations.contact_stress`, per-contact angles), equal to eq.
        (15) without friction, of opposite tangential sign with it.
    """

    name = "stress"
    CONFIG = ("definition",)

    def __init__(self, groups=DEFAULT_GROUPS, definition="eq15"):
        if definition not in ("eq15", "contact"):
            from ..errors import InvalidParameterError

            raise InvalidParameterError(f"definition must be 'eq15' or 'contact', got {definition!r}")
        super().__init__(groups)
        self.definition = definition

    def _spec(self, geometry):
        s = geometry.mask.shape
        return {"sxx": (s, float), "szz": (s, float), "sxz": (s, float)}

    def _contributions(self, networks):
        sxx, szz, sxz = networks.stress(self.definition)
        m = networks.geometry.mask
        return {"sxx": sxx * m, "szz": szz * m, "sxz": sxz * m}

    def mean(self):
        """``(<sxx>, <szz>, <sxz>)`` at each bead, as Estimates of shape (depth, width).

        Returns
        -------
        tuple of Estimate
            ``<sxx>, <szz>, <sxz>``, each of shape (depth, width), units of the bead weight.
        """
        return tuple(self._jackknife(lambda s, k=k: s[k] / s["_n"]) for k in ("sxx", "szz", "sxz"))

    def layer_ratio(self):
        """``sum_i <sxx> / sum_i <szz>`` per layer (the slab's ``K(z)``), shape (depth,).

        Returns
        -------
        Estimate
            Shape (depth,), dimensionless.
        """
        return self._jackknife(lambda s: s["sxx"].sum(axis=1) / s["szz"].sum(axis=1))

    def region(self, region="interior"):
        """Boolean (depth, width) selection of beads.

        ``"interior"`` (default): beads that exist, below the top row, with both upper
        neighbours (the heap's surface beads are left out); ``"bottom-half"`` or any
        depth specification of :func:`~granlp.observables.base.depth_rows`: those
        rows, intersected with ``"interior"``; or a boolean array.

        Parameters
        ----------
        region : str, depth specification or numpy.ndarray of bool
            See above.

        Returns
        -------
        numpy.ndarray of bool, shape (depth, width)
        """
        self._require()
        g = self.geometry
        if isinstance(region, np.ndarray) and region.dtype == bool:
            return region & g.mask
        inner = g.mask & (g.upper_left >= 0) & (g.upper_right >= 0)
        inner[0] = False
        if isinstance(region, str) and region == "interior":
            return inner
        rows = depth_rows(region, g.depth)
        sel = np.zeros_like(inner)
        sel[rows] = True
        return inner & sel

    def constitutive_fit(self, region="interior", terms=("K", "lambda")):
        """Least-squares fit of eq. (14) over the mean field of a region (Fig. 14).

        ``sxx/szz = K + lambda (sxz/szz)^2 [+ lambda' (sxx/szz)^2]`` with one point per
        bead of ``region`` (beads with ``<szz> <= 0`` dropped), unweighted.

        Parameters
        ----------
        region : see :meth:`region`
        terms : tuple of "K", "lambda", "lambda_prime"
            Terms fitted (the module docstring explains ``lambda_prime``).  A slab,
            whose mean field has ``sxz ~ 0``, only determines ``K``: use
            ``terms=("K",)``.

        Returns
        -------
        ConstitutiveFit
        """
        terms = tuple(terms)
        if not terms or any(t not in _TERMS for t in terms):
            raise ValueError(f"terms must be a non-empty subset of {_TERMS}")
        sel = self.region(region)

        def f(s):
            n = s["_n"]
            xx, zz, xz = s["sxx"][sel] / n, s["szz"][sel] / n, s["sxz"][sel] / n
            ok = zz > 0
            r = xx[ok] / zz[ok]
            cols = {"K": np.ones(ok.sum()), "lambda": (xz[ok] / zz[ok]) ** 2, "lambda_prime": r ** 2}
            A = np.stack([cols[t] for t in terms], axis=1)
            if A.shape[0] < len(terms):
                return np.full(len(terms), np.nan)
            coef, *_ = np.linalg.lstsq(A, r, rcond=None)
            return coef

        est = self._jackknife(f)
        coef = {t: est[k] for k, t in enumerate(terms)}
        desc = "custom mask" if isinstance(region, np.ndarray) else str(region)
        return ConstitutiveFit(coef, terms, int(sel.sum()), f"region {desc}")

    def plot(self, ax=None, region="interior", fit=True, **kwargs):
        """``sxx/szz`` against ``(sxz/szz)^2`` of the mean field (Fig. 14).

        Parameters
        ----------
        %(ax)s
        region : str, depth specification or numpy.ndarray of bool
            Beads drawn and fitted (:meth:`region`).
        fit : bool
            Draw the straight-line fit of :meth:`constitutive_fit`.
        **kwargs
            Passed to :meth:`matplotlib.axes.Axes.plot` (``fmt`` for the marker).

        Returns
        -------
        matplotlib.axes.Axes
        """
        ax = _axes(ax)
        sel = self.region(region)
        (xx, _), (zz, _), (xz, _) = self.mean()
        ok = sel & (zz > 0)
        X = (xz[ok] / zz[ok]) ** 2
        r = xx[ok] / zz[ok]
        ax.plot(X, r, kwargs.pop("fmt", "."), **kwargs)
        if fit:
            c = self.constitutive_fit(region)
            xs = np.linspace(0, X.max() if len(X) else 1, 50)
            ax.plot(xs, c["K"].value + c["lambda"].value * xs, "k-", lw=1,
                    label=rf"$K = {c['K'].value:.3f}$, $\bar\lambda = {c['lambda'].value:.3f}$")
        ax.set_xlabel(r"$(\sigma_{xz}/\sigma_{zz})^2$")
        ax.set_ylabel(r"$\sigma_{xx}/\sigma_{zz}$")
        return ax
