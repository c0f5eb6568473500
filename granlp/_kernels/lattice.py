"""The lattice record and the incoming-force lookup (see :mod:`granlp._kernels`)."""

import weakref
from typing import NamedTuple

import numba
import numpy as np

from ..equations import N_ICOEF

__all__ = [
    "Lattice", "lattice", "make_lattice", "incoming", "received",
    "N_COEF", "TAU", "KAPPA", "E_S", "E_Q1", "E_Q2", "E_W", "BOUNDS",
]

#: Columns of the record's per-contact ``coef`` (``Problem.interval_coefficients``):
#: eq. (5) with per-contact angles (:func:`granlp.equations.vertex_coefficients`) ...
TAU, KAPPA, E_S, E_Q1, E_Q2, E_W = range(6)
#: ... then, from column ``BOUNDS``, the eight precomputed bounds of the ``p``
#: interval ``A1, B1, A4, B4, A2, B2, A3, B3`` (:func:`granlp.equations.interval_coefficients`;
#: NaN in column ``BOUNDS`` where they do not apply).
BOUNDS = 6
#: Number of columns of the per-contact ``coef``.
N_COEF = N_ICOEF


class Lattice(NamedTuple):
    """What every compiled kernel needs to know about a piling, in one record.

    A ``typing.NamedTuple`` of arrays and scalars (numba passes it as one argument;
    a kernel unpacks it at its top, ``mask, ul, ur, lr, ll, cyclic, lid, w, coef,
    slopes = lat``, or reads a field, ``lat.ul``).  All arrays are C-contiguous and read-only.

    Attributes
    ----------
    mask : numpy.ndarray of bool, shape (depth, width)
        True where a bead exists.
    ul, ur : numpy.ndarray of int64, shape (depth, width)
        Column of the upper-left and upper-right neighbour in row ``z - 1``, -1 where
        it does not exist (always in the top row and off the mask).
    lr, ll : numpy.ndarray of int64, shape (depth, width)
        Column of the lower-right and lower-left neighbour in row ``z + 1``, -1 where
        it does not exist (always in the bottom row).
    cyclic : bool
        Whether column indices wrap (the slab).
    lid : numpy.ndarray of float, shape (width,)
        Lid charge ``C0`` on each top bead (units of the bead weight).
    w : float
        Bead weight.
    coef : numpy.ndarray of float
        The beads' physics, read through the accessors of :mod:`granlp._kernels.bead`:
        per-contact (any lattice), ``Problem.interval_coefficients``, shape
        (depth, width, :data:`N_COEF`): eq. (5)'s coefficients and the ``p``
        interval's precomputed bounds; compact (regular lattice only), the 60
        degree cone slopes ``(a1, b1, a2, b2)``, shape (4,): the accessors then
        compile the paper's eq. (5) with its constants; empty, shape (0,), in a
        record without physics (:func:`make_lattice` of a bare geometry).
    slopes : numpy.ndarray of float
        Cone slopes ``(a1, b1, a2, b2)`` of each bead's two lower contacts,
        ``Problem.bead_slopes``, shape (depth, width, 4); the 60 degree slopes,
        shape (4,), in the compact form; shape (0,) without physics.
    """

    mask: np.ndarray
    ul: np.ndarray
    ur: np.ndarray
    lr: np.ndarray
    ll: np.ndarray
    cyclic: bool
    lid: np.ndarray
    w: float
    coef: np.ndarray
    slopes: np.ndarray


def _ro(a, dtype):
    a = np.ascontiguousarray(a, dtype=dtype)
    if a.flags.writeable:
        a = a.copy()
        a.setflags(write=False)
    return a


