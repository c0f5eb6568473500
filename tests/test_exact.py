"""Tests of the exact sequential sampler."""

import pathlib
import sys

import numpy as np
import pytest

import granlp as gl
from granlp.cli import main
from granlp.equations import TAN, p_interval, vertex_charges
from granlp.errors import BuilderStalledError, InvalidParameterError
from granlp.samplers import get_sampler
from granlp.samplers._propagate import sigma_interval
from granlp.samplers.exact import ExactSampler, WindowLP

sys.path.insert(0, str(pathlib.Path(__file__).parent))
from exact_reference import whole_interval  # noqa: E402

_pint = np.vectorize(p_interval.py_func, otypes=[float, float])


def _starts(seed, D, W):
    rng = np.random.default_rng(seed)
    start = rng.integers(0, W, size=D)
    direction = np.where(rng.random(D) < 0.5, -1, 1)
    return start, direction


def _order(mask_row, start, step):
    W = mask_row.size
    out = []
    i = start - step
    for _ in range(W):
        i = (i + step) % W
        if mask_row[i]:
            out.append(i)
    return out


# -- the one-bead algebra ------------------------------------------------------
@pytest.mark.parametrize("mu,bias", [(0.0, 0.0), (0.2, 0.0), (0.4, 1.275), (0.6, -1.275), (1.2, 0.0)])
def test_sigma_interval_is_where_the_p_interval_is_nonempty(mu, bias):
    slopes = gl.Problem.create(gl.slab(3, 2), mu, bias).slopes
    rng = np.random.default_rng(0)
    for _ in range(200):
        Q1, Q2 = rng.exponential(3.0, size=2) * (rng.random(2) < 0.9)
        w = 1.0 if rng.random() < 0.8 else 0.0
        lo, hi = sigma_interval.py_func(Q1, Q2, w, *slopes)
        span = 4.0 * (Q1 + Q2 + w) + 1.0
        grid = np.linspace(-span, span, 4001)
        q1, q2 = vertex_charges.py_func(Q1, Q2, grid, w)
        plo, phi = _pint(q1, q2, grid, *slopes)
        ok = phi >= plo - 1e-9 * span
        inside = (grid >= lo - 1e-9 * span) & (grid <= hi + 1e-9 * span)
        assert np.array_equal(ok, inside), (Q1, Q2, w, lo, hi)
        if mu == 0.0 and Q1 + Q2 + w > 0:
            assert hi - lo < 1e-12 * span  # frictionless: one Sigma only


# -- K = 1 is exact: brute-force scans ---------------------------------------------
def _bruteforce_layer(problem, forces, z, fixed, n_grid):
    """Feasible grid points of layer z's free p's such that layer z+1 has intervals."""
    g = problem.geometry
    slopes = problem.slopes
    q1, q2, s1, s2 = forces
    cols = np.nonzero(g.mask[z])[0]
    Sg, V1, V2, boxes = {}, {}, {}, {}
    for i in cols:
        if z == 0:
            Q1 = Q2 = 0.5 * g.lid[i]
            S = 0.0
        else:
            a, b = g.upper_left[z, i], g.upper_right[z, i]
            Q1, S1 = (q1[z - 1, a], s1[z - 1, a]) if a >= 0 else (0.0, 0.0)
            Q2, S2 = (q2[z - 1, b], s2[z - 1, b]) if b >= 0 else (0.0, 0.0)
            S = S1 + S2
        V1[i], V2[i] = vertex_charges.py_func(Q1, Q2, S, g.weight)
        Sg[i] = S
        boxes[i] = p_interval.py_func(V1[i], V2[i], S, *slopes)
    free = [i for i in cols if i not in fixed]
    axes = [np.linspace(*boxes[i], n_grid) for i in free]
    mesh = np.meshgrid(*axes, indexing="ij") if axes else []
    P = {i: np.full(mesh[0].shape if axes else (), fixed[i]) for i in fixed}
    P.update({i: m for i, m in zip(free, mesh)})
    ok = np.ones(mesh[0].shape if axes else (), dtype=bool)
    for m in np.nonzero(g.mask[z + 1])[0]:
        a, b = g.upper_left[z + 1, m], g.upper_right[z + 1, m]
        Q1 = V1[a] if a >= 0 else 0.0
        Q2 = V2[b] if b >= 0 else 0.0
        S = 0.0
        if a >= 0:
            S = S + 0.5 * (Sg[a] + P[a])
        if b >= 0:
            S = S + 0.5 * (Sg[b] - P[b])
        v1, v2 = vertex_charges.py_func(Q1, Q2, S, g.weight)
        lo, hi = _pint(v1, v2, S, *slopes)
        ok &= hi >= lo - 1e-12
    return free, P, ok, axes


