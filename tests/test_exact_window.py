"""The compiled repair window (``granlp._kernels.exact_window``) against HiGHS and granlp's own Farkas check.

The exact sampler's repair decides whether the rows of three layers have a point,
the layer above and a prefix of the first fixed.  The compiled LP in the beads' free
``p`` must give the verdicts of the HiGHS window model (:class:`HighsWindow`, the
same rows in granlp's own formulation) on random windows, feasible and infeasible;
its certificates, mapped to granlp's equilibrium rows, must pass the Python check
(:func:`granlp.lp.certificate.check_farkas`) with the same margin as the compiled
check, and a tampered certificate must be rejected.
"""

import pathlib
import sys

import numpy as np
import pytest

import granlp as gl
from granlp._kernels.exact_window import (FEASIBLE, INFEASIBLE, PRIORITY_HALF, CompiledWindow, farkas_check,
                                          farkas_lp, near_rows, rows_multipliers, window_rows)
from granlp.equations import vertex_split
from granlp.lp.backends.highs import HighsWindow
from granlp.samplers.exact import ExactSampler

sys.path.insert(0, str(pathlib.Path(__file__).parent))
from exact_reference import compiled_and_python_loops, fix_near_ends, highs_window_of  # noqa: E402

PILINGS = {
    "slab": lambda: gl.slab(15, 30, lid=100.0),
    "heap": lambda: gl.heap(21, lid=100.0),
}


def _windows(piling, n, seed):
    """``n`` random repair windows of a seeded network: (a, order, k, arrays).

    The prefix of layer ``a`` is the network's own (a feasible window) or redrawn
    in each bead's own box near its ends (often infeasible over two layers).
    """
    pb = gl.Problem.create(PILINGS[piling](), 0.2)
    s = ExactSampler(pb)
    net = s.draw(np.random.SeedSequence(seed))
    D, W = pb.shape
    mask = pb.geometry.mask
    rng = np.random.default_rng(seed)
    out = []
    base = [np.array(np.asarray(x, dtype=float)[0]) for x in (net.q1, net.q2, net.s1, net.s2)]
    while len(out) < n:
        a = int(rng.integers(1, D - 1))
        cols = np.nonzero(mask[a])[0]
        if cols.size < 2 or not mask[a + 1].any():
            continue
        q1, q2, s1, s2 = (x.copy() for x in base)
        p = s1 - s2
        arrays = [q1, q2, s1, s2, p, np.full((D, W), np.nan), np.full((D, W), np.nan)]
        step = 1 if rng.random() < 0.5 else -1
        j0 = int(rng.integers(cols.size))
        order = np.array([cols[(j0 + step * j) % cols.size] for j in range(cols.size)], dtype=np.int64)
        k = int(rng.integers(0, cols.size + 1))
        if rng.random() < 0.6:
            fix_near_ends(s, a, order[:k], arrays, rng, 3)
        out.append((a, order, k, arrays))
    return s, out


@pytest.mark.parametrize("depth", [2, 3])
@pytest.mark.parametrize("piling", sorted(PILINGS))
def test_compiled_window_gives_the_verdicts_of_highs(piling, depth):
    s, cases = _windows(piling, 80, 3)
    cw = CompiledWindow(s._lat, s._form)
    win = HighsWindow(s._form, depth)
    seen = {True: 0, False: 0}
    for a, order, k, arrays in cases:
        win.load(a, arrays[:4], order[:k])
        ok_h = win.feasible()
        ok_c = cw.test(a, arrays, order, k, depth)
        assert ok_c is not None, "the compiled window left a window undecided"
        assert ok_h is not None
        assert ok_c == ok_h, (a, k)
        seen[ok_c] += 1
        if ok_c is False:
            assert cw.certificate.ok and cw.certificate.margin > 0
    assert seen[True] >= 10 and seen[False] >= 10, seen


