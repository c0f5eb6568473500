"""Backends behind one interface: agreement, certificates, mu = 0, fixed layers, typed failures."""

import numpy as np
import pytest

import granlp as gl
from granlp.lp import Certificate, LinearProgram, verify_certificate
from granlp.lp.envelope import envelope

BACKENDS = ["highs", "clarabel", "cvxpy"]
#: Agreement of optimal values between backends, relative to the objective's scale.
AGREE_RTOL = 1e-6


@pytest.fixture(scope="module")
def small():
    return gl.Problem.create(gl.slab(6, 12), 0.4)


def test_backends_agree_on_random_objectives(small):
    rng = np.random.default_rng(3)
    lps = {b: LinearProgram(small, backend=b) for b in BACKENDS}
    F = lps["highs"].formulation
    for _ in range(3):
        c = rng.standard_normal(F.n_vars) / np.repeat(F.layer_mean[F.bead_z], 4)
        vals = {}
        for b, lp in lps.items():
            lp.set_objective(c)
            r = lp.solve()
            assert r.status == "optimal" and gl.check(r.network).ok
            vals[b] = r.objective
        scale = np.abs(c).sum() / np.abs(c).size * F.layer_load[-1]
        for b in BACKENDS[1:]:
            assert abs(vals[b] - vals["highs"]) <= AGREE_RTOL * scale, vals


@pytest.mark.parametrize("backend", BACKENDS)
def test_mu_zero_is_a_single_point(backend):
    pr = gl.Problem.create(gl.slab(5, 6), 0.0)
    lp = LinearProgram(pr, backend=backend)
    for (z, i) in ((0, 0), (3, 2), (5, 4)):
        for q in ("p", "charge", "q1", "s2"):
            lo, hi = lp.bead_range(z, i, q)
            assert hi - lo == pytest.approx(0.0, abs=1e-7 * (z + 1))
    # frictionless: s1 = q1 / t (docs/file-format.md), the unique network
    lp.set_objective(np.zeros(lp.formulation.n_vars))
    r = lp.solve()
    n = r.network
    np.testing.assert_allclose(n.s1, n.q1 / np.sqrt(3), atol=1e-8)


@pytest.mark.parametrize("backend", BACKENDS)
def test_required_charge_around_exact_maximum(backend, small):
    z, i = 11, 2
    lp = LinearProgram(small, backend="highs")
    cmax = lp.bead_range(z, i, "charge")[1]
    lp = LinearProgram(small, backend=backend)
    lp.require_charge(z, i, at_least=cmax * (1 + 1e-4))
    r = lp.feasible()
    assert r.status == "infeasible"
    assert r.certificate.check.ok and r.certificate.check.margin > 0
    lp.clear_constraints()
    lp.require_charge(z, i, at_least=cmax * (1 - 1e-4))
    r = lp.feasible()
    assert r.status == "optimal"
    assert r.network.charge[0, z, i] >= cmax * (1 - 1e-4) * (1 - 1e-9)


def test_certificate_verification_rejects_garbage(small):
    lp = LinearProgram(small)
    lp.require_charge(11, 2, at_least=1e6)
    r = lp.feasible()
    assert r.certificate.check.ok
    F = lp.formulation
    rng = np.random.default_rng(0)
    bad = Certificate(rng.standard_normal(F.n_eq), np.zeros(1))
    assert not verify_certificate(lp, bad).ok
    # the true certificate no longer proves anything once the extra row is relaxed
    lp.clear_constraints()
    lp.require_charge(11, 2, at_least=1.0)
    assert not verify_certificate(lp, r.certificate).ok


@pytest.mark.parametrize("backend", BACKENDS)
def test_fixed_layers_are_kept(backend, small):
    nets = gl.SequentialBuilder(small).run(1, seed=5)
    lp = LinearProgram(small, backend=backend)
    lp.fix_layers(4, nets)
    rng = np.random.default_rng(1)
    lp.set_objective(rng.standard_normal(lp.formulation.n_vars))
    r = lp.solve()
    assert r.status == "optimal"
    for k in ("q1", "q2", "s1", "s2"):
        np.testing.assert_allclose(getattr(r.network, k)[0, :4], getattr(nets, k)[0, :4], rtol=0, atol=1e-12)
    assert gl.check(r.network).ok


