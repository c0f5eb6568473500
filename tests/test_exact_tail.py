"""The exact sampler's exact witnesses: forces recomputed below a prefix from given ``p``."""

import numpy as np

import granlp as gl
from granlp import _kernels as K
from granlp._kernels.exact_tail import transplant
from granlp.samplers.exact import ExactSampler


def _network(geometry, mu, seed):
    pb = gl.Problem.create(geometry, mu)
    net = ExactSampler(pb).draw(seed)
    arrays = [np.array(a[0], dtype=float) for a in (net.q1, net.q2, net.s1, net.s2)]
    return pb, arrays + [arrays[2] - arrays[3]]


def test_transplant_of_a_network_onto_itself_gives_it_back():
    for geometry in (gl.slab(8, 30), gl.slab(8, 30, disorder=5.0, disorder_seed=2)):
        pb, (q1, q2, s1, s2, p) = _network(geometry, 0.4, 3)
        lat = K.lattice(pb, compact=pb.regular)
        work = [a.copy() for a in (q1, q2, s1, s2, p)]
        keep = np.zeros(8, dtype=bool)
        keep[:3] = True
        for a in work:  # everything after the prefix (layer 10, beads 0-2 kept) forgotten
            a[10, 3:] = a[11:] = np.nan
        work[4][10:] = p[10:]
        z, moved = transplant(lat, *work, work[4], 10, 30, keep, 0.0, 1e-6)
        assert (z, moved) == (30, 0)
        for a, b in zip(work, (q1, q2, s1, s2, p)):
            assert np.allclose(a, b, rtol=1e-12, atol=1e-9)


def test_transplant_puts_a_value_inside_its_interval_and_the_result_is_a_network():
    pb, (q1, q2, s1, s2, p) = _network(gl.slab(8, 30), 0.6, 4)
    lat = K.lattice(pb, compact=True)
    work = [a.copy() for a in (q1, q2, s1, s2, p)]
    work[4][20, 5] += 1e3  # far outside its contact law
    z, moved = transplant(lat, *work, work[4], 20, 30, np.zeros(8, dtype=bool), 0.0, 1e-6)
    assert moved >= 1
    if z == 30:  # a complete network: it passes the shared checker
        from granlp.check import check
        from granlp.network import Networks

        rep = check(Networks(pb, *(a[None] for a in work[:4])))
        assert rep.ok, rep
    else:  # an empty interval further down: reported at its layer
        assert 20 < z < 30
