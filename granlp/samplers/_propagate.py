"""Compiled kernels of the exact sequential sampler (:mod:`granlp.samplers.exact`).

The one-layer window (``K = 1``) is solved *exactly*, by the structure of the
equations (docs/file-format.md, paper eqs. 4-8):

* given layer ``z - 1`` complete, every bead ``(z, j)`` of layer ``z`` has its
  ``Q1, Q2, Sigma`` and hence ``q1, q2`` fixed (eq. 5), and its ``p_j`` lies in the box
  ``[lo_j, hi_j]`` of :func:`granlp.equations.p_interval`;
* bead ``(z+1, j)`` receives ``Q1' = q1(z, j)``, ``Q2' = q2(z, j+1)`` (fixed) and
  ``Sigma' = s1(z, j) + s2(z, j+1) = (Sigma_j + p_j)/2 + (Sigma_{j+1} - p_{j+1})/2``;
  its own interval is non-empty exactly when ``Sigma'`` lies in an interval
  ``[sig_lo, sig_hi]`` (:func:`sigma_interval`), i.e. when the *difference*
  ``p_j - p_{j+1}`` lies in ``[2 sig_lo - Sigma_j - Sigma_{j+1},
  2 sig_hi - Sigma_j - Sigma_{j+1}]``;
* the layer is therefore a chain (a cycle for the slab) of difference constraints
  plus a box per variable.  Its tight bounds are shortest-path distances from a
  source node (Bellman-Ford); on a cycle every simple path is monotone in one
  direction, so two laps of relaxation in each direction give them exactly, and the
  system is feasible iff no bound crosses, no edge is empty and the two laps are
  non-negative (the sum of the differences round the cycle is 0).  Fixing one ``p``
  inside its tight bounds keeps the system feasible; its effect is propagated
  outwards in both directions until nothing changes (at most one lap).

These tight bounds are the exact conditional intervals of the ``K = 1`` window: the
set of ``p_j`` for which the rest of the layer can be drawn so that every bead of
layer ``z + 1`` still has a non-empty interval.  Performance note (the builder's
lesson): everything per bead is written inline in one kernel.
"""

import math

import numba
import numpy as np

from ..equations import p_interval, vertex_charges, vertex_split

__all__ = ["sigma_interval", "window_kernel", "propagate_rows", "certify_kernel", "EFFORT_FIELDS",
           "CERT_EFFORT_FIELDS", "DEAD_END", "OK", "NEED_LP"]

#: Fields of the ``effort`` array filled by :func:`window_kernel`.
EFFORT_FIELDS = ("draws", "sweeps", "steps", "dead_ends")
#: Fields of the ``effort`` array filled by :func:`certify_kernel`.
CERT_EFFORT_FIELDS = EFFORT_FIELDS + ("certificates", "uncertified")
OK, DEAD_END = 0, 1


@numba.njit(cache=True, inline="always")
def sigma_interval(Q1, Q2, w, a1, b1, a2, b2):
    """Horizontal charges ``Sigma`` for which a bead receiving ``Q1, Q2`` has a ``p``.

    The bead passes ``q1 = c1 + e1 Sigma``, ``q2 = c2 + e2 Sigma`` down
    (:func:`granlp.equations.vertex_charges`, eq. 5; the affine coefficients are read
    off that function) and splits ``Sigma = s1 + s2`` with ``a1 q1 <= s1 <= b1 q1``,
    ``a2 q2 <= s2 <= b2 q2`` (the cone of :func:`granlp.equations.cone_slopes`).  Its
    interval of :func:`granlp.equations.p_interval` is non-empty iff ``q1, q2 >= 0``
    and ``a1 q1 + a2 q2 <= Sigma <= b1 q1 + b2 q2``: four linear inequalities in
    ``Sigma``.

    Parameters
    ----------
    Q1, Q2 : float
        Vertical charges received from the upper-left and upper-right neighbours
        (bead weights; 0 where a neighbour is missing).
    w : float
        Bead weight.
    a1, b1, a2, b2 : float
        Cone slopes.

    Returns
    -------
    lo, hi : float
        The interval of ``Sigma`` (empty when ``lo > hi``).
    """
    c1, c2 = vertex_charges(Q1, Q2, 0.0, w)
    u1, u2 = vertex_charges(Q1, Q2, 1.0, w)
    e1 = u1 - c1
    e2 = u2 - c2
    lo = -math.inf
    hi = math.inf
    # each constraint reads alpha + beta * Sigma >= 0
    for k in range(4):
        if k == 0:
            alpha = c1
            beta = e1
        elif k == 1:
            alpha = c2
            beta = e2
        elif k == 2:  # Sigma - a1 q1 - a2 q2 >= 0
            alpha = -(a1 * c1 + a2 * c2)
            beta = 1.0 - a1 * e1 - a2 * e2
        else:  # b1 q1 + b2 q2 - Sigma >= 0
            alpha = b1 * c1 + b2 * c2
            beta = b1 * e1 + b2 * e2 - 1.0
        if beta > 0.0:
            x = -alpha / beta
            if x > lo:
                lo = x
        elif beta < 0.0:
            x = -alpha / beta
            if x < hi:
                hi = x
        elif alpha < 0.0:
            return math.inf, -math.inf
    return lo, hi


