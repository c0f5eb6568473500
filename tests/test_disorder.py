"""Geometric disorder: per-contact angles (docs/disorder.md).

The independent reference here is plain vector mechanics: each contact force as a
2-D vector applied at the contact point of a disc of radius 1/2, the contact's unit
normal from its angle, and the force and torque sums computed with cross products;
none of it uses granlp.equations.
"""

import math

import numpy as np
import pytest

import granlp as gl
import granlp.equations as eq
from granlp.errors import InvalidParameterError
from granlp.geometry import THETA0
from granlp.lp import LinearProgram


def _mechanics(q1, q2, s1, s2, Q1, Q2, S1, S2, w, mu, angles):
    """Elementwise: relative |force|, |torque| residual and smallest Coulomb/normal margin."""
    tu1, tu2, t1, t2 = angles
    # unit vectors from the bead's centre to its contacts
    d1 = np.stack([np.cos(t1), -np.sin(t1)])       # lower-right
    d2 = np.stack([-np.cos(t2), -np.sin(t2)])      # lower-left
    du1 = np.stack([-np.cos(tu1), np.sin(tu1)])    # upper-left (minus the neighbour's lower-right)
    du2 = np.stack([np.cos(tu2), np.sin(tu2)])     # upper-right
    # forces acting on the bead: reactions of the lower beads, actions of the upper ones, weight
    f1 = np.stack([-np.asarray(s1), q1])
    f2 = np.stack([-np.asarray(s2), q2])
    fu1 = np.stack([S1, -np.asarray(Q1)])
    fu2 = np.stack([S2, -np.asarray(Q2)])
    F = f1 + f2 + fu1 + fu2
    F[1] -= w
    M = sum(0.5 * (r[0] * f[1] - r[1] * f[0]) for r, f in ((d1, f1), (d2, f2), (du1, fu1), (du2, fu2)))
    scale = sum(np.hypot(*f) for f in (f1, f2, fu1, fu2)) + w + 1e-300
    margins = []
    for f, d in ((f1, d1), (f2, d2)):
        fe = -f  # exerted on the lower bead: normal along d (compression), tangential the rest
        n = fe[0] * d[0] + fe[1] * d[1]
        t = np.abs(fe[0] * d[1] - fe[1] * d[0])
        margins += [(mu * n - t) / scale, n / scale]
    return np.hypot(*F) / scale, np.abs(M) / scale, np.minimum.reduce(margins)


def _vector_mechanics(nets, mu, k=0):
    """Worst residuals of network ``k`` from first principles (x right, y up, radius 1/2)."""
    g = nets.geometry
    own = [getattr(nets, a)[k] for a in ("q1", "q2", "s1", "s2")]
    inc = [a[k] for a in nets.incoming()]
    rf, rm, mg = _mechanics(*own, *inc, g.weight, mu, g.contact_angles())
    m = g.mask
    return rf[m].max(), rm[m].max(), mg[m].min()


def test_regular_coefficients_are_the_60_degree_ones_bit_for_bit():
    own, inc = eq.equilibrium_tables(THETA0, THETA0, THETA0, THETA0)
    T = eq.TAN
    assert np.array_equal(own[2], [1.0, -1.0, -T, -T]) and np.array_equal(inc[2], [1.0, -1.0, -T, -T])
    assert np.array_equal(own[:2], [[0, 0, 1, 1], [1, 1, 0, 0]])
    assert np.array_equal(eq.vertex_coefficients(*[THETA0] * 4), [T, 0, 0, 0, 0, 0])
    law = gl.ContactLaw(0.4, 0.5)
    assert np.array_equal(eq.contact_slopes(law, THETA0, THETA0), eq.cone_slopes(law))
    rng = np.random.default_rng(3)
    for _ in range(200):
        Q1, Q2 = rng.uniform(0, 3, 2)
        S1, S2 = rng.uniform(-1, 1, 2)
        a = eq.vertex_charges.py_func(Q1, Q2, S1 + S2, 1.0)
        b = eq.vertex_base.py_func(Q1, Q2, S1, S2, 1.0, T, 0.0, 0.0, 0.0, 0.0)
        assert a == b
        sl = eq.cone_slopes(law)
        ref = eq.p_interval.py_func(*a, S1 + S2, *sl)
        assert eq.p_interval_k.py_func(*a, 0.0, S1 + S2, *sl) == ref
        ic = eq.interval_coefficients(sl, np.array([T, 0, 0, 0, 0, 0.0]))
        assert not np.isnan(ic[6])
        assert eq.p_interval_lin.py_func(*a, 0.0, S1 + S2, *ic[6:]) == ref


