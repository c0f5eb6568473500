"""The exact sequential sampler: the paper's visiting order, intervals that keep a completion.

The faithful builder (:mod:`granlp.samplers.sequential`) draws each bead's free
parameter ``p`` uniformly in the interval its contact law allows given the beads
above (paper eqs. 5-8, 12) and backtracks when a later interval is empty.  This
sampler visits the beads in the same order (layer by layer from the top, each layer
from a random bead in a random direction, round the layer) but draws each ``p``
uniformly in its *conditional interval*: the values for which the network drawn so
far still has a completion.  Two ways to compute that interval:

``method="propagate"`` (default), window ``K = 1``
    Exact for the next layer, by the structure of the equations
    (:mod:`granlp.samplers._propagate`): given layer ``z - 1``, bead ``(z+1, j)`` has a
    non-empty interval iff its horizontal charge
    ``Sigma' = (Sigma_j + p_j)/2 + (Sigma_{j+1} - p_{j+1})/2`` lies in an interval fixed
    by layer ``z``'s vertical forces, i.e. iff ``p_j - p_{j+1}`` lies in an interval:
    layer ``z`` is a cycle (slab) or chain (heap) of difference constraints plus a box
    per bead, solved exactly by shortest paths in O(width).
``method="propagate"``, window ``K >= 2``
    The same chain, alternated with bounds propagation (interval consistency) over
    the rows of the whole-network LP (:mod:`granlp.lp.formulation`) of the next ``K``
    layers: an outer approximation of the window's interval.  Measured
    (``docs/exact.md``): on 15-wide slabs it never tightened an interval beyond
    ``K = 1`` (the same dead ends, at 100-2000 times the cost), because interval
    arithmetic forgets that a bead's box moves with its own ``Sigma``.
``method="certify"``, exact two-layer window
    The one-layer interval ``[L, U]`` contains the two-layer one, and both are
    intervals: if ``L`` and ``U`` (just inside, by ``1e-9`` of the width) each have
    a completion over two layers, they are equal.  Each end is *certified* by
    construction (the rest of the layer at the midpoints of its one-layer
    intervals, then the one-layer system of the next layer checked exactly, O(width^2)
    per end); only a bead without both certificates gets its interval from a
    two-layer LP (measured: about 1 % of the beads at mu = 0.2, none at mu = 0.6).
``method="lp"``
    Exact: ``min`` and ``max`` of ``p`` by linear programming (HiGHS
    primal simplex,
    warm-started across the beads of a layer) over the next ``lp_window`` layers
    (``None``: the whole remaining network, the exact reference), every drawn
    bead fixed.  The interval is intersected with the exact ``K = 1`` interval and the
    bead's own box (exact arithmetic), so LP round-off can never put a bead outside
    its contact law.

Per-contact angles (geometric disorder): ``q`` then moves with ``p`` and the
one-layer chain becomes a cycle of general two-variable inequalities, bounded by
interval consistency (:mod:`granlp.samplers._tvpi`, an outer bound; the default
``fallback="exact"`` keeps the measure exact); ``method="lp"`` takes any angles;
``method="certify"``, ``fallback="certify"`` and ``window >= 2`` need 60 degrees.

A *dead end* is a layer whose window system is infeasible although every bead above
was drawn inside its interval: it happens with a finite window (the interval is
exact only for that window; measured in ``docs/exact.md``: with ``K = 1`` about 34
per 15 x 1000 network at mu = 0.2, 12 at mu = 0.4, none at mu = 0.6).  What then:

``fallback="exact"`` (default with ``method="propagate"``)
    exact rejection sampling with lazy membership tests, so that every kept ``p``
    is uniform on its *whole-network* conditional interval ``I`` (the sequential
    exact measure).  Each value is a proposal, uniform in its window
    interval (which contains ``I``); it is kept iff it lies in ``I``.  A complete
    network proves all its draws in their ``I``.  At a dead end a *repair* comes
    first (:meth:`ExactSampler._repair`): a draw of the layer above whose window of
    rows down to the dead end has no point, proved by a verified Farkas
    certificate, is rejected, and the segment of its interval that the same
    certificate refutes is removed (on the regular lattice the window of the layer
    just above is first decided by a compiled LP in the beads' ``p``, its
    certificates verified on granlp's own rows; HiGHS when it is undecided).  When the repair does not settle it, the first draw
    outside its ``I`` is located by membership tests on prefixes (galloping back,
    then bisection; a test is proved true by a completion, built by propagation
    with an auxiliary random stream or from a window LP's interior point recomputed
    exactly, and false by an infeasible window LP; the whole remaining network by
    Clarabel when neither settles it) and rejected: the
    interval it may be redrawn from shrinks to the side of a value known to lie in
    ``I`` (slice-sampling shrinkage; ``I`` is an interval, so it is kept whole),
    the proposals after it are discarded, and drawing goes on from there.  Each
    decision depends only on the proposal and the draws before it, so the value
    finally kept is uniform on ``I``.  No kept draw is ever undone; the
    discarded proposals are counted (``rejections``, ``discarded_layers``);
``fallback="certify"`` (default with ``method="certify"``)
    redraw the layer above with the exact two-layer window (as ``method="certify"``,
    one layer): its draws leave the dead-end layer a feasible one-layer system.  If
    that layer has no two-layer completion either, continue as ``"lp"``;
``fallback="lp"``
    go back to the deepest layer ``zb < z`` whose upper part still has a completion
    over the next ``fallback_window`` layers (checked by LP), redraw layer ``zb``
    with LP-exact intervals over that window and continue;
``fallback="redraw"``
    undo the layer above and draw it again by propagation with fresh random numbers
    (``1 + n // 8`` layers at the ``n``-th try at the same dead end, LP after
    ``max_redraws`` tries): much cheaper, but it conditions those layers on success;
``fallback="raise"``
    raise :class:`~granlp.BuilderStalledError`.

Every dead end, fallback and undone layer is counted in the effort record; with
``method="lp"`` and ``lp_window=None`` there is none by construction.  With
``fallback="exact"`` the dead ends of the window are only the occasions of
membership tests: ``fallbacks`` and ``undone_layers`` stay 0, and the record adds
``rejections``, ``repairs``, ``repair_lps``, ``repair_witnesses``, ``repair_handovers``
(the repair's rejections, HiGHS window solves, compiled witness bisections and the
dead ends it left to the membership tests), ``repair_fast``, ``repair_fast_undecided``
(window tests by the compiled LP in ``p`` on the regular lattice,
:mod:`granlp._kernels.exact_window`, and those it left to HiGHS), ``discarded_layers``, ``membership_tests``, ``witnesses`` (tests
proved by a completion), ``lp_witnesses``, ``lp_whole`` (tests that needed the
whole remaining network), ``lp_undecided`` (tests no solver could decide within its
tolerance: the prefix lies on the edge of the feasible set and the draw is rejected,
a shrink of its interval by at most that tolerance) and ``witness_draws``.

Effort record (per network): ``draws``, ``sweeps`` (full relaxation laps of the
chain plus row-propagation sweeps), ``steps`` (incremental propagation steps),
``dead_ends``, ``fallbacks`` (= ``redraws`` + ``certified_redraws`` + ``lp_redraws``),
``undone_layers``,
``lp_calls`` (LP solves), ``lp_seconds``; with ``method="certify"`` also
``certificates`` (beads that needed one), ``uncertified`` and ``lp_intervals``.

The measure is *not* the faithful builder's: backtracking reweights networks (a
configuration that leads to many failures is redrawn more often), while here every
``p`` is uniform on its exact conditional interval.  ``scripts/compare_builders.py``
quantifies the difference.
"""

import math
import time

import numpy as np

from .. import _kernels as K
from ..equations import p_interval_k, p_interval_lin, vertex_base, vertex_split
from ..errors import BuilderStalledError, InvalidParameterError, SolverError
from ..lp.formulation import Formulation
from ..lp.backends.clarabel import max_slack_point
from ..lp.backends.highs import FreshWindow, HighsWindow
from ..options import Option
from .._kernels.exact_tail import transplant
from .._kernels.exact_window import CompiledWindow
from ._propagate import (CERT_EFFORT_FIELDS, DEAD_END, EFFORT_FIELDS, LOOP_BUDGET, LOOP_DONE, LOOP_FIELDS, NEED_LP, OK,
                         REPAIR_ALL, REPAIR_CUT, REPAIR_NONE, certify_kernel, complete_kernel, last_witnessed,
                         prefix_witnessed,
                         repair_kernel, repair_loop, segment_cut, window_kernel, window_record)
from .base import IndependentSampler

#: The window LP of one position, built fresh (:class:`granlp.lp.backends.highs.FreshWindow`).
WindowLP = FreshWindow

__all__ = ["ExactSampler", "WindowLP", "METHODS", "FALLBACKS", "ExactRejection", "LPLayers", "DeadEndLoop",
           "RaiseFallback", "LPFallback", "RedrawFallback", "CertifyFallback", "FALLBACK_STRATEGIES"]

METHODS = ("propagate", "certify", "lp")
FALLBACKS = ("exact", "lp", "certify", "redraw", "raise")


class _Restart(Exception):
    """A network attempt abandoned (rejection or whole-network LP budget); drawn again from its first layer."""


class _LayerOrders:
    """The visiting order of each layer (its existing beads, as a list), made when first asked for."""

    def __init__(self, idx, keep):
        self._idx, self._keep = idx, keep
        self._rows = {}

    def __getitem__(self, z):
        row = self._rows.get(z)
        if row is None:
            row = self._rows[z] = self._idx[z][self._keep[z]].tolist()
        return row

    def __len__(self):
        return len(self._idx)

    def __iter__(self):
        return (self[z] for z in range(len(self)))


