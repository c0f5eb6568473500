"""Checkpoints and results of an ensemble run: a file that cannot execute code.

A checkpoint (and a saved result, which is a final checkpoint) is a zip archive
(docs/file-format.md, "Ensemble checkpoints and results") holding

- ``meta.json``: the run's data as JSON, every array replaced by a reference to a
  member of ``arrays/``; what it holds is

  - ``signature``: everything that determines the networks and the observables
    (:func:`run_signature`);
  - ``merged``: the number of leading chunks already merged (in chunk order) into
    ``observables`` (their class, configuration, groups and state arrays);
  - ``pending``: results of later chunks that finished out of order (kept, so that
    nothing computed is lost);
  - ``effort``: summed cost records of the merged chunks, ``elapsed`` wall time;

- ``arrays/<k>.npy``: the arrays (numbers, booleans and strings only; never Python
  objects), with each array's sha256 recorded in ``meta.json``;
- ``checksum.sha256``: the sha256 of ``meta.json``.

Reading never unpickles and never builds an object that the file names unless it
is one of a fixed list (granlp's observables, geometry and contact law, NumPy's
``SeedSequence`` and bit generators): :func:`load_checkpoint` reads the array
headers first (bounded, as network files), verifies every checksum, and refuses an
old pickle checkpoint without loading it.  Writing is atomic
(:func:`granlp._atomic.atomic_write`): a kill at any moment leaves either the
previous or the new checkpoint, complete.
"""

import hashlib
import io
import json
import os

import numpy as np

from .._atomic import atomic_write
from .._version import __version__
from ..errors import GranlpError

__all__ = ["CheckpointError", "save_checkpoint", "load_checkpoint", "run_signature", "signature_diff",
           "encode", "decode", "FORMAT", "KIND"]

#: Version of the checkpoint layout (2: zip of JSON and .npy; 1 was a pickle, refused).
FORMAT = 2
#: ``kind`` of a granlp ensemble checkpoint or result.
KIND = "granlp-ensemble"

_META = "meta.json"
_CHECKSUM = "checksum.sha256"
_PICKLE_OPCODES = (b"\x80",)  # PROTO: every pickle since protocol 2 starts with it


class CheckpointError(GranlpError):
    """A checkpoint is unreadable, corrupt, or belongs to a different run than the one asked for."""


# -- the run's identity ---------------------------------------------------------

def _sha256(a):
    return hashlib.sha256(np.ascontiguousarray(a).tobytes()).hexdigest()


def run_signature(sampler, observables, count, seed_record, chunk_size):
    """Everything that determines a run's networks and observables (JSON-able).

    Two runs with the same signature draw the same networks and accumulate them the
    same way, so one may resume the other; a checkpoint whose signature differs is
    refused, naming the fields (:func:`signature_diff`).

    Parameters
    ----------
    sampler : granlp.samplers.Sampler
        Its name, all its options (``sampler.options()``) and its problem: the
        geometry (kind, shape, cyclic, weight, constructor parameters, sha256 of the
        mask, the lid charges and both contact-angle arrays) and the contact law
        (``mu``, ``bias``).
    observables : dict of str -> Observable
        Each one's class, configuration (``config()``: bins, depth range, cuts, ...)
        and number of jackknife groups.
    count : int
        Networks asked for.
    seed_record : dict
        ``{"entropy": ..., "spawn_key": [...]}`` of the root ``SeedSequence``.
    chunk_size : int
        Networks per chunk.

    Returns
    -------
    dict
        Flat keys (``"geometry.angles_sha256"``, ``"sampler.options"``,
        ``"observable.f"``, ...) so that a mismatch names the field, plus
        ``problem`` (geometry kind, shape, ``mu``, ``bias``: what summaries print),
        ``sampler``, ``count``, ``seed``, ``chunk_size`` and ``format``.
    """
    g = sampler.problem.geometry
    law = sampler.problem.law
    sig = {
        "format": FORMAT,
        "sampler": sampler.name,
        "sampler.options": sampler.options(),
        "problem": {"geometry": g.kind, "shape": list(g.mask.shape), "mu": float(law.mu), "bias": float(law.bias)},
        "geometry.kind": g.kind,
        "geometry.shape": list(g.mask.shape),
        "geometry.cyclic": bool(g.cyclic),
        "geometry.weight": float(g.weight),
        "geometry.params": g.params,
        "geometry.mask_sha256": _sha256(g.mask),
        "geometry.lid_sha256": _sha256(np.asarray(g.lid, dtype=float)),
        "geometry.angles_sha256": _sha256(np.stack([np.asarray(g.theta1, dtype=float), np.asarray(g.theta2, dtype=float)])),
        "law.mu": float(law.mu),
        "law.bias": float(law.bias),
        "count": int(count),
        "seed": seed_record,
        "chunk_size": int(chunk_size),
        "observables": sorted(observables),
    }
    for k, o in observables.items():
        sig[f"observable.{k}"] = [type(o).__name__, o.config(), int(o.groups)]
    return json.loads(json.dumps(sig, default=str))


