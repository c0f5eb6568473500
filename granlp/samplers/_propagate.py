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
layer ``z + 1`` still has a non-empty interval.  The boxes, the differences, the
relaxation laps, the propagation of a fixed ``p`` and the visiting order are written
once, in :mod:`granlp._kernels.window`; the kernels here put them together.
"""

import math
from typing import NamedTuple

import numba
import numpy as np
from numba.extending import overload

from .. import _kernels as _K
from ..equations import vertex_split
from .._kernels.exact_window import window_test
from ._tvpi import N_COND, consistency, inequalities
from .._kernels.window import (
    CERT_EFFORT_FIELDS, DEAD_END, EDGE, EFFORT_FIELDS, EHI, ELO, HI, LO, NEED_LP, OK, S1, S2, SG, V1, V2, Effort,
    clip_resume, crossed, cycle_dead, differences, layer_boxes, layer_order, new_chain, pin, position, relax, sigma_interval,
    take, uniform, write_layer,
)

__all__ = ["Window", "Band", "window_record", "sigma_interval", "window_kernel", "complete_kernel", "propagate_rows",
           "certify_kernel", "last_witnessed", "prefix_witnessed", "repair_kernel", "REPAIR_CUT", "REPAIR_ALL", "REPAIR_NONE",
           "REPAIR_UNDECIDED", "segment_cut", "repair_loop", "LOOP_DONE", "LOOP_DEAD_END", "LOOP_BUDGET", "LOOP_FIELDS",
           "Effort", "EFFORT_FIELDS", "CERT_EFFORT_FIELDS", "DEAD_END", "OK", "NEED_LP"]


class Window(NamedTuple):
    """What the window kernels need beyond the lattice, one record per sampler.

    Attributes
    ----------
    K : int
        Layers below the current one the window looks at (1: the exact one-layer
        chain; >= 2: the chain alternated with row propagation).
    rtol : float
        Relative tolerance (bounds crossing by less are equal).
    max_sweeps : int
        Cap on the row-propagation sweeps per round (``K >= 2``).
    indptr, indices, data : numpy.ndarray
        The whole-network LP's rows in CSR form (:mod:`granlp.lp.formulation`).
    row_lo, row_hi : numpy.ndarray
        Their bounds.
    cl0, cu0 : numpy.ndarray, shape (4 n_beads,)
        Valid finite column bounds (``q1, q2, s1, s2`` of each bead).
    bead_index : numpy.ndarray of int, shape (depth, width)
        Column block of each bead.
    n_beads : int
    """

    K: int
    rtol: float
    max_sweeps: int
    indptr: np.ndarray
    indices: np.ndarray
    data: np.ndarray
    row_lo: np.ndarray
    row_hi: np.ndarray
    cl0: np.ndarray
    cu0: np.ndarray
    bead_index: np.ndarray
    n_beads: int


class Band(NamedTuple):
    """Layers ``z .. z+2`` of a regular lattice record, seen alone (the two-layer certificates).

    The fields of :class:`granlp._kernels.Lattice` that the window functions read:
    ``mask, ul, ur`` restricted to the three layers, the rest as in the record
    (compact physics: ``coef`` and ``slopes`` do not depend on the layer).
    """

    mask: np.ndarray
    ul: np.ndarray
    ur: np.ndarray
    cyclic: bool
    lid: np.ndarray
    w: float
    coef: np.ndarray
    slopes: np.ndarray


def window_record(form, K=1, rtol=1e-12, max_sweeps=30):
    """The :class:`Window` record of a formulation.

    Parameters
    ----------
    form : granlp.lp.formulation.Formulation
    K : int
    rtol : float
    max_sweeps : int

    Returns
    -------
    Window
    """
    A = form.A.tocsr()
    return Window(int(K), float(rtol), int(max_sweeps), A.indptr.astype(np.int64), A.indices.astype(np.int64),
                  A.data.astype(float), form.row_lo.astype(float), form.row_hi.astype(float),
                  np.maximum(form.col_lo, -form.implied_bound).astype(float),
                  np.minimum(form.col_hi, form.implied_bound).astype(float),
                  np.ascontiguousarray(form.bead_index, dtype=np.int64), int(form.n_beads))


# ---------------------------------------------------------------------------
# K >= 2: interval consistency over the rows of the whole-network LP
# ---------------------------------------------------------------------------
@numba.njit(cache=True)
def _activity(win, r, cl, cu):
    """``(min, max)`` of row ``r``'s ``sum_k A[r, k] x_k`` over the column bounds."""
    mn = 0.0
    mx = 0.0
    for e in range(win.indptr[r], win.indptr[r + 1]):
        a = win.data[e]
        k = win.indices[e]
        lk = cl[k]
        uk = cu[k]
        pos = a > 0.0
        mn += a * (lk if pos else uk)
        mx += a * (uk if pos else lk)
    return mn, mx


@numba.njit(cache=True)
def propagate_rows(win, rows, cl, cu, free, scale):
    """Bounds propagation (interval consistency) over a set of linear rows.

    Each row ``r`` of ``A`` (CSR ``win.indptr, win.indices, win.data``) reads
    ``row_lo[r] <= sum_k A[r, k] x_k <= row_hi[r]``; the column bounds ``cl <= x <= cu``
    (finite) are tightened in place, only where ``free[k]`` is true, by the standard
    activity argument, sweeping over ``rows`` until no bound moves by more than
    ``win.rtol * scale`` or ``win.max_sweeps`` sweeps were made.  The result is an
    *outer* approximation of the projection of the polytope on each column: sound (a
    point of the polytope never leaves the bounds) but not tight in general.

    Returns
    -------
    (sweeps, infeasible) : (int, bool)
        ``infeasible`` when some bound crossed by more than the tolerance: then no
        point satisfies the rows (a proof, up to rounding).
    """
    tol = win.rtol * scale
    sweeps = 0
    for sw in range(win.max_sweeps):
        sweeps += 1
        moved = 0.0
        for rr in range(rows.size):
            r = rows[rr]
            lo_r = win.row_lo[r]
            hi_r = win.row_hi[r]
            mn, mx = _activity(win, r, cl, cu)
            if mn > hi_r + tol or mx < lo_r - tol:
                return sweeps, True
            for e in range(win.indptr[r], win.indptr[r + 1]):
                k = win.indices[e]
                if not free[k]:
                    continue
                a = win.data[e]
                pos = a > 0.0
                lk = cl[k]
                uk = cu[k]
                # what the row allows x_k: an upper bound and a lower bound
                up = math.inf
                dn = -math.inf
                if hi_r < math.inf:
                    x = (hi_r - (mn - a * (lk if pos else uk))) / a
                    if pos:
                        up = x
                    else:
                        dn = x
                if lo_r > -math.inf:
                    x = (lo_r - (mx - a * (uk if pos else lk))) / a
                    if pos:
                        dn = x
                    else:
                        up = x
                if up < uk:
                    moved = max(moved, uk - up)
                    cu[k] = up
                if dn > lk:
                    moved = max(moved, dn - lk)
                    cl[k] = dn
                if cl[k] > cu[k] + tol:
                    return sweeps, True
                # the activities of the row change with the bound: recompute lazily
                mn, mx = _activity(win, r, cl, cu)
        if moved <= tol:
            break
    return sweeps, False


