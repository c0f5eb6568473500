"""One-layer window for per-contact angles: a cycle of two-variable inequalities.

With geometric disorder a bead's ``q1, q2`` move with its own ``p``
(``q1 = v1 + kappa p``, ``q2 = v2 - kappa p``; :func:`granlp.equations.vertex_base`),
so the condition that bead ``(z+1, m)`` has a non-empty interval is no longer a
difference constraint on ``p_a - p_b`` of its two upper neighbours but a set of
general linear inequalities ``F0 + ca p_a + cb p_b >= 0`` (two variables per
inequality): every lower bound of its interval (``p_interval_lin``: the cone edges
``a1``, ``b2`` and, when ``kappa != 0``, ``q >= 0``) must not exceed every upper
bound.  Each such difference is affine in ``(v1, v2, Sigma)`` of the lower bead,
hence in ``(p_a, p_b)``; its coefficients are read off by evaluating it at three
points.

The kernel here bounds each bead's ``p`` by **interval consistency** over these
inequalities (repeated laps of bounds propagation): a sound outer bound of the
exact one-layer interval, not the exact one (a cycle of general two-variable
inequalities needs more than intervals).  That is all the exact sampler's
``fallback="exact"`` needs: its lazy membership tests make the kept draws uniform
on the whole-network interval whatever outer bound the proposals use.  A dead end
(crossed bounds) proves that the layers above have no completion.
"""

import math

import numba
import numpy as np

from ..equations import p_interval_bounds, p_interval_lin, vertex_base, vertex_split

__all__ = ["general_window_kernel"]

OK, DEAD_END = 0, 1


@numba.njit(cache=True, inline="always")
def _bounds(v1, v2, kap, Sigma, vc, lo_out, hi_out):
    """:func:`granlp.equations.p_interval_bounds` of one bead, into two arrays of 3."""
    l0, l1, l2, h0, h1, h2 = p_interval_bounds(v1, v2, kap, Sigma, vc[6], vc[7], vc[8], vc[9], vc[10], vc[11],
                                               vc[12], vc[13])
    lo_out[0] = l0
    lo_out[1] = l1
    lo_out[2] = l2
    hi_out[0] = h0
    hi_out[1] = h1
    hi_out[2] = h2


@numba.njit(cache=True, inline="always")
def _slacks(pa, pb, Va, Ka, Sa, Vb, Kb, Sb, has_a, has_b, w, vc, lo_b, hi_b, out):
    """All conditions ``F >= 0`` of the lower bead's non-empty interval at ``(pa, pb)``.

    ``out`` receives 11 values: ``v1, v2`` (``q >= 0`` when ``kappa = 0``, else +inf)
    and the 9 differences upper - lower.
    """
    Q1 = S1 = Q2 = S2 = 0.0
    if has_a:
        Q1 = Va + Ka * pa
        S1 = 0.5 * (Sa + pa)
    if has_b:
        Q2 = Vb - Kb * pb
        S2 = 0.5 * (Sb - pb)
    v1, v2 = vertex_base(Q1, Q2, S1, S2, w, vc[0], vc[2], vc[3], vc[4], vc[5])
    kap = vc[1]
    Sigma = S1 + S2
    _bounds(v1, v2, kap, Sigma, vc, lo_b, hi_b)
    if kap == 0.0:
        out[0] = v1
        out[1] = v2
    else:
        out[0] = math.inf
        out[1] = math.inf
    n = 2
    for j in range(3):
        for k in range(3):
            out[n] = hi_b[j] - lo_b[k]
            n += 1


