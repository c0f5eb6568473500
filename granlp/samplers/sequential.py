"""The faithful random sequential builder of the paper (section 3).

Layer by layer, each layer visited from a random bead in a random direction
(going round the layer), every bead draws its free parameter ``p`` uniformly in the
interval allowed by the contact law given the beads above (eqs. 5-8, 12,
:func:`granlp.equations.p_interval`).  When an interval is empty the builder moves
back and redraws; the number of steps back grows with the number of failures and is
reset whenever the builder reaches a depth beyond the deepest reached so far.

Where the paper's text leaves room, and what granlp chose
-------------------------------------------------------
The paper says: "we move backwards (first in horizontal, then in vertical direction)
and try again new sets of p's chosen at random ... the number of steps we move
backwards for each failure case increases with the number of failures ... this
number is initialized each time the algorithm reaches a depth beyond the maximum
depth previously reached."  It does not say what a step is, how fast the number
grows, whether it is capped, or which beads are redrawn after a step back.

Two schedules share one engine (below):

``schedule="cone"`` (default)
    A bead's interval depends only on its two upper neighbours, and the beads of
    one layer are independent of each other given the layer above: moving back
    along the failing layer cannot change the failing bead's interval.  A step back
    is therefore a layer of the failing bead's *upstream cone*: after its ``nf``-th
    failure, bead (z, i) has the
    ``k = min(k_start + (nf - 1) // fails_per_step, k_max, z)`` layers above it
    redrawn, on the beads that can influence it — row ``z - j``, columns
    ``i ... i + j`` — together with every already drawn bead downstream of a
    redrawn one (its interval changed), row by row in each row's visiting order.
    "Horizontal then vertical": each step back widens the redrawn region by one
    bead horizontally and one layer vertically.

``schedule="literal"``
    The most literal reading: after the ``nf``-th failure, the last ``nf`` beads of
    the visiting sequence (back along the layer, then up into the previous layers)
    are redrawn, again with everything drawn downstream of them; no cap.

The counter ``nf`` and its reset ("initialized each time the algorithm reaches a
depth beyond the maximum depth previously reached"):

``local_reset=True`` (default)
    each bead counts its own failures; the count is reset when the builder gets
    past that bead, i.e. draws it successfully.  A failure met while repairing
    starts its own small repair instead of inheriting a large step.
``local_reset=False``
    one global counter, reset when a bead beyond the furthest position of the
    visiting sequence reached so far is drawn.

Measured (``scripts/schedule_study.py``, README): with a global counter the step
back grows with every failure met during a repair, the redrawn region becomes so
large that it almost never succeeds as a whole, and both readings stall for
mu >= 0.2 on 15-wide slabs; with the per-bead counter the cone schedule completes
every geometry of the paper (slabs 15 x 1000, 15 x 2000, 50 x 100, 25 x 100 and
the heap of base 101, mu = 0.1 ... 0.6) at 1.3 to 5.4 draws per bead.  It stalls
for mu >~ 0.9 (above the paper's range), where most draws soon lead to an open
contact; granlp's exact sampler is the tool there.

In both, all redrawing goes through the same invariant: a bead is either *drawn*
(its forces consistent with its current upper neighbours) or *pending*; the
builder always works on the topmost pending layer, so a network is complete
exactly when no bead is pending.  The visiting order within a layer affects only
which bead fails first (and hence what is redrawn), as in the paper.

Cost: every accepted draw and every failure counts against ``max_draws``; past it
the builder raises :class:`~granlp.BuilderStalledError` (nothing is silently
dropped).  Per network the builder records ``draws`` (accepted), ``failures``
(empty intervals met), ``deepest_backtrack`` (most layers moved back at once) and
``redrawn`` (draws that replaced an earlier one).
"""


import numba
import numpy as np

from .. import _kernels as K
from ..equations import vertex_split
from ..errors import BuilderStalledError, InvalidParameterError
from ..options import Option
from .base import IndependentSampler

__all__ = ["SequentialBuilder", "SCHEDULES"]

SCHEDULES = ("cone", "literal")
_CONE, _LITERAL = 0, 1

# indices of the effort record
_DRAWS, _FAILS, _DEEPEST, _REDRAWN, _STATUS, _ZDEEP = range(6)
_OK, _STALLED, _INFEASIBLE = 0, 1, 2


@numba.njit(cache=True)
def _next_column(i, step, W):
    """The column after ``i`` going round a layer of width ``W`` in direction ``step``."""
    i += step
    if i == W:
        return 0
    if i < 0:
        return W - 1
    return i


@numba.njit(cache=True)
def _cone_back(mask, cyclic, pending, z, i, kb):
    """Mark pending the ``kb`` layers of bead ``(z, i)``'s upstream cone; returns the top row."""
    W = mask.shape[1]
    for j in range(1, kb + 1):
        for c in range(j + 1):
            col = i + c
            if col >= W:
                if not cyclic:
                    continue
                col = col % W
            if mask[z - j, col]:
                pending[z - j, col] = True
    return z - kb


