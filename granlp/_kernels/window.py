"""The exact sampler's one-layer window, written once (see :mod:`granlp.samplers._propagate`).

Given layer ``z - 1`` complete, every bead ``(z, j)`` has its ``p_j`` in a box
``[lo_j, hi_j]`` (eq. 5 and the contact law), and on the regular lattice bead
``(z+1, j)`` has a non-empty interval exactly when ``p_j - p_{j+1}`` lies in an
interval: the layer is a chain (a cycle for the slab) of difference constraints plus
a box per variable.  The pieces every window kernel needs are here, once:

:func:`layer_boxes`
    The boxes of a layer from what its beads receive (the lattice's
    incoming-force lookup and the bead physics of :mod:`granlp._kernels`; regular or
    per-contact angles, chosen at compile time).
:func:`differences`
    The difference constraints layer ``z + 1`` imposes on layer ``z`` (regular
    lattice), with :func:`cycle_dead` their sum round the cycle.
:func:`relax`, :func:`pin`
    Full relaxation laps (tight bounds, Bellman-Ford on a cycle) and the
    propagation of one fixed ``p`` outwards.
:func:`position`, :func:`layer_order`
    The visiting order of a layer.
:func:`take`, :func:`uniform`, :func:`clip_resume`, :func:`write_layer`
    A bead's ``p`` (given or drawn), a draw, the override of a resumed bead, the
    layer's forces once its ``p`` are drawn.

A layer's state is one array ``ch`` of shape ``(N_CHAIN, width)`` (:func:`new_chain`)
whose rows are named by :data:`LO` ... :data:`S2`.  Effort records are int64 arrays
indexed by :class:`Effort`.

Speed: these functions branch around their array reads, so numba's reference counting of
their array arguments would cost more than their work (measured: a relaxation
round called with the lattice and window records took 4 times its own work).  They
are therefore inlined (``inline="always"``) into kernel cores compiled without
reference counting (``_nrt=False``): a core allocates nothing, its caller allocates
the work arrays once per call.  Only :func:`new_chain` allocates.
"""

from enum import IntEnum
import math

import numba
import numpy as np

from ..equations import vertex_charges, vertex_split
from . import bead_base, bead_interval, bead_shift, bead_slopes, incoming, received

__all__ = [
    "OK", "DEAD_END", "NEED_LP", "Effort", "EFFORT_FIELDS", "CERT_EFFORT_FIELDS",
    "LO", "HI", "SG", "V1", "V2", "KP", "ELO", "EHI", "EDGE", "S1", "S2", "N_CHAIN",
    "new_chain", "sigma_interval", "layer_boxes", "crossed", "differences", "cycle_dead", "relax", "pin",
    "position", "layer_order", "uniform", "clip_resume", "take", "write_layer",
]

#: Status returned by the window kernels: the layers are drawn; the window system of
#: a layer is infeasible; the two-layer certificate of a bead failed (an LP decides).
OK, DEAD_END, NEED_LP = 0, 1, 2


class Effort(IntEnum):
    """Fields of a window kernel's ``effort`` record (an int64 array indexed by them)."""

    #: ``p`` values drawn.
    DRAWS = 0
    #: Full relaxation laps, row-propagation sweeps, interval-consistency laps.
    SWEEPS = 1
    #: Incremental propagation steps (constraint updates on per-contact angles).
    STEPS = 2
    #: Dead ends met.
    DEAD_ENDS = 3
    #: Two-layer certificates tried (certify kernel only).
    CERTIFICATES = 4
    #: Two-layer certificates that failed (certify kernel only).
    UNCERTIFIED = 5


#: Names of the fields of the window kernel's effort record, in order.
EFFORT_FIELDS = tuple(f.name.lower() for f in Effort if f <= Effort.DEAD_ENDS)
#: Names of the fields of the certify kernel's effort record, in order.
CERT_EFFORT_FIELDS = tuple(f.name.lower() for f in Effort)

