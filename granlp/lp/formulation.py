"""The whole force network of a piling as one sparse linear program.

Variables
---------
Four per existing bead, in the order of :data:`granlp.network.FORCE_KEYS`:
``(q1, q2, s1, s2)`` (docs/file-format.md: vertical components positive downward, horizontal
components positive towards +x, units of the bead weight).  Bead ``k`` is the
``k``-th ``True`` entry of ``geometry.mask`` in row-major order (layer ``z`` from the
top, then column ``i``); its variables are columns ``4 k + j``.

Constraints (all generated from :mod:`granlp.equations`)
--------------------------------------------------------
- 3 equality rows per bead, rows ``3 k + r``: line ``r`` of the paper's eq. (4), from
  the bead's own table :func:`~granlp.equations.equilibrium_tables` of its four
  contact angles (own variables; the upper-left bead's ``q1, s1`` and the
  upper-right bead's ``q2, s2``) and :data:`~granlp.equations.EQUILIBRIUM_RHS`
  (times the weight ``w``); at the top layer the lid's ``Q1 = Q2 = C0/2`` moves to
  the right-hand side.  On the regular lattice every bead's table is
  :data:`~granlp.equations.EQUILIBRIUM_OWN`, :data:`~granlp.equations.EQUILIBRIUM_IN`.
- 4 inequality rows per bead, rows ``3 N + 4 k + m``, each ``>= 0``: the cone of
  the bead's two lower contacts (``Problem.bead_slopes``,
  :func:`~granlp.equations.contact_slopes`), ``s1 - a1 q1``, ``b1 q1 - s1``,
  ``s2 - a2 q2``, ``b2 q2 - s2``.
- column bounds ``q1, q2 >= 0`` (implied by the cone when ``mu > 0``, needed at
  ``mu = 0``); ``s1, s2`` free.

Everything is held as ``row_lo <= A x <= row_hi``, ``col_lo <= x <= col_hi`` in
physical units (:class:`Formulation`).  The backends solve the *scaled* program in
``y = x / d`` with rows multiplied by ``r``: ``d`` is the exact mean charge of the
bead's layer, ``<C(z)> = layer_load(z) / n_beads(z)``, and ``r = 1/<C(z)>`` for every
row of layer ``z``, so that every coefficient and right-hand side of a deep layer is
of order one (the charges grow linearly with depth otherwise).
"""

import numpy as np
import scipy.sparse as sp

from ..equations import EQUILIBRIUM_RHS, equilibrium_tables
from ..errors import InvalidParameterError
from ..problem import Problem
from ..validation import check_index

__all__ = [
    "Formulation",
    "assemble",
    "edge_matrix",
    "edge_weights",
    "VAR_NAMES",
    "N_EQ",
    "N_CONE",
]

#: Order of the four variables of a bead.
VAR_NAMES = ("q1", "q2", "s1", "s2")
#: Equality rows per bead (eq. 4).
N_EQ = 3
#: Cone (contact law) rows per bead.
N_CONE = 4

_INF = np.inf