def signature_diff(a, b):
    """The fields in which two signatures differ (sorted; empty if they are equal).

    Parameters
    ----------
    a, b : dict
        Signatures (:func:`run_signature`).

    Returns
    -------
    list of str
    """
    return sorted(k for k in set(a) | set(b) if a.get(k, _MISSING) != b.get(k, _MISSING))


_MISSING = object()


# -- a JSON tree with arrays aside (no pickle) ---------------------------------------

_BIT_GENERATORS = ("PCG64", "PCG64DXSM", "Philox", "SFC64", "MT19937")
_TAGS = ("__array__", "__tuple__", "__dict__", "__scalar__", "__seedseq__", "__generator__", "__observable__",
         "__geometry__", "__law__", "__float__")


def _observable_classes():
    from .. import observables as obs_mod

    return {c.__name__: c for c in (getattr(obs_mod, n) for n in obs_mod.__all__)
            if isinstance(c, type) and issubclass(c, obs_mod.Observable) and c is not obs_mod.Observable}


class _Encoder:
    def __init__(self):
        self.arrays = {}
        self.geometries = {}  # id -> (index, geometry)

    def array(self, a):
        a = np.asarray(a)
        if a.dtype.hasobject or a.dtype.kind not in "biufcUS" or a.dtype.fields is not None:
            raise CheckpointError(f"cannot store an array of dtype {a.dtype} in a checkpoint")
        key = f"a{len(self.arrays)}"
        self.arrays[key] = np.ascontiguousarray(a)
        return {"__array__": key}

    def geometry(self, g):
        ref = self.geometries.get(id(g))
        if ref is None:
            ref = self.geometries[id(g)] = (len(self.geometries), g)
        return {"__geometry__": ref[0]}

    def __call__(self, v):
        from ..contact import ContactLaw
        from ..geometry import Geometry
        from ..observables import Observable

        if v is None or isinstance(v, (bool, str)):
            return v
        if isinstance(v, int):
            return v
        if isinstance(v, float):
            return v if np.isfinite(v) else {"__float__": repr(v)}
        if isinstance(v, np.ndarray):
            return self.array(v)
        if isinstance(v, np.generic):
            if v.dtype.kind not in "biufc":
                return self.array(v)
            return {"__scalar__": [v.dtype.str, self(v.item()) if v.dtype.kind != "c" else [v.real.item(), v.imag.item()]]}
        if isinstance(v, tuple):
            return {"__tuple__": [self(x) for x in v]}
        if isinstance(v, list):
            return [self(x) for x in v]
        if isinstance(v, dict):
            if all(isinstance(k, str) and k not in _TAGS for k in v):
                return {k: self(x) for k, x in v.items()}
            return {"__dict__": [[self(k), self(x)] for k, x in v.items()]}
        if isinstance(v, np.random.SeedSequence):
            return {"__seedseq__": {"entropy": self(v.entropy), "spawn_key": [int(x) for x in v.spawn_key],
                                    "pool_size": int(v.pool_size), "n_children_spawned": int(v.n_children_spawned)}}
        if isinstance(v, np.random.Generator):
            name = type(v.bit_generator).__name__
            if name not in _BIT_GENERATORS:
                raise CheckpointError(f"cannot store a generator with bit generator {name} in a checkpoint")
            return {"__generator__": {"bit_generator": name, "state": self(v.bit_generator.state)}}
        if isinstance(v, Geometry):
            return self.geometry(v)
        if isinstance(v, ContactLaw):
            return {"__law__": [float(v.mu), float(v.bias)]}
        if isinstance(v, Observable):
            cls = type(v).__name__
            if cls not in _observable_classes():
                raise CheckpointError(f"cannot store an observable of type {cls} in a checkpoint")
            return {"__observable__": {
                "class": cls, "config": self(v.config()), "groups": int(v.groups), "state": self(v.state),
                "geometry": self(v.geometry), "law": self(v.law), "next": int(getattr(v, "_next", 0))}}
        raise CheckpointError(f"cannot store a {type(v).__name__} in a checkpoint (not a plain value, array, "
                              "observable or generator)")

    def geometry_table(self):
        out = []
        for _, g in sorted(self.geometries.values(), key=lambda t: t[0]):
            out.append({"kind": g.kind, "mask": self.array(g.mask), "lid": self.array(g.lid), "weight": float(g.weight),
                        "cyclic": bool(g.cyclic), "params": json.loads(json.dumps(g.params, default=str)),
                        "theta1": self.array(g.theta1), "theta2": self.array(g.theta2)})
        return out


