"""The exact sampler's membership test on the whole remaining network (the last resort of a test)."""

import math

import numpy as np
import pytest

import granlp as gl
from granlp.check import check
from granlp.errors import SolverError
from granlp.lp.program import LinearProgram
from granlp.network import Networks
from granlp.samplers.exact import ExactSampler


@pytest.fixture(scope="module")
def setup():
    pb = gl.Problem.create(gl.slab(8, 12), 0.3)
    s = ExactSampler(pb)
    net = s.draw(np.random.SeedSequence(3))
    forces = [np.array(np.asarray(getattr(net, k))[0], dtype=float) for k in ("q1", "q2", "s1", "s2")]
    return pb, s, forces


def _prefix(pb, zt, k):
    fixed = np.zeros(pb.shape, dtype=bool)
    fixed[:zt] = True
    fixed[zt, :k] = True
    return fixed


def test_a_perturbed_lp_point_is_recomputed_into_a_verified_completion(setup):
    # an LP point below the prefix off by more than the checker's tolerance (a force
    # balance broken by 1e-7) is recomputed exactly from its p: the result passes the
    # shared checker and keeps the prefix as it was
    pb, s, forces = setup
    zt = 5
    bad = [a.copy() for a in forces]
    bad[2][8, 3] *= 1 + 1e-7
    assert not check(Networks(pb, *bad, sampler="exact")).ok
    keep = np.zeros(pb.shape[1], dtype=bool)
    keep[:4] = True
    work = s._lp_witness(bad, zt, keep)
    assert work is not None
    assert check(Networks(pb, *work[:4], sampler="exact")).ok
    for a, b in zip(work[:4], forces):
        np.testing.assert_array_equal(a[:zt], b[:zt])
        np.testing.assert_array_equal(a[zt, :4], b[zt, :4])
    # the point as it is when it passes the checker (no recomputation)
    same = s._lp_witness(forces, zt, keep)
    for a, b in zip(same[:4], forces):
        np.testing.assert_array_equal(a, b)


def test_a_prefix_of_a_network_is_proved_a_member_by_the_whole_network_lp(setup, monkeypatch):
    pb, s, forces = setup
    calls = []
    real = LinearProgram.feasible
    monkeypatch.setattr(LinearProgram, "feasible", lambda self, **kw: calls.append(1) or real(self, **kw))
    eff = s._new_effort()
    ok, w = s._whole_member(_prefix(pb, 4, 3), 4, 3, forces, eff)
    assert ok and np.isfinite(w)
    assert eff["lp_whole"] == 1 and eff["lp_witnesses"] == 1 and eff["lp_undecided"] == 0
    # settled by the remaining network's point furthest inside (the fixed beads' rows left
    # out), without a solve of the whole program
    assert calls == [] and eff["lp_calls"] == 1


def _clarabel_unsettled(monkeypatch, calls):
    real = LinearProgram.feasible

    def feasible(self, **kw):
        calls.append(self.backend_name)
        if self.backend_name == "clarabel":
            raise SolverError("clarabel reports infeasible but its certificate does not verify")
        return real(self, **kw)

    monkeypatch.setattr(LinearProgram, "feasible", feasible)


def test_highs_decides_what_clarabel_does_not_only_on_small_remainders(setup, monkeypatch):
    pb, s, forces = setup
    fixed = _prefix(pb, 4, 3)
    free = int((~fixed).sum())
    calls = []
    _clarabel_unsettled(monkeypatch, calls)
    # (the remaining network's point furthest inside not found either)
    monkeypatch.setattr(s, "_max_slack", lambda *a: (None, -np.inf, None))
    # small remainder: HiGHS decides (the prefix of a network: a member)
    s.whole_highs_beads = free
    eff = s._new_effort()
    ok, w = s._whole_member(fixed, 4, 3, forces, eff)
    assert calls == ["clarabel", "highs"]
    assert ok and np.isfinite(w) and eff["lp_undecided"] == 0 and eff["lp_calls"] == 3
    # over the limit: HiGHS is not called and the test counts as undecided (False)
    calls.clear()
    s.whole_highs_beads = free - 1
    eff = s._new_effort()
    ok, w = s._whole_member(fixed, 4, 3, forces, eff)
    assert calls == ["clarabel"]
    assert ok is False and math.isnan(w) and eff["lp_undecided"] == 1 and eff["lp_whole"] == 0
    s.whole_highs_beads = ExactSampler(pb).whole_highs_beads


def test_the_central_point_of_a_window_gives_a_verified_completion(setup):
    # the witness from the window's point furthest inside its free contact laws: the
    # layers taken from it recomputed exactly, the rest by propagation; the prefix and
    # everything above it unchanged, the network passes the shared checker
    pb, s, forces = setup
    D, W = pb.shape
    start, direction = ExactSampler.visiting_order(np.random.default_rng(5), D, W)
    orders, cum = s._orders(start, direction)
    arrays = [a.copy() for a in forces]
    arrays.append(arrays[2] - arrays[3])
    arrays += [np.zeros(pb.shape), np.zeros(pb.shape)]
    for zt, kt in ((2, 0), (4, 3), (7, 5)):
        eff = s._new_effort()
        info = {}
        t = int(cum[zt]) + kt
        work = s._window_witness(t, None, orders, cum, start, direction, np.random.default_rng(zt), arrays, eff,
                                 central=True, info=info)
        assert info["slack"] > 0
        assert work is not None
        assert check(Networks(pb, *work[:4], sampler="exact")).ok
        keep = orders[zt][:kt]
        for a, b in zip(work[:4], forces):
            np.testing.assert_array_equal(a[:zt], b[:zt])
            np.testing.assert_array_equal(a[zt, keep], b[zt, keep])
        assert eff["lp_calls"] == 1