@pytest.mark.parametrize("geometry,mu,seed", [
    (gl.slab(3, 3), 0.4, 1), (gl.slab(3, 4, lid=2.0), 0.2, 2), (gl.slab(3, 3), 0.6, 3),
    (gl.heap(7), 0.5, 4), (gl.slab(3, 5), 0.3, 5),
])
def test_k1_interval_equals_bruteforce_scan(geometry, mu, seed):
    """Every bead's interval, in visiting order, against a grid scan of its layer."""
    pb = gl.Problem.create(geometry, mu)
    s = ExactSampler(pb, fallback="raise")
    q1, q2, s1, s2, p, plo, phi, eff = s.build(np.random.default_rng(seed))
    D, W = pb.shape
    start, direction = _starts(seed, D, W)
    n_grid = 61
    checked = 0
    for z in range(D - 1):
        order = _order(pb.geometry.mask[z], start[z], direction[z])
        if len(order) > 3:
            n_grid = 25
        fixed = {}
        for i in order:
            free, P, ok, axes = _bruteforce_layer(pb, (q1, q2, s1, s2), z, fixed, n_grid)
            assert ok.any()
            vals = P[i][ok]
            step = axes[free.index(i)][1] - axes[free.index(i)][0]
            span = max(abs(phi[z, i]), abs(plo[z, i]), 1.0)
            # the grid scan is an inner approximation of the interval, within one grid step
            assert vals.min() >= plo[z, i] - 1e-9 * span
            assert vals.max() <= phi[z, i] + 1e-9 * span
            assert vals.min() <= plo[z, i] + 2.5 * step + 1e-9 * span
            assert vals.max() >= phi[z, i] - 2.5 * step - 1e-9 * span
            fixed[i] = p[z, i]
            checked += 1
    assert checked >= 3


def test_k1_is_the_whole_network_interval_for_two_layers():
    """With two layers the one-layer window is the whole remaining network: K=1 = LP."""
    pb = gl.Problem.create(gl.slab(5, 2, lid=1.0), 0.4)
    s = ExactSampler(pb, fallback="raise")
    q1, q2, s1, s2, p, plo, phi, _ = s.build(np.random.default_rng(11))
    start, direction = _starts(11, 2, 5)
    lp = WindowLP(s._form, 0, 1, (q1, q2, s1, s2))
    for i in _order(pb.geometry.mask[0], start[0], direction[0]):
        lo, hi = lp.p_range(0, i)
        assert lo == pytest.approx(plo[0, i], abs=1e-7)
        assert hi == pytest.approx(phi[0, i], abs=1e-7)
        lp.fix(0, i, s1[0, i], s2[0, i])


# -- mu = 0 ------------------------------------------------------------------------
@pytest.mark.parametrize("method,window", [("propagate", 1), ("propagate", 2), ("certify", 1), ("lp", 1)])
def test_frictionless_collapses_every_interval_to_a_point(method, window):
    pb = gl.Problem.create(gl.slab(6, 8, lid=1.0), 0.0)
    s = ExactSampler(pb, method=method, window=window, fallback="raise")
    q1, q2, s1, s2, p, plo, phi, eff = s.build(np.random.default_rng(0))
    scale = pb.geometry.layer_load()[-1]
    assert np.all(np.abs(phi - plo) <= 1e-7 * scale)
    # the frictionless network: s1 = q1 / t, s2 = -q2 / t, the same for any seed
    assert np.allclose(s1, q1 / TAN, atol=1e-7 * scale)
    assert np.allclose(s2, -q2 / TAN, atol=1e-7 * scale)
    assert eff["dead_ends"] == 0


