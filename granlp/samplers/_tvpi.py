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

The inequalities (:func:`inequalities`) and their laps (:func:`consistency`) are
here; the boxes, the visiting order, the draws and the layer's forces are those of
the regular lattice: :func:`granlp.samplers._propagate.window_kernel` is one kernel
for both, its bead physics and its layer system chosen at compile time from the
lattice record.
"""

import math

import numba
import numpy as np

from ..equations import p_interval_bounds, vertex_base
from .._kernels.window import HI, KP, LO, SG, V1, V2, Effort, crossed

__all__ = ["N_COND", "inequalities", "consistency"]

#: Conditions ``F >= 0`` of a lower bead's non-empty interval (``q >= 0`` twice, 9 differences).
N_COND = 11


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
def _slacks(pa, pb, up_a, up_b, has_a, has_b, w, vc, scratch, out):
    """All conditions ``F >= 0`` of the lower bead's non-empty interval at ``(pa, pb)``.

    ``up_a, up_b`` are ``(v1, kappa, Sigma)`` and ``(v2, kappa, Sigma)`` of the upper
    beads (their ``q`` at ``p = 0``, its slope, what they received); ``vc`` is the
    lower bead's row of ``Problem.interval_coefficients`` (the per-contact record's
    ``coef``); ``scratch`` (2, 3) receives its bounds;
    ``out`` receives :data:`N_COND` values: ``v1, v2`` (``q >= 0`` when ``kappa = 0``,
    else +inf) and the 9 differences upper - lower.
    """
    Q1 = S1 = Q2 = S2 = 0.0
    if has_a:
        Q1 = up_a[0] + up_a[1] * pa
        S1 = 0.5 * (up_a[2] + pa)
    if has_b:
        Q2 = up_b[0] - up_b[1] * pb
        S2 = 0.5 * (up_b[2] - pb)
    v1, v2 = vertex_base(Q1, Q2, S1, S2, w, vc[0], vc[2], vc[3], vc[4], vc[5])
    kap = vc[1]
    Sigma = S1 + S2
    lo_b = scratch[0]
    hi_b = scratch[1]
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


@numba.njit(cache=True, _nrt=False)
def inequalities(lat, z, ch, cons):
    """The two-variable inequalities layer ``z + 1`` imposes on layer ``z``; their number.

    ``cons = (ci, cf, f, scratch)``: constraint ``c`` reads ``cf[0, c] + cf[1, c] p_a
    + cf[2, c] p_b >= 0`` with ``a, b = ci[0, c], ci[1, c]`` (-1: absent), its
    coefficients read off
    :func:`_slacks` at three points.  Needs ``z + 1 < depth`` and the
    per-contact lattice record; ``ch`` holds layer ``z``'s boxes.
    """
    mask, ul, ur, w, coef = lat.mask, lat.ul, lat.ur, lat.w, lat.coef
    ci, cf, f, scratch = cons
    nc = 0
    for m in range(mask.shape[1]):
        if not mask[z + 1, m]:
            continue
        a = ul[z + 1, m]
        b = ur[z + 1, m]
        has_a = a >= 0
        has_b = b >= 0
        aa = a if has_a else 0
        bb = b if has_b else 0
        vc = coef[z + 1, m]
        up_a = (ch[V1, aa], ch[KP, aa], ch[SG, aa])
        up_b = (ch[V2, bb], ch[KP, bb], ch[SG, bb])
        for t in range(3):
            _slacks(1.0 if t == 1 else 0.0, 1.0 if t == 2 else 0.0, up_a, up_b, has_a, has_b, w, vc, scratch, f[t])
        for k in range(N_COND):
            if not (f[0, k] < math.inf):
                continue  # an absent bound: no condition
            ci[0, nc] = a
            ci[1, nc] = b
            cf[0, nc] = f[0, k]
            cf[1, nc] = (f[1, k] - f[0, k]) if has_a else 0.0
            cf[2, nc] = (f[2, k] - f[0, k]) if has_b else 0.0
            nc += 1
    return nc


@numba.njit(cache=True, _nrt=False)
def consistency(mask, z, ch, ci, cf, nc, tol, scale, effort):
    """Laps of bounds propagation over the inequalities until nothing moves; True when infeasible."""
    dead = False
    for lap in range(200):
        moved = 0.0
        for c in range(nc):
            a = ci[0, c]
            b = ci[1, c]
            F = cf[0, c]
            A = cf[1, c]
            B = cf[2, c]
            ctol = 1e-13 * (abs(F) + abs(A) * scale + abs(B) * scale + scale)
            # F + A pa + B pb >= 0
            thr = ctol / scale
            mb = 0.0
            if abs(B) > thr:
                mb = B * ch[HI, b] if B > 0 else B * ch[LO, b]
            ma = 0.0
            if abs(A) > thr:
                ma = A * ch[HI, a] if A > 0 else A * ch[LO, a]
            if abs(A) <= thr and abs(B) <= thr:
                if F < -tol:
                    dead = True
                continue
            # the bound on p_a from the extreme of B p_b, then the bound on p_b
            for side in range(2):
                v = a if side == 0 else b
                X = A if side == 0 else B
                mo = mb if side == 0 else ma
                if abs(X) > thr and mo == mo and abs(mo) < math.inf:
                    x = (-F - mo) / X
                    # widened by tol: the coefficients are read off by differences
                    x = x - tol if X > 0 else x + tol
                    if X > 0 and x > ch[LO, v]:
                        moved = max(moved, x - ch[LO, v])
                        ch[LO, v] = x
                    elif X < 0 and x < ch[HI, v]:
                        moved = max(moved, ch[HI, v] - x)
                        ch[HI, v] = x
            effort[Effort.STEPS] += 1
        effort[Effort.SWEEPS] += 1
        if crossed(mask, z, ch, tol):
            dead = True
        if dead or moved <= tol:
            break
    return dead
