"""Force networks: the per-bead arrays, derived quantities, and the ``.npz`` file.

A :class:`Networks` holds one or many networks of the same :class:`~granlp.Problem`
as arrays of shape ``(n_networks, depth, width)``.  Conventions are those of
docs/file-format.md and :mod:`granlp.equations`.
"""

import collections
import json
import math
import os
import struct
import zipfile
import zlib

import numpy as np
import numpy.lib.format as npformat

try:  # the .npy 3.0 header reader (numpy >= 2 keeps it private)
    from numpy.lib import _format_impl as _npformat_impl
except ImportError:  # pragma: no cover
    _npformat_impl = npformat

from ._atomic import atomic_write
from ._version import __version__
from .contact import ContactLaw
from .equations import contact_stress, normal_tangential, stress
from .errors import InvalidParameterError, NetworkFileError
from .geometry import Geometry
from .problem import Problem

__all__ = ["Networks", "Stress", "incoming", "cascade", "load", "iter_load", "FORCE_KEYS", "MODELS", "FILE_FORMAT",
           "MAX_LOAD_BYTES", "MAX_MEMBERS", "MAX_TEXT_CHARS", "MAX_EFFORT_COLUMNS", "STREAM_BYTES"]

#: The per-bead unknowns, in the order used everywhere.
FORCE_KEYS = ("q1", "q2", "s1", "s2")

#: The physics a network obeys: ``"vector"`` (forces with friction, eq. 1 and the
#: contact law) or ``"scalar"`` (the q-model: vertical charges only, ``s = 0``).
MODELS = ("vector", "scalar")

#: Version of the network file layout (docs/file-format.md); a file without the
#: ``format`` field is format 1.
FILE_FORMAT = 1


def incoming(geometry, q1, q2, s1, s2):
    """What each bead receives from above: ``Q1, Q2, S1, S2`` (docs/file-format.md).

    ``Q1, S1`` are ``q1, s1`` of the upper-left neighbour ``(z-1, i)``, ``Q2, S2``
    are ``q2, s2`` of the upper-right ``(z-1, i+1)``; the top layer receives the lid,
    ``Q1 = Q2 = C0/2``, ``S1 = S2 = 0``; a missing neighbour gives nothing.

    Parameters
    ----------
    geometry : Geometry
    q1, q2, s1, s2 : numpy.ndarray, shape (..., depth, width)

    Returns
    -------
    Q1, Q2, S1, S2 : numpy.ndarray, same shape
    """
    ul = geometry.upper_left
    ur = geometry.upper_right
    depth, width = geometry.mask.shape
    out = []
    for a, cols, is_q in ((q1, ul, True), (q2, ur, True), (s1, ul, False), (s2, ur, False)):
        a = np.asarray(a, dtype=float)
        res = np.zeros_like(a)
        c = np.where(cols[1:] >= 0, cols[1:], 0)
        # bead (z, i) reads (z - 1, c[z - 1, i]): one take along the flattened layers
        flat = (np.arange(depth - 1)[:, None] * width + c).ravel()
        got = np.take(a.reshape(a.shape[:-2] + (depth * width,)), flat, axis=-1).reshape(a.shape[:-2] + c.shape)
        res[..., 1:, :] = np.where(cols[1:] >= 0, got, 0.0)
        if is_q:
            res[..., 0, :] = np.where(geometry.mask[0], 0.5 * geometry.lid, 0.0)
        out.append(res)
    return tuple(out)


def cascade(geometry, split):
    """Vertical forces of a network built layer by layer from a scalar rule.

    For ``z = 0, 1, ...`` the charges each bead receives, ``Q1`` (from its upper-left
    neighbour's ``q1``) and ``Q2`` (upper-right's ``q2``; the lid gives
    ``C0/2`` each to the top layer, a missing neighbour nothing), are handed to
    ``split(z, Q1, Q2)``, which returns the row's ``(q1, q2)``.

    Parameters
    ----------
    geometry : Geometry
    split : callable
        ``split(z, Q1, Q2) -> (q1, q2)``, arrays of shape (width,).

    Returns
    -------
    q1, q2 : numpy.ndarray, shape (depth, width)
        Zero where no bead exists.
    """
    mask = geometry.mask
    D, W = mask.shape
    q1 = np.zeros((D, W))
    q2 = np.zeros((D, W))
    ul, ur = geometry.upper_left, geometry.upper_right
    for z in range(D):
        if z == 0:
            Q1 = Q2 = 0.5 * geometry.lid
        else:
            Q1 = np.where(ul[z] >= 0, q1[z - 1, np.maximum(ul[z], 0)], 0.0)
            Q2 = np.where(ur[z] >= 0, q2[z - 1, np.maximum(ur[z], 0)], 0.0)
        a, b = split(z, Q1, Q2)
        q1[z] = np.where(mask[z], a, 0.0)
        q2[z] = np.where(mask[z], b, 0.0)
    return q1, q2


