"""The exact sampler's repair window as a small dense LP in the beads' free parameters ``p``.

At a dead end of the one-layer window at layer ``z`` the repair
(:meth:`granlp.samplers.exact.ExactSampler._repair`) asks whether the rows of layers
``a = z - 1 .. a + 2`` have a point, layer ``a - 1`` and a prefix of layer ``a``
fixed.  On the regular lattice (60 degrees, ``kappa = 0``) that window is, in the
free parameters ``p`` of the rest of layer ``a`` and of layer ``a + 1``, a small
system of linear inequalities ``G p + h >= 0``:

* every bead of layers ``a`` and ``a + 1`` has its forces ``x = (q1, q2, s1, s2)``
  affine in those ``p`` (what it receives from the beads above, eq. 5, its own
  ``p``); the affine maps are computed here by granlp's own bead kernels
  (:func:`granlp._kernels.received`, :func:`~granlp._kernels.incoming`,
  :func:`~granlp._kernels.bead_base`, :func:`~granlp._kernels.bead_shift`,
  :func:`granlp.equations.vertex_split`): the constant part with the bead weight,
  the linear part as the linear response (weight 0), so nothing of the physics is
  written a second time;
* a free bead of layers ``a``, ``a + 1`` gives the four cone rows of
  :mod:`granlp.lp.formulation` (``s1 - a1 q1``, ``b1 q1 - s1``, ``s2 - a2 q2``,
  ``b2 q2 - s2``, each ``>= 0``), in ``p``;
* a bead of layer ``a + 2`` has a ``p`` iff ``q1, q2 >= 0`` and
  ``a1 q1 + a2 q2 <= s1 + s2 <= b1 q1 + b2 q2`` (the sum of its two cones, its own
  ``p`` eliminated: :func:`granlp._kernels.window.sigma_interval`): four rows, each
  a nonnegative combination of its cone rows and column bounds.

Each row is ``gamma . x_k(p) >= 0`` for one bead ``k`` and a vector ``gamma`` of
its four forces (kept with the row), so a Farkas combination ``lambda`` of the rows
maps back to granlp's own rows: ``t_k = -sum lambda_c gamma_c`` is, on the affine
set of the window's equalities, a constant function, hence ``A_eq^T y`` for row
multipliers ``y`` of the window's equilibrium rows (eq. 4), found bottom-up from the
beads' own equilibrium tables (:func:`rows_multipliers`).  Those ``y`` are then
verified by granlp's own Farkas check on the window's rows
(:meth:`granlp.lp.backends.highs.HighsWindow.verify`): the compiled LP only
*finds* a certificate, it never proves anything by itself.

The LP (:func:`farkas_lp`) is ``max t`` subject to ``G p + h >= t``, ``t <= 1``
(``p`` in units of the window's first layer's mean charge), solved by the revised
simplex method on its dual ``min h . lambda + mu``, ``G^T lambda = 0``,
``1 . lambda + mu = 1``, ``lambda, mu >= 0``, whose basis has only ``n + 1`` rows
(``n`` the free ``p``, at most twice the width), dense: the simplex multipliers of
the dual are the point ``p`` and the level ``t`` of the primal.  It stops as soon
as a dual point with ``h . lambda + mu < -tol`` is reached (a Farkas combination),
or a ``p`` with every row above ``tol`` (a point of the window, a "maybe": it
proves nothing), or at the optimum.  Pricing: the rows near the last fixed draw
first (:data:`PRIORITY_HALF`), then all; most negative reduced cost, switched
for good to Bland's rule (smallest index enters, smallest index leaves among ties)
after ``n + 1`` degenerate pivots in a row, so it cannot cycle.  Tolerances (scaled
units): reduced costs and the two stops ``tol`` (``1e-9``), pivots ``1e-11``.
"""

import math
from typing import NamedTuple

import numba
import numpy as np

from ..equations import vertex_split
from . import bead_base, bead_shift, bead_slopes, incoming

__all__ = ["FEASIBLE", "INFEASIBLE", "UNDECIDED", "RELAXED", "N_SLOT", "PRIORITY_HALF", "Tables", "tables",
           "window_rows", "near_rows", "local_rows", "farkas_lp", "rows_multipliers", "farkas_check", "window_test", "CompiledWindow"]

#: Verdicts of :func:`farkas_lp`: a point with every row above the tolerance; a Farkas
#: combination of the rows; neither (round-off, an iteration cap).  :func:`window_test`
#: on a local relaxation adds ``RELAXED``: the relaxation has a point, which says
#: nothing of the whole window.
FEASIBLE, INFEASIBLE, UNDECIDED, RELAXED = 0, 1, 2, 3


@numba.njit(cache=True, inline="always")
def _cone_gamma(a1, b1, a2, b2, k):
    """The ``k``-th cone row of :mod:`granlp.lp.formulation` as a vector on ``(q1, q2, s1, s2)``."""
    if k == 0:
        return -a1, 0.0, 1.0, 0.0
    if k == 1:
        return b1, 0.0, -1.0, 0.0
    if k == 2:
        return 0.0, -a2, 0.0, 1.0
    return 0.0, b2, 0.0, -1.0


@numba.njit(cache=True, inline="always")
def _sum_gamma(a1, b1, a2, b2, k):
    """Row ``k`` of a bead's non-emptiness (``q1``, ``q2``, cone rows 0 + 2, cone rows 1 + 3)."""
    if k == 0:
        return 1.0, 0.0, 0.0, 0.0
    if k == 1:
        return 0.0, 1.0, 0.0, 0.0
    if k == 2:
        return -a1, -a2, 1.0, 1.0
    return b1, b2, -1.0, -1.0


#: Half-width in columns, around the last fixed draw, of the window rows the whole
#: window's LP prices first (:func:`near_rows`, :func:`farkas_lp`): the Farkas
#: combinations that refute a prefix have a few rows next to its last draw (3.7 rows
#: on average on 15-wide slabs at mu = 0.2), found in about 11 pivots instead of 32.
PRIORITY_HALF = 3.0

