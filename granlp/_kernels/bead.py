"""A bead's physics for compiled kernels: eq. (5) and the ``p`` interval (see :mod:`granlp._kernels`).

Each accessor takes the record's ``coef`` first.  Its form is chosen when numba
compiles the calling kernel (``numba.extending.overload`` on the array's ``ndim``):

- ``coef.ndim == 3``: per-contact angles, ``coef`` the (depth, width, 14) table of
  ``Problem.interval_coefficients`` and ``slopes`` the (depth, width, 4)
  ``Problem.bead_slopes`` (any lattice, regular or disordered);
- ``coef.ndim == 1``: the regular lattice's compact form, ``coef`` and ``slopes``
  both the 60 degree slopes ``(a1, b1, a2, b2)`` (the paper's eq. 5 with its
  constants compiled in, ``kappa = 0``).

Plain Python calls (a kernel's ``.py_func``) run the same implementations.  The
equations themselves are those of :mod:`granlp.equations`; nothing is rewritten here.
"""

from numba.extending import overload

from ..equations import p_interval, p_interval_k, p_interval_lin, vertex_base, vertex_charges

__all__ = ["bead_base", "bead_shift", "bead_slopes", "bead_interval", "bead_interval_k"]


# -- implementations: one for each form ----------------------------------------------

def _base_regular(coef, z, i, Q1, Q2, S1, S2, w):
    return vertex_charges(Q1, Q2, S1 + S2, w)


def _base_contact(coef, z, i, Q1, Q2, S1, S2, w):
    return vertex_base(Q1, Q2, S1, S2, w, coef[z, i, 0], coef[z, i, 2], coef[z, i, 3], coef[z, i, 4],
                       coef[z, i, 5])


def _shift_regular(coef, z, i, v1, v2, x):
    return v1, v2


def _shift_contact(coef, z, i, v1, v2, x):
    k = coef[z, i, 1]
    return v1 + k * x, v2 - k * x


def _slopes_regular(slopes, z, i):
    return slopes[0], slopes[1], slopes[2], slopes[3]


def _slopes_contact(slopes, z, i):
    return slopes[z, i, 0], slopes[z, i, 1], slopes[z, i, 2], slopes[z, i, 3]


def _interval_regular(coef, slopes, z, i, v1, v2, Sigma):
    return p_interval(v1, v2, Sigma, slopes[0], slopes[1], slopes[2], slopes[3])


def _interval_contact(coef, slopes, z, i, v1, v2, Sigma):
    # every read first, then the choice (no array read inside a branch)
    kap, A1, B1, A4, B4 = coef[z, i, 1], coef[z, i, 6], coef[z, i, 7], coef[z, i, 8], coef[z, i, 9]
    A2, B2, A3, B3 = coef[z, i, 10], coef[z, i, 11], coef[z, i, 12], coef[z, i, 13]
    a1, b1, a2, b2 = slopes[z, i, 0], slopes[z, i, 1], slopes[z, i, 2], slopes[z, i, 3]
    if A1 == A1:  # not NaN: every alpha > 0 (equations.interval_coefficients)
        return p_interval_lin(v1, v2, kap, Sigma, A1, B1, A4, B4, A2, B2, A3, B3)
    return p_interval_k(v1, v2, kap, Sigma, a1, b1, a2, b2)


def _interval_k_contact(coef, slopes, z, i, v1, v2, Sigma):
    return p_interval_k(v1, v2, coef[z, i, 1], Sigma, slopes[z, i, 0], slopes[z, i, 1], slopes[z, i, 2],
                        slopes[z, i, 3])


def _pick(coef, regular, contact):
    return regular if coef.ndim == 1 else contact


# -- the accessors -----------------------------------------------------------------------