def make_lattice(geometry, coef=None, slopes=None):
    """A new lattice record of a geometry (uncached; :func:`lattice` caches).

    Parameters
    ----------
    geometry : Geometry
    coef, slopes : numpy.ndarray, optional
        The record's bead physics (:class:`Lattice`); default empty, shape (0,):
        a record for kernels that need none (the q-model).

    Returns
    -------
    Lattice
    """
    lr, ll = geometry.lower_columns()
    empty = np.zeros(0)
    return Lattice(_ro(geometry.mask, np.bool_), _ro(geometry.upper_left, np.int64),
                   _ro(geometry.upper_right, np.int64), _ro(lr, np.int64), _ro(ll, np.int64),
                   bool(geometry.cyclic), _ro(geometry.lid, float), float(geometry.weight),
                   _ro(empty if coef is None else coef, float), _ro(empty if slopes is None else slopes, float))


_CACHE = weakref.WeakKeyDictionary()


def lattice(source, compact=False):
    """The lattice record of a problem (or of a bare geometry), created once and cached.

    Parameters
    ----------
    source : Problem or Geometry
        A geometry gives a record without bead physics (``coef`` empty).
    compact : bool
        With a problem on a regular lattice: the compact form (``coef`` and
        ``slopes`` the 60 degree slopes, shape (4,)) instead of the per-contact one.

    Returns
    -------
    Lattice
        The same object on every call with the same arguments.

    Raises
    ------
    ValueError
        If ``compact`` is asked for a lattice with per-contact angles.
    """
    per = _CACHE.setdefault(source, {})
    rec = per.get(bool(compact))
    if rec is None:
        geometry = getattr(source, "geometry", source)
        if source is geometry:
            coef = slopes = None
        elif compact:
            if not source.regular:
                raise ValueError("compact coefficients need a regular lattice")
            coef = slopes = source.slopes
        else:
            coef, slopes = source.interval_coefficients, source.bead_slopes
        rec = per[bool(compact)] = make_lattice(geometry, coef, slopes)
    return rec


# -- the incoming-force lookup ---------------------------------------------------------
# Branch-free in its array reads (every read happens, the results are selected after):
# numba can then drop the reference counting of the array arguments, and the helper
# costs what the hand-written lookup costs.


@numba.njit(cache=True)
def received(ul, ur, q1, q2, s1, s2, z, i):
    """What bead ``(z, i)`` receives from the beads above, without the lid.

    Parameters
    ----------
    ul, ur : int64 arrays (depth, width)
        The record's upper neighbours (-1: none; always -1 in the top row).
    q1, q2, s1, s2 : float arrays (depth, width)
        Forces (or force responses) of the beads, read in row ``z - 1``.
    z, i : int
        The bead.

    Returns
    -------
    Q1, Q2, S1, S2 : float
        ``Q1, S1`` = ``q1, s1`` of the upper-left neighbour, ``Q2, S2`` = ``q2, s2``
        of the upper-right one, 0 where a neighbour does not exist (so 0 in the top
        row).  Units of the arrays'.
    """
    a = ul[z, i]
    b = ur[z, i]
    zu = max(z - 1, 0)
    ac = max(a, 0)
    bc = max(b, 0)
    x1 = q1[zu, ac]
    y1 = s1[zu, ac]
    x2 = q2[zu, bc]
    y2 = s2[zu, bc]
    has_a = a >= 0
    has_b = b >= 0
    return (x1 if has_a else 0.0), (x2 if has_b else 0.0), (y1 if has_a else 0.0), (y2 if has_b else 0.0)


@numba.njit(cache=True)
def incoming(ul, ur, lid, q1, q2, s1, s2, z, i):
    """What bead ``(z, i)`` receives: the beads above, or the lid in the top row.

    As :func:`received`, except that the top row (``z = 0``) receives the lid's
    vertical load through its centre, ``Q1 = Q2 = lid[i] / 2``, ``S1 = S2 = 0``
    (docs/file-format.md).

    Returns
    -------
    Q1, Q2, S1, S2 : float
        Units of the bead weight.
    """
    Q1, Q2, S1, S2 = received(ul, ur, q1, q2, s1, s2, z, i)
    c = 0.5 * lid[i]
    top = z == 0
    return (c if top else Q1), (c if top else Q2), S1, S2