class Formulation:
    """Sparse matrices of the network polytope of one :class:`~granlp.Problem`.

    Attributes
    ----------
    problem : Problem
    n_beads, n_vars : int
        ``N`` beads, ``4 N`` variables.
    bead_index : numpy.ndarray of int, shape (depth, width)
        Bead number ``k`` of each site, -1 where no bead exists.
    bead_z, bead_i : numpy.ndarray of int, shape (N,)
        Layer and column of each bead.
    A : scipy.sparse.csr_matrix, shape (3N + 4N, 4N)
        Equality rows first (``3 k + r``), then cone rows (``3 N + 4 k + m``).
    row_lo, row_hi : numpy.ndarray
        Row bounds (physical units): equalities ``lo = hi = rhs``, cone ``[0, inf)``.
    col_lo, col_hi : numpy.ndarray
        Column bounds: ``q >= 0``, ``s`` free.
    col_scale, row_scale : numpy.ndarray
        The scaling ``x = col_scale * y``, scaled rows ``row_scale * (A x)``.
    layer_mean : numpy.ndarray, shape (depth,)
        ``<C(z)>`` used for the scaling (1 where a layer carries nothing).
    slopes : numpy.ndarray, shape (N, 4)
        Cone slopes ``(a1, b1, a2, b2)`` of each bead's lower contacts.
    own, inc : numpy.ndarray, shape (N, 3, 4)
        Each bead's equilibrium table (:func:`~granlp.equations.equilibrium_tables`).
    implied_bound : numpy.ndarray, shape (4N,)
        ``|x_j| <= implied_bound[j]`` holds for every point satisfying the equalities
        and the cone (``0 <= q <= layer_load(z)``, ``|s| <= max slope * layer_load``):
        used to verify certificates rigorously.
    """

    def __init__(self, problem):
        if not isinstance(problem, Problem):
            raise TypeError("problem must be a granlp.Problem")
        self.problem = problem
        g = problem.geometry
        mask = g.mask
        D, W = mask.shape
        idx = np.full((D, W), -1, dtype=np.int64)
        zz, ii = np.nonzero(mask)
        N = zz.size
        idx[zz, ii] = np.arange(N)
        self.bead_index = idx
        self.bead_z, self.bead_i = zz, ii
        self.n_beads = N
        self.n_vars = 4 * N
        self.n_eq = N_EQ * N
        self.n_cone = N_CONE * N
        own, inc, rows, cols, vals, rhs = self._equilibrium_triplets(g, idx)
        self.own, self.inc = own, inc
        S = np.ascontiguousarray(problem.bead_slopes[zz, ii])
        self.slopes = S
        crow, ccol, cval = _cone_triplets(S, self.n_eq)
        n_rows = self.n_eq + self.n_cone
        A = sp.coo_matrix(
            (np.concatenate(vals + cval), (np.concatenate(rows + crow), np.concatenate(cols + ccol))),
            shape=(n_rows, self.n_vars),
        ).tocsr()
        A.sum_duplicates()
        A.eliminate_zeros()
        self.A = A
        self.row_lo = np.concatenate([rhs, np.zeros(self.n_cone)])
        self.row_hi = np.concatenate([rhs, np.full(self.n_cone, _INF)])
        isq = np.tile([True, True, False, False], N)
        self.col_lo = np.where(isq, 0.0, -_INF)
        self.col_hi = np.full(self.n_vars, _INF)
        self.is_q = isq
        self._scaling(g)

    def _equilibrium_triplets(self, g, idx):
        """Tables and ``(rows, cols, vals)`` pieces of the eq. (4) rows, and their right-hand side."""
        zz, ii, N = self.bead_z, self.bead_i, self.n_beads
        w = g.weight
        k = np.arange(N)
        ul = g.upper_left[zz, ii]
        ur = g.upper_right[zz, ii]
        k_ul = np.where((zz > 0) & (ul >= 0), idx[np.maximum(zz - 1, 0), np.maximum(ul, 0)], -1)
        k_ur = np.where((zz > 0) & (ur >= 0), idx[np.maximum(zz - 1, 0), np.maximum(ur, 0)], -1)
        lid_half = np.where(zz == 0, 0.5 * g.lid[ii], 0.0)
        tu1, tu2, th1, th2 = g.contact_angles()
        own, inc = equilibrium_tables(tu1[zz, ii], tu2[zz, ii], th1[zz, ii], th2[zz, ii])
        rows, cols, vals = [], [], []
        rhs = np.zeros(self.n_eq)
        # incoming variable j of the table: (Q1, Q2, S1, S2) = (q1 of UL, q2 of UR, s1 of UL, s2 of UR)
        src = ((k_ul, 0), (k_ur, 1), (k_ul, 2), (k_ur, 3))
        for r in range(N_EQ):
            row = N_EQ * k + r
            for j in range(4):
                c = own[:, r, j]
                nz = c != 0.0
                rows.append(row[nz])
                cols.append(4 * k[nz] + j)
                vals.append(c[nz])
            for j, (kk, v) in enumerate(src):
                c = inc[:, r, j]
                ok = (kk >= 0) & (c != 0.0)
                rows.append(row[ok])
                cols.append(4 * kk[ok] + v)
                vals.append(c[ok])
            # lid: Q1 = Q2 = C0/2 at the top layer, moved to the right-hand side
            rhs[row] = EQUILIBRIUM_RHS[r] * w - (inc[:, r, 0] + inc[:, r, 1]) * lid_half
        return own, inc, rows, cols, vals, rhs

    def _scaling(self, g):
        """Layer means, the row and column scaling, and the implied bounds (class docstring)."""
        zz, N = self.bead_z, self.n_beads
        load = g.layer_load()
        per_layer = g.mask.sum(axis=1)
        mean = np.where((per_layer > 0) & (load > 0), load / np.maximum(per_layer, 1), 1.0)
        self.layer_mean = mean
        self.layer_load = load
        self.col_scale = np.repeat(mean[zz], 4)
        row_z = np.concatenate([np.repeat(zz, N_EQ), np.repeat(zz, N_CONE)])
        self.row_scale = 1.0 / mean[row_z]
        self.row_z = row_z
        smax = float(max(np.abs(self.slopes).max(initial=0.0), 1.0))
        lz = np.maximum(load[zz], 0.0)
        self.implied_bound = np.repeat(lz, 4) * np.tile([1.0, 1.0, smax, smax], N)

    # -- indexing ----------------------------------------------------------
    def col(self, z, i, var):
        """Column of variable ``var`` (``"q1"``, ``"q2"``, ``"s1"``, ``"s2"`` or 0..3) of bead ``(z, i)``.

        Parameters
        ----------
        z, i : int
            The bead (layer, column).
        var : str or int
            The variable.

        Returns
        -------
        int
            Column index in ``x``.
        """
        k = self.bead_index[z, i]
        if k < 0:
            raise IndexError(f"no bead at (z={z}, i={i})")
        j = VAR_NAMES.index(var) if isinstance(var, str) else int(var)
        return 4 * int(k) + j

    def quantity_row(self, z, i, quantity):
        """Coefficient vector (dense, physical units) of a bead quantity.

        Parameters
        ----------
        z, i : int
            The bead (layer, column).
        quantity : {"p", "charge", "q1", "q2", "s1", "s2"}
            ``p = s1 - s2`` (the bead's free parameter), ``charge = C = q1 + q2``.

        Returns
        -------
        numpy.ndarray, shape (4N,)

        Raises
        ------
        InvalidParameterError
            ``(z, i)`` outside the grid (negative indices are refused, not wrapped),
            or no bead there (a heap's empty sites).
        """
        depth, width = self.bead_index.shape
        z = check_index("z", z, depth, "layer")
        i = check_index("i", i, width, "column")
        if self.bead_index[z, i] < 0:
            cols = np.flatnonzero(self.bead_index[z] >= 0)
            raise InvalidParameterError(f"no bead at layer {z}, column {i}; layer {z} holds columns "
                                        f"{cols.min()}..{cols.max()}")
        c = np.zeros(self.n_vars)
        if quantity == "p":
            c[self.col(z, i, 2)] = 1.0
            c[self.col(z, i, 3)] = -1.0
        elif quantity == "charge":
            c[self.col(z, i, 0)] = 1.0
            c[self.col(z, i, 1)] = 1.0
        elif quantity in VAR_NAMES:
            c[self.col(z, i, quantity)] = 1.0
        else:
            raise ValueError(f"unknown quantity {quantity!r}; use p, charge, q1, q2, s1 or s2")
        return c

    def to_vector(self, q1, q2, s1, s2):
        """Network arrays ``(depth, width)`` -> the variable vector ``x`` (physical).

        Parameters
        ----------
        q1, q2, s1, s2 : numpy.ndarray, shape (depth, width)
            A network's forces.

        Returns
        -------
        numpy.ndarray, shape (4N,)
        """
        x = np.empty(self.n_vars)
        for j, a in enumerate((q1, q2, s1, s2)):
            x[j::4] = np.asarray(a, dtype=float)[self.bead_z, self.bead_i]
        return x

    def to_arrays(self, x):
        """Variable vector ``x`` -> ``(q1, q2, s1, s2)`` arrays ``(depth, width)`` (0 off-mask).

        Parameters
        ----------
        x : numpy.ndarray, shape (4N,)
            Variable vector (physical units).

        Returns
        -------
        q1, q2, s1, s2 : numpy.ndarray, shape (depth, width)
        """
        out = []
        for j in range(4):
            a = np.zeros(self.problem.shape)
            a[self.bead_z, self.bead_i] = x[j::4]
            out.append(a)
        return tuple(out)

    def residuals(self, x):
        """Violations of the program by ``x`` (physical units).

        Returns
        -------
        eq, cone, bound : numpy.ndarray
            ``|A_eq x - rhs|`` per equality row, ``max(-(cone row), 0)`` per cone row,
            ``max(col_lo - x, 0)`` per column.

        Parameters
        ----------
        x : numpy.ndarray, shape (4N,)
            Variable vector (physical units).
        """
        ax = self.A @ x
        eq = np.abs(ax[: self.n_eq] - self.row_lo[: self.n_eq])
        cone = np.maximum(-ax[self.n_eq:], 0.0)
        bound = np.maximum(self.col_lo - x, 0.0)
        return eq, cone, bound


