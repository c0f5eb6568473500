"""Atomic, unique file writes: a file granlp writes is either complete or absent.

Every file granlp writes (networks, checkpoints, results, reports, figures) goes
through this module:

1. the content is written to a **unique** temporary file created with
   :func:`tempfile.mkstemp` in the target's own directory (so that the final rename
   never crosses a file system, and two writers never share a temporary), named
   ``.<name>.<random>.granlp-tmp`` (hidden, and with no data extension, so that a
   leftover can never be mistaken for data: see :data:`TMP_SUFFIX` and
   :func:`leftover_temporaries`);
2. the file is flushed and ``fsync``-ed, given the permissions a plain ``open``
   would give (or the replaced file's), then renamed over the target with
   :func:`os.replace` (atomic on POSIX and Windows), and the directory is
   ``fsync``-ed so that the rename itself survives a crash;
3. on **any** failure (an exception in the writer, a full disk, ``KeyboardInterrupt``
   from SIGINT, SIGTERM) the temporary is removed and nothing is left behind; the
   target keeps its previous content.  While a write is in progress in the main
   thread, a SIGTERM (or SIGHUP) whose handler is the default one is turned into an
   exception, the temporary is removed, and the signal is then delivered again with
   its default action (the process ends as it would have).  SIGKILL cannot be
   caught: its leftover is recognisable by name and never in the way of a later
   write (every write creates its own unique temporary).

Two processes writing the same path at once each write a complete file; the file at
the path is always one of them, complete.  A target that is a directory, or whose
directory does not exist, is refused with one line (:class:`AtomicWriteError`)
before anything is created.

Examples
--------
Bytes or text through a file object::

    from granlp._atomic import atomic_write

    with atomic_write("result.npz") as fh:           # binary by default
        numpy.savez_compressed(fh, **arrays)
    with atomic_write("summary.json", "w") as fh:    # text
        json.dump(summary, fh)

Helpers for the common cases::

    from granlp._atomic import atomic_savefig, atomic_write_bytes, atomic_write_text

    atomic_write_text("report.md", markdown)
    atomic_write_bytes("blob.bin", data)
    atomic_savefig(fig, "pf.png", dpi=120)           # format from the extension

A library that insists on a file *name* (not a file object) can write to the
temporary path itself::

    from granlp._atomic import atomic_path

    with atomic_path("table.csv") as tmp:            # tmp: str, in the same directory
        frame.to_csv(tmp)
"""

import contextlib
import errno
import os
import signal
import tempfile
import threading

from .errors import GranlpError

__all__ = [
    "AtomicWriteError",
    "TMP_SUFFIX",
    "atomic_write",
    "atomic_path",
    "atomic_write_bytes",
    "atomic_write_text",
    "atomic_savefig",
    "leftover_temporaries",
    "is_temporary",
    "check_target",
]

#: Suffix of every temporary file granlp creates while writing.  A file with this
#: suffix is never data: it is a write in progress, or the leftover of a process
#: killed by SIGKILL (or a power cut) and can be deleted.
TMP_SUFFIX = ".granlp-tmp"

#: Signals turned into a clean-up while a write is in progress (when their handler
#: is the default one).  SIGINT already raises :class:`KeyboardInterrupt`.
_CAUGHT = tuple(getattr(signal, s) for s in ("SIGTERM", "SIGHUP") if hasattr(signal, s))


class AtomicWriteError(GranlpError, OSError):
    """A file could not be written (the message names the file and the reason).

    Nothing is left behind: no temporary, and the target keeps its previous content.
    """

    def __init__(self, message, errno_=None):
        OSError.__init__(self, message)
        self.errno = errno_
        self.message = message

    def __str__(self):
        return self.message


class _Signalled(BaseException):
    """A caught signal, re-delivered with its default action once the temporary is gone."""

    def __init__(self, signum):
        super().__init__(signum)
        self.signum = signum


def _raise_signalled(signum, frame):
    raise _Signalled(signum)