@pytest.mark.parametrize("mu", [0.0, 0.3, 0.8])
def test_vertex_equations_with_random_angles_are_vector_mechanics(mu):
    """q(p) from vertex_coefficients, p in p_interval_k: equilibrium and the law hold; outside it fails."""
    rng = np.random.default_rng(11)
    law = gl.ContactLaw(mu)
    for _ in range(300):
        th = THETA0 + np.radians(rng.uniform(-8, 8, 4))
        tu1, tu2, t1, t2 = th
        Q1, Q2 = rng.uniform(0.2, 2, 2)
        # incoming forces inside the upper contacts' cones (any real upstream network)
        m1, m2 = rng.uniform(-mu, mu, 2)
        S1 = eq.g(m1, math.tan(tu1)) * Q1
        S2 = -eq.g(-m2, math.tan(tu2)) * Q2
        w = rng.uniform(0, 1)
        c = eq.vertex_coefficients(tu1, tu2, t1, t2)
        sl = eq.contact_slopes(law, t1, t2)
        v1, v2 = eq.vertex_base.py_func(Q1, Q2, S1, S2, w, c[0], c[2], c[3], c[4], c[5])
        lo, hi = eq.p_interval_k.py_func(v1, v2, c[1], S1 + S2, *sl)
        ic = eq.interval_coefficients(sl, c)
        assert not np.isnan(ic[6])
        lo2, hi2 = eq.p_interval_lin.py_func(v1, v2, c[1], S1 + S2, *ic[6:])
        assert np.allclose([lo2, hi2], [lo, hi], rtol=1e-12, atol=1e-12)
        if hi < lo:
            continue  # e.g. at mu = 0 a contact would have to pull (q < 0): no solution
        if mu == 0:
            assert abs(hi - lo) < 1e-12 * (Q1 + Q2 + 1)  # frictionless: a single point
        for p, inside in ((lo, True), (0.5 * (lo + hi), True), (hi, True),
                          (lo - 1e-3, False), (hi + 1e-3, False)):
            q1, q2 = v1 + c[1] * p, v2 - c[1] * p
            s1, s2 = eq.vertex_split.py_func(S1 + S2, p)
            rf, rm, mg = _mechanics(q1, q2, s1, s2, Q1, Q2, S1, S2, w, mu, th)
            assert rf < 1e-12 and rm < 1e-12  # equilibrium holds for every p (q depends on p)
            if inside:
                assert mg > -1e-12
            else:
                assert mg < -1e-7  # off the interval (at mu = 0: off the point) the law is broken


@pytest.fixture(scope="module")
def disordered():
    return gl.slab(8, 40, disorder=5, disorder_seed=4)


def test_angles_are_drawn_once_per_piling_and_shared(disordered):
    g = disordered
    d = np.degrees(np.concatenate([g.theta1.ravel(), g.theta2.ravel()]))
    assert d.min() >= 55 and d.max() <= 65 and d.std() > 2
    again = gl.slab(8, 40, disorder=5, disorder_seed=4)
    assert np.array_equal(again.theta1, g.theta1) and np.array_equal(again.theta2, g.theta2)
    assert not np.array_equal(gl.slab(8, 40, disorder=5, disorder_seed=5).theta1, g.theta1)
    tu1, tu2, _, _ = g.contact_angles()
    # the upper-left contact of (z, i) is the lower-right contact of (z-1, i) (cyclic slab)
    assert np.array_equal(tu1[1:], g.theta1[:-1])
    assert np.array_equal(tu2[1:], np.roll(g.theta2[:-1], -1, axis=1))
    assert not g.regular and gl.slab(8, 40).regular