# -- LP-exact reference ---------------------------------------------------------------
def test_k1_propagation_equals_one_layer_lp_and_contains_whole_lp():
    """Same seed, same visiting order: the chain's intervals are the one-layer LP's;
    the whole-network LP's intervals lie inside them and never dead-end."""
    pb = gl.Problem.create(gl.slab(6, 10), 0.4)
    prop = ExactSampler(pb, fallback="raise").build(np.random.default_rng(3))
    lp1 = ExactSampler(pb, method="lp", lp_window=1).build(np.random.default_rng(3))
    scale = pb.geometry.layer_load()[-1]
    assert np.allclose(prop[5], lp1[5], atol=1e-6 * scale)
    assert np.allclose(prop[6], lp1[6], atol=1e-6 * scale)
    whole = ExactSampler(pb, method="lp")
    q1, q2, s1, s2, p, plo, phi, eff = whole.build(np.random.default_rng(4))
    assert eff["dead_ends"] == 0 and eff["fallbacks"] == 0 and eff["lp_calls"] > 0
    assert np.all(phi >= plo)
    gl.verify(whole.draw(4))
    # replay that network's history through a one-layer LP: each whole-network
    # interval lies inside the one-layer interval
    D, W = pb.shape
    start, direction = _starts(4, D, W)
    for z in (0, 4, 8):
        lp = WindowLP(whole._form, z, z + 1, (q1, q2, s1, s2))
        for i in _order(pb.geometry.mask[z], start[z], direction[z]):
            lo, hi = lp.p_range(z, i)
            assert lo <= plo[z, i] + 1e-7 * scale and phi[z, i] <= hi + 1e-7 * scale
            lp.fix(z, i, s1[z, i], s2[z, i])


def test_window_k2_propagation_is_between_k1_and_window_lp():
    pb = gl.Problem.create(gl.slab(5, 6), 0.3)
    k1 = ExactSampler(pb, window=1, fallback="raise")
    k2 = ExactSampler(pb, window=2, fallback="raise")
    try:
        a = k1.build(np.random.default_rng(9))
        b = k2.build(np.random.default_rng(9))
    except BuilderStalledError:
        pytest.skip("this seed dead-ends with the finite window")
    # K = 2 propagation is never looser than K = 1 on the same history: compare the
    # first layer, where the histories coincide
    start, direction = _starts(9, 6, 5)
    i0 = start[0]
    assert b[5][0, i0] >= a[5][0, i0] - 1e-9 and b[6][0, i0] <= a[6][0, i0] + 1e-9
    lp = WindowLP(k2._form, 0, 2, b[:4])
    lo, hi = lp.p_range(0, i0)
    assert lo >= b[5][0, i0] - 1e-7 and hi <= b[6][0, i0] + 1e-7


# -- sampler protocol -----------------------------------------------------------------
def test_registered_seeded_and_checked():
    assert get_sampler("exact") is ExactSampler
    pb = gl.Problem.create(gl.slab(15, 60), 0.4)
    s = ExactSampler(pb)
    a = s.run(3, seed=42)
    b = s.run(3, seed=42)
    c = s.run(3, seed=43)
    assert np.array_equal(a.q1, b.q1) and np.array_equal(a.s2, b.s2)
    assert not np.array_equal(a.q1, c.q1)
    gl.verify(a)
    assert set(a.effort) >= {"draws", "sweeps", "dead_ends", "fallbacks", "undone_layers", "lp_calls"}
    assert np.all(a.effort["draws"] >= pb.n_beads)


def test_heap_and_bias():
    pb = gl.Problem.create(gl.heap(31), 0.2, 1.275)
    nets = ExactSampler(pb).run(2, seed=1)
    gl.verify(nets)


def test_invalid_options():
    pb = gl.Problem.create(gl.slab(4, 4), 0.3)
    for kw in ({"method": "x"}, {"window": 0}, {"fallback": "retry"}, {"lp_window": 0}, {"rtol": 1.0},
               {"fallback_window": 0}, {"window": True}):
        with pytest.raises(InvalidParameterError):
            ExactSampler(pb, **kw)


def test_cli_sample_and_check(tmp_path):
    out = tmp_path / "ex.npz"
    assert main(["sample", "--sampler", "exact", "--width", "15", "--depth", "300", "--mu", "0.6",
                 "--count", "5", "--seed", "3", "--out", str(out)]) == 0
    assert main(["check", str(out)]) == 0
    nets = gl.load(out) if hasattr(gl, "load") else None
    if nets is not None:
        assert np.all(nets.effort["dead_ends"] == 0)


# -- dead ends -------------------------------------------------------------------------
def test_no_dead_end_at_mu_06_seeded_ensemble():
    """1000 networks of 15 x 200 at mu = 0.6: the one-layer window never dead-ends."""
    pb = gl.Problem.create(gl.slab(15, 200), 0.6)
    s = ExactSampler(pb, fallback="raise")
    total = 0
    for child in np.random.SeedSequence(2026).spawn(1000):
        *_, eff = s.build(np.random.default_rng(child))
        total += eff["dead_ends"] + eff["fallbacks"] + eff["undone_layers"]
    assert total == 0
    gl.verify(s.run(20, seed=2026))