@contextlib.contextmanager
def _signals_as_exceptions():
    """Turn default-handled SIGTERM/SIGHUP into :class:`_Signalled` (main thread only)."""
    installed = {}
    if threading.current_thread() is threading.main_thread():
        for s in _CAUGHT:
            try:
                if signal.getsignal(s) == signal.SIG_DFL:
                    signal.signal(s, _raise_signalled)
                    installed[s] = signal.SIG_DFL
            except (ValueError, OSError):  # not the main interpreter, or unsupported
                pass
    try:
        yield
    except _Signalled as e:
        for s, old in installed.items():
            signal.signal(s, old)
        installed = {}
        signal.raise_signal(e.signum)  # default action: the process ends here
        raise  # pragma: no cover (only reached if the default action returns)
    finally:
        for s, old in installed.items():
            signal.signal(s, old)


def _target(path):
    path = os.fspath(path)
    if isinstance(path, bytes):
        path = os.fsdecode(path)
    if not path:
        raise AtomicWriteError("cannot write a file with an empty name")
    if os.path.isdir(path):
        raise AtomicWriteError(f"{path}: is a directory; give a file name", errno.EISDIR)
    directory = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(directory):
        raise AtomicWriteError(f"{path}: directory {os.path.dirname(path) or '.'} does not exist", errno.ENOENT)
    return path, directory


def check_target(path):
    """Refuse, before any work, a path that a later atomic write could not write.

    Commands that compute for a long time and then save call this first, so that a
    wrong ``--out`` costs one line, not the run.

    Parameters
    ----------
    path : str or os.PathLike
        The file to be written.

    Returns
    -------
    str
        ``path`` as a string.

    Raises
    ------
    AtomicWriteError
        ``path`` is empty or a directory, its directory does not exist, or this
        process may not create files there.
    """
    path, directory = _target(path)
    if not os.access(directory, os.W_OK | os.X_OK):
        raise AtomicWriteError(f"{path}: cannot write in directory {os.path.dirname(path) or '.'} (permission denied)",
                               errno.EACCES)
    return path


def _mode_for(path):
    """Permissions of the replaced file, or those ``open(path, 'w')`` would give."""
    try:
        return os.stat(path).st_mode & 0o7777
    except OSError:
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return 0o666 & ~mask


def _fsync_dir(directory):
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:  # e.g. Windows: directories cannot be opened
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _remove(tmp):
    try:
        os.unlink(tmp)
    except FileNotFoundError:
        pass
    except OSError:  # pragma: no cover
        pass


def _commit(tmp, path, directory):
    try:
        os.chmod(tmp, _mode_for(path))
    except OSError:  # pragma: no cover
        pass
    try:
        os.replace(tmp, path)
    except IsADirectoryError:
        raise AtomicWriteError(f"{path}: is a directory; give a file name", errno.EISDIR) from None
    except OSError as e:
        raise AtomicWriteError(f"{path}: cannot write ({e.strerror or e})", e.errno) from None
    _fsync_dir(directory)


def _mkstemp(path, directory):
    name = os.path.basename(path)
    try:
        return tempfile.mkstemp(prefix=f".{name}.", suffix=TMP_SUFFIX, dir=directory)
    except OSError as e:
        raise AtomicWriteError(f"{path}: cannot write in {directory} ({e.strerror or e})", e.errno) from None


@contextlib.contextmanager
def _replacing(path, named=False):
    """A unique temporary beside ``path``, renamed over it when the block succeeds.

    Yields the temporary's open descriptor, or (``named=True``) its path with the
    descriptor closed.  On any exception, SIGINT or SIGTERM the temporary is removed
    and ``path`` is left as it was; OS errors become one-line :class:`AtomicWriteError`.
    """
    path, directory = _target(path)
    with _signals_as_exceptions():
        tmp = None
        try:
            fd, tmp = _mkstemp(path, directory)
            if named:
                os.close(fd)
                yield tmp
            else:
                yield fd
            _commit(tmp, path, directory)
            tmp = None
        except OSError as e:
            if isinstance(e, AtomicWriteError):
                raise
            raise AtomicWriteError(f"{path}: cannot write ({e.strerror or e})", e.errno) from None
        finally:
            if tmp is not None:
                _remove(tmp)