class ExactSampler(IndependentSampler):
    """Sequential sampler with exact conditional intervals (see the module docstring).

    Parameters
    ----------
    problem : Problem
    method : {"propagate", "certify", "lp"}
        How the conditional interval is computed (module docstring): the exact
        one-layer window (or bounds propagation over ``window`` layers), the exact
        two-layer window by certificates and LP, or LP over ``lp_window`` layers.
    window : int
        ``K``, layers below the current one the propagation looks at (>= 1).
    lp_window : int or None
        Layers below the current one in the LP of ``method="lp"`` (None: the whole
        remaining network, the exact reference).
    fallback : {"exact", "certify", "lp", "redraw", "raise"}, optional
        What to do on a dead end of a finite window (module docstring): locate and
        reject the first draw outside its whole-network interval (``"exact"``, the
        default with ``method="propagate"``: the exact sequential measure), redraw the
        layer above with the exact two-layer window (``"certify"``, the default with
        ``method="certify"``), or by LP (exact over ``fallback_window`` layers), or by
        propagation with fresh random numbers (up to ``max_redraws`` times per
        dead-end layer, then by LP), or raise.
    fallback_window : int
        Layers of the LP used by the fallback (its check and its redraw).
    max_fallbacks : int
        Budget of fallbacks per network; past it :class:`~granlp.BuilderStalledError`.
    max_redraws : int
        ``fallback="redraw"``: redraws for one dead-end layer before the LP takes
        over; the ``n``-th redraw undoes ``1 + n // 8`` layers.
    max_sweeps : int
        Cap on the row-propagation sweeps per call (``window >= 2``).
    rtol : float
        Relative tolerance of the propagation (bounds crossing by less are equal).
    record_intervals : bool
        Keep the interval used by each bead (``self.last_intervals``, ``(lo, hi)``
        arrays of shape (depth, width)) after each draw.
    """

    name = "exact"

    def __init__(self, problem, method="propagate", window=1, lp_window=None, fallback=None,
                 fallback_window=2, max_fallbacks=10000, max_redraws=50, max_sweeps=30, rtol=1e-12,
                 record_intervals=False):
        super().__init__(problem)
        # per-contact angles: q moves with p, the one-layer chain becomes a cycle of
        # general two-variable inequalities (granlp.samplers._tvpi, an outer bound made
        # exact by fallback="exact"); the certificates and K >= 2 need 60 degrees
        self._general = not problem.regular
        if self._general:
            if method == "certify" or fallback == "certify" or (fallback is None and method == "certify"):
                problem.require_regular("the exact sampler's two-layer certificates (method or fallback 'certify')")
            if int(window) != 1:
                problem.require_regular("the exact sampler's window K >= 2")
            if method == "propagate" and np.isnan(problem.interval_coefficients[..., 6][problem.geometry.mask]).any():
                raise InvalidParameterError("per-contact angles with mu this close to tan(theta) on some contact "
                                            "(alpha <= 0): use method='lp'")
        if method not in METHODS:
            raise InvalidParameterError(f"method must be one of {METHODS}, got {method!r}")
        if fallback is None:
            fallback = "exact" if method == "propagate" else "certify"
        if fallback not in FALLBACKS:
            raise InvalidParameterError(f"fallback must be one of {FALLBACKS}, got {fallback!r}")
        for nm, v in (("window", window), ("fallback_window", fallback_window), ("max_sweeps", max_sweeps)):
            if isinstance(v, bool) or int(v) != v or v < 1:
                raise InvalidParameterError(f"{nm} must be an integer >= 1, got {v!r}")
        if lp_window is not None and (isinstance(lp_window, bool) or int(lp_window) != lp_window or lp_window < 1):
            raise InvalidParameterError(f"lp_window must be None or an integer >= 1, got {lp_window!r}")
        if not (0.0 < float(rtol) < 1e-3):
            raise InvalidParameterError(f"rtol must be in (0, 1e-3), got {rtol!r}")
        self.method = method
        self.window = int(window)
        self.lp_window = None if lp_window is None else int(lp_window)
        self.fallback = fallback
        self.fallback_window = int(fallback_window)
        self.max_fallbacks = int(max_fallbacks)
        self.max_redraws = int(max_redraws)
        self.max_sweeps = int(max_sweeps)
        self.rtol = float(rtol)
        self.record_intervals = bool(record_intervals)
        self.cert_shrink = 1e-9
        self.witness_tries = 50
        self.witness_certify_layers = 4
        self.window_witness_layers = 4
        self.central_witness = (6, 3)  # (window layers below the prefix's, layers taken from its point)
        self.repair_layers = 3  # layers above a dead end searched by the window repair
        self.max_repairs = 20  # repairs at one dead-end layer before the deep repair
        # a dead end the window repair does not settle: the band just above it bisected on the
        # deeper window of deep_repair_layers layers of rows (HiGHS) before the membership tests,
        # at most max_deep_repairs times at one dead-end layer
        self.deep_repair_layers = 6
        self.max_deep_repairs = 20
        self.fast_max_iter = 200  # simplex pivots of the compiled repair window before HiGHS decides
        # the compiled repair window on the regular lattice: the whole window up to this width; its
        # dense simplex costs O(width^2) a pivot and about 4 width pivots, measured dearer than HiGHS
        # at width 50, so wider pilings solve a local relaxation of fast_local columns either side
        # of the refuted draw (a verified refutation, or a witness, or HiGHS)
        self.fast_width = 24
        self.fast_local = 4.0
        self._fast = None  # the compiled repair window (regular lattice), built at the first repair
        self._fast_orders = {}
        # a network is drawn again from its first layer (its random stream going on) when
        # its rejections exceed max_fallbacks or its membership tests needed more than
        # max_whole_lps whole-network LPs (a history that reached a sliver of the polytope
        # thinner than the solvers' tolerance); BuilderStalledError after max_restarts
        self.max_whole_lps = 20
        # a whole-network membership LP that Clarabel does not settle goes to HiGHS only when
        # at most this many beads are free (HiGHS took over 5 minutes on 15 x 1500 free layers)
        self.whole_highs_beads = 3000
        self.max_restarts = 3
        self._whole_lps_at = self._rejections_at = 0  # the counts when the current attempt began
        self.last_rejections = []
        self.last_repairs = []
        if fallback == "exact" and method != "propagate":
            raise InvalidParameterError(f"fallback='exact' works with method='propagate', got method={method!r} "
                                        "(use fallback='certify' or 'lp' there)")
        self.last_intervals = None
        g = problem.geometry
        D, W = g.mask.shape
        ul, ur = g.upper_left, g.upper_right
        both = (ul >= 0) & (ur >= 0)
        nxt = (ul + 1) % W if g.cyclic else ul + 1
        if np.any(both & (ur != nxt)):
            raise InvalidParameterError("the exact sampler needs the sheared index convention: "
                                        "upper-right column = upper-left column + 1")
        self._form = Formulation(problem)
        self._windows = {}
        self._edge_lp = None  # the whole program in edge form, for the windows of the central witness
        self._lat = K.lattice(problem, compact=problem.regular)
        self._win = window_record(self._form, self.window, self.rtol, self.max_sweeps)

    def __getstate__(self):
        # the persistent HiGHS window models are rebuilt where the sampler is unpickled
        state = dict(self.__dict__)
        state["_windows"] = {}
        state["_fast_orders"] = {}
        state["_fast"] = None
        state["_edge_lp"] = None
        return state

    OPTIONS = (
        Option("method", str, "propagate", "conditional interval: exact one-layer window by propagation, exact "
               "two-layer window by certificates (certify), or LP over --lp-window layers", choices=METHODS),
        Option("window", int, 1, "propagation window K (1: exact for one layer)", unit="layers", low=1),
        Option("lp_window", int, None, "layers of the LP of --method lp", unit="layers", low=1,
               none="the whole remaining network"),
        Option("fallback", str, None, "on a dead end: reject the first draw outside its whole-network interval "
               "(exact: the exact measure), redraw the layer above with the exact two-layer window (certify), by LP "
               "over --fallback-window layers, by propagation (redraw, changes the measure), or raise",
               choices=FALLBACKS, none="exact with --method propagate, certify otherwise"),
        Option("fallback_window", int, 2, "layers of the fallback LP", unit="layers", low=1),
        Option("max_redraws", int, 50, "--fallback redraw: tries per dead-end layer before the LP", unit="redraws",
               low=0),
        Option("max_fallbacks", int, 10000, "fallback budget per network", unit="fallbacks", low=0),
        Option("max_sweeps", int, 30, "cap on the row-propagation sweeps per call (window >= 2)", low=1, cli=False),
        Option("rtol", float, 1e-12, "relative tolerance of the propagation", low=0.0, high=1e-3, low_open=True,
               high_open=True, cli=False),
    )

    # -- engine ---------------------------------------------------------------
    def _kernel(self, z0, z1, start, direction, rng, arrays, eff, replay=False, resume_k=0,
                ovr=(-math.inf, math.inf)):
        if self._general:
            if replay:
                raise InvalidParameterError("replay() needs the regular lattice")
        return window_kernel(self._lat, self._win, start, direction, rng, z0, z1, bool(replay),
                             (int(resume_k), float(ovr[0]), float(ovr[1])), tuple(arrays), eff)

    def replay(self, p, start, direction):
        """Window intervals along a given history (no drawing).

        Parameters
        ----------
        p : numpy.ndarray, shape (depth, width)
            The free parameter of every bead of a complete network.
        start, direction : numpy.ndarray of int, shape (depth,)
            The visiting order that drew it (first bead and +1/-1 per layer).

        Returns
        -------
        plo, phi : numpy.ndarray, shape (depth, width)
            The interval of this sampler's window (``window``, propagation) for each
            bead given the beads before it; NaN from the first layer where the
            history leaves the window's interval.
        reached : int
            Layers replayed (``depth`` when the whole history fits the window).
        """
        D, W = self.problem.shape
        arrays = [np.zeros((D, W)) for _ in range(4)] + [np.array(p, dtype=float),
                                                       np.full((D, W), np.nan), np.full((D, W), np.nan)]
        eff = np.zeros(len(EFFORT_FIELDS), dtype=np.int64)
        z, status = self._kernel(0, D, np.asarray(start, dtype=np.int64), np.asarray(direction, dtype=np.int64),
                                 np.random.default_rng(0), arrays, eff, replay=True)
        return arrays[5], arrays[6], int(z)

    def exact_intervals(self, net, start, direction):
        """Whole-network conditional intervals along a given history, by LP.

        For each bead, in the visiting order ``start, direction``, the ``min`` and
        ``max`` of its ``p`` over every network that agrees with the beads drawn
        before it (the reference interval, :class:`WindowLP` over the whole
        remaining network, HiGHS primal simplex, round-off about ``1e-9 <C>``).
        Under the exact sequential measure the positions
        ``u = (p - lo) / (hi - lo)`` are independent and uniform on ``[0, 1]``: a
        test of any sampler that visits the beads in this order.

        Parameters
        ----------
        net : Networks
            One network (``len(net) == 1``) of this sampler's problem.
        start, direction : numpy.ndarray of int, shape (depth,)
            Its visiting order (:meth:`visiting_order` of its seed).

        Returns
        -------
        lo, hi : numpy.ndarray, shape (depth, width)
            NaN outside the mask.
        """
        D, W = self.problem.shape
        if len(net) != 1:
            raise InvalidParameterError(f"exact_intervals takes one network, got {len(net)}")
        q1, q2, s1, s2 = (np.asarray(a, dtype=float)[0] for a in (net.q1, net.q2, net.s1, net.s2))
        arrays = (q1, q2, s1, s2)
        orders, _ = self._orders(start, direction)
        lo = np.full((D, W), np.nan)
        hi = np.full((D, W), np.nan)
        for z in range(D):
            lp = WindowLP(self._form, z, D - 1, arrays)
            for i in orders[z]:
                r = lp.p_range(z, i)
                if r is None:
                    raise SolverError(f"the history has no completion at bead ({z}, {i})")
                lo[z, i], hi[z, i] = r
                lp.fix(z, i, s1[z, i], s2[z, i])
        return lo, hi

    @staticmethod
    def visiting_order(rng_seed, depth, width):
        """The ``(start, direction)`` that :meth:`build` draws first from ``rng_seed``.

        Parameters
        ----------
        rng_seed : int, SeedSequence or Generator
            The network's seed.
        depth, width : int
            The grid.

        Returns
        -------
        start : numpy.ndarray of int, shape (depth,)
            First bead of each layer.
        direction : numpy.ndarray of int, shape (depth,)
            -1 or +1.
        """
        rng = np.random.default_rng(rng_seed)
        start = rng.integers(0, width, size=depth)
        direction = np.where(rng.random(depth) < 0.5, -1, 1).astype(np.int64)
        return start, direction

    def _own_box(self, z, i, arrays):
        """Incoming charges of bead (z, i) and its box of eqs. 6-8 (exact arithmetic).

        The incoming forces come from the one lookup of :mod:`granlp._kernels`
        (:func:`~granlp._kernels.incoming`, called as Python).

        Returns ``Sigma, v1, v2, kappa, lo, hi``: the bead's ``q1 = v1 + kappa p``,
        ``q2 = v2 - kappa p`` (``kappa = 0`` on the regular lattice) and the interval of
        ``p`` its own contact law allows, by the builder's per-bead equations
        (:func:`granlp.equations.vertex_base`, ``p_interval_lin`` / ``p_interval_k``).
        """
        g = self.problem.geometry
        lat = K.lattice(self.problem)
        Q1, Q2, S1, S2 = K.incoming.py_func(lat.ul, lat.ur, lat.lid, *arrays[:4], z, i)
        Sigma = S1 + S2
        vc = self.problem.interval_coefficients[z, i]
        kap = float(vc[1])
        v1, v2 = vertex_base.py_func(Q1, Q2, S1, S2, g.weight, vc[0], vc[2], vc[3], vc[4], vc[5])
        if vc[6] == vc[6]:
            lo, hi = p_interval_lin.py_func(v1, v2, kap, Sigma, *vc[6:14])
        else:
            lo, hi = p_interval_k.py_func(v1, v2, kap, Sigma, *self.problem.bead_slopes[z, i])
        return Sigma, v1, v2, kap, lo, hi

    def _lp_layer(self, z, start, direction, rng, arrays, eff, window, lp):
        """Draw layer ``z`` with LP-exact intervals over ``window`` layers (None: all)."""
        D = self.problem.shape[0]
        mask = self.problem.geometry.mask
        q1, q2, s1, s2, p, plo, phi = arrays
        zb = D - 1 if window is None else min(D - 1, z + window)
        if lp is None:
            lp = WindowLP(self._form, z, zb, arrays[:4])
        boxes = {}
        for i in np.nonzero(mask[z])[0]:
            boxes[i] = self._own_box(z, i, arrays)
        for i in self._layer_order(z, start, direction):
            Sigma, v1, v2, kap, lo, hi = boxes[i]
            r = lp.p_range(z, i)
            if r is None:
                return False, lp
            lo, hi = max(lo, r[0]), min(hi, r[1])
            if hi < lo:  # LP round-off at a degenerate interval
                lo = hi = 0.5 * (lo + hi)
            pv = lo + (hi - lo) * rng.random() if hi > lo else 0.5 * (lo + hi)
            x1, x2 = vertex_split.py_func(Sigma, pv)
            q1[z, i], q2[z, i], s1[z, i], s2[z, i], p[z, i] = v1 + kap * pv, v2 - kap * pv, x1, x2, pv
            plo[z, i], phi[z, i] = lo, hi
            lp.fix(z, i, x1, x2)
            eff["draws"] += 1
        eff["lp_calls"] += lp.calls
        eff["lp_seconds"] += lp.seconds
        return True, lp

    def _certify_layer(self, z, start, direction, rng, arrays, eff):
        """Redraw layer ``z`` with exact two-layer intervals; False if it has none."""
        ceff = np.zeros(len(CERT_EFFORT_FIELDS), dtype=np.int64)
        resume_k, ovr = 0, (-math.inf, math.inf)
        while True:
            zz, status, kk = certify_kernel(self._lat, self._win, start, direction, rng, z, z + 1,
                                            (resume_k, *ovr), self.cert_shrink, tuple(arrays), ceff)
            if status != NEED_LP:
                break
            r = self._window2_range(zz, kk, start, direction, arrays, eff)
            if r is None:
                status = DEAD_END
                break
            d = 1e-6 * max(r[1] - r[0], 0.0)
            resume_k, ovr = kk, (r[0] + d, r[1] - d)
        eff["draws"] += int(ceff[0])
        return status != DEAD_END

    def _window2_range(self, z, kk, start, direction, arrays, eff, fresh=True):
        """LP interval over two layers of the bead at visiting position ``kk`` of layer ``z``.

        The beads before it in the layer are fixed at the ``p`` already drawn.  None
        when the window has no point.  ``fresh``: a new :class:`WindowLP` for this
        position, so that the interval depends on the position alone (it is a
        sampling interval of ``method="certify"``); else the network's persistent
        two-layer range model (a witness's interval: the same LP, warm from the
        previous position, several times cheaper).
        """
        D = self.problem.shape[0]
        order = self._layer_order(z, start, direction)
        # the horizontal forces of the beads drawn before it, from their p
        split = [(i, *vertex_split.py_func(self._own_box(z, i, arrays)[0], arrays[4][z, i])) for i in order[:kk]]
        if fresh:
            lp = WindowLP(self._form, z, min(D - 1, z + 2), arrays[:4])
            calls, seconds = 0, 0.0
            for i, x1, x2 in split:
                lp.fix(z, i, x1, x2)
            r = lp.p_range(z, order[kk])
        else:
            lp = self._window(2, ranges=True)
            calls, seconds = lp.calls, lp.seconds
            s1, s2 = arrays[2].copy(), arrays[3].copy()
            for i, x1, x2 in split:
                s1[z, i], s2[z, i] = x1, x2
            lp.load(z, (arrays[0], arrays[1], s1, s2), order[:kk])
            r = lp.p_range(order[kk])
        eff["lp_calls"] += lp.calls - calls
        eff["lp_seconds"] += lp.seconds - seconds
        eff["lp_intervals"] += 1
        return r

    # -- the exact fallback: lazy membership tests, shrinkage -----------------
    def _orders(self, start, direction):
        """Visiting order of every layer (masked beads) and the prefix offsets."""
        D, W = self.problem.shape
        mask = self.problem.geometry.mask
        idx = (np.asarray(start, dtype=np.int64)[:, None]
               + np.asarray(direction, dtype=np.int64)[:, None] * np.arange(W)) % W
        keep = mask[np.arange(D)[:, None], idx]
        cum = np.concatenate([[0], np.cumsum(keep.sum(axis=1))]).astype(np.int64)
        return _LayerOrders(idx, keep), cum

    def _layer_order(self, z, start, direction):
        """The existing beads of layer ``z`` in visiting order (from ``start[z]``, step ``direction[z]``)."""
        W = self.problem.shape[1]
        mask = self.problem.geometry.mask
        step = int(direction[z])
        idx = [(int(start[z]) + step * k) % W for k in range(W)]
        return [i for i in idx if mask[z, i]]

    @staticmethod
    def _position(cum, t):
        """Layer and visiting position of draw ``t`` (0-based) from the prefix offsets ``cum``."""
        z = int(np.searchsorted(cum, t, side="right") - 1)
        return z, int(t - cum[z])

    def _complete(self, t, orders, cum, start, direction, aux, arrays, eff, certify=False):
        """Try to complete the prefix of length ``t``; the completion or None.

        A witness, not a sample: by propagation (or, ``certify``, with the exact
        two-layer window of ``method="certify"``), dead ends met as
        ``fallback="redraw"`` does, by redrawing layers below the prefix with the
        auxiliary stream ``aux`` (the first ``witness_certify_layers`` layers only
        with ``certify``; ``1 + n // 8`` layers at the ``n``-th try at one
        layer, at most ``witness_tries`` tries per layer and ``4 * depth`` in all).
        """
        D = self.problem.shape[0]
        zt, kt = self._position(cum, t)
        work = [a.copy() for a in arrays]
        keff = np.zeros(len(EFFORT_FIELDS), dtype=np.int64)
        ckeff = np.zeros(len(CERT_EFFORT_FIELDS), dtype=np.int64)
        if not certify:
            # the whole loop in one compiled call
            ok = complete_kernel(self._lat, self._win, start, direction, aux, zt, kt, tuple(work), keff,
                                 self.witness_tries, 4 * D + self.witness_tries)
            eff["witness_draws"] += int(keff[0])
            return work if ok else None
        zc = min(D, zt + self.witness_certify_layers)
        z, rk, ovr = zt, kt, (-math.inf, math.inf)
        tries = {}
        ok = False
        for _ in range(4 * D + self.witness_tries):
            if certify and z < zc:
                z, status, kk = certify_kernel(self._lat, self._win, start, direction, aux, z, zc,
                                               (rk, *ovr), self.cert_shrink, tuple(work), ckeff)
                if status == OK:
                    rk = 0
                    continue
                if status == NEED_LP:
                    r = self._window2_range(z, kk, start, direction, work, eff, fresh=False)
                    if r is not None:
                        d = 1e-6 * max(r[1] - r[0], 0.0)
                        rk, ovr = kk, (r[0] + d, r[1] - d)
                        continue
                    status = DEAD_END
                ovr = (-math.inf, math.inf)
            else:
                z, status = self._kernel(z, D, start, direction, aux, work, keff, resume_k=rk)
                if status != DEAD_END:
                    ok = True
                    break
            n = tries.get(z, 0)
            if n >= self.witness_tries:
                break
            tries[z] = n + 1
            back = 1 + n // 8
            if z - back > zt:
                z, rk = z - back, 0
            else:
                z, rk = zt, kt
        eff["witness_draws"] += int(keff[0]) + int(ckeff[0])
        return work if ok else None

    def _window_witness(self, t, win, orders, cum, start, direction, aux, arrays, eff, central=False, info=None):
        """A completion of the prefix of length ``t`` that starts from a window LP's point; or None.

        ``win`` holds a feasible solve of the window below the prefix.  The point:
        HiGHS's solve of the window with every free contact law tightened by ``1e-7``
        or, ``central``, the point of the window as far inside the free beads'
        contact laws as it goes (:func:`~granlp.lp.backends.clarabel.max_slack_point`,
        for a prefix whose completions all lie within a sliver thinner than that
        tightening).  Its ``p`` of the beads after the prefix in the window's first
        ``window_witness_layers`` layers are taken as they are, the forces recomputed
        from them exactly by the beads' own equations
        (:func:`granlp._kernels.exact_tail.transplant`: a ``p`` just outside its
        interval by the LP's round-off is put inside it); the rest is completed by
        propagation (:meth:`_complete`).  A witness, not a sample.  ``info``
        (central): receives what :meth:`_central_point` records.
        """
        D = self.problem.shape[0]
        zt, kt = self._position(cum, t)
        z1 = min(D, zt + self.window_witness_layers)
        if central:
            zi, ii, pv = self._central_point(zt, orders[zt][:kt], arrays, eff, {} if info is None else info)
            if zi is None:
                return None
            # (its first layers; all of them when the window reaches the bottom)
            z1 = D if zt + self.central_witness[0] >= D - 1 else min(D, zt + self.central_witness[1])
        else:
            calls, seconds = win.calls, win.seconds
            inside = win.feasible_inside(1e-7)
            eff["lp_calls"] += win.calls - calls
            eff["lp_seconds"] += win.seconds - seconds
            if not inside:
                return None
            zi, ii, pv = win.solution_p()
        work = [a.copy() for a in arrays]
        keep = np.zeros(self.problem.shape[1], dtype=bool)
        keep[orders[zt][:kt]] = True
        sel = zi < z1
        sel &= ~((zi == zt) & keep[ii])
        work[4][zi[sel], ii[sel]] = pv[sel]
        zf, _ = transplant(self._lat, *work[:5], work[4], zt, z1, keep, 0.0, 1e-6)
        if central and zt < zf < z1:
            z1 = zf  # (the layers rebuilt exactly kept, the rest by propagation)
        if zf < z1:
            return None
        if z1 == D:
            return work
        return self._complete(int(cum[z1]), orders, cum, start, direction, aux, work, eff)

    def _central_point(self, zt, prefix, arrays, eff, info):
        """``p`` of a point of the window below a prefix as far inside its free contact laws as it goes.

        The equilibrium of layers ``zt .. zt + central_witness[0]`` in edge form
        (:meth:`granlp.lp.LinearProgram.window_model`; the layers above and the beads
        ``prefix`` of layer ``zt`` fixed), every free edge weight ``>= t`` with ``t``
        maximised, by Clarabel (:func:`~granlp.lp.backends.clarabel.max_slack_point`).
        Returns ``(z, i, p)`` of the window's beads (as :meth:`HighsWindow.solution_p`),
        ``(None, None, None)`` when Clarabel does not solve it.  A solver's point, not
        a proof.  ``info`` receives ``"slack"`` (``t``; ``<= 0``: nowhere strictly
        inside, within Clarabel's tolerance; NaN: not solved) and, when the window
        reaches the bottom (it is then the whole remaining network), ``"point"``: the
        ``(u, model)`` that :meth:`_whole_member` would solve for again.
        """
        D = self.problem.shape[0]
        F = self._form
        t0 = time.perf_counter()
        fixed = np.zeros(self.problem.shape, dtype=bool)
        fixed[:zt] = True
        fixed[zt, prefix] = True
        zb = min(D - 1, zt + self.central_witness[0])
        u, slack, model = self._max_slack(zt, zb, fixed, arrays)
        eff["lp_calls"] += 1
        eff["lp_seconds"] += time.perf_counter() - t0
        info["slack"] = math.nan if u is None else slack
        if zb == D - 1:
            info["point"] = (u, model)
        if u is None:
            return None, None, None
        q1, q2, s1, s2 = self._edge_forces(model, u)
        sel = (F.bead_z >= zt) & (F.bead_z <= zb)
        zi, ii = F.bead_z[sel], F.bead_i[sel]
        return zi, ii, (s1 - s2)[zi, ii]

    def _max_slack(self, zt, zb, fixed, arrays):
        """:func:`max_slack_point` of the layers ``zt .. zb`` in edge form; ``(u, t, model)``."""
        from ..lp.program import LinearProgram

        if self._edge_lp is None:
            self._edge_lp = LinearProgram(self._form, backend="clarabel", purify=False)
        model = self._edge_lp.window_model(zt, zb, fixed, arrays[:4])
        u, slack = max_slack_point(model)
        return u, slack, model

    def _edge_forces(self, model, u):
        """The physical ``(q1, q2, s1, s2)`` arrays of a point ``u`` of a :meth:`_max_slack` model (zero elsewhere)."""
        F = self._form
        full = np.zeros(F.n_vars)
        full[model["cols"]] = u
        return F.to_arrays(self._edge_lp.to_physical(full))

    @staticmethod
    def _window_feasible(win, z, prefix, arrays, eff, count=None):
        """:meth:`HighsWindow.feasible` of ``win`` loaded at layer ``z`` with the beads ``prefix`` of it fixed.

        Its solves and seconds are added to ``lp_calls`` and ``lp_seconds`` (and the
        solves to the effort field ``count`` when given).
        """
        calls, seconds = win.calls, win.seconds
        win.load(z, arrays[:4], prefix)
        ok = win.feasible()
        eff["lp_calls"] += win.calls - calls
        eff["lp_seconds"] += win.seconds - seconds
        if count is not None:
            eff[count] += win.calls - calls
        return ok

    def _window(self, depth, ranges=False):
        """The persistent window model of ``depth`` layers below the first (built once per network).

        ``ranges``: the model of :meth:`HighsWindow.p_range` (primal simplex, an
        objective), apart from the feasibility models of the membership tests.
        """
        key = ("ranges", depth) if ranges else depth
        win = self._windows.get(key)
        if win is None:
            win = self._windows[key] = HighsWindow(self._form, depth, strategy=4 if ranges else 1)
        return win

    def _member(self, t, orders, cum, start, direction, aux, arrays, eff):
        """Whether the first ``t`` draws have a completion of the whole network.

        Returns ``(ok, w)``: ``w`` is the ``p`` of the next bead (position ``t``) in a
        completion when ``ok``.  Decided by, in turn: a completion by propagation
        (proves ``ok``); window LPs of 2 and 6 layers (the persistent HiGHS models of
        :class:`~granlp.lp.backends.highs.HighsWindow`, dual simplex warm from the
        previous test; infeasible, with its Farkas certificate verified, proves the
        contrary); when both are feasible, a completion whose first layers are the
        6-layer window's point with every free contact law tightened by ``1e-7``,
        recomputed exactly (:meth:`_window_witness`, proves ``ok``), then the same
        from the 6-layer window's point furthest inside its free contact laws (when
        that point has no positive slack the prefix is on the edge of the feasible set
        within tolerance: ``lp_undecided``, counted as ``False``), then one whose
        first layers use the exact two-layer window (proves ``ok``; skipped when at
        most ``4 * central_witness[0]`` layers remain); the whole
        remaining network (:meth:`_whole_member`: Clarabel, its point checked or
        recomputed exactly, or its Farkas certificate verified; HiGHS on small
        remainders when Clarabel does not settle it; a test no answer settles counts
        as ``False``, ``lp_undecided``).
        """
        D = self.problem.shape[0]
        eff["membership_tests"] += 1
        zt, kt = self._position(cum, t)
        bead = orders[zt][kt]
        done = self._complete(t, orders, cum, start, direction, aux, arrays, eff)
        if done is not None:
            eff["witnesses"] += 1
            return True, float(done[4][zt, bead])
        for depth in (2, 6):
            # (a window reaching the bottom is clipped there: the whole remaining network)
            win = self._window(depth)
            ok = self._window_feasible(win, zt, orders[zt][:kt], arrays, eff)
            if ok is False:  # proved by a verified Farkas certificate
                return False, math.nan
            if ok is None and win.refuted_within_tolerance():
                # the window (a relaxation of the whole network) refuted up to round-off: the
                # prefix is on the edge of the feasible set within the solvers' tolerance
                eff["lp_undecided"] += 1
                self._whole_budget(eff)
                return False, math.nan
            if zt + depth >= D - 1:
                break
        # the windows feasible: a completion from the last window's point (its first
        # layers, recomputed exactly), then one whose first layers use the exact
        # two-layer window (its certificates need 60 degrees)
        info = {}
        for central in (False, True):
            done = self._window_witness(t, win, orders, cum, start, direction, aux, arrays, eff, central=central,
                                        info=info)
            if done is not None:
                eff["witnesses"] += 1
                eff["window_witnesses"] += 1
                return True, float(done[4][zt, bead])
        if info.get("slack", 1.0) <= 0:
            # no point of the window (a relaxation of the whole network) lies strictly inside
            # the free beads' contact laws: the prefix is on the edge of the feasible set
            # within Clarabel's tolerance
            eff["lp_undecided"] += 1
            self._whole_budget(eff)
            return False, math.nan
        if not self._general and zt + 4 * self.central_witness[0] < D - 1:
            # (on a remaining network of a few windows the whole-network test is the cheaper)
            done = self._complete(t, orders, cum, start, direction, aux, arrays, eff, certify=True)
            if done is not None:
                eff["witnesses"] += 1
                return True, float(done[4][zt, bead])
        t0 = time.perf_counter()
        fixed = np.zeros(self.problem.shape, dtype=bool)
        fixed[:zt] = True
        fixed[zt, orders[zt][:kt]] = True
        ok, w = self._whole_member(fixed, zt, bead, arrays, eff, point=info.get("point"))
        eff["lp_seconds"] += time.perf_counter() - t0
        self._whole_budget(eff)
        return ok, w

    def _whole_member(self, fixed, zt, bead, arrays, eff, point=None):
        """The membership test on the whole remaining network (the beads not in ``fixed`` free).

        First the point of the remaining network (every layer below the prefix, the
        rows of the fixed beads left out) furthest inside its free contact laws
        (:func:`~granlp.lp.backends.clarabel.max_slack_point`), through
        :meth:`_lp_witness` (``point``: that point's ``(u, model)`` when the central
        witness has solved for it already); a point proves ``ok`` only, so then the
        whole program.
        Clarabel first (an interior point is witness enough): its point passes the
        shared checker, or its ``p`` below the prefix recomputed exactly by the
        beads' own equations (:func:`granlp._kernels.exact_tail.transplant`, a ``p``
        outside its interval by round-off put ``1e-6`` of the interval inside it)
        and checked again, proves ``ok``; its verified Farkas certificate proves the
        contrary.  What Clarabel does not settle goes to HiGHS when at most
        ``whole_highs_beads`` beads are free (verified the same way); a test that no
        answer settles counts as ``False`` (``lp_undecided``): the prefix lies on the
        edge of the feasible set within the solvers' tolerance, and the draw it
        rejects loses at most that tolerance of its interval.

        Returns
        -------
        ok : bool
        w : float
            The ``p`` of bead ``(zt, bead)`` in the completion when ``ok``, else NaN.
        """
        from ..lp.program import LinearProgram

        # the point of the remaining network furthest inside its free contact laws (the
        # rows of the fixed beads left out: a smaller program)
        if point is None:
            u, _, model = self._max_slack(zt, self.problem.shape[0] - 1, fixed, arrays)
            eff["lp_calls"] += 1
        else:
            u, model = point
        if u is not None:
            forces = [np.array(a, dtype=float) for a in arrays[:4]]
            for a, b in zip(forces, self._edge_forces(model, u)):
                a[~fixed] = b[~fixed]
            net = self._lp_witness(forces, zt, fixed[zt])
            if net is not None:
                eff["lp_whole"] += 1
                eff["lp_witnesses"] += 1
                return True, float(net[4][zt, bead])
        lp = LinearProgram(self._form, backend="clarabel", purify=False)
        lp.fix_beads(fixed, arrays[:4])
        eff["lp_calls"] += 1
        try:
            res = lp.feasible(check=False)
        except SolverError:
            res = None  # (an infeasibility claim whose certificate does not verify)
        if res is not None and res.status == "infeasible":
            eff["lp_whole"] += 1
            return False, math.nan
        if res is not None and res.status == "optimal":
            net = self._lp_witness(lp.formulation.to_arrays(res.x), zt, fixed[zt])
            if net is not None:
                eff["lp_whole"] += 1
                eff["lp_witnesses"] += 1
                return True, float(net[4][zt, bead])
        if int((~fixed & self.problem.geometry.mask).sum()) <= self.whole_highs_beads:
            lp = LinearProgram(self._form, backend="highs")
            lp.fix_beads(fixed, arrays[:4])
            eff["lp_calls"] += 1
            try:
                res = lp.feasible()
            except SolverError:
                res = None
            if res is not None and res.status in ("optimal", "infeasible"):
                eff["lp_whole"] += 1
                if res.status == "infeasible":
                    return False, math.nan
                eff["lp_witnesses"] += 1
                net = res.network
                return True, float(np.asarray(net.s1)[0][zt, bead] - np.asarray(net.s2)[0][zt, bead])
            if res is not None:
                raise SolverError(f"whole-network LP for a membership test returned {res.status}")
        eff["lp_undecided"] += 1
        return False, math.nan

    def _lp_witness(self, forces, zt, keep):
        """A completion from an LP point's forces ``(q1, q2, s1, s2)``, verified; or None.

        The point as it is when it passes the shared checker; else its ``p`` of
        layers ``zt ..`` (the beads of layer ``zt`` with ``keep`` excepted) recomputed
        exactly (:func:`~granlp._kernels.exact_tail.transplant`) and checked again.
        """
        from ..check import check as run_check
        from ..network import Networks

        def verified(work):
            return run_check(Networks(self.problem, *work[:4], sampler="exact")).ok

        D = self.problem.shape[0]
        work = [np.array(a, dtype=float) for a in forces]
        work.append(work[2] - work[3])
        if verified(work):
            return work
        zf, _ = transplant(self._lat, *work, work[4], zt, D, keep, 0.0, 1e-6)
        return work if zf == D and verified(work) else None

    def _rejection_budget(self, eff):
        """Abandon the attempt (:class:`_Restart`) once its rejections exceed ``max_fallbacks``."""
        if eff["rejections"] - self._rejections_at > self.max_fallbacks:
            raise _Restart("rejection budget exhausted")

    def _whole_budget(self, eff):
        """Abandon the attempt (:class:`_Restart`) once it has needed more than ``max_whole_lps`` whole-network LPs."""
        if eff["lp_whole"] + eff["lp_undecided"] > self._whole_lps_at + self.max_whole_lps:
            raise _Restart("whole-network LP budget exhausted")

    def _repair(self, z, proven, orders, cum, start, direction, arrays, eff, known=None, memo=None, deep=0):
        """At a dead end of layer ``z``: a draw just above refuted by a window LP alone, and what is left of its interval.

        For a band layer ``zt = z - 1`` (then ``z - 2``, ``z - 3``: ``repair_layers`` in all), the
        prefixes that end in layer ``zt`` are bisected on the feasibility of the window
        of rows ``zt .. z + 1`` (the persistent :class:`HighsWindow`, warm; it holds
        the dead end's own rows), no completion of the network: the first prefix
        ``t`` whose window is infeasible, with its Farkas certificate verified,
        proves that draw ``t - 1`` has no completion (it lies outside its
        whole-network interval ``I``, whatever the draws before it).  The
        certificate's margin is affine in that draw's value, so it refutes a whole
        segment of the draw's proposal interval (:meth:`_refuted_segment`); the
        interval left contains ``I``.  On the regular lattice the first band is
        done in one compiled call (:func:`granlp.samplers._propagate.repair_kernel`;
        ``known``: its outcome at this dead end when the compiled drawing loop has
        already made it), and each window test of the other bands by the compiled
        LP first (:meth:`_fast_window`), HiGHS when that is undecided.  On a wide
        piling ``memo = (z, b)``: the last repair was of draw ``b`` at a dead end of
        this same layer, so the prefix before it, unchanged since, has a point of
        the same window; the first band's search starts there.

        ``deep > 0``: the band just above the dead end alone, bisected on the deeper
        window of rows ``z - 1 .. z - 1 + deep`` (HiGHS, verified certificates), for a
        dead end whose infeasibility the shallow window does not see before the
        draws it refutes (the refuted draws then lie after the culprit, and the same
        layer dead-ends again).

        Returns
        -------
        (b, lo, hi) or None
            The draw refuted (its position in the visiting order) and its new
            proposal interval; None when the repair does not settle the dead end (the
            membership tests then take over).
        """
        for zt in range(z - 1, max(z - 1 - (1 if deep else self.repair_layers), -1), -1):
            first, end = int(cum[zt]), int(cum[zt + 1])
            lo = max(first, proven)
            # the band just above the dead end of the window repair (not the deep repair's):
            # the compiled band, the memo, the witness's guess and the gallop apply there
            near = zt == z - 1 and not deep
            if near and memo is not None and memo[0] == z and self._local_half() > 0:
                lo = max(lo, int(memo[1]))
            if end <= lo:
                return None
            if self._use_fast() and near:
                verdict, rep = self._compiled_band(z, lo, first, proven, start, direction, arrays, eff, known)
                if verdict == "up":
                    continue  # the culprit is in the layer above
                if verdict != "undecided":
                    return rep
            win = self._window(deep if deep else z + 1 - zt)
            holder = [win]  # the window whose certificate refuted the last prefix tested

            def refuted(t):
                if self._use_fast() and not deep:
                    ok = self._fast_window(zt, z + 1 - zt, orders[zt], t - first, arrays, eff)
                    if ok is not None:
                        holder[0] = self._fast
                        return ok is False
                holder[0] = win
                return self._window_feasible(win, zt, orders[zt][:t - first], arrays, eff, "repair_lps") is False

            # the prefix through the band is refuted (the dead end) unless the culprit
            # lies higher up: bisect (lo, end], its last point assumed refuted; on the
            # regular lattice a compiled constructive witness first guesses the longest
            # prefix of layer z - 1 with a two-layer completion, and one LP tests the next
            hi, loaded = end, None
            if near and not self._general and z + 1 < self.problem.shape[0]:
                k = int(last_witnessed(self._lat, self._win, start, direction, zt, tuple(arrays)))
                eff["repair_witnesses"] += 1
                if k >= 0 and first + k + 1 > lo:
                    lo = first + k
                    if refuted(lo + 1):
                        hi, loaded = lo + 1, lo + 1
                    else:
                        lo += 1
                elif self._local_half() > 0 and lo + 1 < hi:
                    # (wide: the known prefix's next draw first, as the compiled repair does)
                    if refuted(lo + 1):
                        hi, loaded = lo + 1, lo + 1
                    else:
                        lo += 1
            step = max(int(self._local_half()), 1) if near else 1
            while hi - lo > 1:
                # (wide: galloping up until a prefix is refuted, then bisection, as the compiled repair)
                m = min(lo + step, hi) if (step > 1 and loaded is None and hi == end) else (lo + hi) // 2
                if refuted(m):
                    hi, loaded = m, m
                else:
                    lo, loaded = m, None
            if loaded != hi and not refuted(hi):
                return None
            b = hi - 1
            cut = self._refuted_segment(holder[0], zt, orders[zt][b - first], arrays)
            if cut is None:
                return None
            if cut == "all":
                # the prefix before draw b has no completion either
                if b == first and first > proven:
                    continue  # the culprit is in the layer above
                return None
            return b, cut[0], cut[1]
        return None

    def _compiled_band(self, z, lo, first, proven, start, direction, arrays, eff, known):
        """The band just above a dead end of layer ``z`` in one compiled call (:func:`repair_kernel`).

        ``known``: its outcome when the compiled drawing loop has already made it.
        Returns ``(verdict, rep)``: ``"cut"`` with ``rep = (b, lo, hi)``, ``"none"``
        (``rep`` None: the repair does not settle the dead end), ``"up"`` (the first
        draw of the layer refuted whatever its value: the band one layer higher) or
        ``"undecided"`` (a window the compiled LP left open: the same band with
        HiGHS behind each test).
        """
        zt = z - 1
        self._compiled_window()
        if known is not None:
            st, kb, c_lo, c_hi, tests = known
        else:
            st, kb, c_lo, c_hi, tests = repair_kernel(self._lat, self._win, self._fast.tab, start, direction, zt,
                                                      lo - first, tuple(arrays),
                                                      (1e-9, self.fast_max_iter, 1e-9, 2, self._local_half()))
        eff["repair_fast"] += tests
        eff["repair_witnesses"] += int(z + 1 < self.problem.shape[0])
        if st == REPAIR_CUT:
            return "cut", (first + kb, c_lo, c_hi)
        if st == REPAIR_ALL and kb == 0 and first > proven:
            return "up", None
        if st in (REPAIR_NONE, REPAIR_ALL):
            return "none", None
        eff["repair_fast_undecided"] += 1
        return "undecided", None

    def _settle(self, z, proven, orders, cum, start, direction, arrays, eff, counts, known, memo):
        """A dead end of layer ``z`` settled by the window repair, else by the deep repair; ``(b, lo, hi)`` or None.

        ``counts = (per, deep)``: the repairs of each kind made at each dead-end
        layer (``max_repairs`` and ``max_deep_repairs`` at most), updated.
        """
        per, deep = counts
        if z <= 0:
            return None
        rep = None
        if per[z] < self.max_repairs:
            rep = self._repair(z, proven, orders, cum, start, direction, arrays, eff, known, memo)
            if rep is not None:
                per[z] += 1
                return rep
        if deep[z] < self.max_deep_repairs and self.deep_repair_layers > 0:
            rep = self._repair(z, proven, orders, cum, start, direction, arrays, eff, deep=self.deep_repair_layers)
            if rep is not None:
                deep[z] += 1
        return rep

    def _fast_window(self, z, depth, order, k, arrays, eff):
        """The repair window of rows ``z .. z + depth`` by the compiled LP in ``p``; True, False (proved) or None.

        :class:`granlp._kernels.exact_window.CompiledWindow` looks for a point or a
        Farkas combination of the window's rows in the free ``p`` (the rest of layer
        ``z`` after its first ``k`` beads in ``order``, and layer ``z + 1``); a
        combination found is mapped to multipliers of granlp's equilibrium rows and
        counts only when the compiled Farkas check verifies it there (the window
        then holds it as its certificate).  A point is a "maybe", as HiGHS's is.
        None (the LP undecided, or its certificate not verified): HiGHS decides
        (``repair_fast_undecided``).  Nothing is carried from one test to the next.
        """
        self._compiled_window()
        vis = self._fast_orders.get(z)
        if vis is None:
            vis = self._fast_orders[z] = np.asarray(order, dtype=np.int64)
        eff["repair_fast"] += 1
        ok = self._fast.test(z, arrays, vis, k, depth)
        if ok is None and self._fast.relaxed:
            # a local relaxation with a point: a witness of the prefix, the relaxation twice as
            # wide, the whole window (the steps of the compiled repair's _local_test), or HiGHS
            if depth == 2 and z + 2 < self.problem.shape[0] and prefix_witnessed(self._lat, self._win, vis, z,
                                                                                 tuple(arrays), k):
                ok = True
            else:
                for h in (2.0 * self._fast.half, 0.0):
                    ok = self._fast.test(z, arrays, vis, k, depth, half=h)
                    if not (ok is None and self._fast.relaxed):
                        break
        if ok is None:
            eff["repair_fast_undecided"] += 1
        return ok

    def _refuted_segment(self, win, z, i, arrays):
        """What is left of bead ``(z, i)``'s proposal interval after the window's certificate.

        The last verified certificate of ``win`` refutes the drawn value ``x``.  Its
        multipliers do not depend on the bead's value ``v`` and the margin of the
        check is affine in ``v`` (the bead's forces are affine in its ``p``), its
        relative test concave: it refutes every ``v`` between two values that pass.
        The check is rerun at the interval's ends and at a cut ``c`` just on the
        ``x`` side of the margin's zero; the segment from ``c`` to the end beyond
        ``x`` is removed.

        Returns
        -------
        (lo, hi), "all" or None
            The interval left; "all" when the whole interval is refuted; None when the
            checks do not allow a cut.
        """
        if isinstance(win, CompiledWindow):
            # the compiled window's certificate: the compiled cut (the one the drawing loop makes)
            st, c_lo, c_hi = segment_cut(self._lat, win.tab, win.check, z, i, tuple(arrays), 1e-9)
            return (c_lo, c_hi) if st == REPAIR_CUT else ("all" if st == REPAIR_ALL else None)
        lo, hi = float(arrays[5][z, i]), float(arrays[6][z, i])
        x = float(arrays[4][z, i])
        if not (lo < hi):
            return None
        Sigma, v1, v2, kap = self._own_box(z, i, arrays)[:4]

        def check(v):
            x1, x2 = vertex_split.py_func(Sigma, v)
            return win.recheck(i, (v1 + kap * v, v2 - kap * v, x1, x2))

        c_lo, c_hi = check(lo), check(hi)
        if c_lo.ok and c_hi.ok and c_lo.lower == c_hi.lower:
            return "all"
        if c_hi.ok or (not c_lo.ok and c_hi.margin > c_lo.margin):
            e, other, c_e, c_o = hi, lo, c_hi, c_lo
        else:
            e, other, c_e, c_o = lo, hi, c_lo, c_hi
        # (the check keeps the better sign of the multipliers: a segment is refuted only
        # between points refuted with the same sign, i.e. the same L(y))
        if not c_e.ok or not min(other, e) < x < max(other, e):
            return None
        # the margin's zero on the segment [other, x] (affine in v)
        g = (c_e.margin - c_o.margin) / (e - other)
        v0 = e - c_e.margin / g if g != 0 else other
        if not min(other, x) <= v0 <= max(other, x):
            v0 = other
        c = None
        for f in (1e-6, 1e-3, 0.03, 0.3, 1.0):
            v = x if f == 1.0 else v0 + f * (x - v0)
            chk = win.certificate if f == 1.0 else check(v)
            if chk.ok and chk.lower == c_e.lower:
                c = v
                break
        if c is None:
            return None
        return (lo, c) if e == hi else (c, hi)

    def _handover_cut(self, b, orders, cum, arrays, eff, lo, hi, w):
        """The proposal interval ``(lo, hi)`` of draw ``b``, refuted at the membership tests, cut by a window's certificate.

        When a window of 2 or 6 layers below the prefix through draw ``b`` is
        infeasible with a verified certificate, that certificate refutes a whole
        segment of the draw's values (:meth:`_refuted_segment`, as the window repair
        does), which is removed; the interval left still contains the draw's
        whole-network interval ``I``.  ``w`` is a value known to lie in ``I``: a cut
        that would remove it (round-off) is not made.
        """
        zb, kb = self._position(cum, b)
        i = orders[zb][kb]
        for depth in (2, 6):
            win = self._window(depth)
            ok = self._window_feasible(win, zb, orders[zb][:kb + 1], arrays, eff)
            if ok is False:
                cut = self._refuted_segment(win, zb, i, arrays)
                if isinstance(cut, tuple) and cut[0] <= w <= cut[1]:
                    return max(lo, cut[0]), min(hi, cut[1])
                return lo, hi
        return lo, hi

    def _first_outside(self, good, bad, w_good, orders, cum, start, direction, aux, arrays, eff):
        """The first draw outside its exact interval, between two prefix lengths.

        ``good < bad`` are prefix lengths with and without a completion.  Galloping
        back from ``bad`` then bisection, with :meth:`_member`.  Returns ``(b, w)``:
        the prefix of length ``b`` has a completion, that of ``b + 1`` has none, so
        draw number ``b`` (0-based) lies outside its exact interval; ``w`` is a value
        inside it.
        """
        W = max(1, int(self.problem.geometry.mask.sum(axis=1).max()))
        step = W
        t = bad - step
        while t > good:
            ok, w = self._member(t, orders, cum, start, direction, aux, arrays, eff)
            if ok:
                good, w_good = t, w
                break
            bad = t
            step *= 2
            t = bad - step
        while bad - good > 1:
            m = (good + bad) // 2
            ok, w = self._member(m, orders, cum, start, direction, aux, arrays, eff)
            if ok:
                good, w_good = m, w
            else:
                bad = m
        if w_good is None:  # the empty prefix, not tested yet: does the piling have a network?
            ok, w_good = self._member(good, orders, cum, start, direction, aux, arrays, eff)
            if not ok:
                raise BuilderStalledError("no network exists for this piling (verified LP certificate)",
                                          dict(eff))
        return good, w_good

    def _build_exact(self, rng, start, direction, arrays, eff, t0=0):
        """Lazy rejection sampling with shrinkage: the exact sequential measure.

        Each bead's value is proposed uniformly in its window interval (an outer
        bound of its exact interval ``I``, restricted by earlier rejections); a
        proposal is kept iff it lies in ``I``.  Membership is decided lazily: a
        complete network proves every draw in it, and at a dead end of the window
        the first draw outside its exact interval is located (:meth:`_first_outside`)
        and rejected: the interval it may be redrawn from shrinks to the side of a
        value known to be in ``I`` (``I`` is an interval, so it is kept whole), the
        draws after it are discarded and the sampler goes on from there.  The value
        finally kept is uniform on ``I`` whatever the order of the tests, because
        each accept/reject decision depends on the proposal and the draws before it
        only.
        """
        D = self.problem.shape[0]
        # fresh window models for every network (and every completion): a warm basis
        # left by the previous one would change which certificate a repair finds, so
        # the result would depend on what the sampler drew before, not on its seed alone
        self._windows = {}
        self._fast_orders = {}  # (the visiting order of a layer is the network's)
        orders, cum = None, None  # the visiting order, built at the first dead end
        if t0:
            orders, cum = self._orders(start, direction)
        aux = rng.spawn(1)[0]
        keff = np.zeros(len(EFFORT_FIELDS), dtype=np.int64)
        proven, w_proven = int(t0), None
        shrink = None  # (bead position, lo, hi, first width) of the bead after the proven prefix
        history = []  # the proven prefixes (and witness values) before the current one
        rejected = []
        per = np.zeros(D + 1, dtype=np.int64)  # window repairs per dead-end layer (and the compiled loop's count)
        deep = np.zeros(D, dtype=np.int64)  # deep repairs per dead-end layer
        repaired = []
        loop = self._repair_loop_start(arrays, per)
        memo = None  # (wide pilings) the dead-end layer and the draw of the last repair of its first band
        z, rk = self._position(cum, proven) if t0 else (0, 0)
        ovr = (-math.inf, math.inf)
        try:
            while True:
                if loop is not None:
                    # the compiled loop while its repairs settle every dead end (the same draws and decisions)
                    z, status = self._repair_loop(loop, z, rk, ovr, proven, start, direction, rng, arrays, keff, eff,
                                                  rejected, repaired)
                else:
                    z, status = self._kernel(z, D, start, direction, rng, arrays, keff, resume_k=rk, ovr=ovr)
                if status != DEAD_END:
                    break
                eff["dead_ends"] += 1
                if orders is None:
                    orders, cum = self._orders(start, direction)
                known = loop.pop("known", None) if loop is not None else None
                if loop is not None:
                    memo = loop.pop("memo", None)
                rep = self._settle(z, proven, orders, cum, start, direction, arrays, eff, (per, deep), known, memo)
                if rep is not None:
                    # a draw refuted by a window's verified certificate, and the segment of its
                    # interval the certificate refutes removed: redraw it from the rest
                    b, lo, hi = rep
                    zb, kb = self._position(cum, b)
                    memo = (z, b) if zb == z - 1 else None
                    if loop is not None:
                        loop["memo"] = memo
                    eff["repairs"] += 1
                    eff["rejections"] += 1
                    eff["discarded_layers"] += z - zb
                    self._rejection_budget(eff)
                    rejected.append((b, zb, orders[zb][kb], arrays[4][zb, orders[zb][kb]]))
                    repaired.append((*rejected[-1], lo, hi))
                    z, rk, ovr = zb, kb, (lo, hi)
                    continue
                memo = None
                if z > 0:
                    eff["repair_handovers"] += 1
                b, w = self._first_outside(proven, int(cum[z]), w_proven, orders, cum, start, direction, aux,
                                           arrays, eff)
                while True:
                    zb, kb = self._position(cum, b)
                    i = orders[zb][kb]
                    x = arrays[4][zb, i]
                    # the interval the proposal was drawn from (the window's, intersected
                    # with the earlier shrinks of this draw)
                    lo, hi = arrays[5][zb, i], arrays[6][zb, i]
                    width0 = shrink[3] if shrink is not None and shrink[0] == b else hi - lo
                    if x > w:
                        hi = x
                    else:
                        lo = x
                    lo, hi = self._handover_cut(b, orders, cum, arrays, eff, lo, hi, w)
                    if hi - lo > 1e-9 * width0 or not history:
                        break  # (also when the witness value lies outside the window's interval)
                    # the interval of draw b has shrunk to a point within round-off around
                    # the witness value: prefix b has a completion only within the solvers'
                    # tolerance (an LP witness on the edge of the feasible set).  It is
                    # treated as having none, and the first draw outside its interval is
                    # located again before it
                    eff["lp_undecided"] += 1
                    proven, w_proven = history.pop()
                    b, w = self._first_outside(proven, b, w_proven, orders, cum, start, direction, aux, arrays, eff)
                    shrink = None
                eff["rejections"] += 1
                eff["discarded_layers"] += z - zb
                self._rejection_budget(eff)
                shrink = (b, lo, hi, width0)
                rejected.append((b, zb, i, x))
                if b != proven:
                    history.append((proven, w_proven))
                proven, w_proven = b, w
                z, rk, ovr = zb, kb, (lo, hi)
        finally:
            # the kernel's counts of this attempt added to those of earlier attempts (also
            # when it is abandoned: its draws were made)
            for k, v in zip(EFFORT_FIELDS, keff):
                if k != "dead_ends":
                    eff[k] = eff.get(k, 0) + int(v)
        self.last_rejections = rejected
        self.last_repairs = repaired

    def _compiled_window(self):
        """The compiled repair window of the sampler's lattice, built at its first use."""
        if self._fast is None:
            self._fast = CompiledWindow(self._lat, self._form, max_iter=self.fast_max_iter, half=self._local_half())
        return self._fast

    def _use_fast(self):
        """Whether the repair's windows go to the compiled LP first (the regular lattice)."""
        return not self._general

    def _local_half(self):
        """Half-width of the compiled window's local relaxation: 0 (the whole window) up to ``fast_width``."""
        return 0.0 if self.problem.shape[1] <= self.fast_width else float(self.fast_local)

    def _repair_loop_start(self, arrays, per):
        """The state of the compiled drawing loop of a network (regular lattice), or None."""
        if not self._use_fast() or self.window != 1:
            return None
        self._compiled_window()
        rec = np.empty((min(self.max_fallbacks + 1, 100000), 6))
        return {"rec": rec, "per": per, "seen": 0, "counts": np.zeros(len(LOOP_FIELDS), dtype=np.int64)}

    def _repair_loop(self, loop, z, rk, ovr, proven, start, direction, rng, arrays, keff, eff, rejected, repaired):
        """Draw from ``(z, rk)`` by :func:`granlp.samplers._propagate.repair_loop`; ``(z, status)`` as :meth:`_kernel`.

        The loop's repairs are added to the effort record and to ``rejected``,
        ``repaired`` as the Python loop adds its own.
        """
        memo = loop.get("memo") or (-1, 0)
        state = np.array([z, rk, ovr[0], ovr[1], proven, -1, 0, 0, 0, 0, memo[0], memo[1]], dtype=float)
        counts = loop["counts"]
        counts[:] = 0
        limits = (int(self.max_repairs), int(self.max_fallbacks - (eff["rejections"] - self._rejections_at)), 1e-9,
                  int(self.fast_max_iter), 1e-9, self._local_half(), int(self.repair_layers))
        code = repair_loop(self._lat, self._win, self._fast.tab, start, direction, rng, state, tuple(arrays), keff,
                           counts, (loop["rec"], loop["per"]), limits)
        for k, v in zip(LOOP_FIELDS, counts):
            eff[k] += int(v)
        rec, n = loop["rec"], int(loop["per"][-1])
        for j in range(loop["seen"], min(n, rec.shape[0])):
            b, zb, i, x, lo, hi = rec[j]
            rejected.append((int(b), int(zb), int(i), float(x)))
            repaired.append((*rejected[-1], float(lo), float(hi)))
        loop["seen"] = n
        if code == LOOP_BUDGET:
            raise _Restart("rejection budget exhausted")
        loop["known"] = None if state[5] < 0 else (int(state[5]), int(state[6]), float(state[7]), float(state[8]),
                                                   int(state[9]))
        loop["memo"] = (int(state[10]), int(state[11])) if state[10] >= 0 else None
        return int(state[0]), (OK if code == LOOP_DONE else DEAD_END)

    def complete(self, net, start, direction, t, seed=None):
        """Draw the rest of a network by the exact sequential measure, its first draws given.

        Parameters
        ----------
        net : Networks
            One network (``len(net) == 1``) of this sampler's problem; its first ``t``
            beads in the visiting order are kept, the others redrawn.
        start, direction : numpy.ndarray of int, shape (depth,)
            The visiting order (:meth:`visiting_order`).
        t : int
            Number of draws kept (``0 <= t <` number of beads).  They must have a
            completion (else :class:`~granlp.BuilderStalledError`).
        seed : int, SeedSequence or Generator, optional

        Returns
        -------
        Networks
            Verified by the shared checker; its effort record as :meth:`draw`'s.

        Notes
        -----
        Needs ``fallback="exact"`` (the other fallbacks change the measure).  The
        conditional law of draw ``t`` is uniform on its exact interval, which is what
        ``tests/test_exact.py`` tests.
        """
        from .base import seed_sequence

        if self.fallback != "exact":
            raise InvalidParameterError("complete() needs fallback='exact'")
        D, W = self.problem.shape
        n_beads = int(self.problem.geometry.mask.sum())
        if isinstance(t, bool) or int(t) != t or not 0 <= t < n_beads:
            raise InvalidParameterError(f"t must be an integer in [0, {n_beads}), got {t!r}")
        if len(net) != 1:
            raise InvalidParameterError(f"complete() takes one network, got {len(net)}")
        start = np.asarray(start, dtype=np.int64)
        direction = np.asarray(direction, dtype=np.int64)
        q1, q2, s1, s2 = (np.array(np.asarray(a, dtype=float)[0]) for a in (net.q1, net.q2, net.s1, net.s2))
        arrays = [q1, q2, s1, s2, s1 - s2, np.full((D, W), np.nan), np.full((D, W), np.nan)]
        ss = seed_sequence(seed)
        rng = np.random.default_rng(ss)
        eff = self._new_effort()
        self._whole_lps_at = self._rejections_at = 0
        try:
            self._build_exact(rng, start, direction, arrays, eff, t0=int(t))
        except _Restart as e:
            raise BuilderStalledError(f"exact fallback: {e}", eff) from None
        return self._verified(arrays[:4], eff, ss)

    def _new_effort(self):
        eff = {"dead_ends": 0, "fallbacks": 0, "redraws": 0, "certified_redraws": 0, "lp_redraws": 0,
               "undone_layers": 0, "lp_intervals": 0, "lp_calls": 0, "lp_seconds": 0.0, "draws": 0}
        if self.fallback == "exact":
            eff.update({"rejections": 0, "discarded_layers": 0, "membership_tests": 0, "witnesses": 0,
                        "window_witnesses": 0, "lp_witnesses": 0, "lp_whole": 0,
                        "lp_undecided": 0, "witness_draws": 0, "repairs": 0, "repair_lps": 0, "repair_witnesses": 0,
                        "repair_handovers": 0, "repair_fast": 0, "repair_fast_undecided": 0, "restarts": 0})
        return eff

    def build(self, rng):
        """Draw one network; returns ``(q1, q2, s1, s2, p, plo, phi, effort)`` unchecked.

        ``plo, phi`` hold the interval each bead's ``p`` was drawn from.  The work is
        done by the sampler's strategy (:attr:`strategy`): exact rejection
        (``fallback="exact"``), LP-exact layers (``method="lp"``), or the window's
        dead-end loop with its fallback (:class:`DeadEndLoop`).

        Parameters
        ----------
        rng : numpy.random.Generator
            The network's random stream.

        Returns
        -------
        q1, q2, s1, s2 : numpy.ndarray, shape (depth, width)
            The forces (units of the bead weight), not yet checked.
        p, plo, phi : numpy.ndarray, shape (depth, width)
            Each bead's ``p`` and the interval it was drawn from.
        effort : dict
            The cost record.
        """
        rng = np.random.default_rng(rng)
        D, W = self.problem.shape
        start = rng.integers(0, W, size=D)
        direction = np.where(rng.random(D) < 0.5, -1, 1).astype(np.int64)
        arrays = [np.zeros((D, W)) for _ in range(7)]
        eff = self._new_effort()
        self.strategy.build(self, rng, start, direction, arrays, eff)
        eff["lp_seconds"] = float(eff["lp_seconds"])
        if self.record_intervals:
            self.last_intervals = (arrays[5], arrays[6])
        return (*arrays, eff)

    @property
    def strategy(self):
        """How :meth:`build` draws a network and meets dead ends (a strategy object).

        :class:`ExactRejection` for ``fallback="exact"``, :class:`LPLayers` for
        ``method="lp"``, else a :class:`DeadEndLoop` around the fallback
        (:class:`RaiseFallback`, :class:`RedrawFallback`, :class:`CertifyFallback`,
        :class:`LPFallback`).
        """
        if self.fallback == "exact":
            return ExactRejection()
        if self.method == "lp":
            return LPLayers()
        return DeadEndLoop(FALLBACK_STRATEGIES[self.fallback]())

    def _window_step(self, z, start, direction, rng, arrays, keff, certify, eff):
        """Draw from layer ``z`` on with the window; ``(z, status)`` where it stopped (dead end or done)."""
        D = self.problem.shape[0]
        if not certify:
            return self._kernel(z, D, start, direction, rng, arrays, keff)
        resume_k, ovr = 0, (-math.inf, math.inf)
        while True:
            z, status, kk = certify_kernel(self._lat, self._win, start, direction, rng, z, D,
                                           (resume_k, *ovr), self.cert_shrink, tuple(arrays), keff)
            if status != NEED_LP:
                return z, status
            r = self._window2_range(z, kk, start, direction, arrays, eff)
            if r is None:
                return z, DEAD_END  # no completion over two layers: a dead end
            # keep clear of the LP's round-off (feasibility tolerance 1e-9 in units
            # of <C>): a relative 1e-6 of the width inside
            d = 1e-6 * max(r[1] - r[0], 0.0)
            resume_k, ovr = kk, (r[0] + d, r[1] - d)

    def _lp_recover(self, z, start, direction, rng, arrays, eff, state):
        """The LP fallback at a dead end of layer ``z``: redraw layers ``zb .. z - 1`` LP-exactly; returns ``z``.

        ``zb`` is the deepest layer above ``z`` whose upper part still has a
        completion over the fallback window (checked by LP).
        """
        D = self.problem.shape[0]
        certify = self.method == "certify"
        zb = z - 1
        # the fallback LP looks deeper than the window that dead-ended, and at
        # least down to the layer below the dead end (one layer deeper at each
        # repeated LP fallback for the same layer)
        fw = max(self.fallback_window, 3) if certify else self.fallback_window
        again = state["lp_tries"].get(z, 0)
        state["lp_tries"][z] = again + 1

        def bottom(zz):
            return min(D - 1, max(zz + fw, z + 1 + again))

        while True:
            lp = WindowLP(self._form, zb, bottom(zb), arrays[:4])
            feas = lp.feasible()
            eff["lp_calls"] += 1
            if feas or zb == 0:
                break
            zb -= 1
        if not feas:
            raise BuilderStalledError("no network exists for this lid (LP infeasible from the top)", eff)
        eff["undone_layers"] += z - zb
        eff["lp_redraws"] += 1
        # redraw every layer from zb to z-1 with LP-exact intervals over a window
        # reaching below the dead end: layer z is then a feasible one-layer system
        eff["lp_calls"] -= 1  # the feasibility solve is counted again below
        for zz in range(zb, z):
            if zz > zb:
                lp = WindowLP(self._form, zz, bottom(zz), arrays[:4])
            ok, _ = self._lp_layer(zz, start, direction, rng, arrays, eff, fw, lp)
            if not ok:
                raise BuilderStalledError(f"fallback LP infeasible at layer {zz}", eff)
        return z

    def _draw(self, rng):
        q1, q2, s1, s2, p, plo, phi, effort = self.build(rng)
        return (q1, q2, s1, s2), effort