@numba.njit(cache=True)
def _window_rows(lat, win, cols, z, ch):
    """Set up the rows of layer ``z``'s window (``K >= 2``): their column bounds and their list.

    Layer ``z - 1`` and the ``q`` of layer ``z`` are frozen (fixed), the ``s`` of
    layer ``z`` and every column of layers ``z+1 .. z+K`` start from the valid bounds
    ``cl0, cu0``.  The rows (eq. 4 and the cone) of the beads of layers ``z+1 ..
    z+K`` are written to the buffer ``cols[3]``; returns their number.
    """
    mask = lat.mask
    D, W = mask.shape
    cl, cu, free, rows = cols
    cl0 = win.cl0
    cu0 = win.cu0
    bead_index = win.bead_index
    zk = min(z + win.K, D - 1)
    for i in range(W):
        if mask[z, i]:
            k = bead_index[z, i]
            cl[4 * k] = cu[4 * k] = ch[V1, i]
            cl[4 * k + 1] = cu[4 * k + 1] = ch[V2, i]
            free[4 * k] = False
            free[4 * k + 1] = False
            for v in range(2, 4):
                cl[4 * k + v] = cl0[4 * k + v]
                cu[4 * k + v] = cu0[4 * k + v]
        if z > 0 and mask[z - 1, i]:
            k = bead_index[z - 1, i]
            for v in range(4):
                free[4 * k + v] = False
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
                    rows[nrows] = 3 * win.n_beads + 4 * k + r
                    nrows += 1
    return nrows


@numba.njit(cache=True)
def _rows_round(lat, win, cols, rows, z, ch, tol, scale):
    """One round of the window rows: ``p`` bounds -> ``s`` bounds of layer ``z``, propagate, read back.

    Returns ``(sweeps, dead, moved)``: the row sweeps made, whether the window is
    infeasible, and the largest move of a ``p`` bound or difference bound.
    """
    mask, ul, ur = lat.mask, lat.ul, lat.ur
    W = mask.shape[1]
    cl, cu, free = cols[0], cols[1], cols[2]
    bead_index = win.bead_index
    for i in range(W):
        if mask[z, i]:
            k = bead_index[z, i]
            x = 0.5 * (ch[SG, i] + ch[LO, i])
            if x > cl[4 * k + 2]:
                cl[4 * k + 2] = x
            x = 0.5 * (ch[SG, i] + ch[HI, i])
            if x < cu[4 * k + 2]:
                cu[4 * k + 2] = x
            x = 0.5 * (ch[SG, i] - ch[HI, i])
            if x > cl[4 * k + 3]:
                cl[4 * k + 3] = x
            x = 0.5 * (ch[SG, i] - ch[LO, i])
            if x < cu[4 * k + 3]:
                cu[4 * k + 3] = x
    sw, inf = propagate_rows(win, rows, cl, cu, free, scale * (win.K + 1))
    if inf:
        return sw, True, 0.0
    moved = 0.0
    dead = False
    for i in range(W):
        if not mask[z, i]:
            continue
        k = bead_index[z, i]
        Sg = ch[SG, i]
        nl = max(2.0 * cl[4 * k + 2] - Sg, Sg - 2.0 * cu[4 * k + 3])
        nu = min(2.0 * cu[4 * k + 2] - Sg, Sg - 2.0 * cl[4 * k + 3])
        if nl > ch[LO, i]:
            moved = max(moved, nl - ch[LO, i])
            ch[LO, i] = nl
        if nu < ch[HI, i]:
            moved = max(moved, ch[HI, i] - nu)
            ch[HI, i] = nu
    for m in range(W):
        if not mask[z + 1, m]:
            continue
        a = ul[z + 1, m]
        b = ur[z + 1, m]
        if a >= 0 and b >= 0:
            k = bead_index[z + 1, m]
            x = 2.0 * (cl[4 * k + 2] + cl[4 * k + 3]) - ch[SG, a] - ch[SG, b]
            if x > ch[ELO, a]:
                moved = max(moved, x - ch[ELO, a])
                ch[ELO, a] = x
            x = 2.0 * (cu[4 * k + 2] + cu[4 * k + 3]) - ch[SG, a] - ch[SG, b]
            if x < ch[EHI, a]:
                moved = max(moved, ch[EHI, a] - x)
                ch[EHI, a] = x
            if ch[ELO, a] > ch[EHI, a] + tol:
                dead = True
    if crossed(mask, z, ch, tol):
        dead = True
    return sw, dead, moved


@numba.njit(cache=True, inline="always")
def _settle(lat, win, cols, rows, z, ch, tol, scale, check_cycle, pinned, effort):
    """Tight bounds of layer ``z`` after a bead is fixed; True when the window is infeasible.

    Full relaxation while no bead is fixed (``pinned < 0``) or with the window rows
    (``K >= 2``, alternated with :func:`_rows_round` until nothing moves), else the
    propagation outwards from the bead ``pinned``; ``check_cycle``: test the sum of
    the differences round the cycle once.
    """
    D = lat.mask.shape[0]
    use_rows = win.K >= 2 and z + 1 < D
    laps = 2 if lat.cyclic else 1
    dead = False
    for rnd in range(50):
        if pinned < 0 or use_rows:
            relax(ch, laps)
            effort[Effort.SWEEPS] += 2 * laps
        else:
            effort[Effort.STEPS] += pin(ch, pinned)
        if check_cycle and cycle_dead(ch, tol):
            dead = True
        check_cycle = False
        if crossed(lat.mask, z, ch, tol):
            dead = True
        if dead or not use_rows:
            break
        sw, dead, moved = _rows_round(lat, win, cols, rows, z, ch, tol, scale)
        effort[Effort.SWEEPS] += sw
        if dead or moved <= tol:
            break
    return dead


@numba.njit(cache=True, inline="always")
def _layer_system(lat, z, ch, tol):
    """Boxes tightened by layer ``z + 1``'s constraints; ``(dead, closed)`` (no constraints below the last layer)."""
    if crossed(lat.mask, z, ch, tol):
        return True, False
    if z + 1 < lat.mask.shape[0]:
        return differences(lat, z, ch, tol)
    ch[EDGE, :] = 0.0
    return False, False


