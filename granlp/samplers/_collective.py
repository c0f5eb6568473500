"""Collective moves of the uniform sampler: exact Gibbs steps along directions that move many beads at once.

Measured, not the default (docs/uniform.md, "Collective moves").  The network is affine
in the sheared coordinates ``u`` (:func:`granlp.samplers._hitrun.forward_sheared`), so
along a direction ``du`` every contact law is ``g0 + t g1`` with ``g1`` the law's
response to ``du`` (the same recursion with ``w = 0`` and no lid).  The chord of the
line through the current point is the intersection of all these half-lines, and a
point drawn uniformly on it (:func:`granlp.samplers._hitrun.chord_point`) is an exact
Gibbs step on the line: the uniform law on the polytope is invariant for any
direction drawn independently of the state.

The directions (:func:`draw_direction`) are long-wavelength modes of ``u`` over a
block of ``L`` consecutive rows starting at row ``r``:
``du[z, i] = h(z - r) cos(2 pi m i / width + phi)``, with ``L = 2^l`` (``l`` uniform
in ``0 .. max_log2_rows``, ``L`` at most the depth), ``r`` uniform among the rows
where the block fits, ``m`` uniform in ``0 .. max_mode`` and ``phi`` uniform in
``[0, 2 pi)``; ``h = 1`` (a block of rows moved together, ``profile = 0``) or
``h(k) = sin(pi (k + 1/2) / L)`` (a smooth profile in depth, ``profile = 1``).
``du`` is scaled to unit root-mean-square over the block's beads, so that ``t`` is
the root-mean-square displacement of their ``u``.  ``L = 1, m = 0`` moves a whole row
together.

:func:`collective_chain` is :func:`granlp.samplers._hitrun.table_chain` with
``n_moves`` collective moves after every sweep of coordinate moves (a fixed
proportion, a systematic composition of invariant kernels: the uniform law stays
invariant); the network is recomputed exactly from ``u`` below every collective move.
"""

import math
import time

import numba
import numpy as np

from ..errors import InvalidParameterError
from . import _hitrun as H
from .uniform import UniformSampler, _account

__all__ = ["draw_direction", "line_response", "line_chord", "collective_step", "collective_moves", "collective_chain", "N_STAT",
           "CollectiveSampler"]

#: Columns of the per-move record of :func:`collective_chain`: first row ``r``, rows
#: ``L``, mode ``m``, chord length ``tmax - tmin``, the row of the law that ends the
#: chord on the side of ``tmax`` and of ``tmin`` (``-1``: none) relative to ``r``, and
#: those laws' values divided by the bead's charge ``q1 + q2``.
N_STAT = 8


@numba.njit(cache=True)
def draw_direction(spec, rng, du):
    """Draw a direction (module docstring) into ``du`` (zero on entry); returns ``(r, L, m)``.

    ``spec = (max_log2_rows, max_mode, profile)``.  Only rows ``r .. r + L - 1`` of
    ``du`` are written.
    """
    max_l, max_m, profile = spec
    D, W = du.shape
    lv = int(rng.random() * (max_l + 1))
    L = 1
    for _ in range(min(lv, max_l)):
        L *= 2
    if L > D:
        L = D
    r = int(rng.random() * (D - L + 1))
    if r > D - L:
        r = D - L
    m = int(rng.random() * (max_m + 1))
    if m > max_m:
        m = max_m
    phi = 2.0 * math.pi * rng.random()
    ss = 0.0
    for k in range(L):
        h = 1.0 if profile == 0 else math.sin(math.pi * (k + 0.5) / L)
        for i in range(W):
            x = h * math.cos(2.0 * math.pi * m * i / W + phi)
            du[r + k, i] = x
            ss += x * x
    s = 1.0 / math.sqrt(ss / (L * W))
    for k in range(L):
        for i in range(W):
            du[r + k, i] *= s
    return r, L, m


@numba.njit(cache=True)
def line_response(grid, coef, shear, du, z_from, d):
    """The response ``d = (dp, dq1, dq2, ds1, ds2)`` of the network to ``du`` (zero above row ``z_from``).

    ``grid = (mask, ul, ur, cyclic, lid, w)``; the response is the sheared layer
    recursion with ``w = 0`` and no lid, rows ``z_from`` and below (rows above are set to 0).
    """
    mask, ul, ur = grid[0], grid[1], grid[2]
    D, W = mask.shape
    for a in d:
        for z in range(z_from):
            for i in range(W):
                a[z, i] = 0.0
    H.forward_sheared(mask, ul, ur, np.zeros(W), 0.0, coef, shear, du, z_from, d)