@numba.njit(cache=True)
def _literal_back(mask, pending, start, direction, z, k, nf):
    """Mark pending the last ``nf`` beads of the visiting sequence before ``(z, k)``; returns the top row."""
    W = mask.shape[1]
    left = nf
    zz = z
    kk = k
    top = z
    while left > 0 and zz >= 0:
        kk -= 1
        if kk < 0:
            zz -= 1
            if zz < 0:
                break
            kk = W - 1
        j = (start[zz] + direction[zz] * kk) % W
        if mask[zz, j]:
            pending[zz, j] = True
            top = zz
            left -= 1
    return top


@numba.njit(cache=True)
def build_kernel(lat, start, direction, rng, schedule, out, effort):
    """Engine of the builder (see the module docstring); fills ``out = (q1, q2, s1, s2, p)``.

    ``lat`` is the problem's lattice record (:func:`granlp._kernels.lattice`, either
    form), ``start, direction`` (int64 (depth,)) each layer's first
    column and direction of visit, ``schedule`` the tuple ``(kind, local_reset,
    k_start, fails_per_step, k_max, max_draws)`` (``kind`` 0 cone, 1 literal;
    ``k_max`` 0 for no cap).  ``effort`` (int64[6]) receives draws, failures,
    deepest backtrack, redraws, a status (0 complete, 1 stalled at ``max_draws``, 2
    a failure in the top layer: no network exists) and the deepest layer where a
    draw was accepted.  Returns the topmost pending layer.
    """
    mask, ul, ur, lr, ll, cyclic, lid, w, coef, slopes = lat
    kind, local_reset, k_start, fails_per_step, k_max, max_draws = schedule
    q1, q2, s1, s2, p = out
    D, W = mask.shape
    pending = mask.copy()
    drawn_once = np.zeros((D, W), dtype=np.bool_)
    cnt = np.zeros((D, W), dtype=np.int64)
    rmin = 0
    pos_max = -1
    zdeep = -1
    nf = draws = fails = deepest = redrawn = 0
    status = _OK
    while rmin < D:
        z = rmin
        failed = False
        step = direction[z]
        i = start[z] - step
        for k in range(W):
            i = _next_column(i, step, W)
            if not pending[z, i]:
                continue
            Q1, Q2, S1, S2 = K.incoming(ul, ur, lid, q1, q2, s1, s2, z, i)
            Sigma = S1 + S2
            v1, v2 = K.bead_base(coef, z, i, Q1, Q2, S1, S2, w)
            lo, hi = K.bead_interval(coef, slopes, z, i, v1, v2, Sigma)
            tol = 1e-12 * (Q1 + Q2 + w + abs(Sigma))
            if hi >= lo - tol:
                if hi > lo:
                    pv = lo + (hi - lo) * rng.random()
                else:
                    pv = 0.5 * (lo + hi)
                x1, x2 = vertex_split(Sigma, pv)
                q1[z, i], q2[z, i] = K.bead_shift(coef, z, i, v1, v2, pv)
                s1[z, i] = x1
                s2[z, i] = x2
                p[z, i] = pv
                pending[z, i] = False
                draws += 1
                zdeep = max(zdeep, z)
                if local_reset:
                    cnt[z, i] = 0
                elif z * W + k > pos_max:
                    pos_max = z * W + k
                    nf = 0
                if drawn_once[z, i]:
                    redrawn += 1
                drawn_once[z, i] = True
                if z + 1 < D:
                    if lr[z, i] >= 0:
                        pending[z + 1, lr[z, i]] = True
                    if ll[z, i] >= 0:
                        pending[z + 1, ll[z, i]] = True
                continue
            fails += 1
            if local_reset:
                cnt[z, i] += 1
                nf = cnt[z, i]
            else:
                nf += 1
            failed = True
            if z == 0:
                status = _INFEASIBLE
                break
            if kind == _CONE:
                kb = k_start + (nf - 1) // fails_per_step
                if k_max > 0 and kb > k_max:
                    kb = k_max
                rmin = _cone_back(mask, cyclic, pending, z, i, min(kb, z))
            else:
                rmin = _literal_back(mask, pending, start, direction, z, k, nf)
            deepest = max(deepest, z - rmin)
            break
        if status != _OK:
            break
        if not failed:
            rmin = z + 1
        if draws + fails > max_draws:
            status = _STALLED
            break
    # in the order of the record's indices _DRAWS ... _ZDEEP
    for k, v in enumerate((draws, fails, deepest, redrawn, status, zdeep)):
        effort[k] = v
    return rmin


