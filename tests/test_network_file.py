"""The .npz network file of docs/file-format.md: round trip, independent reader, corrupted files."""

import math

import numpy as np
import pytest

import granlp as gl
from granlp.cli import main
from granlp.network import incoming


def independent_check(path):
    """A reader that knows only docs/file-format.md: rebuild what each bead receives and test
    eq. (1) and the contact law, with no granlp code."""
    d = np.load(path, allow_pickle=False)
    q1, q2, s1, s2 = (np.atleast_3d(d[k]) if d[k].ndim == 3 else d[k][None] for k in ("q1", "q2", "s1", "s2"))
    mask, lid, mu, b, w = d["mask"], d["lid"], float(d["mu"]), float(d["bias"]), float(d["weight"])
    cyclic = str(d["geometry"]) == "slab"
    n, D, W = q1.shape
    sn, cs = math.sin(math.pi / 3), math.cos(math.pi / 3)
    clo, chi = 1 - (b + abs(b)) / 2, 1 + (b - abs(b)) / 2
    worst = 0.0
    for k in range(n):
        for z in range(D):
            for i in range(W):
                if not mask[z, i]:
                    continue
                if z == 0:
                    Q1 = Q2 = lid[i] / 2
                    S1 = S2 = 0.0
                else:
                    Q1 = S1 = Q2 = S2 = 0.0
                    if mask[z - 1, i]:
                        Q1, S1 = q1[k, z - 1, i], s1[k, z - 1, i]
                    j = (i + 1) % W if cyclic else i + 1
                    if j < W and mask[z - 1, j]:
                        Q2, S2 = q2[k, z - 1, j], s2[k, z - 1, j]
                a, c, e, f = q1[k, z, i], q2[k, z, i], s1[k, z, i], s2[k, z, i]
                n1, t1, n2, t2 = a * sn + e * cs, -a * cs + e * sn, c * sn - f * cs, c * cs + f * sn
                N1, T1, N2, T2 = Q1 * sn + S1 * cs, -Q1 * cs + S1 * sn, Q2 * sn - S2 * cs, Q2 * cs + S2 * sn
                scale = abs(n1) + abs(n2) + abs(t1) + abs(t2) + abs(N1) + abs(N2) + abs(T1) + abs(T2) + w
                res = [
                    (-N1 - N2 + n1 + n2) * sn + (T1 - T2 - t1 + t2) * cs - w,
                    (-N1 + N2 + n1 - n2) * cs + (-T1 - T2 + t1 + t2) * sn,
                    T1 + T2 + t1 + t2,
                    min(n1, 0), min(n2, 0),
                    min(t1 + mu * clo * n1, 0), min(mu * chi * n1 - t1, 0),
                    min(t2 + mu * chi * n2, 0), min(mu * clo * n2 - t2, 0),
                ]
                worst = max(worst, max(abs(r) for r in res) / scale)
    return worst


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    pb = gl.Problem.create(gl.slab(8, 30, lid=2.0), 0.4, 0.5)
    nets = gl.SequentialBuilder(pb).run(3, seed=11)
    path = nets.save(tmp_path_factory.mktemp("f") / "nets.npz")
    return nets, path


def test_file_has_model_fields(saved):
    _, path = saved
    d = np.load(path)
    for k in ("q1", "q2", "s1", "s2", "mask", "lid", "mu", "bias", "weight", "geometry", "sampler", "seed", "version"):
        assert k in d.files
    assert d["q1"].shape == (3, 30, 8) and d["mask"].dtype == bool and d["lid"].shape == (8,)
    assert str(d["geometry"]) == "slab" and str(d["sampler"]) == "sequential"


def test_round_trip_is_exact(saved):
    nets, path = saved
    back = gl.load(path)
    for k in ("q1", "q2", "s1", "s2"):
        assert np.array_equal(getattr(back, k), getattr(nets, k))
    assert back.law == nets.law and back.seed == nets.seed
    assert np.array_equal(back.effort["draws"], nets.effort["draws"])


