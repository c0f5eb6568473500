"""The persistent HiGHS window model of the exact sampler's membership tests.

Its verdicts must agree with a window LP built fresh for the same position, an
"infeasible" verdict must come with a Farkas certificate that granlp verifies on
its own matrices, and on a regular slab the model is passed to HiGHS once and only
its bounds change from one position to the next.
"""

import dataclasses

import numpy as np
import pytest
import scipy.sparse as sp

import granlp as gl
from granlp.errors import SolverError
from granlp.lp.backends import RawSolution
from granlp.lp.backends.clarabel import max_slack_point
from granlp.lp.backends.highs import FreshWindow, HighsWindow
from granlp.lp.certificate import verify_multipliers
from granlp.lp.formulation import edge_weights
from granlp.lp.program import LinearProgram
from granlp.samplers.exact import ExactSampler


def _network(geometry, mu, seed=0):
    pb = gl.Problem.create(geometry, mu)
    s = ExactSampler(pb)
    return s, s.build(np.random.default_rng(seed))[:4]


def _positions(s, forces, n, seed):
    """Random (z, prefix, forces) with some upper layers pushed out of balance (infeasible windows)."""
    rng = np.random.default_rng(seed)
    mask = s.problem.geometry.mask
    D = mask.shape[0]
    for t in range(n):
        z = int(rng.integers(1, D - 8))
        row = np.flatnonzero(mask[z])
        a = [x.copy() for x in forces]
        if t % 3 == 0:  # move p of one bead of the fixed layer above far out of its interval
            i = np.flatnonzero(mask[z - 1])[0]
            d = 0.3 * s._form.layer_mean[z]
            a[2][z - 1, i] += d
            a[3][z - 1, i] -= d
        yield z, row[: int(rng.integers(0, row.size))], a


@pytest.mark.parametrize("case", ["slab", "heap", "disorder"])
def test_verdicts_match_a_fresh_window_and_infeasible_is_certified(case):
    geometry, mu = {"slab": (gl.slab(15, 60), 0.2), "heap": (gl.heap(41), 0.2),
                    "disorder": (gl.slab(15, 40, disorder=3.0, disorder_seed=2), 0.3)}[case]
    s, forces = _network(geometry, mu)
    windows = {K: HighsWindow(s._form, K) for K in (2, 6)}
    n_infeasible = 0
    for t, (z, prefix, a) in enumerate(_positions(s, forces, 24, seed=1)):
        K = (2, 6)[t % 2]
        fresh = FreshWindow(s._form, z, z + K, a)
        for i in prefix:
            fresh.fix(z, i, a[2][z, i], a[3][z, i])
        expected = fresh.feasible()
        w = windows[K]
        w.load(z, a, prefix)
        got = w.feasible()
        assert got is expected
        if got is False:
            n_infeasible += 1
            assert w.certificate is not None and w.certificate.ok and w.certificate.margin > 0
    assert n_infeasible >= 4
    if case == "slab":
        assert all(w.passes == 1 for w in windows.values())  # one model, only bounds changed
    else:
        assert any(w.passes > 1 for w in windows.values())  # the rows differ from layer to layer


def test_multipliers_that_prove_nothing_do_not_verify():
    s, forces = _network(gl.slab(15, 30), 0.3)
    F = s._form
    fixed = F.bead_z < 10
    vals = np.stack([F.to_vector(*forces)[j::4] for j in range(4)], axis=1)
    y = np.random.default_rng(0).standard_normal(F.n_eq)
    assert not verify_multipliers(F, y, fixed, vals).ok
    assert not verify_multipliers(F, np.zeros(F.n_eq), fixed, vals).ok


def test_raw_solution_refuses_unknown_status():
    with pytest.raises(ValueError):
        RawSolution(status="maybe", raw_status="?")


def test_a_refutation_below_the_check_tolerance_is_told_apart():
    # a window refuted by a verified certificate, then the same certificate as it would
    # be with a relative margin below the check's 1e-9 (on the sliver of a deep 15 x 1000
    # layer HiGHS's refutations had 3.5e-10): only a positive margin below the tolerance
    # counts as refuted within tolerance; a negative one (no refutation) does not
    s, forces = _network(gl.slab(15, 60), 0.2)
    z = 30
    i = np.flatnonzero(s.problem.geometry.mask[z - 1])[0]
    d = 0.3 * s._form.layer_mean[z]
    a = [x.copy() for x in forces]
    a[2][z - 1, i] += d
    a[3][z - 1, i] -= d
    win = HighsWindow(s._form, 2)
    win.load(z, a, [])
    assert win.feasible() is False and not win.refuted_within_tolerance()
    chk = win.certificate
    win.unverified = dataclasses.replace(chk, ok=False, relative=3.5e-10, margin=chk.margin * 3.5e-10 / chk.relative)
    assert win.refuted_within_tolerance()
    win.unverified = dataclasses.replace(chk, ok=False, relative=-1e-3, margin=-chk.margin)
    assert not win.refuted_within_tolerance()
    win.load(z, forces, [])
    assert win.feasible() is True and not win.refuted_within_tolerance()


