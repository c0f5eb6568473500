"""LP vertex sampler: one vertex of the network polytope per random objective.

Each network is the optimum of the whole-network LP (:mod:`granlp.lp`) for an
objective drawn at random.  The vertices of a polytope are not sampled uniformly by
random objectives: a vertex is drawn with the probability that the objective falls
in its normal cone, so **the objective's distribution defines the measure** and is
an explicit option (``objective``):

``"p"`` (default)
    ``c . x = sum_k g_k p_k / <C(z_k)>`` with ``g_k ~ N(0, 1)`` i.i.d.: a Gaussian on
    each bead's free parameter ``p = s1 - s2``, rescaled by the exact mean charge of
    its layer so that every layer weighs the same.
``"all"``
    ``g ~ N(0, 1)`` on each of the four variables ``(q1, q2, s1, s2)`` of every
    bead, divided by ``<C(z)>`` (the q-coefficients only reward or penalise
    redistribution of charge; the s-coefficients the horizontal forces).
``"p-raw"``
    Gaussian on ``p`` in physical units: the deep layers, whose forces are
    ``O(z)``, dominate the objective (shown for contrast).

Per network the sampler records (``effort``): ``iterations``, ``solve_time``,
``n_active`` (contact constraints at their limit: Coulomb edges, an open contact
counting its two edges; a vertex has at least ``n_beads``), ``n_open`` (contacts
with ``q = 0``), ``vertex`` (1 for an exact basic solution, HiGHS; 0 for an
interior-point optimum, Clarabel, whose active set is counted at relative tolerance
1e-6), ``active_hash`` (a 63-bit hash of the active set; equal hashes mean the
same vertex: :func:`duplicate_vertices` flags, in any collection of networks, those
whose vertex came earlier, the same whatever the workers or runs that drew them), and
``fallback`` (1 when the Clarabel optimum failed the checker and the same
objective was solved again by HiGHS: same vertex, same measure).  Since
Clarabel's optima are purified (:meth:`granlp.lp.LinearProgram.purify`), both
backends normally return exact vertices, and the same vertex for the same seed.
"""

import time

import numpy as np

from ..errors import InvalidParameterError
from ..options import Option
from .base import IndependentSampler

__all__ = ["VertexSampler", "OBJECTIVES", "duplicate_vertices"]

#: Objective distributions (see the module docstring).
OBJECTIVES = ("p", "all", "p-raw")