@numba.njit(cache=True)
def line_chord(coef, f, d, z_from):
    """The exact chord of the line ``f + t d`` through the state ``f = (p, q1, q2, s1, s2)``.

    Every contact law of every bead of rows ``z_from`` and below (``coef``: the
    compact 60 degree slopes) bounds ``t``; ``d`` is :func:`line_response`.

    Returns
    -------
    tmin, tmax : float
    zlo, zhi : int
        Rows of the laws that end the chord at ``tmin`` and at ``tmax`` (-1: none).
    glo, ghi : float
        Those laws' values divided by their bead's charge ``q1 + q2``.
    """
    _, q1, q2, s1, s2 = f
    _, d1, d2, e1, e2 = d
    D, W = q1.shape
    a1, b1, a2, b2 = coef[0], coef[1], coef[2], coef[3]
    tmin, tmax = -math.inf, math.inf
    zlo, zhi, glo, ghi = -1, -1, math.nan, math.nan
    for z in range(z_from, D):
        for i in range(W):
            x1, x2, y1, y2 = q1[z, i], q2[z, i], s1[z, i], s2[z, i]
            r1, r2, v1, v2 = d1[z, i], d2[z, i], e1[z, i], e2[z, i]
            g0s = (y1 - a1 * x1, b1 * x1 - y1, y2 - a2 * x2, b2 * x2 - y2, x1, x2)
            g1s = (v1 - a1 * r1, b1 * r1 - v1, v2 - a2 * r2, b2 * r2 - v2, r1, r2)
            for k in range(H.N_LAW):
                g0 = g0s[k]
                g1 = g1s[k]
                m = tmax if tmax > -tmin else -tmin
                if g0 < abs(g1) * m:
                    lo, hi = H._bound(g0, g1, tmin, tmax)
                    if lo != tmin:
                        zlo, glo = z, g0 / (x1 + x2)
                    if hi != tmax:
                        zhi, ghi = z, g0 / (x1 + x2)
                    tmin, tmax = lo, hi
    return tmin, tmax, zlo, zhi, glo, ghi


@numba.njit(cache=True)
def collective_step(grid, coef, shear, spec, overrelax, rng, u, f, work, rec):
    """One collective move (module docstring) of the state ``u`` and its exact network ``f``; returns its first row.

    ``work = (du, d)``: ``du`` zero on entry and on exit, ``d`` five arrays for
    the response.  ``rec`` (length :data:`N_STAT`) receives the move's record.
    ``f`` is recomputed from ``u`` below the moved rows (exact on exit).  A move
    whose chord is empty or unbounded leaves the state unchanged.
    """
    mask, ul, ur, cyclic, lid, w = grid
    du, d = work
    r, L, m = draw_direction(spec, rng, du)
    line_response(grid, coef, shear, du, r, d)
    tmin, tmax, zlo, zhi, glo, ghi = line_chord(coef, f, d, r)
    ok = tmax > tmin and math.isfinite(tmax - tmin)
    rec[0], rec[1], rec[2] = r, L, m
    rec[3] = tmax - tmin if ok else 0.0
    rec[4] = zlo - r if zlo >= 0 else -1
    rec[5] = zhi - r if zhi >= 0 else -1
    rec[6], rec[7] = glo, ghi
    if ok:
        t = H.chord_point(tmin, tmax, overrelax, rng)
        for k in range(L):
            for i in range(du.shape[1]):
                u[r + k, i] += t * du[r + k, i]
        H.forward_sheared(mask, ul, ur, lid, w, coef, shear, u, r, f)
    for k in range(L):
        for i in range(du.shape[1]):
            du[r + k, i] = 0.0
    return r


@numba.njit(cache=True)
def collective_moves(grid, coef, move, spec, rng, u, f, counts, out_p):
    """Collective moves alone (:func:`collective_step`) from ``u`` and its exact network ``f`` (both in place).

    ``move = (shear, overrelax)``, ``counts = (n_burn, n_keep, thin)`` in moves;
    ``out_p[k]`` receives the ``p`` of the ``k``-th stored state.  Returns the moves
    with an empty chord.
    """
    shear, overrelax = move
    n_burn, n_keep, thin = counts
    D, W = u.shape
    work = (np.zeros((D, W)), (np.zeros((D, W)), np.zeros((D, W)), np.zeros((D, W)), np.zeros((D, W)),
                               np.zeros((D, W))))
    rec = np.zeros(N_STAT)
    stuck = 0
    kept = 0
    for k in range(n_burn + n_keep * thin):
        collective_step(grid, coef, shear, spec, overrelax, rng, u, f, work, rec)
        if rec[3] <= 0.0:
            stuck += 1
        if k >= n_burn and (k - n_burn + 1) % thin == 0:
            out_p[kept] = f[0]
            kept += 1
    return stuck


