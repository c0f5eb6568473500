"""Clarabel backend: Clarabel's own Python API.

It solves the edge form of :meth:`granlp.lp.LinearProgram.standard_form` with
Clarabel's interior-point method (``direct_solve_method="qdldl"``, which measured
faster than the default on 2 cores).  Clarabel's conic form is
``min c.u  s.t.  A u + s = b, s in K``: the equilibrium rows, equality extra rows
and the fixed beads' edge weights form the zero cone; ``u >= 0`` of the free beads
and the one-sided extra rows the nonnegative cone.

An interior-point optimum is a point within the solver tolerance of the optimal
face, not a basic solution.  granlp turns it into the exact vertex it approaches
(:func:`granlp.lp.purify.purify`: zero set by the indicator ``u_j < d_j`` with
``d`` Clarabel's duals of ``u >= 0``, the rest solved exactly; about 0.1 s at
15 x 100) and labels the answer ``vertex=True``; when that identification fails (or
the program has extra rows), the interior point is kept, labelled ``vertex=False``,
and its active contact constraints are counted at relative tolerance 1e-6.  In
both cases the network is rebuilt exactly from its ``p`` values and checked like
any other (:func:`granlp.lp.verify.check_result`).

Infeasibility: Clarabel's ``z`` (``A^T z = 0``, ``b^T z < 0``) restricted to the
equilibrium and extra rows is handed to granlp's own Farkas check.
"""

import numpy as np
import scipy.sparse as sp

from ...errors import SolverError
from . import RawSolution, stale

__all__ = ["ClarabelBackend", "ClarabelSettings", "FormSolver", "conic_rows", "max_slack_point", "row_multipliers",
           "solve_form"]

_OPTIMAL = ("Solved", "AlmostSolved")
_INFEASIBLE = ("PrimalInfeasible", "AlmostPrimalInfeasible")
_UNBOUNDED = ("DualInfeasible", "AlmostDualInfeasible")
_FORMS = ("auto", "dual", "primal")


class ClarabelSettings:
    """Clarabel's options as both Clarabel backends take them.

    Parameters
    ----------
    tol : float
        Gap and feasibility tolerances (default 1e-12: the purification into a vertex
        needs the zero set to be clear; at 1e-8 it failed at 15 x 300).
    direct_solve_method : str
        Default ``"qdldl"`` (faster than ``"auto"`` on 2 cores).
    max_iter : int
    form : {"auto", "dual", "primal"}
        See :class:`ClarabelBackend`.
    **extra
        Any other ``clarabel.DefaultSettings`` attribute.
    """

    def __init__(self, tol=1e-12, direct_solve_method="qdldl", max_iter=200, form="auto", **extra):
        if form not in _FORMS:
            raise SolverError(f"unknown Clarabel form {form!r}; use one of {', '.join(_FORMS)}")
        self.form = form
        self.values = dict(extra, direct_solve_method=direct_solve_method, max_iter=int(max_iter),
                           presolve_enable=False,  # needed for update(...)
                           **{k: float(tol) for k in ("tol_gap_abs", "tol_gap_rel", "tol_feas", "tol_ktratio")})

    def keywords(self, time_limit):
        """The settings as keywords (``time_limit`` added when finite)."""
        kw = dict(self.values)
        if time_limit is not None and np.isfinite(time_limit):
            kw["time_limit"] = float(time_limit)
        return kw


def solve_form(settings, sf, what):
    """``"dual"`` or ``"primal"``: the form a Clarabel backend solves ``sf`` in.

    The dual form needs a program without extra rows (``row_lo == row_hi``).
    """
    all_eq = bool(np.all(sf["row_lo"] == sf["row_hi"]))
    kind = "dual" if (settings.form == "dual" or (settings.form == "auto" and all_eq)) else "primal"
    if kind == "dual" and not all_eq:
        raise SolverError(f"the dual form of the {what} backend needs a program without extra rows")
    return kind


