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


# -- running the real command line ---------------------------------------------------

def _cli(*argv, cwd=None):
    """``python -m granlp.cli ARGV`` in a child process: (exit code, stdout, stderr)."""
    p = subprocess.run([sys.executable, "-m", "granlp.cli", *map(str, argv)], env=ENV, cwd=cwd,
                       capture_output=True, text=True, timeout=600)
    return p.returncode, p.stdout, p.stderr


def _cli_many(argvs, cwd=None):
    """Several command lines at once (each in its own process); results in order."""
    procs = [subprocess.Popen([sys.executable, "-m", "granlp.cli", *map(str, a)], env=ENV, cwd=cwd,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for a in argvs]
    out = []
    for p in procs:
        o, e = p.communicate(timeout=600)
        out.append((p.returncode, o, e))
    return out


def _one_line(out, err):
    """The whole output of a refusal: one line, no Traceback."""
    text = (out + err).strip()
    assert "Traceback" not in text, text
    assert len(text.splitlines()) == 1, text
    return text


# -- hostile network files -------------------------------------------------------------

def _npz(path, fields, compress=True):
    with open(path, "wb") as fh:
        (np.savez_compressed if compress else np.savez)(fh, **fields)
    return path


def _zip_members(path, members):
    """A zip of raw ``.npy`` members (bytes), for headers np.savez would not write."""
    import zipfile

    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        for k, b in members.items():
            zf.writestr(k + ".npy", b)
    return path


def _npy_bytes(a, allow_pickle=False):
    import io

    b = io.BytesIO()
    np.save(b, a, allow_pickle=allow_pickle)
    return b.getvalue()


@pytest.fixture(scope="module")
def good(tmp_path_factory):
    d = tmp_path_factory.mktemp("files")
    nets = gl.SequentialBuilder(gl.Problem.create(gl.slab(5, 8), 0.3)).run(2, seed=1)
    path = nets.save(d / "ok.npz")
    return d, nets, path


def _hostile_files(d, nets, ok):
    """name -> (path, what the one-line refusal must mention)."""
    import zipfile

    base = nets.to_dict()
    files = {}

    def variant(name, expect, **change):
        f = dict(base)
        f.update(change)
        files[name] = (_npz(d / f"{name}.npz", f), expect)

    variant("info-list", "info must be a JSON object", info=np.str_("[1, 2]"))
    variant("params-json", "params is not valid JSON", params=np.str_("{nope"))
    variant("cyclic-array", "cyclic must be a single bool", cyclic=np.array([True, False]))
    variant("geometry-unknown", "geometry 'blob' is not a known geometry", geometry=np.str_("blob"))
    variant("complex", "complex", q1=base["q1"] + 1j)
    variant("effort-wide", "effort_x must hold one record per network", effort_x=np.zeros((2, 5000)))
    variant("mu-array", "mu must be a real number", mu=np.array([0.3, 0.4]))
    empty = {k: (v[:0] if k in gl.network.FORCE_KEYS or k.startswith("effort_") else v) for k, v in base.items()}
    files["zero-networks"] = (_npz(d / "zero-networks.npz", empty), "holds 0 networks")
    m = {k: _npy_bytes(v) for k, v in base.items()}
    # a header declaring 559 GiB in a 2 KB file
    m_fake = dict(m, q1=m["q1"].replace(b"(2, 8, 5), }", b"(1874000000, 8, 5), }"))
    files["fake-header"] = (_zip_members(d / "fake-header.npz", m_fake), "declares float64 (1874000000, 8, 5)")
    m_obj = dict(m, info=_npy_bytes(np.array([{"a": 1}], dtype=object), allow_pickle=True))
    files["pickled-member"] = (_zip_members(d / "pickled-member.npz", m_obj), "Python objects")
    raw = open(ok, "rb").read()
    files["truncated"] = (d / "truncated.npz", "not a .npz network file")
    files["truncated"][0].write_bytes(raw[: len(raw) // 2])
    # a corrupt deflate stream in the middle of q1's data
    with zipfile.ZipFile(ok) as zf:
        inf = zf.getinfo("q1.npy")
    start = inf.header_offset + 30 + len(inf.filename) + len(inf.extra)
    b = bytearray(raw)
    for j in range(start + inf.compress_size // 2, start + inf.compress_size // 2 + 16):
        b[j] ^= 0xFF
    files["corrupt-deflate"] = (d / "corrupt-deflate.npz", "q1")
    files["corrupt-deflate"][0].write_bytes(bytes(b))
    files["not-a-file"] = (d / "adir.npz", "is a directory")
    files["not-a-file"][0].mkdir()
    files["missing"] = (d / "missing.npz", "no such file")
    return files


def _extra_readers(files, d):
    """``show`` and ``feasible --fix-from`` read files with the same reader: exit 2."""
    return [("show", files["corrupt-deflate"][0], "--out", d / "x.png"),
            ("feasible", "--width", 5, "--depth", 8, "--mu", 0.3, "--fix-from", files["corrupt-deflate"][0],
             "--fix-layers", 2),
            ("show", files["info-list"][0], "--out", d / "y.png"),
            ("show", files["fake-header"][0], "--out", d / "z.png")]


def _assert_refusals(files, d, names, results):
    for name, (rc, out, err) in zip(names, results):
        line = _one_line(out, err)
        assert rc == 1, (name, line)
        assert files[name][1] in line, (name, line)
    for rc, out, err in results[len(names):]:
        line = _one_line(out, err)
        assert rc == 2 and "granlp: error:" in line, line
    assert not any((d / f).exists() for f in ("x.png", "y.png", "z.png"))


def test_hostile_files_one_line_in_process(good, capsys):
    """Every hostile file through the command line's code (in this process: fast)."""
    from granlp.cli import main

    d, nets, ok = good
    (d / "inproc").mkdir()
    files = _hostile_files(d / "inproc", nets, ok)
    names = list(files)
    results = []
    for argv in [("check", files[n][0]) for n in names] + _extra_readers(files, d / "inproc"):
        rc = main([str(a) for a in argv])
        o, e = capsys.readouterr()
        results.append((rc, o, e))
    _assert_refusals(files, d / "inproc", names, results)


@pytest.mark.parametrize("subset", [pytest.param(("fake-header", "corrupt-deflate", "info-list", "cyclic-array"), id="some"),
                                    pytest.param(None, id="all", marks=pytest.mark.slow)])
def test_hostile_files_one_line_subprocess(good, subset):
    """The same through the real ``granlp`` process (all cases: slow)."""
    d, nets, ok = good
    sub = d / ("sub-" + ("some" if subset else "all"))
    sub.mkdir()
    files = _hostile_files(sub, nets, ok)
    names = list(subset or files)
    extra = _extra_readers(files, sub)
    res = _cli_many([("check", files[n][0]) for n in names] + (extra if subset is None else extra[:2]))
    _assert_refusals(files, sub, names, res)


def test_corrupt_data_refused_in_api(good):
    d, nets, ok = good
    (d / "api").mkdir()
    files = _hostile_files(d / "api", nets, ok)
    for name, (path, expect) in files.items():
        with pytest.raises(gl.NetworkFileError) as e:
            gl.load(path)
        assert expect in str(e.value), (name, str(e.value))
        with pytest.raises(gl.NetworkFileError):
            gl.check(path)


def test_load_bound_refuses_before_decompressing(good):
    d, nets, ok = good
    with pytest.raises(gl.NetworkFileError, match="more than the reader's bound of 100 bytes"):
        gl.load(ok, max_bytes=100)
    assert len(gl.load(ok)) == 2


def test_decompression_bomb_checked_in_bounded_memory(tmp_path, monkeypatch):
    """Many all-zero networks (weightless beads, no lid: valid) compress about 1000:1;
    check streams them, so memory stays far below the decompressed size."""
    import tracemalloc

    p = gl.Problem.create(gl.slab(5, 8, weight=0.0), 0.3)
    n = 10000
    monkeypatch.setattr(gl.network, "STREAM_BYTES", 1 << 16)
    z = np.zeros((n, 8, 5))
    path = gl.Networks(p, z, z, z, z, sampler="sequential").save(tmp_path / "bomb.npz")
    del z
    decompressed = 4 * n * 8 * 5 * 8
    assert os.path.getsize(path) < decompressed / 100
    tracemalloc.start()
    try:
        rep = gl.check(path)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert rep.ok and rep.n_networks == n
    assert peak < decompressed / 4, peak


def test_streamed_check_matches_in_memory_check(good, monkeypatch):
    d, nets, ok = good
    bad = gl.Networks(nets.problem, nets.q1.copy(), nets.q2, nets.s1, nets.s2, sampler=nets.sampler)
    bad.q1[1, 3, 2] += 1e-3
    path = bad.save(d / "bad.npz")
    monkeypatch.setattr(gl.network, "STREAM_BYTES", 1)  # one network per batch
    streamed = gl.check(path)
    whole = gl.check(bad)
    assert not streamed.ok and streamed.worst == whole.worst
    assert list(streamed.bad_networks) == list(whole.bad_networks) == [1]
    assert streamed.n_violations == whole.n_violations


# -- Networks API ---------------------------------------------------------------------

def test_networks_indexing(good):
    _, nets, _ = good
    three = gl.Networks.concatenate([nets, nets[0]])
    assert len(three) == 3
    np.testing.assert_array_equal(three[-1].q1, three[2].q1)
    np.testing.assert_array_equal(three[-3].q1, three[0].q1)
    for k in (3, 5, -4):
        with pytest.raises(IndexError, match="out of range"):
            three[k]
    assert len(three[[0, 2]]) == 2 and len(three[np.array([True, False, True])]) == 2
    assert len(three[1:]) == 2


def test_networks_refuse_complex_forces(good):
    _, nets, _ = good
    with pytest.raises(gl.InvalidParameterError, match="complex"):
        gl.Networks(nets.problem, nets.q1 + 1j, nets.q2, nets.s1, nets.s2)


def test_concatenate_refuses_different_samplers(good):
    _, nets, _ = good
    other = gl.Networks(nets.problem, nets.q1, nets.q2, nets.s1, nets.s2, sampler="exact")
    with pytest.raises(ValueError, match="different samplers"):
        gl.Networks.concatenate([nets, other])


def test_save_refuses_zero_networks(good, tmp_path):
    _, nets, _ = good
    with pytest.raises(gl.InvalidParameterError, match="0 networks"):
        nets[2:].save(tmp_path / "empty.npz")
    assert not os.listdir(tmp_path)


# -- ensemble checkpoints and results --------------------------------------------------

_ENS = ("ensemble", "--width", 5, "--depth", 10, "--mu", 0.3, "--count", 8, "--seed", 1, "--workers", 1,
        "--no-progress", "--observables", "f,sigma", "--chunk-size", 2)


def _evil_pickle(path, marker):
    """A pickle whose loading would create ``marker``."""
    import pickle

    class Evil:
        def __reduce__(self):
            return (open, (str(marker), "w"))

    path.write_bytes(pickle.dumps({"kind": "granlp-ensemble", "x": Evil()}))
    return path


def _flip(src, dst, frac=0.5, bit=1):
    b = bytearray(src.read_bytes())
    b[int(len(b) * frac)] ^= bit
    dst.write_bytes(bytes(b))
    return dst


def test_checkpoint_cli_refusals(tmp_path, capsys):
    """Changed piling, a missing --disorder, other observables, flipped bits, pickles:
    one line, exit 2; the same command resumes (a complete run: nothing to do).  The
    main cases in child processes, the others through the same code in this process."""
    from granlp.cli import main

    run = tmp_path / "run.npz"
    rc, out, err = _cli(*_ENS, "--disorder", 2, "--disorder-seed", 1, "--out", run)
    assert rc == 0, err
    marker = tmp_path / "PWNED"
    evil = _evil_pickle(tmp_path / "evil.pkl", marker)
    evil2 = _evil_pickle(tmp_path / "evil2.pkl", marker)
    flip = _flip(run, tmp_path / "flip.npz")
    flip2 = _flip(run, tmp_path / "flip2.npz", frac=0.9, bit=0x10)
    same = (*_ENS, "--disorder", 2, "--disorder-seed", 1)
    in_child = [
        ((*_ENS, "--disorder", 2, "--disorder-seed", 2, "--out", run, "--resume"), "geometry.angles_sha256"),
        ((*same, "--out", flip, "--resume"), "flip.npz"),
        (("ensemble", "--mu", 0.3, "--summary", evil), "pickle"),
        ((*_ENS, "--out", evil2, "--resume"), "pickle"),
    ]
    in_process = [
        ((*_ENS, "--out", run, "--resume"), "geometry.angles_sha256"),
        ((*same, "--observables", "f", "--out", run, "--resume"), "observable"),
        (("ensemble", "--mu", 0.3, "--summary", flip2), "flip2.npz"),
    ]
    res = _cli_many([c for c, _ in in_child] + [(*same, "--out", run, "--resume")])
    for argv in in_process:
        rc = main([str(a) for a in argv[0]])
        res.insert(len(res) - 1, (rc, *capsys.readouterr()))
    for (argv, expect), (rc, out, err) in zip(in_child + in_process, res):
        line = _one_line(out, err)
        assert rc == 2 and expect in line, (argv, line)
    assert not marker.exists()
    assert res[-1][0] == 0, res[-1]
    assert main(["ensemble", "--mu", "0.3", "--summary", str(run)]) == 0 and "8/8 networks" in capsys.readouterr()[0]
    assert leftover_temporaries(tmp_path) == []


def test_pickle_refused_without_loading(tmp_path):
    from granlp.ensemble import CheckpointError, load_checkpoint
    from granlp.ensemble.runner import load_result

    marker = tmp_path / "created-by-unpickling"
    evil = _evil_pickle(tmp_path / "old.pkl", marker)
    for f in (load_checkpoint, load_result):
        with pytest.raises(CheckpointError, match="pickle"):
            f(evil)
    assert not marker.exists()


def _small_run(tmp_path, **kw):
    from granlp.ensemble import run_ensemble
    from granlp.observables import ChargeDistribution, ChargeFluctuations, CollectionProfile

    problem = gl.Problem.create(gl.slab(5, 10, disorder=kw.pop("disorder", 2.0), disorder_seed=kw.pop("dseed", 1)), 0.3)
    obs = {"f": ChargeDistribution(), "sigma": ChargeFluctuations(), "beta": CollectionProfile(cut=kw.pop("cut", 0.1))}
    return run_ensemble(gl.SequentialBuilder(problem, **kw), obs, 8, seed=1, workers=1, chunk_size=2, progress=False,
                        checkpoint=tmp_path / "ck.npz", resume=True)


def test_signature_names_the_field(tmp_path):
    from granlp.ensemble import CheckpointError

    ref = _small_run(tmp_path)
    again = _small_run(tmp_path)  # resumes a complete run: same result
    np.testing.assert_array_equal(ref["f"].state["counts"], again["f"].state["counts"])
    for kw, field in (({"dseed": 2}, "geometry.angles_sha256"), ({"disorder": 0.0}, "geometry.angles_sha256"),
                      ({"cut": 0.2}, "observable.beta"), ({"schedule": "literal"}, "sampler.options")):
        with pytest.raises(CheckpointError, match=field.replace(".", r"\.")):
            _small_run(tmp_path, **kw)


def test_checkpoint_roundtrip_and_checksum(tmp_path):
    from granlp.ensemble import CheckpointError, load_checkpoint, save_checkpoint

    rng = np.random.default_rng(5)
    rng.random(3)
    data = {"signature": {"count": 3}, "t": (1, np.int64(2), 2.5, float("nan")), "ss": np.random.SeedSequence(7, spawn_key=(1,)),
            "rng": rng, "pending": {3: {"a": np.arange(4.0)}}, "s": "x"}
    p = save_checkpoint(tmp_path / "c.npz", data)
    back = load_checkpoint(p)
    assert back["t"][:3] == (1, 2, 2.5) and type(back["t"][1]) is np.int64 and np.isnan(back["t"][3])
    assert back["rng"].random() == rng.random()
    assert back["ss"].spawn_key == (1,) and back["ss"].entropy == 7
    np.testing.assert_array_equal(back["pending"][3]["a"], np.arange(4.0))
    with pytest.raises(CheckpointError, match="cannot store"):
        save_checkpoint(tmp_path / "d.npz", {"signature": {}, "f": lambda: 0})
    assert sorted(os.listdir(tmp_path)) == ["c.npz"]
    # an array altered with a consistent zip CRC is caught by the checksum
    import zipfile

    with zipfile.ZipFile(p) as zf:
        members = {n: zf.read(n) for n in zf.namelist()}
    name = next(n for n in members if n.startswith("arrays/"))
    b = bytearray(members[name])
    b[-1] ^= 1
    members[name] = bytes(b)
    with zipfile.ZipFile(tmp_path / "e.npz", "w") as zf:
        for n, v in members.items():
            zf.writestr(n, v)
    with pytest.raises(CheckpointError, match="checksum"):
        load_checkpoint(tmp_path / "e.npz")


# -- writers racing, interrupted saves, output paths ------------------------------------

_SAVER = """
    import sys
    import numpy as np
    import granlp as gl
    from granlp.network import Networks
    seed, path = int(sys.argv[1]), sys.argv[2]
    p = gl.Problem.create(gl.slab(15, 400), 0.0)
    nets = gl.SequentialBuilder(p).run(1, seed=seed)
    big = Networks.concatenate([nets] * 20)
    print("ready", flush=True)
    for _ in range(8):
        big.save(path)
"""


def test_two_writers_race_each_file_complete(tmp_path):
    target = tmp_path / "same.npz"
    procs = [_py(_SAVER, s, target) for s in (1, 2)]
    for p in procs:
        assert p.stdout.readline().strip() == "ready"
    for p in procs:
        out, err = p.communicate(timeout=600)
        assert p.returncode == 0, err
    rep = gl.check(target)
    assert rep.ok and rep.n_networks == 20
    assert sorted(os.listdir(tmp_path)) == ["same.npz"]


def test_out_is_a_directory_one_line_nothing_left(tmp_path):
    """Refused before any drawing: a run of minutes (whose progress bar would show
    after 2 s) ends at once with one line."""
    d = tmp_path / "adir.npz"
    d.mkdir()
    rc, out, err = _cli("sample", "--width", 15, "--depth", 2000, "--count", 500, "--mu", 0.3, "--seed", 1,
                        "--out", d)
    line = _one_line(out, err)
    assert rc == 2 and "is a directory" in line
    assert sorted(os.listdir(tmp_path)) == ["adir.npz"] and not os.listdir(d)


@pytest.mark.slow
def test_two_cli_samplers_race(tmp_path):
    """Two ``granlp sample --out same.npz`` at once: both complete files, one wins."""
    res = _cli_many([("sample", "--width", 15, "--depth", 3000, "--count", 3, "--mu", 0.3, "--seed", s, "--out", "same.npz",
                      "--no-progress") for s in (1, 2)], cwd=tmp_path)
    for rc, out, err in res:
        assert rc == 0 or len((out + err).strip().splitlines()) == 1, (out, err)
    assert any(rc == 0 for rc, _, _ in res)
    assert gl.check(tmp_path / "same.npz").ok
    assert leftover_temporaries(tmp_path) == []


@pytest.mark.slow
def test_sigint_during_cli_save_leaves_nothing(tmp_path):
    argv = ["sample", "--width", 15, "--depth", 3000, "--count", 12, "--mu", 0.0, "--seed", 1, "--out", "big.npz",
            "--no-progress"]
    proc = subprocess.Popen([sys.executable, "-m", "granlp.cli", *map(str, argv)], env=ENV, cwd=tmp_path,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    seen = False
    while proc.poll() is None:
        if leftover_temporaries(tmp_path):
            proc.send_signal(signal.SIGINT)
            seen = True
            break
        time.sleep(0.002)
    out, err = proc.communicate(timeout=600)
    if not seen:
        pytest.skip("the save finished before the signal could be sent")
    assert proc.returncode == 130 and "Traceback" not in err
    assert os.listdir(tmp_path) == []


# -- random damage: check exits 0 or 1, never raises, bounded memory ------------------------

from hypothesis import HealthCheck, given, settings, strategies as st  # noqa: E402


@pytest.fixture(scope="module")
def good_bytes(good):
    return open(good[2], "rb").read()


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_random_damage_check_exits_0_or_1(good_bytes, tmp_path, data):
    import contextlib
    import io
    import tracemalloc

    from granlp.cli import main

    b = bytearray(good_bytes)
    if data.draw(st.booleans(), label="truncate"):
        b = b[: data.draw(st.integers(0, len(b) - 1), label="length")]
    else:
        for _ in range(data.draw(st.integers(1, 4), label="flips")):
            j = data.draw(st.integers(0, len(b) - 1), label="byte")
            b[j] ^= 1 << data.draw(st.integers(0, 7), label="bit")
    path = tmp_path / "damaged.npz"
    path.write_bytes(bytes(b))
    out, err = io.StringIO(), io.StringIO()
    tracemalloc.start()
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            rc = main(["check", str(path)])
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert rc in (0, 1), (rc, out.getvalue(), err.getvalue())
    assert len((out.getvalue() + err.getvalue()).strip().splitlines()) == 1
    assert peak < 32 * 2 ** 20, peak


def test_python_api_refuses_what_the_command_line_refuses():
    """The checks of the command line hold for the Python API too: a NaN tolerance
    (which would pass every network), a negative worker count, a fractional count,
    and negative or off-piling bead indices of the LP."""
    pb = gl.Problem.create(gl.slab(4, 5), 0.4)
    nets = gl.SequentialBuilder(pb).run(1, seed=1)
    for kw in ({"rtol": float("nan")}, {"rtol": float("inf")}, {"rtol": 1.0}, {"atol": -1.0},
               {"atol": float("nan")}):
        with pytest.raises(gl.InvalidParameterError):
            gl.check(nets, **kw)
    assert gl.check(nets, rtol=0.5).ok
    from granlp.observables import ChargeDistribution

    for kw in ({"workers": -1}, {"workers": 0}, {"workers": 1.5}, {"chunk_size": 2.5}, {"batch": 0},
               {"max_in_flight": 0}, {"checkpoint_every": float("nan")}):
        with pytest.raises(gl.InvalidParameterError):
            gl.run_ensemble(gl.SequentialBuilder(pb), [ChargeDistribution()], 2, seed=1, progress=False, **kw)
    with pytest.raises(gl.InvalidParameterError, match="count"):
        gl.run_ensemble(gl.SequentialBuilder(pb), [ChargeDistribution()], 2.7, seed=1, progress=False, workers=1)
    lp = gl.LinearProgram(pb)
    for z, i in ((-1, 0), (0, -1), (5, 0), (0, 4)):
        with pytest.raises(gl.InvalidParameterError):
            lp.require_charge(z, i, at_least=1.0)
    with pytest.raises(gl.InvalidParameterError, match="no bead at layer 0, column 0"):
        gl.LinearProgram(gl.Problem.create(gl.heap(5), 0.4)).require_charge(0, 0, at_least=1.0)
    assert lp.require_charge(4, 3, at_least=1.0) == 0
