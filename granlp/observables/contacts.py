"""Contact status: how often the contact law is saturated (Coulomb limit or opening).

For each lower contact of each bead (docs/file-format.md: contact 1 lower-right, 2 lower-left)
the law reads ``n >= 0`` and ``mu_lo n <= t <= mu_hi n`` (eqs. 6-8, 12).  A contact is
*at the Coulomb limit* when ``t`` is within ``rtol * n`` of ``mu_lo n`` or ``mu_hi n``
(sliding is incipient), *open* when ``n <= rtol * C`` (it carries nothing).  The
paper's builder draws ``p`` uniformly in its interval, so the limits are reached only
where the interval is pinched; vertex (LP) samplers sit on them.  Used by the sampler
comparison ("fraction of contacts at the Coulomb limit").
"""

import numpy as np

from .base import DEFAULT_GROUPS, Observable, depth_rows

__all__ = ["ContactStatus"]


class ContactStatus(Observable):
    """Fractions of lower contacts at the Coulomb limit, and open.

    Parameters
    ----------
    depth : "bottom-half", "all", int or (z_min, z_max)
        Layers used (default ``"all"``).
    rtol : float
        Relative tolerance of "at the limit" (default 1e-9, in units of ``n``).
    %(groups)s

    Notes
    -----
    At ``mu = 0`` every closed contact is trivially at its (single) limit.
    """

    name = "contacts"
    CONFIG = ("depth", "rtol")

    def __init__(self, depth="all", rtol=1e-9, groups=DEFAULT_GROUPS):
        super().__init__(groups)
        self.depth = depth
        self.rtol = float(rtol)

    def _spec(self, geometry):
        i8 = np.int64
        return {"contacts": ((), i8), "at_limit": ((), i8), "at_lo": ((), i8), "at_hi": ((), i8), "open": ((), i8)}

    def _contributions(self, networks):
        rows = depth_rows(self.depth, networks.geometry.depth)
        n1, t1, n2, t2 = (a[:, rows] for a in networks.contacts())
        C = networks.charge[:, rows]
        m = np.broadcast_to(networks.geometry.mask[rows], C.shape)
        (lo1, hi1), (lo2, hi2) = networks.law.limits()
        out = {k: 0 for k in ("contacts", "at_limit", "at_lo", "at_hi", "open")}
        res = {k: np.zeros(len(networks), dtype=np.int64) for k in out}
        for n, t, lo, hi in ((n1, t1, lo1, hi1), (n2, t2, lo2, hi2)):
            tol = self.rtol * np.maximum(np.abs(n), 1e-300)
            closed = m & (n > self.rtol * np.maximum(C, 1e-300))
            a_lo = closed & (np.abs(t - lo * n) <= tol)
            a_hi = closed & (np.abs(hi * n - t) <= tol)
            res["contacts"] += m.sum(axis=(1, 2))
            res["open"] += (m & ~closed).sum(axis=(1, 2))
            res["at_lo"] += a_lo.sum(axis=(1, 2))
            res["at_hi"] += a_hi.sum(axis=(1, 2))
            res["at_limit"] += (a_lo | a_hi).sum(axis=(1, 2))
        return res

    def fraction_at_limit(self):
        """Fraction of contacts (open ones included in the denominator) at a Coulomb edge.

        Returns
        -------
        Estimate
            A scalar between 0 and 1.
        """
        return self._jackknife(lambda s: s["at_limit"] / s["contacts"])

    def fraction_open(self):
        """Fraction of contacts that carry no force.

        Returns
        -------
        Estimate
            A scalar between 0 and 1.
        """
        return self._jackknife(lambda s: s["open"] / s["contacts"])