def conic_rows(sf):
    """Split the standard form into Clarabel's zero-cone and nonnegative-cone rows.

    Returns
    -------
    A : scipy.sparse.csc_matrix
    b : numpy.ndarray
    n_zero, n_nonneg : int
    mapping : tuple
        For :func:`row_multipliers`: where each standard-form row went.
    """
    A = sf["A"].tocsr()
    m, n = A.shape
    rlo, rhi = sf["row_lo"], sf["row_hi"]
    clo, chi = sf["col_lo"], sf["col_hi"]
    eq = rlo == rhi
    hi_rows = np.flatnonzero(~eq & np.isfinite(rhi))
    lo_rows = np.flatnonzero(~eq & np.isfinite(rlo))
    eq_rows = np.flatnonzero(eq)
    fixed = np.flatnonzero(clo == chi)
    free = np.flatnonzero(clo != chi)
    I = sp.identity(n, format="csr")
    blocks = [A[eq_rows], I[fixed], A[hi_rows], -A[lo_rows], -I[free]]
    b = np.concatenate([rlo[eq_rows], clo[fixed], rhi[hi_rows], -rlo[lo_rows], -clo[free]])
    n_zero = eq_rows.size + fixed.size
    Ac = sp.vstack(blocks).tocsc()
    off_hi = n_zero
    off_lo = off_hi + hi_rows.size
    return Ac, b, n_zero, Ac.shape[0] - n_zero, (eq_rows, hi_rows, lo_rows, off_hi, off_lo)


def row_multipliers(z, m, mapping):
    """Clarabel/cvxpy duals ``z`` of the conic rows -> multipliers of the ``m`` standard-form rows."""
    eq_rows, hi_rows, lo_rows, off_hi, off_lo = mapping
    y = np.zeros(m)
    y[eq_rows] = z[: eq_rows.size]
    y[hi_rows] += z[off_hi: off_hi + hi_rows.size]
    y[lo_rows] -= z[off_lo: off_lo + lo_rows.size]
    return y


def max_slack_point(model, tol=1e-10, max_iter=200):
    """A point of a small LP as far inside the chosen bounds as it goes: ``max t`` with those columns ``>= t``.

    ``model`` is plain data (:meth:`granlp.lp.LinearProgram.window_model`): rows
    ``row_lo <= A x <= row_hi``, columns ``col_lo <= x <= col_hi`` (fixed where
    equal).  Every column of ``free_cols`` (its ``col_lo`` finite) gets ``x_j -
    col_lo_j >= t``, and ``t <= 1``; the rest stays as it is.  In the edge form the
    columns are the edge weights of the contact cones, so ``t`` is how far inside
    every contact law of the free beads the point lies.  Solved by Clarabel's interior point.
    The point is a solver's point, within its tolerance, not a proof: a start for a
    witness that is then rebuilt exactly.

    The fixed columns are substituted into the rows, not kept as zero-cone rows as
    :func:`conic_rows` keeps them: on a prefix at the edge of the feasible set
    (``t`` near 0) the two forms round differently, and the substituted one is the
    one the exact sampler's decisions were measured with.

    Returns
    -------
    x : numpy.ndarray or None
        The point (every column), None when Clarabel does not solve the problem.
    t : float
        The slack reached (scaled units; ``<= 0``: no point strictly inside; ``< 0``:
        the bounds must give way by ``-t`` for a point).
    """
    import clarabel as cl

    A = sp.csr_matrix(model["A"])
    m, n = A.shape
    clo, chi = np.asarray(model["col_lo"], dtype=float), np.asarray(model["col_hi"], dtype=float)
    rlo, rhi = np.asarray(model["row_lo"], dtype=float), np.asarray(model["row_hi"], dtype=float)
    fix = clo == chi
    free = np.flatnonzero(~fix)
    nf = free.size
    x0 = np.where(fix, clo, 0.0)
    shift = A @ x0  # the fixed columns' part of every row
    Af = A[:, free]
    eq = np.flatnonzero(rlo == rhi)
    lo_rows = np.flatnonzero(np.isfinite(rlo) & (rlo != rhi))
    hi_rows = np.flatnonzero(np.isfinite(rhi) & (rlo != rhi))
    lo_cols = np.flatnonzero(np.isfinite(clo[free]))
    cslack = np.zeros(n, dtype=bool)
    cslack[np.asarray(model["free_cols"], dtype=np.int64)] = True
    cslack = cslack[free][lo_cols].astype(float)[:, None]
    hi_cols = np.flatnonzero(np.isfinite(chi[free]))
    I = sp.identity(nf, format="csr")
    blocks = [sp.hstack([Af[eq], sp.csr_matrix((eq.size, 1))]),
              sp.hstack([-Af[lo_rows], sp.csr_matrix((lo_rows.size, 1))]),
              sp.hstack([Af[hi_rows], sp.csr_matrix((hi_rows.size, 1))]),
              sp.hstack([-I[lo_cols], sp.csr_matrix(cslack)]),
              sp.hstack([I[hi_cols], sp.csr_matrix((hi_cols.size, 1))]),
              sp.csr_matrix(([1.0], ([0], [nf])), shape=(1, nf + 1))]
    b = np.concatenate([rlo[eq] - shift[eq], -(rlo[lo_rows] - shift[lo_rows]), rhi[hi_rows] - shift[hi_rows],
                        -clo[free][lo_cols], chi[free][hi_cols], [1.0]])
    Ac = sp.vstack(blocks).tocsc()
    q = np.zeros(nf + 1)
    q[-1] = -1.0
    st = cl.DefaultSettings()
    st.verbose = False
    st.max_iter = int(max_iter)
    st.direct_solve_method = "qdldl"
    for k in ("tol_gap_abs", "tol_gap_rel", "tol_feas", "tol_ktratio"):
        setattr(st, k, float(tol))
    sol = cl.DefaultSolver(sp.csc_matrix((nf + 1, nf + 1)), q, Ac, b,
                           [cl.ZeroConeT(int(eq.size)), cl.NonnegativeConeT(int(Ac.shape[0] - eq.size))], st).solve()
    if str(sol.status).split(".")[-1] not in _OPTIMAL:
        return None, -np.inf
    v = np.asarray(sol.x, dtype=float)
    x = x0.copy()
    x[free] = v[:nf]
    return x, float(v[nf])


