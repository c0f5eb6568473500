"""Geometries of the piling: the cyclic slab and the 30 degree heap (docs/file-format.md indices).

Layer ``z = 0`` is the top and ``z`` grows downward; bead ``(z, i)`` sits at
``x = i + z/2`` (a sheared index).  Its upper-left neighbour is ``(z-1, i)``, its
upper-right ``(z-1, i+1)``, its lower-right ``(z+1, i)`` and lower-left
``(z+1, i-1)``.  In a slab ``i`` is taken modulo the width; other geometries use the
same indices with a boolean ``mask`` of the beads that exist.

A :class:`Geometry` is frozen: builders, the LP and samplers all consume the same
object (together with a contact law, see :class:`granlp.Problem`).

Contact angles.  Each bead ``(z, i)`` carries the angles (radians, to the
horizontal) of its two lower contacts, ``theta1[z, i]`` (lower-right) and
``theta2[z, i]`` (lower-left); its upper-left contact is the upper-left
neighbour's contact 1 and has angle ``theta1[z-1, ul]``, its upper-right contact
``theta2[z-1, ur]``: a contact is shared by the two beads it joins by
construction.  The regular lattice has ``pi/3`` everywhere (the default);
``slab(..., disorder=d)`` and ``heap(..., disorder=d)`` draw every angle uniformly
in ``[60 - d, 60 + d]`` degrees once per piling (``docs/disorder.md``).  Only the
angles enter the physics: positions (:meth:`Geometry.x`, :meth:`Geometry.height`)
stay those of the regular lattice.
"""

from dataclasses import dataclass, field
import math

import numpy as np

from .errors import InvalidParameterError
from . import validation as V

#: The regular lattice's contact angle, radians.
THETA0 = math.pi / 3.0
#: Largest disorder amplitude accepted, degrees (angles stay in (30, 90) degrees).
MAX_DISORDER = 29.0
#: Largest lid charge, overload and bead weight accepted, in units of the bead
#: weight: far above any physical set-up, far below where sums of charges overflow.
MAX_CHARGE = 1e12

__all__ = ["Geometry", "slab", "heap", "heap_depth", "disorder_angles", "THETA0", "MAX_DISORDER", "MAX_CHARGE"]


def _positive_int(name, value, minimum=1):
    return V.check_int(name, value, minimum)


def _seed(name, value):
    """A seed of the contact angles: None or a non-negative integer."""
    return V.check_int(name, value, 0, allow_none=True)