@contextlib.contextmanager
def atomic_write(path, mode="wb", *, encoding="utf-8", newline=None):
    """Open a unique temporary file that replaces ``path`` when the block succeeds.

    Parameters
    ----------
    path : str or os.PathLike
        The file to (re)place.  Its directory must exist; it must not be a directory.
    mode : {"wb", "w"}
        Binary (default) or text.
    encoding, newline : str, optional
        For text mode (UTF-8 by default).

    Yields
    ------
    file object
        Write the whole content to it.  When the ``with`` block ends without an
        exception, the file is flushed, ``fsync``-ed and renamed over ``path``; on any
        exception (or SIGINT/SIGTERM) it is removed and ``path`` is left as it was.

    Raises
    ------
    AtomicWriteError
        If ``path`` is a directory, its directory does not exist, or the file cannot
        be created, written or renamed (one line naming the file and the reason).
    """
    if mode not in ("wb", "w"):
        raise ValueError(f"mode must be 'wb' or 'w', got {mode!r}")
    with _replacing(path) as fd:
        if mode == "wb":
            fh = os.fdopen(fd, "wb")
        else:
            fh = os.fdopen(fd, "w", encoding=encoding, newline=newline)
        with fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())


@contextlib.contextmanager
def atomic_path(path):
    """A unique temporary *path* that replaces ``path`` when the block succeeds.

    For writers that need a file name rather than a file object.  The temporary ends
    in :data:`TMP_SUFFIX`, not in ``path``'s extension: tell the writer the format
    explicitly if it guesses it from the name.

    Parameters
    ----------
    path : str or os.PathLike

    Yields
    ------
    str
        The temporary file's path (the file exists, empty).  Write it completely
        inside the block; it is fsync-ed and renamed over ``path`` afterwards.

    Raises
    ------
    AtomicWriteError
        As :func:`atomic_write`, and when the writer left no file at the temporary path.
    """
    with _replacing(path, named=True) as tmp:
        yield tmp
        try:
            fd = os.open(tmp, os.O_RDONLY)
        except FileNotFoundError:
            raise AtomicWriteError(f"{os.fspath(path)}: the writer left no file") from None
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def atomic_write_bytes(path, data):
    """Write ``data`` (bytes) atomically to ``path``; returns ``path`` (str)."""
    with atomic_write(path, "wb") as fh:
        fh.write(data)
    return os.fspath(path)


def atomic_write_text(path, text, encoding="utf-8"):
    """Write ``text`` (str) atomically to ``path``; returns ``path`` (str)."""
    with atomic_write(path, "w", encoding=encoding) as fh:
        fh.write(text)
    return os.fspath(path)


def atomic_savefig(fig, path, **kwargs):
    """``fig.savefig(path, **kwargs)``, atomically.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
    path : str or os.PathLike
        The format is taken from its extension (``.png``, ``.pdf``, ``.svg``, ...)
        unless ``format=`` is given.
    **kwargs
        Passed to :meth:`matplotlib.figure.Figure.savefig` (``dpi``, ``bbox_inches``, ...).

    Returns
    -------
    str
        ``path``.
    """
    path = os.fspath(path)
    if "format" not in kwargs:
        ext = os.path.splitext(path)[1].lstrip(".").lower()
        if ext:
            kwargs["format"] = ext
    with atomic_write(path, "wb") as fh:
        fig.savefig(fh, **kwargs)
    return path


def is_temporary(name):
    """True if ``name`` is a temporary (or the leftover of a killed write) of this module."""
    base = os.path.basename(os.fspath(name))
    return base.startswith(".") and base.endswith(TMP_SUFFIX)


def leftover_temporaries(directory="."):
    """Temporaries in ``directory`` (writes in progress, or leftovers of SIGKILL).

    Parameters
    ----------
    directory : str or os.PathLike

    Returns
    -------
    list of str
        Their paths, sorted.  They hold no data and may be deleted once no granlp
        process is writing there.
    """
    directory = os.fspath(directory)
    return sorted(os.path.join(directory, n) for n in os.listdir(directory) if is_temporary(n))