# ---------------------------------------------------------------------------
# K >= 2: interval consistency over the rows of the whole-network LP
# ---------------------------------------------------------------------------
@numba.njit(cache=True)
def propagate_rows(indptr, indices, data, row_lo, row_hi, rows, cl, cu, free, max_sweeps, rtol, scale):
    """Bounds propagation (interval consistency) over a set of linear rows.

    Each row ``r`` of ``A`` (CSR ``indptr, indices, data``) reads
    ``row_lo[r] <= sum_k A[r, k] x_k <= row_hi[r]``; the column bounds ``cl <= x <= cu``
    (finite) are tightened in place, only where ``free[k]`` is true, by the standard
    activity argument, sweeping over ``rows`` until no bound moves by more than
    ``rtol * scale`` or ``max_sweeps`` sweeps were made.  The result is an *outer*
    approximation of the projection of the polytope on each column: sound (a point
    of the polytope never leaves the bounds) but not tight in general.

    Returns
    -------
    (sweeps, infeasible) : (int, bool)
        ``infeasible`` when some bound crossed by more than the tolerance: then no
        point satisfies the rows (a proof, up to rounding).
    """
    tol = rtol * scale
    sweeps = 0
    for sw in range(max_sweeps):
        sweeps += 1
        moved = 0.0
        for rr in range(rows.size):
            r = rows[rr]
            lo_r = row_lo[r]
            hi_r = row_hi[r]
            mn = 0.0
            mx = 0.0
            for e in range(indptr[r], indptr[r + 1]):
                a = data[e]
                k = indices[e]
                if a > 0.0:
                    mn += a * cl[k]
                    mx += a * cu[k]
                else:
                    mn += a * cu[k]
                    mx += a * cl[k]
            if mn > hi_r + tol or mx < lo_r - tol:
                return sweeps, True
            for e in range(indptr[r], indptr[r + 1]):
                k = indices[e]
                if not free[k]:
                    continue
                a = data[e]
                if a > 0.0:
                    rest_mn = mn - a * cl[k]
                    rest_mx = mx - a * cu[k]
                    if hi_r < math.inf:
                        x = (hi_r - rest_mn) / a
                        if x < cu[k]:
                            d = cu[k] - x
                            if d > moved:
                                moved = d
                            cu[k] = x
                    if lo_r > -math.inf:
                        x = (lo_r - rest_mx) / a
                        if x > cl[k]:
                            d = x - cl[k]
                            if d > moved:
                                moved = d
                            cl[k] = x
                else:
                    rest_mn = mn - a * cu[k]
                    rest_mx = mx - a * cl[k]
                    if hi_r < math.inf:
                        x = (hi_r - rest_mn) / a
                        if x > cl[k]:
                            d = x - cl[k]
                            if d > moved:
                                moved = d
                            cl[k] = x
                    if lo_r > -math.inf:
                        x = (lo_r - rest_mx) / a
                        if x < cu[k]:
                            d = cu[k] - x
                            if d > moved:
                                moved = d
                            cu[k] = x
                if cl[k] > cu[k] + tol:
                    return sweeps, True
                # the activities of the row change with the bound: recompute lazily
                mn = 0.0
                mx = 0.0
                for e2 in range(indptr[r], indptr[r + 1]):
                    a2 = data[e2]
                    k2 = indices[e2]
                    if a2 > 0.0:
                        mn += a2 * cl[k2]
                        mx += a2 * cu[k2]
                    else:
                        mn += a2 * cu[k2]
                        mx += a2 * cl[k2]
        if moved <= tol:
            break
    return sweeps, False