def _frozen(a):
    a = np.array(a)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class Geometry:
    """A frozen piling geometry.

    Attributes
    ----------
    kind : str
        ``"slab"`` or ``"heap"`` (written as ``geometry`` in network files).
    mask : numpy.ndarray of bool, shape (depth, width)
        True where a bead exists.
    lid : numpy.ndarray of float, shape (width,)
        Vertical charge ``C0`` pressed by the lid on each top bead (``z = 0``),
        delivered as ``Q1 = Q2 = C0/2``, ``S1 = S2 = 0``.  Units of bead weight.
    weight : float
        Bead weight ``w`` (1 with gravity; 0 for the overload response study).
    cyclic : bool
        Whether the index ``i`` is periodic (the slab).
    params : dict
        The constructor's parameters, for the record.
    theta1, theta2 : numpy.ndarray of float, shape (depth, width), optional
        Angles (radians, to the horizontal, in (0, pi/2)) of each bead's lower-right
        (1) and lower-left (2) contact; None means ``pi/3`` everywhere (the regular
        lattice).  Off-mask entries are set to ``pi/3``.
    """

    kind: str
    mask: np.ndarray
    lid: np.ndarray
    weight: float
    cyclic: bool
    params: dict = field(default_factory=dict)
    theta1: np.ndarray = None
    theta2: np.ndarray = None

    def __post_init__(self):
        mask = np.asarray(self.mask, dtype=bool)
        if mask.ndim != 2 or mask.shape[0] < 1 or mask.shape[1] < 1:
            raise InvalidParameterError(f"mask must be a non-empty 2-D array, got shape {mask.shape}")
        depth, width = mask.shape
        try:
            lid = np.asarray(self.lid, dtype=float)
        except (TypeError, ValueError):
            raise InvalidParameterError(f"lid must be real charges, got {self.lid!r}") from None
        if lid.shape != (width,):
            raise InvalidParameterError(f"lid must have shape ({width},), got {lid.shape}")
        if not np.all(np.isfinite(lid)) or np.any(lid < 0) or np.any(lid > MAX_CHARGE):
            raise InvalidParameterError(f"lid charges must be finite and in [0, {MAX_CHARGE:.0e}] bead weights "
                                        "(a lid only presses)")
        w = V.check_real("weight", self.weight, 0.0, MAX_CHARGE)
        object.__setattr__(self, "mask", _frozen(mask))
        object.__setattr__(self, "lid", _frozen(np.where(mask[0], lid, 0.0)))
        object.__setattr__(self, "weight", w)
        ul, ur = self._upper_columns()
        object.__setattr__(self, "upper_left", _frozen(ul))
        object.__setattr__(self, "upper_right", _frozen(ur))
        for name in ("theta1", "theta2"):
            th = getattr(self, name)
            if th is None:
                th = np.full((depth, width), THETA0)
            else:
                th = np.array(th, dtype=float)
                if th.shape != (depth, width):
                    raise InvalidParameterError(f"{name} must have shape ({depth}, {width}), got {th.shape}")
                th = np.where(mask, th, THETA0)
                if not np.all(np.isfinite(th)) or np.any(th <= 0) or np.any(th >= math.pi / 2):
                    raise InvalidParameterError(f"{name}: contact angles must be finite and in (0, pi/2) radians")
            object.__setattr__(self, name, _frozen(th))
        self._check_supported()

    # -- neighbours -------------------------------------------------------
    @property
    def depth(self):
        """Number of layers."""
        return self.mask.shape[0]

    @property
    def width(self):
        """Number of columns of the index grid."""
        return self.mask.shape[1]

    @property
    def n_beads(self):
        """Number of beads that exist."""
        return int(self.mask.sum())

    def _column(self, i):
        """Column index ``i`` wrapped (slab) or -1 when outside (other geometries)."""
        i = np.asarray(i)
        if self.cyclic:
            return i % self.width
        return np.where((i >= 0) & (i < self.width), i, -1)

    def _upper_columns(self):
        depth, width = self.mask.shape
        ul = np.full((depth, width), -1, dtype=np.int64)
        ur = np.full((depth, width), -1, dtype=np.int64)
        cols = np.arange(width)
        for z in range(1, depth):
            for arr, c in ((ul, self._column(cols)), (ur, self._column(cols + 1))):
                ok = (c >= 0) & self.mask[z]
                ok[ok] &= self.mask[z - 1, c[ok]]
                arr[z, ok] = c[ok]
        ul[~self.mask] = -1
        ur[~self.mask] = -1
        return ul, ur

    def lower_columns(self):
        """Columns of the lower-right and lower-left neighbours in row ``z+1``.

        Returns
        -------
        lr, ll : numpy.ndarray of int, shape (depth, width)
            -1 where the neighbour does not exist (always in the bottom row, whose
            lower contacts rest on the floor).
        """
        depth, width = self.mask.shape
        lr = np.full((depth, width), -1, dtype=np.int64)
        ll = np.full((depth, width), -1, dtype=np.int64)
        cols = np.arange(width)
        for z in range(depth - 1):
            for arr, c in ((lr, self._column(cols)), (ll, self._column(cols - 1))):
                ok = (c >= 0) & self.mask[z]
                ok[ok] &= self.mask[z + 1, c[ok]]
                arr[z, ok] = c[ok]
        return lr, ll

    def _check_supported(self):
        lr, ll = self.lower_columns()
        inner = self.mask.copy()
        inner[-1] = False
        bad = inner & ((lr < 0) | (ll < 0))
        if bad.any():
            z, i = np.argwhere(bad)[0]
            raise InvalidParameterError(
                f"bead ({z}, {i}) lacks a lower neighbour: every bead above the bottom row "
                "must rest on two beads (2-in-2-out topology)"
            )

    @property
    def regular(self):
        """True when every contact angle is exactly ``pi/3`` (no geometric disorder)."""
        return bool(np.all(self.theta1 == THETA0) and np.all(self.theta2 == THETA0))

    @property
    def theta_min(self):
        """Smallest contact angle of the existing beads (radians)."""
        return float(min(self.theta1[self.mask].min(), self.theta2[self.mask].min()))

    def contact_angles(self):
        """Angles of the four contacts of every bead, radians.

        Returns
        -------
        theta_u1, theta_u2, theta1, theta2 : numpy.ndarray, shape (depth, width)
            Upper-left (``theta1`` of the upper-left neighbour), upper-right
            (``theta2`` of the upper-right neighbour), lower-right and lower-left.
            Where a bead has no upper neighbour (top layer: the lid's vertical load
            through the centre; a heap's edge: no force) the upper angle is ``pi/3``.
        """
        depth, width = self.mask.shape
        tu1 = np.full((depth, width), THETA0)
        tu2 = np.full((depth, width), THETA0)
        for arr, cols, src in ((tu1, self.upper_left, self.theta1), (tu2, self.upper_right, self.theta2)):
            ok = cols[1:] >= 0
            got = np.take_along_axis(src[:-1], np.where(ok, cols[1:], 0), axis=1)
            arr[1:] = np.where(ok, got, THETA0)
        return tu1, tu2, np.array(self.theta1), np.array(self.theta2)

    def contact_trig(self):
        """``(sin, cos)`` of the four contact angles of :meth:`contact_angles` (cached).

        Returns
        -------
        tuple of four ``(sin, cos)`` pairs of read-only arrays (depth, width)
            Upper-left, upper-right, lower-right, lower-left.
        """
        got = self.__dict__.get("_trig")
        if got is None:
            got = tuple((_frozen(np.sin(a)), _frozen(np.cos(a))) for a in self.contact_angles())
            object.__setattr__(self, "_trig", got)
        return got

    def x(self):
        """Horizontal positions ``x = i + z/2`` (bead diameters), shape (depth, width).

        Returns
        -------
        numpy.ndarray, shape (depth, width)
            Bead diameters.
        """
        z, i = np.indices(self.mask.shape)
        return i + 0.5 * z

    def height(self):
        """Vertical position of each row above the bottom row, ``(depth-1-z) sin 60``.

        Returns
        -------
        numpy.ndarray, shape (depth,)
            Bead diameters.
        """
        z = np.arange(self.depth)
        return (self.depth - 1 - z) * math.sin(math.pi / 3)

    def layer_load(self):
        """Exact total vertical charge ``sum C`` passed down by each layer.

        Lid plus the weight of all beads down to and including the layer: the
        invariant "total weight reaches the floor".

        Returns
        -------
        numpy.ndarray, shape (depth,)
            Units of the bead weight.
        """
        return self.lid.sum() + self.weight * np.cumsum(self.mask.sum(axis=1))

    def __repr__(self):
        p = dict(self.params)
        for k in ("depth", "width"):
            p.setdefault(k, getattr(self, k))
        text = ", ".join(f"{k}={v!r}" for k, v in p.items())
        return f"Geometry({self.kind}: {text}, beads={self.n_beads})"

    def describe(self):
        """A readable one-line description.

        Returns
        -------
        str
            For example ``"15 x 1000 slab, free surface"`` or ``"heap of base 101
            (34 rows), free surface"``.
        """
        p = self.params
        if self.kind == "slab":
            parts = [f"{self.width} x {self.depth} slab"]
        elif self.kind == "heap":
            parts = [f"heap of base {p.get('base', self.width)} ({self.depth} rows)"]
        else:
            parts = [f"{self.kind} of {self.n_beads} beads"]
        lid = p.get("lid", float(self.lid.max()) if self.lid.size else 0.0)
        if isinstance(lid, str) or np.ndim(lid):
            parts.append("lid charges per bead")
        elif float(lid) == 0.0:
            parts.append("free surface")
        else:
            parts.append(f"lid C0 = {float(lid):g}")
        if p.get("overload") is not None:
            i0, dc = p["overload"]
            parts.append(f"overload dC0 = {float(dc):g} on top bead {int(i0)}")
        if self.weight != 1.0:
            parts.append(f"bead weight {self.weight:g}")
        if p.get("disorder"):
            parts.append(f"contact angles 60 ± {float(p['disorder']):g} deg (seed {p.get('disorder_seed')})")
        return ", ".join(parts)

    __str__ = describe