#: Slots of a bead's affine map: the constant and the ``p`` of the beads above it in
#: the window (at most 4 + 3 + 2 and its own in a window of rows of four layers).
N_SLOT = 12


@numba.njit(cache=True, inline="always")
def _slot(sv, ns, l, i, v):
    """Slot of variable ``v`` in bead ``(l, i)``'s map (-1 if absent)."""
    for s in range(ns[l, i]):
        if sv[l, i, s] == v:
            return s
    return -1


@numba.njit(cache=True, inline="always")
def _add_slot(sv, ns, l, i, v):
    """The slot of ``v`` in bead ``(l, i)``'s map, added when absent."""
    s = _slot(sv, ns, l, i, v)
    if s < 0:
        s = ns[l, i]
        sv[l, i, s] = v
        ns[l, i] = s + 1
    return s


@numba.njit(cache=True)
def _affine_maps(lat, a, depth, out, order, k):
    """Every window bead's forces as affine maps of the free ``p`` (sparse: :data:`N_SLOT` slots).

    Returns ``(sv, ns, X, vid, n)``: bead ``(a + l, i)``'s force ``f`` is
    ``sum_s X[l, i, f, s] p[sv[l, i, s]]`` over its ``ns[l, i]`` slots, slot 0 the
    constant (``sv = n``).  The bead's physics are granlp's kernels: what it receives
    (:func:`~granlp._kernels.incoming` for the constant part of layer ``a``; below, the
    forces of its upper-left neighbour's ``q1, s1`` and upper-right neighbour's
    ``q2, s2``, the lookup of :func:`~granlp._kernels.received`, per slot),
    :func:`~granlp._kernels.bead_base` (with the bead weight for the constant part,
    0 for the linear response), :func:`~granlp.equations.vertex_split` and
    :func:`~granlp._kernels.bead_shift` with its own ``p`` (1 in its own slot, the
    drawn value for a fixed bead's constant).
    """
    mask, ul, ur, lid, w, coef = lat.mask, lat.ul, lat.ur, lat.lid, lat.w, lat.coef
    D, W = mask.shape
    q1, q2, s1, s2, p = out
    nl = min(depth + 1, D - a)
    vid = np.full((max(nl - 1, 1), W), -1, dtype=np.int64)
    fixed = np.zeros(W, dtype=np.bool_)
    for kk in range(k):
        fixed[order[kk]] = True
    n = 0
    for kk in range(k, order.size):
        vid[0, order[kk]] = n
        n += 1
    for l in range(1, nl - 1):
        for i in range(W):
            if mask[a + l, i]:
                vid[l, i] = n
                n += 1
    sv = np.full((nl, W, N_SLOT), -1, dtype=np.int64)
    ns = np.zeros((nl, W), dtype=np.int64)
    X = np.zeros((nl, W, 4, N_SLOT))
    for l in range(nl):
        z = a + l
        for i in range(W):
            if not mask[z, i]:
                continue
            _add_slot(sv, ns, l, i, n)
            pa = ul[z, i] if l > 0 else -1
            pb = ur[z, i] if l > 0 else -1
            if pa >= 0:
                for s in range(ns[l - 1, pa]):
                    _add_slot(sv, ns, l, i, sv[l - 1, pa, s])
            if pb >= 0:
                for s in range(ns[l - 1, pb]):
                    _add_slot(sv, ns, l, i, sv[l - 1, pb, s])
            if l < nl - 1 and vid[l, i] >= 0:
                _add_slot(sv, ns, l, i, vid[l, i])
            for s in range(ns[l, i]):
                v = sv[l, i, s]
                if l == 0:
                    if v == n:
                        Q1, Q2, S1, S2 = incoming(ul, ur, lid, q1, q2, s1, s2, z, i)
                    else:
                        Q1, Q2, S1, S2 = 0.0, 0.0, 0.0, 0.0  # layer a - 1 is fixed
                else:
                    Q1, Q2, S1, S2 = 0.0, 0.0, 0.0, 0.0
                    sa = _slot(sv, ns, l - 1, pa, v) if pa >= 0 else -1
                    sb = _slot(sv, ns, l - 1, pb, v) if pb >= 0 else -1
                    if sa >= 0:
                        Q1 = X[l - 1, pa, 0, sa]
                        S1 = X[l - 1, pa, 2, sa]
                    if sb >= 0:
                        Q2 = X[l - 1, pb, 1, sb]
                        S2 = X[l - 1, pb, 3, sb]
                v1, v2 = bead_base(coef, z, i, Q1, Q2, S1, S2, w if v == n else 0.0)
                own = 0.0
                if l < nl - 1:
                    if v == n:
                        own = p[z, i] if (l == 0 and fixed[i]) else 0.0
                    elif vid[l, i] == v:
                        own = 1.0
                x1, x2 = vertex_split(S1 + S2, own)
                u1, u2 = bead_shift(coef, z, i, v1, v2, own)
                X[l, i, 0, s] = u1
                X[l, i, 1, s] = u2
                X[l, i, 2, s] = x1
                X[l, i, 3, s] = x2
    return sv, ns, X, vid, n