class Stress(collections.namedtuple("Stress", ("sxx", "szz", "sxz"))):
    """Stress at each bead, returned by :meth:`Networks.stress`.

    Attributes
    ----------
    sxx, szz, sxz : numpy.ndarray, shape (n, depth, width)
        Horizontal normal, vertical normal and shear stress (units of the bead
        weight, per bead).
    """

    __slots__ = ()


class _CalledArray(np.ndarray):
    """An array that can also be called, for the older method spelling
    (``nets.beta()``); calling it warns and returns the plain array."""

    def __call__(self):
        import warnings

        warnings.warn("Networks.beta is a property: write nets.beta instead of nets.beta()",
                      DeprecationWarning, stacklevel=2)
        return np.asarray(self)

    def __array_wrap__(self, obj, context=None, return_scalar=False):
        out = np.asarray(obj)
        return out[()] if return_scalar else out


class Networks:
    """One or several force networks of one problem.

    Parameters
    ----------
    problem : Problem
    q1, q2, s1, s2 : array_like, shape (n, depth, width) or (depth, width)
        Per-bead forces on the lower-right (1) and lower-left (2) contacts: vertical
        components ``q`` positive downward, horizontal ``s`` positive towards +x,
        in units of the bead weight.  Zero where no bead exists.
    sampler : str
        Name of the sampler that produced them.
    seed : int or sequence of int, optional
        Entropy of the ``SeedSequence`` the networks were drawn from.
    effort : dict of array_like, optional
        Per-network cost records (draws, failures, solver iterations, ...).
    info : dict, optional
        Sampler options and other metadata (JSON-serialisable).
    model : {"vector", "scalar"}, optional
        The physics the networks obey, which the shared checker verifies (see
        :data:`MODELS`); default ``"vector"``.

    Attributes
    ----------
    problem : Problem
        The piling and contact law every network of the set solves (``geometry``
        and ``law`` are its two parts).
    q1, q2, s1, s2 : numpy.ndarray, shape (n, depth, width)
        The forces, as given.
    charge, f, beta : numpy.ndarray, shape (n, depth, width)
        Derived per-bead arrays (properties; see each).
    sampler, seed, effort, info, model
        As given.

    Notes
    -----
    Convention: a derived quantity that is one array without options is a
    property (``charge``, ``f``, ``beta``); one that returns several arrays or
    takes an option is a method (``incoming()``, ``contacts()``,
    ``incoming_contacts()``, ``redistribution()``, and ``stress(definition)``,
    which returns the named tuple :class:`Stress`).

    Examples
    --------
    >>> import granlp as gl
    >>> nets = gl.SequentialBuilder(gl.Problem.create(gl.slab(15, 100), 0.4)).run(3, seed=1)
    >>> nets.f.shape
    (3, 100, 15)
    >>> sxx, szz, sxz = nets.stress()
    """

    def __init__(self, problem, q1, q2, s1, s2, sampler="unknown", seed=None, effort=None, info=None, model="vector"):
        if not isinstance(problem, Problem):
            raise TypeError("problem must be a granlp.Problem")
        if model not in MODELS:
            raise InvalidParameterError(f"model must be one of {', '.join(MODELS)}, got {model!r}")
        self.model = model
        arrays = []
        for name, a in zip(FORCE_KEYS, (q1, q2, s1, s2)):
            a = np.asarray(a)
            if a.dtype.kind not in "biuf":
                kind = "complex numbers" if a.dtype.kind == "c" else f"{a.dtype}"
                raise InvalidParameterError(f"{name} must hold real numbers (forces in units of the bead weight), got {kind}")
            a = np.array(a, dtype=float)
            if a.ndim == 2:
                a = a[None]
            if a.ndim != 3 or a.shape[1:] != problem.shape:
                raise ValueError(f"{name} must have shape (n, {problem.shape[0]}, {problem.shape[1]}), got {a.shape}")
            arrays.append(a)
        if len({a.shape for a in arrays}) != 1:
            raise ValueError("q1, q2, s1, s2 must have the same shape")
        self.problem = problem
        self.q1, self.q2, self.s1, self.s2 = arrays
        self.sampler = str(sampler)
        self.seed = seed
        n = arrays[0].shape[0]
        self.effort = {k: np.asarray(v).reshape(n, *np.shape(v)[1:]) if np.ndim(v) else np.full(n, v) for k, v in (effort or {}).items()}
        self.info = dict(info or {})

    # -- container --------------------------------------------------------
    def __len__(self):
        return self.q1.shape[0]

    def __getitem__(self, k):
        """Network ``k`` (an int: a :class:`Networks` of one network; negative counts
        from the end; out of range raises :class:`IndexError`), or the networks
        selected by a slice, an integer array or a boolean mask."""
        n = len(self)
        if isinstance(k, (bool, np.bool_)):
            raise TypeError("Networks indices must be integers, slices or arrays, not bool")
        if isinstance(k, (int, np.integer)):
            j = int(k)
            if not -n <= j < n:
                raise IndexError(f"network index {j} out of range for {n} network(s)")
            j %= n
            k = slice(j, j + 1)
        elif not isinstance(k, slice):
            k = np.asarray(k)
            if k.dtype == bool:
                if k.shape != (n,):
                    raise IndexError(f"boolean index must have shape ({n},), got {k.shape}")
            elif k.dtype.kind in "iu":
                if k.ndim != 1:
                    raise IndexError("an integer index array must be 1-D")
                if len(k) and (k.min() < -n or k.max() >= n):
                    raise IndexError(f"network index out of range for {n} network(s)")
            else:
                raise TypeError(f"Networks indices must be integers, slices or arrays, not {k.dtype}")
        return Networks(
            self.problem,
            self.q1[k], self.q2[k], self.s1[k], self.s2[k],
            self.sampler, self.seed, {e: v[k] for e, v in self.effort.items()}, self.info, self.model,
        )

    def __iter__(self):
        for k in range(len(self)):
            yield self[k]

    def __repr__(self):
        return f"<Networks: {len(self)} x {self.problem!r}, sampler={self.sampler!r}, model={self.model!r}>"

    @classmethod
    def concatenate(cls, parts):
        """Join several :class:`Networks` of the same problem and sampler.

        Parameters
        ----------
        parts : iterable of Networks
            At least one; all of the same problem and the same sampler.

        Returns
        -------
        Networks
            Their networks in order (seed and info of the first part).

        Raises
        ------
        ValueError
            If ``parts`` is empty, or its problems or samplers differ.
        """
        parts = list(parts)
        if not parts:
            raise ValueError("nothing to concatenate")
        first = parts[0]
        for p in parts[1:]:
            if p.problem is not first.problem and not _same_problem(p.problem, first.problem):
                raise ValueError("cannot concatenate networks of different problems")
            if p.sampler != first.sampler:
                raise ValueError(f"cannot concatenate networks of different samplers ({first.sampler!r} and {p.sampler!r})")
            if p.model != first.model:
                raise ValueError(f"cannot concatenate networks of different models ({first.model!r} and {p.model!r})")
        keys = set(first.effort)
        effort = {k: np.concatenate([p.effort[k] for p in parts]) for k in keys if all(k in p.effort for p in parts)}
        return cls(
            first.problem,
            *(np.concatenate([getattr(p, k) for p in parts]) for k in FORCE_KEYS),
            sampler=first.sampler, seed=first.seed, effort=effort, info=first.info, model=first.model,
        )

    @property
    def geometry(self):
        """The problem's :class:`~granlp.Geometry` (piling)."""
        return self.problem.geometry

    @property
    def law(self):
        """The problem's :class:`~granlp.ContactLaw` (mu, bias)."""
        return self.problem.law

    # -- derived quantities ----------------------------------------------
    def incoming(self):
        """``Q1, Q2, S1, S2`` received by each bead (see :func:`incoming`).

        Returns
        -------
        Q1, Q2, S1, S2 : numpy.ndarray, shape (n, depth, width)
            Units of the bead weight.
        """
        return incoming(self.geometry, self.q1, self.q2, self.s1, self.s2)

    def contacts(self):
        """``n1, t1, n2, t2`` of each bead's lower contacts (compression positive).

        Each contact with its own angle (``geometry.theta1``, ``theta2``).

        Returns
        -------
        n1, t1, n2, t2 : numpy.ndarray, shape (n, depth, width)
            Normal (compression positive) and tangential forces, units of the bead weight.
        """
        trig = self.geometry.contact_trig()
        return normal_tangential(self.q1, self.q2, self.s1, self.s2, trig[2], trig[3])

    def incoming_contacts(self):
        """``N1, T1, N2, T2``: the upper contacts' normal and tangential forces.

        With the upper contacts' angles (:meth:`granlp.Geometry.contact_angles`).

        Returns
        -------
        N1, T1, N2, T2 : numpy.ndarray, shape (n, depth, width)
            Units of the bead weight.
        """
        trig = self.geometry.contact_trig()
        return normal_tangential(*self.incoming(), trig[0], trig[1])

    @property
    def charge(self):
        """Vertical charge ``C = q1 + q2`` passed down by each bead (eq. 2)."""
        return self.q1 + self.q2

    def layer_mean_charge(self):
        """``<C(z)>``: mean charge over the existing beads of each layer, shape (n, depth).

        Returns
        -------
        numpy.ndarray, shape (n, depth)
            Units of the bead weight.
        """
        m = self.geometry.mask
        return (self.charge * m).sum(axis=-1) / m.sum(axis=-1)

    @property
    def f(self):
        """Rescaled charge ``f = C / <C(z)>`` (layer mean of the same network); NaN off-mask."""
        mean = self.layer_mean_charge()[..., None]
        with np.errstate(invalid="ignore", divide="ignore"):
            out = self.charge / mean
        return np.where(self.geometry.mask, out, np.nan)

    def redistribution(self):
        """Redistribution fractions ``q~1 = q1/C``, ``q~2 = q2/C`` (NaN where C = 0).

        Returns
        -------
        q1_frac, q2_frac : numpy.ndarray, shape (n, depth, width)
            Dimensionless, ``q1_frac + q2_frac = 1``.
        """
        C = self.charge
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(C > 0, self.q1 / C, np.nan), np.where(C > 0, self.q2 / C, np.nan)

    @property
    def beta(self):
        """Collection parameter ``beta = (q2 - q1)/(Q2 - Q1)``, shape (n, depth, width).

        Dimensionless; NaN where ``Q1 = Q2``.  A property like ``charge`` and ``f``
        (``nets.beta()``, the older spelling, still works and warns).
        """
        Q1, Q2, _, _ = self.incoming()
        d = Q2 - Q1
        with np.errstate(invalid="ignore", divide="ignore"):
            out = np.where(d != 0, (self.q2 - self.q1) / d, np.nan)
        return out.view(_CalledArray)

    def stress(self, definition="eq15"):
        """Stress at each bead from the forces it receives.

        Returns
        -------
        Stress
            Named tuple ``(sxx, szz, sxz)`` of arrays of shape (n, depth, width), in
            units of the bead weight (per bead); unpacks like the plain 3-tuple of
            earlier versions.

        Parameters
        ----------
        definition : {"eq15", "contact"}
            ``"eq15"`` (default): the paper's eq. (15) with docs/file-format.md's ``N, T``
            (:func:`granlp.equations.stress`; the 60 degree formula); ``"contact"``:
            the contact (Love-Weber) stress of the two received forces with each
            contact's own angle (:func:`granlp.equations.contact_stress`), which
            equals eq. (15) without friction and differs in the sign of the
            tangential terms with it.
        """
        if definition == "eq15":
            return Stress(*stress(*self.incoming_contacts()))
        if definition == "contact":
            trig = self.geometry.contact_trig()
            return Stress(*contact_stress(*self.incoming(), trig[0], trig[1]))
        raise InvalidParameterError(f"definition must be 'eq15' or 'contact', got {definition!r}")

    # -- files -------------------------------------------------------------
    def to_dict(self):
        """The ``.npz`` content of docs/file-format.md as a dict of arrays.

        Returns
        -------
        dict of numpy.ndarray
            Field name -> array, as :meth:`save` writes them.
        """
        g = self.geometry
        d = {k: getattr(self, k) for k in FORCE_KEYS}
        d.update(
            mask=g.mask, lid=g.lid, theta1=g.theta1, theta2=g.theta2,
            mu=np.float64(self.law.mu), bias=np.float64(self.law.bias), weight=np.float64(g.weight),
            geometry=np.str_(g.kind), cyclic=np.bool_(g.cyclic), sampler=np.str_(self.sampler),
            model=np.str_(self.model),
            seed=np.str_(json.dumps(self.seed)),
            version=np.str_(__version__),
            format=np.int64(FILE_FORMAT),
            params=np.str_(json.dumps(g.params, default=str)),
            info=np.str_(json.dumps(self.info, default=str)),
        )
        for k, v in self.effort.items():
            d[f"effort_{k}"] = np.asarray(v)
        return d

    def save(self, path):
        """Write the networks to a ``.npz`` file (docs/file-format.md format, compressed).

        The file is written atomically (:func:`granlp._atomic.atomic_write`): to a
        unique temporary in the same directory, fsync-ed and renamed, so that ``path``
        always holds a complete file (the previous one, or this one) and an
        interrupted or failed save leaves nothing behind.

        Parameters
        ----------
        path : str or os.PathLike
            ``.npz`` is appended if missing.

        Returns
        -------
        str
            The path written.

        Raises
        ------
        granlp._atomic.AtomicWriteError
            If the path is a directory or cannot be written (one line saying why).
        """
        path = os.fspath(path)
        if not path.endswith(".npz"):
            path += ".npz"
        if len(self) == 0:
            raise InvalidParameterError("cannot save 0 networks (a network file holds at least one)")
        data = self.to_dict()
        with atomic_write(path) as fh:
            np.savez_compressed(fh, **data)
        return path

    @classmethod
    def load(cls, path, max_bytes=None):
        """Read a network file (:func:`load`); raises :class:`NetworkFileError` if it is not valid.

        Parameters
        ----------
        path : str or path
            A ``.npz`` network file.
        max_bytes : int, optional
            Refuse files declaring more bytes of arrays (default :data:`MAX_LOAD_BYTES`).

        Returns
        -------
        Networks
        """
        return load(path, max_bytes=max_bytes)