def layer_constraints(coef, lat, z, ch, tol, cons):
    """The system of layer ``z`` given layer ``z + 1``: ``(dead, closed, n)``.

    Regular lattice (compact ``coef``): the chain of difference constraints in
    ``ch`` (:func:`_layer_system`), ``n = 0``.  Per-contact angles (``coef`` the
    bead table): the ``n`` two-variable inequalities of
    :func:`granlp.samplers._tvpi.inequalities` in ``cons = (ci, cf)``, ``closed``
    False.  Chosen when numba compiles the caller.
    """


@overload(layer_constraints, inline="always")
def _ov_layer_constraints(coef, lat, z, ch, tol, cons):
    if coef.ndim == 1:
        def impl(coef, lat, z, ch, tol, cons):
            dead, closed = _layer_system(lat, z, ch, tol)
            return dead, closed, 0
    else:
        def impl(coef, lat, z, ch, tol, cons):
            if crossed(lat.mask, z, ch, tol):
                return True, False, 0
            if z + 1 < lat.mask.shape[0]:
                return False, False, inequalities(lat, z, ch, cons)
            return False, False, 0
    return impl


@numba.njit(cache=True)
def window_kernel(lat, win, start, direction, rng, z0, z1, replay, resume, out, effort):
    """Draw layers ``z0 .. z1-1``, each ``p`` uniform in its window-``K`` interval.

    ``K = 1``: the exact one-layer window (module docstring), O(width) per layer.
    ``K >= 2``: the same chain, alternated with bounds propagation
    (:func:`propagate_rows`) over the rows of the whole-network LP of the beads of
    layers ``z+1 .. z+K``, starting from the valid column bounds; until neither
    moves.  The interval is then an outer approximation of the exact window-``K``
    interval, at least as tight as ``K = 1``.  Per-contact angles (``K = 1``, no
    replay): laps of interval consistency over the two-variable inequalities of
    :mod:`granlp.samplers._tvpi`, an outer bound of the one-layer interval (a given
    prefix is not checked against it).

    Parameters
    ----------
    lat : Lattice
        The lattice record (:func:`granlp._kernels.lattice`): compact (60 degree
        slopes) for the regular chain, the bead table for per-contact angles (no
        NaN in its bounds: every ``alpha > 0``).
    win : Window
        :func:`window_record`.
    start, direction : numpy.ndarray of int, shape (depth,)
        The visiting order of layer ``z`` starts at ``start[z]`` and goes in
        ``direction[z]`` (+1 or -1), round the layer.
    rng : numpy.random.Generator
    z0, z1 : int
        Layers drawn; those above ``z0`` must be complete in ``q1, q2, s1, s2``.
    replay : bool
        Nothing is drawn: each bead takes the ``p`` already in ``p`` (a given
        history), and ``plo, phi`` receive the intervals along that history.
    resume : (int, float, float)
        ``(k, lo, hi)``: in layer ``z0`` the first ``k`` beads of the visiting order
        are replayed from ``p``, the next is drawn in its interval intersected with
        ``[lo, hi]`` (a redraw after a rejection; ``(0, -inf, inf)`` draws layer
        ``z0`` afresh).
    out : tuple of seven float arrays, shape (depth, width)
        ``q1, q2, s1, s2, p, plo, phi``: the forces, the ``p`` and the interval each
        bead used, written layer by layer.
    effort : numpy.ndarray of int64, shape (4,)
        Accumulates the :class:`~granlp._kernels.window.Effort` fields draws, sweeps
        (full relaxation laps and row-propagation sweeps), steps (incremental
        propagation) and dead ends.

    Returns
    -------
    (z, status) : (int, int)
        ``(z1, OK)`` when complete; ``(z, DEAD_END)`` when the window system of
        layer ``z`` is infeasible given the layers above (layer ``z`` not written).
    """
    D, W = lat.mask.shape
    general = lat.coef.ndim == 3
    use_rows = win.K >= 2 and not general
    # the column bounds and rows of the window exist only for K >= 2 (a copy per call)
    ncol = win.cl0.size if use_rows else 0
    cols = (win.cl0[:ncol].copy(), win.cu0[:ncol].copy(), np.ones(ncol, dtype=np.bool_),
            np.empty(7 * W * win.K if use_rows else 0, dtype=np.int64))
    # the inequalities of per-contact angles (none on the regular lattice)
    ncon = N_COND * W if general else 0
    cons = (np.empty((2, ncon), dtype=np.int64), np.empty((3, ncon)), np.empty((3, N_COND)), np.empty((2, 3)))
    work = (new_chain(W), cols, cons)
    return _window_core(lat, win, work, start, direction, rng, z0, z1, replay, resume, out, effort)


@numba.njit(cache=True)
def complete_kernel(lat, win, start, direction, rng, zt, kt, out, effort, max_tries, budget):
    """Complete a prefix by propagation, redrawing below it at dead ends: a witness, not a sample.

    Draws from position ``kt`` of layer ``zt`` to the bottom (:func:`window_kernel`,
    the ``kt`` beads before it kept); at a dead end of layer ``z`` for the ``n``-th
    time, goes back ``1 + n // 8`` layers (not above the prefix) and draws again,
    at most ``max_tries`` times per layer and ``budget`` kernel passes in all.  The
    loop of the exact sampler's witnesses in one compiled call.

    Parameters
    ----------
    lat, win, start, direction, rng, out, effort
        As :func:`window_kernel` (``rng`` an auxiliary stream).
    zt, kt : int
        The prefix: layers above ``zt`` and the first ``kt`` beads of layer ``zt`` in
        visiting order, complete in ``out``.
    max_tries, budget : int

    Returns
    -------
    bool
        Whether ``out`` now holds a complete network.
    """
    D = lat.mask.shape[0]
    tries = np.zeros(D, dtype=np.int64)
    z, rk = zt, kt
    for _ in range(budget):
        z, status = window_kernel(lat, win, start, direction, rng, z, D, np.bool_(False), (rk, -math.inf, math.inf), out,
                                  effort)
        if status != DEAD_END:
            return True
        n = tries[z]
        if n >= max_tries:
            return False
        tries[z] = n + 1
        back = 1 + n // 8
        if z - back > zt:
            z, rk = z - back, 0
        else:
            z, rk = zt, kt
    return False