@numba.njit(cache=True)
def window_rows(lat, a, depth, out, order, k, scale):
    """The repair window's rows ``G p + h >= 0`` (module docstring), sparse.

    Parameters
    ----------
    lat : Lattice
        A regular lattice record (``kappa = 0``).
    a : int
        The window's first layer (``a + 1 <`` the piling's depth).
    depth : int
        Layers of rows below the first: rows of layers ``a .. a + depth`` (clipped at
        the bottom); the ``p`` of all but the last are the variables, the last
        layer's beads give their non-emptiness rows.
    out : tuple of five (depth, width) arrays
        ``q1, q2, s1, s2, p`` of the network drawn so far: layer ``a - 1`` is read
        (the lid when ``a = 0``), and the ``p`` of the prefix of layer ``a``.
    order : numpy.ndarray of int64
        The existing beads of layer ``a`` in visiting order.
    k : int
        The first ``k`` of them are fixed at their ``p``.
    scale : float
        The unit of ``p`` and ``h`` (the window's first layer's mean charge).

    Returns
    -------
    gi : numpy.ndarray of int64, shape (m, N_SLOT)
        Each row's variables (-1 past its last).
    gv : numpy.ndarray, shape (m, N_SLOT)
        Their coefficients: row ``c`` is ``sum_s gv[c, s] p[gi[c, s]] + h[c] >= 0``.
    h : numpy.ndarray, shape (m,)
        In units of ``scale``.
    gam : numpy.ndarray, shape (m, 4)
        Each row's vector on its bead's ``(q1, q2, s1, s2)``.
    bead : numpy.ndarray of int64, shape (m, 2)
        Each row's bead: layer offset from ``a`` and column.
    vid : numpy.ndarray of int64, shape (layers - 1, width)
        Variable of each bead of the window's layers but the last (-1: fixed or no bead).
    p0 : numpy.ndarray, shape (n,)
        A start: each ``p`` at the middle of the interval its own bead's rows leave
        it, the variables before it at their start values (layer ``a`` first).
    """
    mask, slopes = lat.mask, lat.slopes
    D, W = mask.shape
    sv, ns, X, vid, n = _affine_maps(lat, a, depth, out, order, k)
    nl = sv.shape[0]
    m = 0
    for l in range(nl):
        for i in range(W):
            if mask[a + l, i] and not (l == 0 and vid[0, i] < 0):
                m += 4
    gi = np.full((m, N_SLOT), -1, dtype=np.int64)
    gv = np.zeros((m, N_SLOT))
    h = np.zeros(m)
    gam = np.zeros((m, 4))
    bead = np.zeros((m, 2), dtype=np.int64)
    c = 0
    for l in range(nl):
        z = a + l
        for i in range(W):
            if not mask[z, i] or (l == 0 and vid[0, i] < 0):
                continue
            a1, b1, a2, b2 = bead_slopes(slopes, z, i)
            for r in range(4):
                if l < nl - 1:
                    g0, g1, g2, g3 = _cone_gamma(a1, b1, a2, b2, r)
                else:
                    g0, g1, g2, g3 = _sum_gamma(a1, b1, a2, b2, r)
                e = 0
                for s in range(ns[l, i]):
                    val = g0 * X[l, i, 0, s] + g1 * X[l, i, 1, s] + g2 * X[l, i, 2, s] + g3 * X[l, i, 3, s]
                    if sv[l, i, s] == n:
                        h[c] = val / scale
                    elif val != 0.0:
                        gi[c, e] = sv[l, i, s]
                        gv[c, e] = val
                        e += 1
                gam[c, 0] = g0
                gam[c, 1] = g1
                gam[c, 2] = g2
                gam[c, 3] = g3
                bead[c, 0] = l
                bead[c, 1] = i
                c += 1
    p0 = np.zeros(n)
    for c0 in range(0, m, 4):
        l = bead[c0, 0]
        if l == nl - 1:
            continue
        v = vid[l, bead[c0, 1]]
        lo = -math.inf
        hi = math.inf
        for c in range(c0, c0 + 4):
            g = 0.0
            rest = h[c]
            for e in range(N_SLOT):
                u = gi[c, e]
                if u < 0:
                    break
                if u == v:
                    g = gv[c, e]
                else:
                    rest += gv[c, e] * p0[u]
            if g > 1e-12:
                lo = max(lo, -rest / g)
            elif g < -1e-12:
                hi = min(hi, -rest / g)
        if lo <= hi and lo > -math.inf and hi < math.inf:
            p0[v] = 0.5 * (lo + hi)
        elif lo > -math.inf:
            p0[v] = lo
        elif hi < math.inf:
            p0[v] = hi
    return gi, gv, h, gam, bead, vid, p0


@numba.njit(cache=True)
def near_rows(gi, vid, centre, half, cyclic):
    """The window's free ``p`` near column ``centre`` and the rows that involve no other.

    Bead ``(a + l, i)`` lies at ``i + l / 2`` in the columns of layer ``a`` (the
    sheared convention: a bead sits below its two parents ``i`` and ``i + 1``); its
    variable is near when that position is within ``half`` of ``centre`` (cyclic
    distance on a slab); a row is near when every variable it involves is.

    Parameters
    ----------
    gi : numpy.ndarray of int64, shape (m, N_SLOT)
        The rows' variables (:func:`window_rows`).
    vid : numpy.ndarray of int64
        The variable of each bead (:func:`window_rows`).
    centre : int
        A column of layer ``a``.
    half : float
        Half-width in columns.
    cyclic : bool
        Whether the layers close on themselves (a slab).

    Returns
    -------
    near : numpy.ndarray of int64, shape (n + 1,)
        0 for a near variable, -1 otherwise.
    keep : numpy.ndarray of bool, shape (m,)
        The near rows.
    """
    m, ns = gi.shape
    W = vid.shape[1]
    n = 0
    for l in range(vid.shape[0]):
        for i in range(W):
            if vid[l, i] >= 0:
                n += 1
    near = np.full(n + 1, -1, dtype=np.int64)
    for l in range(vid.shape[0]):
        for i in range(W):
            v = vid[l, i]
            if v < 0:
                continue
            d = i + 0.5 * l - centre
            if cyclic:
                d -= W * math.floor(d / W + 0.5)
            if abs(d) <= half:
                near[v] = 0
    keep = np.zeros(m, dtype=np.bool_)
    for c in range(m):
        ok = True
        for e in range(ns):
            v = gi[c, e]
            if v < 0:
                break
            if near[v] < 0:
                ok = False
                break
        keep[c] = ok
    return near, keep