@pytest.mark.parametrize("mu", [0.3, 0.6])
def test_builder_networks_pass_vector_mechanics(disordered, mu):
    nets = gl.SequentialBuilder(gl.Problem.create(disordered, mu)).run(3, seed=2)
    for k in range(3):
        rf, rm, margin = _vector_mechanics(nets, mu, k)
        assert rf < 1e-12 and rm < 1e-12 and margin > -1e-12
    # and they really use the angles: the same forces violate the regular lattice's torque
    reg = gl.Networks(gl.Problem.create(gl.slab(8, 40), mu), nets.q1, nets.q2, nets.s1, nets.s2)
    assert not gl.check(reg).ok


def test_lp_vertex_networks_pass_vector_mechanics(disordered):
    nets = gl.VertexSampler(gl.Problem.create(disordered, 0.3)).run(2, seed=5)
    for k in range(2):
        rf, rm, margin = _vector_mechanics(nets, 0.3, k)
        assert rf < 1e-10 and rm < 1e-10 and margin > -1e-10


def test_frictionless_disordered_piling_has_exactly_one_network():
    """mu = 0: the builder's intervals are points, the LP's min = max for every variable, and the
    network is not the straight-line one of the regular lattice (forces mix)."""
    g = gl.slab(5, 6, disorder=5, disorder_seed=1)
    pb = gl.Problem.create(g, 0.0)
    nets = gl.SequentialBuilder(pb).run(2, seed=3)
    assert gl.check(nets).ok
    np.testing.assert_allclose(nets.q1[0], nets.q1[1], rtol=1e-12, atol=1e-12)
    # builder intervals, recomputed bead by bead
    Q1, Q2, S1, S2 = (a[0] for a in nets.incoming())
    c = pb.vertex_coefficients
    sl = pb.bead_slopes
    for z in range(g.depth):
        for i in range(g.width):
            v1, v2 = eq.vertex_base.py_func(Q1[z, i], Q2[z, i], S1[z, i], S2[z, i], 1.0, *c[z, i, [0, 2, 3, 4, 5]])
            lo, hi = eq.p_interval_k.py_func(v1, v2, c[z, i, 1], S1[z, i] + S2[z, i], *sl[z, i])
            assert abs(hi - lo) <= 1e-12 * (Q1[z, i] + Q2[z, i] + 1)
    lp = LinearProgram(pb)
    for z in range(g.depth):
        for i in range(g.width):
            for var in ("q1", "q2", "s1", "s2"):
                lo, hi = lp.bead_range(z, i, var)
                ref = getattr(nets, var)[0, z, i]
                assert abs(hi - lo) <= 1e-8 * (1 + z), (z, i, var, lo, hi)
                assert abs(lo - ref) <= 1e-8 * (1 + z)
    # forces mix: q1 differs from the straight-line Q1 + w/2 somewhere
    assert np.max(np.abs(nets.q1[0] - (Q1 + 0.5))) > 1e-3
    # the regular frictionless lattice is the straight-line network
    reg = gl.SequentialBuilder(gl.Problem.create(gl.slab(5, 6), 0.0)).run(1, seed=3)
    Qr = reg.incoming()[0][0]
    np.testing.assert_allclose(reg.q1[0], Qr + 0.5, atol=1e-12)