class FormSolver:
    """Base of the two Clarabel backends: the choice between the dual and the primal
    form, written once.  A subclass provides ``settings`` (:class:`ClarabelSettings`),
    ``program``, ``solver_name`` and the two solves ``_solve_dual`` (None when the dual
    is infeasible or unbounded) and ``_solve_primal``."""

    solver_name = "Clarabel"

    def solve(self, time_limit=None):
        """Solve the program's current standard form; see :class:`~granlp.lp.backends.Backend`.

        Parameters
        ----------
        time_limit : float, optional
            Seconds for this solve (None: no limit).

        Returns
        -------
        RawSolution
        """
        sf = self.program.standard_form()
        if solve_form(self.settings, sf, self.solver_name) == "dual":
            out = self._solve_dual(sf, time_limit)
            if out is not None:
                return out
            # the dual is unbounded or infeasible: the primal form says why (and certifies)
            self._seen = None
        return self._solve_primal(sf, time_limit)


class ClarabelBackend(FormSolver):
    """Clarabel's direct Python API.

    Parameters
    ----------
    program : LinearProgram
    tol, direct_solve_method, max_iter : optional
        See :class:`ClarabelSettings`.
    form : {"auto", "dual", "primal"}
        ``"dual"`` solves the dual LP ``max b.y  s.t.  A_free^T y <= c_free`` (3
        unknowns per bead, one inequality per edge weight; about twice as fast as the
        primal, measured at 15 x 300 and 15 x 1000) and reads the primal ``u`` off
        its multipliers, the reduced costs off its slacks; an unbounded dual gives
        the primal's Farkas ray directly.  ``"auto"`` (default) uses it when the
        program has no extra rows, the primal form otherwise.
    iterative_refinement : bool, optional
        Clarabel's iterative refinement of each KKT solve (default off: 1.34 s
        instead of 2.16 s CPU at 15 x 1000, same iteration count, and the
        purification still succeeds; see ``scripts/bench_lp.py``).
    **settings
        Any other ``clarabel.DefaultSettings`` attribute.
    """

    name = "clarabel"

    def __init__(self, program, tol=1e-12, direct_solve_method="qdldl", max_iter=200, form="auto",
                 iterative_refinement=False, **settings):
        try:
            import clarabel
        except ImportError as e:  # pragma: no cover
            raise SolverError(f"clarabel is not installed: {e}") from None
        self.cl = clarabel
        self.program = program
        self.settings = ClarabelSettings(tol, direct_solve_method, max_iter, form,
                                         iterative_refinement_enable=bool(iterative_refinement), **settings)
        self._solver = None
        self._seen = None
        self._data = None
        self._kind = None
        self._time_limit = None

    def _settings(self, time_limit):
        s = self.cl.DefaultSettings()
        s.verbose = False
        for k, v in self.settings.keywords(time_limit).items():
            setattr(s, k, v)
        return s


    def _changed(self, kind, time_limit):
        v = dict(self.program.version)
        struct = (self._solver is None or self._kind != kind or stale(self._seen, v)
                  or self._time_limit != time_limit)
        cost = stale(self._seen, v, ("cost",))
        self._seen = v
        self._kind = kind
        self._time_limit = time_limit
        return struct, cost

    def _solve_primal(self, sf, time_limit):
        cl = self.cl
        n = sf["A"].shape[1]
        struct, cost = self._changed("primal", time_limit)
        if struct:
            Ac, b, nz, nn, mapping = conic_rows(sf)
            cones = []
            if nz:
                cones.append(cl.ZeroConeT(nz))
            if nn:
                cones.append(cl.NonnegativeConeT(nn))
            self._data = (sf["A"].shape[0], mapping)
            self._solver = cl.DefaultSolver(sp.csc_matrix((n, n)), sf["cost"], Ac, b, cones, self._settings(time_limit))
        elif cost:
            self._solver.update(q=sf["cost"])
        sol = self._solver.solve()
        raw = str(sol.status).split(".")[-1]
        out = RawSolution(status="error", raw_status=raw, iterations=int(sol.iterations),
                          info={"solve_time": float(getattr(sol, "solve_time", np.nan)), "form": "primal"})
        if raw in _OPTIMAL:
            out.status = "optimal"
            out.x = np.maximum(np.asarray(sol.x), sf["col_lo"])
            free = sf["col_lo"] != sf["col_hi"]
            d = np.full(out.x.size, np.inf)
            d[free] = np.asarray(sol.z)[-int(free.sum()):] if free.any() else []
            out.reduced_costs = d
        elif raw in _INFEASIBLE:
            m, mapping = self._data
            out.status = "infeasible"
            out.ray = row_multipliers(np.asarray(sol.z), m, mapping)
        elif raw in _UNBOUNDED:
            out.status = "unbounded"
        elif raw in ("MaxTime", "MaxIterations"):
            raise SolverError(f"Clarabel stopped: {raw}", raw)
        return out

    def _solve_dual(self, sf, time_limit):
        """The dual form; None when the dual is infeasible (the primal form then reports)."""
        cl = self.cl
        A = sf["A"].tocsc()
        m, n = A.shape
        clo = sf["col_lo"]
        free = clo != sf["col_hi"]
        struct, cost = self._changed("dual", time_limit)
        if struct:
            fixed = ~free
            b = sf["row_lo"] - (A[:, fixed] @ clo[fixed] if fixed.any() else 0.0)
            self._solver = cl.DefaultSolver(sp.csc_matrix((m, m)), -b, A[:, free].T.tocsc(), sf["cost"][free],
                                            [cl.NonnegativeConeT(int(free.sum()))], self._settings(time_limit))
        elif cost:
            self._solver.update(b=sf["cost"][free])
        sol = self._solver.solve()
        raw = str(sol.status).split(".")[-1]
        info = {"solve_time": float(getattr(sol, "solve_time", np.nan)), "form": "dual"}
        if raw in _OPTIMAL:
            u = clo.copy()
            u[free] = np.maximum(np.asarray(sol.z), 0.0)
            d = np.full(n, np.inf)
            d[free] = np.asarray(sol.s)
            return RawSolution(status="optimal", raw_status=raw, iterations=int(sol.iterations), x=u,
                               reduced_costs=d, row_duals=np.asarray(sol.x, dtype=float), info=info)
        if raw in _UNBOUNDED:  # the dual is unbounded: the primal is infeasible, sol.x is a Farkas ray
            return RawSolution(status="infeasible", raw_status=f"{raw} (dual form: primal infeasible)",
                               iterations=int(sol.iterations), ray=np.asarray(sol.x), info=info)
        if raw in ("MaxTime", "MaxIterations"):
            raise SolverError(f"Clarabel stopped: {raw}", raw)
        return None
