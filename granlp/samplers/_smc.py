"""Compiled kernels of the sequential Monte Carlo sampler over layers (:mod:`granlp.samplers.smc`).

A particle is a history of layers ``0 .. z`` whose next layer's one-layer system (the
exact sampler's window, :mod:`granlp.samplers._propagate`) is feasible.  Its state is
that system, one chain record ``ch`` (:func:`granlp._kernels.window.new_chain`) with
the tight bounds of every ``p`` of layer ``z + 1`` already relaxed.  Advancing it by
one layer draws each bead, in a visiting order drawn independently of the state,
uniformly in its exact conditional interval ``J_b`` of that system (the bead fixed,
its effect propagated), so the layer's density is ``prod_b 1 / |J_b|`` on the
layer's feasible set; then builds the next layer's system from the forces just
drawn.  The incremental importance weight of the flat measure is ``prod_b |J_b|``,
0 when the next layer's system is infeasible (a dead end).

Only the regular lattice (compact 60 degree record): there the one-layer intervals are
exact (shortest paths on a cycle of difference constraints).
"""

import math
from typing import NamedTuple

import numba
import numpy as np

from ..equations import vertex_split
from .._kernels.window import (
    EDGE, HI, LO, N_CHAIN, S1, S2, SG, V1, V2, crossed, cycle_dead, differences, layer_boxes, pin, position, relax,
    uniform,
)
from ._propagate import Band

__all__ = ["Pass", "first_system", "advance_layer", "replay_forces", "systematic", "smc_pass", "pimh"]


@numba.njit(cache=True, inline="always")
def _system(sub, zz, ch, tol):
    """Differences from layer ``zz + 1`` of ``sub``, the cycle check, relaxation; True when infeasible."""
    if crossed(sub.mask, zz, ch, tol):
        return True
    if zz + 1 < sub.mask.shape[0]:
        dead, closed = differences(sub, zz, ch, tol)
        if dead or (closed and cycle_dead(ch, tol)):
            return True
    else:
        for j in range(ch.shape[1]):
            ch[EDGE, j] = 0.0  # no constraints below the last layer
    relax(ch, 2 if sub.cyclic else 1)
    return crossed(sub.mask, zz, ch, tol)


@numba.njit(cache=True)
def first_system(lat, rtol):
    """The one-layer system of the top layer (what the lid gives), relaxed.

    Parameters
    ----------
    lat : Lattice
        Compact record of a regular lattice (:func:`granlp._kernels.lattice` with
        ``compact=True``).
    rtol : float
        Relative tolerance of the feasibility tests (times the layer's load scale).

    Returns
    -------
    (ch, dead) : (numpy.ndarray, bool)
        ``ch`` of shape (N_CHAIN, width); ``dead`` when the top layer has no network.
    """
    W = lat.mask.shape[1]
    ch = np.zeros((N_CHAIN, W))
    z1 = np.zeros((1, W))
    scale = layer_boxes(lat, 0, z1, z1, z1, z1, ch)
    sub = Band(lat.mask[0:2], lat.ul[0:2], lat.ur[0:2], lat.cyclic, lat.lid, lat.w, lat.coef, lat.slopes)
    return ch, _system(sub, 0, ch, rtol * scale)


@numba.njit(cache=True, _nrt=False)
def _advance_core(lat, z, rtol, states, nxt, p, logw, lpsi, order, drop, rng):
    """:func:`advance_layer` without allocation."""
    mask, ul, ur, cyclic = lat.mask, lat.ul, lat.ur, lat.cyclic
    D, W = mask.shape
    last = z + 1 >= D
    sub = Band(mask[z:z + 3], ul[z:z + 3], ur[z:z + 3], cyclic, lat.lid, lat.w, lat.coef, lat.slopes)
    for n in range(states.shape[0]):
        ch = states[n]
        lw = 0.0
        for kk in range(W):
            i = position(order[0, n], order[1, n], kk, W)
            lo = ch[LO, i]
            hi = ch[HI, i]
            if not hi > lo:
                lw = -math.inf
                break
            if kk != drop:
                lw += math.log(hi - lo)
            pv = uniform(lo, hi, rng)
            p[n, i] = pv
            ch[LO, i] = pv
            ch[HI, i] = pv
            pin(ch, i)
        lpsi[n] = 0.0
        if lw == -math.inf or last:
            logw[n] = lw
            continue
        # the forces of layer z, read by layer z + 1 (regular lattice: q1, q2 do not depend on p)
        for i in range(W):
            x1, x2 = vertex_split(ch[SG, i], p[n, i])
            ch[S1, i] = x1
            ch[S2, i] = x2
        out = nxt[n]
        scale = layer_boxes(sub, 1, ch[V1:V1 + 1], ch[V2:V2 + 1], ch[S1:S1 + 1], ch[S2:S2 + 1], out)
        if _system(sub, 1, out, rtol * scale):
            lw = -math.inf
        else:
            s = 0.0
            for i in range(W):
                s += math.log(max(out[HI, i] - out[LO, i], 1e-300))
            lpsi[n] = s
        logw[n] = lw