@numba.njit(cache=True)
def local_rows(gi, gv, h, p0, vid, centre, half, cyclic):
    """A local relaxation of the window: the free ``p`` near column ``centre`` and the rows that involve no other.

    The variables and rows kept are the near ones of :func:`near_rows`, so
    the kept rows are a subset of the window's in fewer variables: a Farkas
    combination of them, zero on the other rows, is one of the whole window (the
    rows left out involve only variables the combination does not touch).  A point
    of the relaxation proves nothing.

    Parameters
    ----------
    gi, gv, h, p0, vid
        The window's rows, start and variables (:func:`window_rows`).
    centre : int
        A column of layer ``a`` (the last fixed draw's).
    half : float
        Half-width of the kept stretch, in columns.
    cyclic : bool
        Whether the layers close on themselves (a slab).

    Returns
    -------
    gi2, gv2, h2, p02
        The relaxation's rows and start, its variables renumbered ``0 .. n2 - 1``.
    rowmap : numpy.ndarray of int64, shape (m2,)
        The window row of each kept row.
    """
    m, ns = gi.shape
    n = p0.size
    newid, keep = near_rows(gi, vid, centre, half, cyclic)
    n2 = 0
    for v in range(n):
        if newid[v] == 0:
            newid[v] = n2
            n2 += 1
    m2 = 0
    for c in range(m):
        if keep[c]:
            m2 += 1
    gi2 = np.full((m2, ns), -1, dtype=np.int64)
    gv2 = np.zeros((m2, ns))
    h2 = np.zeros(m2)
    rowmap = np.zeros(m2, dtype=np.int64)
    c2 = 0
    for c in range(m):
        if not keep[c]:
            continue
        for e in range(ns):
            v = gi[c, e]
            if v < 0:
                break
            gi2[c2, e] = newid[v]
            gv2[c2, e] = gv[c, e]
        h2[c2] = h[c]
        rowmap[c2] = c
        c2 += 1
    p02 = np.zeros(n2)
    for v in range(n):
        if newid[v] >= 0:
            p02[newid[v]] = p0[v]
    return gi2, gv2, h2, p02, rowmap


@numba.njit(cache=True)
def _price(gi, gv, hs, d, t, inb, tol, bland, prio, only):
    """The entering row multiplier (-1: none), the smallest row at the primal point ``d`` and the entering reduced cost.

    The reduced cost of row ``c``'s multiplier is its slack at the point less the
    level ``t``; the most negative enters (Bland: the first below ``-tol``).  With
    ``only``, rows outside the priority set ``prio`` are skipped (the smallest row
    is then ``inf``: not computed).
    """
    m, ns = gi.shape
    q = -1
    best = -tol
    rcq = 0.0
    smin = math.inf
    for c in range(m):
        if only and (inb[c] or not prio[c]):
            continue
        s = hs[c]
        for e in range(ns):
            v = gi[c, e]
            if v < 0:
                break
            s += gv[c, e] * d[v]
        if not only and s < smin:
            smin = s
        if inb[c]:
            continue
        rc = s - t
        if bland:
            if q < 0 and rc < -tol:
                q = c
                rcq = rc
        elif rc < best:
            best = rc
            q = c
            rcq = rc
    return q, smin, rcq


@numba.njit(cache=True)
def _leaving(basis, col, Binv, m, bland):
    """The ratio test: the basis row that leaves (-1: none) and the step.

    An artificial (index above ``m``, held at 0) blocks with ratio 0 whenever its
    entry is not negligible; ties go to the smallest index (Bland) or the largest
    entry.
    """
    n1 = col.size
    lv = -1
    ratio = math.inf
    big = 0.0
    for r in range(n1):
        br = basis[r]
        a_r = col[r]
        if br > m:
            if abs(a_r) > 1e-11:
                x = 0.0
            else:
                continue
        elif a_r > 1e-11:
            x = max(Binv[r, n1 - 1], 0.0) / a_r
        else:
            continue
        if lv < 0 or x < ratio - 1e-14:
            take = True
        elif x <= ratio + 1e-14:
            take = (br < basis[lv]) if bland else (abs(a_r) > big)
        else:
            take = False
        if take:
            lv = r
            ratio = x
            big = abs(a_r)
    return lv, ratio


@numba.njit(cache=True)
def _multipliers(basis, Binv, lam):
    """The rows' multipliers of the current basis (``B^-1 e_n``), into ``lam`` (the rest 0)."""
    m = lam.size
    n1 = basis.size
    for r in range(n1):
        if basis[r] < m:
            lam[basis[r]] = max(Binv[r, n1 - 1], 0.0)


@numba.njit(cache=True)
def _pivot(Binv, col, lv):
    """The explicit basis inverse after column ``col`` (in the basis) replaces row ``lv``."""
    n1 = col.size
    piv = col[lv]
    for j in range(n1):
        Binv[lv, j] /= piv
    for r in range(n1):
        if r != lv and col[r] != 0.0:
            f = col[r]
            for j in range(n1):
                Binv[r, j] -= f * Binv[lv, j]


@numba.njit(cache=True)
def _slacks(gi, gv, h, x):
    """The rows ``G x + h`` at the point ``x``."""
    out = h.copy()
    for c in range(h.size):
        for e in range(gi.shape[1]):
            v = gi[c, e]
            if v < 0:
                break
            out[c] += gv[c, e] * x[v]
    return out