def disorder_angles(shape, disorder, seed=None):
    """Contact angles uniform in ``[60 - d, 60 + d]`` degrees.

    Parameters
    ----------
    shape : tuple (depth, width)
    disorder : float
        Half-width ``d`` in degrees, ``0 <= d <= MAX_DISORDER``.
    seed : int or None
        Seed of ``numpy.random.default_rng``; theta1 is drawn first, then theta2.

    Returns
    -------
    theta1, theta2 : numpy.ndarray, radians
        ``pi/3 + radians(d) (2 u - 1)``: exactly ``pi/3`` when ``d = 0``.
    """
    d = V.check_real("disorder", disorder, 0.0, MAX_DISORDER)
    rng = np.random.default_rng(_seed("disorder_seed", seed))
    u1 = rng.random(shape)
    u2 = rng.random(shape)
    amp = math.radians(d)
    return THETA0 + amp * (2.0 * u1 - 1.0), THETA0 + amp * (2.0 * u2 - 1.0)


def slab(width, depth, lid=0.0, overload=None, weight=1.0, disorder=0.0, disorder_seed=None):
    """A cyclic slab of ``width x depth`` beads under a lid.

    Parameters
    ----------
    width, depth : int
        Beads per layer (``i`` periodic modulo ``width``) and number of layers.
    lid : float or array_like, optional
        Lid charge ``C0`` on each top bead (a free surface is 0), or an array of
        ``width`` charges.
    overload : tuple (i, dC0), optional
        Adds ``dC0`` to the lid charge of top bead ``i`` (localized overload, paper
        section 6).
    weight : float, optional
        Bead weight ``w`` (default 1; 0 for the overload response study).
    disorder : float, optional
        Geometric disorder ``d`` in degrees: every contact angle uniform in
        ``[60 - d, 60 + d]`` (:func:`disorder_angles`); 0 (default) is the regular
        lattice.
    disorder_seed : int, optional
        Seed of the angles (``numpy.random.default_rng``).

    Returns
    -------
    Geometry
    """
    width = _positive_int("width", width)
    depth = _positive_int("depth", depth)
    V.check_grid(depth, width, "width x depth")
    disorder_seed = _seed("disorder_seed", disorder_seed)
    if np.ndim(lid) == 0:
        V.check_real("lid", lid, 0.0, MAX_CHARGE)
    try:
        lid_arr = np.array(np.broadcast_to(np.asarray(lid, dtype=float), (width,)))
    except (TypeError, ValueError):
        raise InvalidParameterError(
            f"lid must be a number or an array of {width} charges, got {lid!r}"
        ) from None
    params = {"width": width, "depth": depth, "lid": lid if np.ndim(lid) == 0 else "array"}
    if overload is not None:
        try:
            i0, dc = overload
        except (TypeError, ValueError):
            raise InvalidParameterError(f"overload must be a pair (i, dC0), got {overload!r}") from None
        i0 = V.check_index("overload bead i", i0, width, "top bead")
        dc = V.check_real("overload dC0", dc, 0.0, MAX_CHARGE)
        lid_arr = lid_arr.copy()
        lid_arr[i0] += dc
        params["overload"] = (i0, dc)
    th1, th2 = disorder_angles((depth, width), disorder, disorder_seed)
    if disorder:
        params["disorder"] = float(disorder)
        params["disorder_seed"] = disorder_seed
    return Geometry("slab", np.ones((depth, width), dtype=bool), lid_arr, weight, True, params, th1, th2)


