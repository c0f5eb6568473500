"""HiGHS backend through ``highspy`` directly.

The model (edge form, scaled; :meth:`granlp.lp.LinearProgram.standard_form`) is
passed once; later solves change only what changed: the objective
(``changeColsCost``), the bounds of fixed beads (``changeColsBounds``) or, after
extra rows were added, the whole model.  HiGHS keeps its basis between runs, which
the dual simplex uses as a warm start.

Methods (measured, ``scripts/bench_lp.py``): ``"ipm"`` is HiGHS's interior point
(IPX) followed by crossover, giving an exact basic solution (a vertex); it beat
the simplex on random objectives at every size measured.  ``"simplex"`` is the dual
simplex, warm-started from the previous basis (best when objectives change
little).  ``"primal"`` is the primal simplex: after a change of the objective only,
the previous optimal basis stays primal feasible, so it restarts from it (the
min/max pairs of :meth:`~granlp.lp.LinearProgram.bead_range` and the envelopes).

:class:`HighsWindow` is the persistent model of a band of layers of the network
with everything above fixed, kept alive and re-solved warm (see its docstring).

Notes
-----
- ``time_limit`` of HiGHS is cumulative over ``run()`` calls on one object, so the
  limit is set to ``getRunTime() + limit`` before each run.
- Infeasibility certificate: ``getDualRay()``, then verified by granlp (never
  trusted).  Status "Unknown" on an infeasible problem is handled by asking for the
  ray anyway.
"""

import os
import sys

import numpy as np

from ...errors import SolverError
from . import RawSolution

__all__ = ["HighsBackend", "METHODS", "new_highs", "pass_model", "HighsWindow"]

#: HiGHS methods: interior point + crossover, dual simplex, primal simplex.
METHODS = ("ipm", "simplex", "primal")

_BANNER_SHOWN = False


def new_highs(hp):
    """``hp.Highs()`` without the copyright banner HiGHS prints to stdout once per process."""
    global _BANNER_SHOWN
    if _BANNER_SHOWN:
        return hp.Highs()
    _BANNER_SHOWN = True
    try:
        sys.stdout.flush()
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):
        return hp.Highs()
    saved = os.dup(fd)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), fd)
            return hp.Highs()
    finally:
        os.dup2(saved, fd)
        os.close(saved)


def _import_highspy():
    try:
        import highspy
    except ImportError as e:  # pragma: no cover
        raise SolverError(f"highspy is not installed: {e}") from None
    return highspy


def pass_model(h, hp, A, cost, col_lo, col_hi, row_lo, row_hi):
    """Pass ``row_lo <= A x <= row_hi``, ``col_lo <= x <= col_hi``, ``min cost . x`` to ``h``.

    Parameters
    ----------
    h : highspy.Highs
    hp : module
        ``highspy``.
    A : scipy.sparse matrix, shape (m, n)
    cost, col_lo, col_hi : numpy.ndarray, shape (n,)
    row_lo, row_hi : numpy.ndarray, shape (m,)
        Infinite entries become HiGHS's infinity.
    """
    A = A.tocsc()
    inf = hp.kHighsInf
    lp = hp.HighsLp()
    lp.num_col_ = A.shape[1]
    lp.num_row_ = A.shape[0]
    lp.col_cost_ = np.asarray(cost, dtype=float)
    lp.col_lower_ = np.where(np.isfinite(col_lo), col_lo, -inf)
    lp.col_upper_ = np.where(np.isfinite(col_hi), col_hi, inf)
    lp.row_lower_ = np.where(np.isfinite(row_lo), row_lo, -inf)
    lp.row_upper_ = np.where(np.isfinite(row_hi), row_hi, inf)
    lp.a_matrix_.format_ = hp.MatrixFormat.kColwise
    lp.a_matrix_.start_ = A.indptr
    lp.a_matrix_.index_ = A.indices
    lp.a_matrix_.value_ = A.data
    if h.passModel(lp) == hp.HighsStatus.kError:
        raise SolverError("HiGHS rejected the model", "kError")


def _dual_ray(h, restore):
    """``getDualRay()`` of ``h``, rerunning without presolve when HiGHS has none; None if still none.

    ``restore()`` puts the caller's options back after the rerun.
    """
    _, has, ray = h.getDualRay()
    if not has:
        # simplex may not have a ray after presolve: rerun without presolve
        h.setOptionValue("presolve", "off")
        h.setOptionValue("solver", "simplex")
        h.run()
        try:
            _, has, ray = h.getDualRay()
        finally:
            restore()
        if not has:
            return None
    return np.asarray(ray, dtype=float)