# ---------------------------------------------------------------------------
# Strategies: how a network is drawn, and what happens at a dead end
# ---------------------------------------------------------------------------


class ExactRejection:
    """``fallback="exact"``: lazy rejection with membership tests (:meth:`ExactSampler._build_exact`)."""

    def build(self, sampler, rng, start, direction, arrays, eff):
        """Draw a whole network into ``arrays``, effort into ``eff``.

        An attempt that exhausts the rejection budget (``max_fallbacks``) or needs more
        than ``max_whole_lps`` whole-network LPs is abandoned and the network drawn
        again from its first layer, the random stream going on (``effort["restarts"]``;
        after ``max_restarts``, :class:`~granlp.BuilderStalledError`).  The budgets
        are counts, so a network still depends on its seed alone.  Such a history has
        reached a sliver of the polytope thinner than the solvers' tolerance (26 of
        10,000 networks of 15 x 2000 at mu = 0.2, none of 10,000 of 15 x 1000 at
        mu = 0.4; docs/exact.md); drawing it again
        conditions the measure on not reaching one, a change of at most the
        restart rate in total variation, which the effort record counts.
        """
        for attempt in range(sampler.max_restarts + 1):
            sampler._whole_lps_at = eff["lp_whole"] + eff["lp_undecided"]
            sampler._rejections_at = eff["rejections"]
            try:
                sampler._build_exact(rng, start, direction, arrays, eff)
                return
            except _Restart as e:
                reason = str(e)
                if attempt == sampler.max_restarts:
                    break
                eff["restarts"] += 1
                for a in arrays:
                    a[...] = 0.0
        raise BuilderStalledError(f"exact fallback: {reason} ({sampler.max_restarts} restarts)", eff)


