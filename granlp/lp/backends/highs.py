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
with everything above fixed, kept alive and re-solved warm (see its docstring);
:class:`FreshWindow` the same band built for one position.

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

import time

import numpy as np

from ...errors import SolverError
from . import RawSolution, stale

__all__ = ["HighsBackend", "METHODS", "new_highs", "pass_model", "HighsWindow", "FreshWindow", "recheck_certificate"]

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
        if self.h is None or stale(self._seen, v, ("rows",)):
            self.h = new_highs(self.hp)
            self._options()
            pass_model(self.h, self.hp, sf["A"], sf["cost"], sf["col_lo"], sf["col_hi"], sf["row_lo"], sf["row_hi"])
        else:
            if stale(self._seen, v, ("bounds",)):
                self.h.changeColsBounds(n, idx, sf["col_lo"], sf["col_hi"])
            if stale(self._seen, v, ("cost",)):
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


class _Transposed:
    """A block of rows with its transpose built once: ``check_farkas`` only computes ``A^T y``."""

    def __init__(self, A):
        self.T = A.T.tocsr()
        self.shape = A.shape


def recheck_certificate(c, kk, old, new, rel_tol=1e-9):
    """A verified Farkas check redone with one fixed bead's forces changed (its margin is affine in them).

    The check of :func:`granlp.lp.certificate.check_farkas` (the sign of the
    multipliers kept) with that bead's term of ``R(y)`` and of the scale replaced.

    Parameters
    ----------
    c : CertificateCheck
        The verified check (its ``r``, ``A_eq^T y`` per column of the block, is used).
    kk : int
        The bead's position in the block (its columns ``4 kk .. 4 kk + 3``).
    old, new : array_like, shape (4,)
        Its ``q1, q2, s1, s2`` in the check and the ones to check (physical units).
    rel_tol : float
        Required relative margin (as the check's).

    Returns
    -------
    CertificateCheck
    """
    from ..certificate import CertificateCheck

    R = c.r[4 * kk:4 * kk + 4]
    old = np.asarray(old, dtype=float)
    new = np.asarray(new, dtype=float)
    upper = c.upper + float(R @ new) - float(R @ old)
    scale = c.scale + float(np.abs(R * new).sum()) - float(np.abs(R * old).sum())
    margin = c.lower - upper
    rel = margin / scale if scale > 0 else (np.inf if margin > 0 else -np.inf)
    return CertificateCheck(ok=bool(np.isfinite(margin) and margin > 0 and rel > rel_tol), lower=c.lower,
                            upper=upper, margin=margin, relative=float(rel), scale=scale, r=c.r)


