"""A complete network's tail transplanted below a prefix: the exact sampler's cheap witnesses.

The exact sampler (:mod:`granlp.samplers.exact`, ``fallback="exact"``) proves that a
prefix of the visiting order has a completion by exhibiting one.  Instead of drawing
the rest of the network afresh, :func:`transplant` takes the sheared coordinates
``u = p - lambda C`` of a complete network ``X`` (``C = Q1 + Q2`` the vertical charge
a bead receives, as in :mod:`granlp.samplers.uniform`) and recomputes the forces of
every bead after the prefix from them, layer by layer: ``p = u + lambda C`` with the
new ``C``, put inside the bead's own interval (the contact law of eqs. 6-8 and 12,
the same helpers as every kernel) when it falls outside, then eq. (5).  In these
coordinates a change above perturbs the forces below by a response that decays with
depth, so a tail that fitted one prefix usually fits a nearby one.  The pass has no
random numbers and no intervals to propagate: O(beads).  It succeeds iff no bead
meets an empty interval; the result is then a complete network in which every bead
satisfies its contact law, i.e. a completion of the prefix.
"""

import numba

from ..equations import vertex_split
from . import bead_base, bead_interval, bead_shift, incoming

__all__ = ["transplant", "sheared"]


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


@numba.njit(cache=True)
def sheared(lat, q1, q2, p, lam, u):
    """``u = p - lambda C`` of every bead of a complete network, into ``u``.

    Parameters
    ----------
    lat : Lattice
    q1, q2, p : numpy.ndarray, shape (depth, width)
        The network's vertical forces and ``p``.
    lam : float
        The shear ``lambda``.
    u : numpy.ndarray, shape (depth, width)
        Receives the sheared coordinates (0 off the mask).
    """
    mask, ul, ur, lid = lat.mask, lat.ul, lat.ur, lat.lid
    D, W = mask.shape
    for z in range(D):
        for i in range(W):
            if not mask[z, i]:
                u[z, i] = 0.0
                continue
            Q1, Q2, _, _ = incoming(ul, ur, lid, q1, q2, q1, q2, z, i)
            u[z, i] = p[z, i] - lam * (Q1 + Q2)