@numba.njit(cache=True)
def advance_layer(lat, z, rtol, states, nxt, p, logw, lpsi, order, drop, rng):
    """Advance every particle by layer ``z``: draw it, weigh it, build layer ``z + 1``'s system.

    Parameters
    ----------
    lat : Lattice
        Compact record of a regular lattice.
    z : int
        The layer drawn.
    rtol : float
        Relative tolerance of the feasibility tests.
    states : numpy.ndarray, shape (n_particles, N_CHAIN, width)
        Each particle's relaxed one-layer system of layer ``z`` (overwritten: pinned).
    nxt : numpy.ndarray, shape (n_particles, N_CHAIN, width)
        Receives each particle's relaxed system of layer ``z + 1`` (not written in the
        last layer or for a particle whose weight is 0).
    p : numpy.ndarray, shape (n_particles, width)
        Receives the drawn ``p`` of layer ``z`` (units of the bead weight).
    logw : numpy.ndarray, shape (n_particles,)
        Receives the log incremental weights ``sum_b log |J_b|`` (``-inf`` at a dead end).
    lpsi : numpy.ndarray, shape (n_particles,)
        Receives ``sum_b log (hi_b - lo_b)`` over the relaxed intervals of layer
        ``z + 1`` (0 in the last layer and at dead ends): the optional twist.
    order : numpy.ndarray of int64, shape (2, n_particles)
        First column and direction (+1 or -1) of each particle's visiting order.
    drop : int
        Visiting position whose ``|J_b|`` is left out of the weight (a deliberately
        wrong weight, for the tests); -1 for the right weight.
    rng : numpy.random.Generator
    """
    _advance_core(lat, z, rtol, states, nxt, p, logw, lpsi, order, drop, rng)


@numba.njit(cache=True)
def replay_forces(lat, p, q1, q2, s1, s2):
    """The forces of a network from its ``p`` (the layer recursion, eq. 5), into ``q1, q2, s1, s2``.

    Parameters
    ----------
    lat : Lattice
        Compact record of a regular lattice.
    p : numpy.ndarray, shape (depth, width)
    q1, q2, s1, s2 : numpy.ndarray, shape (depth, width)
        Receive the forces (units of the bead weight).
    """
    D, W = lat.mask.shape
    ch = np.zeros((N_CHAIN, W))
    for z in range(D):
        layer_boxes(lat, z, q1, q2, s1, s2, ch)
        for i in range(W):
            x1, x2 = vertex_split(ch[SG, i], p[z, i])
            q1[z, i] = ch[V1, i]
            q2[z, i] = ch[V2, i]
            s1[z, i] = x1
            s2[z, i] = x2


class Pass(NamedTuple):
    """One pass of the particle filter over every layer (:func:`smc_pass`).

    Attributes
    ----------
    log_z : float
        ``log Z-hat``, the log of the unbiased estimate of the polytope's volume in
        ``p`` (units of the bead weight to the power of the number of beads);
        ``-inf`` when every particle died.
    p : numpy.ndarray or None, shape (depth, width)
        One particle drawn by its final weight, its whole ancestry (``None`` when not
        stored or when every particle died).
    resamplings : int
        Layers after which the particles were resampled.
    dead : float
        Fraction of particle-layers that met a dead end.
    log_w_sd : float
        Mean over layers of the standard deviation of the living particles' log
        incremental weights.
    """

    log_z: float
    p: object
    resamplings: int
    dead: float
    log_w_sd: float


def systematic(w, rng):
    """Systematic resampling: ``len(w)`` ancestor indices drawn with probabilities ``w / sum(w)``.

    Parameters
    ----------
    w : numpy.ndarray, shape (n,)
        Non-negative weights, not all 0.
    rng : numpy.random.Generator

    Returns
    -------
    numpy.ndarray of int64, shape (n,)
    """
    n = w.size
    c = np.cumsum(w)
    u = (rng.random() + np.arange(n)) * (c[-1] / n)
    return np.minimum(np.searchsorted(c, u, side="right"), n - 1).astype(np.int64)


def _logsumexp(x):
    m = x.max()
    if m == -math.inf:
        return -math.inf
    return m + math.log(np.exp(x - m).sum())