@numba.njit(cache=True)
def window_kernel(mask, cyclic, ul, ur, lid, w, slopes, start, direction, rng, z0, z1, rtol,
                  K, indptr, indices, data, row_lo, row_hi, cl0, cu0, bead_index, n_beads,
                  max_sweeps, replay, resume_k, ovr_lo, ovr_hi, q1, q2, s1, s2, p, plo, phi, effort):
    """Draw layers ``z0 .. z1-1``, each ``p`` uniform in its window-``K`` interval.

    ``K = 1``: the exact one-layer window (module docstring), O(width) per layer.
    ``K >= 2``: the same chain, alternated with bounds propagation
    (:func:`propagate_rows`) over the rows of the whole-network LP (CSR
    ``indptr, indices, data``, bounds ``row_lo, row_hi``; :mod:`granlp.lp.formulation`)
    of the beads of layers ``z+1 .. z+K``, starting from the valid column bounds
    ``cl0, cu0``; until neither moves.  The interval is then an outer approximation
    of the exact window-``K`` interval, at least as tight as ``K = 1``.

    Layers above ``z0`` must be complete in ``q1, q2, s1, s2``.  The interval used by
    each bead is written to ``plo, phi``; the visiting order of layer ``z`` starts at
    ``start[z]`` and goes in ``direction[z]`` (+1 or -1), round the layer.  With
    ``replay`` true nothing is drawn: each bead takes the ``p`` already in ``p`` (a
    given history), and ``plo, phi`` receive the intervals along that history.
    In layer ``z0`` the first ``resume_k`` beads of the visiting order are replayed
    from ``p`` the same way, and the next one is drawn in its interval intersected
    with ``[ovr_lo, ovr_hi]`` (a redraw after a rejection; ``resume_k = 0`` and an
    infinite override draw layer ``z0`` afresh).

    Returns
    -------
    (z, status) : (int, int)
        ``(z1, OK)`` when complete; ``(z, DEAD_END)`` when the window system of
        layer ``z`` is infeasible given the layers above (layer ``z`` not written).
        ``effort`` (int64[4]) accumulates draws, chain sweeps (full relaxation laps
        and row-propagation sweeps), incremental propagation steps and dead ends.
    """
    D, W = mask.shape
    a1, b1, a2, b2 = slopes[0], slopes[1], slopes[2], slopes[3]
    L = np.empty(W)
    U = np.empty(W)
    Sg = np.empty(W)
    V1 = np.empty(W)
    V2 = np.empty(W)
    elo = np.empty(W)
    ehi = np.empty(W)
    edge = np.zeros(W, dtype=np.bool_)
    use_rows = K >= 2
    # the column bounds of the window rows exist only for K >= 2 (a copy per call)
    ncol = cl0.size if use_rows else 0
    cl = cl0.copy() if use_rows else np.empty(0)
    cu = cu0.copy() if use_rows else np.empty(0)
    free = np.ones(ncol, dtype=np.bool_)
    laps = 2 if cyclic else 1
    for z in range(z0, z1):
        # -- boxes of layer z ------------------------------------------------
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
            v1, v2 = vertex_charges(Q1, Q2, Sigma, w)
            lo, hi = p_interval(v1, v2, Sigma, a1, b1, a2, b2)
            Sg[i] = Sigma
            V1[i] = v1
            V2[i] = v2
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
        # -- difference constraints from layer z+1 ------------------------------
        for j in range(W):
            edge[j] = False
        allc = cyclic
        if z + 1 < D and not dead:
            for m in range(W):
                if not mask[z + 1, m]:
                    allc = False
                    continue
                a = ul[z + 1, m]
                b = ur[z + 1, m]
                Q1 = V1[a] if a >= 0 else 0.0
                Q2 = V2[b] if b >= 0 else 0.0
                sl, sh = sigma_interval(Q1, Q2, w, a1, b1, a2, b2)
                if a >= 0 and b >= 0:
                    edge[a] = True
                    elo[a] = 2.0 * sl - Sg[a] - Sg[b]
                    ehi[a] = 2.0 * sh - Sg[a] - Sg[b]
                    if elo[a] > ehi[a] + tol:
                        dead = True
                else:
                    allc = False
                    if a >= 0:
                        x = 2.0 * sl - Sg[a]
                        if x > L[a]:
                            L[a] = x
                        x = 2.0 * sh - Sg[a]
                        if x < U[a]:
                            U[a] = x
                    elif b >= 0:
                        x = Sg[b] - 2.0 * sh
                        if x > L[b]:
                            L[b] = x
                        x = Sg[b] - 2.0 * sl
                        if x < U[b]:
                            U[b] = x
                    elif sl > tol or sh < -tol:
                        dead = True
        # -- the rows of the window (K >= 2) ------------------------------------
        zk = min(z + K, D - 1)
        win = use_rows and z + 1 < D
        nrows = 0
        rows = np.empty(0, dtype=np.int64)
        if win:
            # freeze what is fixed: layer z-1 entirely, the q's of layer z
            for i in range(W):
                if mask[z, i]:
                    k = bead_index[z, i]
                    cl[4 * k] = cu[4 * k] = V1[i]
                    cl[4 * k + 1] = cu[4 * k + 1] = V2[i]
                    free[4 * k] = False
                    free[4 * k + 1] = False
                    cl[4 * k + 2] = cl0[4 * k + 2]
                    cu[4 * k + 2] = cu0[4 * k + 2]
                    cl[4 * k + 3] = cl0[4 * k + 3]
                    cu[4 * k + 3] = cu0[4 * k + 3]
                if z > 0 and mask[z - 1, i]:
                    k = bead_index[z - 1, i]
                    for v in range(4):
                        free[4 * k + v] = False
            for zz in range(z + 1, zk + 1):
                for i in range(W):
                    if mask[zz, i]:
                        nrows += 7
            rows = np.empty(nrows, dtype=np.int64)
            nrows = 0
            for zz in range(z + 1, zk + 1):
                for i in range(W):
                    if mask[zz, i]:
                        k = bead_index[zz, i]
                        for v in range(4):
                            cl[4 * k + v] = cl0[4 * k + v]
                            cu[4 * k + v] = cu0[4 * k + v]
                        for r in range(3):
                            rows[nrows] = 3 * k + r
                            nrows += 1
                        for r in range(4):
                            rows[nrows] = 3 * n_beads + 4 * k + r
                            nrows += 1
        # -- tight bounds; pinned bead = -1 means all beads still free ------------
        first = True
        pinned = -1
        kk = -1
        nvis = 0
        step = direction[z]
        i_vis = start[z] - step
        while True:
            if not dead:
                for rnd in range(50):
                    if first or pinned < 0 or win:
                        # full relaxation: two laps each way (one on a path)
                        for rep in range(laps):
                            for j in range(W):
                                if edge[j]:
                                    k = j + 1
                                    if k == W:
                                        k = 0
                                    x = L[j] - ehi[j]
                                    if x > L[k]:
                                        L[k] = x
                                    x = U[j] - elo[j]
                                    if x < U[k]:
                                        U[k] = x
                        for rep in range(laps):
                            for j in range(W - 1, -1, -1):
                                if edge[j]:
                                    k = j + 1
                                    if k == W:
                                        k = 0
                                    x = L[k] + elo[j]
                                    if x > L[j]:
                                        L[j] = x
                                    x = U[k] + ehi[j]
                                    if x < U[j]:
                                        U[j] = x
                        effort[1] += 2 * laps
                    else:
                        # incremental: outwards from the pinned bead, both ways
                        j = pinned
                        for t in range(W - 1):
                            if not edge[j]:
                                break
                            k = j + 1
                            if k == W:
                                k = 0
                            nl = L[j] - ehi[j]
                            nu = U[j] - elo[j]
                            ch = False
                            if nl > L[k]:
                                L[k] = nl
                                ch = True
                            if nu < U[k]:
                                U[k] = nu
                                ch = True
                            effort[2] += 1
                            if not ch:
                                break
                            j = k
                        j = pinned
                        for t in range(W - 1):
                            k = j - 1
                            if k < 0:
                                k = W - 1
                            if not edge[k]:
                                break
                            nl = L[j] + elo[k]
                            nu = U[j] + ehi[k]
                            ch = False
                            if nl > L[k]:
                                L[k] = nl
                                ch = True
                            if nu < U[k]:
                                U[k] = nu
                                ch = True
                            effort[2] += 1
                            if not ch:
                                break
                            j = k
                    if first and allc:
                        tl = 0.0
                        th = 0.0
                        for j in range(W):
                            tl += elo[j]
                            th += ehi[j]
                        if tl > tol * W or th < -tol * W:
                            dead = True
                    for i in range(W):
                        if mask[z, i] and L[i] > U[i] + tol:
                            dead = True
                    first = False
                    if dead or not win:
                        break
                    # window rows: p bounds -> s bounds of layer z, propagate, read back
                    for i in range(W):
                        if mask[z, i]:
                            k = bead_index[z, i]
                            x = 0.5 * (Sg[i] + L[i])
                            if x > cl[4 * k + 2]:
                                cl[4 * k + 2] = x
                            x = 0.5 * (Sg[i] + U[i])
                            if x < cu[4 * k + 2]:
                                cu[4 * k + 2] = x
                            x = 0.5 * (Sg[i] - U[i])
                            if x > cl[4 * k + 3]:
                                cl[4 * k + 3] = x
                            x = 0.5 * (Sg[i] - L[i])
                            if x < cu[4 * k + 3]:
                                cu[4 * k + 3] = x
                    sw, inf = propagate_rows(indptr, indices, data, row_lo, row_hi, rows, cl, cu, free,
                                             max_sweeps, rtol, scale * (K + 1))
                    effort[1] += sw
                    if inf:
                        dead = True
                        break
                    moved = 0.0
                    for i in range(W):
                        if not mask[z, i]:
                            continue
                        k = bead_index[z, i]
                        nl = max(2.0 * cl[4 * k + 2] - Sg[i], Sg[i] - 2.0 * cu[4 * k + 3])
                        nu = min(2.0 * cu[4 * k + 2] - Sg[i], Sg[i] - 2.0 * cl[4 * k + 3])
                        if nl > L[i]:
                            moved = max(moved, nl - L[i])
                            L[i] = nl
                        if nu < U[i]:
                            moved = max(moved, U[i] - nu)
                            U[i] = nu
                    for m in range(W):
                        if not mask[z + 1, m]:
                            continue
                        a = ul[z + 1, m]
                        b = ur[z + 1, m]
                        if a >= 0 and b >= 0:
                            k = bead_index[z + 1, m]
                            x = cl[4 * k + 2] + cl[4 * k + 3]
                            x = 2.0 * x - Sg[a] - Sg[b]
                            if x > elo[a]:
                                moved = max(moved, x - elo[a])
                                elo[a] = x
                            x = cu[4 * k + 2] + cu[4 * k + 3]
                            x = 2.0 * x - Sg[a] - Sg[b]
                            if x < ehi[a]:
                                moved = max(moved, ehi[a] - x)
                                ehi[a] = x
                            if elo[a] > ehi[a] + tol:
                                dead = True
                    for i in range(W):
                        if mask[z, i] and L[i] > U[i] + tol:
                            dead = True
                    if dead or moved <= tol:
                        break
            if dead:
                effort[3] += 1
                return z, DEAD_END
            # -- next bead in the visiting order --------------------------------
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
            if replay or (z == z0 and nvis - 1 < resume_k):
                pv = p[z, i]
                if pv < lo - tol or pv > hi + tol:
                    # the history leaves this window's interval
                    effort[3] += 1
                    return z, DEAD_END
            elif hi > lo:
                pv = lo + (hi - lo) * rng.random()
                effort[0] += 1
            else:
                pv = 0.5 * (lo + hi)
                effort[0] += 1
            p[z, i] = pv
            L[i] = pv
            U[i] = pv
            pinned = i
        for i in range(W):
            if mask[z, i]:
                x1, x2 = vertex_split(Sg[i], p[z, i])
                q1[z, i] = V1[i]
                q2[z, i] = V2[i]
                s1[z, i] = x1
                s2[z, i] = x2
                if use_rows:
                    k = bead_index[z, i]
                    cl[4 * k] = cu[4 * k] = V1[i]
                    cl[4 * k + 1] = cu[4 * k + 1] = V2[i]
                    cl[4 * k + 2] = cu[4 * k + 2] = x1
                    cl[4 * k + 3] = cu[4 * k + 3] = x2
    return z1, OK