class LPLayers:
    """``method="lp"``: every layer with LP-exact intervals over ``lp_window`` layers."""

    def build(self, sampler, rng, start, direction, arrays, eff):
        """Draw a whole network into ``arrays``, effort into ``eff``."""
        for z in range(sampler.problem.shape[0]):
            ok, _ = sampler._lp_layer(z, start, direction, rng, arrays, eff, sampler.lp_window, None)
            if not ok:
                eff["dead_ends"] += 1
                raise BuilderStalledError(f"window LP infeasible at layer {z} (lp_window={sampler.lp_window})", eff)


class DeadEndLoop:
    """Draw by the window (propagation or certificates); hand each dead end to ``fallback``.

    Parameters
    ----------
    fallback : RaiseFallback, RedrawFallback, CertifyFallback or LPFallback
        Its ``recover(sampler, z, ...)`` returns the layer to go on from.
    """

    def __init__(self, fallback):
        self.fallback = fallback

    def build(self, sampler, rng, start, direction, arrays, eff):
        """Draw a whole network into ``arrays``, effort into ``eff``."""
        D = sampler.problem.shape[0]
        certify = sampler.method == "certify"
        fields = CERT_EFFORT_FIELDS if certify else EFFORT_FIELDS
        keff = np.zeros(len(fields), dtype=np.int64)
        state = {"tries": {}, "lp_tries": {}}
        z = 0
        while z < D:
            z, status = sampler._window_step(z, start, direction, rng, arrays, keff, certify, eff)
            if status != DEAD_END:
                break
            # a dead end at layer z: the layers above have no completion in the window
            eff["dead_ends"] += 1
            if isinstance(self.fallback, RaiseFallback) or z == 0 or eff["fallbacks"] >= sampler.max_fallbacks:
                eff.update({k: int(v) for k, v in zip(fields, keff) if k != "dead_ends"})
                raise BuilderStalledError(
                    f"exact sampler (window {sampler.window}) met a dead end at layer {z}"
                    + (" (fallback budget exhausted)" if eff["fallbacks"] >= sampler.max_fallbacks else ""), eff)
            eff["fallbacks"] += 1
            z = self.fallback.recover(sampler, z, start, direction, rng, arrays, eff, state)
        lp_draws = eff["draws"]
        eff.update({k: int(v) for k, v in zip(fields, keff) if k != "dead_ends"})
        eff["draws"] += lp_draws


