"""Overrelaxed moves of the uniform sampler (``overrelax``: reflection about the chord's midpoint).

- with a reflection probability near 1 the chains of both engines (and full
  directions) still sample the flat measure: a 4-bead polytope against exact
  rejection samples;
- the same statistic rejects a reflection that depends on the state (a move that
  reflects only towards larger ``p``), so the comparison can fail;
- ``overrelax=0`` is plain hit-and-run (the chains of earlier versions); segments of an
  overrelaxed chain continue it bit for bit; a probability outside ``[0, 1)`` is refused.
"""

import pathlib
import sys

import numpy as np
import pytest

from granlp import Problem, check, slab
from granlp.errors import InvalidParameterError
from granlp.samplers.uniform import UniformSampler, free_parameters, halfspaces

sys.path.insert(0, str(pathlib.Path(__file__).parent))
from polytope_reference import agree, rejection_samples, run_quiet  # noqa: E402

#: A 2 x 2 slab: 4 beads whose intervals are coupled (the polytope fills about half its bounding box).
TINY = (2, 2)


@pytest.fixture(scope="module")
def tiny():
    pr = Problem.create(slab(*TINY), 0.4)
    return pr, rejection_samples(pr, 4000, seed=6)


@pytest.mark.parametrize("engine,direction", [("table", "coordinate"), ("cone", "coordinate"), ("cone", "mixed"),
                                              ("cone", "hitrun")])
def test_reflection_near_one_keeps_the_flat_measure(tiny, engine, direction):
    # 95 % of the moves reflected; 50 sweeps between stored states, so that nearly
    # every stored state is more than one uniform move away from the previous one
    pr, ref = tiny
    N = pr.n_beads
    s = UniformSampler(pr, chains=4, thin=50 * N, burn_in=100 * N, engine=engine, direction=direction,
                       overrelax=0.95)
    nets = run_quiet(s, 4000, seed=5)
    assert check(nets).ok and s.diagnostics["stuck_steps"] == 0
    p = free_parameters(nets)[:, pr.geometry.mask]
    A, b = halfspaces(pr)
    assert np.all(p @ A.T <= b + 1e-9)
    for k in range(N):
        assert agree(p[:, k], ref[:, k]), k
    # the bottom layer's q1 (its charges are fixed on this slab), through p -> forces
    q1 = np.stack([s.forces(x.reshape(TINY[::-1]))[0][-1] for x in ref[:1000]])
    for i in range(TINY[0]):
        assert agree(nets.q1[:, -1, i], q1[:, i]), i


def _replica(A, b, x, moves, overrelax, rng, biased=False):
    """Coordinate moves of many independent points ``x`` (n, N) at once, in plain ``p``.

    ``biased``: the reflection is taken only when it moves ``p`` up (a rule that
    depends on the state, hence not reversible).
    """
    n, N = x.shape
    for _ in range(moves):
        k = rng.integers(N, size=n)
        a = A[:, k].T  # (n, rows): the line's slope of every constraint
        g = b - x @ A.T  # slack >= 0
        with np.errstate(divide="ignore", invalid="ignore"):
            r = g / a
        tmax = np.where(a > 0, r, np.inf).min(axis=1)
        tmin = np.where(a < 0, r, -np.inf).max(axis=1)
        t = tmin + (tmax - tmin) * rng.random(n)
        reflect = rng.random(n) < overrelax
        if biased:
            reflect &= tmin + tmax > 0
        t = np.where(reflect, tmin + tmax, t)
        x[np.arange(n), k] += t
    return x


def test_the_comparison_detects_a_state_dependent_reflection(tiny):
    # exact draws moved by 8 overrelaxed coordinate moves each: a correct move keeps
    # them exact; a reflection taken only upwards does not, and the statistic sees it
    pr, ref = tiny
    A, b = halfspaces(pr)
    start = rejection_samples(pr, 4000, seed=7)
    good = _replica(A, b, start.copy(), 8, 0.95, np.random.default_rng(1))
    bad = _replica(A, b, start.copy(), 8, 0.95, np.random.default_rng(1), biased=True)
    assert all(agree(good[:, k], ref[:, k]) for k in range(pr.n_beads))
    assert not all(agree(bad[:, k], ref[:, k]) for k in range(pr.n_beads))


@pytest.mark.parametrize("engine", ["table", "cone"])
def test_overrelaxed_segments_continue_the_chain_bit_for_bit(engine):
    pr = Problem.create(slab(6, 10), 0.4)
    s = UniformSampler(pr, chains=2, thin=60, burn_in=120, engine=engine, overrelax=0.9, refresh=60)
    plan = s.schedule(0, 9, pieces=5)
    assert len(plan) > 1
    whole = s.start_chain(np.random.SeedSequence(5))
    one = s.advance(whole, 120, 9)
    st = s.start_chain(np.random.SeedSequence(5))
    assert np.array_equal(np.concatenate([s.advance(st, nb, nk) for nb, nk in plan]), one)
    # and the reflection changes the chain: plain moves from the same seed differ
    plain = UniformSampler(pr, chains=2, thin=60, burn_in=120, engine=engine, overrelax=0.0, refresh=60)
    assert not np.array_equal(plain.advance(plain.start_chain(np.random.SeedSequence(5)), 120, 9), one)


def test_overrelax_option():
    pr = Problem.create(slab(6, 10), 0.4)
    s = UniformSampler(pr, overrelax=0.5)
    assert s.options()["overrelax"] == 0.5
    assert "overrelax" in [o.name for o in UniformSampler.OPTIONS]
    for bad in (1.0, -0.1, 2):
        with pytest.raises(InvalidParameterError, match="overrelax"):
            UniformSampler(pr, overrelax=bad)
