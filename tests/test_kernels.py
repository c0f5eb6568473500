"""The compiled-kernel layer: lattice record, incoming-force lookup, bead physics."""

import numba
import numpy as np
import pytest

import granlp as gl
from granlp import _kernels as K
from granlp import equations as eq

GEOMETRIES = {
    "slab": lambda: gl.slab(7, 5),
    "slab-lid": lambda: gl.slab(6, 4, lid=2.0, overload=(2, 5.0)),
    "heap": lambda: gl.heap(9),
    "disordered": lambda: gl.slab(6, 5, disorder=4.0, disorder_seed=3),
}


def _numpy_incoming(g, q1, q2, s1, s2, lid=True):
    """What every bead receives, written with numpy alone (docs/file-format.md)."""
    D, W = g.mask.shape
    out = np.zeros((4, D, W))
    ul, ur = g.upper_left, g.upper_right
    for z in range(1, D):
        a, b = ul[z], ur[z]
        out[0, z] = np.where(a >= 0, q1[z - 1, np.maximum(a, 0)], 0.0)
        out[1, z] = np.where(b >= 0, q2[z - 1, np.maximum(b, 0)], 0.0)
        out[2, z] = np.where(a >= 0, s1[z - 1, np.maximum(a, 0)], 0.0)
        out[3, z] = np.where(b >= 0, s2[z - 1, np.maximum(b, 0)], 0.0)
    if lid:
        out[0, 0] = out[1, 0] = 0.5 * g.lid
    return out


@numba.njit
def _all_incoming(lat, q1, q2, s1, s2, with_lid):
    mask, ul, ur, lr, ll, cyclic, lid, w, coef, slopes = lat
    D, W = mask.shape
    out = np.zeros((4, D, W))
    for z in range(D):
        for i in range(W):
            if with_lid:
                r = K.incoming(ul, ur, lid, q1, q2, s1, s2, z, i)
            else:
                r = K.received(ul, ur, q1, q2, s1, s2, z, i)
            for k in range(4):
                out[k, z, i] = r[k]
    return out


@pytest.mark.parametrize("name", sorted(GEOMETRIES))
@pytest.mark.parametrize("with_lid", [True, False])
def test_lookup_matches_numpy(name, with_lid):
    g = GEOMETRIES[name]()
    rng = np.random.default_rng(1)
    f = [rng.normal(size=g.mask.shape) for _ in range(4)]
    got = _all_incoming(K.lattice(g), *f, with_lid)
    want = _numpy_incoming(g, *f, lid=with_lid)
    np.testing.assert_array_equal(got, want)
    # the plain-Python call gives the same
    z, i = np.argwhere(g.mask)[-1]
    assert K.incoming.py_func(g.upper_left, g.upper_right, g.lid, *f, z, i) == tuple(want[:, z, i])


def test_lookup_sees_the_lid_and_missing_neighbours():
    g = gl.heap(7, lid=3.0)
    f = [np.ones(g.mask.shape) for _ in range(4)]
    got = _all_incoming(K.lattice(g), *f, True)
    i0 = np.flatnonzero(g.mask[0])[0]
    assert got[0, 0, i0] == got[1, 0, i0] == 1.5 and got[2, 0, i0] == 0.0
    # the left edge of the heap has no upper-left neighbour: nothing comes from there
    z = g.mask.shape[0] - 1
    i = np.flatnonzero((g.upper_left[z] < 0) & (g.upper_right[z] >= 0))[0]
    assert got[0, z, i] == 0.0 and got[2, z, i] == 0.0
    assert got[1, z, i] == 1.0 and got[3, z, i] == 1.0


def test_record_is_cached_frozen_and_complete():
    pb = gl.Problem.create(gl.slab(5, 4), 0.3)
    lat = K.lattice(pb)
    assert K.lattice(pb) is lat
    assert K.lattice(pb, compact=True) is not lat
    assert lat.coef.shape == (4, 5, K.N_COEF) and lat.slopes.shape == (4, 5, 4)
    assert K.lattice(pb, compact=True).coef.shape == (4,)
    lr, ll = pb.geometry.lower_columns()
    np.testing.assert_array_equal(lat.lr, lr)
    np.testing.assert_array_equal(lat.ll, ll)
    assert lat.cyclic is True and lat.w == 1.0
    for a in (lat.mask, lat.ul, lat.ur, lat.lr, lat.ll, lat.lid, lat.coef, lat.slopes):
        assert not a.flags.writeable and a.flags.c_contiguous
    with pytest.raises(ValueError):
        K.lattice(gl.Problem.create(gl.slab(5, 4, disorder=2.0, disorder_seed=1), 0.3), compact=True)
    bare = K.lattice(pb.geometry)
    assert bare.coef.size == 0 and bare.slopes.size == 0