def heap_depth(base):
    """Rows of the heap of ``base`` beads: ``(base - 1) // 3 + 1`` (see :func:`heap`).

    Parameters
    ----------
    base : int
        Beads in the bottom row, >= 1.

    Returns
    -------
    int
    """
    return (int(base) - 1) // 3 + 1


def heap(base, weight=1.0, lid=0.0, disorder=0.0, disorder_seed=None):
    """The 30 degree heap of the paper's section 7, resting on a floor.

    Definition: the bottom row (on the floor, ``z = depth-1``) has ``base`` beads;
    each row above is 3 beads shorter, centred, so that each edge recedes by 1.5 bead
    diameters per row of height ``sin 60``: the slope is ``atan(sin60 / 1.5) = 30
    deg``.  Rows continue while they have at least one bead, so
    ``depth = (base - 1) // 3 + 1``.  In docs/file-format.md indices, row ``z`` holds
    ``n_z = base - 3 (depth-1-z)`` beads at columns ``2 (depth-1-z) ... 2 (depth-1-z)
    + n_z - 1`` of a grid of ``width = base`` columns (not cyclic).  For
    ``base = 7``::

        z=0     o            (1 bead, column 4; x = 4)
        z=1  o o o o         (4 beads, columns 2..5)
        z=2 o o o o o o o    (7 beads, columns 0..6)

    Beads at the edges lack one or both upper neighbours (free surface: they
    receive nothing there); every bead rests on two beads of the row below, the
    bottom row on the floor.

    Parameters
    ----------
    base : int
        Beads in the bottom row (>= 1).
    weight : float, optional
        Bead weight ``w``.
    lid : float, optional
        Charge pressed on the top row's beads (0: free surface).
    disorder, disorder_seed : float, int, optional
        Geometric disorder in degrees and its seed, as in :func:`slab`.

    Returns
    -------
    Geometry
        ``kind == "heap"``, not cyclic, with its ``mask``.
    """
    base = _positive_int("base", base)
    depth = heap_depth(base)
    V.check_grid(depth, base, "base")
    disorder_seed = _seed("disorder_seed", disorder_seed)
    mask = np.zeros((depth, base), dtype=bool)
    for z in range(depth):
        k = depth - 1 - z
        mask[z, 2 * k : 2 * k + base - 3 * k] = True
    lid = V.check_real("lid", lid, 0.0, MAX_CHARGE)
    params = {"base": base, "lid": lid}
    th1, th2 = disorder_angles((depth, base), disorder, disorder_seed)
    if disorder:
        params["disorder"] = float(disorder)
        params["disorder_seed"] = disorder_seed
    return Geometry("heap", mask, np.full(base, lid), weight, False, params, th1, th2)
