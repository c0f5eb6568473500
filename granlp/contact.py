"""The Coulomb contact law with the friction bias of the paper's eq. (12).

A lower contact of a bead carries a normal force ``n`` (compression positive) and a
tangential force ``t`` (conventions of docs/file-format.md).  The law is

    n >= 0   and   mu_lo * n <= t <= mu_hi * n,

with ``(mu_lo, mu_hi) = (-mu, mu)`` without bias.  With the bias ``b`` of eq. (12),
``c_lo = 1 - (b + |b|)/2`` and ``c_hi = 1 + (b - |b|)/2``:

- contact 1 (lower-right): ``(mu_lo, mu_hi) = (-mu c_lo, mu c_hi)``;
- contact 2 (lower-left):  ``(mu_lo, mu_hi) = (-mu c_hi, mu c_lo)``.

In the per-bead variables ``(q, s)`` the same law is a cone (see
:func:`granlp.equations.cone_slopes`).  The law is defined for ``0 <= mu < tan 60``
(above, the tangential force has no bound, paper section 2) and ``-2 < b < 2``.
"""

from dataclasses import dataclass
import math

import numpy as np

from .errors import InvalidParameterError
from .validation import check_real

__all__ = ["ContactLaw", "MU_MAX"]

#: Upper limit (excluded) of the friction coefficient: tan(60 degrees).
MU_MAX = math.tan(math.radians(60.0))


def _finite_float(name, value):
    """``value`` as a finite float (``True``, None, strings and NaN refused)."""
    return check_real(name, value)


@dataclass(frozen=True)
class ContactLaw:
    """Coulomb friction with an optional bias (paper eqs. 6-8 and 12).

    Parameters
    ----------
    mu : float
        Static friction coefficient, ``0 <= mu < tan(60 deg) = 1.732...``.
    bias : float, optional
        Friction bias ``b`` of eq. (12), ``-2 < b < 2``; 0 uses the full cone.

    Raises
    ------
    InvalidParameterError
        If ``mu`` or ``bias`` is NaN, infinite or outside its range.
    """

    mu: float
    bias: float = 0.0

    def __post_init__(self):
        mu = _finite_float("mu", self.mu)
        b = _finite_float("bias", self.bias)
        if not 0.0 <= mu < MU_MAX:
            raise InvalidParameterError(
                f"mu = {mu} is outside the allowed range [0, tan 60 deg) = [0, {MU_MAX:.6f}); "
                "at mu >= tan(60 deg) the tangential force is unbounded (paper section 2)"
            )
        if not -2.0 < b < 2.0:
            raise InvalidParameterError(
                f"bias b = {b} is outside the allowed open interval (-2, 2) of eq. (12)"
            )
        object.__setattr__(self, "mu", mu)
        object.__setattr__(self, "bias", b)

    @property
    def c_lo(self):
        """``1 - (b + |b|)/2`` of eq. (12)."""
        return 1.0 - (self.bias + abs(self.bias)) / 2.0

    @property
    def c_hi(self):
        """``1 + (b - |b|)/2`` of eq. (12)."""
        return 1.0 + (self.bias - abs(self.bias)) / 2.0

    def limits(self):
        """Friction limits of the two lower contacts.

        Returns
        -------
        numpy.ndarray, shape (2, 2)
            ``[[mu_lo1, mu_hi1], [mu_lo2, mu_hi2]]``: the law is
            ``mu_lo n <= t <= mu_hi n`` on each contact.
        """
        mu, clo, chi = self.mu, self.c_lo, self.c_hi
        return np.array([[-mu * clo, mu * chi], [-mu * chi, mu * clo]])

    @property
    def frictionless(self):
        """True when ``mu == 0``: the network is unique."""
        return self.mu == 0.0