def test_zero_disorder_is_the_regular_lattice_bit_for_bit():
    a = gl.slab(15, 80)
    b = gl.slab(15, 80, disorder=0, disorder_seed=9)
    assert b.regular and np.all(b.theta1 == math.pi / 3)
    for mu in (0.0, 0.4):
        na = gl.SequentialBuilder(gl.Problem.create(a, mu)).run(3, seed=7)
        nb = gl.SequentialBuilder(gl.Problem.create(b, mu)).run(3, seed=7)
        for k in ("q1", "q2", "s1", "s2"):
            assert np.array_equal(getattr(na, k), getattr(nb, k))
    pa = gl.Problem.create(a, 0.4)
    assert np.array_equal(pa.bead_slopes, np.broadcast_to(pa.slopes, pa.bead_slopes.shape))
    h = gl.heap(31, disorder=0)
    assert h.regular


def test_checker_rejects_a_tampered_disordered_network(disordered):
    nets = gl.SequentialBuilder(gl.Problem.create(disordered, 0.4)).run(2, seed=1)
    assert gl.check(nets).ok
    bad = gl.Networks(nets.problem, nets.q1.copy(), nets.q2, nets.s1, nets.s2)
    bad.q1[1, 20, 3] *= 1 + 1e-6
    rep = gl.check(bad)
    assert not rep.ok and list(rep.bad_networks) == [1]
    # the angles of another piling do not fit
    other = gl.slab(8, 40, disorder=5, disorder_seed=99)
    assert not gl.check(gl.Networks(gl.Problem.create(other, 0.4), nets.q1, nets.q2, nets.s1, nets.s2)).ok


def test_mu_at_or_above_tan_of_the_flattest_contact_is_refused():
    g = gl.slab(6, 10, disorder=10, disorder_seed=0)
    lim = math.tan(g.theta_min)
    assert lim < math.sqrt(3)
    with pytest.raises(InvalidParameterError, match="tan"):
        gl.Problem.create(g, lim)
    with pytest.raises(InvalidParameterError, match="tan"):
        gl.Problem.create(g, 0.5 * (lim + math.sqrt(3)))
    gl.Problem.create(g, 0.99 * lim)
    with pytest.raises(InvalidParameterError):
        gl.slab(4, 4, disorder=45)
    with pytest.raises(InvalidParameterError):
        gl.slab(4, 4, disorder=-1)


def test_file_round_trip_with_angles_and_old_files_mean_60_degrees(tmp_path, disordered):
    nets = gl.SequentialBuilder(gl.Problem.create(disordered, 0.3)).run(2, seed=1)
    path = nets.save(tmp_path / "d.npz")
    back = gl.load(path)
    assert np.array_equal(back.geometry.theta1, disordered.theta1)
    assert np.array_equal(back.geometry.theta2, disordered.theta2)
    assert gl.check(path).ok
    # a file of another tool, without the angles: 60 degrees
    reg = gl.SequentialBuilder(gl.Problem.create(gl.slab(6, 10), 0.3)).run(1, seed=1)
    d = reg.to_dict()
    del d["theta1"], d["theta2"]
    np.savez(tmp_path / "old.npz", **d)
    old = gl.load(tmp_path / "old.npz")
    assert old.geometry.regular and gl.check(old).ok
    # the disordered forces without their angles fail the check
    d = nets.to_dict()
    del d["theta1"], d["theta2"]
    np.savez(tmp_path / "stripped.npz", **d)
    assert not gl.check(tmp_path / "stripped.npz").ok


def test_exact_sampler_certificates_refuse_per_contact_angles(disordered):
    # the two-layer certificates and K >= 2 assume 60 degrees
    pb = gl.Problem.create(disordered, 0.3)
    for kw in ({"method": "certify"}, {"fallback": "certify"}, {"window": 2}):
        with pytest.raises(InvalidParameterError, match="not yet supported for per-contact angles"):
            gl.ExactSampler(pb, **kw)