def _same_problem(a, b):
    return (
        a.law == b.law and a.geometry.kind == b.geometry.kind and a.geometry.cyclic == b.geometry.cyclic
        and np.array_equal(a.geometry.mask, b.geometry.mask) and np.array_equal(a.geometry.lid, b.geometry.lid)
        and a.geometry.weight == b.geometry.weight
        and np.array_equal(a.geometry.theta1, b.geometry.theta1) and np.array_equal(a.geometry.theta2, b.geometry.theta2)
    )


# -- reading network files: headers first, bounded, streamed ----------------------

#: The reader's bounds (docs/file-format.md, "What a reader must refuse").
#: Largest total size, in bytes, of the decompressed arrays :func:`load` holds in
#: memory at once (2 GiB; ``load(path, max_bytes=...)`` raises or lowers it).
MAX_LOAD_BYTES = 2 * 1024 ** 3
#: Largest number of members (fields) in a network file.
MAX_MEMBERS = 4096
#: Largest length, in characters, of a text field (``params``, ``info``, ``seed``, ...).
MAX_TEXT_CHARS = 1 << 20
#: Largest number of values per network in one ``effort_*`` record.
MAX_EFFORT_COLUMNS = 1024
#: Bytes of beads' forces the streaming reader (:func:`iter_load`) decompresses per batch.
STREAM_BYTES = 1 << 20