@numba.njit(cache=True, _nrt=False)
def _window_core(lat, win, work, start, direction, rng, z0, z1, replay, resume, out, effort):
    """:func:`window_kernel` with its work arrays ``(chain, columns, inequalities)`` given."""
    mask = lat.mask
    D, W = mask.shape
    q1, q2, s1, s2, p, plo, phi = out
    ch, cols, cons = work
    general = lat.coef.ndim == 3
    use_rows = win.K >= 2 and not general
    incremental = not use_rows and not general
    rows = cols[3][:0]
    for z in range(z0, z1):
        scale = layer_boxes(lat, z, q1, q2, s1, s2, ch)
        tol = win.rtol * scale
        dead, closed, nc = layer_constraints(lat.coef, lat, z, ch, tol, cons)
        if use_rows and z + 1 < D:
            rows = cols[3][:_window_rows(lat, win, cols, z, ch)]
        pinned = -1
        pos = 0
        for kk in range(W + 1):
            if dead:
                pass
            elif pinned >= 0 and incremental:
                # the common case: the bead just fixed, propagated outwards
                effort[Effort.STEPS] += pin(ch, pinned)
                dead = crossed(mask, z, ch, tol)
            elif general:
                dead = consistency(mask, z, ch, cons[0], cons[1], nc, tol, scale, effort)
            else:
                dead = _settle(lat, win, cols, rows, z, ch, tol, scale, closed and kk == 0, pinned, effort)
            if dead:
                effort[Effort.DEAD_ENDS] += 1
                return z, DEAD_END
            if kk == W:
                break
            i = position(start[z], direction[z], kk, W)
            if not mask[z, i]:
                continue
            pv, lo, hi, drawn = take(ch[LO, i], ch[HI, i], pos, z == z0, resume, replay, p[z, i], rng)
            pos += 1
            plo[z, i] = lo
            phi[z, i] = hi
            if drawn:
                effort[Effort.DRAWS] += 1
            elif not general and (pv < lo - tol or pv > hi + tol):
                # the history leaves this window's interval
                effort[Effort.DEAD_ENDS] += 1
                return z, DEAD_END
            p[z, i] = pv
            ch[LO, i] = pv
            ch[HI, i] = pv
            pinned = i
        write_layer(lat, z, ch, q1, q2, s1, s2, p)
        if use_rows:
            _fix_columns(lat, win, cols, z, out)
    return z1, OK


@numba.njit(cache=True, inline="always")
def _fix_columns(lat, win, cols, z, out):
    """The columns of layer ``z``, now drawn, fixed at its forces (``K >= 2``)."""
    cl, cu = cols[0], cols[1]
    q1, q2, s1, s2 = out[0], out[1], out[2], out[3]
    for i in range(lat.mask.shape[1]):
        if lat.mask[z, i]:
            k = win.bead_index[z, i]
            cl[4 * k] = cu[4 * k] = q1[z, i]
            cl[4 * k + 1] = cu[4 * k + 1] = q2[z, i]
            cl[4 * k + 2] = cu[4 * k + 2] = s1[z, i]
            cl[4 * k + 3] = cu[4 * k + 3] = s2[z, i]


# ---------------------------------------------------------------------------
# K = 2, exact: the one-layer chain plus certificates, LP where none is found
# ---------------------------------------------------------------------------
@numba.njit(cache=True, _nrt=False)
def _k2_certificate(e, kpos, order, sub, src, ch, tol, work, nxt):
    """Whether ``p_i = e`` has a completion over two layers, shown by construction.

    Fixes bead ``i = order[kpos]`` of layer ``z`` at ``e``, completes the layer with
    every later bead at the midpoint of its exact one-layer interval (then at a
    quarter and at three quarters), propagating each fix, and checks that the
    one-layer system of layer ``z + 1`` (boxes from the resulting ``Sigma'``,
    differences from layer ``z + 2``) is feasible.  True is a proof (up to ``tol``)
    that ``e`` lies in the exact window-2 interval; False proves nothing.

    ``sub`` is the lattice record restricted to layers ``z .. z+2`` (``z + 2 <
    depth``), ``ch`` layer ``z``'s state, ``work`` and ``nxt`` work states, ``src``
    the rows ``V1, V2, S1, S2`` of ``work`` as one-row force arrays.
    """
    for attempt in range(3):
        frac = 0.5 if attempt == 0 else (0.25 if attempt == 1 else 0.75)
        if _k2_completion(e, frac, kpos, order, sub, src, ch, tol, work, nxt):
            return True
    return False


@numba.njit(cache=True, _nrt=False)
def _k2_completion(e, frac, kpos, order, sub, src, ch, tol, work, nxt):
    """One completion of :func:`_k2_certificate` (later beads at ``frac`` of their intervals)."""
    for r in range(ch.shape[0]):
        for j in range(ch.shape[1]):
            work[r, j] = ch[r, j]
    for kk in range(kpos, order.size):
        j = order[kk]
        v = e if kk == kpos else work[LO, j] + frac * (work[HI, j] - work[LO, j])
        if v < work[LO, j] - tol or v > work[HI, j] + tol:
            return False
        work[LO, j] = v
        work[HI, j] = v
        pin(work, j)
    # layer z+1: its Sigma', forces and boxes
    for j in range(ch.shape[1]):
        x1, x2 = vertex_split(work[SG, j], work[LO, j])
        work[S1, j] = x1
        work[S2, j] = x2
    layer_boxes(sub, 1, src[0], src[1], src[2], src[3], nxt)
    if crossed(sub.mask, 1, nxt, tol):
        return False
    dead, closed = differences(sub, 1, nxt, tol)
    if dead or (closed and cycle_dead(nxt, tol)):
        return False
    relax(nxt, 2 if sub.cyclic else 1)
    return not crossed(sub.mask, 1, nxt, tol)


@numba.njit(cache=True)
def certify_kernel(lat, win, start, direction, rng, z0, z1, resume, shrink, out, effort):
    """Draw layers ``z0 .. z1-1``, each ``p`` uniform in its exact window-2 interval.

    The exact one-layer interval ``[L, U]`` (as in :func:`window_kernel`) contains
    the window-2 one and both are intervals, so when both ends ``L`` and ``U`` carry a
    certificate (:func:`_k2_certificate`) they are equal and the bead is drawn in
    ``[L, U]``.  Otherwise the kernel stops and returns ``NEED_LP``: the caller
    computes the window-2 interval by LP and calls again with ``resume = (k, lo,
    hi)`` (``k`` the visiting position of that bead in layer ``z0``, the beads before
    it replayed from ``p``; ``[lo, hi]`` the interval to use for it).  In the last
    two layers the one-layer window is the whole remaining network and no
    certificate is needed.

    Parameters are those of :func:`window_kernel` (``win.K`` is not used), and
    ``shrink`` (float): the certificates are tried at ``L + d``, ``U - d`` with
    ``d = shrink (U - L)``.  On return with ``NEED_LP`` row ``z`` of the forces is
    not written.

    Returns
    -------
    (z, status, k) : (int, int, int)
        ``status`` is ``OK`` (``z = z1``), ``DEAD_END`` (layer ``z``'s one-layer system
        is infeasible; nothing of it is written) or ``NEED_LP`` (bead at visiting
        position ``k`` of layer ``z``; the beads before it are drawn into ``p``).
        ``effort`` (int64[6]): the :class:`~granlp._kernels.window.Effort` fields.
    """
    W = lat.mask.shape[1]
    work = (new_chain(W), new_chain(W), new_chain(W), np.empty(W, dtype=np.int64))
    return _certify_core(lat, win, work, start, direction, rng, z0, z1, resume, shrink, out, effort)