def encode(data):
    """Split a tree of plain values, arrays and granlp objects into JSON and arrays.

    Parameters
    ----------
    data : dict
        Values may be None, bool, int, float, str, list, tuple, dict, NumPy arrays
        and scalars (not of object dtype), ``SeedSequence``, ``Generator`` (of a
        NumPy bit generator), :class:`~granlp.Geometry`, :class:`~granlp.ContactLaw`
        and granlp's observables.

    Returns
    -------
    tree : dict
        JSON-able; arrays replaced by ``{"__array__": key}``.
    arrays : dict of str -> numpy.ndarray

    Raises
    ------
    CheckpointError
        For any other type.
    """
    enc = _Encoder()
    tree = enc(data)
    geometries = enc.geometry_table()
    return {"data": tree, "geometries": geometries}, enc.arrays


class _Decoder:
    def __init__(self, arrays, geometries, where):
        self.arrays, self.where = arrays, where
        self.geometries_raw, self.geometries = geometries, {}

    def bad(self, msg):
        return CheckpointError(f"{self.where}: {msg}")

    def geometry(self, k):
        from ..geometry import Geometry

        if not isinstance(k, int) or not 0 <= k < len(self.geometries_raw):
            raise self.bad(f"geometry reference {k!r} out of range")
        if k not in self.geometries:
            raw = self.geometries_raw[k]
            try:
                self.geometries[k] = Geometry(raw["kind"], self(raw["mask"]), self(raw["lid"]), raw["weight"], raw["cyclic"],
                                              raw["params"], self(raw["theta1"]), self(raw["theta2"]))
            except (KeyError, TypeError, ValueError) as e:
                raise self.bad(f"invalid geometry ({e})") from None
        return self.geometries[k]

    def __call__(self, v):
        if isinstance(v, list):
            return [self(x) for x in v]
        if not isinstance(v, dict):
            return v
        if len(v) == 1:
            (tag, x), = v.items()
            if tag in _TAGS:
                return self.tagged(tag, x)
        return {k: self(x) for k, x in v.items()}

    def tagged(self, tag, x):
        if tag == "__array__":
            if x not in self.arrays:
                raise self.bad(f"reference to a missing array {x!r}")
            return self.arrays[x]
        if tag == "__tuple__":
            return tuple(self(y) for y in x)
        if tag == "__dict__":
            return {_hashable(self(k)): self(y) for k, y in x}
        if tag == "__float__":
            if x not in ("inf", "-inf", "nan"):
                raise self.bad(f"invalid float {x!r}")
            return float(x)
        if tag == "__scalar__":
            dt, val = x
            dt = np.dtype(dt)
            if dt.kind not in "biufc":
                raise self.bad(f"invalid scalar dtype {dt}")
            return dt.type(complex(*val) if dt.kind == "c" else self(val))
        if tag == "__seedseq__":
            return np.random.SeedSequence(self(x["entropy"]), spawn_key=tuple(x["spawn_key"]), pool_size=x["pool_size"],
                                          n_children_spawned=x["n_children_spawned"])
        if tag == "__generator__":
            name = x["bit_generator"]
            if name not in _BIT_GENERATORS:
                raise self.bad(f"unknown bit generator {name!r}")
            bg = getattr(np.random, name)()
            bg.state = self(x["state"])
            return np.random.Generator(bg)
        if tag == "__geometry__":
            return self.geometry(x)
        if tag == "__law__":
            from ..contact import ContactLaw

            return ContactLaw(float(x[0]), float(x[1]))
        if tag == "__observable__":
            classes = _observable_classes()
            cls = classes.get(x["class"])
            if cls is None:
                raise self.bad(f"unknown observable class {x['class']!r}")
            config = self(x["config"])
            try:
                o = cls(**config, groups=int(x["groups"]))
            except (TypeError, ValueError) as e:
                raise self.bad(f"invalid {x['class']} configuration {config!r} ({e})") from None
            o.state = self(x["state"])
            o.geometry = self(x["geometry"])
            o.law = self(x["law"])
            o._next = int(x["next"])
            return o
        raise self.bad(f"unknown tag {tag}")  # pragma: no cover