_REQUIRED = ("q1", "q2", "s1", "s2", "mask", "lid", "mu", "bias", "weight", "geometry", "sampler")
_TEXT = ("geometry", "sampler", "version", "params", "info", "model")
_KINDS = ("slab", "heap")
_READ_ERRORS = (OSError, EOFError, ValueError, zipfile.BadZipFile, zlib.error, NotImplementedError,
                RuntimeError, struct.error, KeyError, UnicodeDecodeError, OverflowError)


class _Member:
    """One ``.npy`` member of the zip: its zip entry and its array header."""

    __slots__ = ("field", "info", "shape", "dtype", "fortran", "offset")

    def __init__(self, field, info, shape, dtype, fortran, offset):
        self.field, self.info, self.shape, self.dtype, self.fortran, self.offset = field, info, shape, dtype, fortran, offset

    @property
    def nbytes(self):
        return math.prod(self.shape) * self.dtype.itemsize

    def describe(self):
        return f"{self.dtype} {self.shape}"


def _read_header(fh):
    """``(shape, fortran_order, dtype, header_length)`` of a ``.npy`` stream, reading
    only its header (nothing of the data is decompressed)."""
    major, minor = npformat.read_magic(fh)
    if (major, minor) == (1, 0):
        shape, fortran, dtype = npformat.read_array_header_1_0(fh)
    elif (major, minor) == (2, 0):
        shape, fortran, dtype = npformat.read_array_header_2_0(fh)
    elif (major, minor) == (3, 0) and hasattr(_npformat_impl, "_read_array_header"):
        shape, fortran, dtype = _npformat_impl._read_array_header(fh, (3, 0))
    else:
        raise ValueError(f".npy format version {major}.{minor} is not supported")
    return tuple(int(x) for x in shape), bool(fortran), dtype, fh.tell()


