"""Sequential Monte Carlo over layers for the flat measure (:mod:`granlp.samplers._smc`).

- the particle filter's ``Z-hat`` is an unbiased estimate of the polytope's volume
  (tiny piling, against a Monte Carlo volume of the bounding box), and the same
  comparison rejects a weight that leaves out one bead's ``|J_b|``;
- the particle independent Metropolis-Hastings chain is exactly uniform: every ``p``
  marginal and the bottom charges against exact rejection samples of a 2 x 3 slab
  and (slow) a 3 x 4 slab (two-sample chi-square, 8 bins, 1e-3); slow: the same
  statistic rejects the weight that leaves out one bead's ``|J_b|``;
- the same seed gives the same pass; irregular pilings are refused;
- slow: the bottom charges and the bottom half's ``f`` against the hit-and-run
  sampler on a 15 x 20 slab (two-sample KS).
"""

import pathlib
import sys
import warnings

import numpy as np
import pytest
from scipy import stats

from granlp import Problem, check, slab
from granlp import _kernels as K
from granlp.samplers import _smc as S
from granlp.diagnostics import same_law_pvalue
from granlp.samplers.uniform import ConvergenceWarning, UniformSampler

sys.path.insert(0, str(pathlib.Path(__file__).parent))
from polytope_reference import bounding_box, rejection_samples  # noqa: E402

ALPHA = 1e-3


def _charges(lat, P):
    """Bottom-layer charges ``q1 + q2`` of each history in ``P`` (n, depth, width)."""
    out = []
    for x in P:
        f = [np.empty(x.shape) for _ in range(4)]
        S.replay_forces(lat, x, *f)
        out.append((f[0] + f[1])[-1])
    return np.array(out)


def _chi2_pvalues(samples):
    pv = []
    for a, b in samples:
        edges = np.quantile(b, np.linspace(0, 1, 9))
        edges[0], edges[-1] = -np.inf, np.inf
        table = np.stack([np.histogram(a, edges)[0], np.histogram(b, edges)[0]])
        pv.append(stats.chi2_contingency(table)[1])
    return np.array(pv)


def _pimh_pvalues(pr, ref, drop, iterations, seed):
    lat = K.lattice(pr, compact=True)
    P, _, acc = S.pimh(lat, 64, iterations, np.random.default_rng(seed), drop=drop)
    assert acc > iterations // 2  # tiny pilings: log Z-hat varies little
    p = P.reshape(len(P), -1)
    shape = pr.geometry.mask.shape
    c, c_ref = _charges(lat, P), _charges(lat, ref[:2000].reshape((-1,) + shape))
    samples = [(p[:, k], ref[:, k]) for k in range(p.shape[1])]
    samples += [(c[:, i], c_ref[:, i]) for i in range(shape[1])]
    return _chi2_pvalues(samples)


@pytest.fixture(scope="module")
def slab_3x4():
    pr = Problem.create(slab(3, 4), 0.5)
    return pr, rejection_samples(pr, 4000, seed=6)


def test_pimh_matches_rejection_sampling():
    pr = Problem.create(slab(2, 3), 0.4)
    assert _pimh_pvalues(pr, rejection_samples(pr, 4000, seed=6), -1, 4000, seed=3).min() > ALPHA


@pytest.mark.slow
def test_pimh_matches_rejection_sampling_3x4(slab_3x4):
    pr, ref = slab_3x4
    assert _pimh_pvalues(pr, ref, -1, 6000, seed=3).min() > ALPHA


@pytest.mark.slow
def test_a_weight_without_one_interval_is_rejected(slab_3x4):
    # the same comparison with the first visited bead's |J_b| left out of every layer's
    # weight: the chain then targets another measure, and the statistic sees it
    pr, ref = slab_3x4
    assert _pimh_pvalues(pr, ref, 0, 6000, seed=3).min() < ALPHA


def test_z_hat_is_unbiased_for_the_volume():
    pr = Problem.create(slab(2, 3), 0.4)
    A, b, lo, hi = bounding_box(pr)
    rng = np.random.default_rng(4)
    x = lo + (hi - lo) * rng.random((400000, A.shape[1]))
    inside = np.all(x @ A.T <= b, axis=1)
    box = np.prod(hi - lo)
    vol, vol_se = box * inside.mean(), box * inside.std() / np.sqrt(inside.size)
    lat = K.lattice(pr, compact=True)
    z = np.exp([S.smc_pass(lat, 8, rng, store=False).log_z for _ in range(1500)])
    z_se = z.std() / np.sqrt(z.size)
    assert abs(z.mean() - vol) < 4 * np.hypot(vol_se, z_se)
    # a wrong weight (one |J_b| left out) is not an estimate of the volume
    zw = np.exp([S.smc_pass(lat, 8, rng, store=False, drop=0).log_z for _ in range(1500)])
    assert abs(zw.mean() - vol) > 4 * np.hypot(vol_se, zw.std() / np.sqrt(zw.size))


def test_same_seed_same_pass_and_refusals():
    pr = Problem.create(slab(6, 5), 0.4)
    lat = K.lattice(pr, compact=True)
    a, b = (S.smc_pass(lat, 50, np.random.default_rng(9)) for _ in range(2))
    assert a.log_z == b.log_z and np.array_equal(a.p, b.p)
    c = S.smc_pass(lat, 50, np.random.default_rng(10))
    assert not np.array_equal(a.p, c.p)
    # the drawn history is a network of the polytope
    f = [np.empty(a.p.shape) for _ in range(4)]
    S.replay_forces(lat, a.p, *f)
    from granlp import Networks
    assert check(Networks(pr, *(x[None] for x in f), sampler="uniform")).ok
    with pytest.raises(ValueError, match="regular"):
        S.smc_pass(K.lattice(Problem.create(slab(6, 5, disorder=3.0), 0.4)), 10, np.random.default_rng(1))


@pytest.mark.slow
def test_same_marginals_as_hit_and_run_at_15x20():
    # PIMH with 3000 particles (var log Z-hat about 1 here: acceptance about 0.5, but
    # stretches of rejections; 4 chains) against the hit-and-run sampler (4 chains), both
    # thinned; compared by same_law_pvalue, whose errors come from each run's ESS
    pr = Problem.create(slab(15, 20), 0.4)
    lat = K.lattice(pr, compact=True)
    P = np.concatenate([S.pimh(lat, 3000, 300, np.random.default_rng(k), twist=0.5)[0][::6] for k in range(4)])
    f = [np.empty(P.shape) for _ in range(4)]
    for j, x in enumerate(P):
        S.replay_forces(lat, x, *(a[j] for a in f))
    from granlp import Networks
    smc = Networks(pr, *f, sampler="uniform")
    assert check(smc).ok
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        hr = UniformSampler(pr, chains=4, thin=20 * pr.n_beads, burn_in=400 * pr.n_beads).run(200, seed=21)
    for i in (0, 7):
        assert same_law_pvalue(smc.charge[:, -1, i].reshape(4, -1), hr.charge[:, -1, i].reshape(4, -1)) > ALPHA
    a, b = (n.f[:, 10:].reshape(4, len(n) // 4, -1) for n in (smc, hr))  # every bead: a draw's fraction
    assert same_law_pvalue(a, b) > ALPHA