@numba.njit(cache=True)
def farkas_lp(gi, gv, h, p0, tol, max_iter, prio):
    """``max t`` s.t. ``G p + h >= t``, ``t <= 1``, by the simplex method on its dual (module docstring).

    The rows of ``prio`` are priced alone while one can enter, then all from the basis
    reached: the verdict does not depend on ``prio``, the combination found may.

    Parameters
    ----------
    gi, gv : numpy.ndarray, shape (m, N_SLOT)
        The rows ``G`` (:func:`window_rows`): variables (-1 past the last) and coefficients.
    h : numpy.ndarray, shape (m,)
    p0 : numpy.ndarray, shape (n,)
        The point the search starts from (any); ``n`` is its length.
    tol : float
        Reduced-cost tolerance and the margin of both early stops.
    max_iter : int
        Pivots before the verdict is left undecided.
    prio : numpy.ndarray of bool, shape (m,) or (0,)
        The rows priced first (:func:`near_rows`); empty: every row from the start.

    Returns
    -------
    status : int
        :data:`FEASIBLE` (``p`` has every row above ``tol``), :data:`INFEASIBLE`
        (``lam`` has ``G^T lam ~ 0`` within round-off, ``h . lam < -tol``) or
        :data:`UNDECIDED`.
    lam : numpy.ndarray, shape (m,)
        The rows' multipliers (the last dual point), ``>= 0``.
    p : numpy.ndarray, shape (n,)
        The last primal point.
    level : float
        ``h . lam + mu`` (dual objective) with ``INFEASIBLE``, the smallest row with
        ``FEASIBLE`` (units of ``h``).
    iters : int
        Pivots made.
    """
    m = h.size
    n = p0.size
    N1 = n + 1
    ns = gi.shape[1]
    hs = _slacks(gi, gv, h, p0)  # (shifted to the start: rows G d + (h + G p0))
    # columns: 0 .. m-1 the rows; m the cap's mu; m + 1 + r the artificial of basis row r < n (fixed at 0)
    Binv = np.eye(N1)
    basis = np.empty(N1, dtype=np.int64)
    for r in range(n):
        basis[r] = m + 1 + r
    basis[n] = m
    inb = np.zeros(m + 1, dtype=np.bool_)
    inb[m] = True
    cB = np.zeros(N1)
    cB[n] = 1.0
    pi = np.zeros(N1)
    col = np.zeros(N1)
    d = np.zeros(n)
    bland = False
    degenerate = 0
    lam = np.zeros(m)
    first = prio.size == m  # (pricing the priority rows only)
    for it in range(max_iter + 1):
        # simplex multipliers pi = cB^T Binv (updated after each pivot, recomputed every
        # 20): d = -pi[:n] (the shift from p0), t = pi[n]
        if it % 20 == 0:
            for j in range(N1):
                s = 0.0
                for r in range(N1):
                    s += cB[r] * Binv[r, j]
                pi[j] = s
        for v in range(n):
            d[v] = -pi[v]
        t = pi[n]
        q, smin, rcq = _price(gi, gv, hs, d, t, inb, tol, bland, prio, first)
        if first and q < 0:  # no priority row enters: every row from here on
            first, degenerate = False, 0
            q, smin, rcq = _price(gi, gv, hs, d, t, inb, tol, bland, prio, first)
        if not first and smin > tol:
            return FEASIBLE, lam, p0 + d, smin, it
        if q < 0 and not inb[m] and 1.0 - t < -tol:
            q = m
            rcq = 1.0 - t
        obj = 0.0
        for r in range(N1):
            obj += cB[r] * Binv[r, n]
        if q < 0 or it == max_iter:
            _multipliers(basis, Binv, lam)
            return (INFEASIBLE if obj < -tol else UNDECIDED), lam, p0 + d, obj, it
        # the entering column in the basis: B^-1 (G_q, 1), or B^-1 e_n for mu
        for r in range(N1):
            s = Binv[r, n]
            if q < m:
                for e in range(ns):
                    v = gi[q, e]
                    if v < 0:
                        break
                    s += Binv[r, v] * gv[q, e]
            col[r] = s
        lv, ratio = _leaving(basis, col, Binv, m, bland)
        if lv < 0:
            return UNDECIDED, lam, p0 + d, 0.0, it
        if ratio == 0.0 and basis[lv] <= m:
            degenerate += 1
            if degenerate > N1:
                bland = True
        else:
            degenerate = 0
        _pivot(Binv, col, lv)
        for j in range(N1):  # the multipliers after the pivot
            pi[j] += rcq * Binv[lv, j]
        if basis[lv] <= m:
            inb[basis[lv]] = False
        basis[lv] = q
        inb[q] = True
        cB[lv] = hs[q] if q < m else 1.0
        # an early stop: a dual point below zero is a Farkas combination
        obj = 0.0
        for r in range(N1):
            obj += cB[r] * Binv[r, n]
        if obj < -tol:
            _multipliers(basis, Binv, lam)
            return INFEASIBLE, lam, p0 + d, obj, it + 1
    return UNDECIDED, lam, p0 + d, 0.0, max_iter


class Tables(NamedTuple):
    """What the compiled repair window needs of the formulation (:func:`tables`), one record per sampler.

    Attributes
    ----------
    bead_index : numpy.ndarray of int64, shape (depth, width)
        Bead number ``k`` of each site (-1: none).
    bead_z, bead_i : numpy.ndarray of int64, shape (N,)
    first : numpy.ndarray of int64, shape (depth + 1,)
        First bead of each layer (and the end).
    pinv : numpy.ndarray, shape (N, 3, 4)
        ``numpy.linalg.pinv(own_k^T)`` of each bead's own equilibrium table.
    inc : numpy.ndarray, shape (N, 3, 4)
        The tables of what each bead receives (:attr:`Formulation.inc`).
    slopes : numpy.ndarray, shape (N, 4)
        Cone slopes per bead (:attr:`Formulation.slopes`).
    load : numpy.ndarray, shape (N,)
        ``layer_load`` of each bead's layer (the bound ``U_k`` of the check).
    indptr, indices, data : numpy.ndarray
        The formulation's rows ``A`` in CSR form.
    row_lo : numpy.ndarray
        Their lower bounds (the equalities' right-hand sides).
    mean : numpy.ndarray, shape (depth,)
        The layer means (the window's unit).
    """

    bead_index: np.ndarray
    bead_z: np.ndarray
    bead_i: np.ndarray
    first: np.ndarray
    pinv: np.ndarray
    inc: np.ndarray
    slopes: np.ndarray
    load: np.ndarray
    indptr: np.ndarray
    indices: np.ndarray
    data: np.ndarray
    row_lo: np.ndarray
    mean: np.ndarray