def _hashable(k):
    return tuple(_hashable(x) for x in k) if isinstance(k, list) else k


def decode(tree, arrays, where="checkpoint"):
    """Inverse of :func:`encode` (builds only the types :func:`encode` lists).

    Parameters
    ----------
    tree : dict
        ``{"data": ..., "geometries": [...]}`` as returned by :func:`encode`.
    arrays : dict of str -> numpy.ndarray
    where : str
        Named in error messages.

    Returns
    -------
    The data given to :func:`encode`.
    """
    d = _Decoder(arrays, tree.get("geometries", []), where)
    try:
        return d(tree["data"])
    except CheckpointError:
        raise
    except (KeyError, TypeError, ValueError, IndexError, AttributeError) as e:
        raise CheckpointError(f"{where}: not a valid granlp checkpoint ({type(e).__name__}: {e})") from None


# -- files ------------------------------------------------------------------------------

def _npy(a):
    b = io.BytesIO()
    np.save(b, a, allow_pickle=False)
    return b.getvalue()


def save_checkpoint(path, data):
    """Write ``data`` (a dict, see the module docstring) atomically to ``path``.

    Parameters
    ----------
    path : str or os.PathLike
    data : dict
        Plain values, arrays and granlp objects (:func:`encode`).

    Returns
    -------
    str
        ``path``.

    Raises
    ------
    CheckpointError
        If ``data`` holds a type that cannot be stored.
    granlp._atomic.AtomicWriteError
        If the file cannot be written.
    """
    import zipfile

    path = os.fspath(path)
    tree, arrays = encode(data)
    members = {f"arrays/{k}.npy": _npy(a) for k, a in arrays.items()}
    meta = {"kind": KIND, "format": FORMAT, "granlp": __version__, **tree,
            "sha256": {name: hashlib.sha256(b).hexdigest() for name, b in members.items()}}
    meta_bytes = json.dumps(meta, sort_keys=True, allow_nan=False).encode("utf-8")
    with atomic_write(path) as fh:
        with zipfile.ZipFile(fh, "w", zipfile.ZIP_DEFLATED) as zf:
            zf.writestr(_META, meta_bytes)
            zf.writestr(_CHECKSUM, hashlib.sha256(meta_bytes).hexdigest() + "\n")
            for name, b in members.items():
                zf.writestr(name, b)
    return path