@numba.njit(cache=True, _nrt=False)
def _certify_core(lat, win, work_arrays, start, direction, rng, z0, z1, resume, shrink, out, effort):
    """:func:`certify_kernel` with its work arrays ``(chain, two work chains, order)`` given."""
    mask, ul, ur, cyclic = lat.mask, lat.ul, lat.ur, lat.cyclic
    D, W = mask.shape
    q1, q2, s1, s2, p, plo, phi = out
    ch, work, nxt, order = work_arrays
    src = (work[V1:V1 + 1], work[V2:V2 + 1], work[S1:S1 + 1], work[S2:S2 + 1])
    laps = 2 if cyclic else 1
    for z in range(z0, z1):
        scale = layer_boxes(lat, z, q1, q2, s1, s2, ch)
        tol = win.rtol * scale
        dead, closed = _layer_system(lat, z, ch, tol)
        if closed and not dead and cycle_dead(ch, tol):
            dead = True
        if not dead:
            relax(ch, laps)
            effort[Effort.SWEEPS] += 2 * laps
            dead = crossed(mask, z, ch, tol)
        if dead:
            effort[Effort.DEAD_ENDS] += 1
            return z, DEAD_END, 0
        vis = order[:layer_order(mask, z, start, direction, order)]
        # layers z .. z+2 seen alone: the certificates' lattice
        sub = Band(mask[z:z + 3], ul[z:z + 3], ur[z:z + 3], cyclic, lat.lid, lat.w, lat.coef, lat.slopes)
        need_cert = z + 2 < D
        for kk in range(vis.size):
            i = vis[kk]
            lo = ch[LO, i]
            hi = ch[HI, i]
            if z == z0 and kk < resume[0]:
                pv = p[z, i]
            else:
                if z == z0 and kk == resume[0]:
                    lo, hi = clip_resume(lo, hi, resume)
                elif need_cert and hi > lo + tol:
                    effort[Effort.CERTIFICATES] += 1
                    # certificates just inside the ends: at the ends themselves the
                    # next layer's system is degenerate (a point) and round-off decides
                    d = shrink * (hi - lo)
                    ok = _k2_certificate(lo + d, kk, vis, sub, src, ch, tol, work, nxt)
                    if ok:
                        ok = _k2_certificate(hi - d, kk, vis, sub, src, ch, tol, work, nxt)
                    if not ok:
                        effort[Effort.UNCERTIFIED] += 1
                        return z, NEED_LP, kk
                plo[z, i] = lo
                phi[z, i] = hi
                pv = uniform(lo, hi, rng)
                p[z, i] = pv
                effort[Effort.DRAWS] += 1
            ch[LO, i] = pv
            ch[HI, i] = pv
            effort[Effort.STEPS] += pin(ch, i)
        write_layer(lat, z, ch, q1, q2, s1, s2, p)
    return z1, OK, 0


@numba.njit(cache=True, _nrt=False)
def _prefix_witness(k, vis, prow, sub, src, base, tol, ch, work, nxt):
    """Whether the first ``k`` beads of ``vis`` (at their ``p`` in ``base``'s pins) have a two-layer completion.

    Shown by construction (:func:`_k2_completion`, the rest of the layer at the
    same fraction of each interval: 1/2, 1/4, 3/4, 1/20, 19/20); True is a proof up to
    ``tol``, False proves nothing.  ``prow`` holds the layer's ``p``, ``base`` its
    settled chain, ``ch`` a work chain the prefix is pinned in.
    """
    for r in range(base.shape[0]):
        for j in range(base.shape[1]):
            ch[r, j] = base[r, j]
    mask = sub.mask
    for kk in range(k):
        j = vis[kk]
        v = prow[j]
        if v < ch[LO, j] - tol or v > ch[HI, j] + tol:
            return False
        ch[LO, j] = v
        ch[HI, j] = v
        pin(ch, j)
        if crossed(mask, 0, ch, tol):
            return False
    if k == vis.size:
        return False  # the whole layer given: its next layer's system is the dead end itself
    j = vis[k]
    for attempt in range(5):
        frac = (0.5, 0.25, 0.75, 0.05, 0.95)[attempt]
        if _k2_completion(ch[LO, j] + frac * (ch[HI, j] - ch[LO, j]), frac, k, vis, sub, src, ch, tol, work, nxt):
            return True
    return False


@numba.njit(cache=True)
def last_witnessed(lat, win, start, direction, z, out):
    """The longest prefix of layer ``z`` shown to have a completion over rows ``z .. z+2``, by bisection.

    The beads of layer ``z`` take their ``p`` from ``out`` in the visiting order;
    a prefix of ``k`` of them is *witnessed* when a completion of the rest of the
    layer leaves layer ``z + 1`` a feasible one-layer system (:func:`_k2_completion`,
    exact up to the propagation's tolerance).  Used by the exact sampler's repair to
    guess the first draw without a two-layer completion: the guess is then proved or
    not by a window LP and its certificate, so a weak witness costs time, never
    exactness.  Needs the regular lattice and ``z + 2 < depth``.

    Parameters
    ----------
    lat, win, start, direction, out
        As :func:`window_kernel` (``out`` holds the layers above ``z`` and layer
        ``z``'s ``p``).
    z : int
        The layer.

    Returns
    -------
    int
        ``k`` in ``0 .. n - 1`` (``n`` the layer's beads): the first ``k`` beads are
        witnessed (bisection between the empty prefix, assumed witnessed, and the
        whole layer, which is not); ``-1`` when the layer's own one-layer system is
        infeasible.
    """
    mask, ul, ur, cyclic = lat.mask, lat.ul, lat.ur, lat.cyclic
    W = mask.shape[1]
    base, ch, work, nxt = new_chain(W), new_chain(W), new_chain(W), new_chain(W)
    order = np.empty(W, dtype=np.int64)
    src = (work[V1:V1 + 1], work[V2:V2 + 1], work[S1:S1 + 1], work[S2:S2 + 1])
    ok, tol = _witness_base(lat, win, z, out, base)
    if not ok:
        return -1
    vis = order[:layer_order(mask, z, start, direction, order)]
    prow = out[4][z]
    sub = Band(mask[z:z + 3], ul[z:z + 3], ur[z:z + 3], cyclic, lat.lid, lat.w, lat.coef, lat.slopes)
    good, bad = 0, vis.size
    while bad - good > 1:
        m = (good + bad) // 2
        if _prefix_witness(m, vis, prow, sub, src, base, tol, ch, work, nxt):
            good = m
        else:
            bad = m
    return good