@pytest.mark.parametrize("piling", sorted(PILINGS))
def test_rows_priced_first_change_the_path_not_the_verdict(piling):
    # the whole window's LP prices the rows near the last fixed draw first: the same
    # verdict as pricing every row from the start, and what it finds is a Farkas
    # combination of the window's rows (G^T lam = 0 within round-off, h . lam < 0)
    s, cases = _windows(piling, 120, 5)
    tab = CompiledWindow(s._lat, s._form).tab
    seen = {FEASIBLE: 0, INFEASIBLE: 0}
    proper = 0
    for a, order, k, arrays in cases:
        if k == 0:
            continue
        gi, gv, h, gam, bead, vid, p0 = window_rows(s._lat, a, 2, tuple(arrays[:5]), order, k, tab.mean[a])
        prio = near_rows(gi, vid, order[k - 1], PRIORITY_HALF, s._lat.cyclic)[1]
        proper += 0 < prio.sum() < prio.size
        st0 = farkas_lp(gi, gv, h, p0, 1e-9, 200, np.zeros(0, dtype=bool))
        st1 = farkas_lp(gi, gv, h, p0, 1e-9, 200, prio)
        assert st0[0] == st1[0], (a, k)
        if st1[0] == INFEASIBLE:
            lam = st1[1]
            g = np.zeros(p0.size)
            size = np.zeros(p0.size)
            for c in np.nonzero(lam)[0]:
                used = gi[c] >= 0
                np.add.at(g, gi[c][used], lam[c] * gv[c][used])
                np.add.at(size, gi[c][used], np.abs(lam[c] * gv[c][used]))
            assert np.all(np.abs(g) <= 1e-9 * np.maximum(size, 1e-300) + 1e-12)
            assert h @ lam < 0
        elif st1[0] == FEASIBLE:
            pt = st1[2]
            slack = h + np.array([sum(gv[c, e] * pt[gi[c, e]] for e in range(gi.shape[1]) if gi[c, e] >= 0)
                                  for c in range(h.size)])
            assert slack.min() > 0
        seen[st1[0]] += 1
    assert seen[FEASIBLE] >= 10 and seen[INFEASIBLE] >= 10, seen
    assert proper >= 10, proper


def _infeasible(piling, seed=4):
    """An infeasible window, its rows, the LP's multipliers and the check's inputs."""
    s, cases = _windows(piling, 200, seed)
    cw = CompiledWindow(s._lat, s._form)
    tab = cw.tab
    for a, order, k, arrays in cases:
        gi, gv, h, gam, bead, vid, p0 = window_rows(s._lat, a, 2, tuple(arrays[:5]), order, k, tab.mean[a])
        st, lam, pt, level, it = farkas_lp(gi, gv, h, p0, 1e-9, 200, np.zeros(0, dtype=bool))
        if st != INFEASIBLE:
            continue
        y = rows_multipliers(s._lat, tab, a, 2, lam, gam, bead, vid)
        win, (ka, k0, k1), fixed, vals = highs_window_of(s, a, order, k, arrays)
        return s, win, tab, (ka, k0, k1), y, fixed, vals
    raise AssertionError("no infeasible window among the cases")


@pytest.mark.parametrize("piling", sorted(PILINGS))
def test_compiled_check_is_granlps_check(piling):
    s, win, tab, (ka, k0, k1), y, fixed, vals = _infeasible(piling)
    ok, lower, upper, margin, rel, scale, r = farkas_check(tab, ka, k0, k1, y, fixed, vals, 1e-9)
    py = win._verify_rows(y)
    assert ok and py.ok
    assert margin == pytest.approx(py.margin, rel=1e-9)
    assert scale == pytest.approx(py.scale, rel=1e-9)
    np.testing.assert_allclose(r, py.r, rtol=0, atol=1e-12 * np.abs(py.r).max())
    assert win.verify(y)


