"""Accumulating observables: additive per-group state, merging, jackknife errors.

Every observable of granlp is an object that *accumulates* over force networks
(``obs.accumulate(networks)``), in a streaming fashion, and exposes its estimates
afterwards (freud's ``compute``-then-read style, with emcee-like Monte Carlo errors).

State
-----
The state of an observable is a dict of arrays, each with a leading axis of
``groups`` entries.  A network of *global index* ``k`` (its index in the ensemble,
i.e. the child ``k`` of ``SeedSequence(seed).spawn``) adds its contribution to group
``k % groups``.  The state is therefore purely additive: two observables filled
with disjoint networks merge by adding their states (:meth:`Observable.merge`), in
any process, and the result depends only on which networks were seen — not on how
they were split among workers (bit for bit when the partial states are added in a
fixed order, which the ensemble runner does; integer counts are exact in any order).

Errors
------
Networks are independent draws, so the groups are independent batches of
interleaved networks.  Every estimate ``theta`` (a function of the summed state) gets
a delete-one-group jackknife error::

    theta_(g) = theta(total - group g),
    var = (G' - 1)/G' * sum_g (theta_(g) - mean_g theta_(g))^2

over the ``G'`` non-empty groups (:func:`jackknife`).  This covers ratios, square
roots and nonlinear fits alike.  With fewer than two non-empty groups the error is
NaN.
"""

import copy

import numpy as np

from .._docstrings import fill_doc

__all__ = ["Observable", "Estimate", "jackknife", "depth_rows", "DEFAULT_GROUPS"]

#: Default number of jackknife groups.
DEFAULT_GROUPS = 20


class Estimate:
    """A value with its Monte Carlo (jackknife) standard error.

    Unpacks as ``value, error = estimate``; ``float(estimate)`` is the value.

    Parameters
    ----------
    value : numpy.ndarray or float
        The estimate (units of the quantity estimated).
    error : numpy.ndarray or float
        One standard error, same shape (NaN when it cannot be estimated).
    """

    __slots__ = ("value", "error")

    def __init__(self, value, error):
        self.value = value
        self.error = error

    def __iter__(self):
        yield self.value
        yield self.error

    def __getitem__(self, k):
        return Estimate(np.asarray(self.value)[k], np.asarray(self.error)[k])

    def __float__(self):
        return float(self.value)

    def __repr__(self):
        if np.ndim(self.value) == 0:
            return f"Estimate({float(self.value):.6g} +- {float(self.error):.2g})"
        return f"Estimate(shape={np.shape(self.value)})"


def jackknife(func, state, counts):
    """Delete-one-group jackknife of ``func`` over the groups of ``state``.

    Parameters
    ----------
    func : callable
        Maps a dict of summed arrays (the leading group axis removed) to a float or
        an array.
    state : dict of numpy.ndarray
        Per-group arrays, leading axis = groups.
    counts : numpy.ndarray of int, shape (groups,)
        Networks seen by each group; empty groups are skipped.

    Returns
    -------
    Estimate
        ``func`` of the full sums, and the jackknife standard error.
    """
    total = {k: v.sum(axis=0) for k, v in state.items()}
    with np.errstate(invalid="ignore", divide="ignore"):
        value = np.asarray(func(total), dtype=float)
        used = np.flatnonzero(np.asarray(counts) > 0)
        if len(used) < 2:
            return Estimate(value if value.ndim else float(value), np.full_like(value, np.nan) if value.ndim else float("nan"))
        reps = []
        for g in used:
            reps.append(np.asarray(func({k: total[k] - v[g] for k, v in state.items()}), dtype=float))
        reps = np.array(reps)
        m = len(used)
        err = np.sqrt((m - 1) / m * np.sum((reps - reps.mean(axis=0)) ** 2, axis=0))
    if value.ndim == 0:
        return Estimate(float(value), float(err))
    return Estimate(value, err)