@numba.njit
def _physics(coef, slopes, z, i, inp, p):
    n = inp.shape[0]
    out = np.zeros((n, 8))
    for k in range(n):
        Q1, Q2, S1, S2, w = inp[k, 0], inp[k, 1], inp[k, 2], inp[k, 3], inp[k, 4]
        v1, v2 = K.bead_base(coef, z, i, Q1, Q2, S1, S2, w)
        lo, hi = K.bead_interval(coef, slopes, z, i, v1, v2, S1 + S2)
        lk, hk = K.bead_interval_k(coef, slopes, z, i, v1, v2, S1 + S2)
        out[k, 0], out[k, 1] = K.bead_shift(coef, z, i, v1, v2, p[k])
        out[k, 2], out[k, 3], out[k, 4], out[k, 5] = lo, hi, lk, hk
        out[k, 6], out[k, 7] = v1, v2
    return out


def _random_inputs(rng, n):
    inp = rng.uniform(0.0, 3.0, size=(n, 5))
    inp[:, 2:4] = rng.normal(scale=0.7, size=(n, 2))
    inp[: n // 10, 4] = 0.0
    return inp, rng.normal(size=n)


@pytest.mark.parametrize("mu, disorder", [(0.3, 0.0), (0.6, 0.0), (0.3, 5.0), (1.1, 8.0)])
def test_bead_physics_matches_equations(mu, disorder):
    g = gl.slab(6, 6, disorder=disorder, disorder_seed=4) if disorder else gl.slab(6, 6)
    pb = gl.Problem.create(g, mu)
    lat = K.lattice(pb)
    rng = np.random.default_rng(7)
    inp, p = _random_inputs(rng, 300)
    for z, i in [(0, 0), (3, 2), (5, 5)]:
        got = _physics(lat.coef, lat.slopes, z, i, inp, p)
        c, sl = pb.interval_coefficients[z, i], pb.bead_slopes[z, i]
        for k in range(len(p)):
            Q1, Q2, S1, S2, w = inp[k]
            v1, v2 = eq.vertex_base.py_func(Q1, Q2, S1, S2, w, c[0], c[2], c[3], c[4], c[5])
            assert (got[k, 6], got[k, 7]) == (v1, v2)
            assert (got[k, 0], got[k, 1]) == (v1 + c[1] * p[k], v2 - c[1] * p[k])
            want_k = eq.p_interval_k.py_func(v1, v2, c[1], S1 + S2, *sl)
            assert (got[k, 4], got[k, 5]) == want_k
            if c[6] == c[6]:
                want = eq.p_interval_lin.py_func(v1, v2, c[1], S1 + S2, *c[6:14])
            else:
                want = want_k
            assert (got[k, 2], got[k, 3]) == want
        # the accessors called from plain Python (a kernel's py_func) agree
        Q1, Q2, S1, S2, w = inp[0]
        v = K.bead_base(lat.coef, z, i, Q1, Q2, S1, S2, w)
        assert v == (got[0, 6], got[0, 7])
        assert K.bead_interval(lat.coef, lat.slopes, z, i, *v, S1 + S2) == (got[0, 2], got[0, 3])
        assert K.bead_slopes(lat.slopes, z, i) == tuple(sl)


def test_bead_interval_agrees_with_p_interval_lin_on_random_coefficients():
    rng = np.random.default_rng(11)
    for _ in range(200):
        th = rng.uniform(0.8, 1.3, size=4)
        law = gl.ContactLaw(rng.uniform(0.0, 0.5), rng.uniform(-1.5, 1.5))
        sl = eq.contact_slopes(law, th[2], th[3])
        c = eq.interval_coefficients(sl, eq.vertex_coefficients(*th))
        coef = np.ascontiguousarray(np.broadcast_to(c, (1, 1, c.size)))
        slopes = np.ascontiguousarray(np.broadcast_to(sl, (1, 1, 4)))
        inp, p = _random_inputs(rng, 5)
        got = _physics(coef, slopes, 0, 0, inp, p)
        for k in range(5):
            v1, v2 = got[k, 6], got[k, 7]
            S = inp[k, 2] + inp[k, 3]
            want = (eq.p_interval_lin.py_func(v1, v2, c[1], S, *c[6:14]) if c[6] == c[6]
                    else eq.p_interval_k.py_func(v1, v2, c[1], S, *sl))
            assert (got[k, 2], got[k, 3]) == want


@pytest.mark.parametrize("mu, bias", [(0.0, 0.0), (0.4, 0.0), (0.3, 1.2)])
def test_compact_form_is_the_per_contact_form_bit_for_bit(mu, bias):
    pb = gl.Problem.create(gl.heap(7), mu, bias)
    assert pb.geometry.mask[0, 4] and pb.geometry.mask[2, 2]
    full, compact = K.lattice(pb), K.lattice(pb, compact=True)
    rng = np.random.default_rng(3)
    inp, p = _random_inputs(rng, 400)
    inp[:20, 2:4] = 0.0
    inp[20:40, 2:4] = -0.0
    for z, i in [(0, 4), (2, 2)]:
        a = _physics(full.coef, full.slopes, z, i, inp, p)
        b = _physics(compact.coef, compact.slopes, z, i, inp, p)
        assert a.tobytes() == b.tobytes()
        sl = pb.slopes
        for k in range(0, len(p), 37):
            q1, q2 = eq.vertex_charges.py_func(inp[k, 0], inp[k, 1], inp[k, 2] + inp[k, 3], inp[k, 4])
            assert (b[k, 2], b[k, 3]) == eq.p_interval.py_func(q1, q2, inp[k, 2] + inp[k, 3], *sl)