@numba.njit(cache=True)
def _witness_base(lat, win, z, out, base):
    """Layer ``z``'s one-layer chain, settled, into ``base``: ``(feasible, tol)``."""
    scale = layer_boxes(lat, z, out[0], out[1], out[2], out[3], base)
    tol = win.rtol * scale
    dead, closed = _layer_system(lat, z, base, tol)
    if dead or (closed and cycle_dead(base, tol)):
        return False, tol
    relax(base, 2 if lat.cyclic else 1)
    return not crossed(lat.mask, z, base, tol), tol


@numba.njit(cache=True)
def prefix_witnessed(lat, win, vis, z, out, k):
    """Whether the first ``k`` beads of layer ``z`` in the order ``vis`` are shown to have a completion over rows ``z .. z+2``.

    One prefix of :func:`last_witnessed` (:func:`_prefix_witness`, by construction,
    exact up to the propagation's tolerance): True is a witness, False proves
    nothing.  Needs the regular lattice and ``z + 2 < depth``.

    Parameters
    ----------
    lat, win, out
        As :func:`last_witnessed`.
    vis : numpy.ndarray of int64
        The beads of layer ``z`` in visiting order.
    z, k : int
        The layer and the prefix length (``0 <= k <= vis.size``).

    Returns
    -------
    bool
    """
    mask, ul, ur, cyclic = lat.mask, lat.ul, lat.ur, lat.cyclic
    W = mask.shape[1]
    base, ch, work, nxt = new_chain(W), new_chain(W), new_chain(W), new_chain(W)
    src = (work[V1:V1 + 1], work[V2:V2 + 1], work[S1:S1 + 1], work[S2:S2 + 1])
    ok, tol = _witness_base(lat, win, z, out, base)
    if not ok:
        return False
    sub = Band(mask[z:z + 3], ul[z:z + 3], ur[z:z + 3], cyclic, lat.lid, lat.w, lat.coef, lat.slopes)
    return _prefix_witness(k, vis, out[4][z], sub, src, base, tol, ch, work, nxt)


# ---------------------------------------------------------------------------
# The exact fallback's window repair of the layer above a dead end, compiled
# ---------------------------------------------------------------------------
#: Outcomes of :func:`repair_kernel`: a draw refuted and the rest of its interval; the
#: whole interval refuted; no repair (the membership tests decide); a window the
#: compiled LP left undecided (the Python repair, with HiGHS, decides).
REPAIR_CUT, REPAIR_ALL, REPAIR_NONE, REPAIR_UNDECIDED = 0, 1, 2, 3


@numba.njit(cache=True, inline="always")
def _recheck(chk, kk, old, new, rel_tol):
    """``(ok, margin)`` of a verified check redone with fixed bead ``kk`` of its block at ``new``.

    The arithmetic of :func:`granlp.lp.backends.highs.recheck_certificate`: the
    bead's terms of ``R(y)`` and of the scale replaced (the margin is affine in its
    forces), the same sign of the multipliers.
    """
    ok, lower, upper, margin, rel, scale, r = chk
    du = 0.0
    ds = 0.0
    for f in range(4):
        R = r[4 * kk + f]
        du += R * new[f] - R * old[f]
        ds += abs(R * new[f]) - abs(R * old[f])
    up = upper + du
    sc = scale + ds
    mg = lower - up
    if sc > 0:
        rl = mg / sc
    else:
        rl = math.inf if mg > 0 else -math.inf
    return (math.isfinite(mg) and mg > 0 and rl > rel_tol), mg


@numba.njit(cache=True)
def segment_cut(lat, tab, chk, z, i, out, rel_tol):
    """:meth:`granlp.samplers.exact.ExactSampler._refuted_segment` for a compiled certificate.

    The certificate ``chk`` (of :func:`granlp._kernels.exact_window.window_test`)
    refutes the drawn value ``x`` of bead ``(z, i)``; it is checked again at the
    ends of the bead's proposal interval and at cuts between the margin's zero and
    ``x``, exactly as the Python method does.  The bead's forces at a value ``v`` are
    the builder's (:func:`~granlp._kernels.incoming`, :func:`~granlp._kernels.bead_base`,
    :func:`~granlp._kernels.bead_shift`, :func:`granlp.equations.vertex_split`).

    Returns ``(status, lo, hi)``: :data:`REPAIR_CUT` with the interval left,
    :data:`REPAIR_ALL`, or :data:`REPAIR_NONE` (no cut).
    """
    q1, q2, s1, s2, p, plo, phi = out
    lo = plo[z, i]
    hi = phi[z, i]
    x = p[z, i]
    if not lo < hi:
        return REPAIR_NONE, lo, hi
    Q1, Q2, S1, S2 = _K.incoming(lat.ul, lat.ur, lat.lid, q1, q2, s1, s2, z, i)
    Sigma = S1 + S2
    v1, v2 = _K.bead_base(lat.coef, z, i, Q1, Q2, S1, S2, lat.w)
    kk = tab.bead_index[z, i] - (tab.first[z - 1] if z > 0 else tab.first[z])
    old = np.array([q1[z, i], q2[z, i], s1[z, i], s2[z, i]])
    new = np.zeros(4)
    res = np.zeros(2)
    margins = np.zeros(2)
    for j in range(2):
        v = lo if j == 0 else hi
        u1, u2 = _K.bead_shift(lat.coef, z, i, v1, v2, v)
        x1, x2 = vertex_split(Sigma, v)
        new[0], new[1], new[2], new[3] = u1, u2, x1, x2
        ok, mg = _recheck(chk, kk, old, new, rel_tol)
        res[j] = 1.0 if ok else 0.0
        margins[j] = mg
    lo_ok, hi_ok = res[0] > 0, res[1] > 0
    if lo_ok and hi_ok:
        return REPAIR_ALL, lo, hi
    if hi_ok or (not lo_ok and margins[1] > margins[0]):
        e, other, m_e, m_o, e_ok = hi, lo, margins[1], margins[0], hi_ok
    else:
        e, other, m_e, m_o, e_ok = lo, hi, margins[0], margins[1], lo_ok
    if not e_ok or not (min(other, e) < x < max(other, e)):
        return REPAIR_NONE, lo, hi
    g = (m_e - m_o) / (e - other)
    v0 = e - m_e / g if g != 0 else other
    if not (min(other, x) <= v0 <= max(other, x)):
        v0 = other
    for f in (1e-6, 1e-3, 0.03, 0.3, 1.0):
        if f == 1.0:
            return (REPAIR_CUT, lo, x) if e == hi else (REPAIR_CUT, x, hi)  # the certificate itself refutes x
        v = v0 + f * (x - v0)
        u1, u2 = _K.bead_shift(lat.coef, z, i, v1, v2, v)
        x1, x2 = vertex_split(Sigma, v)
        new[0], new[1], new[2], new[3] = u1, u2, x1, x2
        ok, mg = _recheck(chk, kk, old, new, rel_tol)
        if ok:
            return (REPAIR_CUT, lo, v) if e == hi else (REPAIR_CUT, v, hi)
    return REPAIR_NONE, lo, hi


