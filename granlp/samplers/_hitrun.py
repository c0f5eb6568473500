"""Numba kernels of the uniform sampler: hit-and-run in the ``p`` coordinates.

The exact networks of a problem are parametrised by the free parameter ``p`` of
every bead (docs/file-format.md): given ``p``, the layer recursion of eq. (5) in its
per-contact-angle form (:func:`granlp.equations.vertex_base`: ``q1 = v1 + kappa p``,
``q2 = v2 - kappa p``, and :func:`granlp.equations.vertex_split`) fixes every
``q1, q2, s1, s2``, and the map ``p -> (q, s)`` is affine, with or without
geometric disorder (on the regular lattice ``kappa = 0`` and the recursion is the
paper's eq. 5 bit for bit).  A direction ``dp`` therefore moves every force
linearly, ``(q, s) + t (dq, ds)``, where ``(dq, ds)`` is the same recursion with
``w = 0`` and no lid (:func:`forward` with zero inputs).  The contact law at every
bead (six linear inequalities in its ``(q1, q2, s1, s2)``: the two cones of its own
contacts and ``q >= 0``) then gives the chord ``tmin <= t <= tmax`` of the polytope
along the line in ``O(number of beads)``.

Every kernel reads the bead's physics from one array ``coef`` of shape
``(depth, width, N_COEF)`` (:func:`bead_coefficients`): the six coefficients of
:func:`granlp.equations.vertex_coefficients` ``(tau, kappa, eS, eQ1, eQ2, eW)``
followed by the cone slopes ``(a1, b1, a2, b2)`` of
:func:`granlp.equations.contact_slopes` (``Problem.bead_slopes``).  There is one
code path: a regular lattice is the case ``tau = tan 60``, the rest 0, every
bead's slopes those of 60 degrees.

Kernels
-------
:func:`forward`
    ``p`` (or ``dp``) -> forces (or force responses), one pass over the layers.
:func:`hitrun_step`
    Full-direction hit-and-run: ``dp = scale * N(0, 1) + lam dC``, response and chord
    in one pass, then the update: ``O(N)``.
:func:`chord_point`
    The new point on a move's chord: uniform, or (overrelaxation) the current
    point reflected about the chord's midpoint.
:func:`coordinate_step`
    Coordinate hit-and-run on one bead: the response lives in the bead's downstream
    cone only (rows ``z0 + j``, columns ``i0 - j .. i0``), cost = size of the cone.
:func:`run_chain`
    Burn-in, thinning and periodic recomputation of the forces from ``p`` (so that
    rounding does not accumulate in the incremental updates).
:func:`frictionless_kernel`
    The frictionless (``mu = 0``) network of a piling with per-contact angles.
:func:`table_chain`, :func:`table_sweep`
    Coordinate hit-and-run in the sheared coordinates ``u`` with the response
    tabulated once (:func:`response_tables`, regular cyclic slabs), the forces
    brought up to date lazily and rows that provably cannot bound the chord
    passed over (:mod:`granlp.samplers.uniform`, "Engines"); the network is
    recomputed from ``u`` (:func:`forward_sheared`) after every block of rows.
"""

import math

import numba
import numpy as np
from numba.extending import overload

from .. import _kernels as K
from ..equations import N_VCOEF, vertex_split

__all__ = ["forward", "min_slack", "hitrun_step", "coordinate_step", "run_chain", "chain_kernel", "frictionless_kernel",
           "bead_coefficients", "N_COEF", "HITRUN", "COORDINATE", "MIXED", "forward_sheared", "sheared_of_p",
           "response_tables", "row_tables", "far_tables", "row_moves", "law_slacks", "suffix_min", "table_sweep", "table_start", "table_chain", "N_LAW", "CERT_MARGIN",
           "chord_point", "NO_KERNEL", "N_FAR_CLASS", "FAR_CLASS_EDGES", "FAR_SLACK", "FAR_MAX_COND"]

#: Direction kinds of :func:`run_chain`.
HITRUN, COORDINATE, MIXED = 0, 1, 2
#: Columns of the per-bead coefficient array (:func:`bead_coefficients`).
N_COEF = N_VCOEF + 4


def bead_coefficients(problem, compact=None):
    """The per-bead physics every kernel reads, ``coef``.

    Parameters
    ----------
    problem : Problem
    compact : bool, optional
        Default: ``problem.regular``.  True requires a regular lattice.

    Returns
    -------
    numpy.ndarray
        Per-contact angles (``compact=False``): shape ``(depth, width, N_COEF)``,
        columns 0-5 ``Problem.vertex_coefficients`` ``(tau, kappa, eS, eQ1, eQ2,
        eW)`` (eq. 5 with per-contact angles,
        :func:`granlp.equations.vertex_coefficients`), columns 6-9
        ``Problem.bead_slopes`` ``(a1, b1, a2, b2)`` (the cones of the bead's two
        lower contacts, :func:`granlp.equations.contact_slopes`), one contiguous
        array.  Regular lattice (``compact=True``): shape ``(4,)``, the 60 degree
        slopes ``Problem.slopes`` shared by every bead; the kernels then use the
        paper's eq. (5) with its constants compiled in (same result bit for bit,
        faster: see the module docstring).
    """
    if compact is None:
        compact = problem.regular
    if compact:
        if not problem.regular:
            raise ValueError("compact coefficients need a regular lattice")
        return np.ascontiguousarray(problem.slopes, dtype=float)
    return np.ascontiguousarray(np.concatenate(
        [np.asarray(problem.vertex_coefficients, dtype=float), np.asarray(problem.bead_slopes, dtype=float)],
        axis=-1))


# -- the bead's physics: eq. (5) through granlp._kernels (K.bead_base, K.bead_shift, whose
# form numba picks from the type of ``coef``: 3-d per-contact, 1-d regular); the cone
# slopes through the accessor below (columns 6-9 of the 3-d ``coef``).


def _slopes(coef, z, i):
    """``(a1, b1, a2, b2)``: the cone slopes of the bead's lower contacts."""
    if coef.ndim == 1:
        return coef[0], coef[1], coef[2], coef[3]
    return coef[z, i, 6], coef[z, i, 7], coef[z, i, 8], coef[z, i, 9]


@overload(_slopes, inline="always")
def _ov_slopes(coef, z, i):
    if coef.ndim == 1:
        def impl(coef, z, i):
            return coef[0], coef[1], coef[2], coef[3]
    else:
        def impl(coef, z, i):
            return coef[z, i, 6], coef[z, i, 7], coef[z, i, 8], coef[z, i, 9]
    return impl


@numba.njit(cache=True)
def forward(mask, ul, ur, lid, w, coef, p, q1, q2, s1, s2):
    """Forces of the network with free parameters ``p`` (all arrays ``(depth, width)``).

    ``q1 = v1 + kappa p``, ``q2 = v2 - kappa p``, ``s1, s2 = (Sigma +- p)/2`` bead by
    bead, layer by layer (``coef``: :func:`bead_coefficients`).  With ``lid = 0``
    and ``w = 0`` it gives the linear response ``(dq, ds)`` to a direction ``dp``.
    Writes ``q1, q2, s1, s2`` in place (zero off the mask).
    """
    D, W = mask.shape
    for z in range(D):
        for i in range(W):
            if not mask[z, i]:
                q1[z, i] = 0.0
                q2[z, i] = 0.0
                s1[z, i] = 0.0
                s2[z, i] = 0.0
                continue
            Q1, Q2, S1, S2 = K.incoming(ul, ur, lid, q1, q2, s1, s2, z, i)
            v1, v2 = K.bead_base(coef, z, i, Q1, Q2, S1, S2, w)
            x = p[z, i]
            x1, x2 = vertex_split(S1 + S2, x)
            q1[z, i], q2[z, i] = K.bead_shift(coef, z, i, v1, v2, x)
            s1[z, i] = x1
            s2[z, i] = x2