class SequentialBuilder(IndependentSampler):
    """The paper's random sequential builder (section 3); see the module docstring.

    Parameters
    ----------
    problem : Problem
    schedule : {"cone", "literal"}
        How far to move back after a failure (module docstring).
    k_start : int
        Layers moved back at the first failure since the last new maximum depth
        (``cone``).
    fails_per_step : int
        Failures after which the step back grows by one layer (``cone``).
    k_max : int or None
        Cap on the layers moved back (``cone``); None: up to the top.
    max_draws : int or None
        Budget of draws plus failures per network; default ``2000 * n_beads``.
    local_reset : bool
        Failure counter per bead, reset when that bead is drawn (default), or one
        global counter reset at a new maximum depth (module docstring).
    jit : bool
        Run the numba-compiled engine (default) or the same code in plain Python
        (the benchmark's baseline; identical results for the same seed).
    """

    name = "sequential"

    def __init__(self, problem, schedule="cone", k_start=1, fails_per_step=8, k_max=None,
                 max_draws=None, jit=True, local_reset=True):
        super().__init__(problem)
        if schedule not in SCHEDULES:
            raise InvalidParameterError(f"schedule must be one of {SCHEDULES}, got {schedule!r}")
        for name, v in (("k_start", k_start), ("fails_per_step", fails_per_step)):
            if int(v) != v or v < 1:
                raise InvalidParameterError(f"{name} must be an integer >= 1, got {v!r}")
        if k_max is not None and (int(k_max) != k_max or k_max < 1):
            raise InvalidParameterError(f"k_max must be None or an integer >= 1, got {k_max!r}")
        self.schedule = schedule
        self.k_start = int(k_start)
        self.fails_per_step = int(fails_per_step)
        self.k_max = None if k_max is None else int(k_max)
        self.max_draws = int(max_draws) if max_draws is not None else 2000 * max(problem.n_beads, 1)
        self.jit = bool(jit)
        self.local_reset = bool(local_reset)
        self._lattice = K.lattice(problem, compact=problem.regular)

    OPTIONS = (
        Option("schedule", str, "cone", "backtracking schedule", choices=SCHEDULES),
        Option("k_start", int, 1, "layers moved back at a bead's first failure", unit="layers", low=1),
        Option("fails_per_step", int, 8, "failures of a bead before its step back grows by one layer",
               unit="failures", low=1),
        Option("k_max", int, None, "cap on the layers moved back", unit="layers", low=1, none="no cap"),
        Option("max_draws", int, None, "budget of draws plus failures per network", unit="draws", low=1,
               none="2000 per bead"),
        Option("local_reset", bool, True, "one failure counter reset at a new maximum depth, instead of one per bead",
               flag="--global-counter"),
    )

    def build(self, rng):
        """Run the engine once; returns ``(q1, q2, s1, s2, p, effort)`` without checking.

        Raises
        ------
        BuilderStalledError
            When the draw budget is exhausted (the partial network is attached to
            the error's ``effort`` as ``effort["partial"]``).

        %(rng_parameters)s

        Returns
        -------
        q1, q2, s1, s2 : numpy.ndarray, shape (depth, width)
            The forces (units of the bead weight), not yet checked.
        p : numpy.ndarray, shape (depth, width)
            Each bead's free parameter ``p = s1 - s2``.
        effort : dict
            The cost record (draws, failures, deepest backtrack, ...).
        """
        rng = np.random.default_rng(rng)
        D, W = self.problem.shape
        start = rng.integers(0, W, size=D)
        direction = np.where(rng.random(D) < 0.5, -1, 1).astype(np.int64)
        arrays = [np.zeros((D, W)) for _ in range(5)]
        eff = np.zeros(6, dtype=np.int64)
        kernel = build_kernel if self.jit else build_kernel.py_func
        schedule = (_CONE if self.schedule == "cone" else _LITERAL, self.local_reset, self.k_start,
                    self.fails_per_step, self.k_max or 0, self.max_draws)
        kernel(self._lattice, start, direction, rng, schedule, tuple(arrays), eff)
        effort = {"draws": int(eff[_DRAWS]), "failures": int(eff[_FAILS]),
                  "deepest_backtrack": int(eff[_DEEPEST]), "redrawn": int(eff[_REDRAWN])}
        if eff[_STATUS] == _STALLED:
            effort["reached_depth"] = int(eff[_ZDEEP])
            effort["partial"] = tuple(arrays)
            raise BuilderStalledError(
                f"sequential builder ({self.schedule} schedule) stalled after {self.max_draws} draws "
                f"(deepest layer reached {int(eff[_ZDEEP])} of {D}, failures {effort['failures']}); raise max_draws or "
                "use another schedule", effort)
        if eff[_STATUS] == _INFEASIBLE:
            raise BuilderStalledError("an interval of the top layer is empty: no network exists for this lid", effort)
        return (*arrays, effort)

    def _draw(self, rng):
        q1, q2, s1, s2, _, effort = self.build(rng)
        return (q1, q2, s1, s2), effort