@numba.njit(cache=True)
def repair_kernel(lat, win, tab, start, direction, z, k_lo, out, lp):
    """The window repair of layer ``z`` (a dead end at ``z + depth - 1``) in one compiled call.

    The steps of :meth:`granlp.samplers.exact.ExactSampler._repair` for one band
    on the regular lattice: in the first band (``depth = 2``) the compiled witness
    guesses the longest prefix of layer ``z`` with a two-layer completion
    (:func:`last_witnessed`); the prefixes of the layer from ``k_lo`` on are
    bisected on the window of rows ``z .. z + depth``
    (:func:`granlp._kernels.exact_window.window_test`: a refutation counts only with
    its certificate verified), and the certificate of the first refuted prefix
    cuts the refuted draw's interval (:func:`segment_cut`).  Any window the compiled
    LP leaves undecided stops it (:data:`REPAIR_UNDECIDED`): the Python repair then
    does the same with HiGHS behind each test.

    Parameters
    ----------
    lat, win, start, direction, out
        As :func:`window_kernel` (``out`` the seven arrays; ``plo, phi`` hold each
        draw's proposal interval).
    tab : granlp._kernels.exact_window.Tables
    z : int
        The layer (``z + 1`` the dead end, ``z + 1 < depth``).
    k_lo : int
        Visiting positions before ``k_lo`` are proven (never refuted).
    lp : (float, int, float, int, float)
        The LP's tolerance and pivot cap, the check's relative margin, the
        window's layers of rows below ``z`` (2: the band just above the dead end; 3,
        4: the bands one and two layers higher), and the half-width of the local relaxation
        tried instead of the whole window (0: the whole window; wide pilings).  A
        relaxation with a point is decided by a witness of the prefix
        (:func:`prefix_witnessed`, band 2) or left undecided.

    Returns
    -------
    status : int
        :data:`REPAIR_CUT`, :data:`REPAIR_ALL`, :data:`REPAIR_NONE` or :data:`REPAIR_UNDECIDED`.
    kb : int
        Visiting position of the refuted draw in layer ``z``.
    lo, hi : float
        Its new proposal interval (:data:`REPAIR_CUT`).
    tests : int
        Window tests made.
    """
    mask = lat.mask
    W = mask.shape[1]
    tol, max_iter, rel_tol, depth, half = lp
    order = np.empty(W, dtype=np.int64)
    vis = order[:layer_order(mask, z, start, direction, order)]
    end = vis.size
    q1, q2, s1, s2, p, plo, phi = out
    out5 = (q1, q2, s1, s2, p)
    tests = 0
    lo = k_lo
    hi = end
    loaded = -1
    chk = (False, 0.0, 0.0, 0.0, 0.0, 0.0, np.zeros(0))
    k = last_witnessed(lat, win, start, direction, z, out) if (depth == 2 and z + 2 < mask.shape[0]) else -1
    # (the same control flow as the Python repair: a guess, then bisection; on a wide
    # piling the guess or the known prefix, then in the first band galloping up by the
    # relaxation's half-width, so that a refuted probe lies within it of the refuted
    # draw, each feasible probe shown by the witness)
    probe = -1
    wide = half > 0
    if wide:
        lo = max(lo, k)
        probe = lo + 1
    elif k >= 0 and k + 1 > lo:
        lo = k
        probe = lo + 1
    for step in range(2 * W + 4):
        if probe < 0:
            if wide and depth == 2 and loaded < 0 and hi == end and hi - lo > 1:
                probe = min(lo + max(int(half), 1), hi)
            elif hi - lo > 1:
                probe = (lo + hi) // 2
            elif loaded != hi:
                probe = hi
            else:
                break
        if wide:
            st, c = _local_test(lat, win, tab, z, depth, out, vis, probe, lp)
        else:
            st, c, _ = window_test(lat, tab, z, depth, out5, vis, probe, tol, max_iter, rel_tol, half)
        tests += 1
        if st == 2:  # UNDECIDED
            return REPAIR_UNDECIDED, 0, 0.0, 0.0, tests
        if st == 1:  # refuted, verified
            hi = probe
            loaded = probe
            chk = c
        elif probe == hi:  # the whole band's prefix has a point: the culprit is elsewhere
            return REPAIR_NONE, 0, 0.0, 0.0, tests
        else:
            lo = probe
            loaded = -1
        probe = -1
    kb = hi - 1
    status, a, b = segment_cut(lat, tab, chk, z, vis[kb], out, rel_tol)
    return status, kb, a, b, tests


@numba.njit(cache=True)
def _local_test(lat, win, tab, z, depth, out, vis, k, lp):
    """A repair window test on a wide piling: ``(status, check)`` with status 0 (a point), 1 (refuted, verified) or 2 (undecided).

    The local relaxation of half-width ``lp[4]`` (:func:`granlp._kernels.exact_window.window_test`);
    when it has a point, the constructive witness of the prefix (band 2,
    :func:`prefix_witnessed`), then the relaxation of twice the half-width; a
    point of a relaxation alone decides nothing (undecided: HiGHS).
    """
    tol, max_iter, rel_tol, _, half = lp
    out5 = (out[0], out[1], out[2], out[3], out[4])
    st, c, _ = window_test(lat, tab, z, depth, out5, vis, k, tol, max_iter, rel_tol, half)
    if st == 3 and depth == 2 and z + 2 < lat.mask.shape[0] and prefix_witnessed(lat, win, vis, z, out, k):
        return 0, c
    if st == 3:
        st, c, _ = window_test(lat, tab, z, depth, out5, vis, k, tol, max_iter, rel_tol, 2.0 * half)
    if st == 3:
        st, c, _ = window_test(lat, tab, z, depth, out5, vis, k, tol, max_iter, rel_tol, 0.0)
    return (2 if st == 3 else st), c


#: Why :func:`repair_loop` returned: the network is drawn; a dead end its compiled
#: repair did not settle (the Python repair and the membership tests take it); the
#: rejection budget is exhausted.
LOOP_DONE, LOOP_DEAD_END, LOOP_BUDGET = 0, 1, 2
#: Fields of :func:`repair_loop`'s counters.
LOOP_FIELDS = ("dead_ends", "repairs", "rejections", "discarded_layers", "repair_fast", "repair_witnesses")