#: Largest ``meta.json`` a checkpoint may have (bytes).
MAX_META_BYTES = 64 * 1024 * 1024


def load_checkpoint(path):
    """Read a checkpoint (or result) written by :func:`save_checkpoint`.

    Nothing is unpickled: an old pickle file is recognised by its first byte and
    refused without being read further.  Array headers are checked before their
    data is decompressed (bounded as network files), and every checksum is verified.

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    dict
        The data given to :func:`save_checkpoint`.

    Raises
    ------
    CheckpointError
        If the file is missing, a pickle, unreadable, corrupt (a checksum differs),
        or not a granlp ensemble checkpoint (one line saying which).
    """
    from ..network import MAX_LOAD_BYTES, _NpzReader, _open_error

    path = os.fspath(path)
    try:
        with open(path, "rb") as fh:
            head = fh.read(4)
    except OSError as e:
        raise _open_error(path, e, "checkpoint or result file", CheckpointError) from None
    if head[:1] in _PICKLE_OPCODES:
        raise CheckpointError(f"{path}: a pickle file (an ensemble checkpoint or result of granlp before format {FORMAT}?): "
                              "refused without reading it, since loading a pickle can run code; rerun the ensemble "
                              "to write a checkpoint in the current format")
    if head != b"PK\x03\x04":
        raise CheckpointError(f"{path}: not a granlp ensemble checkpoint or result (not a zip archive)")
    with _NpzReader(path, error=CheckpointError, what="granlp ensemble checkpoint") as r:
        zf = r.zip
        names = set(zf.namelist())
        for need in (_META, _CHECKSUM):
            if need not in names:
                raise r.error(f"not a granlp ensemble checkpoint (no {need})")
        info = zf.getinfo(_META)
        if info.file_size > MAX_META_BYTES:
            raise r.error(f"{_META} declares {info.file_size} bytes, more than the bound of {MAX_META_BYTES}")
        try:
            meta_bytes = zf.read(_META)
            want = zf.read(_CHECKSUM)[:200].decode("ascii", "replace").strip()
        except Exception as e:  # zlib.error, BadZipFile (CRC), ...
            raise r.error(f"corrupt ({type(e).__name__}: {e})") from None
        if hashlib.sha256(meta_bytes).hexdigest() != want:
            raise r.error(f"corrupt: the checksum of {_META} does not match (the file was altered or damaged)")
        try:
            meta = json.loads(meta_bytes)
        except (UnicodeDecodeError, json.JSONDecodeError) as e:
            raise r.error(f"corrupt {_META} ({e})") from None
        if not isinstance(meta, dict) or meta.get("kind") != KIND:
            raise r.error("not a granlp ensemble checkpoint or result")
        if meta.get("format") != FORMAT:
            raise r.error(f"checkpoint format {meta.get('format')!r}, this granlp reads format {FORMAT}")
        sums = meta.get("sha256", {})
        members = {m: r.members[m] for m in r.members if m.startswith("arrays/")}
        if set(sums) != {m + ".npy" for m in members}:
            raise r.error("corrupt: the arrays do not match the list in meta.json")
        total = sum(m.nbytes for m in members.values())
        if total > MAX_LOAD_BYTES:
            raise r.error(f"its arrays take {total} bytes decompressed, more than the reader's bound of {MAX_LOAD_BYTES}")
        arrays = {}
        for field, m in members.items():
            try:
                raw = zf.read(m.info)
            except Exception as e:
                raise r.error(f"corrupt member {field} ({type(e).__name__}: {e})") from None
            if hashlib.sha256(raw).hexdigest() != sums[field + ".npy"]:
                raise r.error(f"corrupt: the checksum of {field} does not match (the file was altered or damaged)")
            arrays[field[len("arrays/"):]] = r.read(field)
        data = decode(meta, arrays, where=path)
    if not isinstance(data, dict) or "signature" not in data:
        raise CheckpointError(f"{path}: not a granlp ensemble checkpoint (no run signature)")
    data.setdefault("kind", KIND)
    return data