@numba.njit(cache=True)
def frictionless_kernel(mask, ul, ur, lid, w, coef, cot1, p, q1, q2, s1, s2):
    """The frictionless network of a piling with per-contact angles (its ``p`` and forces).

    At ``mu = 0`` every contact force is normal, ``s1 = q1 cot(theta1)`` and
    ``s2 = -q2 cot(theta2)``; with ``q1 = v1 + kappa p`` and ``s1 = (Sigma + p)/2``
    the first gives ``p = (2 cot1 v1 - Sigma) / (1 - 2 cot1 kappa)`` (the second then
    holds too: with every tangential force zero the torque balance holds by itself).
    ``cot1`` is ``(depth, width)``, ``coef`` the 3-d form of :func:`bead_coefficients`.  The network may need a pulling contact
    (``q < 0``) deep down (``docs/disorder.md``): the caller checks.
    """
    D, W = mask.shape
    for z in range(D):
        for i in range(W):
            p[z, i] = 0.0
            q1[z, i] = 0.0
            q2[z, i] = 0.0
            s1[z, i] = 0.0
            s2[z, i] = 0.0
            if not mask[z, i]:
                continue
            Q1, Q2, S1, S2 = K.incoming(ul, ur, lid, q1, q2, s1, s2, z, i)
            v1, v2 = K.bead_base(coef, z, i, Q1, Q2, S1, S2, w)
            k = coef[z, i, 1]
            c = cot1[z, i]
            x = (2.0 * c * v1 - (S1 + S2)) / (1.0 - 2.0 * c * k)
            x1, x2 = vertex_split(S1 + S2, x)
            p[z, i] = x
            q1[z, i] = v1 + k * x
            q2[z, i] = v2 - k * x
            s1[z, i] = x1
            s2[z, i] = x2


@numba.njit(cache=True, inline="always")
def _bound(g0, g1, tmin, tmax):
    # constraint g0 + t g1 >= 0; a slightly negative g0 (rounding at a face) counts as 0.
    # Compare by multiplication and divide only when the bound tightens the chord.
    if g0 < 0.0:
        g0 = 0.0
    if g1 > 0.0:
        if -g0 > tmin * g1:
            tmin = -g0 / g1
    elif g1 < 0.0:
        if g0 < -tmax * g1:
            tmax = -g0 / g1
    return tmin, tmax


@numba.njit(cache=True, inline="always")
def chord_point(tmin, tmax, overrelax, rng):
    """The step ``t`` of a move on the chord ``[tmin, tmax]`` of the line through the current point (``t = 0``).

    With probability ``overrelax`` the reflection of the current point about the
    chord's midpoint, ``t = tmin + tmax``; otherwise a uniform point of the chord.
    Both leave the uniform law on the chord invariant and are reversible (the
    reflection is a measure-preserving involution of the chord), so is their
    mixture; the uniform part keeps the chain irreducible (``overrelax < 1``).
    With ``overrelax = 0`` it draws one number, as the moves always did.
    """
    if overrelax > 0.0 and rng.random() < overrelax:
        return tmin + tmax
    return tmin + (tmax - tmin) * rng.random()


@numba.njit(cache=True, inline="always")
def _bead_bounds(x, dx, cone, tmin, tmax):
    # contact law at one bead, x = (q1, q2, s1, s2) moving by t dx = t (d1, d2, e1, e2),
    # cone = (a1, b1, a2, b2): a1 q1 <= s1 <= b1 q1, a2 q2 <= s2 <= b2 q2, q >= 0.
    # A constraint g0 + t g1 >= 0 can shorten the chord [tmin, tmax] only if
    # g0 < |g1| max(-tmin, tmax): one multiply-compare, a rarely taken branch (the
    # responses far down the cone are small), the exact update inside.
    q1, q2, s1, s2 = x
    d1, d2, e1, e2 = dx
    a1, b1, a2, b2 = cone
    m = tmax if tmax > -tmin else -tmin
    g0 = s1 - a1 * q1
    g1 = e1 - a1 * d1
    if g0 < abs(g1) * m:
        tmin, tmax = _bound(g0, g1, tmin, tmax)
        m = tmax if tmax > -tmin else -tmin
    g0 = b1 * q1 - s1
    g1 = b1 * d1 - e1
    if g0 < abs(g1) * m:
        tmin, tmax = _bound(g0, g1, tmin, tmax)
        m = tmax if tmax > -tmin else -tmin
    g0 = s2 - a2 * q2
    g1 = e2 - a2 * d2
    if g0 < abs(g1) * m:
        tmin, tmax = _bound(g0, g1, tmin, tmax)
        m = tmax if tmax > -tmin else -tmin
    g0 = b2 * q2 - s2
    g1 = b2 * d2 - e2
    if g0 < abs(g1) * m:
        tmin, tmax = _bound(g0, g1, tmin, tmax)
        m = tmax if tmax > -tmin else -tmin
    if q1 < abs(d1) * m:
        tmin, tmax = _bound(q1, d1, tmin, tmax)
        m = tmax if tmax > -tmin else -tmin
    if q2 < abs(d2) * m:
        tmin, tmax = _bound(q2, d2, tmin, tmax)
    return tmin, tmax


@numba.njit(cache=True, inline="always")
def _bounds_at(coef, f, z, i, dx, tmin, tmax):
    # _bead_bounds at bead (z, i) of the state f = (p, q1, q2, s1, s2)
    _, q1, q2, s1, s2 = f
    x = (q1[z, i], q2[z, i], s1[z, i], s2[z, i])
    return _bead_bounds(x, dx, _slopes(coef, z, i), tmin, tmax)


@numba.njit(cache=True)
def min_slack(mask, coef, q1, q2, s1, s2):
    """Smallest relative slack of the contact law over all beads (``> 0``: strictly inside).

    Each constraint's slack is divided by the bead's charge ``q1 + q2`` (``inf``
    when the network has no bead); the cone slopes are each bead's (``coef``).
    """
    D, W = mask.shape
    m = math.inf
    for z in range(D):
        for i in range(W):
            if not mask[z, i]:
                continue
            a1, b1, a2, b2 = _slopes(coef, z, i)
            c = q1[z, i] + q2[z, i]
            if c <= 0.0:
                return -math.inf
            for g in (s1[z, i] - a1 * q1[z, i], b1 * q1[z, i] - s1[z, i],
                      s2[z, i] - a2 * q2[z, i], b2 * q2[z, i] - s2[z, i], q1[z, i], q2[z, i]):
                if g / c < m:
                    m = g / c
    return m


@numba.njit(cache=True)
def hitrun_step(mask, ul, ur, coef, scale, lam, overrelax, rng, f, d):
    """One full-direction hit-and-run step; returns the chord length ``tmax - tmin``.

    ``f = (p, q1, q2, s1, s2)`` is the state (updated in place), ``d = (dp, d1, d2,
    e1, e2)`` the work arrays of the direction and its response.

    ``dp = scale * N(0, 1) + lam dC`` on every bead (``scale``: the rescaling of the
    coordinates, ``lam``: their shear, see :func:`run_chain`), response
    ``(d1, d2, e1, e2) = (dq1, dq2, ds1, ds2)`` computed (``dq1 = dv1 + kappa dp``)
    and bounded in the same pass, then ``t`` on the chord (:func:`chord_point`:
    uniform, or with probability ``overrelax`` the reflection about its midpoint).
    """
    p, q1, q2, s1, s2 = f
    dp, d1, d2, e1, e2 = d
    D, W = mask.shape
    tmin = -math.inf
    tmax = math.inf
    for z in range(D):
        for i in range(W):
            if not mask[z, i]:
                continue
            dQ1, dQ2, dS1, dS2 = K.received(ul, ur, d1, d2, e1, e2, z, i)
            v1, v2 = K.bead_base(coef, z, i, dQ1, dQ2, dS1, dS2, 0.0)
            x = scale[z, i] * rng.standard_normal() + lam * (v1 + v2)
            dp[z, i] = x
            y1, y2 = vertex_split(dS1 + dS2, x)
            v1, v2 = K.bead_shift(coef, z, i, v1, v2, x)
            d1[z, i] = v1
            d2[z, i] = v2
            e1[z, i] = y1
            e2[z, i] = y2
            tmin, tmax = _bounds_at(coef, f, z, i, (v1, v2, y1, y2), tmin, tmax)
    if not (tmax > tmin) or not math.isfinite(tmax - tmin):
        return 0.0
    t = chord_point(tmin, tmax, overrelax, rng)
    for z in range(D):
        for i in range(W):
            if mask[z, i]:
                p[z, i] += t * dp[z, i]
                q1[z, i] += t * d1[z, i]
                q2[z, i] += t * d2[z, i]
                s1[z, i] += t * e1[z, i]
                s2[z, i] += t * e2[z, i]
    return tmax - tmin