def bead_base(coef, z, i, Q1, Q2, S1, S2, w):
    """``(v1, v2)``: ``q1, q2`` of bead ``(z, i)`` at ``p = 0`` given what it receives (eq. 5).

    Parameters
    ----------
    coef : float array, (depth, width, 14) or (4,)
        The record's bead physics (:class:`~granlp._kernels.lattice.Lattice`).
    z, i : int
    Q1, Q2, S1, S2 : float
        What the bead receives (:func:`~granlp._kernels.lattice.incoming`).
    w : float
        Bead weight (0 for a linear response).

    Returns
    -------
    v1, v2 : float
        :func:`granlp.equations.vertex_base` (per-contact) or
        :func:`granlp.equations.vertex_charges` (regular, compact form).
    """
    return _pick(coef, _base_regular, _base_contact)(coef, z, i, Q1, Q2, S1, S2, w)


def bead_shift(coef, z, i, v1, v2, x):
    """``(q1, q2) = (v1 + kappa x, v2 - kappa x)``: the bead's ``q`` at ``p = x``.

    ``(v1, v2)`` unchanged in the compact form (``kappa = 0``).
    """
    return _pick(coef, _shift_regular, _shift_contact)(coef, z, i, v1, v2, x)


def bead_slopes(slopes, z, i):
    """``(a1, b1, a2, b2)``: the cone slopes of the bead's two lower contacts.

    The law reads ``a1 q1 <= s1 <= b1 q1``, ``a2 q2 <= s2 <= b2 q2``
    (:func:`granlp.equations.contact_slopes`).  ``slopes`` is the record's: shape
    (depth, width, 4) per bead, or (4,) shared by every bead (compact form).
    """
    return _pick(slopes, _slopes_regular, _slopes_contact)(slopes, z, i)


def bead_interval(coef, slopes, z, i, v1, v2, Sigma):
    """``(lo, hi)``: the interval of the bead's ``p`` (the builder's form).

    :func:`granlp.equations.p_interval_lin` with the bead's precomputed bounds where
    they apply, :func:`granlp.equations.p_interval_k` elsewhere;
    :func:`granlp.equations.p_interval` in the compact form (the same bit for bit at
    ``kappa = 0``).  Empty when ``lo > hi``.

    Parameters
    ----------
    coef, slopes : float arrays
        The record's (:class:`~granlp._kernels.lattice.Lattice`), both 3-d or both
        1-d (compact form).
    z, i : int
    v1, v2 : float
        :func:`bead_base`.
    Sigma : float
        ``S1 + S2`` received.

    Returns
    -------
    lo, hi : float
    """
    return _pick(coef, _interval_regular, _interval_contact)(coef, slopes, z, i, v1, v2, Sigma)


def bead_interval_k(coef, slopes, z, i, v1, v2, Sigma):
    """``(lo, hi)`` from :func:`granlp.equations.p_interval_k` (no precomputed bounds).

    Equal to :func:`bead_interval` up to rounding (bit for bit at ``kappa = 0``); for
    the callers whose results were defined with it (the LP's rebuild).
    """
    return _pick(coef, _interval_regular, _interval_k_contact)(coef, slopes, z, i, v1, v2, Sigma)


# numba compiles a call of an accessor with the implementation of coef's form

@overload(bead_base, inline="always")
def _ov_base(coef, z, i, Q1, Q2, S1, S2, w):
    return _pick(coef, _base_regular, _base_contact)


@overload(bead_shift, inline="always")
def _ov_shift(coef, z, i, v1, v2, x):
    return _pick(coef, _shift_regular, _shift_contact)


@overload(bead_slopes, inline="always")
def _ov_slopes(slopes, z, i):
    return _pick(slopes, _slopes_regular, _slopes_contact)


@overload(bead_interval, inline="always")
def _ov_interval(coef, slopes, z, i, v1, v2, Sigma):
    return _pick(coef, _interval_regular, _interval_contact)


@overload(bead_interval_k, inline="always")
def _ov_interval_k(coef, slopes, z, i, v1, v2, Sigma):
    return _pick(coef, _interval_regular, _interval_k_contact)