def _open_error(path, exc, what, error):
    """The one-line error (of class ``error``) for the OSError ``exc`` met opening the
    ``what`` at ``path``: missing, a directory, not permitted, or unreadable."""
    if isinstance(exc, FileNotFoundError):
        return error(f"{path}: no such file")
    if isinstance(exc, IsADirectoryError):
        return error(f"{path}: is a directory, not a {what}")
    if isinstance(exc, PermissionError):
        return error(f"{path}: permission denied")
    return error(f"{path}: cannot read ({exc.strerror or exc})")


class _NpzReader:
    """A ``.npz`` file read header first: every member's shape and dtype is known (and
    checked against its zip entry's size) before any data is decompressed."""

    def __init__(self, path, error=NetworkFileError, what="network file"):
        self.path, self._error = path, error
        try:
            self.zip = zipfile.ZipFile(path)
        except (FileNotFoundError, IsADirectoryError, PermissionError) as e:
            raise _open_error(path, e, what, error) from None
        except _READ_ERRORS as e:
            raise error(f"{path}: not a .npz {what} (not a readable zip archive: {e})") from None
        try:
            self.members = self._headers()
        except BaseException:
            self.zip.close()
            raise

    def _headers(self):
        infos = self.zip.infolist()
        if len(infos) > MAX_MEMBERS:
            raise self.error(f"holds {len(infos)} members, more than the reader's bound of {MAX_MEMBERS}")
        members = {}
        for info in infos:
            if not info.filename.endswith(".npy"):
                continue  # not an array: ignored, like np.load
            field = info.filename[:-4]
            if field in members:
                raise self.error(f"field {field} appears twice")
            try:
                with self.zip.open(info) as fh:
                    shape, fortran, dtype, offset = _read_header(fh)
            except _READ_ERRORS as e:
                raise self.error(f"field {field}: unreadable array header ({type(e).__name__}: {e})") from None
            if dtype.hasobject:
                raise self.error(f"field {field} holds Python objects (a pickle), which granlp never reads")
            m = _Member(field, info, shape, dtype, fortran, offset)
            if m.offset + m.nbytes != info.file_size:
                raise self.error(f"field {field} declares {dtype} {shape} ({m.nbytes} bytes) but its zip entry "
                                 f"holds {info.file_size - m.offset} bytes of data")
            members[field] = m
        return members

    def error(self, message):
        return self._error(f"{self.path}: {message}")

    def close(self):
        self.zip.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __contains__(self, field):
        return field in self.members

    def _decode(self, m, buf, shape):
        a = np.frombuffer(buf, dtype=m.dtype)
        if m.fortran:
            return a.reshape(shape[::-1]).transpose()
        return a.reshape(shape)

    def read(self, field):
        """The whole array of ``field`` (its declared size was bounded by the caller)."""
        m = self.members[field]
        try:
            with self.zip.open(m.info) as fh:
                fh.read(m.offset)
                buf = _read_exact(fh, m.nbytes)
        except _READ_ERRORS as e:
            raise self.error(f"field {field}: corrupt data ({type(e).__name__}: {e})") from None
        if len(buf) != m.nbytes:
            raise self.error(f"field {field}: truncated data ({len(buf)} of {m.nbytes} bytes)")
        return self._decode(m, buf, m.shape).copy()

    def stream_rows(self, field, n, rows):
        """Yield consecutive blocks of at most ``rows`` entries along the first axis
        of ``field`` (shape ``(n, ...)``), decompressing one block at a time."""
        m = self.members[field]
        if m.fortran and len(m.shape) > 1:
            yield self.read(field).reshape((n,) + m.shape[-2:])
            return
        row_shape = m.shape[-2:] if len(m.shape) >= 2 else m.shape[1:]
        row_bytes = math.prod(row_shape) * m.dtype.itemsize
        try:
            with self.zip.open(m.info) as fh:
                fh.read(m.offset)
                for start in range(0, n, rows):
                    k = min(rows, n - start)
                    buf = _read_exact(fh, k * row_bytes)
                    if len(buf) != k * row_bytes:
                        raise self.error(f"field {field}: truncated data")
                    yield np.frombuffer(buf, dtype=m.dtype).reshape((k,) + tuple(row_shape))
        except _READ_ERRORS as e:
            raise self.error(f"field {field}: corrupt data ({type(e).__name__}: {e})") from None