@numba.njit(cache=True, inline="always")
def _cone_col(i0, c, W, cyclic):
    i = i0 - c
    if i < 0:
        if not cyclic:
            return -1
        i += W  # c < W, so i >= -(W - 1)
    return i


@numba.njit(cache=True)
def coordinate_step(mask, ul, ur, cyclic, coef, lam, overrelax, z0, i0, rng, f, d):
    """Coordinate hit-and-run on bead ``(z0, i0)``; returns the chord length.

    ``f = (p, q1, q2, s1, s2)`` is the state (updated in place), ``d = (dp, d1, d2,
    e1, e2)`` the work arrays of the response.

    ``du = 1`` at that bead: its own ``dp = 1``, ``ds1 = 1/2, ds2 = -1/2``,
    ``dq1 = kappa, dq2 = -kappa`` (0 on the regular lattice); below it
    ``dp = lam dC`` (see :func:`run_chain`).  The response below it lives in its
    downstream cone, rows ``z0 + j`` and columns ``i0 - j .. i0`` (lower-right of
    ``(z, i)`` is ``(z+1, i)``, lower-left ``(z+1, i-1)``).  The response arrays must
    be zero on entry; they are zero again on exit.  The new ``u`` is a uniform point
    of the chord, or with probability ``overrelax`` the reflection of the current
    one about the chord's midpoint (:func:`chord_point`).
    """
    p, q1, q2, s1, s2 = f
    dp, d1, d2, e1, e2 = d
    D, W = mask.shape
    tmin = -math.inf
    tmax = math.inf
    k0, k1 = K.bead_shift(coef, z0, i0, 0.0, 0.0, 1.0)
    d1[z0, i0] = k0
    d2[z0, i0] = k1
    dp[z0, i0] = 1.0
    e1[z0, i0] = 0.5
    e2[z0, i0] = -0.5
    tmin, tmax = _bounds_at(coef, f, z0, i0, (k0, k1, 0.5, -0.5), tmin, tmax)
    for z in range(z0 + 1, D):
        j = z - z0
        n = j + 1 if j + 1 < W else W
        for c in range(n):
            i = _cone_col(i0, c, W, cyclic)
            if i < 0:
                break
            if not mask[z, i]:
                continue
            dQ1, dQ2, dS1, dS2 = K.received(ul, ur, d1, d2, e1, e2, z, i)
            v1, v2 = K.bead_base(coef, z, i, dQ1, dQ2, dS1, dS2, 0.0)
            x = lam * (v1 + v2)
            dp[z, i] = x
            y1, y2 = vertex_split(dS1 + dS2, x)
            v1, v2 = K.bead_shift(coef, z, i, v1, v2, x)
            d1[z, i] = v1
            d2[z, i] = v2
            e1[z, i] = y1
            e2[z, i] = y2
            tmin, tmax = _bounds_at(coef, f, z, i, (v1, v2, y1, y2), tmin, tmax)
    ok = tmax > tmin and math.isfinite(tmax - tmin)
    t = 0.0
    if ok:
        t = chord_point(tmin, tmax, overrelax, rng)
    for z in range(z0, D):
        j = z - z0
        n = j + 1 if j + 1 < W else W
        for c in range(n):
            i = _cone_col(i0, c, W, cyclic)
            if i < 0:
                break
            p[z, i] += t * dp[z, i]
            q1[z, i] += t * d1[z, i]
            q2[z, i] += t * d2[z, i]
            s1[z, i] += t * e1[z, i]
            s2[z, i] += t * e2[z, i]
            dp[z, i] = 0.0
            d1[z, i] = 0.0
            d2[z, i] = 0.0
            e1[z, i] = 0.0
            e2[z, i] = 0.0
    return tmax - tmin if ok else 0.0


def run_chain(mask, ul, ur, cyclic, lid, w, coef, scale, lam, beads_z, beads_i, kind, rng,
              p, n_burn, n_keep, thin, refresh, out_p, overrelax=0.0):
    """Run one chain from ``p`` (modified in place); store every ``thin``-th ``p`` after burn-in.

    A plain-Python entry point that packs its arguments for :func:`chain_kernel`.

    Parameters
    ----------
    mask, ul, ur, cyclic, lid, w
        The lattice (:class:`granlp._kernels.Lattice`'s fields of those names).
    coef : float array ``(depth, width, N_COEF)`` or ``(4,)``
        Per-bead coefficients of eq. (5) and cone slopes (:func:`bead_coefficients`).
    scale : float array ``(depth, width)``
        Scale of each bead's component of a full direction (0: bead held fixed).
    lam : float
        Shear of the coordinates: a move ``du`` of one bead also moves every bead
        below by ``dp = lam dC`` (``dC`` its change of charge), see
        :mod:`granlp.samplers.uniform`.  ``p = T u`` with ``T`` unit lower-triangular,
        so uniform in ``u`` is uniform in ``p``.
    beads_z, beads_i : int arrays
        The beads that coordinate moves pick from (uniformly).
    kind : int
        :data:`HITRUN`, :data:`COORDINATE` or :data:`MIXED` (at each step a full
        direction with probability ``1 / n_beads``, a random coordinate otherwise).
    rng : numpy.random.Generator
    p : float array ``(depth, width)``
        The chain's state, updated in place.
    n_burn, n_keep, thin : int
        Steps discarded first, number of stored states, steps between stored states.
    refresh : int
        Recompute the forces from ``p`` every ``refresh`` steps.
    out_p : float array ``(n_keep, depth, width)``
        Receives the stored ``p``.
    overrelax : float
        Probability that a move reflects the point about the chord's midpoint
        instead of drawing it uniformly (:func:`chord_point`; 0: every move uniform,
        the chains of earlier versions bit for bit).

    Returns
    -------
    int
        Number of steps with a zero-length chord (a stuck step; 0 in a healthy run).
    """
    return chain_kernel((mask, ul, ur, bool(cyclic), lid, float(w)), coef, scale, (float(lam), float(overrelax)),
                        (beads_z, beads_i), int(kind), rng, p, (int(n_burn), int(n_keep), int(thin), int(refresh)),
                        out_p)


@numba.njit(cache=True)
def chain_kernel(grid, coef, scale, move, beads, kind, rng, p, counts, out_p):
    """Compiled engine of :func:`run_chain`.

    ``grid = (mask, ul, ur, cyclic, lid, w)``, ``move = (lam, overrelax)``, ``beads =
    (beads_z, beads_i)``, ``counts = (n_burn, n_keep, thin, refresh)``; the rest as
    in :func:`run_chain`.
    """
    mask, ul, ur, cyclic, lid, w = grid
    lam, overrelax = move
    beads_z, beads_i = beads
    n_burn, n_keep, thin, refresh = counts
    D, W = mask.shape
    f = (p, np.zeros((D, W)), np.zeros((D, W)), np.zeros((D, W)), np.zeros((D, W)))
    d = (np.zeros((D, W)), np.zeros((D, W)), np.zeros((D, W)), np.zeros((D, W)), np.zeros((D, W)))
    _, q1, q2, s1, s2 = f
    forward(mask, ul, ur, lid, w, coef, p, q1, q2, s1, s2)
    nb = beads_z.shape[0]
    total = n_burn + n_keep * thin
    stuck = 0
    kept = 0
    for step in range(total):
        full = kind == HITRUN or (kind == MIXED and rng.random() * nb < 1.0)
        if full:
            L = hitrun_step(mask, ul, ur, coef, scale, lam, overrelax, rng, f, d)
            # hitrun_step leaves (d, e) filled: clear them for the coordinate kernel
            if kind == MIXED:
                for a in d:
                    a[:] = 0.0
        else:
            k = int(rng.random() * nb)
            if k >= nb:
                k = nb - 1
            L = coordinate_step(mask, ul, ur, cyclic, coef, lam, overrelax, beads_z[k], beads_i[k], rng, f, d)
        if L <= 0.0:
            stuck += 1
        if (step + 1) % refresh == 0:
            forward(mask, ul, ur, lid, w, coef, p, q1, q2, s1, s2)
        if step >= n_burn and (step - n_burn + 1) % thin == 0:
            out_p[kept] = p
            kept += 1
    return stuck


