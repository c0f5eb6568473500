"""The exact sampler's window repair, checked against an independent whole-network LP.

At a dead end of the one-layer window the exact sampler (``fallback="exact"``) first
tries a *repair*: a draw of the layers just above whose window of rows down to the
dead end has no point, proved by a verified Farkas certificate, is rejected, and the
segment of its proposal interval that the same certificate refutes is removed.  Both
steps must keep the measure exact: the rejected value lies outside the draw's
whole-network interval ``I`` (the values with a completion of the whole network,
given the draws before it), and the interval it is redrawn from still contains
``I``.  Here ``I`` is computed by Clarabel over the whole remaining network
(:class:`granlp.LinearProgram`, not the window models the sampler uses).
"""

import pathlib
import sys

import numpy as np
import pytest

import granlp as gl
from granlp.samplers.exact import ExactSampler

sys.path.insert(0, str(pathlib.Path(__file__).parent))
from exact_reference import assert_seed_alone, check_repairs, final_repairs  # noqa: E402

#: Pilings whose seeded networks (mu = 0.2) meet repaired dead ends; a lid puts the top
#: layers near the load of a deep layer, where the window's dead ends occur.
CASES = {
    "regular": dict(width=15, depth=30, lid=100.0),
    "disordered": dict(width=6, depth=24, lid=50.0, disorder=10.0, disorder_seed=1),
}


@pytest.mark.parametrize("piling", sorted(CASES))
def test_repair_rejects_only_draws_outside_I_and_keeps_I_in_the_new_interval(piling):
    pb = gl.Problem.create(gl.slab(**CASES[piling]), 0.2)
    D, W = pb.shape
    s = ExactSampler(pb)
    checked = 0
    for ss in np.random.SeedSequence(5).spawn(6):
        net = s.draw(ss)
        eff = {k: int(v[0]) for k, v in net.effort.items() if k != "lp_seconds"}
        assert eff["repairs"] == len(s.last_repairs) <= eff["rejections"]
        start, direction = ExactSampler.visiting_order(ss, D, W)
        # each rejected value outside I, its new interval containing I, the kept value inside I
        checked += check_repairs(pb, s, net, start, direction, final_repairs(s)[:5 - checked])
        if checked == 5:
            return
    assert checked >= 3, f"only {checked} repairs with a final prefix in the seeded networks"


@pytest.mark.parametrize("piling", sorted(CASES))
def test_a_network_depends_on_its_seed_only_not_on_the_draws_before(piling):
    # the repair's window models are warm within a network; a basis left by the previous
    # network must not change the next one (the same seed, the same network, whatever
    # the sampler, a worker process, drew before)
    pb = gl.Problem.create(gl.slab(**CASES[piling]), 0.2)
    assert_seed_alone(pb, np.random.SeedSequence(21).spawn(6))


def test_deep_repair_rejects_only_draws_outside_I():
    # with max_repairs = 0 the window repair never runs: every dead end goes to the deep
    # repair (the band just above it bisected on a window of six layers of rows, HiGHS),
    # whose refuted draws must lie outside I and whose cuts must keep I
    pb = gl.Problem.create(gl.slab(**CASES["regular"]), 0.2)
    D, W = pb.shape
    s = ExactSampler(pb)
    s.max_repairs = 0
    off = ExactSampler(pb)
    off.max_repairs = 0
    off.deep_repair_layers = 0
    checked = 0
    for ss in np.random.SeedSequence(5).spawn(6):
        net = s.draw(ss)
        eff = {k: int(v[0]) for k, v in net.effort.items() if k != "lp_seconds"}
        assert eff["repairs"] == len(s.last_repairs) <= eff["rejections"]
        # (without the deep repair the same dead ends all go to the membership tests)
        assert int(off.draw(ss).effort["repairs"][0]) == 0
        start, direction = ExactSampler.visiting_order(ss, D, W)
        checked += check_repairs(pb, s, net, start, direction, final_repairs(s)[:5 - checked])
        if checked == 5:
            return
    assert checked >= 3, f"only {checked} deep repairs with a final prefix in the seeded networks"