def depth_rows(depth, shape_depth):
    """Rows selected by a depth specification.

    Parameters
    ----------
    depth : None, "bottom-half", "all", int, or (z_min, z_max)
        ``"bottom-half"`` (the paper's choice in Figs. 4 and 7) keeps
        ``z >= depth // 2``; an int keeps that one layer (negative counts from the
        bottom); a pair keeps ``z_min <= z < z_max`` (None for an open end).
    shape_depth : int
        Number of layers.

    Returns
    -------
    numpy.ndarray of int
        The layer indices ``z`` kept.
    """
    D = int(shape_depth)
    if depth is None or (isinstance(depth, str) and depth == "bottom-half"):
        return np.arange(D // 2, D)
    if isinstance(depth, str):
        if depth == "all":
            return np.arange(D)
        raise ValueError(f"unknown depth specification {depth!r}")
    if np.ndim(depth) == 0:
        z = int(depth)
        z = z + D if z < 0 else z
        if not 0 <= z < D:
            raise ValueError(f"layer {depth} outside 0..{D - 1}")
        return np.array([z])
    lo, hi = depth
    lo = 0 if lo is None else int(lo)
    hi = D if hi is None else int(hi)
    lo, hi = (lo + D if lo < 0 else lo), (hi + D if hi < 0 else hi)
    rows = np.arange(max(lo, 0), min(hi, D))
    if len(rows) == 0:
        raise ValueError(f"depth range {depth} selects no layer of 0..{D - 1}")
    return rows


@fill_doc
class Observable:
    """Base class of the accumulating observables.

    Subclasses implement :meth:`_spec` (the state arrays, per group) and
    :meth:`_contributions` (what each network adds), and read their estimates with
    :meth:`_jackknife`.

    Parameters
    ----------
    %(groups)s

    Attributes
    ----------
    n_networks : int
        Networks accumulated so far.
    geometry : granlp.Geometry or None
        Geometry of the networks seen (all must share it).
    """

    #: Short name (used by the command line and in result files).
    name = "observable"

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        fill_doc(cls)

    def __init__(self, groups=DEFAULT_GROUPS):
        groups = int(groups)
        if groups < 1:
            raise ValueError("groups must be >= 1")
        self.groups = groups
        self.state = None
        self.geometry = None
        self.law = None
        self._next = 0

    #: Names of the attributes that must agree for two observables to merge
    #: (bins, depth range, cuts, ...): what :meth:`config` reports.
    CONFIG = ()

    def config(self):
        """Parameters that must agree for two observables to merge.

        Returns
        -------
        dict
            Each attribute named in :attr:`CONFIG`, JSON-serialisable (arrays and
            tuples as lists).
        """
        out = {}
        for name in self.CONFIG:
            v = getattr(self, name)
            out[name] = v.tolist() if isinstance(v, np.ndarray) else list(v) if isinstance(v, tuple) else v
        return out

    # -- to implement ----------------------------------------------------------

    def _spec(self, geometry):
        """``{name: (shape, dtype)}`` of the per-network contribution arrays."""
        raise NotImplementedError

    def _contributions(self, networks):
        """``{name: array of shape (n, *shape)}`` for the ``n`` networks given."""
        raise NotImplementedError

    # -- provided --------------------------------------------------------------
    @property
    def n_networks(self):
        """Networks accumulated so far (int)."""
        return 0 if self.state is None else int(self.state["_n"].sum())

    @property
    def counts(self):
        """Networks per group, shape (groups,)."""
        return np.zeros(self.groups, dtype=np.int64) if self.state is None else self.state["_n"]

    def _init_state(self, geometry, law=None):
        spec = self._spec(geometry)
        self.state = {k: np.zeros((self.groups,) + tuple(shape), dtype=dt) for k, (shape, dt) in spec.items()}
        self.state["_n"] = np.zeros(self.groups, dtype=np.int64)
        self.geometry = geometry
        self.law = law

    def _check_geometry(self, geometry):
        g = self.geometry
        if g is geometry or geometry is None:
            return
        if g is None:
            self.geometry = geometry
            return
        if g.mask.shape != geometry.mask.shape or not np.array_equal(g.mask, geometry.mask) \
                or not np.array_equal(g.lid, geometry.lid) or g.weight != geometry.weight:
            raise ValueError(f"{type(self).__name__}: networks of a different geometry cannot be accumulated together")

    def accumulate(self, networks, start=None, group=None):
        """Add ``networks`` (a :class:`~granlp.Networks`) to the state.

        Parameters
        ----------
        networks : Networks
        start : int, optional
            Global index of the first network; network ``start + j`` goes to group
            ``(start + j) % groups``.  Default: continue after the networks
            accumulated so far by this object.
        group : int, optional
            Put all these networks in this one group instead (the ensemble runner
            assigns whole chunks of networks to groups, ``chunk % groups``).

        Returns
        -------
        self
        """
        if self.state is None:
            self._init_state(networks.geometry, networks.law)
        else:
            self._check_geometry(networks.geometry)
        self._add(self._contributions(networks), len(networks), start, group)
        return self

    def _add(self, contrib, n, start, group=None):
        start = self._next if start is None else int(start)
        if group is None:
            idx = (start + np.arange(n)) % self.groups
        else:
            idx = np.full(n, int(group) % self.groups)
        for k, v in contrib.items():
            st = self.state[k]
            v = np.asarray(v, dtype=st.dtype).reshape((n,) + st.shape[1:])
            np.add.at(st, idx, v)
        np.add.at(self.state["_n"], idx, 1)
        self._next = max(self._next, start + n)

    def group_state(self, g):
        """The state of one jackknife group alone.

        Parameters
        ----------
        g : int
            Group index, ``0 <= g < groups``.

        Returns
        -------
        dict of numpy.ndarray
            Copies of the group's arrays (the group axis removed).
        """
        self._require()
        return {k: v[g].copy() for k, v in self.state.items()}

    def add_group_state(self, g, state, geometry, law=None):
        """Add the state of one group, filled elsewhere, to group ``g``.

        Used by the ensemble runner, so that only one group's arrays travel back
        from a worker.

        Parameters
        ----------
        g : int
            Group index.
        state : dict of numpy.ndarray
            From :meth:`group_state` of a compatible observable.
        geometry : Geometry
            Geometry of the networks behind ``state``.
        law : ContactLaw, optional
            Their contact law.

        Returns
        -------
        Observable
            ``self``.
        """
        if self.state is None:
            self._init_state(geometry, law)
        else:
            self._check_geometry(geometry)
        for k, v in state.items():
            self.state[k][g] += v
        return self

    def merge(self, other):
        """Add the state of ``other`` (same type and config, disjoint networks) to this one.

        Parameters
        ----------
        other : Observable
            Filled with other networks (another worker, another run).

        Returns
        -------
        self
        """
        if type(other) is not type(self) or other.config() != self.config() or other.groups != self.groups:
            raise ValueError(f"cannot merge {type(other).__name__}({other.config()}) into {type(self).__name__}({self.config()})")
        if other.state is None:
            return self
        if self.state is None:
            self.state = {k: v.copy() for k, v in other.state.items()}
            self.geometry, self.law = other.geometry, other.law
        else:
            self._check_geometry(other.geometry)
            for k, v in other.state.items():
                self.state[k] += v
        self._next = max(self._next, other._next)
        return self

    def empty_copy(self):
        """A fresh observable with the same configuration and no state.

        Returns
        -------
        Observable
        """
        new = copy.copy(self)
        new.state = None
        new.geometry = None
        new.law = None
        new._next = 0
        return new

    def copy(self):
        """A deep copy (state included).

        Returns
        -------
        Observable
        """
        return copy.deepcopy(self)

    def _require(self):
        if self.state is None or self.n_networks == 0:
            raise ValueError(f"{type(self).__name__}: nothing accumulated yet")

    def _jackknife(self, func):
        self._require()
        st = {k: v for k, v in self.state.items() if k != "_n"}
        st["_n"] = self.state["_n"]
        return jackknife(func, st, self.state["_n"])

    def __repr__(self):
        def short(v):
            if isinstance(v, (list, tuple, np.ndarray)) and len(v) > 6:
                a = np.asarray(v, dtype=float)
                step = np.diff(a)
                if np.allclose(step, step[0]):
                    return f"{len(a) - 1} bins of {step[0]:g} on [{a[0]:g}, {a[-1]:g}]"
                return f"{len(a) - 1} bins on [{a[0]:g}, {a[-1]:g}]"
            return repr(v)

        cfg = ", ".join(f"{k}={short(v)}" for k, v in self.config().items())
        return f"<{type(self).__name__}({cfg}) networks={self.n_networks}>"


def _axes(ax):
    if ax is None:
        import matplotlib.pyplot as plt

        _, ax = plt.subplots()
    return ax


def _reference_line(ax, gid, *args, **kwargs):
    """Draw a reference curve (``ax.plot(*args, **kwargs)``) once per Axes.

    Observables plotted one after the other on the same Axes (one per sampler)
    share one reference curve and one legend entry.
    """
    if any(line.get_gid() == gid for line in ax.lines):
        return None
    (line,) = ax.plot(*args, **kwargs)
    line.set_gid(gid)
    return line