@pytest.mark.parametrize("piling", sorted(PILINGS))
def test_a_tampered_certificate_is_rejected(piling):
    s, win, tab, (ka, k0, k1), y, fixed, vals = _infeasible(piling)
    assert farkas_check(tab, ka, k0, k1, y, fixed, vals, 1e-9)[0]
    rng = np.random.default_rng(0)
    big = np.argsort(-np.abs(y))[:5]
    rejected = 0
    for j in big:
        for bad in (0.0, -y[j], 3.0 * y[j]):
            t = y.copy()
            t[j] = bad
            ok = farkas_check(tab, ka, k0, k1, t, fixed, vals, 1e-9)[0]
            assert ok == win._verify_rows(t).ok  # the two checks agree on every tampered certificate
            rejected += not ok
    assert rejected >= 10
    # noise of 1 % on every multiplier
    t = y * (1.0 + 0.01 * rng.standard_normal(y.size))
    assert not farkas_check(tab, ka, k0, k1, t, fixed, vals, 1e-9)[0]
    # the same multipliers with the fixed beads of the layer above moved: no longer a proof of anything
    v2 = vals.copy()
    v2[fixed, 2] += 0.5 * np.abs(v2[fixed, 2]).max()
    assert not farkas_check(tab, ka, k0, k1, y, fixed, v2, 1e-9)[0]


def test_recheck_of_the_compiled_certificate_is_affine_in_the_drawn_value():
    s, cases = _windows("slab", 200, 5)
    cw = CompiledWindow(s._lat, s._form)
    done = 0
    for a, order, k, arrays in cases:
        if k == 0 or cw.test(a, arrays, order, k) is not False:
            continue
        i = order[k - 1]
        Sigma, v1, v2, kap, lo, hi = s._own_box(a, i, arrays)
        x = arrays[4][a, i]
        same = cw.recheck(i, [arrays[f][a, i] for f in range(4)])
        assert same.ok and same.margin == pytest.approx(cw.certificate.margin, rel=1e-9)
        # margins at three values lie on a line (the forces are affine in p)
        vs = [lo, 0.5 * (lo + hi), hi]
        ms = []
        for v in vs:
            x1, x2 = vertex_split.py_func(Sigma, v)
            ms.append(cw.recheck(i, (v1, v2, x1, x2)).margin)
        assert ms[1] == pytest.approx(0.5 * (ms[0] + ms[2]), rel=1e-9, abs=1e-9 * max(map(abs, ms)))
        done += 1
        if done >= 5:
            break
    assert done >= 3


def test_the_compiled_drawing_loop_draws_the_python_loops_networks():
    # the compiled loop (window kernel and compiled repairs, one call) against the Python
    # loop with the same repairs: the same random stream and decisions, so the same networks
    fast, slow = compiled_and_python_loops(gl.Problem.create(gl.slab(15, 30, lid=100.0), 0.2), 4, 21)
    assert [r[:4] for r in fast.last_repairs] == [r[:4] for r in slow.last_repairs]


def test_the_third_band_settles_a_dead_end_in_the_compiled_loop_as_in_the_python_loop():
    # a 15 x 1000 network at mu = 0.1 whose dead end at layer 522 comes from a draw three
    # layers up (the end of layer 519): two bands of repair hand it to the membership
    # tests, a third settles it; the compiled loop makes the Python loop's decisions there
    pb = gl.Problem.create(gl.slab(15, 1000), 0.1)
    child = np.random.SeedSequence(7).spawn(34)[33]
    nets, efforts = [], []
    for layers, compiled in ((2, True), (3, True), (3, False)):
        s = ExactSampler(pb)
        s.repair_layers = layers
        s.deep_repair_layers = 0
        if not compiled:
            s._repair_loop_start = lambda arrays, per: None
        net = s.draw(child)
        nets.append(net)
        efforts.append({k: float(v[0]) for k, v in net.effort.items() if k != "lp_seconds"})
    assert efforts[0]["repair_handovers"] > 0 and efforts[0]["membership_tests"] > 0
    assert efforts[1]["repair_handovers"] == 0 and efforts[1]["membership_tests"] == 0
    assert efforts[1] == efforts[2]
    for key in ("q1", "q2", "s1", "s2"):
        assert np.array_equal(np.asarray(getattr(nets[1], key)), np.asarray(getattr(nets[2], key)))