def _read_exact(fh, nbytes):
    """Read ``nbytes`` (or fewer at the end) in pieces, so that no single call asks
    the decompressor for more than a bounded amount at once."""
    parts = []
    left = nbytes
    while left > 0:
        b = fh.read(min(left, 1 << 24))
        if not b:
            break
        parts.append(b)
        left -= len(b)
    return b"".join(parts)


class _Layout:
    """What the headers of a network file declare, validated before any data is read."""

    def __init__(self, reader):
        self.reader = r = reader
        missing = [k for k in _REQUIRED if k not in r]
        if missing:
            raise r.error(f"missing field(s) {', '.join(missing)} (a network file needs "
                          f"{', '.join(_REQUIRED)}; see docs/file-format.md)")
        mm = r.members
        mask = mm["mask"]
        if len(mask.shape) != 2 or mask.dtype != np.bool_ or min(mask.shape) < 1:
            raise r.error(f"mask must be a non-empty 2-D bool array, got {mask.describe()}")
        self.shape = D, W = mask.shape
        fs = [mm[k] for k in FORCE_KEYS]
        for k, m in zip(FORCE_KEYS, fs):
            if m.dtype.kind == "c":
                raise r.error(f"{k} holds complex numbers ({m.dtype}); forces are real (float)")
            if m.dtype.kind != "f" or m.shape[-2:] != (D, W) or len(m.shape) not in (2, 3):
                raise r.error(f"{k} must be a float array of shape (n, {D}, {W}), got {m.describe()}")
        if len({m.shape for m in fs}) != 1:
            raise r.error("q1, q2, s1, s2 differ in shape (" + ", ".join(m.describe() for m in fs) + ")")
        self.n = n = fs[0].shape[0] if len(fs[0].shape) == 3 else 1
        if n == 0:
            raise r.error(f"holds 0 networks (forces of shape (0, {D}, {W})): nothing to read or check")
        lid = mm["lid"]
        if lid.shape != (W,) or lid.dtype.kind not in "fiu":
            raise r.error(f"lid must be a float array of shape ({W},), got {lid.describe()}")
        for k in ("theta1", "theta2"):
            if k in r and (mm[k].shape != (D, W) or mm[k].dtype.kind != "f"):
                raise r.error(f"{k} must be a float array of shape ({D}, {W}) (radians), got {mm[k].describe()}")
        for k in ("mu", "bias", "weight"):
            if mm[k].shape != () or mm[k].dtype.kind not in "fiu":
                raise r.error(f"{k} must be a real number (a 0-d float array), got {mm[k].describe()}")
        if "format" in r:
            m = mm["format"]
            if m.shape != () or m.dtype.kind not in "iu":
                raise r.error(f"format must be an integer (a 0-d int array), got {m.describe()}")
            fmt = int(r.read("format"))
            if fmt != FILE_FORMAT:
                raise r.error(f"network file format {fmt}; this granlp reads format {FILE_FORMAT} "
                              "(docs/file-format.md)" + (": written by a newer granlp?" if fmt > FILE_FORMAT else ""))
        if "cyclic" in r and (mm["cyclic"].shape != () or mm["cyclic"].dtype.kind != "b"):
            raise r.error(f"cyclic must be a single bool (a 0-d bool array), got {mm['cyclic'].describe()}")
        for k in _TEXT + ("seed",):
            if k not in r:
                continue
            m = mm[k]
            if k == "seed" and m.dtype.kind in "iu" and len(m.shape) <= 1 and m.nbytes <= 8 * 64:
                continue  # a plain integer seed (or entropy words) written by another tool
            if m.shape != () or m.dtype.kind not in "US":
                raise r.error(f"{k} must be a string (a 0-d str array), got {m.describe()}")
            chars = m.dtype.itemsize // (4 if m.dtype.kind == "U" else 1)
            if chars > MAX_TEXT_CHARS:
                raise r.error(f"{k} is a string of {chars} characters, more than the reader's bound of {MAX_TEXT_CHARS}")
        self.effort = []
        for k, m in mm.items():
            if not k.startswith("effort_"):
                continue
            cols = math.prod(m.shape[1:])
            if not m.shape or m.shape[0] != n or len(m.shape) > 2 or cols > MAX_EFFORT_COLUMNS or m.dtype.kind not in "biufUS":
                raise r.error(f"{k} must hold one record per network, shape ({n},) or ({n}, k <= {MAX_EFFORT_COLUMNS}) "
                              f"of numbers or strings, got {m.describe()}")
            self.effort.append(k)
        #: bytes of every field but the forces
        self.small_bytes = sum(m.nbytes for k, m in mm.items() if k not in FORCE_KEYS)
        self.force_bytes = sum(m.nbytes for m in fs)

    def text(self, field):
        a = self.reader.read(field)
        if a.dtype.kind == "S":
            return a.item().decode("utf-8")
        return str(a.item()) if a.dtype.kind == "U" else a

    def json_object(self, field):
        if field not in self.reader:
            return {}
        try:
            v = json.loads(self.text(field))
        except json.JSONDecodeError as e:
            raise self.reader.error(f"{field} is not valid JSON ({e})") from None
        if not isinstance(v, dict):
            raise self.reader.error(f"{field} must be a JSON object, got {type(v).__name__} {_short(v)}")
        return v

    def problem(self):
        r = self.reader
        kind = self.text("geometry")
        if kind not in _KINDS:
            raise r.error(f"geometry {_short(kind)} is not a known geometry ({', '.join(_KINDS)})")
        cyclic = bool(r.read("cyclic")) if "cyclic" in r else kind == "slab"
        params = self.json_object("params")
        angles = [r.read(k).astype(float) if k in r else None for k in ("theta1", "theta2")]
        try:
            geometry = Geometry(kind, r.read("mask"), r.read("lid").astype(float), float(r.read("weight")), cyclic,
                                params, *angles)
            law = ContactLaw(float(r.read("mu")), float(r.read("bias")))
        except (ValueError, TypeError) as e:
            raise r.error(f"invalid model parameters: {e}") from None
        return Problem(geometry, law)

    def metadata(self):
        """``sampler``, ``seed``, ``info`` and the effort records."""
        r = self.reader
        sampler = self.text("sampler")
        if not sampler or not sampler.isprintable():
            raise r.error(f"sampler must be a non-empty printable name, got {_short(sampler)}")
        seed = _read_seed(r.read("seed")) if "seed" in r else None
        info = self.json_object("info")
        effort = {k[len("effort_"):]: r.read(k) for k in self.effort}
        return sampler, seed, info, effort


