"""Clarabel through cvxpy, with the objective as a ``cp.Parameter``.

The problem is built once per model structure (DPP: later solves skip
canonicalisation); fixing beads or adding rows rebuilds it.  Same solver, same
tolerances and same edge form as :class:`~granlp.lp.backends.clarabel.ClarabelBackend`;
the answer is verified by :func:`granlp.lp.verify.check_result` like any other.
"""

import numpy as np

from ...errors import SolverError
from . import RawSolution, stale
from .clarabel import ClarabelSettings, FormSolver

__all__ = ["CvxpyBackend"]


class CvxpyBackend(FormSolver):
    """Clarabel through cvxpy.

    Parameters
    ----------
    program : LinearProgram
    tol, direct_solve_method, max_iter : optional
        See :class:`~granlp.lp.backends.clarabel.ClarabelSettings`.
    form : {"auto", "dual", "primal"}
        As :class:`~granlp.lp.backends.clarabel.ClarabelBackend`: the dual
        ``max b.y  s.t.  A_free^T y <= c`` with ``c`` a ``Parameter`` in the constraint
        (still DPP); an unbounded dual (the primal is infeasible) is re-solved in the
        primal form, whose constraint duals give the Farkas certificate.
    """

    name = "cvxpy"
    solver_name = "cvxpy"

    def __init__(self, program, tol=1e-12, direct_solve_method="qdldl", max_iter=200, form="auto"):
        try:
            import cvxpy as cp
        except ImportError as e:  # pragma: no cover
            raise SolverError(f"cvxpy is not installed: {e}") from None
        self.cp = cp
        self.program = program
        self.settings = ClarabelSettings(tol, direct_solve_method, max_iter, form)
        self._prob = None
        self._seen = None
        self._kind = None

    def _build_primal(self, sf):
        cp = self.cp
        A = sf["A"].tocsr()
        m, n = A.shape
        rlo, rhi, clo, chi = sf["row_lo"], sf["row_hi"], sf["col_lo"], sf["col_hi"]
        u = cp.Variable(n)
        c = cp.Parameter(n)
        eq = np.flatnonzero(rlo == rhi)
        hi_rows = np.flatnonzero((rlo != rhi) & np.isfinite(rhi))
        lo_rows = np.flatnonzero((rlo != rhi) & np.isfinite(rlo))
        fixed = np.flatnonzero(clo == chi)
        free = np.flatnonzero(clo != chi)
        cons = {"eq": A[eq] @ u == rlo[eq]}
        if hi_rows.size:
            cons["hi"] = A[hi_rows] @ u <= rhi[hi_rows]
        if lo_rows.size:
            cons["lo"] = A[lo_rows] @ u >= rlo[lo_rows]
        if fixed.size:
            cons["fixed"] = u[fixed] == clo[fixed]
        cons["free"] = u[free] >= 0
        self._prob = cp.Problem(cp.Minimize(c @ u), list(cons.values()))
        self._u, self._c, self._cons = u, c, cons
        self._rows = (m, eq, hi_rows, lo_rows)
        self._free = clo != chi

    def _build_dual(self, sf):
        cp = self.cp
        A = sf["A"].tocsc()
        m = A.shape[0]
        clo = sf["col_lo"]
        free = clo != sf["col_hi"]
        fixed = ~free
        b = sf["row_lo"] - (A[:, fixed] @ clo[fixed] if fixed.any() else 0.0)
        y = cp.Variable(m)
        c = cp.Parameter(int(free.sum()))
        At = A[:, free].T.tocsr()
        cons = {"dual": At @ y <= c}
        self._prob = cp.Problem(cp.Maximize(b @ y), list(cons.values()))
        self._y, self._c, self._cons = y, c, cons
        self._At = At
        self._free = free

    def _run(self, time_limit):
        cp = self.cp
        try:
            self._prob.solve(solver=cp.CLARABEL, **self.settings.keywords(time_limit))
        except cp.error.SolverError as e:
            raise SolverError(f"cvxpy/Clarabel failed: {e}", "SolverError") from None
        st = self._prob.status
        stats = self._prob.solver_stats
        info = {"solve_time": float(stats.solve_time or np.nan),
                "compilation_time": float(getattr(self._prob, "compilation_time", None) or 0.0)}
        if st == cp.USER_LIMIT or "time" in str(st).lower():
            raise SolverError(f"cvxpy/Clarabel stopped: {st}", st)
        return st, int(stats.num_iters or 0), info

    def _rebuild_needed(self, kind):
        v = dict(self.program.version)
        rebuild = self._prob is None or self._kind != kind or stale(self._seen, v)
        self._seen, self._kind = v, kind
        return rebuild


    def _solve_dual(self, sf, time_limit):
        cp = self.cp
        if self._rebuild_needed("dual"):
            self._build_dual(sf)
        self._c.value = sf["cost"][self._free]
        st, iters, info = self._run(time_limit)
        info["form"] = "dual"
        if st not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
            return None
        u = sf["col_lo"].copy()
        u[self._free] = np.maximum(np.asarray(self._cons["dual"].dual_value), 0.0)
        d = np.full(u.size, np.inf)
        y = np.asarray(self._y.value)
        d[self._free] = sf["cost"][self._free] - self._At @ y
        return RawSolution(status="optimal", raw_status=st, iterations=iters, x=u, reduced_costs=d, row_duals=y,
                           info=info)

    def _solve_primal(self, sf, time_limit):
        cp = self.cp
        if self._rebuild_needed("primal"):
            self._build_primal(sf)
        self._c.value = sf["cost"]
        st, iters, info = self._run(time_limit)
        info["form"] = "primal"
        out = RawSolution(status="error", raw_status=st, iterations=iters, info=info)
        if st in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
            out.status = "optimal"
            out.x = np.maximum(np.asarray(self._u.value), sf["col_lo"])
            d = np.full(out.x.size, np.inf)
            d[self._free] = np.asarray(self._cons["free"].dual_value)
            out.reduced_costs = d
        elif st in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE):
            out.status = "infeasible"
            out.ray = self._primal_ray()
        elif st in (cp.UNBOUNDED, cp.UNBOUNDED_INACCURATE):
            out.status = "unbounded"
        return out

    def _primal_ray(self):
        """The primal form's constraint duals as row multipliers (None when cvxpy gives none)."""
        m, eq, hi_rows, lo_rows = self._rows
        d = self._cons["eq"].dual_value
        if d is None:
            return None
        y = np.zeros(m)
        y[eq] = d
        for key, rows, sign in (("hi", hi_rows, 1.0), ("lo", lo_rows, -1.0)):
            if key in self._cons and self._cons[key].dual_value is not None:
                y[rows] += sign * self._cons[key].dual_value
        return y
