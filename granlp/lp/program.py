"""The re-solvable program: the network polytope with fixed beads, extra rows and an objective.

:class:`LinearProgram` holds the state (which beads are fixed to which forces, the
extra rows, the objective), offers it to a backend in one scaled standard form
(:meth:`LinearProgram.standard_form`), and hands every answer to the one
verification step (:func:`granlp.lp.verify.check_result`).  The matrices themselves
come from :class:`~granlp.lp.formulation.Formulation`.
"""

import time

import numpy as np
import scipy.sparse as sp

from .._docstrings import fill_doc
from ..errors import GranlpError, InvalidParameterError, SolverError
from .backends import BACKENDS, make_backend
from .formulation import VAR_NAMES, Formulation, edge_matrix, edge_weights
from .result import LPResult

__all__ = ["LinearProgram", "InfeasibleProblemError", "BACKENDS"]


class InfeasibleProblemError(GranlpError):
    """No exact network satisfies the program; ``certificate`` (verified) proves it.

    Parameters
    ----------
    message : str
    result : LPResult, optional
        The infeasible result (its ``certificate`` is kept).
    """

    def __init__(self, message, result=None):
        super().__init__(message)
        self.result = result
        self.certificate = None if result is None else result.certificate


@fill_doc
class LinearProgram:
    """The network polytope of a problem as an LP that can be re-solved cheaply.

    Parameters
    ----------
    problem : Problem or Formulation
    backend : {"highs", "clarabel", "cvxpy"}
        ``"highs"``: highspy, interior point plus crossover by default (an exact
        vertex); ``"clarabel"``: Clarabel's own Python API (interior point);
        ``"cvxpy"``: the same Clarabel through cvxpy with a ``cp.Parameter``
        objective (canonicalised once).
    method : str, optional
        HiGHS only: ``"ipm"`` (interior point + crossover, default, fastest measured)
        or ``"simplex"`` (dual simplex, warm-started from the previous basis).
    time_limit : float, optional
        Seconds per :meth:`solve`; exceeding it raises :class:`~granlp.SolverError`.
    scaling : bool, optional
        Divide the variables and rows of each layer by its exact mean charge
        (default True; False only to measure what it buys, ``scripts/bench_lp.py
        --scaling-effect``).
    purify : bool, optional
        Turn Clarabel's interior-point optima into exact vertices (:meth:`purify`;
        default True).  HiGHS returns vertices by crossover.
    **options
        Passed to the backend (e.g. Clarabel tolerances).

    Notes
    -----
    The backends all see the same *edge form* of the program, in scaled units: per
    bead ``x = <C(z)> T u`` with ``u >= 0`` the weights of the four Coulomb edges
    (:func:`~granlp.lp.formulation.edge_matrix`), so that the cone rows become sign bounds and the
    program is in standard form (3 equality rows per bead, 4 nonnegative columns),
    with every row of layer ``z`` divided by the layer's exact mean charge
    ``<C(z)>``.  Fixing a bead fixes its four ``u``.  All answers are mapped back to
    physical units and checked by granlp (:meth:`solve`).

    Typical use (exact bounds on one bead given fixed beads above)::

        lp = LinearProgram(problem)
        lp.fix_beads(mask, (q1, q2, s1, s2))
        lo, hi = lp.bead_range(z, i, "p")      # two warm-started solves
    """

    def __init__(self, problem, backend="highs", method=None, time_limit=None, purify=True, scaling=True, **options):
        F = problem if isinstance(problem, Formulation) else Formulation(problem)
        self.formulation = F
        self.problem = F.problem
        if backend not in BACKENDS:
            raise InvalidParameterError(f"unknown LP backend {backend!r}; choose one of {', '.join(BACKENDS)}")
        self.backend_name = backend
        self.time_limit = None if time_limit is None else float(time_limit)
        N = F.n_beads
        self._T = edge_matrix(F.slopes)  # (N, 4, 4), one block per bead
        kb, rb, cb = np.meshgrid(np.arange(N), np.arange(4), np.arange(4), indexing="ij")
        Tbig = sp.csr_matrix((self._T.ravel(), ((4 * kb + rb).ravel(), (4 * kb + cb).ravel())), shape=(4 * N, 4 * N))
        Tbig.eliminate_zeros()
        self._Tbig = Tbig
        self.scaling = bool(scaling)
        d = F.col_scale if self.scaling else np.ones(F.n_vars)
        self._d = d
        self._eq_scale = F.row_scale[: F.n_eq] if self.scaling else np.ones(F.n_eq)
        Aeq = F.A[: F.n_eq]
        self._Aeq_u = (sp.diags(self._eq_scale) @ Aeq @ sp.diags(d) @ Tbig).tocsc()
        self._b_u = F.row_lo[: F.n_eq] * self._eq_scale
        self._fixed = np.zeros(N, dtype=bool)
        self._fixed_x = np.zeros((N, 4))
        self._extra = []  # (dense physical coefficient vector, lo, hi)
        self._c = np.zeros(F.n_vars)
        self._sense = 1.0
        self.version = {"rows": 0, "bounds": 0, "cost": 0}
        self.options = dict(options)
        self.method = method
        self.purify_ipm = bool(purify)
        self._backend = None

    # -- model -----------------------------------------------------------------
    @property
    def n_beads(self):
        """Number of beads ``N`` of the piling (int)."""
        return self.formulation.n_beads

    def fixed_beads(self):
        """Boolean (N,) of the fixed beads (:class:`Formulation` order).

        Returns
        -------
        numpy.ndarray of bool, shape (N,)
        """
        return self._fixed.copy()

    def fixed_values(self):
        """(N, 4) fixed ``(q1, q2, s1, s2)`` (zeros for free beads).

        Returns
        -------
        numpy.ndarray, shape (N, 4)
            Units of the bead weight.
        """
        return self._fixed_x.copy()

    def fix_beads(self, mask, values):
        """Fix the four forces of the beads in ``mask`` to ``values``.

        Parameters
        ----------
        mask : array_like of bool, shape (depth, width)
            Beads to fix (others keep their state; use :meth:`unfix` to free all).
        values : Networks or tuple of four arrays (depth, width)
            ``(q1, q2, s1, s2)``, physical units; only the masked entries are read.

        Raises
        ------
        InvalidParameterError
            If a value lies outside its contact cone by more than ``1e-9`` of the
            bead's charge (within that, it is projected onto the cone).
        """
        F = self.formulation
        mask = np.asarray(mask, dtype=bool)
        if mask.shape != self.problem.shape:
            raise InvalidParameterError(f"mask must have shape {self.problem.shape}, got {mask.shape}")
        if hasattr(values, "q1"):
            values = tuple(np.asarray(getattr(values, k))[0] if np.ndim(getattr(values, k)) == 3 else getattr(values, k)
                           for k in VAR_NAMES)
        sel = mask & self.problem.geometry.mask
        k = F.bead_index[sel]
        x = np.stack([np.asarray(v, dtype=float)[sel] for v in values], axis=1)
        if not np.all(np.isfinite(x)):
            raise InvalidParameterError("fixed values must be finite")
        u = edge_weights(F.slopes[k], x)
        scale = np.maximum(x[:, 0] + x[:, 1], 1e-300)
        bad = (u < -1e-9 * scale[:, None]).any(axis=1)
        if bad.any():
            j = np.flatnonzero(bad)[0]
            raise InvalidParameterError(
                f"fixed bead (z={F.bead_z[k[j]]}, i={F.bead_i[k[j]]}) violates its contact cone (edge weights {u[j]})")
        self._fixed[k] = True
        self._fixed_x[k] = x
        self.version["bounds"] += 1

    def window_model(self, z, zb, fixed, values):
        """The equilibrium of layers ``z .. zb`` alone in edge form, as plain data (a relaxation of the whole program).

        The rows of the beads of layers ``z .. zb`` and the columns (edge weights)
        of layers ``z - 1 .. zb``, in the scaled units of :meth:`standard_form`; the
        beads of ``fixed`` among them (layer ``z - 1`` must be) at ``values``.  The
        layers below ``zb`` are left out: every point of the whole program restricted
        to these columns is a point of the window.  Extra rows are not included.

        Parameters
        ----------
        z, zb : int
        fixed : array_like of bool, shape (depth, width)
        values : tuple of four arrays (depth, width)
            ``(q1, q2, s1, s2)`` of the fixed beads, physical units.

        Returns
        -------
        dict
            ``A`` (CSR), ``row_lo``, ``row_hi`` (equal: equalities), ``col_lo``,
            ``col_hi`` (a fixed bead's edge weights as equal bounds, the others
            ``[0, inf)``), ``free_cols`` (the free edge weights), ``cols`` (the
            window's columns in :meth:`to_physical`'s numbering).
        """
        F = self.formulation
        first = np.searchsorted(F.bead_z, [max(z - 1, 0), z, zb + 1])
        ka, k0, k1 = (int(v) for v in first)
        A = self._Aeq_u[3 * k0:3 * k1].tocsc()[:, 4 * ka:4 * k1].tocsr()
        b = self._b_u[3 * k0:3 * k1]
        n = 4 * (k1 - ka)
        lo, hi = np.zeros(n), np.full(n, np.inf)
        ks = np.arange(ka, k1)
        fx = np.asarray(fixed, dtype=bool)[F.bead_z[ks], F.bead_i[ks]]
        kf = ks[fx]
        if kf.size:
            x = np.stack([np.asarray(v, dtype=float)[F.bead_z[kf], F.bead_i[kf]] for v in values], axis=1)
            u = np.maximum(edge_weights(F.slopes[kf], x), 0.0) / self._d[4 * kf][:, None]
            c = (4 * (kf - ka)[:, None] + np.arange(4)).ravel()
            lo[c] = hi[c] = u.ravel()
        free = (4 * (ks[~fx] - ka)[:, None] + np.arange(4)).ravel()
        return {"A": A, "row_lo": b, "row_hi": b, "col_lo": lo, "col_hi": hi, "free_cols": free,
                "cols": np.arange(4 * ka, 4 * k1)}

    def fix_layers(self, k, values):
        """Fix every bead of the top ``k`` layers (``z < k``) to ``values`` (see :meth:`fix_beads`).

        Parameters
        ----------
        k : int
            Number of top layers fixed.
        values : Networks or tuple of four arrays (depth, width)
            ``(q1, q2, s1, s2)``, physical units, as :meth:`fix_beads`.
        """
        mask = np.zeros(self.problem.shape, dtype=bool)
        mask[: int(k)] = True
        self.fix_beads(mask, values)

    def unfix(self, mask=None):
        """Free the beads of ``mask`` (all beads if None).

        Parameters
        ----------
        mask : numpy.ndarray of bool, shape (depth, width), optional
            Beads freed (default all).
        """
        if mask is None:
            self._fixed[:] = False
        else:
            m = np.asarray(mask, dtype=bool) & self.problem.geometry.mask
            self._fixed[self.formulation.bead_index[m]] = False
        self._fixed_x[~self._fixed] = 0.0
        self.version["bounds"] += 1

    def add_constraint(self, coeffs, lo=-np.inf, hi=np.inf):
        """Add an extra linear row ``lo <= coeffs . x <= hi`` (physical units).

        Parameters
        ----------
        coeffs : array_like (4N,) or dict
            Dense coefficient vector, or ``{(z, i, var): coefficient}`` with ``var``
            one of ``"q1", "q2", "s1", "s2", "p", "charge"``.
        lo, hi : float

        Returns
        -------
        int
            Index of the row (order of :meth:`extra_rows`).
        """
        F = self.formulation
        if isinstance(coeffs, dict):
            c = np.zeros(F.n_vars)
            for (z, i, var), v in coeffs.items():
                c += float(v) * F.quantity_row(z, i, var)
        else:
            c = np.asarray(coeffs, dtype=float).copy()
            if c.shape != (F.n_vars,):
                raise InvalidParameterError(f"coeffs must have shape ({F.n_vars},)")
        lo, hi = float(lo), float(hi)
        if lo > hi or np.isnan(lo) or np.isnan(hi):
            raise InvalidParameterError(f"need lo <= hi, got [{lo}, {hi}]")
        self._extra.append((c, lo, hi))
        self.version["rows"] += 1
        return len(self._extra) - 1

    def require_charge(self, z, i, at_least=-np.inf, at_most=np.inf):
        """Extra row ``at_least <= C(z, i) <= at_most`` on the charge ``C = q1 + q2``.

        Parameters
        ----------
        z, i : int
            The bead (layer, column).
        at_least, at_most : float
            Bounds on ``C`` (units of the bead weight; infinite: no bound).

        Returns
        -------
        int
            Index of the new row (as :meth:`add_constraint`).
        """
        return self.add_constraint({(z, i, "charge"): 1.0}, at_least, at_most)

    def clear_constraints(self):
        """Remove every extra row."""
        self._extra = []
        self.version["rows"] += 1

    def extra_rows(self):
        """``(E, lo, hi)``: the extra rows as a sparse matrix (physical units) and bounds.

        Returns
        -------
        E : scipy.sparse.csr_matrix, shape (rows, 4N)
        lo, hi : numpy.ndarray, shape (rows,)
        """
        F = self.formulation
        if not self._extra:
            return sp.csr_matrix((0, F.n_vars)), np.zeros(0), np.zeros(0)
        E = sp.csr_matrix(np.array([c for c, _, _ in self._extra]))
        return E, np.array([lo for _, lo, _ in self._extra]), np.array([hi for _, _, hi in self._extra])

    # -- objective ----------------------------------------------------------------
    def set_objective(self, c, sense="min"):
        """Objective ``c . x`` (physical units), minimised or maximised.

        Parameters
        ----------
        c : array_like (4N,) or tuple of four (depth, width) arrays
            Coefficients of ``(q1, q2, s1, s2)``.
        sense : {"min", "max"}
        """
        F = self.formulation
        if isinstance(c, tuple):
            c = F.to_vector(*c)
        c = np.asarray(c, dtype=float)
        if c.shape != (F.n_vars,):
            raise InvalidParameterError(f"objective must have shape ({F.n_vars},), got {c.shape}")
        if sense not in ("min", "max"):
            raise InvalidParameterError(f"sense must be 'min' or 'max', got {sense!r}")
        self._c = c.copy()
        self._sense = 1.0 if sense == "min" else -1.0
        self.version["cost"] += 1

    def set_bead_objective(self, z, i, quantity="p", sense="min"):
        """Objective: one bead's ``quantity`` (``"p"``, ``"charge"``, ``"q1"``, ...).

        Parameters
        ----------
        %(bead_quantity)s
        sense : {"min", "max"}
            Minimise or maximise.
        """
        self.set_objective(self.formulation.quantity_row(z, i, quantity), sense)

    # -- the scaled standard form the backends see ----------------------------------
    def standard_form(self):
        """Edge form in scaled units (see the class Notes).

        Returns
        -------
        dict
            ``A`` (CSC, rows: equilibrium then extra), ``row_lo``, ``row_hi``,
            ``col_lo``, ``col_hi`` (``u`` bounds), ``cost`` (minimised, normalised to
            max 1), ``cost_scale`` (physical objective = ``cost_scale * cost . u``),
            ``row_scale`` (scaled row = ``row_scale * physical row``).
        """
        F = self.formulation
        E, elo, ehi = self.extra_rows()
        d = self._d
        if E.shape[0]:
            Eu = (E @ sp.diags(d) @ self._Tbig).tocsr()
            es = 1.0 / np.maximum(abs(Eu).max(axis=1).toarray().ravel(), 1e-300)
            Eu = sp.diags(es) @ Eu
            A = sp.vstack([self._Aeq_u, Eu]).tocsc()
            rlo = np.concatenate([self._b_u, elo * es])
            rhi = np.concatenate([self._b_u, ehi * es])
            rs = np.concatenate([self._eq_scale, es])
        else:
            A, rlo, rhi, rs = self._Aeq_u, self._b_u, self._b_u, self._eq_scale
        lo = np.zeros(F.n_vars)
        hi = np.full(F.n_vars, np.inf)
        if self._fixed.any():
            u = edge_weights(F.slopes[self._fixed], self._fixed_x[self._fixed])
            u = np.maximum(u, 0.0) / self._d[4 * np.flatnonzero(self._fixed)][:, None]
            cols = (4 * np.flatnonzero(self._fixed)[:, None] + np.arange(4)).ravel()
            lo[cols] = u.ravel()
            hi[cols] = u.ravel()
        cu = self._Tbig.T @ (d * self._c) * self._sense
        cmax = float(np.abs(cu).max(initial=0.0))
        cs = cmax if cmax > 0 else 1.0
        return {"A": A, "row_lo": rlo, "row_hi": rhi, "col_lo": lo, "col_hi": hi,
                "cost": cu / cs, "cost_scale": cs * self._sense, "row_scale": rs}

    def purify(self, u, reduced_costs=None, zero=None):
        """The exact vertex the solver's point ``u`` approaches (:func:`granlp.lp.purify.purify`).

        Parameters
        ----------
        u : numpy.ndarray, shape (4N,)
            Scaled edge weights.
        reduced_costs : numpy.ndarray, optional
            Duals of ``u >= 0``.
        zero : numpy.ndarray of bool, optional
            A given zero set (polish only).

        Returns
        -------
        u_vertex : numpy.ndarray or None
        info : dict
        """
        from .purify import purify

        return purify(self, u, reduced_costs, zero)

    def to_physical(self, u):
        """Scaled edge weights ``u`` -> physical ``x``.

        Parameters
        ----------
        u : numpy.ndarray
            Edge weights of the scaled standard form.

        Returns
        -------
        numpy.ndarray, shape (4N,)
            ``(q1, q2, s1, s2)`` per bead, units of the bead weight.
        """
        return self._d * (self._Tbig @ u)

    # -- solving ----------------------------------------------------------------------
    def objective_vector(self):
        """The objective's coefficients ``c`` (physical units, (4N,)), whatever the sense.

        Returns
        -------
        numpy.ndarray, shape (4N,)
        """
        return self._c

    def _get_backend(self):
        if self._backend is None:
            self._backend = make_backend(self, self.backend_name, self.method, **self.options)
        return self._backend

    def solve(self, time_limit=None, raise_on_error=True, check=True):
        """Solve the current program; the answer verified by :func:`granlp.lp.verify.check_result`.

        Parameters
        ----------
        time_limit : float, optional
            Seconds (default: the program's ``time_limit``).
        raise_on_error : bool
            Raise on an answer that does not verify (default), else an ``error`` result.
        check : bool
            Pass the optimum through the shared checker (default True).

        Returns
        -------
        LPResult
            ``optimal``: ``x`` rebuilt exactly from the optimal ``p`` of every bead
            (:meth:`rebuild`, so the equilibrium holds to rounding) and checked by
            the shared checker; if the rebuilt point fails it (an open contact
            ``q = 0`` the rebuild puts at ``-1e-9``), the solver's own point is
            checked instead; a purified or polished vertex is tried before the
            solver's own point (``info["point"]`` says which was kept, ``vertex``
            whether it is a vertex); ``infeasible``: a certificate verified by
            :func:`granlp.lp.certificate.verify_certificate`; ``unbounded`` (cannot
            happen for ``mu < tan 60``, kept for completeness).

        Raises
        ------
        SolverError
            Time limit, numerical failure, an infeasibility claim whose certificate
            does not verify, or an optimum that fails the shared checker (with
            ``raise_on_error=False`` an ``error`` result is returned instead).
        """
        from .verify import check_result

        tl = self.time_limit if time_limit is None else time_limit
        be = self._get_backend()
        t0 = time.perf_counter()
        try:
            raw = be.solve(tl)
        except SolverError as e:
            if raise_on_error:
                raise
            return LPResult(status="error", raw_status=str(e.raw_status), backend=self.backend_name,
                            time=time.perf_counter() - t0, info={"error": str(e)})
        return check_result(self, raw, time.perf_counter() - t0, check=check, raise_on_error=raise_on_error)

    def feasible(self, **kw):
        """Solve with a zero objective; returns the :class:`LPResult`.

        Parameters
        ----------
        **kw
            Passed to :meth:`solve` (``time_limit``, ...).

        Returns
        -------
        LPResult
            ``status`` ``"optimal"`` (a network, verified) or ``"infeasible"`` (a verified certificate).
        """
        c, s = self._c, self._sense
        self.set_objective(np.zeros(self.formulation.n_vars))
        try:
            return self.solve(**kw)
        finally:
            self._c, self._sense = c, s
            self.version["cost"] += 1

    def bead_extrema(self, z, i, quantity="p", **kw):
        """Minimum and maximum of one bead's ``quantity`` over the current program.

        Two solves that differ only in the objective (HiGHS keeps its model and
        basis between them).  Returns the two :class:`LPResult`.

        %(bead_solve)s
        lo, hi : LPResult
            The minimising and the maximising solve.
        """
        self.set_bead_objective(z, i, quantity, "min")
        lo = self.solve(**kw)
        self.set_bead_objective(z, i, quantity, "max")
        hi = self.solve(**kw)
        return lo, hi

    def bead_range(self, z, i, quantity="p", **kw):
        """``(min, max)`` of ``quantity`` (``"p"`` = s1 - s2, ``"charge"``, ...) at bead ``(z, i)``.

        Raises
        ------
        InfeasibleProblemError
            When no network satisfies the program (with the verified certificate).

        %(bead_solve)s
        (float, float)
            Minimum and maximum, units of the bead weight.
        """
        lo, hi = self.bead_extrema(z, i, quantity, **kw)
        for r in (lo, hi):
            if r.status == "infeasible":
                raise InfeasibleProblemError("no exact network satisfies the program", r)
        return lo.objective, hi.objective

    # -- post-processing -------------------------------------------------------------
    def rebuild(self, x, clamp=True):
        """Recompute every bead forward from its ``p = s1 - s2``, the fixed beads kept.

        See :func:`granlp.lp.rebuild.rebuild`.

        Parameters
        ----------
        x : numpy.ndarray, shape (4N,)
            Physical point.
        clamp : bool
            Clamp each ``p`` into its interval (interior-point answers).

        Returns
        -------
        numpy.ndarray, shape (4N,)
        """
        from .rebuild import rebuild

        return rebuild(self.problem, self.formulation, x, self._fixed, self._fixed_x, clamp)

    def count_active(self, x, tol):
        """Active contact constraints and open contacts at ``x`` (relative ``tol`` of ``<C(z)>``).

        %(point_tol_parameters)s

        Returns
        -------
        n_active, n_open : int
            Coulomb-edge rows at their limit (``u_e = 0``; an open contact counts its
            two edges) and contacts with ``q = 0``.
        """
        at_edge, X, m = self._at_edge(x, tol)
        n_active = int(at_edge.sum()) if self.problem.law.mu > 0 else 4 * self.formulation.n_beads
        return n_active, int((X[:, :2] <= tol * m).sum())

    def _at_edge(self, x, tol):
        """Which edge weights of ``x`` are at most ``tol <C(z)>``, shape (N, 4), with
        ``x`` per bead, shape (N, 4), and each bead's ``<C(z)>``, shape (N, 1)."""
        F = self.formulation
        X = x.reshape(-1, 4)
        m = F.layer_mean[F.bead_z][:, None]
        return edge_weights(F.slopes, X) <= tol * m, X, m

    def active_signature(self, x, tol):
        """Hashable signature of the active set at ``x`` (to spot duplicate vertices).

        %(point_tol_parameters)s

        Returns
        -------
        bytes
            Equal for two points with the same active edges.
        """
        return np.packbits(self._at_edge(x, tol)[0]).tobytes()