def test_exact_sampler_propagation_on_a_disordered_piling():
    """Two-variable-inequality window (outer bound) + exact fallback with per-contact angles.

    Every network verified; the same seed gives the same networks; at mu = 0 the unique
    network; along each history the proposal interval contains the whole-network
    interval (LP) of every bead, and the positions u = (p - lo)/(hi - lo) in the
    whole-network intervals are uniform (KS at significance 1e-3; seeded).
    """
    from scipy import stats

    from granlp.samplers.exact import ExactSampler

    g = gl.slab(6, 6, disorder=5.0, disorder_seed=2)
    pb0 = gl.Problem.create(g, 0.0)
    nets = ExactSampler(pb0).run(2, seed=1)
    ref = gl.SequentialBuilder(pb0).run(1, seed=0)
    assert np.allclose(nets.q1, ref.q1, atol=1e-9) and np.allclose(nets.s2, ref.s2, atol=1e-9)
    pb = gl.Problem.create(g, 0.3)
    s = ExactSampler(pb, record_intervals=True)
    us = []
    for ss in np.random.SeedSequence(6).spawn(25):
        net = s.draw(ss)
        jl, jh = s.last_intervals
        start, direction = ExactSampler.visiting_order(ss, 6, 6)
        lo, hi = s.exact_intervals(net, start, direction)
        tol = 1e-7 * (1 + np.abs(hi))
        assert np.all(jl <= lo + tol) and np.all(jh >= hi - tol)
        p = net.s1[0] - net.s2[0]
        us.append(((p - lo) / (hi - lo)).ravel())
    u = np.concatenate(us)
    assert u.min() > -1e-6 and u.max() < 1 + 1e-6
    assert stats.kstest(np.clip(u, 0, 1), "uniform").pvalue > 1e-3
    a = ExactSampler(pb).run(2, seed=9)
    b = ExactSampler(pb).run(2, seed=9)
    assert np.array_equal(a.s1, b.s1)


def test_exact_sampler_disordered_slab_with_dead_ends():
    """A deeper disordered slab where the window dead-ends: resolved by rejections."""
    from granlp.samplers.exact import ExactSampler

    g = gl.slab(15, 40, lid=100.0, disorder=3.0, disorder_seed=1)
    nets = ExactSampler(gl.Problem.create(g, 0.2)).run(6, seed=3)
    assert int(np.sum(nets.effort["dead_ends"])) >= 1
    assert np.array_equal(nets.effort["rejections"], nets.effort["dead_ends"])
    assert np.all(nets.effort["fallbacks"] == 0)


def test_exact_sampler_lp_method_on_a_disordered_piling():
    """LP-exact intervals with per-contact angles: verified networks, the unique
    frictionless one at mu = 0, and intervals equal to an independent LP (Clarabel)."""
    from granlp.samplers.exact import ExactSampler

    g = gl.slab(5, 5, disorder=5.0, disorder_seed=2)
    pb0 = gl.Problem.create(g, 0.0)
    nets = ExactSampler(pb0, method="lp").run(2, seed=1)  # verified by the sampler
    ref = gl.SequentialBuilder(pb0).run(1, seed=0)
    for k in ("q1", "q2", "s1", "s2"):
        assert np.allclose(getattr(nets, k), getattr(ref, k), atol=1e-9)
    pb = gl.Problem.create(g, 0.3)
    s = ExactSampler(pb, method="lp", record_intervals=True)
    ss = np.random.SeedSequence(4)
    net = s.draw(ss)
    plo, phi = s.last_intervals
    start, direction = ExactSampler.visiting_order(ss, 5, 5)
    orders, _ = s._orders(start, direction)
    p = net.s1[0] - net.s2[0]
    assert np.all(plo - 1e-9 <= p) and np.all(p <= phi + 1e-9)
    assert np.all(phi - plo > 1e-3)
    for z in (0, 2, 4):
        for kk in (0, 3):
            i = orders[z][kk]
            fixed = np.zeros(pb.shape, dtype=bool)
            fixed[:z] = True
            fixed[z, orders[z][:kk]] = True
            lp = gl.LinearProgram(pb, backend="clarabel")
            lp.fix_beads(fixed, (net.q1[0], net.q2[0], net.s1[0], net.s2[0]))
            lo, hi = lp.bead_range(z, i, "p")
            assert plo[z, i] == pytest.approx(lo, abs=1e-6) and phi[z, i] == pytest.approx(hi, abs=1e-6)


