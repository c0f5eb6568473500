"""The exact sampler's restart of a network attempt that exhausts its budgets."""

import numpy as np
import pytest

import granlp as gl
from granlp.samplers.exact import ExactSampler


@pytest.fixture(scope="module")
def problem():
    return gl.Problem.create(gl.slab(15, 120), 0.2)


def test_an_attempt_over_budget_is_drawn_again_and_reproducible(problem):
    # with a budget of one rejection per attempt, networks whose first attempt needs
    # more are drawn again from their first layer; each kept network is verified and
    # the same seed gives the same network, restarts included
    s = ExactSampler(problem, max_fallbacks=1)
    s.max_restarts = 30
    nets = s.run(12, seed=5)
    restarts = np.asarray(nets.effort["restarts"])
    assert restarts.sum() > 0, "no attempt exceeded the budget: the test does not exercise restarts"
    assert np.all(np.asarray(nets.effort["rejections"]) >= restarts * 2)  # each abandoned attempt had > 1
    again = ExactSampler(problem, max_fallbacks=1)
    again.max_restarts = 30
    nets2 = again.run(12, seed=5)
    for a, b in zip((nets.s1, nets.s2), (nets2.s1, nets2.s2)):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(restarts, nets2.effort["restarts"])
    # the default budgets never restart these networks
    plain = ExactSampler(problem).run(12, seed=5)
    assert np.all(np.asarray(plain.effort["restarts"]) == 0)


def test_too_many_restarts_raise_with_the_reason(problem):
    s = ExactSampler(problem, max_fallbacks=0)
    s.max_restarts = 2
    with pytest.raises(gl.BuilderStalledError, match=r"rejection budget exhausted \(2 restarts\)"):
        for k in range(20):  # some of these networks meet a dead end
            s.draw(np.random.SeedSequence(k))


class _Attempts(ExactSampler):
    """Records the kernel-counted draws already in the effort record at the start of each attempt."""

    def _build_exact(self, rng, start, direction, arrays, eff, t0=0):
        self.draws_before.append(eff.get("draws", 0))
        return super()._build_exact(rng, start, direction, arrays, eff, t0)


def test_the_effort_of_abandoned_attempts_is_counted(problem):
    # the kernel-counted fields (draws, sweeps, ...) add up over the attempts of a
    # network like the Python-counted ones: after a restart the record holds the
    # abandoned attempts' draws plus the final attempt's (every bead drawn at least once)
    s = _Attempts(problem, max_fallbacks=1)
    s.max_restarts = 30
    D, W = problem.shape
    seen = 0
    for k in range(12):
        s.draws_before = []
        net = s.draw(np.random.SeedSequence([5, k]))
        eff = net.effort
        assert len(s.draws_before) == eff["restarts"] + 1
        assert s.draws_before[0] == 0
        if eff["restarts"]:
            seen += 1
            # each abandoned attempt drew at least the two draws it rejected
            assert np.all(np.diff(s.draws_before) >= 2)
            assert eff["draws"] >= s.draws_before[-1] + D * W
        else:
            assert eff["draws"] >= D * W
    assert seen > 0, "no network restarted: the test does not exercise restarts"