def test_time_limit_is_a_typed_error():
    pr = gl.Problem.create(gl.slab(15, 60), 0.4)
    for backend in ("highs", "clarabel"):
        lp = LinearProgram(pr, backend=backend, time_limit=1e-4)
        lp.set_objective(np.random.default_rng(0).standard_normal(lp.formulation.n_vars))
        with pytest.raises(gl.SolverError):
            lp.solve()
        r = lp.solve(raise_on_error=False)
        assert r.status == "error" and r.network is None and r.x is None


def test_envelope_contains_builder_networks(small):
    env = envelope(small, backend="highs", method="primal")
    nets = gl.SequentialBuilder(small).run(10, seed=2)
    assert env.contains(nets.charge[:, env.z, env.columns])
    assert np.all(env.cmin >= 1 - 1e-8)
    # cyclic slab: every bead of the row has the same envelope
    np.testing.assert_allclose(env.cmax, env.cmax[0], rtol=1e-6)
    # a required charge just above the envelope maximum is infeasible
    lp = LinearProgram(small)
    lp.require_charge(env.z, 0, at_least=env.cmax[0] + 1e-3)
    assert lp.feasible().status == "infeasible"


@pytest.mark.parametrize("backend", ["clarabel", "cvxpy"])
def test_dual_and_primal_forms_agree(backend, small):
    rng = np.random.default_rng(8)
    a = LinearProgram(small, backend=backend)
    b = LinearProgram(small, backend=backend, form="primal")
    c = rng.standard_normal(a.formulation.n_vars)
    for lp in (a, b):
        lp.set_objective(c, "max")
    ra, rb = a.solve(), b.solve()
    assert ra.info["form"] == "dual" and rb.info["form"] == "primal"
    assert ra.objective == pytest.approx(rb.objective, rel=1e-9)
    assert ra.vertex and rb.vertex


def test_purify_refuses_a_wrong_split(small):
    lp = LinearProgram(small, backend="clarabel")
    lp.set_objective(np.random.default_rng(0).standard_normal(lp.formulation.n_vars))
    r = lp.solve()
    assert r.vertex and r.info["purify"] == "ok" and r.info["n_zero"] >= small.n_beads
    u = np.ones(lp.formulation.n_vars)
    out, info = lp.purify(u, np.zeros_like(u))  # nothing at zero: 4N unknowns, 3N rows
    assert out is None and info["purify"] != "ok"


def _forward_until_dead_end(pr, rng):
    """Forward draws (uniform p in its interval, no backtracking) until an interval is empty."""
    from granlp.equations import p_interval, vertex_charges, vertex_split

    g = pr.geometry
    a1, b1, a2, b2 = pr.slopes
    D, W = pr.shape
    while True:
        q1, q2, s1, s2 = (np.zeros((D, W)) for _ in range(4))
        for z in range(D):
            for i in range(W):
                if z == 0:
                    Q1 = Q2 = S = 0.0
                else:
                    a, b = g.upper_left[z, i], g.upper_right[z, i]
                    Q1, Q2, S = q1[z - 1, a], q2[z - 1, b], s1[z - 1, a] + s2[z - 1, b]
                n1, n2 = vertex_charges.py_func(Q1, Q2, S, 1.0)
                lo, hi = p_interval.py_func(n1, n2, S, a1, b1, a2, b2)
                if lo > hi:
                    return z, (q1, q2, s1, s2)
                q1[z, i], q2[z, i] = n1, n2
                s1[z, i], s2[z, i] = vertex_split.py_func(S, rng.uniform(lo, hi))


@pytest.mark.parametrize("backend", ["highs", "clarabel"])
def test_dead_end_of_forward_draws_is_certified(backend):
    """Fixing the drawn layers above a dead end: no completion (verified), fewer layers: one exists."""
    W, D, mu = 15, 12, 0.6
    pr = gl.Problem.create(gl.slab(W, D), mu)
    zf, arrs = _forward_until_dead_end(pr, np.random.default_rng(1))
    assert zf >= 1
    lp = LinearProgram(gl.Problem.create(gl.slab(W, zf + 1), mu), backend=backend)
    lp.fix_layers(zf, tuple(a[: zf + 1] for a in arrs))
    r = lp.feasible()
    assert r.status == "infeasible" and r.certificate.check.ok
    feasible = []
    for k in range(zf - 1, max(zf - 3, -1), -1):
        lp = LinearProgram(pr, backend=backend)
        lp.fix_layers(k, arrs)
        feasible.append(lp.feasible().status == "optimal")
    assert any(feasible)