@numba.njit(cache=True)
def _bands_up(lat, win, tab, start, direction, z, proven, out, lp, layers):
    """The compiled repair of the bands above ``z - 2`` at a dead end of layer ``z``, one layer at a time.

    Called when the band just above the dead end refuted the first draw of its
    layer whatever its value: the band of layer ``z - 2`` (rows ``z - 2 .. z + 1``),
    then, while each refutes the first draw of its layer whatever its value, the
    next one up, ``layers`` bands in all counting the first.

    Returns
    -------
    (status, zt, first, kb, lo, hi, tests)
        The last band's :func:`repair_kernel` outcome, its layer and first bead,
        and the window tests of these bands.
    """
    tol, max_iter, rel_tol, half = lp
    zt = z - 1
    first = tab.first[zt]
    tests = 0
    while True:
        first2 = tab.first[zt - 1]
        st, kb, lo, hi, t = REPAIR_NONE, 0, 0.0, 0.0, 0
        if first > max(first2, proven):
            st, kb, lo, hi, t = repair_kernel(lat, win, tab, start, direction, zt - 1, max(first2, proven) - first2,
                                              out, (tol, max_iter, rel_tol, np.int64(z + 2 - zt), half))
        tests += t
        zt, first = zt - 1, first2
        if st == REPAIR_CUT or not (st == REPAIR_ALL and kb == 0 and first > proven and zt > 0 and z - zt < layers):
            return st, zt, first, kb, lo, hi, tests


@numba.njit(cache=True)
def repair_loop(lat, win, tab, start, direction, rng, state, out, effort, counts, records, limits):
    """The exact fallback's drawing loop while every dead end is repaired by :func:`repair_kernel`.

    The loop of :meth:`granlp.samplers.exact.ExactSampler._build_exact` restricted to
    its first kind of step: draw with the one-layer window (:func:`window_kernel`,
    the same calls, so the same random stream) until a dead end, repair it by the
    compiled repair of the layer above (a draw refuted by a verified certificate,
    its proposal interval cut, :func:`segment_cut`), redraw from there.  It returns to the caller at the
    first dead end that this does not settle (any other outcome of the repair, the
    top layer, or ``max_repairs`` repairs at one layer), which then does what the
    Python loop does; nothing is decided differently.

    Parameters
    ----------
    lat, win, start, direction, rng, out, effort
        As :func:`window_kernel`.
    tab : granlp._kernels.exact_window.Tables
    state : numpy.ndarray of float, shape (12,)
        ``(z, k, lo, hi, proven)``: where drawing resumes (layer, visiting position,
        the override of that draw's interval) and the proven prefix; updated; then,
        for the dead end returned, the outcome of its compiled repair
        ``(status, kb, lo, hi, tests)`` of :func:`repair_kernel` (status -1: none
        tried); last, on a wide piling (``half > 0``), the dead-end layer and the
        draw of the last repair of the band just above it (-1: none): while the next
        dead end is at the same layer the draws before that one are unchanged, so
        its prefix has a point of the same window and the next repair starts there.
    counts : numpy.ndarray of int64, shape (len(LOOP_FIELDS),)
        Accumulates :data:`LOOP_FIELDS`.
    records : (numpy.ndarray of float, shape (n, 6), numpy.ndarray of int64, shape (depth + 2,))
        The repairs made, ``(b, zb, i, x, lo, hi)`` from row ``cnt[0]`` on (the
        count ``cnt = records[1][depth:]`` is updated), and the repairs per
        dead-end layer (``records[1][:depth]``).
    limits : (int, int, float, int, float, float, int)
        ``max_repairs``, the rejection budget, the LP's tolerance and pivot cap, the
        check's relative margin, the half-width of the local relaxation
        (:func:`repair_kernel`), and the bands searched at most (``repair_layers``
        of the sampler: the band just above the dead end, then, while a band's
        first draw is refuted whatever its value, the band one layer higher).

    Returns
    -------
    int
        :data:`LOOP_DONE`, :data:`LOOP_DEAD_END` (``state[0]`` the dead-end layer) or
        :data:`LOOP_BUDGET`.
    """
    D, W = lat.mask.shape
    rec, per = records
    max_repairs, budget, tol, max_iter, rel_tol, half, layers = limits
    z = int(state[0])
    rk = int(state[1])
    ovr_lo = state[2]
    ovr_hi = state[3]
    proven = int(state[4])
    order = np.empty(W, dtype=np.int64)
    while True:
        z, status = window_kernel(lat, win, start, direction, rng, z, D, np.bool_(False), (rk, ovr_lo, ovr_hi), out,
                                  effort)
        state[0] = z
        if status != DEAD_END:
            return LOOP_DONE
        state[5] = -1.0  # (no repair tried at the dead end returned)
        if z == 0 or per[z] >= max_repairs:
            return LOOP_DEAD_END
        zt = z - 1
        first = tab.first[zt]  # (the beads of the layers above zt: beads are numbered layer by layer)
        n = layer_order(lat.mask, zt, start, direction, order)
        lo = max(first, proven)
        if half > 0 and int(state[10]) == z:
            lo = max(lo, int(state[11]))  # (the prefix before the last repaired draw of this band)
        if first + n <= lo:
            return LOOP_DEAD_END
        st, kb, c_lo, c_hi, tests = repair_kernel(lat, win, tab, start, direction, zt, lo - first, out,
                                                  (tol, max_iter, rel_tol, np.int64(2), half))
        if st == REPAIR_ALL and kb == 0 and first > proven and zt > 0 and layers > 1:
            # the first draw of the layer refuted whatever its value: the bands higher up
            st, zt, first, kb, c_lo, c_hi, up_tests = _bands_up(lat, win, tab, start, direction, z, proven, out,
                                                                (tol, max_iter, rel_tol, half), layers)
            if st != REPAIR_CUT:
                return LOOP_DEAD_END  # (the caller's repair does every band again, and counts it)
            counts[4] += tests + up_tests
            counts[5] += 1 if z + 1 < D else 0
            tests = 0
            n = layer_order(lat.mask, zt, start, direction, order)
        elif st != REPAIR_CUT:
            # the caller's repair takes it from this outcome
            state[5], state[6], state[7], state[8], state[9] = st, kb, c_lo, c_hi, tests
            return LOOP_DEAD_END
        counts[0] += 1
        if zt == z - 1:
            counts[4] += tests
            counts[5] += 1 if z + 1 < D else 0
            state[10], state[11] = z, first + kb
        else:
            state[10] = -1.0
        per[z] += 1
        counts[1] += 1
        counts[2] += 1
        counts[3] += z - zt
        j = per[D]
        if j < rec.shape[0]:
            i = order[kb]
            rec[j, 0] = first + kb
            rec[j, 1] = zt
            rec[j, 2] = i
            rec[j, 3] = out[4][zt, i]
            rec[j, 4] = c_lo
            rec[j, 5] = c_hi
        per[D] = j + 1
        if counts[2] > budget:
            return LOOP_BUDGET
        z, rk, ovr_lo, ovr_hi = zt, kb, c_lo, c_hi
        state[1] = rk
        state[2] = ovr_lo
        state[3] = ovr_hi
