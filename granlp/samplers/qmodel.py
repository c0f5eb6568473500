"""The scalar q-model of Liu et al. (1995) and Coppersmith et al. (1996) on granlp's lattice.

The baseline the paper compares with (section 4, eqs. 9-10).  Each bead receives
the vertical charges ``Q1`` (from its upper-left neighbour) and ``Q2`` (from its
upper-right neighbour), adds its weight, and passes the charge
``C = Q1 + Q2 + w`` down with the fractions ``q`` and ``1 - q``:

    q1 = q C     (lower-right contact),     q2 = (1 - q) C     (lower-left contact),

with ``q`` drawn independently at each bead.  The top layer receives the lid,
``Q1 = Q2 = C0/2``; a missing upper neighbour (heap edge) gives nothing.  There are
no horizontal forces: the networks carry ``s1 = s2 = 0`` and ``model = "scalar"``,
and the shared checker verifies them as scalar networks (vertical balance,
``q >= 0``, ``s = 0``; see :mod:`granlp.check`).  They are *not*
mechanically balanced vector networks (torque and horizontal balance do not hold).

Distributions of ``q``
----------------------
- ``q_max = 1`` (default): ``q`` uniform in ``[0, 1]``, Liu et al.'s model, whose
  mean-field solution ``P(f) = 4 f exp(-2 f)`` (eq. 9, ``N = 2`` contacts; mean 1,
  variance 1/2) is exact at large depth for this distribution (Coppersmith et al.);
- ``1/2 <= q_max < 1``: ``q`` uniform in ``[1 - q_max, q_max]``, the cut-off
  distribution of the paper's eq. (10) (ref. [23]);
- ``distribution``: any callable ``distribution(rng, size) -> array`` of values in
  ``[0, 1]`` (API only), e.g. the measured ``Pi(q~)`` of a vector sampler.
"""

import numbers

import numba
import numpy as np

from .. import _kernels as K
from ..errors import InvalidParameterError
from ..options import Option
from .base import IndependentSampler

__all__ = ["QModelSampler", "qmodel_network", "qmodel_kernel"]


@numba.njit(cache=True)
def qmodel_kernel(lat, fractions, q1, q2):
    """The q-model's layer recursion: ``C = Q1 + Q2 + w``, ``q1 = q C``, ``q2 = C - q1``.

    ``lat`` is a lattice record (:func:`granlp._kernels.lattice`; no bead physics
    needed), ``fractions`` (depth, width) the ``q`` of every bead; ``q1, q2``
    (depth, width, zero on entry) receive the vertical forces (units of the bead
    weight), left zero off the mask.
    """
    mask, ul, ur, lr, ll, cyclic, lid, w, coef, slopes = lat
    D, W = mask.shape
    for z in range(D):
        for i in range(W):
            if not mask[z, i]:
                continue
            Q1, Q2, _, _ = K.incoming(ul, ur, lid, q1, q2, q1, q2, z, i)
            C = Q1 + Q2 + w
            a = fractions[z, i] * C
            q1[z, i] = a
            q2[z, i] = C - a


def qmodel_network(geometry, fractions):
    """The q-model network for given redistribution fractions (deterministic).

    Parameters
    ----------
    geometry : Geometry
    fractions : numpy.ndarray, shape (depth, width)
        The fraction ``q`` in ``[0, 1]`` of each bead's charge sent to its
        lower-right contact (``1 - q`` to the lower-left); ignored off the mask.

    Returns
    -------
    q1, q2 : numpy.ndarray, shape (depth, width)
        Vertical forces on the lower-right and lower-left contacts, in units of the
        bead weight, zero where no bead exists.
    """
    D, W = geometry.mask.shape
    fr = np.asarray(fractions, dtype=float)
    if fr.shape != (D, W):
        raise ValueError(f"fractions must have shape {(D, W)}, got {fr.shape}")
    q1 = np.zeros((D, W))
    q2 = np.zeros((D, W))
    qmodel_kernel(K.lattice(geometry), np.ascontiguousarray(fr), q1, q2)
    return q1, q2


class QModelSampler(IndependentSampler):
    """Scalar q-model networks on the problem's lattice (see the module docstring).

    Parameters
    ----------
    problem : Problem
        Only its geometry (mask, lid, weight) is used; the contact law is recorded
        in the file but plays no role in the scalar model.
    q_max : float, optional
        ``q`` is uniform in ``[1 - q_max, q_max]``; ``1/2 <= q_max <= 1`` (default 1:
        uniform in ``[0, 1]``; ``1/2``: every bead splits its charge evenly).
    distribution : callable, optional
        ``distribution(rng, size) -> ndarray`` of fractions in ``[0, 1]``; overrides
        ``q_max``.  Must draw from the ``numpy.random.Generator`` it is given.
    """

    name = "qmodel"
    model = "scalar"

    def __init__(self, problem, q_max=1.0, distribution=None):
        super().__init__(problem)
        if isinstance(q_max, bool) or not isinstance(q_max, numbers.Real) or not 0.5 <= q_max <= 1.0:
            raise InvalidParameterError(f"q_max must be a number in [1/2, 1], got {q_max!r}")
        if distribution is not None and not callable(distribution):
            raise InvalidParameterError("distribution must be a callable (rng, size) -> array")
        self.q_max = float(q_max)
        self.distribution = distribution

    def options(self):
        """The sampler's options, as stored in a network file's ``info``.

        Returns
        -------
        dict
            Option name -> value (JSON-serialisable).
        """
        if self.distribution is not None:
            return {"distribution": getattr(self.distribution, "__name__", repr(self.distribution))}
        return {"distribution": "uniform", "q_min": 1.0 - self.q_max, "q_max": self.q_max}

    OPTIONS = (
        Option("q_max", float, 1.0, "fractions q uniform in [1 - q_max, q_max] (1: uniform in [0, 1])",
               low=0.5, high=1.0),
    )

    def fractions(self, rng):
        """Draw the fractions ``q`` of every grid site, shape ``(depth, width)``.

        %(rng_parameters)s

        Returns
        -------
        numpy.ndarray, shape (depth, width)
            Fractions in [0, 1].
        """
        shape = self.problem.shape
        if self.distribution is not None:
            fr = np.asarray(self.distribution(rng, shape), dtype=float)
            if fr.shape != shape:
                raise InvalidParameterError(f"distribution returned shape {fr.shape}, expected {shape}")
            if not np.all((fr >= 0.0) & (fr <= 1.0)):
                raise InvalidParameterError("distribution returned fractions outside [0, 1]")
            return fr
        lo = 1.0 - self.q_max
        return lo + (self.q_max - lo) * rng.random(shape)

    def _draw(self, rng):
        q1, q2 = qmodel_network(self.problem.geometry, self.fractions(rng))
        z = np.zeros_like(q1)
        return (q1, q2, z, z.copy()), {"draws": self.problem.n_beads}