# ---------------------------------------------------------------------------
# K = 2, exact: the one-layer chain plus certificates, LP where none is found
# ---------------------------------------------------------------------------
NEED_LP = 2


@numba.njit(cache=True)
def _k2_certificate(e, i, kpos, order, n_order, L, U, elo, ehi, edge, Sg, V1, V2, mask, ul, ur,
                    z, D, W, cyclic, w, a1, b1, a2, b2, tol, Lc, Uc, X, B1, B2, BL, BU, fl, fh, fe):
    """Whether ``p_i = e`` has a completion over two layers, shown by construction.

    Fixes bead ``i`` (at visiting position ``kpos``) of layer ``z`` at ``e``, completes
    the layer with every later bead at the midpoint of its exact one-layer interval
    (propagating each fix), and checks that the one-layer system of layer ``z + 1``
    (boxes from the resulting ``Sigma'``, differences from layer ``z + 2``) is
    feasible.  True is a proof (up to ``tol``) that ``e`` lies in the exact window-2
    interval; False proves nothing.  ``Lc .. fe`` are work arrays.
    """
    for attempt in range(3):
        # completions tried: the later beads at the middle, then at a quarter and at
        # three quarters of their one-layer intervals
        frac = 0.5 if attempt == 0 else (0.25 if attempt == 1 else 0.75)
        if _k2_completion(e, frac, kpos, order, n_order, L, U, elo, ehi, edge, Sg, V1, V2, mask, ul, ur,
                          z, D, W, cyclic, w, a1, b1, a2, b2, tol, Lc, Uc, X, B1, B2, BL, BU, fl, fh, fe):
            return True
    return False


