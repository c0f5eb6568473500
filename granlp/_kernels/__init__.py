"""granlp's compiled-kernel layer: the lattice record, the incoming-force lookup, a bead's physics.

Every numba kernel of granlp (the sequential builder, hit-and-run, the LP's rebuild,
the q-model, the exact sampler's windows) walks the same lattice and applies the same
equations.  They are written here once, as small ``numba.njit`` helpers that cost
nothing inside a kernel: their array reads are branch-free (every read happens, the
results are selected afterwards) or they take scalars, so numba drops the reference
counting of their array arguments and LLVM inlines them (a helper with ``if``
around its array reads can cost 10-30 times the hand-written code).  The equations
stay in :mod:`granlp.equations`; the helpers call them.

The lattice record
------------------
:func:`lattice` ``(problem)`` returns a :class:`Lattice` (a ``NamedTuple``), created
once per problem and cached: ``mask, ul, ur, lr, ll, cyclic, lid, w, coef,
slopes`` (neighbour columns, -1 where a neighbour does not exist; ``coef`` and
``slopes`` the beads' physics: ``Problem.interval_coefficients``, shape
(depth, width, :data:`N_COEF`), and ``Problem.bead_slopes``, shape (depth, width,
4)).  ``lattice(problem, compact=True)`` on a regular lattice puts the 60 degree
slopes, shape (4,), in both instead (the paper's eq. 5 with its constants compiled
in: faster, the same results bit for bit); ``lattice(geometry)`` gives a record
without physics.  Pass the record to a kernel as one argument and unpack it at the top::

    from granlp import _kernels as K

    @numba.njit(cache=True)
    def clamp_bead(lat, p, f, z, i):
        # one bead (z, i) of a layer recursion; f = (q1, q2, s1, s2) in place
        mask, ul, ur, lr, ll, cyclic, lid, w, coef, slopes = lat
        q1, q2, s1, s2 = f
        Q1, Q2, S1, S2 = K.incoming(ul, ur, lid, q1, q2, s1, s2, z, i)
        v1, v2 = K.bead_base(coef, z, i, Q1, Q2, S1, S2, w)
        lo, hi = K.bead_interval(coef, slopes, z, i, v1, v2, S1 + S2)
        x = min(max(p[z, i], lo), hi)
        q1[z, i], q2[z, i] = K.bead_shift(coef, z, i, v1, v2, x)
        s1[z, i], s2[z, i] = vertex_split(S1 + S2, x)   # granlp.equations

    clamp_bead(K.lattice(problem), p, (q1, q2, s1, s2), z, i)

(the lattice's kernels loop this over ``z`` then ``i``, skipping ``not mask[z, i]``).

Helpers
-------
:func:`incoming` ``(ul, ur, lid, q1, q2, s1, s2, z, i) -> (Q1, Q2, S1, S2)``
    What bead ``(z, i)`` receives: ``q1, s1`` of its upper-left neighbour and
    ``q2, s2`` of its upper-right one (0 where it has none), the lid
    (``Q1 = Q2 = lid[i] / 2``, ``S = 0``) in the top row.
:func:`received` ``(ul, ur, q1, q2, s1, s2, z, i) -> (Q1, Q2, S1, S2)``
    The same without the lid (a linear response; any four arrays indexed like the
    lattice, e.g. a window's own).
:func:`bead_base` ``(coef, z, i, Q1, Q2, S1, S2, w) -> (v1, v2)``
    ``q1, q2`` at ``p = 0`` (eq. 5); :func:`bead_shift` ``(coef, z, i, v1, v2, x)``
    gives them at ``p = x``.
:func:`bead_interval` ``(coef, slopes, z, i, v1, v2, Sigma) -> (lo, hi)``
    The contact law as an interval of ``p`` (empty when ``lo > hi``);
    :func:`bead_interval_k` the same computed without the precomputed bounds.
:func:`bead_slopes` ``(slopes, z, i) -> (a1, b1, a2, b2)``
    The cones of the bead's two lower contacts.

The ``bead_*`` accessors are compiled for the form of ``coef`` (per-contact table
or compact slopes) chosen by its type, so one kernel serves the regular and the
disordered lattice; from plain Python (a kernel's ``.py_func``) they run the same
implementations.  Columns of the per-contact ``coef``: :data:`TAU` ... :data:`E_W`
(eq. 5), then from :data:`BOUNDS` the 8 precomputed interval bounds; kernels that
read a row directly (``coef[z, i, BOUNDS + k]``) should prefer the accessors.

Two arrays per bead, not one wider table: the builder streams ``coef`` and reads
``slopes`` rarely, and a wider row cost it 3-5 % in the same-run benchmark.
"""

from .bead import bead_base, bead_interval, bead_interval_k, bead_shift, bead_slopes
from .lattice import (
    BOUNDS,
    E_Q1,
    E_Q2,
    E_S,
    E_W,
    KAPPA,
    N_COEF,
    TAU,
    Lattice,
    incoming,
    lattice,
    make_lattice,
    received,
)

__all__ = [
    "Lattice", "lattice", "make_lattice", "incoming", "received",
    "bead_base", "bead_shift", "bead_slopes", "bead_interval", "bead_interval_k",
    "N_COEF", "TAU", "KAPPA", "E_S", "E_Q1", "E_Q2", "E_W", "BOUNDS",
]