#: Rows of a layer's state ``ch``: the bounds of each ``p``, what the bead received
#: (``Sigma``), its ``q1, q2`` at ``p = 0`` and their slope ``kappa``, the difference
#: constraint to the next bead ``ELO <= p_j - p_{j+1} <= EHI`` (``EDGE`` 1.0 where it
#: exists), and the ``s1, s2`` of a completion.
LO, HI, SG, V1, V2, KP, ELO, EHI, EDGE, S1, S2 = range(11)
N_CHAIN = 11


@numba.njit(cache=True)
def new_chain(W):
    """A layer state ``ch`` of ``W`` beads, shape ``(N_CHAIN, W)``, no edges."""
    return np.zeros((N_CHAIN, W))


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


@numba.njit(cache=True, inline="always")
def layer_boxes(lat, z, q1, q2, s1, s2, ch):
    """The box of every bead of layer ``z``, into ``ch``; returns the layer's load scale.

    Parameters
    ----------
    lat : Lattice
        The lattice record (:func:`granlp._kernels.lattice`; any record with its
        fields ``mask, ul, ur, cyclic, lid, w, coef, slopes``); its ``coef`` chooses
        the physics (compact 60 degree slopes or per-contact table).
    z : int
        The layer; ``q1, q2, s1, s2`` (depth-by-width arrays, or any arrays indexed
        like the record's neighbours) hold what it receives in row ``z - 1`` (the lid
        in the top row).
    ch : numpy.ndarray, shape (N_CHAIN, width)
        Receives ``SG`` (``Sigma``), ``V1, V2`` (``q`` at ``p = 0``), ``KP``
        (``kappa``) and the bounds ``LO, HI`` of each bead's ``p`` (units of the
        bead weight).

    Returns
    -------
    float
        ``1 + mean vertical load received per bead``, the scale of the tolerances.
    """
    mask, ul, ur, lid, w, coef, slopes = lat.mask, lat.ul, lat.ur, lat.lid, lat.w, lat.coef, lat.slopes
    load = 0.0
    nb = 0
    for i in range(mask.shape[1]):
        if not mask[z, i]:
            continue
        Q1, Q2, T1, T2 = incoming(ul, ur, lid, q1, q2, s1, s2, z, i)
        Sigma = T1 + T2
        v1, v2 = bead_base(coef, z, i, Q1, Q2, T1, T2, w)
        lo, hi = bead_interval(coef, slopes, z, i, v1, v2, Sigma)
        kap, _ = bead_shift(coef, z, i, 0.0, 0.0, 1.0)
        ch[SG, i] = Sigma
        ch[V1, i] = v1
        ch[V2, i] = v2
        ch[KP, i] = kap
        ch[LO, i] = lo
        ch[HI, i] = hi
        load += Q1 + Q2 + w
        nb += 1
    return 1.0 + load / max(nb, 1)


@numba.njit(cache=True, inline="always")
def crossed(mask, z, ch, tol):
    """Whether some bead of layer ``z`` has crossed bounds (``LO > HI + tol``)."""
    dead = False
    for i in range(mask.shape[1]):
        if mask[z, i] and ch[LO, i] > ch[HI, i] + tol:
            dead = True
    return dead