def test_dead_end_is_reported_or_repaired():
    """At mu = 0.2 the finite window can dead-end: raise, or repair by the LP fallback."""
    pb = gl.Problem.create(gl.slab(15, 200), 0.2)
    raising = ExactSampler(pb, fallback="raise")
    seeds = np.random.SeedSequence(5).spawn(40)
    dead = None
    for child in seeds:
        try:
            raising.build(np.random.default_rng(child))
        except BuilderStalledError as e:
            dead = child
            assert "dead end" in str(e)
            break
    assert dead is not None, "expected a dead end of the one-layer window at mu = 0.2"
    nets = ExactSampler(pb, fallback="lp").draw(dead)
    eff = {k: v[0] for k, v in nets.effort.items()}
    assert eff["dead_ends"] >= 1 and eff["fallbacks"] == eff["dead_ends"] and eff["lp_calls"] > 0
    assert eff["lp_redraws"] == eff["fallbacks"] and eff["undone_layers"] >= eff["fallbacks"]
    gl.verify(nets)
    nets = ExactSampler(pb, fallback="certify").draw(dead)
    eff = {k: v[0] for k, v in nets.effort.items()}
    assert eff["dead_ends"] >= 1
    assert eff["certified_redraws"] + eff["lp_redraws"] == eff["fallbacks"] and eff["certified_redraws"] >= 1
    gl.verify(nets)
    nets = ExactSampler(pb, fallback="redraw").draw(dead)
    eff = {k: v[0] for k, v in nets.effort.items()}
    assert eff["dead_ends"] >= 1 and eff["redraws"] + eff["lp_redraws"] == eff["fallbacks"]
    gl.verify(nets)


@pytest.mark.slow
@pytest.mark.parametrize("method", ["propagate", "certify"])
@pytest.mark.parametrize("mu", [0.2, 0.4, 0.6])
def test_seeded_ensemble_1000_networks(mu, method):
    """The reference ensemble with the window fallbacks: 1000 networks of 15 x 200, all
    complete and verified.

    The dead ends of the finite window are counted and each one repaired by the
    certify fallback (not exact; the exact fallback has its own test above); at mu = 0.6
    there is none (measured: K = 1 3243 at mu = 0.2, 1320 at mu = 0.4; see
    docs/exact.md for certify).
    """
    pb = gl.Problem.create(gl.slab(15, 200), mu)
    s = ExactSampler(pb, method=method, fallback="certify")
    dead = 0
    for nets in s.sample(1000, seed=2026):
        dead += int(nets.effort["dead_ends"][0])
        assert nets.effort["fallbacks"][0] == nets.effort["dead_ends"][0]
    if mu == 0.6:
        assert dead == 0
    print(f"mu={mu} method={method}: dead ends {dead} in 1000 networks")


def test_replay_reproduces_the_intervals_of_a_draw():
    pb = gl.Problem.create(gl.slab(8, 40), 0.5)
    s = ExactSampler(pb, fallback="raise")
    q1, q2, s1, s2, p, plo, phi, _ = s.build(np.random.default_rng(21))
    start, direction = ExactSampler.visiting_order(np.random.default_rng(21), 40, 8)
    lo, hi, reached = s.replay(p, start, direction)
    assert reached == 40
    assert np.allclose(lo, plo, rtol=0, atol=1e-12 * pb.geometry.layer_load()[-1])
    assert np.allclose(hi, phi, rtol=0, atol=1e-12 * pb.geometry.layer_load()[-1])
    # a history that leaves the window's interval is detected
    bad = p.copy()
    bad[10, start[10]] = phi[10, start[10]] + 1.0
    lo, hi, reached = s.replay(bad, start, direction)
    assert reached == 10


def test_certify_equals_the_two_layer_lp():
    """method='certify': every interval is the exact two-layer window's (LP)."""
    pb = gl.Problem.create(gl.slab(8, 24), 0.3)
    s = ExactSampler(pb, method="certify", fallback="raise")
    q1, q2, s1, s2, p, plo, phi, eff = s.build(np.random.default_rng(8))
    assert eff["certificates"] > 0
    D, W = pb.shape
    start, direction = ExactSampler.visiting_order(np.random.default_rng(8), D, W)
    cz = pb.geometry.layer_load() / W
    for z in range(0, D - 2, 3):
        lp = WindowLP(s._form, z, z + 2, (q1, q2, s1, s2))
        for i in _order(pb.geometry.mask[z], start[z], direction[z]):
            lo, hi = lp.p_range(z, i)
            assert abs(lo - plo[z, i]) <= 1e-6 * cz[z] + 1e-6 * (hi - lo)
            assert abs(hi - phi[z, i]) <= 1e-6 * cz[z] + 1e-6 * (hi - lo)
            lp.fix(z, i, s1[z, i], s2[z, i])
    gl.verify(s.draw(8))