# -- the tabulated coordinate move (regular cyclic slabs) --------------------------------------


#: The kernel of the charge shear (no kernel): ``shear = (lam, NO_KERNEL)``.
NO_KERNEL = np.zeros((4, 0, 0))


@numba.njit(cache=True, inline="always")
def _row_shift(kern, q1, q2, s1, s2, z, out):
    """``p - u`` of every bead of row ``z`` with a kernel on the row above (0 in the top row).

    ``kern[c, j, i]`` weighs component ``c`` of ``(q1, q2, s1, s2)`` of bead
    ``(z - 1, j)`` in the shift of bead ``(z, i)`` (a circulant: the fitted
    coordinates of :mod:`granlp.samplers._shear`).  Writes ``out[:width]``.
    """
    W = q1.shape[1]
    for i in range(W):
        out[i] = 0.0
    if z == 0:
        return
    for j in range(W):
        y0, y1, y2, y3 = q1[z - 1, j], q2[z - 1, j], s1[z - 1, j], s2[z - 1, j]
        k0, k1, k2, k3 = kern[0, j], kern[1, j], kern[2, j], kern[3, j]
        for i in range(W):
            out[i] += k0[i] * y0 + k1[i] * y1 + k2[i] * y2 + k3[i] * y3


@numba.njit(cache=True)
def forward_sheared(mask, ul, ur, lid, w, coef, shear, u, z_from, f):
    """Free parameters and forces from the sheared coordinates ``u``, rows ``z_from`` and below.

    ``f = (p, q1, q2, s1, s2)`` is written in place for rows ``z >= z_from`` (the
    rows above must be those of the same ``u``): ``p = u + s``, then eq. (5).
    ``shear = (lam, kern)``: without a kernel (``kern.shape[1] == 0``) the charge
    shear ``s = lam (v1 + v2)``, ``v1 + v2`` the charge the bead receives plus its
    weight; with one, ``s`` is the kernel applied to everything the row above passes
    down (:func:`_row_shift`).  With ``lid = 0`` and ``w = 0`` it gives the linear
    response to a direction ``du``.
    """
    p, q1, q2, s1, s2 = f
    D, W = mask.shape
    lam, kern = shear
    fitted = kern.shape[1] > 0
    sh = np.zeros(W)
    for z in range(z_from, D):
        if fitted:
            _row_shift(kern, q1, q2, s1, s2, z, sh)
        for i in range(W):
            if not mask[z, i]:
                p[z, i] = 0.0
                q1[z, i] = 0.0
                q2[z, i] = 0.0
                s1[z, i] = 0.0
                s2[z, i] = 0.0
                continue
            Q1, Q2, S1, S2 = K.incoming(ul, ur, lid, q1, q2, s1, s2, z, i)
            v1, v2 = K.bead_base(coef, z, i, Q1, Q2, S1, S2, w)
            x = u[z, i] + (sh[i] if fitted else lam * (v1 + v2))
            p[z, i] = x
            x1, x2 = vertex_split(S1 + S2, x)
            q1[z, i], q2[z, i] = K.bead_shift(coef, z, i, v1, v2, x)
            s1[z, i] = x1
            s2[z, i] = x2


#: Law rows per bead in the tabulated move: the six constraints of :func:`_bead_bounds`,
#: ``(s1 - a1 q1, b1 q1 - s1, s2 - a2 q2, b2 q2 - s2, q1, q2) >= 0``.
N_LAW = 6
#: Relative margin of the far-field certificate of :func:`table_sweep` (rounding).
CERT_MARGIN = 1e-9


def _law_response(mask, ul, ur, coef, shear, du):
    """The change of every contact law, shape (depth, width, N_LAW), under the move ``du`` of the sheared coordinates.

    The layer recursion without load (``w = 0``, no lid) of :func:`forward_sheared`;
    the laws in the order of :func:`law_slacks`.
    """
    D, W = mask.shape
    f = tuple(np.zeros((D, W)) for _ in range(5))
    forward_sheared(mask, ul, ur, np.zeros(W), 0.0, coef, shear, du, 0, f)
    return _laws(coef, *f[1:])


def _laws(coef, q1, q2, s1, s2):
    """The six law values (or their changes) of :func:`law_slacks` from ``(q1, q2, s1, s2)``, stacked last."""
    a1, b1, a2, b2 = (float(x) for x in coef[:4])
    return np.stack([s1 - a1 * q1, b1 * q1 - s1, s2 - a2 * q2, b2 * q2 - s2, q1, q2], axis=-1)


def _tail(law):
    """``tail[dz]``: the largest ``|law|`` of the rows ``dz`` and below, shape (depth,) (:func:`_law_response` rows)."""
    return np.ascontiguousarray(np.maximum.accumulate(np.abs(law).reshape(law.shape[0], -1).max(axis=1)[::-1])[::-1])


def response_tables(mask, ul, ur, coef, shear):
    """The response of the contact laws to a unit move of one bead's sheared coordinate.

    On a regular cyclic slab without holes the layer recursion with ``w = 0`` is
    the same at every bead, so the change of every contact law after a unit move
    ``du`` at ``(z0, i0)`` depends only on ``(z - z0, (i - i0) mod width)`` and not
    on the state: it is computed once, by :func:`forward_sheared` from a unit ``u``
    at ``(0, 0)`` without load.

    Parameters
    ----------
    mask, ul, ur : arrays (depth, width)
        The lattice (every bead present, cyclic).
    coef : float array (4,)
        The 60 degree slopes (the compact :func:`bead_coefficients`).
    shear : tuple (float, float array (4, k, k))
        Shear of the coordinates, ``(lam, kern)`` (:func:`forward_sheared`).

    Returns
    -------
    G : float array (depth, 2 width N_LAW)
        ``G[dz, N_LAW (width + c) + k]`` (doubled: the same at ``c - width``, so that
        a row of the cone of a move at column ``i0`` is the contiguous slice from
        ``N_LAW (width - i0)``): the change of law row ``k`` of the bead ``dz`` rows
        below and ``c = (i - i0) mod width`` columns to the right of the moved
        bead.  Units: bead weights per unit ``du``.
    tail : float array (depth,)
        ``tail[dz] = max |G[dz']|`` over ``dz' >= dz``: a bound on the change of any
        law ``dz`` or more rows below a unit move.
    bead : float array (depth, 2 width)
        ``bead[dz, width + c]`` (doubled as ``G``): the largest change of the six laws of
        the bead ``dz`` rows below and ``c`` columns to the right of the moved bead.
    """
    D, W = mask.shape
    u = np.zeros((D, W))
    u[0, 0] = 1.0
    law = _law_response(mask, ul, ur, coef, shear, u)
    G = np.ascontiguousarray(np.concatenate([law, law], axis=1).reshape(D, 2 * W * N_LAW))
    bead = np.abs(law).max(axis=2)
    return G, _tail(law), np.ascontiguousarray(np.concatenate([bead, bead], axis=1))


def row_tables(mask, ul, ur, coef, shear, enabled=True):
    """The response of the contact laws to a unit move of a whole row's sheared coordinates.

    The row move adds the same ``t`` to the ``u`` of every bead of one row (the
    direction ``m = 0`` of :mod:`granlp.samplers._collective`).  On a regular cyclic
    slab every bead of a row below responds alike, so one row of six law changes per
    depth offset describes it.

    Parameters
    ----------
    mask, ul, ur : arrays (depth, width)
        The lattice (every bead present, cyclic).
    coef : float array (4,)
        The 60 degree slopes (the compact :func:`bead_coefficients`).
    shear : tuple (float, float array (4, k, k))
        Shear of the coordinates (:func:`forward_sheared`).
    enabled : bool
        False: empty tables (no row moves).

    Returns
    -------
    R : float array (depth, N_LAW)
        ``R[dz, k]``: the change of law row ``k`` of every bead ``dz`` rows below the
        moved row, per unit ``t``, in bead weights (shape ``(0, N_LAW)`` when not
        ``enabled``).
    tail : float array (depth,)
        ``tail[dz] = max |R[dz']|`` over ``dz' >= dz``.
    """
    D, W = mask.shape
    if not enabled:
        return np.zeros((0, N_LAW)), np.zeros(0)
    u = np.zeros((D, W))
    u[0, :] = 1.0
    law = _law_response(mask, ul, ur, coef, shear, u)
    return np.ascontiguousarray(law.mean(axis=1)), _tail(law)


