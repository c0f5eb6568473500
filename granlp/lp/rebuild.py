"""Exact rebuild of a network from its free parameters, layer by layer (eq. 5).

An LP answer is only trusted after it has been recomputed forward from its ``p``
values with granlp's own equations and passed through the shared checker
(:func:`granlp.lp.verify.check_result`).  :func:`rebuild` is that recomputation.
"""

import numba
import numpy as np

from ..equations import p_interval_k, vertex_base, vertex_split

__all__ = ["rebuild"]


@numba.njit(cache=True)
def _rebuild_kernel(mask, ul, ur, lid, w, slopes, vcoef, p, fixed, fq1, fq2, fs1, fs2, clamp, q1, q2, s1, s2):
    """Forward recursion of :meth:`LinearProgram.rebuild` (all physics from granlp.equations).

    ``slopes`` (depth, width, 4) and ``vcoef`` (depth, width, 6) are the problem's
    per-contact cones and eq. (5) coefficients.
    """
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
            if z == 0:
                Q1 = 0.5 * lid[i]
                Q2 = 0.5 * lid[i]
                S1 = 0.0
                S2 = 0.0
            else:
                Q1 = 0.0
                Q2 = 0.0
                S1 = 0.0
                S2 = 0.0
                a = ul[z, i]
                if a >= 0:
                    Q1 = q1[z - 1, a]
                    S1 = s1[z - 1, a]
                b = ur[z, i]
                if b >= 0:
                    Q2 = q2[z - 1, b]
                    S2 = s2[z - 1, b]
            S = S1 + S2
            kap = vcoef[z, i, 1]
            n1, n2 = vertex_base(Q1, Q2, S1, S2, w, vcoef[z, i, 0], vcoef[z, i, 2], vcoef[z, i, 3],
                                 vcoef[z, i, 4], vcoef[z, i, 5])
            pp = p[z, i]
            if clamp and n1 + kap * pp >= 0.0 and n2 - kap * pp >= 0.0:
                lo, hi = p_interval_k(n1, n2, kap, S, slopes[z, i, 0], slopes[z, i, 1], slopes[z, i, 2],
                                      slopes[z, i, 3])
                if lo <= hi:
                    pp = min(max(pp, lo), hi)
            m1, m2 = vertex_split(S, pp)
            q1[z, i] = n1 + kap * pp
            q2[z, i] = n2 - kap * pp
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
    g = problem.geometry
    q1, q2, s1, s2 = F.to_arrays(x)
    fmask = np.zeros(problem.shape, dtype=bool)
    fmask[F.bead_z[fixed], F.bead_i[fixed]] = True
    fx = F.to_arrays(np.asarray(fixed_x, dtype=float).ravel())
    p = s1 - s2
    out = [np.zeros(problem.shape) for _ in range(4)]
    _rebuild_kernel(g.mask, g.upper_left, g.upper_right, np.asarray(g.lid, dtype=float), float(g.weight),
                    np.ascontiguousarray(problem.bead_slopes, dtype=float),
                    np.ascontiguousarray(problem.vertex_coefficients, dtype=float),
                    p, fmask, *fx, bool(clamp), *out)
    return F.to_vector(*out)
