"""Data safety and hostile input: files are complete or absent, nothing is unpickled,
bad files are refused in one line and bounded memory."""

import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

import granlp as gl
from granlp._atomic import AtomicWriteError, TMP_SUFFIX, atomic_write, atomic_write_text, is_temporary, leftover_temporaries

ENV = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in [os.path.dirname(os.path.dirname(gl.__file__)), os.environ.get("PYTHONPATH")] if p))


def _py(code, *args, **kw):
    """Start ``python -c code`` with this granlp importable."""
    return subprocess.Popen([sys.executable, "-c", textwrap.dedent(code), *map(str, args)], env=ENV,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


# -- atomic writes --------------------------------------------------------------

def test_atomic_write_replaces_whole_file_and_leaves_nothing(tmp_path):
    p = tmp_path / "a.txt"
    atomic_write_text(p, "first")
    with pytest.raises(RuntimeError):
        with atomic_write(p, "w") as fh:
            fh.write("half of the second")
            raise RuntimeError("writer failed")
    assert p.read_text() == "first"
    assert sorted(os.listdir(tmp_path)) == ["a.txt"]


def test_atomic_write_refuses_directory_and_missing_directory(tmp_path):
    d = tmp_path / "adir.npz"
    d.mkdir()
    with pytest.raises(AtomicWriteError, match="is a directory"):
        atomic_write_text(d, "x")
    with pytest.raises(AtomicWriteError, match="does not exist"):
        atomic_write_text(tmp_path / "nodir" / "x.npz", "x")
    assert sorted(os.listdir(tmp_path)) == ["adir.npz"] and not os.listdir(d)


def test_leftover_temporary_is_recognisable_and_not_in_the_way(tmp_path):
    # what a SIGKILL during a write leaves: a hidden name ending in TMP_SUFFIX
    left = tmp_path / f".a.npz.abcdefgh{TMP_SUFFIX}"
    left.write_bytes(b"partial")
    assert is_temporary(left) and not is_temporary(tmp_path / "a.npz")
    atomic_write_text(tmp_path / "a.npz", "data")
    assert (tmp_path / "a.npz").read_text() == "data"
    assert leftover_temporaries(tmp_path) == [str(left)]


_SLOW_WRITER = """
    import sys, time
    from granlp._atomic import atomic_write
    with atomic_write(sys.argv[1]) as fh:
        fh.write(b"x" * 1000)
        fh.flush()
        print("writing", flush=True)
        time.sleep(60)
        fh.write(b"never")
"""


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_during_write_leaves_no_temporary(tmp_path, sig):
    target = tmp_path / "out.npz"
    target.write_bytes(b"previous")
    proc = _py(_SLOW_WRITER, target)
    assert proc.stdout.readline().strip() == "writing"
    assert len(leftover_temporaries(tmp_path)) == 1  # the write in progress
    proc.send_signal(sig)
    proc.communicate(timeout=60)
    assert proc.returncode != 0
    assert leftover_temporaries(tmp_path) == []
    assert target.read_bytes() == b"previous"