#: Decay classes of the far-field bound of :func:`table_sweep` (:func:`far_tables`): the eigenvalues
#: ``lam`` of the one-row maps of all lateral modes, by ``|lam| >= 1`` (what the rows conserve), and
#: then at least 0.95, 0.9, 0.8, 0.6 and below; each class is bounded by its largest ``|lam|``.
FAR_CLASS_EDGES = (0.95, 0.9, 0.8, 0.6)
N_FAR_CLASS = len(FAR_CLASS_EDGES) + 2
#: Relative allowance of the far-field bound for rounding in the eigen-coordinates (in units of the
#: logged moves' own bound ``sum |t| tail``), and the largest condition number of a mode's eigenvectors
#: with which the bound is used (beyond it, :func:`far_tables` disables it).
FAR_SLACK = 1e-10
FAR_MAX_COND = 1e6
#: Allowance, in bead weights, for the conserved components of a block's moves (zero but for rounding) in
#: the envelope stop test of :func:`table_sweep`, which is used while they stay below it.
FAR_ENV_ABS = 1e-8


def _row_transfer(mask, ul, ur, coef, shear):
    """The one-row map of a change of ``y = (q1, q2, s1, s2)`` and a move's own change of ``y``.

    Returns ``(T, e)``: ``T`` of shape ``(width, 4, 4)``, ``T[c]`` the change of
    ``y`` of the bead ``c`` columns to the right one row below, per unit change of
    ``y`` of one bead, with ``u`` unchanged below (the recursion of
    :func:`forward_sheared` with ``w = 0`` and no lid, which passes down only ``y``);
    ``e`` (4,), the change of a bead's own ``y`` per unit move of its ``u``.  On a
    regular cyclic slab neither depends on the row (every row but the top one has the
    same neighbours).
    """
    D, W = mask.shape
    zr = 1 if D > 1 else 0  # the second row: its neighbours are those of every row below the top
    m2 = np.ones((2, W), dtype=mask.dtype)
    l2 = np.ascontiguousarray(np.stack([ul[zr]] * 2))
    r2 = np.ascontiguousarray(np.stack([ur[zr]] * 2))
    T = np.zeros((W, 4, 4))
    for c in range(4):
        f = tuple(np.zeros((2, W)) for _ in range(5))
        f[1 + c][0, 0] = 1.0
        forward_sheared(m2, l2, r2, np.zeros(W), 0.0, coef, shear, np.zeros((2, W)), 1, f)
        T[:, :, c] = np.stack([x[1] for x in f[1:]], axis=1)
    f = tuple(np.zeros((2, W)) for _ in range(5))
    du = np.zeros((2, W))
    du[1, 0] = 1.0
    forward_sheared(m2, l2, r2, np.zeros(W), 0.0, coef, shear, du, 1, f)
    return T, np.array([x[1, 0] for x in f[1:]])


def far_tables(mask, ul, ur, coef, shear, tail):
    """Tables of the far-field bound of :func:`table_sweep`: a block's moves in the eigen-coordinates of the rows.

    The moves made so far in a block of rows (all in rows ``<= r``) change the rows
    below ``r`` only through the change ``dy`` of ``y = (q1, q2, s1, s2)`` of row
    ``r``.  The slab being regular and cyclic, each lateral Fourier mode ``m`` of
    ``dy`` (``dy_m = sum_i dy(i) exp(-2 pi i m i / width)``) goes one row down by
    its own 4 x 4 matrix ``F[m] = V[m] diag(lam[m]) V[m]^-1``.  In the coordinates
    ``c = V^-1 dy`` a row down multiplies ``c[m, j]`` by ``lam[m, j]``, and a move
    ``t`` at column ``i`` adds ``t exp(-2 pi i m i / width) V[m]^-1 e`` (``e``, the
    move's change of its own bead's ``y`` per unit ``t``).  The change of law ``k``
    of bead ``(r + d, j)`` is ``(1/width) sum_m exp(2 pi i m j / width) sum_j'
    (A V[m])_{k j'} lam[m, j']^d c[m, j']`` (``A``, the six law values as a linear
    map of ``y``), so at most ``(1/width) sum |c[m, j]| a[m, j] |lam[m, j]|^d`` with
    ``a[m, j] = max_k |(A V[m])_{k j}|``.  The moves of random sign cancel in ``c``
    and each direction decays at its own rate, which makes this bound several times
    tighter than ``sum |t| tail[d]``.  Every non-conserved class decays at least like
    ``rho^d``, ``rho`` the largest of their ``|lam|``, and so does ``tail`` from any
    ``d0`` on (``tail[d] <= kap[d0] rho^d + floor``, ``floor`` the rounding level of the
    table's deepest rows): the envelope of the walk's stop test (:func:`table_sweep`).
    What the rows conserve (``|lam| = 1`` in
    ``m = 0``: the row sums of the vertical and horizontal forces, and a mode of
    eigenvalue -1) no move changes: those ``c`` are 0 but for rounding and are
    bounded without decay.

    Returns
    -------
    tuple
        ``(lam, CE, AV, OM, P, cls, weight, wce, env, kap, rinv)``: ``lam`` (width, 4) complex; ``CE = V^-1 e``
        (width, 4) complex; ``AV`` (width, N_LAW, 4) complex, ``A V[m]``;
        ``OM[i, m] = exp(-2 pi i m i / width)``; ``P[d, k] = |lam_k|^d / width``
        (depth, :data:`N_FAR_CLASS`), ``lam_k`` the largest ``|lam|`` of class ``k``
        (growing ones counted at the slab's depth); ``cls`` (width, 4), the class of
        each direction, ``weight`` its ``a``; ``wce[k]``, the sum of ``a |V^-1 e|`` over
        class ``k`` (what one unit move can add to the class's norm); ``env = (rho,
        floor)``, ``kap`` (depth,) and ``rinv[d] = rho^-d`` of the envelope.  ``P`` is infinite when an eigenvector basis
        is worse conditioned than :data:`FAR_MAX_COND` (the bound is then not used).
        Units: bead weights per unit change of ``y``.
    """
    D, W = mask.shape
    T, e = _row_transfer(mask, ul, ur, coef, shear)
    ks = np.arange(W)
    OM = np.exp(-2j * np.pi * np.outer(ks, ks) / W)
    F = np.einsum("cab,cm->mab", T.astype(complex), OM)
    A = _laws(coef, *np.eye(4)).T  # the six law values as a linear map of y, (N_LAW, 4)
    lam, V = np.linalg.eig(F)
    usable = bool(np.all(np.linalg.cond(V) < FAR_MAX_COND))
    CE = np.linalg.solve(V, np.broadcast_to(e.astype(complex), (W, 4))[..., None])[..., 0]
    AV = np.einsum("ka,mab->mkb", A, V)
    mod = np.abs(lam)
    weight = np.abs(AV).max(axis=1) * np.maximum(mod, 1.0) ** max(D - 1, 0)  # growing directions at the depth
    edges = np.array((1.0 - 1e-9,) + FAR_CLASS_EDGES)
    cls = np.searchsorted(-edges, -mod, side="right").astype(np.int64)  # 0: |lam| >= 1, then by the edges
    top = np.zeros(N_FAR_CLASS)
    for k in range(N_FAR_CLASS):
        if (cls == k).any():
            top[k] = min(mod[cls == k].max(), 1.0)
    P = top[None, :] ** np.arange(D)[:, None] / W
    rho = max(float(top[1:].max()), 1e-3)
    d = np.arange(D, dtype=float)
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
        rinv = np.minimum(rho ** -d, 1e300)
        # tail[d] <= kap[d0] rho^d + floor for d >= d0: below 1e-14 of its first row the table is at
        # the level of the recursion's rounding, which the conserved modes carry down undamped
        low = tail < 1e-14 * tail[0]
        dstar = int(np.argmax(low)) if low.any() else D
        floor = float(tail[dstar:].max()) if dstar < D else 0.0
        ratio = np.where(d < dstar, tail * rinv, 0.0)
        kap = np.maximum.accumulate(ratio[::-1])[::-1]
    if not usable:
        P[:] = np.inf
    if not usable or not np.all(np.isfinite(kap[:dstar])):
        kap[:] = np.inf
    wce = np.array([(weight * np.abs(CE))[cls == k].sum() for k in range(N_FAR_CLASS)])
    out = (lam, CE, AV, OM, P, cls, weight, wce, np.array([rho, floor]), kap, rinv)
    return tuple(np.ascontiguousarray(x) for x in out)