def _cone_triplets(S, n_eq):
    """``(rows, cols, vals)`` pieces of the 4 cone rows of every bead (``>= 0``), slopes ``S`` (N, 4)."""
    N = S.shape[0]
    k = np.arange(N)
    a1, b1, a2, b2 = S[:, 0], S[:, 1], S[:, 2], S[:, 3]
    base = n_eq + N_CONE * k
    one = np.ones(N)
    # m: (row offset, ((var, coefficient), ...)), each row >= 0
    cone = (
        (0, ((2, one), (0, -a1))),
        (1, ((0, b1), (2, -one))),
        (2, ((3, one), (1, -a2))),
        (3, ((1, b2), (3, -one))),
    )
    rows, cols, vals = [], [], []
    for m, terms in cone:
        for j, c in terms:
            rows.append(base + m)
            cols.append(4 * k + j)
            vals.append(c)
    return rows, cols, vals


def assemble(problem):
    """Build the :class:`Formulation` of ``problem`` (one call, sparse).

    Parameters
    ----------
    problem : Problem
        The piling and contact law.

    Returns
    -------
    Formulation
    """
    return Formulation(problem)


# ---------------------------------------------------------------------------
# Edge form: each contact cone generated by its two Coulomb edges
# ---------------------------------------------------------------------------