def _short(v, n=60):
    s = repr(v)
    return s if len(s) <= n else s[: n - 3] + "..."


def _read_seed(field):
    """The ``seed`` field: a JSON string (granlp) or a plain number (other tools)."""
    if field is None:
        return None
    if field.dtype.kind in "iu":
        return field.tolist()
    s = field.item().decode("utf-8") if field.dtype.kind == "S" else str(field.item())
    try:
        return json.loads(s)
    except json.JSONDecodeError:
        return s


def _read_model(lay, sampler, forces):
    """The ``model`` field.  A file without it is scalar only when it has ``s1 = s2 = 0``
    everywhere (in ``forces``) and its sampler declares the scalar model: a vector
    network may have ``s = 0`` too (at ``mu >= cot 60``)."""
    if "model" in lay.reader:
        model = lay.text("model")
        if model not in MODELS:
            raise lay.reader.error(f"model must be one of {', '.join(MODELS)}, got {_short(model)}")
        return model
    if np.any(forces[2] != 0) or np.any(forces[3] != 0):
        return "vector"
    from .samplers import SAMPLERS, get_sampler  # lazily: the samplers import this module

    try:
        return getattr(get_sampler(sampler), "model", "vector") if sampler in SAMPLERS else "vector"
    except ValueError:  # a sampler this installation lacks
        return "vector"