@numba.njit(cache=True)
def _k2_completion(e, frac, kpos, order, n_order, L, U, elo, ehi, edge, Sg, V1, V2, mask, ul, ur,
                   z, D, W, cyclic, w, a1, b1, a2, b2, tol, Lc, Uc, X, B1, B2, BL, BU, fl, fh, fe):
    """One completion of :func:`_k2_certificate` (later beads at ``frac`` of their intervals)."""
    for j in range(W):
        Lc[j] = L[j]
        Uc[j] = U[j]
    for kk in range(kpos, n_order):
        j0 = order[kk]
        if kk == kpos:
            v = e
        else:
            v = Lc[j0] + frac * (Uc[j0] - Lc[j0])
        if v < Lc[j0] - tol or v > Uc[j0] + tol:
            return False
        Lc[j0] = v
        Uc[j0] = v
        j = j0
        for t in range(W - 1):
            if not edge[j]:
                break
            k = j + 1
            if k == W:
                k = 0
            nl = Lc[j] - ehi[j]
            nu = Uc[j] - elo[j]
            ch = False
            if nl > Lc[k]:
                Lc[k] = nl
                ch = True
            if nu < Uc[k]:
                Uc[k] = nu
                ch = True
            if not ch:
                break
            j = k
        j = j0
        for t in range(W - 1):
            k = j - 1
            if k < 0:
                k = W - 1
            if not edge[k]:
                break
            nl = Lc[j] + elo[k]
            nu = Uc[j] + ehi[k]
            ch = False
            if nl > Lc[k]:
                Lc[k] = nl
                ch = True
            if nu < Uc[k]:
                Uc[k] = nu
                ch = True
            if not ch:
                break
            j = k
    # layer z+1: its Sigma', forces and boxes
    for m in range(W):
        fe[m] = False
        if not mask[z + 1, m]:
            continue
        a = ul[z + 1, m]
        b = ur[z + 1, m]
        Q1 = V1[a] if a >= 0 else 0.0
        Q2 = V2[b] if b >= 0 else 0.0
        x = 0.0
        if a >= 0:
            x += 0.5 * (Sg[a] + Lc[a])
        if b >= 0:
            x += 0.5 * (Sg[b] - Lc[b])
        v1, v2 = vertex_charges(Q1, Q2, x, w)
        lo, hi = p_interval(v1, v2, x, a1, b1, a2, b2)
        if lo > hi + tol:
            return False
        X[m] = x
        B1[m] = v1
        B2[m] = v2
        BL[m] = lo
        BU[m] = hi
    if z + 2 >= D:
        return True
    allc = cyclic
    for n in range(W):
        if not mask[z + 2, n]:
            allc = False
            continue
        a = ul[z + 2, n]
        b = ur[z + 2, n]
        Q1 = B1[a] if a >= 0 else 0.0
        Q2 = B2[b] if b >= 0 else 0.0
        sl, sh = sigma_interval(Q1, Q2, w, a1, b1, a2, b2)
        if a >= 0 and b >= 0:
            fe[a] = True
            fl[a] = 2.0 * sl - X[a] - X[b]
            fh[a] = 2.0 * sh - X[a] - X[b]
            if fl[a] > fh[a] + tol:
                return False
        else:
            allc = False
            if a >= 0:
                x = 2.0 * sl - X[a]
                if x > BL[a]:
                    BL[a] = x
                x = 2.0 * sh - X[a]
                if x < BU[a]:
                    BU[a] = x
            elif b >= 0:
                x = X[b] - 2.0 * sh
                if x > BL[b]:
                    BL[b] = x
                x = X[b] - 2.0 * sl
                if x < BU[b]:
                    BU[b] = x
            elif sl > tol or sh < -tol:
                return False
    if allc:
        tl = 0.0
        th = 0.0
        for j in range(W):
            tl += fl[j]
            th += fh[j]
        if tl > tol * W or th < -tol * W:
            return False
    laps = 2 if cyclic else 1
    for rep in range(laps):
        for j in range(W):
            if fe[j]:
                k = j + 1
                if k == W:
                    k = 0
                x = BL[j] - fh[j]
                if x > BL[k]:
                    BL[k] = x
                x = BU[j] - fl[j]
                if x < BU[k]:
                    BU[k] = x
    for rep in range(laps):
        for j in range(W - 1, -1, -1):
            if fe[j]:
                k = j + 1
                if k == W:
                    k = 0
                x = BL[k] + fl[j]
                if x > BL[j]:
                    BL[j] = x
                x = BU[k] + fh[j]
                if x < BU[j]:
                    BU[j] = x
    for m in range(W):
        if mask[z + 1, m] and BL[m] > BU[m] + tol:
            return False
    return True