def test_cli_disorder(tmp_path):
    from granlp.cli import main

    out = tmp_path / "s.npz"
    assert main(["sample", "--sampler", "sequential", "--disorder", "3", "--disorder-seed", "2", "--width", "6",
                 "--depth", "20", "--mu", "0.3", "--count", "2", "--out", str(out)]) == 0
    nets = gl.load(out)
    assert not nets.geometry.regular
    assert np.array_equal(nets.geometry.theta1, gl.slab(6, 20, disorder=3, disorder_seed=2).theta1)
    assert main(["check", str(out)]) == 0
    assert main(["feasible", "--disorder", "3", "--width", "6", "--depth", "10", "--mu", "0.3"]) == 0
    assert main(["envelope", "--disorder", "3", "--width", "5", "--depth", "6", "--mu", "0.3",
                 "--out", str(tmp_path / "e.npz")]) == 0
    assert main(["sample", "--sampler", "exact", "--disorder", "3", "--width", "6", "--depth", "10",
                 "--mu", "0.3", "--count", "2", "--out", str(tmp_path / "x.npz")]) == 0
    assert main(["check", str(tmp_path / "x.npz")]) == 0
    assert main(["sample", "--sampler", "exact", "--method", "certify", "--disorder", "3", "--width", "6",
                 "--depth", "10", "--mu", "0.3", "--count", "1", "--out", str(tmp_path / "y.npz")]) == 2


def test_frictionless_disordered_piling_can_have_no_network():
    """mu = 0, d = 5: the unique frictionless solution soon needs a pulling contact.

    The builder stalls (its intervals are points: backtracking cannot help) and the
    LP proves it with a verified Farkas certificate."""
    pb = gl.Problem.create(gl.slab(15, 120, disorder=5, disorder_seed=0), 0.0)
    with pytest.raises(gl.BuilderStalledError):
        gl.SequentialBuilder(pb, max_draws=20 * pb.n_beads).run(1, seed=0)
    res = LinearProgram(pb).feasible(raise_on_error=False)
    assert res.status == "infeasible" and res.certificate.check.ok
    # at mu = 0.3 the same piling has networks
    assert gl.check(gl.SequentialBuilder(gl.Problem.create(pb.geometry, 0.3)).run(1, seed=0)).ok


def test_lp_vertex_falls_back_to_highs_for_the_same_objective(disordered, monkeypatch):
    """When the Clarabel optimum misses the checker, the same objective goes to HiGHS (same vertex)."""
    pb = gl.Problem.create(disordered, 0.3)
    ref = gl.VertexSampler(pb, backend="highs").run(1, seed=8)
    s = gl.VertexSampler(pb)

    def failing(*a, **k):
        raise gl.errors.SolverError("forced", "forced")

    monkeypatch.setattr(s.lp, "solve", failing)
    nets = s.run(1, seed=8)
    assert nets.effort["fallback"][0] == 1 and gl.check(nets).ok
    np.testing.assert_allclose(nets.q1, ref.q1, rtol=1e-9, atol=1e-9)


def test_feasible_refuses_fixing_layers_from_a_piling_with_other_angles(tmp_path, capsys):
    from granlp.cli import main

    out = tmp_path / "d.npz"
    base = ["--width", "8", "--depth", "12", "--mu", "0.4"]
    assert main(["sample", *base, "--disorder", "3", "--disorder-seed", "5", "--count", "1", "--seed", "1",
                 "--out", str(out)]) == 0
    capsys.readouterr()
    assert main(["feasible", *base, "--fix-from", str(out), "--fix-layers", "4"]) == 2
    assert "contact angles" in capsys.readouterr().err
    assert main(["feasible", *base, "--disorder", "3", "--disorder-seed", "5", "--fix-from", str(out),
                 "--fix-layers", "4"]) == 0