def load(path, max_bytes=None):
    """Read a ``.npz`` network file (docs/file-format.md), written by granlp or any tool.

    Every array's header (shape, dtype) is read and checked against the file's
    layout and the reader's bounds before any data is decompressed; a file that
    declares more than ``max_bytes`` of arrays is refused without reading them.

    Parameters
    ----------
    path : str or os.PathLike
    max_bytes : int, optional
        Largest total size of the decompressed arrays (default
        :data:`MAX_LOAD_BYTES`, 2 GiB).  To check a larger file, use ``granlp check``
        (it streams the networks, :func:`iter_load`).

    Returns
    -------
    Networks

    Raises
    ------
    NetworkFileError
        If the file is missing, unreadable, corrupt, truncated, lacks a required
        field, has fields of the wrong type, shape or value, holds 0 networks or
        Python objects (pickles), or exceeds the bounds (one line saying which).
    """
    path = os.fspath(path)
    max_bytes = MAX_LOAD_BYTES if max_bytes is None else int(max_bytes)
    with _NpzReader(path) as r:
        lay = _Layout(r)
        total = lay.small_bytes + lay.force_bytes
        if total > max_bytes:
            raise r.error(f"its arrays take {total} bytes decompressed, more than the reader's bound of "
                          f"{max_bytes} bytes (load(path, max_bytes=...) raises it; granlp check streams)")
        problem = lay.problem()
        sampler, seed, info, effort = lay.metadata()
        forces = [r.read(k).astype(float, copy=False) for k in FORCE_KEYS]
        model = _read_model(lay, sampler, forces)
    return Networks(problem, *forces, sampler=sampler, seed=seed, effort=effort, info=info, model=model)


def iter_load(path, batch=None):
    """Read a network file a few networks at a time (bounded memory).

    The headers and the small fields are validated first, as by :func:`load`; then
    the forces are decompressed batch by batch, so memory stays bounded whatever
    the number of networks the file holds.

    Parameters
    ----------
    path : str or os.PathLike
    batch : int, optional
        Networks per batch (default: as many as fit in :data:`STREAM_BYTES` of
        forces, at least 1).

    Yields
    ------
    start : int
        Index in the file of the batch's first network.
    networks : Networks
        The batch (at most ``batch`` networks).

    Raises
    ------
    NetworkFileError
        As :func:`load`, possibly after some batches were yielded (corrupt data is
        found only when it is decompressed).
    """
    path = os.fspath(path)
    with _NpzReader(path) as r:
        lay = _Layout(r)
        D, W = lay.shape
        one = 4 * D * W * 8
        if lay.small_bytes + one > MAX_LOAD_BYTES:
            raise r.error(f"one network and its records take {lay.small_bytes + one} bytes, more than the reader's "
                          f"bound of {MAX_LOAD_BYTES} bytes")
        if batch is None:
            batch = max(1, STREAM_BYTES // one)
        batch = max(1, int(batch))
        problem = lay.problem()
        sampler, seed, info, effort = lay.metadata()
        streams = [r.stream_rows(k, lay.n, batch) for k in FORCE_KEYS]
        start = 0
        for blocks in zip(*streams):
            k = len(blocks[0])
            part = {e: v[start:start + k] for e, v in effort.items()}
            yield start, Networks(problem, *(b.astype(float) for b in blocks), sampler=sampler, seed=seed,
                                  model=_read_model(lay, sampler, blocks),
                                  effort=part, info=info)
            start += k
        if start != lay.n:
            raise r.error(f"truncated forces: read {start} of {lay.n} networks")