class VertexSampler(IndependentSampler):
    """Random-objective vertices of the whole-network LP.

    Parameters
    ----------
    problem : Problem
    backend : {"clarabel", "highs", "cvxpy"}
        Default Clarabel, the fastest by measurement.  HiGHS: interior point + crossover (exact vertices, ~40 s CPU at 15 x 1000);
        Clarabel (direct API or through cvxpy): interior point purified into the
        exact vertex (1.75 s CPU at 15 x 1000, measured by ``scripts/bench_lp.py``).
    objective : {"p", "all", "p-raw"}
        Distribution of the random objective (module docstring).
    method : {"ipm", "simplex"}, optional
        HiGHS method (default ``"ipm"``).
    time_limit : float, optional
        Seconds per solve; exceeding it raises :class:`~granlp.SolverError`.
    """

    name = "lp-vertex"

    def __init__(self, problem, backend="clarabel", objective="p", method=None, time_limit=None):
        super().__init__(problem)
        from ..lp.backends import BACKENDS

        if backend not in BACKENDS:
            raise InvalidParameterError(f"unknown backend {backend!r}; choose one of {', '.join(BACKENDS)}")
        if objective not in OBJECTIVES:
            raise InvalidParameterError(f"unknown objective {objective!r}; choose one of {', '.join(OBJECTIVES)}")
        self.backend = backend
        self.objective = objective
        self.method = method
        self.time_limit = time_limit
        self._lp = None

    @property
    def lp(self):
        """The :class:`~granlp.lp.LinearProgram` (assembled on first use, then reused)."""
        if self._lp is None:
            from ..lp.program import LinearProgram

            self._lp = LinearProgram(self.problem, backend=self.backend, method=self.method,
                                     time_limit=self.time_limit)
        return self._lp

    def random_objective(self, rng):
        """Draw an objective vector (physical units, (4N,)) from the chosen distribution.

        Parameters
        ----------
        rng : numpy.random.Generator or seed
            The network's random stream.

        Returns
        -------
        numpy.ndarray, shape (4N,)
            Coefficients of ``(q1, q2, s1, s2)`` per bead (physical units).
        """
        rng = np.random.default_rng(rng)
        F = self.lp.formulation
        N = F.n_beads
        scale = F.layer_mean[F.bead_z]
        c = np.zeros(F.n_vars)
        if self.objective == "all":
            c[:] = rng.standard_normal(F.n_vars) / np.repeat(scale, 4)
        else:
            g = rng.standard_normal(N)
            if self.objective == "p":
                g = g / scale
            c[2::4] = g
            c[3::4] = -g
        return c

    def _fallback_lp(self):
        """HiGHS program of the same problem (interior point + crossover: an exact vertex)."""
        if getattr(self, "_lp_fallback", None) is None:
            from ..lp.program import LinearProgram

            self._lp_fallback = LinearProgram(self.problem, backend="highs", time_limit=self.time_limit)
        return self._lp_fallback

    def _draw(self, rng):
        from ..errors import SolverError

        lp = self.lp
        c = self.random_objective(rng)
        lp.set_objective(c)
        t0 = time.perf_counter()
        fallback = 0
        try:
            res = lp.solve()
        except SolverError:
            # An interior-point optimum that could not be purified into its vertex and
            # whose rebuilt point misses the checker (seen with per-contact angles, where
            # an open contact pins p through 1/kappa): the same objective, hence the same
            # vertex, from HiGHS's crossover.  The measure is unchanged.
            if self.backend == "highs":
                raise
            lp = self._fallback_lp()
            lp.set_objective(c)
            res = lp.solve()
            fallback = 1
        dt = time.perf_counter() - t0
        if not res.optimal:
            raise SolverError(f"LP vertex sampler: the program is {res.status} ({res.raw_status})", res.raw_status)
        tol = 1e-9 if res.vertex else 1e-6
        sig = lp.active_signature(res.x, tol)
        effort = {
            "iterations": res.iterations, "solve_time": dt, "n_active": res.n_active, "n_open": res.n_open,
            "n_beads": lp.n_beads, "vertex": int(res.vertex), "active_hash": _hash63(sig), "fallback": fallback,
        }
        return lp.formulation.to_arrays(res.x), effort

    OPTIONS = (
        Option("backend", str, "clarabel", "LP backend: clarabel (direct API, interior point purified into the exact "
               "vertex; ~25x faster than HiGHS at 15 x 1000), highs (IPM + crossover) or cvxpy (Clarabel through "
               "cvxpy)", choices=("highs", "clarabel", "cvxpy")),
        Option("objective", str, "p", "random objective: p (Gaussian on p / <C(z)>), all (Gaussian on every "
               "variable / <C(z)>), p-raw (Gaussian on p, physical units)", choices=OBJECTIVES),
        Option("method", str, None, "HiGHS method: ipm (+ crossover), simplex (dual), primal (warm after objective "
               "changes)", choices=("ipm", "simplex", "primal"), none="ipm"),
        Option("time_limit", float, None, "time limit per LP solve", unit="s", low=0.0, low_open=True,
               none="no limit"),
    )


def _hash63(signature):
    """A 63-bit integer hash of an active-set signature (bytes), stable across processes."""
    import hashlib

    return int.from_bytes(hashlib.blake2b(signature, digest_size=8).digest(), "little") >> 1


def duplicate_vertices(networks):
    """Flag the networks whose vertex (active set) appeared earlier in the collection.

    Parameters
    ----------
    networks : Networks
        Drawn by :class:`VertexSampler` (their effort record holds ``active_hash``).

    Returns
    -------
    numpy.ndarray of bool, shape (len(networks),)
        True where an earlier network of ``networks`` has the same active set: the
        objectives of the two draws gave the same vertex.  Depends on the networks
        only, not on how (workers, runs) they were drawn.
    """
    h = networks.effort.get("active_hash")
    if h is None:
        from ..errors import InvalidParameterError

        raise InvalidParameterError("duplicate_vertices needs networks from the lp-vertex sampler (effort 'active_hash')")
    h = np.asarray(h, dtype=np.int64)
    _, first = np.unique(h, return_index=True)
    out = np.ones(h.size, dtype=bool)
    out[first] = False
    return out