class HighsWindow:
    """A band of layers of the network, everything above fixed, as one HiGHS model kept alive.

    The window of layer ``z`` holds the rows (eq. 4 and the cone) of the beads of
    layers ``z .. z + depth`` and the columns of layers ``z - 1 .. z + depth``, layer
    ``z - 1`` fixed at given forces, straight from
    :class:`~granlp.lp.formulation.Formulation` (no physics re-written).  Rows and
    columns are scaled by one factor, the exact mean charge ``m = <C(z)>`` of the
    window's first layer (``y = x / m``, rows divided by ``m``), so that the matrix of
    the window does not depend on ``z`` where the layers repeat (a regular slab):
    moving the window then only changes bounds, and HiGHS's dual simplex restarts
    from the previous basis.  The model is passed again only when the window's rows
    differ (a heap's layers, per-contact angles): each layer's rows are compared
    through a fingerprint of their coefficients.

    Parameters
    ----------
    form : Formulation
    depth : int
        Layers below the first one (``zb = z + depth``, clipped to the last layer).
    tol : float
        HiGHS primal and dual feasibility tolerance (scaled units).
    strategy : int
        HiGHS's ``simplex_strategy``: 1 (dual simplex, the default: feasibility
        verdicts after bound changes) or 4 (primal simplex: repeated ranges of
        :meth:`p_range`, where the objective changes and the basis stays feasible).

    Attributes
    ----------
    calls : int
        Solves (``run()`` calls).
    seconds : float
        Time in them.
    passes : int
        Models passed to HiGHS (a new structure).
    certificate : CertificateCheck or None
        The verified Farkas check of the last infeasible verdict.

    Notes
    -----
    A verdict "infeasible" is returned only with a Farkas certificate verified by
    :func:`granlp.lp.certificate.verify_multipliers` on the whole formulation
    (multipliers outside the window are zero; the beads above and the fixed beads
    of layer ``z`` at their forces): it proves that the network drawn so far has no
    completion.  Feasibility within the tolerance proves nothing and is only a
    "maybe".
    """

    def __init__(self, form, depth, tol=1e-9, strategy=1):
        self.hp = _import_highspy()
        self.form = form
        self.depth = int(depth)
        self.strategy = int(strategy)
        self.unverified = None  # the last solve's certificate when it claimed infeasible and did not verify
        self.tol = float(tol)
        F = form
        D = F.problem.shape[0]
        self._first = np.searchsorted(F.bead_z, np.arange(D + 1))  # first bead of each layer (and the end)
        self._fp = {}
        self._key = None
        self.h = None
        self.calls = 0
        self.seconds = 0.0
        self.passes = 0
        self.certificate = None
        self._state = None
        self._layers = {}
        self._rows_z = None
        self._pending = None

    def _span(self, z):
        """Bead ranges ``(k_above, k0, k1)``: layer ``z - 1`` from ``k_above``, rows of beads ``k0 .. k1 - 1``."""
        D = self.form.problem.shape[0]
        zb = min(z + self.depth, D - 1)
        k0 = int(self._first[z])
        return (int(self._first[z - 1]) if z > 0 else k0), k0, int(self._first[zb + 1])

    def _fingerprint(self, z):
        """The coefficients of layer ``z``'s rows, their columns relative to layer ``z - 1``'s first."""
        fp = self._fp.get(z)
        if fp is None:
            F = self.form
            ka, k0, k1 = int(self._first[max(z - 1, 0)]), int(self._first[z]), int(self._first[z + 1])
            parts = []
            A = F.A  # CSR: the rows' slices of its arrays (no scipy submatrix)
            for r0, r1 in ((3 * k0, 3 * k1), (F.n_eq + 4 * k0, F.n_eq + 4 * k1)):
                ip = A.indptr[r0:r1 + 1]
                parts += [np.diff(ip).tobytes(), (A.indices[ip[0]:ip[-1]] - 4 * ka).tobytes(),
                          A.data[ip[0]:ip[-1]].tobytes()]
            fp = self._fp[z] = (z == 0, k0 - ka, k1 - k0, b"".join(parts))
        return fp

    def _window_rows(self, ka, k0, k1):
        F = self.form
        eq = np.arange(3 * k0, 3 * k1)
        cone = np.arange(F.n_eq + 4 * k0, F.n_eq + 4 * k1)
        return eq, cone

    def _pass(self, ka, k0, k1):
        import scipy.sparse as sp

        F, hp = self.form, self.hp
        A = sp.vstack([F.A[3 * k0:3 * k1], F.A[F.n_eq + 4 * k0:F.n_eq + 4 * k1]]).tocsr()[:, 4 * ka:4 * k1]
        n, m = A.shape[1], A.shape[0]
        # granlp's own equilibrium rows of the window (physical), for the check, which only
        # needs their transpose (kept, not rebuilt at every check)
        self._A_eq = _Transposed(A[: 3 * (k1 - k0)])
        self.h = new_highs(hp)
        h = self.h
        for k, v in (("output_flag", False), ("log_to_console", False), ("presolve", "off"), ("solver", "simplex"),
                     ("simplex_strategy", self.strategy), ("threads", 1),
                     ("primal_feasibility_tolerance", self.tol), ("dual_feasibility_tolerance", self.tol)):
            h.setOptionValue(k, v)
        pass_model(h, hp, A, np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(m), np.zeros(m))
        self._cost_cols = np.zeros(0, dtype=np.int32)
        self.passes += 1

    def _layer(self, z, ka, k0, k1):
        """What a window at layer ``z`` needs of the formulation (cached per layer).

        ``(key, m, lo, hi, rlo, rhi)``: the rows' fingerprint, the scale, the scaled
        column bounds (before anything is fixed) and row bounds, infinite entries
        as HiGHS's infinity.
        """
        c = self._layers.get(z)
        if c is None:
            F = self.form
            D = F.problem.shape[0]
            zb = min(z + self.depth, D - 1)
            key = tuple(self._fingerprint(zz) for zz in range(z, zb + 1))
            m = float(F.layer_mean[z])
            inf = self.hp.kHighsInf
            cols = np.arange(4 * ka, 4 * k1)
            eq, cone = self._window_rows(ka, k0, k1)
            bounds = [np.asarray(a, dtype=float) / m
                      for a in (F.col_lo[cols], F.col_hi[cols], np.concatenate([F.row_lo[eq], F.row_lo[cone]]),
                                np.concatenate([F.row_hi[eq], F.row_hi[cone]]))]
            bounds = [np.where(np.isfinite(b), b, -inf if j % 2 == 0 else inf) for j, b in enumerate(bounds)]
            if len(self._layers) >= 256:
                self._layers.clear()
            c = self._layers[z] = (key, m, *bounds)
        return c

    def load(self, z, forces, prefix=()):
        """Move the window to layer ``z``: layer ``z - 1`` fixed at ``forces``, ``prefix`` beads of layer ``z`` too.

        Parameters
        ----------
        z : int
        forces : tuple of four (depth, width) arrays
            ``q1, q2, s1, s2`` of the network drawn so far (physical units).
        prefix : sequence of int
            Columns ``i`` of the beads of layer ``z`` already drawn: their
            horizontal forces ``s1, s2`` are fixed (their vertical forces follow).
        """
        F = self.form
        ka, k0, k1 = self._span(z)
        key, m, lo0, hi0, rlo, rhi = self._layer(z, ka, k0, k1)
        if key != self._key:
            self._pass(ka, k0, k1)
            self._key = key
            self._rows_z = None
        lo, hi = lo0.copy(), hi0.copy()
        q1, q2, s1, s2 = forces
        if z > 0:
            zi, ii = F.bead_z[ka:k0], F.bead_i[ka:k0]
            for j, arr in enumerate((q1, q2, s1, s2)):
                v = np.asarray(arr, dtype=float)[zi, ii] / m
                lo[j:4 * (k0 - ka):4] = v
                hi[j:4 * (k0 - ka):4] = v
        prefix = np.asarray(prefix, dtype=np.int64)
        if prefix.size:
            kk = F.bead_index[z, prefix] - ka
            for j, arr in ((2, s1), (3, s2)):
                v = np.asarray(arr, dtype=float)[z, prefix] / m
                lo[4 * kk + j] = v
                hi[4 * kk + j] = v
        # the bounds reach HiGHS only when it solves (:meth:`_push`): a verdict found
        # without it (:meth:`verify`) costs no bound change
        self._pending = (lo, hi, z, rlo, rhi)
        fixed = np.zeros(F.n_beads, dtype=bool)
        fixed[ka:k0] = z > 0
        if prefix.size:
            fixed[kk + ka] = True
        self._state = (z, m, ka, k0, k1, fixed, forces)

    def _push(self):
        """Pass the bounds of the last :meth:`load` to HiGHS (once)."""
        if self._pending is None:
            return
        lo, hi, z, rlo, rhi = self._pending
        h = self.h
        h.changeColsBounds(lo.size, np.arange(lo.size, dtype=np.int32), lo, hi)
        if self._rows_z != z:  # the row bounds depend on the layer alone
            h.changeRowsBounds(rlo.size, np.arange(rlo.size, dtype=np.int32), rlo, rhi)
            self._rows_z = z
        self._pending = None

    def feasible(self):
        """Whether the loaded window has a point: True, False (proved) or None (undecided).

        Returns
        -------
        bool or None
            True: HiGHS found a point within its tolerance (not a proof); False: no
            completion exists, proved by a verified Farkas certificate (kept in
            :attr:`certificate`); None: infeasible claimed without a certificate that
            verifies, or any other status.
        """

        hp = self.hp
        h = self.h
        self._push()
        self._zero_cost()
        t0 = time.perf_counter()
        h.run()
        self.seconds += time.perf_counter() - t0
        self.calls += 1
        st = h.getModelStatus()
        M = hp.HighsModelStatus
        self.certificate = None
        self.unverified = None
        if st == M.kOptimal:
            return True
        if st not in (M.kInfeasible, M.kUnboundedOrInfeasible, M.kUnknown):
            return None
        _, has, ray = h.getDualRay()
        if not has:
            return None
        ray = np.asarray(ray, dtype=float)
        chk = self._verify(ray)
        if chk.ok:
            self.certificate = chk
            return False
        self.unverified = chk
        return None

    def _zero_cost(self):
        """The objective back to zero (a feasibility problem) after :meth:`p_range`."""
        if self._cost_cols.size:
            self.h.changeColsCost(self._cost_cols.size, self._cost_cols, np.zeros(self._cost_cols.size))
            self._cost_cols = np.zeros(0, dtype=np.int32)

    def p_range(self, i):
        """``(min, max)`` of ``p = s1 - s2`` of the free bead ``(z, i)`` of the loaded window; None if it has no point.

        Two solves (minimise, then maximise), warm from the model's last basis.  The
        values are HiGHS's optima within its tolerance, not proofs: a range to draw a
        witness from, not a bound that sampling relies on.

        Parameters
        ----------
        i : int
            Column of a bead of the loaded layer ``z`` that is not fixed.

        Returns
        -------
        (float, float) or None
            In units of the bead weight.
        """
        z, m, ka, k0, k1, fixed, forces = self._state
        k = int(self.form.bead_index[z, i]) - ka
        if fixed[k + ka]:
            raise SolverError(f"bead ({z}, {i}) is fixed in the window")
        hp, h = self.hp, self.h
        self._push()
        self._zero_cost()
        cols = np.array([4 * k + 2, 4 * k + 3], dtype=np.int32)
        h.changeColsCost(2, cols, np.array([1.0, -1.0]))
        self._cost_cols = cols
        out = []
        for sense in (hp.ObjSense.kMinimize, hp.ObjSense.kMaximize):
            h.changeObjectiveSense(sense)
            t0 = time.perf_counter()
            h.run()
            self.seconds += time.perf_counter() - t0
            self.calls += 1
            if h.getModelStatus() != hp.HighsModelStatus.kOptimal:
                return None
            out.append(m * h.getInfo().objective_function_value)
        return out[0], out[1]

    def refuted_within_tolerance(self):
        """Whether the last undecided solve's certificate refutes the window by a margin below the check's tolerance.

        Its margin is positive (``L(y) > R(y)``) but not by the relative ``1e-9``
        that a proof needs: the window, a relaxation of the whole network, is
        infeasible up to round-off, so the prefix lies on the edge of the feasible
        set within that tolerance.
        """
        chk = self.unverified
        return chk is not None and np.isfinite(chk.margin) and chk.margin > 0 and chk.relative > 0

    def recheck(self, i, values, rel_tol=1e-9):
        """The last verified certificate checked again with one fixed bead of layer ``z`` elsewhere.

        The multipliers do not depend on the fixed beads' forces, and the margin of
        the check is affine in them, so one certificate refutes a whole segment of
        values of a drawn bead (every point between two values that pass).  The
        check of :func:`granlp.lp.certificate.check_farkas` (same sign of the
        multipliers) with that bead's term of ``R(y)`` and of the scale replaced.

        Parameters
        ----------
        i : int
            Column of a bead of the loaded layer ``z`` fixed in the window (one of
            the ``prefix`` of :meth:`load`).
        values : array_like, shape (4,)
            Its ``q1, q2, s1, s2`` to check (physical units).
        rel_tol : float
            Required relative margin (as the check's).

        Returns
        -------
        CertificateCheck
            Whether the certificate proves that the window has no point with bead
            ``(z, i)`` at ``values`` (the rest as loaded).
        """
        if self.certificate is None:
            raise SolverError("recheck needs a verified certificate of the last solve")
        z, m, ka, k0, k1, fixed, forces = self._state
        k = int(self.form.bead_index[z, i])
        if not fixed[k]:
            raise SolverError(f"bead ({z}, {i}) is not fixed in the window")
        old = np.array([float(np.asarray(a)[z, i]) for a in forces])
        return recheck_certificate(self.certificate, k - ka, old, values, rel_tol)

    def feasible_inside(self, delta):
        """Solve the loaded window with every free bead's cone rows tightened by ``delta``.

        A point of this tighter window lies at least ``delta`` (in units of the
        window's mean charge) inside every contact law of the beads not fixed, so its
        ``p`` (:meth:`solution_p`) can be recomputed exactly without falling outside by
        round-off.  The bounds are restored afterwards.

        Parameters
        ----------
        delta : float
            The margin, relative to the mean charge of the window's first layer.

        Returns
        -------
        bool
            Whether HiGHS found such a point (within its tolerance; not a proof).
        """
        z, m, ka, k0, k1, fixed, forces = self._state
        n = k1 - k0
        free = np.nonzero(~fixed[k0:k1])[0]
        rows = (3 * n + 4 * free[:, None] + np.arange(4)).ravel().astype(np.int32)
        inf = self.hp.kHighsInf
        h = self.h
        self._push()
        self._zero_cost()
        h.changeRowsBounds(rows.size, rows, np.full(rows.size, float(delta)), np.full(rows.size, inf))
        t0 = time.perf_counter()
        h.run()
        self.seconds += time.perf_counter() - t0
        self.calls += 1
        ok = h.getModelStatus() == self.hp.HighsModelStatus.kOptimal
        h.changeRowsBounds(rows.size, rows, np.zeros(rows.size), np.full(rows.size, inf))
        return ok

    def solution_p(self):
        """``p = s1 - s2`` of the window's beads in the last solution (a point, not a proof).

        Returns
        -------
        z, i : numpy.ndarray of int, shape (n,)
            The beads of layers ``z .. zb`` (the window's rows), in formulation order.
        p : numpy.ndarray, shape (n,)
            Their ``p`` in the last feasible solve (units of the bead weight), within
            the solver's tolerance of the window's constraints.
        """
        F = self.form
        z, m, ka, k0, k1, fixed, forces = self._state
        x = np.asarray(self.h.getSolution().col_value, dtype=float)
        off = 4 * (k0 - ka)
        s1 = x[off + 2:4 * (k1 - ka):4]
        s2 = x[off + 3:4 * (k1 - ka):4]
        return F.bead_z[k0:k1], F.bead_i[k0:k1], (s1 - s2) * m

    def verify(self, y_eq):
        """Whether given multipliers of the loaded window's equilibrium rows prove it has no point.

        The same check as an infeasible solve's (:meth:`_verify`), for multipliers
        found elsewhere (the exact sampler's compiled window LP); when they verify,
        they become :attr:`certificate` (so :meth:`recheck` works with them).  No
        HiGHS solve; the window's model must exist (built by :meth:`load`).

        Parameters
        ----------
        y_eq : numpy.ndarray, shape (3 n,)
            Multipliers of the equilibrium rows ``3 (k - k0) + r`` of the window's
            beads ``k`` (physical units, either sign).

        Returns
        -------
        bool
            True when the Farkas check verifies (a proof); False proves nothing.
        """
        z, m, ka, k0, k1, fixed, forces = self._state
        y = np.asarray(y_eq, dtype=float)
        if y.shape != (3 * (k1 - k0),):
            raise SolverError(f"verify needs {3 * (k1 - k0)} multipliers, got shape {y.shape}")
        chk = self._verify_rows(y)
        self.certificate = chk if chk.ok else None
        return bool(chk.ok)

    def _verify(self, ray):
        """The window's row multipliers (HiGHS's scaled dual ray) as a certificate of the whole network, verified."""
        z, m, ka, k0, k1, fixed, forces = self._state
        return self._verify_rows(ray[: 3 * (k1 - k0)] / m)

    def _verify_rows(self, y_eq):
        """The Farkas check of physical multipliers ``y_eq`` of the window's equilibrium rows.

        Multipliers outside the window's equilibrium rows are zero, so the check
        only needs the window's own columns (layers ``z - 1 .. zb``): granlp's
        equilibrium rows of the window, the beads' cones and loads, layer ``z - 1``
        and the fixed beads of layer ``z`` at their forces.
        """
        from ..certificate import check_farkas

        F = self.form
        z, m, ka, k0, k1, fixed, forces = self._state
        zi, ii = F.bead_z[ka:k1], F.bead_i[ka:k1]
        vals = np.stack([np.asarray(a, dtype=float)[zi, ii] for a in forces], axis=1)
        return check_farkas(self._A_eq, F.row_lo[3 * k0:3 * k1], y_eq, F.slopes[ka:k1],
                            F.layer_load[zi], fixed[ka:k1], vals)


