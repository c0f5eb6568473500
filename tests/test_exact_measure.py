"""The exact sequential measure, tested draw by draw against whole-network LP intervals.

Under the exact sequential measure every ``p`` is uniform on its whole-network
conditional interval ``I = [lo, hi]`` given the draws before it (in the visiting
order), so the probability integral transforms ``u = (p - lo) / (hi - lo)`` of the
draws of a network are independent and uniform on ``[0, 1]``.  On pilings small
enough for ``I`` to be computed by LP for every draw
(:meth:`ExactSampler.exact_intervals`), the ``u`` of seeded networks are tested by
Kolmogorov-Smirnov, pooled over the draws, and separately over the draws whose
one-layer window interval ``J`` (the proposal interval) is wider than ``I``: there
the rejections decide, and a sampler that kept proposals from ``J`` by another rule
(e.g. redrawing the layers above a dead end) would put too few values on the
rejected side.  The selection uses only the intervals, which depend on the draws
before each one, so the selected ``u`` stay uniform under the exact measure.

Pilings: 6-wide slabs under a lid of 50 (the lid puts the top layers near the
load of a deep layer, where the window's dead ends occur), regular and with contact
angles 60 +- 10 degrees, mu = 0.2 and 0.4.  The default run draws a few networks per
case; ``-m slow`` draws 40.
"""

import numpy as np
import pytest
from scipy import stats

import granlp as gl
from granlp.samplers.exact import ExactSampler

#: The cases: (name, geometry arguments).
PILINGS = {
    "regular": dict(width=6, depth=24, lid=50.0),
    "disordered": dict(width=6, depth=24, lid=50.0, disorder=10.0, disorder_seed=1),
}


def _pits(mu, piling, count, seed):
    """PITs of every draw of ``count`` seeded networks, and the mask of draws with ``J`` wider than ``I``.

    Returns ``u`` (all draws, flattened), ``u_wide`` (draws whose window interval
    exceeds the whole-network one by more than 1e-3 of its width) and the total
    number of rejections of the sampler.
    """
    pb = gl.Problem.create(gl.slab(**PILINGS[piling]), mu)
    D, W = pb.shape
    s = ExactSampler(pb, record_intervals=True)
    us, wide, rejections = [], [], 0
    for ss in np.random.SeedSequence(seed).spawn(count):
        net = s.draw(ss)
        jlo, jhi = s.last_intervals
        start, direction = ExactSampler.visiting_order(ss, D, W)
        lo, hi = s.exact_intervals(net, start, direction)
        p = net.s1[0] - net.s2[0]
        width = hi - lo
        assert np.all(width > 0), "an exact interval of zero width with friction"
        u = (p - lo) / width
        # every kept draw inside its whole-network interval (LP round-off ~1e-9 <C>)
        assert np.all(u > -1e-6) and np.all(u < 1 + 1e-6), (u.min(), u.max())
        us.append(u.ravel())
        wide.append(u[(jhi - jlo) > width * (1 + 1e-3)])
        rejections += int(net.effort["rejections"][0])
    return np.clip(np.concatenate(us), 0, 1), np.clip(np.concatenate(wide), 0, 1), rejections


def _check(mu, piling, count, seed, min_wide):
    u, u_wide, rejections = _pits(mu, piling, count, seed)
    p_all = stats.kstest(u, "uniform").pvalue
    print(f"{piling} mu={mu}: {u.size} draws KS p={p_all:.3f}; {u_wide.size} with a window wider than the "
          f"exact interval" + (f", KS p={stats.kstest(u_wide, 'uniform').pvalue:.3f}" if u_wide.size else "")
          + f"; {rejections} rejections")
    assert p_all > 1e-3
    assert u_wide.size >= min_wide
    if u_wide.size >= 20:
        assert stats.kstest(u_wide, "uniform").pvalue > 1e-3


@pytest.mark.parametrize("piling", sorted(PILINGS))
@pytest.mark.parametrize("mu", [0.2, 0.4])
def test_pit_of_every_draw_is_uniform(mu, piling):
    """A few seeded networks per case: every draw inside ``I``, the pooled PITs uniform."""
    _check(mu, piling, count=3, seed=11, min_wide=0)


@pytest.mark.slow
@pytest.mark.parametrize("piling", sorted(PILINGS))
@pytest.mark.parametrize("mu", [0.2, 0.4])
def test_pit_of_every_draw_is_uniform_40_networks(mu, piling):
    """40 seeded networks per case; the draws where the window is wider than ``I`` tested on their own."""
    _check(mu, piling, count=40, seed=12, min_wide=1)