def smc_pass(lat, n, rng, twist=0.0, ess_frac=1.0, store=True, drop=-1, rtol=1e-12):
    """One particle filter over the layers of a regular piling (module docstring).

    The intermediate targets are uniform on the histories of layers ``0 .. z`` whose
    next layer's one-layer system is feasible, optionally twisted by
    ``exp(twist * sum_b log |I_b|)`` over the relaxed intervals ``I_b`` of that next
    layer (the twist cancels in the last layer, so ``Z-hat`` stays unbiased for the
    volume and the final target stays the flat measure).

    Parameters
    ----------
    lat : Lattice
        Compact record of a regular lattice.
    n : int
        Number of particles.
    rng : numpy.random.Generator
    twist : float
        Exponent of the twist (0: none).
    ess_frac : float
        Resample when the weights' ESS falls below ``ess_frac * n`` (1: after every layer).
    store : bool
        Keep every layer of every particle (``depth x n x width`` floats) and return one
        particle's whole history.
    drop : int
        See :func:`advance_layer` (-1: the right weights).
    rtol : float

    Returns
    -------
    Pass
    """
    if lat.coef.ndim != 1:
        raise ValueError("sequential Monte Carlo over layers needs the compact record of a regular 60 degree "
                         "piling (granlp._kernels.lattice(problem, compact=True)); got a per-contact record")
    D, W = lat.mask.shape
    ch0, dead0 = first_system(lat, rtol)
    if dead0:
        return Pass(-math.inf, None, 0, 1.0, math.nan)
    states = np.repeat(ch0[None], n, axis=0)
    nxt = np.empty_like(states)
    P = np.empty((D if store else 1, n, W))
    anc_all = np.empty((D, n), dtype=np.int64)
    lw, lpsi = np.empty(n), np.empty(n)
    psi_old = np.full(n, twist * np.log(np.maximum(ch0[HI] - ch0[LO], 1e-300)).sum())
    logW = np.full(n, -math.log(n))  # normalised log weights
    log_z, nres, ndead, sds = 0.0, 0, 0, []
    order = np.empty((2, n), dtype=np.int64)
    for z in range(D):
        order[0] = rng.integers(W, size=n)
        order[1] = 2 * rng.integers(2, size=n) - 1
        advance_layer(lat, z, rtol, states, nxt, P[z if store else 0], lw, lpsi, order, drop, rng)
        alive = np.isfinite(lw) & np.isfinite(logW)
        ndead += int((~np.isfinite(lw)).sum())
        inc = np.where(alive, lw + twist * (lpsi - psi_old), -math.inf)
        if alive.sum() > 1:
            sds.append(float(inc[alive].std()))
        tot = logW + inc
        s = _logsumexp(tot)
        if s == -math.inf:
            return Pass(-math.inf, None, nres, ndead / (n * (z + 1)), math.nan)
        log_z += s
        logW = tot - s
        anc = np.arange(n)
        if z + 1 < D:
            w = np.exp(logW)
            if 1.0 / (w * w).sum() < ess_frac * n - 1e-9:
                anc = systematic(w, rng)
                logW = np.full(n, -math.log(n))
                nres += 1
            states = nxt[anc]
            psi_old = lpsi[anc]
        anc_all[z] = anc
    p = _ancestry(P, anc_all, np.exp(logW), rng) if store else None
    return Pass(log_z, p, nres, ndead / (n * D), float(np.mean(sds)) if sds else 0.0)


def _ancestry(P, anc, w, rng):
    """The history of one final particle drawn by its weight ``w``, shape (depth, width)."""
    D = P.shape[0]
    c = np.cumsum(w)
    k = min(int(np.searchsorted(c, rng.random() * c[-1], side="right")), w.size - 1)
    out = np.empty((D, P.shape[2]))
    for z in range(D - 1, -1, -1):
        out[z] = P[z, k]
        if z > 0:
            k = anc[z - 1, k]
    return out


def pimh(lat, n, iterations, rng, **kwargs):
    """Particle independent Metropolis-Hastings (Andrieu, Doucet and Holenstein 2010).

    Each iteration runs a fresh :func:`smc_pass` and moves to its drawn particle with
    probability ``min(1, Z-hat' / Z-hat)``: a Markov chain whose stationary law is
    exactly the flat measure on the polytope, whatever ``n``.

    Parameters
    ----------
    lat : Lattice
        Compact record of a regular lattice.
    n : int
        Particles per pass.
    iterations : int
        Chain length (the first pass is the start).
    rng : numpy.random.Generator
    **kwargs
        Passed to :func:`smc_pass` (``twist``, ``ess_frac``, ``drop``, ``rtol``).

    Returns
    -------
    (p, log_z, accepted) : (numpy.ndarray, numpy.ndarray, int)
        ``p`` of every state, shape (iterations, depth, width); the ``log Z-hat`` of
        each proposal, shape (iterations,); the number of accepted moves (the start
        not counted).
    """
    D, W = lat.mask.shape
    out = np.empty((iterations, D, W))
    logs = np.empty(iterations)
    cur, cur_z, acc = None, -math.inf, 0
    for it in range(iterations):
        r = smc_pass(lat, n, rng, store=True, **kwargs)
        logs[it] = r.log_z
        if r.p is not None and (cur is None or math.log(rng.random()) < r.log_z - cur_z):
            acc += cur is not None
            cur, cur_z = r.p, r.log_z
        if cur is None:
            raise RuntimeError("every particle of the first pass died: more particles are needed")
        out[it] = cur
    return out, logs, acc
