"""The persistent HiGHS window model of the exact sampler's membership tests.

Its verdicts must agree with a window LP built fresh for the same position, an
"infeasible" verdict must come with a Farkas certificate that granlp verifies on
its own matrices, and on a regular slab the model is passed to HiGHS once and only
its bounds change from one position to the next.
"""

import dataclasses

import numpy as np
import pytest

import granlp as gl
from granlp.lp.backends import RawSolution
from granlp.lp.backends.highs import FreshWindow, HighsWindow
from granlp.lp.certificate import verify_multipliers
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