def test_independent_reader_accepts_good_and_rejects_tampered(saved, tmp_path):
    nets, path = saved
    assert independent_check(path) < 1e-12
    bad = nets[1]
    bad.q1[0, 10, 3] *= 1.01
    p = bad.save(tmp_path / "bad.npz")
    assert independent_check(p) > 1e-4
    assert not gl.check(p).ok


def test_heap_file_checks_independently(tmp_path):
    nets = gl.SequentialBuilder(gl.Problem.create(gl.heap(22), 0.3)).run(2, seed=2)
    p = nets.save(tmp_path / "heap.npz")
    assert independent_check(p) < 1e-12
    assert gl.check(p).ok


def test_truncated_and_garbage_files_fail(saved, tmp_path, capsys):
    _, path = saved
    raw = open(path, "rb").read()
    trunc = tmp_path / "trunc.npz"
    trunc.write_bytes(raw[: len(raw) // 2])
    with pytest.raises(gl.NetworkFileError, match="not a readable"):
        gl.load(trunc)
    assert main(["check", str(trunc)]) == 1
    assert "FAIL" in capsys.readouterr().out
    garbage = tmp_path / "garbage.npz"
    garbage.write_text("hello")
    assert main(["check", str(garbage)]) == 1
    assert main(["check", str(tmp_path / "missing.npz")]) == 1


def test_missing_field_is_named(saved, tmp_path):
    _, path = saved
    d = dict(np.load(path))
    del d["mu"]
    p = tmp_path / "nomu.npz"
    np.savez(p, **d)
    with pytest.raises(gl.NetworkFileError, match="missing field.*mu"):
        gl.load(p)


def test_wrong_shape_is_refused(saved, tmp_path):
    _, path = saved
    d = dict(np.load(path))
    d["s1"] = d["s1"][:, :-1]
    p = tmp_path / "shape.npz"
    np.savez(p, **d)
    with pytest.raises(gl.NetworkFileError, match="s1 must be a float array"):
        gl.load(p)


@pytest.mark.parametrize("geometry", [gl.slab(7, 9, lid=3.0), gl.heap(15), gl.slab(6, 5, disorder=2.0, disorder_seed=1)],
                         ids=["slab", "heap", "disorder"])
def test_incoming_reads_the_upper_neighbours_bead_by_bead(geometry):
    # Q1, S1 from the upper-left neighbour, Q2, S2 from the upper-right, the lid's load
    # through the top row's centres, nothing from a missing neighbour (docs/file-format.md)
    rng = np.random.default_rng(0)
    D, W = geometry.mask.shape
    q1, q2, s1, s2 = (rng.normal(size=(3, D, W)) for _ in range(4))
    Q1, Q2, S1, S2 = incoming(geometry, q1, q2, s1, s2)
    for z in range(D):
        for i in range(W):
            if z == 0:
                lid = 0.5 * geometry.lid[i] if geometry.mask[0, i] else 0.0
                want = (lid, lid, 0.0, 0.0)
            else:
                l, r = geometry.upper_left[z, i], geometry.upper_right[z, i]
                want = ((q1[:, z - 1, l] if l >= 0 else 0.0), (q2[:, z - 1, r] if r >= 0 else 0.0),
                        (s1[:, z - 1, l] if l >= 0 else 0.0), (s2[:, z - 1, r] if r >= 0 else 0.0))
            for got, w in zip((Q1, Q2, S1, S2), want):
                np.testing.assert_array_equal(got[:, z, i], np.broadcast_to(w, (3,)))
    one = incoming(geometry, q1[1], q2[1], s1[1], s2[1])  # one network, (depth, width)
    for a, b in zip(one, (Q1, Q2, S1, S2)):
        np.testing.assert_array_equal(a, b[1])