@numba.njit(cache=True, inline="always")
def differences(lat, z, ch, tol):
    """The constraints of layer ``z + 1`` on layer ``z`` (regular lattice), into ``ch``.

    Bead ``(z+1, m)`` receives ``Q1 = q1(z, a)``, ``Q2 = q2(z, b)`` (fixed) and
    ``Sigma' = s1(z, a) + s2(z, b)``; its interval is non-empty iff ``Sigma'`` lies in
    :func:`sigma_interval`: a difference constraint on ``p_a - p_b`` (row ``ELO,
    EHI, EDGE`` of bead ``a``) or, with one upper neighbour, a bound on its ``p``
    (``LO, HI`` tightened).  Needs ``z + 1 < depth``; ``ch`` holds layer ``z``'s
    boxes (:func:`layer_boxes`).

    Returns
    -------
    dead, closed : bool, bool
        ``dead``: some constraint is empty.  ``closed``: every bead of layer ``z + 1``
        links two beads and the lattice is cyclic (the constraints form a cycle).
    """
    mask, ul, ur, w, slopes = lat.mask, lat.ul, lat.ur, lat.w, lat.slopes
    W = mask.shape[1]
    for j in range(W):
        ch[EDGE, j] = 0.0
    dead = False
    closed = lat.cyclic
    # layer z seen as one row of forces received by layer z + 1
    ulz = ul[z:z + 2]
    urz = ur[z:z + 2]
    cq1 = ch[V1:V1 + 1]
    cq2 = ch[V2:V2 + 1]
    cs = ch[SG:SG + 1]
    for m in range(W):
        if not mask[z + 1, m]:
            closed = False
            continue
        a = ul[z + 1, m]
        b = ur[z + 1, m]
        Q1, Q2, Sa, Sb = received(ulz, urz, cq1, cq2, cs, cs, 1, m)
        a1, b1, a2, b2 = bead_slopes(slopes, z + 1, m)
        sl, sh = sigma_interval(Q1, Q2, w, a1, b1, a2, b2)
        if a >= 0 and b >= 0:
            ch[EDGE, a] = 1.0
            ch[ELO, a] = 2.0 * sl - Sa - Sb
            ch[EHI, a] = 2.0 * sh - Sa - Sb
            if ch[ELO, a] > ch[EHI, a] + tol:
                dead = True
        else:
            closed = False
            if a >= 0:
                x = 2.0 * sl - Sa
                if x > ch[LO, a]:
                    ch[LO, a] = x
                x = 2.0 * sh - Sa
                if x < ch[HI, a]:
                    ch[HI, a] = x
            elif b >= 0:
                x = Sb - 2.0 * sh
                if x > ch[LO, b]:
                    ch[LO, b] = x
                x = Sb - 2.0 * sl
                if x < ch[HI, b]:
                    ch[HI, b] = x
            elif sl > tol or sh < -tol:
                dead = True
    return dead, closed


@numba.njit(cache=True, inline="always")
def cycle_dead(ch, tol):
    """Whether the differences round a closed cycle cannot sum to 0 (an empty system)."""
    W = ch.shape[1]
    tl = 0.0
    th = 0.0
    for j in range(W):
        tl += ch[ELO, j]
        th += ch[EHI, j]
    return tl > tol * W or th < -tol * W


@numba.njit(cache=True, inline="always")
def relax(ch, laps):
    """Tight bounds of the chain: ``laps`` relaxation laps each way (2 on a cycle, 1 on a path)."""
    W = ch.shape[1]
    for rep in range(laps):
        for j in range(W):
            if ch[EDGE, j] != 0.0:
                k = j + 1
                if k == W:
                    k = 0
                x = ch[LO, j] - ch[EHI, j]
                if x > ch[LO, k]:
                    ch[LO, k] = x
                x = ch[HI, j] - ch[ELO, j]
                if x < ch[HI, k]:
                    ch[HI, k] = x
    for rep in range(laps):
        for j in range(W - 1, -1, -1):
            if ch[EDGE, j] != 0.0:
                k = j + 1
                if k == W:
                    k = 0
                x = ch[LO, k] + ch[ELO, j]
                if x > ch[LO, j]:
                    ch[LO, j] = x
                x = ch[HI, k] + ch[EHI, j]
                if x < ch[HI, j]:
                    ch[HI, j] = x