def test_certify_fewer_dead_ends_than_one_layer():
    """Same seeds at mu = 0.2: the two-layer window dead-ends less often than K = 1."""
    pb = gl.Problem.create(gl.slab(15, 120), 0.2)
    counts = {}
    for method in ("propagate", "certify"):
        s = ExactSampler(pb, method=method)
        counts[method] = sum(s.build(np.random.default_rng([4, k]))[-1]["dead_ends"] for k in range(6))
    assert counts["propagate"] >= 3
    assert counts["certify"] < counts["propagate"]


# -- fallback="exact": the whole-network conditional interval, lazily -----------------

def _dead_end_prefix():
    """A seeded 15 x 30 slab under a lid of 100 at mu = 0.2, with a rejected draw.

    Returns the sampler, the network, its visiting order and the rejection
    ``(t, z, i, x)``: draw ``t`` (bead ``(z, i)``, proposal ``x``) was found outside its
    whole-network interval.  The lid makes the top carry the load of a deep layer.
    """
    pb = gl.Problem.create(gl.slab(15, 30, lid=100.0), 0.2)
    s = ExactSampler(pb, fallback="exact")
    ss = np.random.SeedSequence(3).spawn(1)[0]
    net = s.draw(ss)
    assert s.last_rejections, "the seeded network met no dead end"
    start, direction = ExactSampler.visiting_order(ss, 30, 15)
    return pb, s, net, start, direction, s.last_rejections[0]


def test_exact_fallback_rejects_only_draws_outside_the_whole_network_interval():
    pb, s, net, start, direction, (t, z, i, x) = _dead_end_prefix()
    lo, hi = whole_interval(pb, s, net, start, direction, t)
    width = hi - lo
    assert width > 0.1
    # the rejected proposal lies outside the exact interval (by far more than LP round-off)
    assert x < lo - 1e-6 * width or x > hi + 1e-6 * width
    # the kept value lies inside it
    p = net.s1[0][z, i] - net.s2[0][z, i]
    assert lo - 1e-7 * width <= p <= hi + 1e-7 * width
    eff = {k: int(v[0]) for k, v in net.effort.items() if k != "lp_seconds"}
    assert eff["rejections"] == len(s.last_rejections) >= 1
    assert eff["dead_ends"] >= 1 and eff["membership_tests"] + eff["repairs"] >= eff["rejections"]
    assert eff["fallbacks"] == 0 and eff["undone_layers"] == 0


def test_exact_fallback_conditional_law_is_uniform_on_the_exact_interval():
    """Redraw the rest from a prefix whose next bead's window interval is too wide.

    Under the exact sequential measure, draw ``t`` is uniform on its whole-network
    interval ``I`` (Clarabel LP).  2000 completions from the same prefix: every value in
    ``I``, and Kolmogorov-Smirnov against uniform on ``I`` at significance 1e-3
    (seeded).  A sampler drawing uniformly in the window interval would put the
    rejected proposal's side outside ``I``.
    """
    from scipy import stats

    pb, s, net, start, direction, (t, z, i, x) = _dead_end_prefix()
    lo, hi = whole_interval(pb, s, net, start, direction, t)
    vals = np.array([out.s1[0][z, i] - out.s2[0][z, i]
                     for out in (s.complete(net, start, direction, t, ss)
                                 for ss in np.random.SeedSequence(9).spawn(2000))])
    u = (vals - lo) / (hi - lo)
    assert u.min() > -1e-7 and u.max() < 1 + 1e-7
    assert stats.kstest(np.clip(u, 0, 1), "uniform").pvalue > 1e-3
    # and the histogram reaches both ends of I (not confined to a shrunk part of it)
    assert u.min() < 0.01 and u.max() > 0.99


def test_exact_fallback_is_the_default_and_reproducible():
    pb = gl.Problem.create(gl.slab(15, 60, lid=100.0), 0.2)
    s = ExactSampler(pb)
    assert s.fallback == "exact" and ExactSampler(pb, method="certify").fallback == "certify"
    a = s.run(3, seed=5)
    b = ExactSampler(pb).run(3, seed=5)
    assert np.array_equal(a.s1, b.s1) and np.array_equal(a.q2, b.q2)
    assert int(np.sum(a.effort["dead_ends"])) >= 1  # the lazy tests were exercised
    assert np.all(a.effort["fallbacks"] == 0) and np.all(a.effort["undone_layers"] == 0)