class RaiseFallback:
    """``fallback="raise"``: a dead end raises :class:`~granlp.BuilderStalledError` (in :class:`DeadEndLoop`)."""

    def recover(self, sampler, z, start, direction, rng, arrays, eff, state):  # pragma: no cover - never called
        raise BuilderStalledError(f"dead end at layer {z}", eff)


class LPFallback:
    """``fallback="lp"``: redraw from the deepest layer with an LP completion (:meth:`ExactSampler._lp_recover`)."""

    def recover(self, sampler, z, start, direction, rng, arrays, eff, state):
        """Repair the dead end at layer ``z``; returns the layer to draw next."""
        return sampler._lp_recover(z, start, direction, rng, arrays, eff, state)


class RedrawFallback(LPFallback):
    """``fallback="redraw"``: undo ``1 + n // 8`` layers at the ``n``-th try, LP after ``max_redraws``."""

    def recover(self, sampler, z, start, direction, rng, arrays, eff, state):
        """Repair the dead end at layer ``z``; returns the layer to draw next."""
        tries = state["tries"]
        if tries.get(z, 0) < sampler.max_redraws:
            # undo the k layers above and draw them again (fresh random numbers,
            # same order); k grows by one every 8 tries at this layer
            k = min(1 + tries.get(z, 0) // 8, z)
            tries[z] = tries.get(z, 0) + 1
            eff["redraws"] += 1
            eff["undone_layers"] += k
            return z - k
        return super().recover(sampler, z, start, direction, rng, arrays, eff, state)


class CertifyFallback(LPFallback):
    """``fallback="certify"``: redraw the layer above with the exact two-layer window once, then LP."""

    def recover(self, sampler, z, start, direction, rng, arrays, eff, state):
        """Repair the dead end at layer ``z``; returns the layer to draw next."""
        tries = state["tries"]
        if sampler.method != "certify" and tries.get(z, 0) == 0:
            # redraw the layer above with the exact two-layer window: its draws then
            # leave layer z a feasible one-layer system
            tries[z] = 1
            if sampler._certify_layer(z - 1, start, direction, rng, arrays, eff):
                eff["certified_redraws"] += 1
                eff["undone_layers"] += 1
                return z  # z is the layer after the redrawn one
        return super().recover(sampler, z, start, direction, rng, arrays, eff, state)


#: The fallback strategy of each ``fallback`` name (``"exact"`` is :class:`ExactRejection`).
FALLBACK_STRATEGIES = {"raise": RaiseFallback, "lp": LPFallback, "redraw": RedrawFallback, "certify": CertifyFallback}
