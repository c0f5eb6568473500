"""Recompute a network's forces below a prefix from given ``p``: the exact sampler's exact witnesses.

The exact sampler (:mod:`granlp.samplers.exact`, ``fallback="exact"``) proves that a
prefix of the visiting order has a completion by exhibiting one.  When a window LP
gives a point below the prefix (within the solver's tolerance), :func:`transplant`
turns it into an exact one: layer by layer, each bead's ``p`` is taken from the
point (``lambda = 0``), or from sheared coordinates ``u = p - lambda C`` of another
network (``C = Q1 + Q2`` the vertical charge the bead receives, as in
:mod:`granlp.samplers.uniform`), put inside the bead's own interval (the contact law
of eqs. 6-8 and 12, the same accessors as every kernel) when it falls outside, and the
forces follow by eq. (5).  No random numbers, no intervals to propagate: O(beads).
It succeeds iff no bead meets an empty interval; every bead then satisfies its
contact law given what it receives, i.e. the layers recomputed extend the prefix.
"""

import numba

from ..equations import vertex_split
from . import bead_base, bead_interval, bead_shift, incoming

__all__ = ["transplant"]


@numba.njit(cache=True)
def transplant(lat, q1, q2, s1, s2, p, u, z0, z1, keep, lam, margin):
    """Recompute every bead of layers ``z0 .. z1 - 1`` from sheared coordinates ``u``.

    Parameters
    ----------
    lat : Lattice
        The lattice record (:func:`granlp._kernels.lattice`), compact or per-contact.
    q1, q2, s1, s2, p : numpy.ndarray, shape (depth, width)
        The network, complete above layer ``z0`` and at the beads of layer ``z0``
        with ``keep[i]``; every other bead is overwritten (in place).
    u : numpy.ndarray, shape (depth, width)
        Sheared coordinates of the tail (``u = p - lambda C`` of a complete network).
    z0, z1 : int
        First layer recomputed and the layer after the last.
    keep : numpy.ndarray of bool, shape (width,)
        Beads of layer ``z0`` that belong to the prefix (left as they are).
    lam : float
        The shear ``lambda`` (0: ``u`` holds plain ``p``; ``u`` may then be ``p`` itself).
    margin : float
        A ``p`` outside its interval ``[lo, hi]`` is put at ``margin (hi - lo)`` inside
        the nearer end (``0 <= margin < 1/2``).

    Returns
    -------
    z : int
        ``z1`` when every bead got a ``p`` inside its interval (with ``z1 = depth``
        the arrays then hold a complete network); else the first layer with an empty interval (the
        arrays are complete above it only).
    moved : int
        Beads whose ``p`` was moved into its interval.
    """
    mask, ul, ur, lid, w, coef, slopes = lat.mask, lat.ul, lat.ur, lat.lid, lat.w, lat.coef, lat.slopes
    D, W = mask.shape
    moved = 0
    for z in range(z0, z1):
        for i in range(W):
            if not mask[z, i] or (z == z0 and keep[i]):
                continue
            Q1, Q2, T1, T2 = incoming(ul, ur, lid, q1, q2, s1, s2, z, i)
            Sigma = T1 + T2
            v1, v2 = bead_base(coef, z, i, Q1, Q2, T1, T2, w)
            lo, hi = bead_interval(coef, slopes, z, i, v1, v2, Sigma)
            if not hi >= lo:
                return z, moved
            x = u[z, i] + lam * (Q1 + Q2)
            if x < lo or x > hi:
                d = margin * (hi - lo)
                x = min(max(x, lo + d), hi - d)
                moved += 1
            a, b = bead_shift(coef, z, i, v1, v2, x)
            q1[z, i] = a
            q2[z, i] = b
            x1, x2 = vertex_split(Sigma, x)
            s1[z, i] = x1
            s2[z, i] = x2
            p[z, i] = x
    return z1, moved