@numba.njit(cache=True)
def general_window_kernel(mask, cyclic, ul, ur, lid, w, vcoef, start, direction, rng, z0, z1, rtol,
                          resume_k, ovr_lo, ovr_hi, q1, q2, s1, s2, p, plo, phi, effort):
    """Draw layers ``z0 .. z1-1``, each ``p`` uniform in its outer one-layer interval.

    Same contract as :func:`granlp.samplers._propagate.window_kernel` (visiting
    order, ``resume_k`` / override, ``plo, phi``, return ``(z, status)``, ``effort``
    int64[4]: draws, propagation laps, constraint updates, dead ends) for per-contact
    angles: ``vcoef`` is ``Problem.interval_coefficients`` (depth, width, 14), which
    must have no NaN (every ``alpha > 0``).
    """
    D, W = mask.shape
    L = np.empty(W)
    U = np.empty(W)
    Sg = np.empty(W)
    V1 = np.empty(W)
    V2 = np.empty(W)
    KP = np.empty(W)
    lo_b = np.empty(3)
    hi_b = np.empty(3)
    f0 = np.empty(11)
    fa = np.empty(11)
    fb = np.empty(11)
    # constraints of the layer: bead a, bead b (-1: absent), F0, ca, cb
    ncmax = 11 * W
    ca_i = np.empty(ncmax, dtype=np.int64)
    cb_i = np.empty(ncmax, dtype=np.int64)
    cF = np.empty(ncmax)
    cA = np.empty(ncmax)
    cB = np.empty(ncmax)
    for z in range(z0, z1):
        load = 0.0
        nb = 0
        for i in range(W):
            if not mask[z, i]:
                continue
            if z == 0:
                Q1 = Q2 = 0.5 * lid[i]
                S1 = S2 = 0.0
            else:
                Q1 = S1 = Q2 = S2 = 0.0
                a = ul[z, i]
                if a >= 0:
                    Q1 = q1[z - 1, a]
                    S1 = s1[z - 1, a]
                b = ur[z, i]
                if b >= 0:
                    Q2 = q2[z - 1, b]
                    S2 = s2[z - 1, b]
            Sigma = S1 + S2
            v1, v2 = vertex_base(Q1, Q2, S1, S2, w, vcoef[z, i, 0], vcoef[z, i, 2], vcoef[z, i, 3],
                                 vcoef[z, i, 4], vcoef[z, i, 5])
            kap = vcoef[z, i, 1]
            lo, hi = p_interval_lin(v1, v2, kap, Sigma, vcoef[z, i, 6], vcoef[z, i, 7], vcoef[z, i, 8],
                                    vcoef[z, i, 9], vcoef[z, i, 10], vcoef[z, i, 11], vcoef[z, i, 12],
                                    vcoef[z, i, 13])
            Sg[i] = Sigma
            V1[i] = v1
            V2[i] = v2
            KP[i] = kap
            L[i] = lo
            U[i] = hi
            load += Q1 + Q2 + w
            nb += 1
        scale = 1.0 + load / max(nb, 1)
        tol = rtol * scale
        dead = False
        for i in range(W):
            if mask[z, i] and L[i] > U[i] + tol:
                dead = True
        # -- the two-variable inequalities from layer z+1 ---------------------------
        nc = 0
        if z + 1 < D and not dead:
            for m in range(W):
                if not mask[z + 1, m]:
                    continue
                a = ul[z + 1, m]
                b = ur[z + 1, m]
                has_a = a >= 0
                has_b = b >= 0
                aa = a if has_a else 0
                bb = b if has_b else 0
                vc = vcoef[z + 1, m]
                _slacks(0.0, 0.0, V1[aa], KP[aa], Sg[aa], V2[bb], KP[bb], Sg[bb], has_a, has_b, w, vc,
                        lo_b, hi_b, f0)
                _slacks(1.0, 0.0, V1[aa], KP[aa], Sg[aa], V2[bb], KP[bb], Sg[bb], has_a, has_b, w, vc,
                        lo_b, hi_b, fa)
                _slacks(0.0, 1.0, V1[aa], KP[aa], Sg[aa], V2[bb], KP[bb], Sg[bb], has_a, has_b, w, vc,
                        lo_b, hi_b, fb)
                for k in range(11):
                    if not (f0[k] < math.inf):
                        continue  # an absent bound: no condition
                    ca_i[nc] = a
                    cb_i[nc] = b
                    cF[nc] = f0[k]
                    cA[nc] = (fa[k] - f0[k]) if has_a else 0.0
                    cB[nc] = (fb[k] - f0[k]) if has_b else 0.0
                    nc += 1
        # -- interval consistency, then the draws in the visiting order ------------
        step = direction[z]
        i_vis = start[z] - step
        nvis = 0
        kk = -1
        while True:
            if not dead:
                for lap in range(200):
                    moved = 0.0
                    for c in range(nc):
                        a = ca_i[c]
                        b = cb_i[c]
                        A = cA[c]
                        B = cB[c]
                        F = cF[c]
                        ctol = 1e-13 * (abs(F) + abs(A) * scale + abs(B) * scale + scale)
                        # F + A pa + B pb >= 0
                        mb = 0.0
                        if abs(B) > ctol / scale:
                            mb = B * U[b] if B > 0 else B * L[b]
                        ma = 0.0
                        if abs(A) > ctol / scale:
                            ma = A * U[a] if A > 0 else A * L[a]
                        if abs(A) <= ctol / scale and abs(B) <= ctol / scale:
                            if F < -tol:
                                dead = True
                            continue
                        if abs(A) > ctol / scale and mb == mb and abs(mb) < math.inf:
                            x = (-F - mb) / A
                            # widened by tol: the coefficients are read off by differences
                            x = x - tol if A > 0 else x + tol
                            if A > 0 and x > L[a]:
                                moved = max(moved, x - L[a])
                                L[a] = x
                            elif A < 0 and x < U[a]:
                                moved = max(moved, U[a] - x)
                                U[a] = x
                        if abs(B) > ctol / scale and ma == ma and abs(ma) < math.inf:
                            x = (-F - ma) / B
                            x = x - tol if B > 0 else x + tol
                            if B > 0 and x > L[b]:
                                moved = max(moved, x - L[b])
                                L[b] = x
                            elif B < 0 and x < U[b]:
                                moved = max(moved, U[b] - x)
                                U[b] = x
                        effort[2] += 1
                    effort[1] += 1
                    for i in range(W):
                        if mask[z, i] and L[i] > U[i] + tol:
                            dead = True
                    if dead or moved <= tol:
                        break
            if dead:
                effort[3] += 1
                return z, DEAD_END
            kk += 1
            if kk >= W:
                break
            i_vis += step
            if i_vis == W:
                i_vis = 0
            elif i_vis < 0:
                i_vis = W - 1
            i = i_vis
            if not mask[z, i]:
                continue
            lo = L[i]
            hi = U[i]
            nvis += 1
            if z == z0 and nvis - 1 == resume_k:
                if ovr_lo > lo:
                    lo = ovr_lo
                if ovr_hi < hi:
                    hi = ovr_hi
            plo[z, i] = lo
            phi[z, i] = hi
            if z == z0 and nvis - 1 < resume_k:
                pv = p[z, i]
            elif hi > lo:
                pv = lo + (hi - lo) * rng.random()
                effort[0] += 1
            else:
                pv = 0.5 * (lo + hi)
                effort[0] += 1
            p[z, i] = pv
            L[i] = pv
            U[i] = pv
        for i in range(W):
            if mask[z, i]:
                pv = p[z, i]
                x1, x2 = vertex_split(Sg[i], pv)
                q1[z, i] = V1[i] + KP[i] * pv
                q2[z, i] = V2[i] - KP[i] * pv
                s1[z, i] = x1
                s2[z, i] = x2
    return z1, OK