@numba.njit(cache=True)
def _envelope_min(mrow, a, rinv, eps, hmin):
    # hmin[z] = min over z' >= z of (mrow[z'] - eps) rho^-(z' - a), rinv[d] = rho^-d (capped: smaller, safe)
    m = math.inf
    for z in range(mrow.shape[0] - 1, a - 1, -1):
        m = min(m, (mrow[z] - eps) * rinv[z - a])
        hmin[z] = m


@numba.njit(cache=True)
def _far_norms(c, cls, weight, nrm):
    # nrm[k] = sum of weight |c| over the directions of class k
    W = c.shape[0]
    for k in range(nrm.shape[0]):
        nrm[k] = 0.0
    for m in range(W):
        for j in range(4):
            x = c[m, j]
            nrm[cls[m, j]] += weight[m, j] * math.sqrt(x.real * x.real + x.imag * x.imag)


@numba.njit(cache=True)
def _far_row(c, CE, OM, li, lt, n0, n1):
    # add the logged moves n0 .. n1-1 (one row's) to the block's eigen-coordinates c (width, 4)
    W = c.shape[0]
    for n in range(n0, n1):
        t = lt[n]
        i0 = li[n]
        for m in range(W):
            w = t * OM[i0, m]
            for j in range(4):
                c[m, j] += w * CE[m, j]


@numba.njit(cache=True)
def _far_down(lam, c, cls, weight, nrm):
    # the block's change of y one row down (no move in the new row yet), and its norms
    W = c.shape[0]
    for m in range(W):
        for j in range(4):
            c[m, j] *= lam[m, j]
    _far_norms(c, cls, weight, nrm)


@numba.njit(cache=True)
def _far_sync_map(lam, AV, near):
    # AVn[m, k, j] = (A V[m])_{kj} lam[m, j]^near: the laws `near` rows below per unit eigen-coordinate
    W = lam.shape[0]
    AVn = np.empty((W, N_LAW, 4), dtype=np.complex128)
    for m in range(W):
        for j in range(4):
            p = lam[m, j] ** near
            for k in range(N_LAW):
                AVn[m, k, j] = AV[m, k, j] * p
    return AVn


@numba.njit(cache=True)
def _far_sync(AVn, c, OM, z, S, mbead, mrow, v):
    # add the block's moves so far (c, at the row `near` above z) to the law values of row z, exactly
    # (to rounding), with its bead and row minima; v: scratch (width, N_LAW)
    W = c.shape[0]
    for m in range(W):
        for k in range(N_LAW):
            x = 0.0j
            for j in range(4):
                x += AVn[m, k, j] * c[m, j]
            v[m, k] = x
    inv = 1.0 / W
    mr = math.inf
    for j in range(W):
        mb = math.inf
        for k in range(N_LAW):
            x = 0.0
            for m in range(W):
                w = OM[j, m]
                x += v[m, k].real * w.real + v[m, k].imag * w.imag  # Re(v conj(OM)): exp(+2 pi i m j / W)
            g = S[z, N_LAW * j + k] + x * inv
            S[z, N_LAW * j + k] = g
            mb = min(mb, g)
        mbead[z, j] = mb
        mr = min(mr, mb)
    mrow[z] = mr


@numba.njit(cache=True)
def row_moves(rtab, a, b, S, mins, u, overrelax, rng, scratch):
    """Exact moves of whole rows ``a .. b - 1`` (:func:`row_tables`), one per row, top to bottom; returns the stuck ones.

    Each move adds ``t`` to the ``u`` of every bead of its row, ``t`` drawn on the
    exact chord of that line (:func:`chord_point`): a Gibbs step along a direction
    that does not depend on the state, so the uniform law stays invariant.  All beads
    of a row below respond alike (``R[dz]``), so the tightest of a row's laws of one
    kind is the one with the smallest value: the chord costs ``N_LAW`` comparisons per
    row walked.  The walk stops, as :func:`table_sweep`'s, at the first row ``z``
    whose suffix minimum ``smin[z]``, less what this call's earlier moves can have
    taken off, is at least ``T tail[z - r]``.  On exit the law values ``S`` and
    ``mins = (mbead, mrow, smin)`` of the rows ``a`` and below include the moves
    (the forces themselves are recomputed from ``u`` by the caller).
    ``scratch = (rt, lawmin, acc)``, shapes ``(>= b - a,)``, ``(depth, N_LAW)`` and
    ``(N_LAW,)``: ``rt`` receives the steps; ``lawmin`` holds the smallest value of
    each law kind of a row (rows ``a`` to the deepest walked), ``acc`` a row's change.
    """
    R, tail = rtab
    mbead, mrow, smin = mins
    rt, lawmin, acc = scratch
    D, W = u.shape
    c1 = 1.0 + CERT_MARGIN
    stuck = 0
    tsum = 0.0
    hi = a
    for r in range(a, b):
        tmin = -math.inf
        tmax = math.inf
        T = math.inf
        for z in range(r, D):
            dz = z - r
            if smin[z] - tsum * tail[dz] * c1 >= T * tail[dz] * c1:
                break
            if mrow[z] - tsum * tail[dz] * c1 >= T * tail[dz] * c1:
                continue
            for zz in range(hi, z + 1):
                for k in range(N_LAW):
                    m = math.inf
                    for i in range(W):
                        m = min(m, S[zz, N_LAW * i + k])
                    lawmin[zz, k] = m
            hi = max(hi, z + 1)
            for k in range(N_LAW):
                g1 = R[dz, k]
                if g1 == 0.0:
                    continue
                g0 = lawmin[z, k]
                for j in range(a, r):
                    g0 += rt[j - a] * R[z - j, k]
                if g0 < abs(g1) * T:
                    tmin, tmax = _bound(g0, g1, tmin, tmax)
                    T = tmax if tmax > -tmin else -tmin
        rt[r - a] = 0.0
        if not (tmax > tmin and math.isfinite(tmax - tmin)):
            stuck += 1
            continue
        t = chord_point(tmin, tmax, overrelax, rng)
        rt[r - a] = t
        tsum += abs(t)
        for i in range(W):
            u[r, i] += t
    for z in range(a, D):
        for k in range(N_LAW):
            acc[k] = 0.0
        for j in range(a, min(b, z + 1)):
            for k in range(N_LAW):
                acc[k] += rt[j - a] * R[z - j, k]
        m = math.inf
        for i in range(W):
            mb = math.inf
            for k in range(N_LAW):
                x = S[z, N_LAW * i + k] + acc[k]
                S[z, N_LAW * i + k] = x
                mb = min(mb, x)
            mbead[z, i] = mb
            m = min(m, mb)
        mrow[z] = m
    suffix_min(mrow, a, smin)
    return stuck


@numba.njit(cache=True)
def sheared_of_p(mask, ul, ur, lid, w, coef, shear, p, u):
    """The sheared coordinates ``u = p - s`` (:func:`forward_sheared`) of the network with free parameters ``p``.

    :func:`forward_sheared` of ``u`` gives ``p`` back (up to rounding).  Writes ``u``.
    """
    D, W = mask.shape
    q1 = np.zeros((D, W))
    q2 = np.zeros((D, W))
    s1 = np.zeros((D, W))
    s2 = np.zeros((D, W))
    lam, kern = shear
    fitted = kern.shape[1] > 0
    sh = np.zeros(W)
    for z in range(D):
        if fitted:
            _row_shift(kern, q1, q2, s1, s2, z, sh)
        for i in range(W):
            u[z, i] = 0.0
            if not mask[z, i]:
                continue
            Q1, Q2, S1, S2 = K.incoming(ul, ur, lid, q1, q2, s1, s2, z, i)
            v1, v2 = K.bead_base(coef, z, i, Q1, Q2, S1, S2, w)
            x = p[z, i]
            u[z, i] = x - (sh[i] if fitted else lam * (v1 + v2))
            x1, x2 = vertex_split(S1 + S2, x)
            q1[z, i], q2[z, i] = K.bead_shift(coef, z, i, v1, v2, x)
            s1[z, i] = x1
            s2[z, i] = x2