class HighsBackend:
    """Adapter between :class:`~granlp.lp.LinearProgram` and ``highspy.Highs``.

    Parameters
    ----------
    program : LinearProgram
    method : {"ipm", "simplex", "primal"}
    presolve : bool, optional
    threads : int, optional
    feasibility_tol : float, optional
        HiGHS primal and dual feasibility tolerances on the scaled rows (default
        1e-10, so that the rebuilt network passes the shared checker's 1e-9).
    """

    name = "highs"

    def __init__(self, program, method="ipm", presolve=True, threads=1, feasibility_tol=1e-10):
        self.hp = _import_highspy()
        if method not in METHODS:
            raise SolverError(f"unknown HiGHS method {method!r}; use one of {', '.join(METHODS)}")
        self.program = program
        self.method = method
        self.settings = {"presolve": bool(presolve), "threads": int(threads), "tol": float(feasibility_tol)}
        self.h = None
        self._seen = None

    def _options(self):
        h, s = self.h, self.settings
        h.setOptionValue("output_flag", False)
        h.setOptionValue("threads", s["threads"])
        h.setOptionValue("presolve", "on" if s["presolve"] else "off")
        h.setOptionValue("primal_feasibility_tolerance", s["tol"])
        h.setOptionValue("dual_feasibility_tolerance", s["tol"])
        if self.method == "ipm":
            h.setOptionValue("solver", "ipm")
            h.setOptionValue("run_crossover", "on")
        else:
            h.setOptionValue("solver", "simplex")
            h.setOptionValue("simplex_strategy", 1 if self.method == "simplex" else 4)

    def _update_model(self, sf):
        """Pass the model, or only its changed costs and bounds (``program.version``)."""
        v = dict(self.program.version)
        n = sf["A"].shape[1]
        idx = np.arange(n, dtype=np.int32)
        if self.h is None or self._seen is None or v["rows"] != self._seen["rows"]:
            self.h = new_highs(self.hp)
            self._options()
            pass_model(self.h, self.hp, sf["A"], sf["cost"], sf["col_lo"], sf["col_hi"], sf["row_lo"], sf["row_hi"])
        else:
            if v["bounds"] != self._seen["bounds"]:
                self.h.changeColsBounds(n, idx, sf["col_lo"], sf["col_hi"])
            if v["cost"] != self._seen["cost"]:
                self.h.changeColsCost(n, idx, sf["cost"])
        self._seen = v

    def solve(self, time_limit=None):
        """Solve the program's current standard form; see :class:`~granlp.lp.backends.Backend`.

        Returns
        -------
        RawSolution
        """
        hp = self.hp
        sf = self.program.standard_form()
        self._update_model(sf)
        h = self.h
        limit = np.inf if time_limit is None else float(time_limit)
        h.setOptionValue("time_limit", float(h.getRunTime() + limit) if np.isfinite(limit) else np.inf)
        h.run()
        ms = h.getModelStatus()
        raw = h.modelStatusToString(ms)
        info = h.getInfo()
        phases = {"simplex_iterations": int(info.simplex_iteration_count),
                  "ipm_iterations": int(info.ipm_iteration_count),
                  "crossover_iterations": int(info.crossover_iteration_count)}
        out = RawSolution(status="error", raw_status=raw, iterations=sum(phases.values()),
                          info=dict(phases, method=self.method))
        M = hp.HighsModelStatus
        if ms == M.kOptimal:
            sol = h.getSolution()
            out.status = "optimal"
            out.x = np.maximum(np.asarray(sol.col_value), sf["col_lo"])
            out.row_duals = np.asarray(sol.row_dual, dtype=float)
            basis = h.getBasis()
            out.vertex = bool(basis.valid)
            if basis.valid:
                basic = hp.HighsBasisStatus.kBasic
                out.zero_set = np.array([st != basic for st in basis.col_status], dtype=bool)
        elif ms in (M.kInfeasible, M.kUnboundedOrInfeasible, M.kUnknown):
            out.ray = _dual_ray(h, self._options)
            if out.ray is not None or ms == M.kInfeasible:
                out.status = "infeasible"  # without a ray, the verification turns it into an error
        elif ms == M.kUnbounded:
            out.status = "unbounded"
        elif ms == M.kTimeLimit:
            raise SolverError(f"HiGHS hit the time limit ({limit:g} s) with status {raw!r}", raw)
        return out
