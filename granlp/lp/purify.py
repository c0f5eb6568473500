"""Purification: an interior-point optimum turned into the exact vertex it approaches.

The edge weights ``u`` of the standard form (:meth:`granlp.lp.LinearProgram.standard_form`)
are split by the indicator ``u_j < d_j`` (``d`` the reduced costs, the interior-point
dual of ``u >= 0``): those set to zero (``Z``) and the positive ones (``P``).
``A_P u_P = b`` (fixed beads moved to the right-hand side) is then solved exactly
(:func:`solve_split`: sparse LU of a square basis, else of the normal equations, two
steps of iterative refinement).  When ``A_P`` has full column rank, the residual is
at rounding level (<= 1e-9 on the scaled rows) and ``u_P >= 0``, the result is a
basic feasible solution (a vertex, possibly degenerate: ``|P| < 3N``); it is kept only
if its objective equals the interior point's to 1e-8 (of ``sum |c|``).  A handful of
variables can remain unseparated (``1e-3 < u_j/d_j < 1e3``); if the plain split
fails, it is retried with the negative ``u_P`` set to zero, then with the other
thresholds on ``u_j/d_j`` among the unseparated ones (nearest first; at most 10 tries
in all).  Given a zero set (HiGHS's nonbasic columns), the same solve only recomputes
the basic solution exactly ("polish").
"""

import time

import numpy as np

__all__ = ["purify", "solve_split"]

#: Most splits tried by :func:`purify`.
MAX_TRIES = 10


def solve_split(A, rhs, P):
    """Solve ``A_P u_P = rhs`` exactly: LU of a square basis, else the normal equations.

    Parameters
    ----------
    A : scipy.sparse matrix, shape (m, n)
    rhs : numpy.ndarray, shape (m,)
    P : numpy.ndarray of bool, shape (n,)
        The columns kept.

    Returns
    -------
    tuple or None
        ``(u_P, max residual)`` (degenerate values above ``-1e-9`` clipped to 0), or
        None when ``A_P`` is singular.
    """
    import scipy.sparse.linalg as sla

    AP = A[:, P].tocsc()
    square = AP.shape[0] == AP.shape[1]
    try:
        # a square basis is factorised directly (HiGHS's bases can be ill-conditioned)
        lu = sla.splu(AP if square else (AP.T @ AP).tocsc())
    except RuntimeError:
        return None
    if square:
        uP = lu.solve(rhs)
        for _ in range(2):
            uP += lu.solve(rhs - AP @ uP)
    else:
        uP = lu.solve(AP.T @ rhs)
        for _ in range(2):
            uP += lu.solve(AP.T @ (rhs - AP @ uP))
    if uP.min(initial=0.0) >= -1e-9:
        uP = np.maximum(uP, 0.0)
    return uP, float(np.abs(rhs - AP @ uP).max(initial=0.0))


def _splits(u, d, free, zero):
    """Candidate zero sets, best first: the given one, or the indicator and other thresholds."""
    if zero is not None:
        return [("given", free & np.asarray(zero, dtype=bool))]
    Z0 = free & (u < d)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(free, u / np.maximum(d, 1e-300), np.inf)
    amb = free & (ratio > 1e-3) & (ratio < 1e3)  # not yet separated by the interior point
    splits = [("indicator", Z0)]
    if amb.any():
        # other thresholds on u/d among the unseparated variables, nearest to the indicator's first
        ia = np.flatnonzero(amb)
        ia = ia[np.argsort(ratio[ia])]
        k0 = int(np.sum(ratio[ia] < 1.0))
        base = free & (ratio <= 1e-3)
        for k in sorted(range(ia.size + 1), key=lambda k: abs(k - k0)):
            if k != k0:
                Zk = base.copy()
                Zk[ia[:k]] = True
                splits.append((f"threshold {k}/{ia.size}", Zk))
    return splits


def purify(program, u, reduced_costs=None, zero=None):
    """The exact vertex an optimum of ``program`` approaches (see the module docstring).

    Parameters
    ----------
    program : granlp.lp.LinearProgram
        Supplies the standard form (purification is only done without extra rows).
    u : numpy.ndarray, shape (n_cols,)
        Scaled edge weights of the solver's point.
    reduced_costs : numpy.ndarray, optional, shape (n_cols,)
        Duals of ``u >= 0`` (inf for fixed columns), for the indicator split.
    zero : numpy.ndarray of bool, optional, shape (n_cols,)
        The zero set itself (e.g. HiGHS's nonbasic columns): polish only.

    Returns
    -------
    u_vertex : numpy.ndarray or None
        None when the identification fails (then the interior point is kept and
        labelled ``vertex=False``).
    info : dict
        ``purify`` (``"ok"`` or the reason), ``n_zero``, ``purify_time``,
        ``purify_objective_change`` (relative), ``purify_tries``.
    """
    t0 = time.perf_counter()
    if program.extra_rows()[0].shape[0]:
        return None, {"purify": "skipped: extra rows"}
    sf = program.standard_form()
    A = sf["A"].tocsc()
    u = np.asarray(u, dtype=float)
    d = None if reduced_costs is None else np.asarray(reduced_costs, dtype=float)
    fixed = sf["col_lo"] == sf["col_hi"]
    free = ~fixed
    rhs = sf["row_lo"] - A[:, fixed] @ sf["col_lo"][fixed] if fixed.any() else sf["row_lo"]
    c = sf["cost"]
    splits = _splits(u, d, free, zero)
    reason = "no split tried"
    tried = 0
    while splits and tried < MAX_TRIES:
        label, Z = splits.pop(0)
        tried += 1
        P = free & ~Z
        got = solve_split(A, rhs, P)
        if got is None:
            reason = f"{label}: singular"
            continue
        uP, resid = got
        out = np.where(fixed, sf["col_lo"], 0.0)
        out[P] = np.maximum(uP, 0.0)
        change = float(abs(c @ out - c @ u) / max(np.abs(c).sum(), 1e-300))
        if (np.all(np.isfinite(uP)) and resid <= 1e-9 and uP.min(initial=0.0) >= 0.0
                and (zero is not None or change <= 1e-8)):
            return out, {"purify": "ok", "purify_tries": tried, "purify_split": label, "n_zero": int((free & ~P).sum()),
                         "purify_residual": resid, "purify_objective_change": change,
                         "purify_time": time.perf_counter() - t0}
        reason = f"{label}: residual {resid:.1e}, min u_P {uP.min(initial=0.0):.1e}, objective change {change:.1e}"
        neg = np.zeros_like(P)
        neg[np.flatnonzero(P)[uP < 0]] = True
        if neg.any() and zero is None and label == "indicator":
            splits.insert(0, ("negatives->0", Z | neg))
    return None, {"purify": f"failed ({reason})", "purify_tries": tried, "purify_time": time.perf_counter() - t0}
