"""The frozen problem: a geometry together with a contact law.

Builders, the LP and every sampler consume a :class:`Problem` and nothing else
(kwant's builder/system split: the geometry constructors are the builder, this is
the finalised system).
"""

from dataclasses import dataclass

import numpy as np

from .contact import ContactLaw
from .equations import check_friction, cone_slopes, contact_slopes, interval_coefficients, vertex_coefficients
from .geometry import Geometry

__all__ = ["Problem"]


@dataclass(frozen=True, eq=False)
class Problem:
    """A piling geometry with its contact law.

    Parameters
    ----------
    geometry : Geometry
    law : ContactLaw

    Notes
    -----
    ``slopes`` caches :func:`granlp.equations.cone_slopes` of the law at 60 degrees
    (the regular lattice's cone, shape (4,)); ``bead_slopes`` (depth, width, 4) the
    per-contact cones :func:`granlp.equations.contact_slopes` of the geometry's
    angles and ``vertex_coefficients`` (depth, width, 6) the coefficients of eq. (5)
    (:func:`granlp.equations.vertex_coefficients`), ``interval_coefficients``
    (depth, width, 14) the same with the ``p`` interval's bounds precomputed
    (:func:`granlp.equations.interval_coefficients`).  On the regular lattice every
    row of ``bead_slopes`` equals ``slopes`` exactly.

    Raises
    ------
    InvalidParameterError
        If ``mu >= tan(theta)`` on some contact of the geometry.
    """

    geometry: Geometry
    law: ContactLaw

    def __post_init__(self):
        if not isinstance(self.geometry, Geometry):
            raise TypeError("geometry must be a granlp.Geometry")
        if not isinstance(self.law, ContactLaw):
            raise TypeError("law must be a granlp.ContactLaw")
        g = self.geometry
        if not g.regular:
            check_friction(self.law.mu, g.theta_min)
        s = cone_slopes(self.law)
        s.setflags(write=False)
        object.__setattr__(self, "slopes", s)
        bs = np.ascontiguousarray(contact_slopes(self.law, g.theta1, g.theta2))
        bs.setflags(write=False)
        object.__setattr__(self, "bead_slopes", bs)
        vc = np.ascontiguousarray(vertex_coefficients(*g.contact_angles()))
        vc.setflags(write=False)
        object.__setattr__(self, "vertex_coefficients", vc)
        ic = interval_coefficients(bs, vc)
        ic.setflags(write=False)
        object.__setattr__(self, "interval_coefficients", ic)

    @property
    def regular(self):
        """True on the regular lattice (every contact angle 60 degrees)."""
        return self.geometry.regular

    def require_regular(self, what):
        """Raise :class:`~granlp.InvalidParameterError` unless the lattice is regular.

        For the parts of granlp that still assume ``q1, q2`` independent of ``p``.

        Parameters
        ----------
        what : str
            What needs the regular lattice (named in the message).
        """
        if not self.regular:
            from .errors import InvalidParameterError

            raise InvalidParameterError(
                f"{what} is not yet supported for per-contact angles (geometric disorder): "
                "it assumes q1, q2 independent of p; use the sequential builder or lp-vertex")

    @classmethod
    def create(cls, geometry, mu, bias=0.0):
        """Shortcut: ``Problem(geometry, ContactLaw(mu, bias))``.

        Parameters
        ----------
        geometry : Geometry
            From :func:`granlp.slab` or :func:`granlp.heap`.
        mu : float
            Friction coefficient, ``0 <= mu < tan 60 = 1.732`` (dimensionless).
        bias : float, optional
            Friction bias ``b`` of eq. (12), ``-2 < b < 2`` (default 0).

        Returns
        -------
        Problem

        Raises
        ------
        InvalidParameterError
            ``mu`` or ``bias`` out of range, NaN, infinite or not a real number
            (``True`` is not a number here), or ``mu >= tan(theta)`` on a contact.

        Examples
        --------
        >>> import granlp as gl
        >>> p = gl.Problem.create(gl.slab(15, 100), 0.4)
        >>> p.shape
        (100, 15)
        """
        return cls(geometry, ContactLaw(mu, bias))

    @property
    def shape(self):
        """``(depth, width)`` of the index grid."""
        return self.geometry.mask.shape

    @property
    def n_beads(self):
        """Number of beads of the piling (int)."""
        return self.geometry.n_beads

    def __repr__(self):
        return f"Problem({self.geometry!r}, mu={self.law.mu}, bias={self.law.bias})"

    def describe(self):
        """A readable one-line description of the piling and contact law.

        Returns
        -------
        str
            For example ``"15 x 1000 slab, free surface, mu = 0.4, b = 0"``.
        """
        return f"{self.geometry.describe()}, mu = {self.law.mu:g}, b = {self.law.bias:g}"

    __str__ = describe

    def zeros(self, n=None):
        """Zero arrays of the network's shape, ``(depth, width)`` or ``(n, depth, width)``.

        Parameters
        ----------
        n : int, optional
            Number of networks (default: one, no leading axis).

        Returns
        -------
        numpy.ndarray
            Zeros of shape (depth, width) or (n, depth, width).
        """
        shape = self.shape if n is None else (n,) + self.shape
        return np.zeros(shape)
