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

from ..equations import p_interval_k, p_interval_lin, vertex_base, vertex_split
from ..errors import BuilderStalledError, InvalidParameterError
from .base import Sampler

__all__ = ["SequentialBuilder", "SCHEDULES"]

SCHEDULES = ("cone", "literal")
_CONE, _LITERAL = 0, 1

# indices of the effort record
_DRAWS, _FAILS, _DEEPEST, _REDRAWN, _STATUS, _ZDEEP = range(6)
_OK, _STALLED, _INFEASIBLE = 0, 1, 2


@numba.njit(cache=True)
def build_kernel(mask, cyclic, ul, ur, lr, ll, lid, w, slopes, vcoef, start, direction, rng,
                 schedule, local_reset, k_start, fails_per_step, k_max, max_draws,
                 q1, q2, s1, s2, p, effort):
    """Engine of the builder (see the module docstring); fills q1, q2, s1, s2, p.

    ``effort`` (int64[6]) receives draws, failures, deepest backtrack, redraws, a
    status (0 complete, 1 stalled at ``max_draws``, 2 a failure in the top layer:
    no network exists) and the deepest layer where a draw was accepted.
    ``slopes`` (depth, width, 4) are the per-contact cones
    (``Problem.bead_slopes``), ``vcoef`` (depth, width, 14) the per-bead
    coefficients of eq. (5) and of the ``p`` interval
    (``Problem.interval_coefficients``).
    """
    D, W = mask.shape
    pending = mask.copy()
    drawn_once = np.zeros((D, W), dtype=np.bool_)
    rmin = 0
    pos_max = -1
    zdeep = -1
    cnt = np.zeros((D, W), dtype=np.int64)
    nf = 0
    draws = 0
    fails = 0
    deepest = 0
    redrawn = 0
    status = _OK
    while rmin < D:
        z = rmin
        failed = False
        step = direction[z]
        i = start[z] - step
        for k in range(W):
            i += step
            if i == W:
                i = 0
            elif i < 0:
                i = W - 1
            if not pending[z, i]:
                continue
            # what the bead receives (docs/file-format.md): upper-left gives q1, s1; upper-right q2, s2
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
            # (direct indexing: a view vcoef[z, i] would cost a reference count per bead)
            kap = vcoef[z, i, 1]
            v1, v2 = vertex_base(Q1, Q2, S1, S2, w, vcoef[z, i, 0], vcoef[z, i, 2], vcoef[z, i, 3],
                                 vcoef[z, i, 4], vcoef[z, i, 5])
            A1 = vcoef[z, i, 6]
            if A1 == A1:  # not NaN: every alpha > 0 (equations.interval_coefficients)
                lo, hi = p_interval_lin(v1, v2, kap, Sigma, A1, vcoef[z, i, 7], vcoef[z, i, 8], vcoef[z, i, 9],
                                        vcoef[z, i, 10], vcoef[z, i, 11], vcoef[z, i, 12], vcoef[z, i, 13])
            else:
                lo, hi = p_interval_k(v1, v2, kap, Sigma, slopes[z, i, 0], slopes[z, i, 1], slopes[z, i, 2],
                                      slopes[z, i, 3])
            tol = 1e-12 * (Q1 + Q2 + w + abs(Sigma))
            if hi >= lo - tol:
                if hi > lo:
                    pv = lo + (hi - lo) * rng.random()
                else:
                    pv = 0.5 * (lo + hi)
                x1, x2 = vertex_split(Sigma, pv)
                q1[z, i] = v1 + kap * pv
                q2[z, i] = v2 - kap * pv
                s1[z, i] = x1
                s2[z, i] = x2
                p[z, i] = pv
                pending[z, i] = False
                draws += 1
                if z > zdeep:
                    zdeep = z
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
            else:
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
                if schedule == _CONE:
                    kb = k_start + (nf - 1) // fails_per_step
                    if k_max > 0 and kb > k_max:
                        kb = k_max
                    if kb > z:
                        kb = z
                    for j in range(1, kb + 1):
                        for c in range(j + 1):
                            col = i + c
                            if col >= W:
                                if not cyclic:
                                    continue
                                col = col % W
                            if mask[z - j, col]:
                                pending[z - j, col] = True
                    back = kb
                    rmin = z - kb
                else:
                    # walk back nf beads along the visiting sequence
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
                    back = z - top
                    rmin = top
                if back > deepest:
                    deepest = back
                break
        if status != _OK:
            break
        if not failed:
            rmin = z + 1
        if draws + fails > max_draws:
            status = _STALLED
            break
    effort[_DRAWS] = draws
    effort[_FAILS] = fails
    effort[_DEEPEST] = deepest
    effort[_REDRAWN] = redrawn
    effort[_STATUS] = status
    effort[_ZDEEP] = zdeep
    return rmin



class SequentialBuilder(Sampler):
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
        g = problem.geometry
        lr, ll = g.lower_columns()
        self._static = (
            np.ascontiguousarray(g.mask), bool(g.cyclic),
            np.ascontiguousarray(g.upper_left), np.ascontiguousarray(g.upper_right),
            lr, ll, np.ascontiguousarray(g.lid, dtype=float), float(g.weight),
            np.ascontiguousarray(problem.bead_slopes, dtype=float),
            np.ascontiguousarray(problem.interval_coefficients, dtype=float),
        )

    @classmethod
    def add_arguments(cls, parser):
        g = parser.add_argument_group("sequential builder")
        g.add_argument("--schedule", choices=SCHEDULES, default="cone", help="backtracking schedule (default cone)")
        g.add_argument("--k-start", type=int, default=1, help="layers moved back at a bead's first failure")
        g.add_argument("--fails-per-step", type=int, default=8, help="failures of a bead before its step back grows by one layer")
        g.add_argument("--k-max", type=int, default=None, help="cap on the layers moved back (default: none)")
        g.add_argument("--max-draws", type=int, default=None, help="draw budget per network (default 2000 per bead)")
        g.add_argument("--global-counter", action="store_true",
                       help="one failure counter reset at a new maximum depth, instead of one per bead")

    @classmethod
    def from_args(cls, problem, args):
        return cls(problem, schedule=args.schedule, k_start=args.k_start, fails_per_step=args.fails_per_step,
                   k_max=args.k_max, max_draws=args.max_draws, local_reset=not args.global_counter)

    def options(self):
        return {
            "schedule": self.schedule, "k_start": self.k_start, "fails_per_step": self.fails_per_step,
            "k_max": self.k_max, "max_draws": self.max_draws, "local_reset": self.local_reset,
        }

    def build(self, rng):
        """Run the engine once; returns ``(q1, q2, s1, s2, p, effort)`` without checking.

        Raises
        ------
        BuilderStalledError
            When the draw budget is exhausted (the partial network is attached to
            the error's ``effort`` as ``effort["partial"]``).
        """
        rng = np.random.default_rng(rng)
        D, W = self.problem.shape
        start = rng.integers(0, W, size=D)
        direction = np.where(rng.random(D) < 0.5, -1, 1).astype(np.int64)
        arrays = [np.zeros((D, W)) for _ in range(5)]
        eff = np.zeros(6, dtype=np.int64)
        kernel = build_kernel if self.jit else build_kernel.py_func
        kernel(
            *self._static, start, direction, rng,
            _CONE if self.schedule == "cone" else _LITERAL, self.local_reset,
            self.k_start, self.fails_per_step, self.k_max or 0, self.max_draws,
            *arrays, eff,
        )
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