@numba.njit(cache=True)
def law_slacks(coef, f, z_from, S, mbead, mrow):
    """The law rows of every bead of rows ``z_from`` and below, ``S[z, N_LAW i + k]``, their bead and row minima."""
    _, q1, q2, s1, s2 = f
    D, W = q1.shape
    a1, b1, a2, b2 = coef[0], coef[1], coef[2], coef[3]
    for z in range(z_from, D):
        m = math.inf
        for i in range(W):
            x1, x2, y1, y2 = q1[z, i], q2[z, i], s1[z, i], s2[z, i]
            g = (y1 - a1 * x1, b1 * x1 - y1, y2 - a2 * x2, b2 * x2 - y2, x1, x2)
            mb = math.inf
            for k in range(N_LAW):
                S[z, N_LAW * i + k] = g[k]
                mb = min(mb, g[k])
            mbead[z, i] = mb
            m = min(m, mb)
        mrow[z] = m


@numba.njit(cache=True)
def _bead_now(G, z, i, src, lz, li, lt, n0, n1, W, out):
    # the law values src[z] of bead (z, i) with the logged moves n0 .. n1-1 (all at rows <= z) added,
    # written to out[z] (src may be out); returns their minimum
    b = N_LAW * i
    x0, x1, x2, x3, x4, x5 = src[z, b], src[z, b + 1], src[z, b + 2], src[z, b + 3], src[z, b + 4], src[z, b + 5]
    for k in range(n0, n1):
        t = lt[k]
        g = G[z - lz[k]]
        o = N_LAW * (W - li[k]) + b
        x0 += t * g[o]
        x1 += t * g[o + 1]
        x2 += t * g[o + 2]
        x3 += t * g[o + 3]
        x4 += t * g[o + 4]
        x5 += t * g[o + 5]
    out[z, b], out[z, b + 1], out[z, b + 2], out[z, b + 3], out[z, b + 4], out[z, b + 5] = x0, x1, x2, x3, x4, x5
    return min(min(min(x0, x1), min(x2, x3)), min(x4, x5))


@numba.njit(cache=True)
def _sweep_group(a, b, tables, blocks, vals, cache, log, far, u, rng, overrelax):
    # the coordinate moves of the rows a .. b-1 of table_sweep; returns the stuck moves
    G, tail, gbead, rtab, ftab = tables
    lam, CE, AV, OM, P, cls, weight, wce, env, kap, rinv = ftab
    rows, first, bz, bi, near = blocks
    S, mbead, mrow, smin, hmin = vals
    lz, li, lt = log
    C, cmin, cn, ccts, cg, gid = cache
    g = gid[0]
    AVn, ce, nrm, vs = far
    D, W = mbead.shape
    c1 = 1.0 + CERT_MARGIN
    floor = env[1]
    stuck = 0
    nlog = 0
    tsum = 0.0
    ce[:, :] = 0.0
    nrm[:] = 0.0
    for r in range(a, b):
        # the modes serve the sync of row r + near and the bound of the deep rows (none with no
        # row that deep); in a group of one row they add nothing to sum |t| tail (the row's own
        # moves enter them by the triangle inequality), so the bound is that alone
        far_on = r + near < D
        use_far = far_on and b - a > 1
        if far_on and r > a:
            _far_down(lam, ce, cls, weight, nrm)
        nrow = nlog
        rs = 1.0 / rinv[r - a]  # rho^(r - a)
        j0 = first[r]
        m = first[r + 1] - j0
        for _ in range(m):
            j = j0 + int(rng.random() * m)
            if j >= j0 + m:
                j = j0 + m - 1
            z0 = bz[j]
            i0 = bi[j]
            o = W - i0
            env_ok = use_far and nrm[0] / W <= 0.5 * FAR_ENV_ABS
            tmin = -math.inf
            tmax = math.inf
            T = math.inf
            for z in range(z0, D):
                dz = z - z0
                dd = max(z - r, 0)
                lim = T * tail[dz] * c1
                deep = dd >= near
                lag = 0.0  # the rows above r + near are exact
                # the stop tests can pass only if smin[z] >= lim or hmin[z] rs >= T kap[dd]
                # (lag >= 0): only then, or in the deep rows, is the block's moves' bound needed
                ev = env_ok and lim < math.inf and hmin[z] * rs >= T * kap[dd] * c1  # (tail = inf: every row)
                if deep or ev or smin[z] >= lim:
                    lag = tsum * tail[dd]
                    lag0 = lag
                    fb = math.inf
                    if use_far:
                        pd = P[dd]
                        fb = FAR_SLACK * lag
                        for k in range(1, N_FAR_CLASS):
                            fb += pd[k] * nrm[k]
                        lag0 = min(fb + pd[0] * nrm[0], lag)
                    if smin[z] - lag0 * c1 >= lim:
                        break
                    # the envelope: every row z' >= z has room for its own distance d' if
                    # mrow[z'] - eps >= (lagE + T kap[dd]) rho^d' (table_sweep); hmin tests them all
                    if ev and (T + tsum) * floor <= 0.5 * FAR_ENV_ABS:
                        if hmin[z] * rs >= (min(fb * rinv[dd], tsum * kap[dd]) + T * kap[dd]) * c1:
                            break
                    lag = lag0 * c1 if deep else 0.0
                if mrow[z] - lag >= lim:
                    continue
                grow = G[dz]
                gb = gbead[dz]
                for i in range(W):
                    gi = gb[o + i]
                    # a bead the move does not reach (a zero response: the moved row but the
                    # moved bead, the columns outside the cone) cannot bound the chord
                    if gi <= 0.0 or mbead[z, i] - lag >= T * gi * c1:
                        continue
                    src = S
                    if deep:  # a row lacking the block's moves: its values from the cache or the log
                        if cg[z, i] == g:
                            if cmin[z, i] - (tsum - ccts[z, i]) * tail[dd] * c1 >= T * gi * c1:
                                continue
                            cmin[z, i] = _bead_now(G, z, i, C, lz, li, lt, cn[z, i], nlog, W, C)
                        else:
                            cmin[z, i] = _bead_now(G, z, i, S, lz, li, lt, 0, nlog, W, C)
                            cg[z, i] = g
                        cn[z, i] = nlog
                        ccts[z, i] = tsum
                        src = C
                    base = N_LAW * i
                    for k in range(N_LAW):
                        g0 = src[z, base + k]
                        g1 = grow[N_LAW * o + base + k]
                        if g0 < abs(g1) * T:
                            tmin, tmax = _bound(g0, g1, tmin, tmax)
                            T = tmax if tmax > -tmin else -tmin
            if not (tmax > tmin and math.isfinite(tmax - tmin)):
                stuck += 1
                continue
            t = chord_point(tmin, tmax, overrelax, rng)
            u[z0, i0] += t
            _near_update(G, z0, i0, t, min(z0 + near, D), S, mbead, mrow)
            lz[nlog] = z0
            li[nlog] = i0
            lt[nlog] = t
            nlog += 1
            tsum += abs(t)
            if use_far:
                for k in range(N_FAR_CLASS):  # the row's moves: by the triangle inequality until its end
                    nrm[k] += abs(t) * wce[k]
        if far_on and r < b - 1:  # after the group's last row nothing reads row r + near before the recomputation
            _far_row(ce, CE, OM, li, lt, nrow, nlog)
            _far_sync(AVn, ce, OM, r + near, S, mbead, mrow, vs)
    return stuck