@pytest.mark.parametrize("case", ["slab", "disorder"])
def test_persistent_ranges_match_a_fresh_window(case):
    # the two-layer range model kept alive (primal simplex, warm from the last position)
    # gives the p ranges of a window built fresh for each position, and its feasibility
    # verdicts after a range are those of a feasibility problem (the objective reset)
    geometry, mu = {"slab": (gl.slab(15, 60), 0.2), "disorder": (gl.slab(15, 40, disorder=3.0, disorder_seed=2), 0.3)}[case]
    s, forces = _network(geometry, mu)
    win = HighsWindow(s._form, 2, strategy=4)
    mask = s.problem.geometry.mask
    n_ranges = n_none = 0
    for z, prefix, a in _positions(s, forces, 18, seed=4):
        free = [i for i in np.flatnonzero(mask[z]) if i not in set(prefix)]
        fresh = FreshWindow(s._form, z, z + 2, a)
        for i in prefix:
            fresh.fix(z, i, a[2][z, i], a[3][z, i])
        expected = fresh.p_range(z, free[0])
        win.load(z, a, prefix)
        got = win.p_range(free[0])
        assert (got is None) == (expected is None)
        if got is None:
            n_none += 1
            continue
        n_ranges += 1
        scale = s._form.layer_mean[z]
        assert got[0] <= got[1]
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-7 * scale)
        win.load(z, a, prefix)
        assert win.feasible() is True
    assert n_ranges >= 6 and n_none >= 2
    win.load(5, forces, [0])
    with pytest.raises(SolverError, match="fixed"):
        win.p_range(0)


def test_max_slack_point_goes_as_far_inside_as_the_bounds_allow():
    # x0 + x1 + x2 = 1, x >= 0: the point furthest inside is the centre, t = 1/3
    model = {"A": sp.csr_matrix(np.ones((1, 3))), "row_lo": np.array([1.0]), "row_hi": np.array([1.0]),
             "col_lo": np.zeros(3), "col_hi": np.full(3, np.inf), "free_cols": np.arange(3)}
    x, t = max_slack_point(model)
    np.testing.assert_allclose(x, [1 / 3] * 3, atol=1e-8)
    assert t == pytest.approx(1 / 3, abs=1e-8)
    # x2 fixed at 1: the others must be 0, no point strictly inside
    model = dict(model, col_lo=np.array([0.0, 0.0, 1.0]), col_hi=np.array([np.inf, np.inf, 1.0]),
                 free_cols=np.arange(2))
    x, t = max_slack_point(model)
    assert x[2] == 1.0 and abs(t) < 1e-8 and np.all(np.abs(x[:2]) < 1e-8)
    # only x0 free of slack: it reaches 1 (x1 = 0)
    model = dict(model, col_lo=np.zeros(3), col_hi=np.full(3, np.inf), free_cols=np.array([0]))
    x, t = max_slack_point(model)
    assert t == pytest.approx(1.0, abs=1e-8) and x[0] == pytest.approx(1.0, abs=1e-8)
    # infeasible (x0 + x1 + x2 = -1 with x >= 0): the slack says by how much the bound
    # of x0 must give way (t = -1); with no column to give way, no point at all
    x, t = max_slack_point(dict(model, row_lo=np.array([-1.0]), row_hi=np.array([-1.0])))
    assert t == pytest.approx(-1.0, abs=1e-8)
    x, t = max_slack_point(dict(model, row_lo=np.array([-1.0]), row_hi=np.array([-1.0]), free_cols=np.arange(0)))
    assert x is None and t == -np.inf


def test_window_model_is_a_relaxation_of_the_whole_program():
    # a network's own edge weights satisfy the window's rows, and the window below a
    # prefix of a network drawn by the sampler has a point strictly inside every free law
    s, forces = _network(gl.slab(15, 40), 0.2, seed=3)
    lp = LinearProgram(s._form, backend="clarabel", purify=False)
    F = s._form
    x = np.concatenate([np.stack([f[F.bead_z, F.bead_i] for f in forces], axis=1)]).ravel()
    for z, k in ((5, 0), (12, 7), (30, 14)):
        fixed = np.zeros(s.problem.shape, dtype=bool)
        fixed[:z] = True
        fixed[z, :k] = True
        m = lp.window_model(z, z + 6, fixed, forces)
        A, b = m["A"], m["row_lo"]
        # the network's edge weights: fixed columns as given, free ones from the network
        cols = m["cols"]
        kb = cols[::4] // 4
        u = (edge_weights(F.slopes[kb], x.reshape(-1, 4)[kb]) / lp._d[4 * kb][:, None]).ravel()
        assert np.abs(A @ u - b).max() < 1e-9 * max(1.0, np.abs(b).max())
        fx = m["col_lo"] == m["col_hi"]
        np.testing.assert_allclose(u[fx], m["col_lo"][fx], rtol=1e-12, atol=1e-12)
        pt, t = max_slack_point(m)
        assert pt is not None and t > 0
        assert np.abs(A @ pt - b).max() < 1e-8 and pt[m["free_cols"]].min() >= t - 1e-9