def edge_matrix(slopes):
    """Per-bead map ``x = T u`` from the four cone-edge weights ``u >= 0`` to ``(q1, q2, s1, s2)``.

    ``(q1, s1) = u0 (1, a1) + u1 (1, b1)`` and ``(q2, s2) = u2 (1, a2) + u3 (1, b2)``:
    the two Coulomb edges of each contact cone (:func:`~granlp.equations.cone_slopes`).
    ``slopes`` of shape (4,) gives one (4, 4) matrix, of shape (N, 4) one per bead
    (N, 4, 4).

    Parameters
    ----------
    slopes : array_like, shape (4,) or (N, 4)
        Cone slopes ``(a1, b1, a2, b2)``.

    Returns
    -------
    numpy.ndarray, shape (4, 4) or (N, 4, 4)
    """
    s = np.asarray(slopes, dtype=float)
    T = np.zeros(s.shape[:-1] + (4, 4))
    T[..., 0, 0] = T[..., 0, 1] = T[..., 1, 2] = T[..., 1, 3] = 1.0
    T[..., 2, 0] = s[..., 0]
    T[..., 2, 1] = s[..., 1]
    T[..., 3, 2] = s[..., 2]
    T[..., 3, 3] = s[..., 3]
    return T


def edge_weights(slopes, x):
    """Inverse of :func:`edge_matrix` bead by bead: ``u`` from ``x`` (shape (..., 4)).

    ``u0 = (b1 q1 - s1)/(b1 - a1)``, ``u1 = (s1 - a1 q1)/(b1 - a1)`` (the cone rows
    divided by the cone's opening), likewise for contact 2.  At ``mu = 0`` (a ray)
    ``u0 = q``, ``u1 = 0``.  ``slopes``: shape (4,) (one cone for all) or
    broadcastable to ``x`` (per-bead cones).
    """
    s = np.asarray(slopes, dtype=float)
    a1, b1, a2, b2 = s[..., 0], s[..., 1], s[..., 2], s[..., 3]
    x = np.asarray(x, dtype=float)
    q1, q2, s1, s2 = x[..., 0], x[..., 1], x[..., 2], x[..., 3]
    u = np.empty_like(x)
    with np.errstate(divide="ignore", invalid="ignore"):
        for (q, sv, a, b, j) in ((q1, s1, a1, b1, 0), (q2, s2, a2, b2, 2)):
            open_ = b > a
            u[..., j] = np.where(open_, (b * q - sv) / np.where(open_, b - a, 1.0), q)
            u[..., j + 1] = np.where(open_, (sv - a * q) / np.where(open_, b - a, 1.0), 0.0)
    return u



#: Kept for code that imported the private name.
_edge_matrix = edge_matrix

_MOVED = {"LinearProgram": "program", "InfeasibleProblemError": "program", "BACKENDS": "program"}


def __getattr__(name):
    # the program moved to granlp.lp.program; old imports from this module keep working
    if name in _MOVED:
        from importlib import import_module

        return getattr(import_module(f"{__package__}.{_MOVED[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