@numba.njit(cache=True, inline="always")
def _walk(ch, j0, step):
    """Propagate the bounds of bead ``j0`` along the chain in direction ``step`` until nothing changes.

    Forwards (``step = 1``) the edge of ``j`` gives ``p_{j+1} in [LO_j - EHI_j,
    HI_j - ELO_j]``, backwards the edge of ``j - 1`` gives ``p_{j-1} in [LO_j +
    ELO_{j-1}, HI_j + EHI_{j-1}]``.  Returns the steps made (edges looked at).
    """
    W = ch.shape[1]
    back = step < 0
    steps = 0
    j = j0
    for t in range(W - 1):
        k = j + step
        if k == W:
            k = 0
        elif k < 0:
            k = W - 1
        e = k if back else j
        if ch[EDGE, e] == 0.0:
            break
        dlo = ch[ELO, e]
        dhi = ch[EHI, e]
        nl = ch[LO, j] + (dlo if back else -dhi)
        nu = ch[HI, j] + (dhi if back else -dlo)
        moved = False
        if nl > ch[LO, k]:
            ch[LO, k] = nl
            moved = True
        if nu < ch[HI, k]:
            ch[HI, k] = nu
            moved = True
        steps += 1
        if not moved:
            break
        j = k
    return steps


@numba.njit(cache=True, inline="always")
def pin(ch, j0):
    """Propagate the bounds of bead ``j0`` (just fixed) outwards, both ways, until nothing changes.

    Returns the number of propagation steps (edges looked at).
    """
    return _walk(ch, j0, 1) + _walk(ch, j0, -1)


@numba.njit(cache=True, inline="always")
def position(first, step, kk, W):
    """Column of the ``kk``-th position of a layer's visiting order (from ``first``, ``step`` = +1 or -1, round)."""
    return (first + step * kk) % W


@numba.njit(cache=True, inline="always")
def layer_order(mask, z, start, direction, order):
    """The beads of layer ``z`` in visiting order, into ``order``; returns their number."""
    W = mask.shape[1]
    n = 0
    for kk in range(W):
        i = position(start[z], direction[z], kk, W)
        if mask[z, i]:
            order[n] = i
            n += 1
    return n


@numba.njit(cache=True, inline="always")
def uniform(lo, hi, rng):
    """A ``p`` uniform in ``[lo, hi]`` (the midpoint when the interval is a point or crossed)."""
    if hi > lo:
        return lo + (hi - lo) * rng.random()
    return 0.5 * (lo + hi)


@numba.njit(cache=True, inline="always")
def clip_resume(lo, hi, resume):
    """``[lo, hi]`` intersected with a resumed bead's override ``resume = (k, lo, hi)``."""
    if resume[1] > lo:
        lo = resume[1]
    if resume[2] < hi:
        hi = resume[2]
    return lo, hi


@numba.njit(cache=True, inline="always")
def write_layer(lat, z, ch, q1, q2, s1, s2, p):
    """The forces of layer ``z`` from its drawn ``p`` (``q`` by the bead physics, eq. 5; ``s`` split)."""
    mask, coef = lat.mask, lat.coef
    for i in range(mask.shape[1]):
        if mask[z, i]:
            pv = p[z, i]
            x1, x2 = vertex_split(ch[SG, i], pv)
            u1, u2 = bead_shift(coef, z, i, ch[V1, i], ch[V2, i], pv)
            q1[z, i] = u1
            q2[z, i] = u2
            s1[z, i] = x1
            s2[z, i] = x2


@numba.njit(cache=True, inline="always")
def take(lo, hi, pos, resumed, resume, given, p_given, rng):
    """The ``p`` of the bead at visiting position ``pos`` and the interval it is taken in.

    Parameters
    ----------
    lo, hi : float
        The bead's window interval.
    pos : int
        Its position among the layer's beads in visiting order.
    resumed : bool
        Whether this is the layer a kernel call resumes (its first layer).
    resume : (int, float, float)
        ``(k, lo, hi)``: in the resumed layer, the first ``k`` beads are given and the
        next is drawn in its interval intersected with ``[lo, hi]``.
    given : bool
        Every ``p`` is given (a replayed history).
    p_given : float
        The bead's given ``p``.
    rng : numpy.random.Generator

    Returns
    -------
    p, lo, hi : float
        The value and the interval (override applied).
    drawn : bool
        False when the value is the given one.
    """
    if resumed and pos == resume[0]:
        lo, hi = clip_resume(lo, hi, resume)
    if given or (resumed and pos < resume[0]):
        return p_given, lo, hi, False
    return uniform(lo, hi, rng), lo, hi, True
