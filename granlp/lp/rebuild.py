"""Exact rebuild of a network from its free parameters, layer by layer (eq. 5).

An LP answer is only trusted after it has been recomputed forward from its ``p``
values with granlp's own equations and passed through the shared checker
(:func:`granlp.lp.verify.check_result`).  :func:`rebuild` is that recomputation.
"""

import numba
import numpy as np

from .. import _kernels as K
from ..equations import vertex_split

__all__ = ["rebuild"]


@numba.njit(cache=True)
def _rebuild_kernel(lat, p, fixed, fx, clamp, out):
    """Forward recursion of :func:`rebuild` (all physics from granlp.equations, via granlp._kernels).

    ``lat`` is the problem's per-contact lattice record (:func:`granlp._kernels.lattice`),
    ``p`` (depth, width) the free parameters, ``fixed`` (bool, depth x width) the beads
    that keep the values ``fx = (q1, q2, s1, s2)``; ``out = (q1, q2, s1, s2)`` receives
    the network.
    """
    mask, ul, ur, lr, ll, cyclic, lid, w, coef, slopes = lat
    fq1, fq2, fs1, fs2 = fx
    q1, q2, s1, s2 = out
    D, W = mask.shape
    for z in range(D):
        for i in range(W):
            if not mask[z, i]:
                continue
            if fixed[z, i]:
                q1[z, i] = fq1[z, i]
                q2[z, i] = fq2[z, i]
                s1[z, i] = fs1[z, i]
                s2[z, i] = fs2[z, i]
                continue
            Q1, Q2, S1, S2 = K.incoming(ul, ur, lid, q1, q2, s1, s2, z, i)
            S = S1 + S2
            n1, n2 = K.bead_base(coef, z, i, Q1, Q2, S1, S2, w)
            pp = p[z, i]
            m1, m2 = K.bead_shift(coef, z, i, n1, n2, pp)
            if clamp and m1 >= 0.0 and m2 >= 0.0:
                lo, hi = K.bead_interval_k(coef, slopes, z, i, n1, n2, S)
                if lo <= hi:
                    pp = min(max(pp, lo), hi)
            m1, m2 = vertex_split(S, pp)
            q1[z, i], q2[z, i] = K.bead_shift(coef, z, i, n1, n2, pp)
            s1[z, i] = m1
            s2[z, i] = m2


def rebuild(problem, formulation, x, fixed, fixed_x, clamp=True):
    """Recompute every bead forward from its ``p = s1 - s2`` (eq. 5, granlp.equations).

    Layer by layer, each free bead takes its ``q1, q2`` from
    :func:`~granlp.equations.vertex_base` given the (rebuilt) beads above, its ``p``
    from ``x``, clamped into its interval (:func:`~granlp.equations.p_interval_k`)
    when ``clamp`` and both ``q >= 0`` (used for interior-point answers: a move of
    the order of the solver tolerance; not for vertices, whose ``p`` sit exactly at
    interval ends, so that clamping would only add rounding), and its ``s1, s2``
    from :func:`~granlp.equations.vertex_split`.  Fixed beads keep their given
    values.  The result satisfies the equilibrium rows to rounding.

    Parameters
    ----------
    problem : Problem
    formulation : Formulation
        Of ``problem``.
    x : numpy.ndarray, shape (4N,)
        Physical point (only its ``p`` are read, and the fixed beads' values).
    fixed : numpy.ndarray of bool, shape (N,)
        Beads kept at ``fixed_x``.
    fixed_x : numpy.ndarray, shape (N, 4)
        Their ``(q1, q2, s1, s2)``.
    clamp : bool

    Returns
    -------
    numpy.ndarray, shape (4N,)
        The rebuilt point, physical units.
    """
    F = formulation
    q1, q2, s1, s2 = F.to_arrays(x)
    fmask = np.zeros(problem.shape, dtype=bool)
    fmask[F.bead_z[fixed], F.bead_i[fixed]] = True
    fx = F.to_arrays(np.asarray(fixed_x, dtype=float).ravel())
    p = s1 - s2
    out = [np.zeros(problem.shape) for _ in range(4)]
    _rebuild_kernel(K.lattice(problem), np.ascontiguousarray(p), fmask, tuple(fx), bool(clamp), tuple(out))
    return F.to_vector(*out)
