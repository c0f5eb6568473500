"""The compiled repair window's local relaxation (wide pilings) against HiGHS and granlp's own Farkas check.

On pilings wider than ``ExactSampler.fast_width`` the compiled window solves a
*local relaxation*: the free ``p`` within a few columns of the last fixed draw and
only the rows that involve no other free ``p``
(:func:`granlp._kernels.exact_window.local_rows`).  Its Farkas combination, zero on
the other rows, must be one of the whole window (verified by granlp's own check on
the whole window's rows, and HiGHS must find that window infeasible); a relaxation
with a point decides nothing, and a witness of the prefix
(:func:`granlp.samplers._propagate.prefix_witnessed`) must only ever claim windows
that HiGHS finds feasible.  A tampered certificate must be rejected, and the
sampler's repairs with the relaxation must still reject only draws outside their
whole-network intervals.
"""

import pathlib
import sys

import numpy as np
import pytest

import granlp as gl
from granlp._kernels.exact_window import (INFEASIBLE, CompiledWindow, farkas_check, farkas_lp, local_rows,
                                          rows_multipliers, window_rows)
from granlp.lp.backends.highs import HighsWindow
from granlp.samplers._propagate import prefix_witnessed
from granlp.samplers.exact import ExactSampler

sys.path.insert(0, str(pathlib.Path(__file__).parent))
from exact_reference import (assert_seed_alone, check_repairs, compiled_and_python_loops, final_repairs,  # noqa: E402
                             fix_near_ends, highs_window_of)

HALF = 4.0


def _wide_windows(n, seed, width=40, depth=24):
    """``n`` random repair windows of a seeded network of a wide lidded slab: (a, order, k, arrays).

    The prefix of layer ``a`` is the network's own, with its last three beads moved
    near an end of their own boxes (often infeasible over two layers, near them).
    """
    pb = gl.Problem.create(gl.slab(width, depth, lid=100.0), 0.2)
    s = ExactSampler(pb)
    net = s.draw(np.random.SeedSequence(seed))
    D, W = pb.shape
    rng = np.random.default_rng(seed)
    base = [np.array(np.asarray(x, dtype=float)[0]) for x in (net.q1, net.q2, net.s1, net.s2)]
    out = []
    while len(out) < n:
        a = int(rng.integers(1, D - 2))
        q1, q2, s1, s2 = (x.copy() for x in base)
        p = s1 - s2
        arrays = [q1, q2, s1, s2, p, np.full((D, W), np.nan), np.full((D, W), np.nan)]
        step = 1 if rng.random() < 0.5 else -1
        j0 = int(rng.integers(W))
        order = np.array([(j0 + step * j) % W for j in range(W)], dtype=np.int64)
        k = int(rng.integers(1, W + 1))
        if rng.random() < 0.7:
            fix_near_ends(s, a, order[max(k - 3, 0):k], arrays, rng, 6)
        out.append((a, order, k, arrays))
    return s, out


def test_local_relaxation_and_witness_give_the_verdicts_of_highs():
    s, cases = _wide_windows(120, 3)
    cw = CompiledWindow(s._lat, s._form, half=HALF)
    win = HighsWindow(s._form, 2)
    seen = {True: 0, False: 0, None: 0}
    for a, order, k, arrays in cases:
        win.load(a, arrays[:4], order[:k])
        ok_h = win.feasible()
        ok_c = cw.test(a, arrays, order, k, 2)
        if ok_c is None and cw.relaxed:
            ok_c = True if prefix_witnessed(s._lat, s._win, order, a, tuple(arrays), k) else None
        seen[ok_c] += 1
        if ok_c is not None:
            assert ok_h is not None
            assert ok_c == ok_h, (a, k)
        if ok_c is False:
            assert cw.certificate.ok and cw.certificate.margin > 0
    assert seen[True] >= 10 and seen[False] >= 10, seen
    assert seen[None] <= len(cases) // 4, seen


def _relaxation_refutation(seed=4):
    """A window refuted by its local relaxation: the relaxation's combination on the whole window's rows, ..."""
    s, cases = _wide_windows(200, seed)
    tab = CompiledWindow(s._lat, s._form).tab
    for a, order, k, arrays in cases:
        gi, gv, h, gam, bead, vid, p0 = window_rows(s._lat, a, 2, tuple(arrays[:5]), order, k, tab.mean[a])
        gi2, gv2, h2, p02, rowmap = local_rows(gi, gv, h, p0, vid, order[k - 1], HALF, True)
        st, lam2, pt, level, it = farkas_lp(gi2, gv2, h2, p02, 1e-9, 200, np.zeros(0, dtype=bool))
        if st != INFEASIBLE:
            continue
        assert p02.size < p0.size and h2.size < h.size  # a relaxation, not the whole window
        lam = np.zeros(h.size)
        lam[rowmap] = lam2
        y = rows_multipliers(s._lat, tab, a, 2, lam, gam, bead, vid)
        win, (ka, k0, k1), fixed, vals = highs_window_of(s, a, order, k, arrays)
        return s, win, tab, (gi, gv, h, lam), (ka, k0, k1), y, fixed, vals
    raise AssertionError("no window refuted by its relaxation among the cases")