def tables(form):
    """The :class:`Tables` record of a :class:`~granlp.lp.formulation.Formulation`.

    Parameters
    ----------
    form : Formulation

    Returns
    -------
    Tables
    """
    A = form.A.tocsr()
    D = form.problem.shape[0]
    # one pseudo-inverse when every bead has the same table (the regular lattice)
    own = np.asarray(form.own, dtype=float)
    if own.shape[0] and np.array_equal(own, np.broadcast_to(own[0], own.shape)):
        pinv = np.broadcast_to(np.linalg.pinv(own[0].T), (own.shape[0], 3, 4))
    else:
        pinv = np.linalg.pinv(np.transpose(own, (0, 2, 1)))
    return Tables(np.ascontiguousarray(form.bead_index, dtype=np.int64), form.bead_z.astype(np.int64),
                  form.bead_i.astype(np.int64), np.searchsorted(form.bead_z, np.arange(D + 1)).astype(np.int64),
                  np.ascontiguousarray(pinv), np.ascontiguousarray(form.inc, dtype=float),
                  np.ascontiguousarray(form.slopes, dtype=float),
                  np.ascontiguousarray(form.layer_load[form.bead_z], dtype=float), A.indptr.astype(np.int64),
                  A.indices.astype(np.int64), A.data.astype(float), form.row_lo.astype(float),
                  np.asarray(form.layer_mean, dtype=float))


@numba.njit(cache=True)
def rows_multipliers(lat, tab, a, depth, lam, gam, bead, vid):
    """Multipliers ``y`` of the window's equilibrium rows (eq. 4) from a combination ``lam`` of its ``p`` rows.

    ``t_k = -sum_c lam_c gamma_c`` on every free bead's forces; ``A^T y = t`` on the
    free columns is solved bottom-up: a bead's columns appear in its own rows and in
    those of the beads below it, so ``own_k^T y_k = t_k - (the part of the beads
    below)``, solved by the pseudo-inverse of its own table (consistent in exact
    arithmetic: ``t`` is constant on the window's affine set).  Fixed beads get
    ``y = 0``.

    Parameters
    ----------
    lat : Lattice
    tab : Tables
    a, depth : int
        The window's first layer and its layers of rows below it (:func:`window_rows`).
    lam, gam, bead, vid
        From :func:`farkas_lp` and :func:`window_rows`.

    Returns
    -------
    numpy.ndarray
        ``y`` of rows ``3 (k - k0) + r`` for the beads ``k0 <= k < k1`` of the
        window's layers ``a .. a + 2`` (clipped at the bottom; physical units of the
        formulation's rows).
    """
    mask, ul, ur = lat.mask, lat.ul, lat.ur
    D, W = mask.shape
    bidx, pinv, inc = tab.bead_index, tab.pinv, tab.inc
    nl = min(depth + 1, D - a)
    k0 = tab.first[a]
    acc = np.zeros((nl, W, 4))
    for c in range(lam.size):
        lc = lam[c]
        if lc != 0.0:
            l = bead[c, 0]
            i = bead[c, 1]
            for f in range(4):
                acc[l, i, f] -= lc * gam[c, f]
    y = np.zeros(3 * (tab.first[a + nl] - k0))
    for l in range(nl - 1, -1, -1):
        z = a + l
        for i in range(W):
            if not mask[z, i] or (l == 0 and vid[0, i] < 0):
                continue
            kb = bidx[z, i]
            off = 3 * (kb - k0)
            for r in range(3):
                s = 0.0
                for f in range(4):
                    s += pinv[kb, r, f] * acc[l, i, f]
                y[off + r] = s
            if l == 0:
                continue
            # this bead's rows reach the columns of the beads above it
            pa = ul[z, i]
            pb = ur[z, i]
            for r in range(3):
                yr = y[off + r]
                if pa >= 0:
                    acc[l - 1, pa, 0] -= inc[kb, r, 0] * yr
                    acc[l - 1, pa, 2] -= inc[kb, r, 2] * yr
                if pb >= 0:
                    acc[l - 1, pb, 1] -= inc[kb, r, 1] * yr
                    acc[l - 1, pb, 3] -= inc[kb, r, 3] * yr
    return y