class FreshWindow:
    """The LP of layers ``z .. zb`` of a network with everything above fixed.

    A thin adapter over :class:`granlp.lp.formulation.Formulation` (the rows and
    their scaling come from there; nothing of the physics is re-written): the rows
    of the beads of layers ``z .. zb`` (eq. 4 and the cone), the columns of the
    beads of layers ``z - 1 .. zb``, layer ``z - 1`` fixed at the given forces, in
    the formulation's per-layer scaled units, solved by HiGHS primal simplex and
    re-solved warm after each bound or objective change within this position.
    Built fresh for each position, so that its ``p`` ranges (which the exact
    sampler draws from with ``method="lp"`` or ``"certify"``) depend on the
    position alone; the membership tests, which need verdicts only, use the
    persistent :class:`HighsWindow`.

    Parameters
    ----------
    form : Formulation
    z, zb : int
        First and last layer of the window (``0 <= z <= zb < depth``).
    forces : tuple of four (depth, width) arrays
        ``q1, q2, s1, s2``; only layer ``z - 1`` is read.
    tol : float
        HiGHS primal and dual feasibility tolerance (scaled units).
    """

    def __init__(self, form, z, zb, forces, tol=1e-9):
        import scipy.sparse as sp

        highspy = _import_highspy()
        F = form
        g = F.problem.geometry
        self.form = F
        self.z, self.zb = z, zb
        bz = F.bead_z
        rows_b = np.nonzero((bz >= z) & (bz <= zb))[0]
        cols_b = np.nonzero((bz >= max(z - 1, 0)) & (bz <= zb))[0]
        rows = np.concatenate([(3 * rows_b[:, None] + np.arange(3)).ravel(),
                               F.n_eq + (4 * rows_b[:, None] + np.arange(4)).ravel()])
        cols = (4 * cols_b[:, None] + np.arange(4)).ravel()
        self._colpos = np.full(F.n_vars, -1, dtype=np.int64)
        self._colpos[cols] = np.arange(cols.size)
        d = F.col_scale[cols]
        r = F.row_scale[rows]
        A = F.A[rows][:, cols]
        A = (sp.diags(r) @ A @ sp.diags(d)).tocsc()
        lo_r = F.row_lo[rows] * r
        hi_r = F.row_hi[rows] * r
        lo_c = F.col_lo[cols] / d
        hi_c = F.col_hi[cols] / d
        if z > 0:
            q1, q2, s1, s2 = forces
            for i in np.nonzero(g.mask[z - 1])[0]:
                for j, arr in enumerate((q1, q2, s1, s2)):
                    c = self._colpos[F.col(z - 1, i, j)]
                    lo_c[c] = hi_c[c] = arr[z - 1, i] / d[c]
        self._d = d
        self._lo_c = lo_c
        self._hi_c = hi_c
        h = new_highs(highspy)
        for k, v in (("output_flag", False), ("log_to_console", False), ("presolve", "off"), ("solver", "simplex"),
                     # primal simplex: a change of objective keeps the basis primal feasible;
                     # measured 10x faster than dual simplex on these re-solves
                     ("simplex_strategy", 4), ("threads", 1), ("primal_feasibility_tolerance", tol),
                     ("dual_feasibility_tolerance", tol)):
            h.setOptionValue(k, v)
        pass_model(h, highspy, A, np.zeros(cols.size), lo_c, hi_c, lo_r, hi_r)
        self._h = h
        self._hs = highspy
        self._cost_cols = np.zeros(0, dtype=np.int32)
        self._presolve = False
        self.calls = 0
        self.seconds = 0.0

    def _c(self, z, i, j):
        return int(self._colpos[self.form.col(z, i, j)])

    def fix(self, z, i, s1, s2):
        """Fix the horizontal forces ``s1, s2`` of bead ``(z, i)`` (physical units)."""
        for j, v in ((2, s1), (3, s2)):
            c = self._c(z, i, j)
            self._h.changeColBounds(c, v / self._d[c], v / self._d[c])

    def _run(self):
        t0 = time.perf_counter()
        self._h.run()
        self.seconds += time.perf_counter() - t0
        self.calls += 1
        st = self._h.getModelStatus()
        ok = self._hs.HighsModelStatus
        if st == ok.kOptimal:
            return True
        if st == ok.kInfeasible:
            return False
        if self._presolve:
            # presolve may stop at "infeasible or unbounded" (or unknown): decide without it
            self._h.setOptionValue("presolve", "off")
            self._presolve = False
            try:
                return self._run()
            finally:
                self._h.setOptionValue("presolve", "on")
                self._presolve = True
        raise SolverError(f"HiGHS returned {self._h.modelStatusToString(st)} on a window LP")

    def _set_cost(self, cols, vals):
        h = self._h
        if self._cost_cols.size:
            h.changeColsCost(self._cost_cols.size, self._cost_cols, np.zeros(self._cost_cols.size))
        cols = np.asarray(cols, dtype=np.int32)
        h.changeColsCost(cols.size, cols, np.asarray(vals, dtype=float))
        self._cost_cols = cols

    def feasible(self):
        """Whether the window has a point (zero objective)."""
        self._set_cost([], [])
        self._h.changeObjectiveSense(self._hs.ObjSense.kMinimize)
        return self._run()

    def for_feasibility(self):
        """Switch to dual simplex with presolve, for a single feasibility solve.

        Measured 15-35 % faster than the primal simplex kept for repeated min/max
        (window LPs of the exact fallback's membership tests).
        """
        self._h.setOptionValue("simplex_strategy", 1)
        self._h.setOptionValue("presolve", "on")
        self._presolve = True
        return self

    def unfix(self, z, i):
        """Release bead ``(z, i)``'s horizontal forces to their bounds of the formulation."""
        for j in (2, 3):
            c = self._c(z, i, j)
            self._h.changeColBounds(c, self._lo_c[c], self._hi_c[c])

    def p_value(self, z, i):
        """``p = s1 - s2`` of bead ``(z, i)`` in the last solution (physical units)."""
        x = self._h.getSolution().col_value
        c1, c2 = self._c(z, i, 2), self._c(z, i, 3)
        return x[c1] * self._d[c1] - x[c2] * self._d[c2]

    def p_range(self, z, i):
        """``(min, max)`` of ``p = s1 - s2`` of bead ``(z, i)`` over the window, or None if infeasible."""
        c1, c2 = self._c(z, i, 2), self._c(z, i, 3)
        d1, d2 = self._d[c1], self._d[c2]
        self._set_cost([c1, c2], [d1, -d2])
        out = []
        for sense in (self._hs.ObjSense.kMinimize, self._hs.ObjSense.kMaximize):
            self._h.changeObjectiveSense(sense)
            if not self._run():
                return None
            out.append(self._h.getInfo().objective_function_value)
        return out[0], out[1]