def test_a_relaxations_refutation_is_one_of_the_whole_window():
    s, win, tab, (gi, gv, h, lam), (ka, k0, k1), y, fixed, vals = _relaxation_refutation()
    # a Farkas combination of the whole window's rows in p: G^T lam = 0 on every variable, h . lam < 0
    g = np.zeros(int(gi.max()) + 1)
    for c in np.nonzero(lam)[0]:
        for v, x in zip(gi[c], gv[c]):
            if v >= 0:
                g[v] += lam[c] * x
    assert np.abs(g).max() < 1e-9 * np.abs(gv).max() * lam.sum()
    assert h @ lam < 0
    # the multipliers of granlp's rows pass granlp's own check on the whole window, and HiGHS agrees
    ok, lower, upper, margin, rel, scale, r = farkas_check(tab, ka, k0, k1, y, fixed, vals, 1e-9)
    py = win._verify_rows(y)
    assert ok and py.ok
    assert margin == pytest.approx(py.margin, rel=1e-9)
    assert win.feasible() is False


def test_a_tampered_relaxation_certificate_is_rejected():
    s, win, tab, rows, (ka, k0, k1), y, fixed, vals = _relaxation_refutation(5)
    assert farkas_check(tab, ka, k0, k1, y, fixed, vals, 1e-9)[0]
    rejected = 0
    for j in np.argsort(-np.abs(y))[:5]:
        for bad in (0.0, -y[j], 3.0 * y[j]):
            t = y.copy()
            t[j] = bad
            ok = farkas_check(tab, ka, k0, k1, t, fixed, vals, 1e-9)[0]
            assert ok == win._verify_rows(t).ok
            rejected += not ok
    assert rejected >= 10
    t = y * (1.0 + 0.01 * np.random.default_rng(0).standard_normal(y.size))
    assert not farkas_check(tab, ka, k0, k1, t, fixed, vals, 1e-9)[0]


def test_wide_repairs_reject_only_draws_outside_I_and_keep_I_in_the_new_interval():
    # a 30-wide slab (wider than fast_width: the local relaxation decides the repairs)
    pb = gl.Problem.create(gl.slab(30, 24, lid=100.0), 0.2)
    D, W = pb.shape
    s = ExactSampler(pb)
    assert s._local_half() > 0
    checked = fast = 0
    for ss in np.random.SeedSequence(7).spawn(8):
        net = s.draw(ss)
        fast += int(net.effort["repair_fast"][0])
        start, direction = ExactSampler.visiting_order(ss, D, W)
        checked += check_repairs(pb, s, net, start, direction, final_repairs(s)[:5 - checked])
        if checked == 5:
            return
    assert checked >= 3, f"only {checked} repairs with a final prefix in the seeded networks ({fast} compiled tests)"


def test_wide_compiled_loop_draws_the_python_loops_networks():
    # the compiled loop (relaxations, witness, galloping, the last repaired draw of a dead
    # end remembered) against the Python loop with the same repairs: the same networks
    compiled_and_python_loops(gl.Problem.create(gl.slab(30, 24, lid=100.0), 0.2), 4, 7)


def test_a_wide_network_depends_on_its_seed_only():
    pb = gl.Problem.create(gl.slab(30, 24, lid=100.0), 0.2)
    assert_seed_alone(pb, np.random.SeedSequence(7).spawn(4))


def test_wide_loops_agree_on_a_network_with_repeated_dead_ends_at_one_layer():
    # a 50 x 100 network whose dead ends come again and again at one layer, on windows
    # near the edge of the feasible set (with the whole window's LP pricing every row
    # from the start, two of them went to HiGHS): the compiled loop and the Python
    # loop draw the same network with the same repairs (and HiGHS solves, if any)
    pb = gl.Problem.create(gl.slab(50, 100), 0.2)
    kid = np.random.SeedSequence(2024).spawn(1)[0]
    fast = ExactSampler(pb)
    slow = ExactSampler(pb)
    slow._repair_loop_start = lambda arrays, per: None
    a, b = fast.draw(kid), slow.draw(kid)
    layers = [r[1] for r in fast.last_repairs]
    assert max(layers.count(z) for z in set(layers)) >= 4, layers
    for key in ("q1", "q2", "s1", "s2"):
        assert np.array_equal(getattr(a, key), getattr(b, key))
    for key in ("repairs", "rejections", "lp_calls", "repair_fast_undecided", "membership_tests"):
        assert np.array_equal(a.effort[key], b.effort[key]), key
    assert [r[:4] for r in fast.last_repairs] == [r[:4] for r in slow.last_repairs]
