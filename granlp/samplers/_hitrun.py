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
:func:`coordinate_step`
    Coordinate hit-and-run on one bead: the response lives in the bead's downstream
    cone only (rows ``z0 + j``, columns ``i0 - j .. i0``), cost = size of the cone.
:func:`run_chain`
    Burn-in, thinning and periodic recomputation of the forces from ``p`` (so that
    rounding does not accumulate in the incremental updates).
:func:`frictionless_kernel`
    The frictionless (``mu = 0``) network of a piling with per-contact angles.
"""

import math

import numba
import numpy as np
from numba.extending import overload

from .. import _kernels as K
from ..equations import N_VCOEF, vertex_split

__all__ = ["forward", "min_slack", "hitrun_step", "coordinate_step", "run_chain", "chain_kernel", "frictionless_kernel",
           "bead_coefficients", "N_COEF", "HITRUN", "COORDINATE", "MIXED"]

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
def hitrun_step(mask, ul, ur, coef, scale, lam, rng, f, d):
    """One full-direction hit-and-run step; returns the chord length ``tmax - tmin``.

    ``f = (p, q1, q2, s1, s2)`` is the state (updated in place), ``d = (dp, d1, d2,
    e1, e2)`` the work arrays of the direction and its response.

    ``dp = scale * N(0, 1) + lam dC`` on every bead (``scale``: the rescaling of the
    coordinates, ``lam``: their shear, see :func:`run_chain`), response
    ``(d1, d2, e1, e2) = (dq1, dq2, ds1, ds2)`` computed (``dq1 = dv1 + kappa dp``)
    and bounded in the same pass, then ``t`` uniform on the chord.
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
    t = tmin + (tmax - tmin) * rng.random()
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
def coordinate_step(mask, ul, ur, cyclic, coef, lam, z0, i0, rng, f, d):
    """Coordinate hit-and-run on bead ``(z0, i0)``; returns the chord length.

    ``f = (p, q1, q2, s1, s2)`` is the state (updated in place), ``d = (dp, d1, d2,
    e1, e2)`` the work arrays of the response.

    ``du = 1`` at that bead: its own ``dp = 1``, ``ds1 = 1/2, ds2 = -1/2``,
    ``dq1 = kappa, dq2 = -kappa`` (0 on the regular lattice); below it
    ``dp = lam dC`` (see :func:`run_chain`).  The response below it lives in its
    downstream cone, rows ``z0 + j`` and columns ``i0 - j .. i0`` (lower-right of
    ``(z, i)`` is ``(z+1, i)``, lower-left ``(z+1, i-1)``).  The response arrays must
    be zero on entry; they are zero again on exit.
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
        t = tmin + (tmax - tmin) * rng.random()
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
              p, n_burn, n_keep, thin, refresh, out_p):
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

    Returns
    -------
    int
        Number of steps with a zero-length chord (a stuck step; 0 in a healthy run).
    """
    return chain_kernel((mask, ul, ur, bool(cyclic), lid, float(w)), coef, scale, float(lam), (beads_z, beads_i),
                        int(kind), rng, p, (int(n_burn), int(n_keep), int(thin), int(refresh)), out_p)


@numba.njit(cache=True)
def chain_kernel(grid, coef, scale, lam, beads, kind, rng, p, counts, out_p):
    """Compiled engine of :func:`run_chain`.

    ``grid = (mask, ul, ur, cyclic, lid, w)``, ``beads = (beads_z, beads_i)``,
    ``counts = (n_burn, n_keep, thin, refresh)``; the rest as in :func:`run_chain`.
    """
    mask, ul, ur, cyclic, lid, w = grid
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
            L = hitrun_step(mask, ul, ur, coef, scale, lam, rng, f, d)
            # hitrun_step leaves (d, e) filled: clear them for the coordinate kernel
            if kind == MIXED:
                for a in d:
                    a[:] = 0.0
        else:
            k = int(rng.random() * nb)
            if k >= nb:
                k = nb - 1
            L = coordinate_step(mask, ul, ur, cyclic, coef, lam, beads_z[k], beads_i[k], rng, f, d)
        if L <= 0.0:
            stuck += 1
        if (step + 1) % refresh == 0:
            forward(mask, ul, ur, lid, w, coef, p, q1, q2, s1, s2)
        if step >= n_burn and (step - n_burn + 1) % thin == 0:
            out_p[kept] = p
            kept += 1
    return stuck
