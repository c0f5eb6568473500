"""Exact uniform draws in the polytope of a tiny piling, for the samplers' tests.

Rejection from the polytope's bounding box in ``p`` (each bound by an LP): exact,
and cheap only for a few beads.  Also the statistic that compares a sampler's draws
with them (:func:`agree`) and a run without convergence warnings (:func:`run_quiet`).
"""

import warnings

import numpy as np
from scipy import optimize, stats

from granlp.samplers.uniform import ConvergenceWarning, halfspaces

#: Level of the two-sample test of :func:`agree`.
ALPHA = 1e-3


def agree(a, b, alpha=ALPHA):
    """Two-sample chi-square on 8 quantile bins of ``b``: True when the p-value exceeds ``alpha``."""
    edges = np.quantile(b, np.linspace(0, 1, 9))
    edges[0], edges[-1] = -np.inf, np.inf
    return stats.chi2_contingency(np.stack([np.histogram(a, edges)[0], np.histogram(b, edges)[0]]))[1] > alpha


def run_quiet(sampler, count, seed):
    """``sampler.run(count, seed=seed)`` without its convergence warning (short test chains)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        return sampler.run(count, seed=seed)


def bounding_box(problem):
    """The polytope ``A p <= b`` of ``problem`` and its bounding box ``lo, hi`` (one LP per bound)."""
    A, b = halfspaces(problem)
    N = A.shape[1]
    lo, hi = np.empty(N), np.empty(N)
    for k in range(N):
        c = np.zeros(N)
        c[k] = 1.0
        lo[k] = optimize.linprog(c, A_ub=A, b_ub=b, bounds=(None, None)).fun
        hi[k] = -optimize.linprog(-c, A_ub=A, b_ub=b, bounds=(None, None)).fun
    return A, b, lo, hi


def rejection_samples(problem, n, seed):
    """``n`` exact uniform points of the ``p`` polytope of ``problem``, shape (n, beads)."""
    A, b, lo, hi = bounding_box(problem)
    N = A.shape[1]
    rng = np.random.default_rng(seed)
    out = []
    while sum(len(o) for o in out) < n:
        x = lo + (hi - lo) * rng.random((20000, N))
        out.append(x[np.all(x @ A.T <= b, axis=1)])
    return np.concatenate(out)[:n]
