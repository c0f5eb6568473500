"""Force networks: the per-bead arrays, derived quantities, and the ``.npz`` file.

A :class:`Networks` holds one or many networks of the same :class:`~granlp.Problem`
as arrays of shape ``(n_networks, depth, width)``.  Conventions are those of
MODEL.md and :mod:`granlp.equations`.
"""

import json
import os
import zipfile

import numpy as np

from ._atomic import atomic_write
from ._version import __version__
from .contact import ContactLaw
from .equations import contact_stress, normal_tangential, stress
from .errors import InvalidParameterError, NetworkFileError
from .geometry import Geometry
from .problem import Problem

__all__ = ["Networks", "incoming", "cascade", "load", "FORCE_KEYS"]

#: The per-bead unknowns, in the order used everywhere.
FORCE_KEYS = ("q1", "q2", "s1", "s2")


def incoming(geometry, q1, q2, s1, s2):
    """What each bead receives from above: ``Q1, Q2, S1, S2`` (MODEL.md).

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
    out = []
    for a, cols, is_q in ((q1, ul, True), (q2, ur, True), (s1, ul, False), (s2, ur, False)):
        a = np.asarray(a, dtype=float)
        res = np.zeros_like(a)
        c = np.where(cols[1:] >= 0, cols[1:], 0)
        prev = a[..., :-1, :]
        got = np.take_along_axis(prev, np.broadcast_to(c, prev.shape), axis=-1)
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
    """

    def __init__(self, problem, q1, q2, s1, s2, sampler="unknown", seed=None, effort=None, info=None):
        if not isinstance(problem, Problem):
            raise TypeError("problem must be a granlp.Problem")
        arrays = []
        for name, a in zip(FORCE_KEYS, (q1, q2, s1, s2)):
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
        if isinstance(k, (int, np.integer)):
            k = slice(int(k), int(k) + 1 if int(k) != -1 else None)
        return Networks(
            self.problem,
            self.q1[k], self.q2[k], self.s1[k], self.s2[k],
            self.sampler, self.seed, {e: v[k] for e, v in self.effort.items()}, self.info,
        )

    def __iter__(self):
        for k in range(len(self)):
            yield self[k]

    def __repr__(self):
        return f"<Networks: {len(self)} x {self.problem!r}, sampler={self.sampler!r}>"

    @classmethod
    def concatenate(cls, parts):
        """Join several :class:`Networks` of the same problem and sampler."""
        parts = list(parts)
        if not parts:
            raise ValueError("nothing to concatenate")
        first = parts[0]
        for p in parts[1:]:
            if p.problem is not first.problem and not _same_problem(p.problem, first.problem):
                raise ValueError("cannot concatenate networks of different problems")
        keys = set(first.effort)
        effort = {k: np.concatenate([p.effort[k] for p in parts]) for k in keys if all(k in p.effort for p in parts)}
        return cls(
            first.problem,
            *(np.concatenate([getattr(p, k) for p in parts]) for k in FORCE_KEYS),
            sampler=first.sampler, seed=first.seed, effort=effort, info=first.info,
        )

    @property
    def geometry(self):
        return self.problem.geometry

    @property
    def law(self):
        return self.problem.law

    # -- derived quantities ----------------------------------------------
    def incoming(self):
        """``Q1, Q2, S1, S2`` received by each bead (see :func:`incoming`)."""
        return incoming(self.geometry, self.q1, self.q2, self.s1, self.s2)

    def contacts(self):
        """``n1, t1, n2, t2`` of each bead's lower contacts (compression positive).

        Each contact with its own angle (``geometry.theta1``, ``theta2``)."""
        trig = self.geometry.contact_trig()
        return normal_tangential(self.q1, self.q2, self.s1, self.s2, trig[2], trig[3])

    def incoming_contacts(self):
        """``N1, T1, N2, T2``: the upper contacts' normal and tangential forces.

        With the upper contacts' angles (:meth:`granlp.Geometry.contact_angles`)."""
        trig = self.geometry.contact_trig()
        return normal_tangential(*self.incoming(), trig[0], trig[1])

    @property
    def charge(self):
        """Vertical charge ``C = q1 + q2`` passed down by each bead (eq. 2)."""
        return self.q1 + self.q2

    def layer_mean_charge(self):
        """``<C(z)>``: mean charge over the existing beads of each layer, shape (n, depth)."""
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
        """Redistribution fractions ``q~1 = q1/C``, ``q~2 = q2/C`` (NaN where C = 0)."""
        C = self.charge
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(C > 0, self.q1 / C, np.nan), np.where(C > 0, self.q2 / C, np.nan)

    def beta(self):
        """Collection parameter ``beta = (q2 - q1)/(Q2 - Q1)`` (NaN where Q1 = Q2)."""
        Q1, Q2, _, _ = self.incoming()
        d = Q2 - Q1
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(d != 0, (self.q2 - self.q1) / d, np.nan)

    def stress(self, definition="eq15"):
        """Stress at each bead from the forces it receives: ``sxx, szz, sxz``.

        Parameters
        ----------
        definition : {"eq15", "contact"}
            ``"eq15"`` (default): the paper's eq. (15) with MODEL.md's ``N, T``
            (:func:`granlp.equations.stress`; the 60 degree formula); ``"contact"``:
            the contact (Love-Weber) stress of the two received forces with each
            contact's own angle (:func:`granlp.equations.contact_stress`), which
            equals eq. (15) without friction and differs in the sign of the
            tangential terms with it.
        """
        if definition == "eq15":
            return stress(*self.incoming_contacts())
        if definition == "contact":
            trig = self.geometry.contact_trig()
            return contact_stress(*self.incoming(), trig[0], trig[1])
        raise InvalidParameterError(f"definition must be 'eq15' or 'contact', got {definition!r}")

    # -- files -------------------------------------------------------------
    def to_dict(self):
        """The ``.npz`` content of MODEL.md as a dict of arrays."""
        g = self.geometry
        d = {k: getattr(self, k) for k in FORCE_KEYS}
        d.update(
            mask=g.mask, lid=g.lid, theta1=g.theta1, theta2=g.theta2,
            mu=np.float64(self.law.mu), bias=np.float64(self.law.bias), weight=np.float64(g.weight),
            geometry=np.str_(g.kind), cyclic=np.bool_(g.cyclic), sampler=np.str_(self.sampler),
            seed=np.str_(json.dumps(self.seed)),
            version=np.str_(__version__),
            params=np.str_(json.dumps(g.params, default=str)),
            info=np.str_(json.dumps(self.info, default=str)),
        )
        for k, v in self.effort.items():
            d[f"effort_{k}"] = np.asarray(v)
        return d

    def save(self, path):
        """Write the networks to a ``.npz`` file (MODEL.md format, compressed).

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
        data = self.to_dict()
        with atomic_write(path) as fh:
            np.savez_compressed(fh, **data)
        return path

    @classmethod
    def load(cls, path):
        """Read a network file; raises :class:`NetworkFileError` if it is not valid."""
        return load(path)


def _read_seed(field):
    """The ``seed`` field: a JSON string (granlp) or a plain number (other tools)."""
    if field is None:
        return None
    if field.dtype.kind in "iu":
        return field.tolist()
    try:
        return json.loads(str(field))
    except json.JSONDecodeError:
        return str(field)


def _same_problem(a, b):
    return (
        a.law == b.law and a.geometry.kind == b.geometry.kind and a.geometry.cyclic == b.geometry.cyclic
        and np.array_equal(a.geometry.mask, b.geometry.mask) and np.array_equal(a.geometry.lid, b.geometry.lid)
        and a.geometry.weight == b.geometry.weight
        and np.array_equal(a.geometry.theta1, b.geometry.theta1) and np.array_equal(a.geometry.theta2, b.geometry.theta2)
    )


_REQUIRED = ("q1", "q2", "s1", "s2", "mask", "lid", "mu", "bias", "weight", "geometry", "sampler")


def load(path):
    """Read a ``.npz`` network file written by granlp or any tool following MODEL.md.

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    Networks

    Raises
    ------
    NetworkFileError
        If the file is missing, unreadable, truncated, lacks a required field, or its
        fields have the wrong shapes or values.
    """
    path = os.fspath(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except FileNotFoundError:
        raise NetworkFileError(f"{path}: no such file") from None
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, KeyError) as e:
        raise NetworkFileError(f"{path}: not a readable .npz network file ({type(e).__name__}: {e})") from None
    missing = [k for k in _REQUIRED if k not in data]
    if missing:
        raise NetworkFileError(f"{path}: missing field(s) {', '.join(missing)} (MODEL.md network file)")
    mask = data["mask"]
    if mask.ndim != 2 or mask.dtype != bool:
        raise NetworkFileError(f"{path}: mask must be a 2-D bool array, got {mask.dtype} {mask.shape}")
    kind = str(data["geometry"])
    cyclic = bool(data["cyclic"]) if "cyclic" in data else kind == "slab"
    try:
        params = json.loads(str(data["params"])) if "params" in data else {}
        info = json.loads(str(data["info"])) if "info" in data else {}
    except json.JSONDecodeError as e:
        raise NetworkFileError(f"{path}: params/info are not valid JSON ({e})") from None
    angles = []
    for k in ("theta1", "theta2"):
        # optional (docs/disorder.md): a file without the contact angles means 60 degrees
        a = data.get(k)
        if a is not None and (a.shape != mask.shape or not np.issubdtype(a.dtype, np.floating)):
            raise NetworkFileError(f"{path}: {k} must be a float array of shape {mask.shape}, got {a.dtype} {a.shape}")
        angles.append(a)
    try:
        geometry = Geometry(kind, mask, data["lid"], float(data["weight"]), cyclic, params, *angles)
        law = ContactLaw(float(data["mu"]), float(data["bias"]))
    except (ValueError, TypeError) as e:
        raise NetworkFileError(f"{path}: invalid model parameters: {e}") from None
    forces = []
    for k in FORCE_KEYS:
        a = data[k]
        if a.ndim == 2:
            a = a[None]
        if a.ndim != 3 or a.shape[1:] != mask.shape or not np.issubdtype(a.dtype, np.floating):
            raise NetworkFileError(f"{path}: {k} must be a float array of shape (n, {mask.shape[0]}, {mask.shape[1]}), got {a.dtype} {data[k].shape}")
        forces.append(a)
    if len({a.shape for a in forces}) != 1:
        raise NetworkFileError(f"{path}: q1, q2, s1, s2 differ in shape")
    seed = _read_seed(data.get("seed"))
    effort = {k[len("effort_"):]: v for k, v in data.items() if k.startswith("effort_")}
    n = forces[0].shape[0]
    effort = {k: v for k, v in effort.items() if v.shape[:1] == (n,)}
    return Networks(Problem(geometry, law), *forces, sampler=str(data["sampler"]), seed=seed, effort=effort, info=info)