@numba.njit(cache=True)
def table_sweep(grid, coef, tables, blocks, move, rng, u, f, work):
    """One sweep of exact coordinate moves over a regular cyclic slab, row by row; returns the stuck moves.

    ``blocks = (rows, first, bz, bi, near)``: the beads of row ``r`` are ``(bz[j], bi[j])``
    for ``first[r] <= j < first[r+1]``; each row gets as many moves as it has beads,
    each on one of its beads drawn uniformly, on the exact chord of the line in the
    whole polytope; after each group of rows ``rows[k] .. rows[k+1] - 1`` the network
    is recomputed from ``u`` from the group down (:func:`forward_sheared`).

    Law values ``S`` within a group: a move's change is added at once to the ``near``
    rows from its own (a contiguous slice of the table per row, :func:`_near_update`),
    and when a row ``r`` has had its moves, the change of all the group's moves so far
    is added to row ``r + near`` at once, from their eigen-coordinates
    (:func:`far_tables`, :func:`_far_sync`); later moves reach that row through their
    near field.  So while the moves of row ``r`` are made, the rows above ``r + near``
    are exact and the deeper rows lack exactly the group's moves so far, which are
    logged (row, column, ``t``).  A move that needs the law values of a bead of such a
    row adds them from the log (:func:`_bead_now`) into a cache ``C``, which later
    moves continue from, leaving ``S`` as it is.

    A move walks the rows of its cone keeping the chord so far, ``T = max(-tmin,
    tmax)``.  The group's moves so far can have changed a law of a row ``d`` rows
    below ``r`` or deeper by at most ``lag(d)``, the smaller of ``sum |t| tail[d]``
    and the bound in eigen-coordinates of :func:`far_tables` (plus
    :data:`FAR_SLACK` of the former; the current row's own moves enter it by the
    triangle inequality until the row ends, when its coordinates are updated).  The
    walk of one group is :func:`_sweep_group`.  A bead whose smallest law value (less ``lag``
    in the deep rows, or its cached value less what the moves since can have changed)
    is at least ``T`` times its largest response (``bead``) cannot shorten the chord
    (the skip test of :func:`_bead_bounds`); a row is passed over when the same holds
    for its smallest value and ``tail[z - z0]``, and the walk stops where the suffix
    minimum ``smin`` of the law values at the start of the group, less ``lag``, is
    at least ``T tail[z - z0]``, or where every row below has room for its own
    distance: beyond ``d = z - r``, ``lag(d') <= L rho^d'`` and ``tail[d'] <= kap[d]
    rho^d'`` (:func:`far_tables`, to :data:`FAR_ENV_ABS`), so a row ``z'`` whose
    smallest value at the start of the group is at least ``(L + T kap[d])
    rho^(z' - r)`` cannot bound the chord, and the suffix minimum of ``mrow[z']
    rho^-(z' - a)`` (``hmin``, at the start of the group ``a``) tests them all at
    once.  So the chord is the one the law-by-law walk of the
    whole cone gives (:mod:`granlp.samplers.uniform`, "Engines of the coordinate
    moves"), and which rows are passed over changes no value the chain reads;
    ``t`` is drawn on it by :func:`chord_point` (``move = (shear, overrelax)``).
    With ``near = 0`` no row is exact: every value read comes from the log.

    ``u`` is the state, ``f = (p, q1, q2, s1, s2)`` its network (exact on entry and
    on exit); ``work`` as made by :func:`table_start`.
    """
    mask, ul, ur, cyclic, lid, w = grid
    rtab, ftab = tables[3], tables[4]
    rows, near = blocks[0], blocks[4]
    S, mbead, mrow, smin, lz, li, lt, cache = work
    shear, overrelax = move
    D, W = mask.shape
    stuck = 0
    scratch = (np.zeros(D), np.empty((D, N_LAW)), np.zeros(N_LAW))  # of row_moves
    far = (_far_sync_map(ftab[0], ftab[2], near), np.zeros((W, 4), dtype=np.complex128), np.zeros(N_FAR_CLASS),
           np.zeros((W, N_LAW), dtype=np.complex128))
    hmin = np.empty(D)
    for blk in range(rows.shape[0] - 1):
        a = rows[blk]
        if rtab[0].shape[0] > 0:
            stuck += row_moves(rtab, a, rows[blk + 1], S, (mbead, mrow, smin), u, overrelax, rng, scratch)
        if rows[blk + 1] - a > 1:  # (a group of one row uses sum |t| tail alone: _sweep_group)
            _envelope_min(mrow, a, ftab[10], FAR_ENV_ABS, hmin)
        cache[5][0] += 1
        stuck += _sweep_group(a, rows[blk + 1], tables, blocks, (S, mbead, mrow, smin, hmin), cache, (lz, li, lt),
                              far, u, rng, overrelax)
        forward_sheared(mask, ul, ur, lid, w, coef, shear, u, a, f)
        law_slacks(coef, f, a, S, mbead, mrow)
        suffix_min(mrow, a, smin)
    # the suffix minima of the rows above the last group predate the later groups' moves
    suffix_min(mrow, 0, smin)
    return stuck


@numba.njit(cache=True, inline="always")
def _near_update(G, z0, i0, t, z1, S, mbead, mrow):
    # add the move t at (z0, i0) to the law values of the rows z0 .. z1-1, with their bead and row minima
    W = mbead.shape[1]
    L = N_LAW * W
    o = N_LAW * (W - i0)
    for z in range(z0, z1):
        g = G[z - z0, o:o + L]
        row = S[z]
        for j in range(L):  # contiguous slices indexed by the loop variable: vectorised
            row[j] += t * g[j]
        m = math.inf
        for i in range(W):
            b = N_LAW * i
            mb = min(min(min(row[b], row[b + 1]), min(row[b + 2], row[b + 3])), min(row[b + 4], row[b + 5]))
            mbead[z, i] = mb
            m = min(m, mb)
        mrow[z] = m


@numba.njit(cache=True)
def suffix_min(mrow, z_from, smin):
    """``smin[z] = min(mrow[z:])`` for the rows ``z >= z_from``."""
    m = math.inf
    for z in range(mrow.shape[0] - 1, z_from - 1, -1):
        m = min(m, mrow[z])
        smin[z] = m


@numba.njit(cache=True)
def table_start(grid, coef, shear, blocks, u):
    """The exact network ``f = (p, q1, q2, s1, s2)`` of the sheared state ``u`` and the work arrays of :func:`table_sweep`.

    ``work = (S, mbead, mrow, smin, lz, li, lt, cache)``: the law values of ``f`` with
    their bead and row minima (:func:`law_slacks`) and suffix minima
    (:func:`suffix_min`), the move log (row, column, ``t``), as long as the largest
    group's moves, and the cache of the deep rows' law values ``(C, cmin, cn, ccts,
    cg, gid)``: values, their minimum per bead, the log length and ``sum |t|`` they
    include, the group they belong to, and the current group's number.
    """
    mask, ul, ur, cyclic, lid, w = grid
    rows, first, bz, bi, near = blocks
    D, W = mask.shape
    f = (np.zeros((D, W)), np.zeros((D, W)), np.zeros((D, W)), np.zeros((D, W)), np.zeros((D, W)))
    mlog = 1
    for k in range(rows.shape[0] - 1):
        mlog = max(mlog, first[rows[k + 1]] - first[rows[k]])
    cache = (np.zeros((D, N_LAW * W)), np.zeros((D, W)), np.zeros((D, W), dtype=np.int64), np.zeros((D, W)),
             np.full((D, W), -1, dtype=np.int64), np.zeros(1, dtype=np.int64))
    work = (np.zeros((D, N_LAW * W)), np.zeros((D, W)), np.zeros(D), np.full(D, math.inf),
            np.zeros(mlog, dtype=np.int64), np.zeros(mlog, dtype=np.int64), np.zeros(mlog), cache)
    forward_sheared(mask, ul, ur, lid, w, coef, shear, u, 0, f)
    law_slacks(coef, f, 0, work[0], work[1], work[2])
    suffix_min(work[2], 0, work[3])
    return f, work


@numba.njit(cache=True)
def table_chain(grid, coef, tables, blocks, move, rng, u, counts, out_p):
    """A chain of :func:`table_sweep` sweeps from the sheared state ``u`` (in place).

    ``move = (shear, overrelax)``: the shear of the coordinates (:func:`forward_sheared`) and the probability of
    a reflected move (:func:`chord_point`).  ``counts = (n_burn, n_keep, thin)`` in
    sweeps; ``out_p[k]`` receives the ``p`` of the ``k``-th stored state.  Returns
    ``(stuck moves, p at the end)``.
    """
    n_burn, n_keep, thin = counts
    f, work = table_start(grid, coef, move[0], blocks, u)
    stuck = 0
    kept = 0
    for sweep in range(n_burn + n_keep * thin):
        stuck += table_sweep(grid, coef, tables, blocks, move, rng, u, f, work)
        if sweep >= n_burn and (sweep - n_burn + 1) % thin == 0:
            out_p[kept] = f[0]
            kept += 1
    return stuck, f[0].copy()