@numba.njit(cache=True)
def farkas_check(tab, ka, k0, k1, y, fixed, vals, rel_tol):
    """:func:`granlp.lp.certificate.check_farkas` on the window's rows, compiled (the same sums).

    The block is the beads ``ka .. k1 - 1`` (layer ``a - 1`` and the window's
    layers), its rows the equilibrium rows of beads ``k0 .. k1 - 1`` (granlp's own
    ``A`` and right-hand sides, :class:`Tables`).  With ``r = A_eq^T y``,
    ``L = y . b``: ``R = sum_fixed r_k . v_k + sum_free sum_edges max(r_k . e, 0) U_k``
    (the cone's Coulomb edges ``(1, a)``, ``(1, b)`` of each contact, ``U_k`` the
    layer load), both signs of ``y``, ``ok`` when ``L - R > 0`` and
    ``(L - R) / scale > rel_tol``, ``scale`` the sum of the magnitudes of the terms
    (plus ``1e-16`` of the edges' magnitudes), as the Python check; the better sign
    is kept as there.  Tested against it (``tests/test_exact_window.py``).

    Parameters
    ----------
    tab : Tables
    ka, k0, k1 : int
        First bead of layer ``a - 1`` (``= k0`` when ``a = 0``), of layer ``a``, and
        the end of the window.
    y : numpy.ndarray, shape (3 (k1 - k0),)
        Multipliers of the window's equilibrium rows (physical).
    fixed : numpy.ndarray of bool, shape (k1 - ka,)
    vals : numpy.ndarray, shape (k1 - ka, 4)
        The fixed beads' ``q1, q2, s1, s2``.
    rel_tol : float

    Returns
    -------
    ok : bool
    lower, upper, margin, relative, scale : float
        As :class:`~granlp.lp.certificate.CertificateCheck`.
    r : numpy.ndarray, shape (4 (k1 - ka),)
        ``A_eq^T y`` of the sign kept.
    """
    nb = k1 - ka
    r_eq = np.zeros(4 * nb)
    lower_eq = 0.0
    scale_eq = 0.0
    for j in range(3 * (k1 - k0)):
        row = 3 * k0 + j
        yj = y[j]
        b = tab.row_lo[row]
        lower_eq += yj * b
        scale_eq += abs(yj * b)
        if yj != 0.0:
            for e in range(tab.indptr[row], tab.indptr[row + 1]):
                r_eq[tab.indices[e] - 4 * ka] += tab.data[e] * yj
    best_ok = False
    best = (-math.inf, 0.0, 0.0, -math.inf, -math.inf, 0.0)
    best_sign = 1.0
    for si in range(2):
        sign = 1.0 if si == 0 else -1.0
        lower = sign * lower_eq
        scale = scale_eq
        upper = 0.0
        up_sum = 0.0
        edge_abs = 0.0
        for kk in range(nb):
            R0 = sign * r_eq[4 * kk]
            R1 = sign * r_eq[4 * kk + 1]
            R2 = sign * r_eq[4 * kk + 2]
            R3 = sign * r_eq[4 * kk + 3]
            if fixed[kk]:
                for f in range(4):
                    t = sign * r_eq[4 * kk + f] * vals[kk, f]
                    upper += t
                    scale += abs(t)
            else:
                kb = ka + kk
                a1, b1, a2, b2 = tab.slopes[kb, 0], tab.slopes[kb, 1], tab.slopes[kb, 2], tab.slopes[kb, 3]
                U = tab.load[kb]
                for e in range(4):
                    if e == 0:
                        ev = R0 + a1 * R2
                    elif e == 1:
                        ev = R0 + b1 * R2
                    elif e == 2:
                        ev = R1 + a2 * R3
                    else:
                        ev = R1 + b2 * R3
                    up_sum += max(ev, 0.0) * U
                    edge_abs += abs(ev) * U
        upper += up_sum
        scale += edge_abs * 1e-16 + up_sum
        margin = lower - upper
        if scale > 0:
            rel = margin / scale
        else:
            rel = math.inf if margin > 0 else -math.inf
        if not math.isfinite(lower):
            rel = -math.inf
            margin = -math.inf
        ok = math.isfinite(margin) and margin > 0 and rel > rel_tol
        if si == 0 or (ok and not best_ok) or (ok == best_ok and rel > best[3]):
            best_ok = ok
            best = (lower, upper, margin, rel, scale, 0.0)
            best_sign = sign
    r = best_sign * r_eq
    return best_ok, best[0], best[1], best[2], best[3], best[4], r


@numba.njit(cache=True)
def window_test(lat, tab, a, depth, out, order, k, tol, max_iter, rel_tol, half):
    """The repair window's verdict: rows in ``p``, the LP, and a found certificate verified.

    :func:`window_rows`, :func:`farkas_lp` (the rows within :data:`PRIORITY_HALF`
    columns of the last fixed draw priced first); a combination found is mapped to the
    window's equilibrium rows (:func:`rows_multipliers`) and verified by
    :func:`farkas_check` with layer ``a - 1`` and the first ``k`` beads of
    ``order`` fixed at their forces in ``out``.  With ``half > 0`` (and ``k > 0``)
    the LP is that of the local relaxation around the last fixed draw
    (:func:`local_rows`): its combination, zero on the other rows, is checked on
    the whole window's rows in the same way.

    Parameters
    ----------
    lat : Lattice
    tab : Tables
    a, depth, out, order, k
        As :func:`window_rows` (the unit is ``tab.mean[a]``).
    tol, max_iter
        As :func:`farkas_lp` (at least ``4 (n + 1)`` pivots are allowed, ``n`` the
        window's free ``p``).
    rel_tol : float
        The check's relative margin.
    half : float
        Half-width in columns of the local relaxation (:func:`local_rows`); 0: the
        whole window.

    Returns
    -------
    status : int
        :data:`FEASIBLE` (a point: a "maybe"), :data:`INFEASIBLE` (a certificate
        found *and verified*: a proof), :data:`UNDECIDED` (no verdict, or a
        certificate that does not verify) or :data:`RELAXED` (the local
        relaxation has a point: no verdict on the whole window).
    check : tuple
        ``(ok, lower, upper, margin, relative, scale, r)`` of :func:`farkas_check`
        (meaningful with :data:`INFEASIBLE`).
    iters : int
        Simplex pivots.
    """
    q1, q2, s1, s2, p = out
    gi, gv, h, gam, bead, vid, p0 = window_rows(lat, a, depth, out, order, k, tab.mean[a])
    empty = (False, 0.0, 0.0, 0.0, 0.0, 0.0, np.zeros(0))
    if half > 0 and k > 0 and 2 * half + 1 < lat.mask.shape[1]:
        gi2, gv2, h2, p02, rowmap = local_rows(gi, gv, h, p0, vid, order[k - 1], half, lat.cyclic)
        status, lam2, pt, level, iters = farkas_lp(gi2, gv2, h2, p02, tol, max(max_iter, 4 * (p02.size + 1)),
                                                   np.zeros(0, dtype=np.bool_))
        if status != INFEASIBLE:
            return (RELAXED if status == FEASIBLE else status), empty, iters
        lam = np.zeros(h.size)
        for c2 in range(rowmap.size):
            lam[rowmap[c2]] = lam2[c2]
    else:
        # the rows near the last fixed draw priced first: a refutation is local (a few rows)
        prio = (near_rows(gi, vid, order[k - 1], PRIORITY_HALF, lat.cyclic)[1] if k > 0
                else np.zeros(0, dtype=np.bool_))
        status, lam, pt, level, iters = farkas_lp(gi, gv, h, p0, tol, max(max_iter, 4 * (p0.size + 1)), prio)
        if status != INFEASIBLE:
            return status, empty, iters
    y = rows_multipliers(lat, tab, a, depth, lam, gam, bead, vid)
    k0 = tab.first[a]
    ka = tab.first[a - 1] if a > 0 else k0
    k1 = tab.first[min(a + depth + 1, lat.mask.shape[0])]
    fixed = np.zeros(k1 - ka, dtype=np.bool_)
    vals = np.zeros((k1 - ka, 4))
    for kk in range(k0 - ka):
        fixed[kk] = True
    for kk in range(k):
        fixed[tab.bead_index[a, order[kk]] - ka] = True
    for kk in range(k1 - ka):
        if fixed[kk]:
            zb = tab.bead_z[ka + kk]
            ib = tab.bead_i[ka + kk]
            vals[kk, 0] = q1[zb, ib]
            vals[kk, 1] = q2[zb, ib]
            vals[kk, 2] = s1[zb, ib]
            vals[kk, 3] = s2[zb, ib]
    chk = farkas_check(tab, ka, k0, k1, y, fixed, vals, rel_tol)
    if not chk[0]:
        return UNDECIDED, chk, iters
    return INFEASIBLE, chk, iters