@numba.njit(cache=True)
def collective_chain(grid, coef, tables, blocks, move, coll, rng, u, counts, out_p, stats):
    """:func:`granlp.samplers._hitrun.table_chain` with collective moves after every sweep.

    ``coll = (n_moves, max_log2_rows, max_mode, profile)``: ``n_moves`` collective
    moves (:func:`collective_step`) after every sweep of coordinate moves
    (:func:`granlp.samplers._hitrun.table_sweep`).  ``stats`` (rows, :data:`N_STAT`)
    receives the records of the collective moves, move ``k`` in row ``k mod rows``.
    The rest as in ``table_chain``; returns ``(stuck moves, p at the end)``.
    """
    mask, ul, ur, cyclic, lid, w = grid
    shear, overrelax = move
    n_moves, max_l, max_m, profile = coll
    spec = (max_l, max_m, profile)
    n_burn, n_keep, thin = counts
    D, W = mask.shape
    d = (np.zeros((D, W)), np.zeros((D, W)), np.zeros((D, W)), np.zeros((D, W)), np.zeros((D, W)))
    du = np.zeros((D, W))
    f, work = H.table_start(grid, coef, shear, blocks, u)
    stuck = 0
    kept = 0
    nrec = 0
    ns = stats.shape[0]
    for sweep in range(n_burn + n_keep * thin):
        stuck += H.table_sweep(grid, coef, tables, blocks, move, rng, u, f, work)
        if n_moves > 0:
            zmin = D
            for _ in range(n_moves):
                r = collective_step(grid, coef, shear, spec, overrelax, rng, u, f, (du, d), stats[nrec % ns])
                if stats[nrec % ns, 3] <= 0.0:
                    stuck += 1
                nrec += 1
                zmin = min(zmin, r)
            H.law_slacks(coef, f, zmin, work[0], work[1], work[2])
            H.suffix_min(work[2], 0, work[3])  # from the top: every row's suffix reaches the moved rows
        if sweep >= n_burn and (sweep - n_burn + 1) % thin == 0:
            out_p[kept] = f[0]
            kept += 1
    return stuck, f[0].copy()


class CollectiveSampler(UniformSampler):
    """The uniform sampler's table engine with collective moves mixed into every sweep (a benchmark).

    Parameters
    ----------
    problem : Problem
        A regular cyclic slab (the table engine).
    collective : tuple of int
        ``(n_moves, max_log2_rows, max_mode, profile)``: collective moves after
        every sweep and their directions (module docstring).  ``n_moves = 0``
        gives the default sampler's chains bit for bit.
    **options
        Those of :class:`granlp.samplers.uniform.UniformSampler`.

    Attributes
    ----------
    move_stats : numpy.ndarray, shape (moves, N_STAT)
        The records of the collective moves of every :meth:`advance` so far (columns: :data:`N_STAT`).
    """

    def __init__(self, problem, collective=(0, 0, 0, 0), **options):
        super().__init__(problem, **options)
        if self.engine_used != "table":
            raise InvalidParameterError("collective moves need the table engine (coordinate moves on a regular "
                                        "cyclic slab); got engine " + repr(self.engine_used))
        n, lmax, mmax, prof = (int(x) for x in collective)
        if n < 0 or lmax < 0 or mmax < 0 or prof not in (0, 1):
            raise InvalidParameterError(f"collective must be (moves >= 0, max log2 rows >= 0, max mode >= 0, "
                                        f"profile 0 or 1), got {collective!r}")
        self.collective = (n, lmax, mmax, prof)
        self.move_stats = np.zeros((0, N_STAT))

    def _advance_table(self, state, n_burn, n_keep):
        if self.collective[0] == 0:
            return super()._advance_table(state, n_burn, n_keep)
        mask, ul, ur, cyclic, lid, w, _ = self._static
        super()._advance_table(state, 0, 0)  # builds the tables and the state's u
        tables, blocks = self._tables
        coef = H.bead_coefficients(self.problem, compact=True)
        N = max(self.problem.n_beads, 1)
        nb_sweeps, thin = -(-int(n_burn) // N), self.thin // N
        sweeps = nb_sweeps + int(n_keep) * thin
        out = np.zeros((int(n_keep),) + mask.shape)
        stats = np.zeros((max(1, min(sweeps * self.collective[0], 200000)), N_STAT))
        u = state["u"]
        t0, c0 = time.perf_counter(), time.process_time()
        stuck, p = collective_chain((mask, ul, ur, bool(cyclic), lid, w), coef, tables, blocks,
                                    (self.shear(), self.overrelax), self.collective, state["rng"], u,
                                    (nb_sweeps, int(n_keep), thin), out, stats)
        state["x"] = p
        self.move_stats = np.concatenate([self.move_stats, stats[:min(sweeps * self.collective[0], stats.shape[0])]])
        _account(state, sweeps * N, stuck, t0, c0)
        return out