@numba.njit(cache=True)
def certify_kernel(mask, cyclic, ul, ur, lid, w, slopes, start, direction, rng, z0, z1, rtol,
                   resume_k, ovr_lo, ovr_hi, shrink, q1, q2, s1, s2, p, plo, phi, effort):
    """Draw layers ``z0 .. z1-1``, each ``p`` uniform in its exact window-2 interval.

    The exact one-layer interval ``[L, U]`` (as in :func:`window_kernel`) contains
    the window-2 one and both are intervals, so when both ends ``L`` and ``U`` carry a
    certificate (:func:`_k2_certificate`) they are equal and the bead is drawn in
    ``[L, U]``.  Otherwise the kernel stops and returns ``NEED_LP``: the caller
    computes the window-2 interval by LP and calls again with ``resume_k`` (the
    visiting position of that bead in layer ``z0``; the beads before it are replayed
    from ``p``) and ``ovr_lo, ovr_hi`` (the interval to use for it).  In the last two
    layers the one-layer window is the whole remaining network and no certificate is
    needed.

    Returns
    -------
    (z, status, k) : (int, int, int)
        ``status`` is ``OK`` (``z = z1``), ``DEAD_END`` (layer ``z``'s one-layer system
        is infeasible; nothing of it is written) or ``NEED_LP`` (bead at visiting
        position ``k`` of layer ``z``; the beads before it are drawn into ``p``).
        ``effort`` (int64[6]): draws, sweeps, steps, dead ends, certificates tried,
        certificates failed.
    """
    D, W = mask.shape
    a1, b1, a2, b2 = slopes[0], slopes[1], slopes[2], slopes[3]
    L = np.empty(W)
    U = np.empty(W)
    Sg = np.empty(W)
    V1 = np.empty(W)
    V2 = np.empty(W)
    elo = np.empty(W)
    ehi = np.empty(W)
    edge = np.zeros(W, dtype=np.bool_)
    Lc = np.empty(W)
    Uc = np.empty(W)
    X = np.empty(W)
    B1 = np.empty(W)
    B2 = np.empty(W)
    BL = np.empty(W)
    BU = np.empty(W)
    fl = np.empty(W)
    fh = np.empty(W)
    fe = np.zeros(W, dtype=np.bool_)
    order = np.empty(W, dtype=np.int64)
    laps = 2 if cyclic else 1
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
            v1, v2 = vertex_charges(Q1, Q2, Sigma, w)
            lo, hi = p_interval(v1, v2, Sigma, a1, b1, a2, b2)
            Sg[i] = Sigma
            V1[i] = v1
            V2[i] = v2
            L[i] = lo
            U[i] = hi
            load += Q1 + Q2 + w
            nb += 1
        tol = rtol * (1.0 + load / max(nb, 1))
        dead = False
        for i in range(W):
            if mask[z, i] and L[i] > U[i] + tol:
                dead = True
        for j in range(W):
            edge[j] = False
        allc = cyclic
        if z + 1 < D and not dead:
            for m in range(W):
                if not mask[z + 1, m]:
                    allc = False
                    continue
                a = ul[z + 1, m]
                b = ur[z + 1, m]
                Q1 = V1[a] if a >= 0 else 0.0
                Q2 = V2[b] if b >= 0 else 0.0
                sl, sh = sigma_interval(Q1, Q2, w, a1, b1, a2, b2)
                if a >= 0 and b >= 0:
                    edge[a] = True
                    elo[a] = 2.0 * sl - Sg[a] - Sg[b]
                    ehi[a] = 2.0 * sh - Sg[a] - Sg[b]
                    if elo[a] > ehi[a] + tol:
                        dead = True
                else:
                    allc = False
                    if a >= 0:
                        x = 2.0 * sl - Sg[a]
                        if x > L[a]:
                            L[a] = x
                        x = 2.0 * sh - Sg[a]
                        if x < U[a]:
                            U[a] = x
                    elif b >= 0:
                        x = Sg[b] - 2.0 * sh
                        if x > L[b]:
                            L[b] = x
                        x = Sg[b] - 2.0 * sl
                        if x < U[b]:
                            U[b] = x
                    elif sl > tol or sh < -tol:
                        dead = True
            if allc and not dead:
                tl = 0.0
                th = 0.0
                for j in range(W):
                    tl += elo[j]
                    th += ehi[j]
                if tl > tol * W or th < -tol * W:
                    dead = True
        if not dead:
            for rep in range(laps):
                for j in range(W):
                    if edge[j]:
                        k = j + 1
                        if k == W:
                            k = 0
                        x = L[j] - ehi[j]
                        if x > L[k]:
                            L[k] = x
                        x = U[j] - elo[j]
                        if x < U[k]:
                            U[k] = x
            for rep in range(laps):
                for j in range(W - 1, -1, -1):
                    if edge[j]:
                        k = j + 1
                        if k == W:
                            k = 0
                        x = L[k] + elo[j]
                        if x > L[j]:
                            L[j] = x
                        x = U[k] + ehi[j]
                        if x < U[j]:
                            U[j] = x
            effort[1] += 2 * laps
            for i in range(W):
                if mask[z, i] and L[i] > U[i] + tol:
                    dead = True
        if dead:
            effort[3] += 1
            return z, DEAD_END, 0
        # visiting order of the layer
        step = direction[z]
        i = start[z] - step
        n_order = 0
        for kk in range(W):
            i += step
            if i == W:
                i = 0
            elif i < 0:
                i = W - 1
            if mask[z, i]:
                order[n_order] = i
                n_order += 1
        need_cert = z + 2 < D
        for kk in range(n_order):
            i = order[kk]
            lo = L[i]
            hi = U[i]
            if z == z0 and kk < resume_k:
                pv = p[z, i]
            else:
                if z == z0 and kk == resume_k:
                    if ovr_lo > lo:
                        lo = ovr_lo
                    if ovr_hi < hi:
                        hi = ovr_hi
                elif need_cert and hi > lo + tol:
                    effort[4] += 1
                    # certificates just inside the ends: at the ends themselves the
                    # next layer's system is degenerate (a point) and round-off decides
                    d = shrink * (hi - lo)
                    ok = _k2_certificate(lo + d, i, kk, order, n_order, L, U, elo, ehi, edge, Sg, V1, V2, mask,
                                         ul, ur, z, D, W, cyclic, w, a1, b1, a2, b2, tol, Lc, Uc, X, B1, B2,
                                         BL, BU, fl, fh, fe)
                    if ok:
                        ok = _k2_certificate(hi - d, i, kk, order, n_order, L, U, elo, ehi, edge, Sg, V1, V2,
                                             mask, ul, ur, z, D, W, cyclic, w, a1, b1, a2, b2, tol, Lc, Uc,
                                             X, B1, B2, BL, BU, fl, fh, fe)
                    if not ok:
                        effort[5] += 1
                        return z, NEED_LP, kk
                plo[z, i] = lo
                phi[z, i] = hi
                if hi > lo:
                    pv = lo + (hi - lo) * rng.random()
                else:
                    pv = 0.5 * (lo + hi)
                p[z, i] = pv
                effort[0] += 1
            L[i] = pv
            U[i] = pv
            j = i
            for t in range(W - 1):
                if not edge[j]:
                    break
                k = j + 1
                if k == W:
                    k = 0
                nl = L[j] - ehi[j]
                nu = U[j] - elo[j]
                ch = False
                if nl > L[k]:
                    L[k] = nl
                    ch = True
                if nu < U[k]:
                    U[k] = nu
                    ch = True
                effort[2] += 1
                if not ch:
                    break
                j = k
            j = i
            for t in range(W - 1):
                k = j - 1
                if k < 0:
                    k = W - 1
                if not edge[k]:
                    break
                nl = L[j] + elo[k]
                nu = U[j] + ehi[k]
                ch = False
                if nl > L[k]:
                    L[k] = nl
                    ch = True
                if nu < U[k]:
                    U[k] = nu
                    ch = True
                effort[2] += 1
                if not ch:
                    break
                j = k
        for i in range(W):
            if mask[z, i]:
                x1, x2 = vertex_split(Sg[i], p[z, i])
                q1[z, i] = V1[i]
                q2[z, i] = V2[i]
                s1[z, i] = x1
                s2[z, i] = x2
    return z1, OK, 0