class CompiledWindow:
    """The repair window of rows ``a .. a + 2`` decided by the compiled LP in ``p`` (regular lattice).

    The same interface as the part of :class:`granlp.lp.backends.highs.HighsWindow`
    the exact sampler's repair uses: :meth:`test` (load and decide),
    :attr:`certificate` and :meth:`recheck`.  An infeasible verdict is returned only
    with its certificate verified on granlp's own rows (:func:`window_test`).

    Parameters
    ----------
    lat : Lattice
        The regular lattice record.
    form : Formulation
    tol : float
        The LP's tolerance (scaled units).
    max_iter : int
        Simplex pivots before the verdict is left undecided.
    rel_tol : float
        The check's relative margin.
    half : float
        Half-width in columns of the local relaxation solved instead of the whole
        window (:func:`local_rows`; 0: the whole window).

    Attributes
    ----------
    calls : int
        Tests.
    undecided : int
        Tests without a verdict (the caller then asks HiGHS).
    relaxed : bool
        Whether the last test was undecided because the local relaxation has a point.
    certificate : CertificateCheck or None
        The verified check of the last infeasible verdict.
    check : tuple or None
        The same as :func:`farkas_check` returned it (for the compiled segment cut).
    """

    def __init__(self, lat, form, tol=1e-9, max_iter=200, rel_tol=1e-9, half=0.0):
        self.lat = lat
        self.half = float(half)
        self.form = form
        self.tab = tables(form)
        self.tol = float(tol)
        self.max_iter = int(max_iter)
        self.rel_tol = float(rel_tol)
        self.calls = 0
        self.undecided = 0
        self.relaxed = False
        self.certificate = None
        self.check = None
        self._state = None

    def test(self, a, out, order, k, depth=2, half=None):
        """Whether rows ``a .. a + depth`` have a point, layer ``a - 1`` and ``k`` beads of layer ``a`` fixed.

        Parameters
        ----------
        a : int
        out : sequence of five (depth, width) arrays
            ``q1, q2, s1, s2, p`` of the network drawn so far (physical units).
        order : numpy.ndarray of int64
            The beads of layer ``a`` in visiting order; the first ``k`` are fixed.
        k : int
        depth : int
            Layers of rows below ``a`` (2 or 3; clipped at the bottom).
        half : float, optional
            Half-width of the local relaxation for this test (default :attr:`half`;
            0: the whole window).

        Returns
        -------
        bool or None
            True: a point (not a proof); False: no point, proved by a verified
            certificate (:attr:`certificate`); None: undecided.
        """
        from ..lp.certificate import CertificateCheck

        self.calls += 1
        self.certificate = None
        out = tuple(out[:5])
        st, chk, _ = window_test(self.lat, self.tab, int(a), int(depth), out, order, int(k), self.tol,
                                 self.max_iter, self.rel_tol, self.half if half is None else float(half))
        self.relaxed = st == RELAXED
        if st == FEASIBLE:
            return True
        if st != INFEASIBLE:
            self.undecided += 1
            return None
        self.check = chk
        ok, lower, upper, margin, rel, scale, r = chk
        self.certificate = CertificateCheck(ok=bool(ok), lower=float(lower), upper=float(upper), margin=float(margin),
                                            relative=float(rel), scale=float(scale), r=r)
        self._state = (int(a), out, int(self.tab.first[a - 1] if a > 0 else self.tab.first[a]), order[:k])
        return False

    def recheck(self, i, values, rel_tol=1e-9):
        """The last verified certificate with fixed bead ``(a, i)`` at other forces (:func:`~granlp.lp.backends.highs.recheck_certificate`).

        Parameters
        ----------
        i : int
            Column of one of the fixed beads of layer ``a``.
        values : array_like, shape (4,)
            Its ``q1, q2, s1, s2`` to check (physical units).
        rel_tol : float

        Returns
        -------
        CertificateCheck
        """
        from ..errors import SolverError
        from ..lp.backends.highs import recheck_certificate

        if self.certificate is None:
            raise SolverError("recheck needs a verified certificate of the last test")
        a, out, ka, prefix = self._state
        if i not in prefix:
            raise SolverError(f"bead ({a}, {i}) is not fixed in the window")
        old = [float(out[f][a, i]) for f in range(4)]
        return recheck_certificate(self.certificate, int(self.tab.bead_index[a, i]) - ka, old, values, rel_tol)