def test_exact_fallback_input_errors():
    pb = gl.Problem.create(gl.slab(6, 8), 0.3)
    with pytest.raises(InvalidParameterError, match="fallback='exact' works with method='propagate'"):
        ExactSampler(pb, method="certify", fallback="exact")
    s = ExactSampler(pb)
    net = s.draw(1)
    st, dr = ExactSampler.visiting_order(1, 8, 6)
    for bad in (-1, 48, 2.5, True):
        with pytest.raises(InvalidParameterError, match="t must be an integer"):
            s.complete(net, st, dr, bad)
    with pytest.raises(InvalidParameterError, match="needs fallback='exact'"):
        ExactSampler(pb, fallback="redraw").complete(net, st, dr, 3)
    # keeping everything but the last draw: the last bead is redrawn inside its interval
    out = s.complete(net, st, dr, 47, seed=2)
    assert np.array_equal(out.s1[0][:7], net.s1[0][:7])


@pytest.mark.parametrize("mu,count", [(0.2, 100), (0.4, 100), (0.6, 1000)])
def test_exact_fallback_seeded_ensemble(mu, count):
    """The reference ensemble, default-size part (the 1000-network runs at mu = 0.2, 0.4 are slow).

    15 x 200 slabs: every network complete and verified by the shared checker, no
    fallback that changes the measure and no kept draw undone; the window's dead ends
    are resolved by rejections (at mu = 0.6 there is none).
    """
    pb = gl.Problem.create(gl.slab(15, 200), mu)
    nets = ExactSampler(pb).run(count, seed=2026)
    assert len(nets) == count
    assert np.all(nets.effort["fallbacks"] == 0) and np.all(nets.effort["undone_layers"] == 0)
    assert np.array_equal(nets.effort["rejections"], nets.effort["dead_ends"])
    if mu == 0.6:
        assert int(np.sum(nets.effort["dead_ends"])) == 0


@pytest.mark.slow
@pytest.mark.parametrize("mu", [0.2, 0.4, 0.6])
def test_exact_fallback_seeded_ensemble_1000(mu):
    """The reference ensemble in full: 1000 networks of 15 x 200 by the exact measure."""
    pb = gl.Problem.create(gl.slab(15, 200), mu)
    nets = ExactSampler(pb).run(1000, seed=2026)
    assert len(nets) == 1000
    assert np.all(nets.effort["fallbacks"] == 0) and np.all(nets.effort["undone_layers"] == 0)
    print(f"mu={mu}: window dead ends {int(np.sum(nets.effort['dead_ends']))}, rejections "
          f"{int(np.sum(nets.effort['rejections']))}, whole-network LPs {int(np.sum(nets.effort['lp_whole']))}")


def test_exact_intervals_along_a_history():
    """Whole-network LP intervals along a history contain its p; at mu = 0 they are points."""
    pb = gl.Problem.create(gl.slab(5, 4), 0.3)
    s = ExactSampler(pb)
    ss = np.random.SeedSequence(12).spawn(1)[0]
    net = s.draw(ss)
    st, dr = ExactSampler.visiting_order(ss, 4, 5)
    lo, hi = s.exact_intervals(net, st, dr)
    p = net.s1[0] - net.s2[0]
    tol = 1e-7 * (1 + np.abs(p))
    assert np.all(lo - tol <= p) and np.all(p <= hi + tol)
    assert np.all(hi - lo > 1e-3)  # with friction every interval is open here
    # the top bead drawn first: its interval is the whole polytope's range of its p
    i0 = int(st[0])
    r = gl.LinearProgram(pb).bead_range(0, i0, "p")
    assert lo[0, i0] == pytest.approx(r[0], abs=1e-7) and hi[0, i0] == pytest.approx(r[1], abs=1e-7)
    pb0 = gl.Problem.create(gl.slab(5, 4), 0.0)
    s0 = ExactSampler(pb0)
    net0 = s0.draw(ss)
    lo0, hi0 = s0.exact_intervals(net0, st, dr)
    assert np.allclose(lo0, hi0, atol=1e-7)
    with pytest.raises(InvalidParameterError, match="one network"):
        s.exact_intervals(s.run(2, seed=1), st, dr)
