"""The uniform (flat-measure) sampler: hit-and-run in the p coordinates."""

import pathlib
import sys
import warnings

import numpy as np
import pytest
from scipy import stats

from granlp import Problem, SequentialBuilder, check, load, slab
from granlp.cli import main
from granlp.equations import p_interval
from granlp.errors import InvalidParameterError, NetworkViolationError
from granlp.samplers import get_sampler
from granlp.samplers.uniform import (
    ConvergenceWarning,
    UniformSampler,
    free_parameters,
    frictionless_p,
    halfspaces,
)

sys.path.insert(0, str(pathlib.Path(__file__).parent))
from polytope_reference import rejection_samples  # noqa: E402

#: Significance level of every chi-square test below: a correct sampler fails one
#: of them with probability 1e-3 (for a fixed seed: never, the runs are reproducible).
ALPHA = 1e-3


def _quiet_run(sampler, count, seed):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        return sampler.run(count, seed=seed)




def _flat_p(nets):
    mask = nets.geometry.mask
    return free_parameters(nets)[:, mask]


def test_registered_options_and_errors():
    assert get_sampler("uniform") is UniformSampler
    pr = Problem.create(slab(3, 4), 0.3)
    s = UniformSampler(pr, chains=2)
    assert s.adaptive and s.options()["thin"] is None  # default: from the measured autocorrelation
    s = UniformSampler(pr, chains=2, thin=pr.n_beads)  # the fixed schedule
    assert not s.adaptive and s.thin == pr.n_beads and s.burn_in == 100 * s.thin
    for bad in ({"direction": "diagonal"}, {"chains": 0}, {"thin": 0},
                {"beads": [(9, 0)]}, {"f_bins": [1.0, 0.5]}, {"start": "random"}):
        with pytest.raises(InvalidParameterError):
            UniformSampler(pr, **bad)


def test_frictionless_start_is_inside_and_exact():
    pr = Problem.create(slab(5, 6, lid=2.0), 0.3)
    s = UniformSampler(pr)
    q1, q2, s1, s2 = s.forces(frictionless_p(pr.geometry))
    Q = q1 + q2
    np.testing.assert_allclose(Q.sum(axis=1), pr.geometry.layer_load())
    np.testing.assert_allclose(s1, q1 / np.sqrt(3))
    A, b = halfspaces(pr)
    assert np.all(A @ frictionless_p(pr.geometry).ravel() < b)


def test_one_bead_p_is_flat():
    # One bead under a lid: p is uniform on its interval (eqs. 5-8).  Coordinate
    # hit-and-run on one bead draws independent points; chi-square on 20 bins.
    pr = Problem.create(slab(1, 1, lid=1.0), 0.5)
    nets = _quiet_run(UniformSampler(pr, chains=2, thin=1, burn_in=0), 4000, seed=3)
    a1, b1, a2, b2 = pr.slopes
    lo, hi = p_interval.py_func(1.0, 1.0, 0.0, a1, b1, a2, b2)
    p = _flat_p(nets)[:, 0]
    assert lo <= p.min() and p.max() <= hi
    counts, _ = np.histogram(p, bins=20, range=(lo, hi))
    assert stats.chisquare(counts).pvalue > ALPHA
    # the test can fail: a histogram squeezed towards the centre is rejected
    squeezed, _ = np.histogram(lo + (hi - lo) * stats.beta(1.3, 1.3).rvs(4000, random_state=0), bins=20, range=(lo, hi))
    assert stats.chisquare(squeezed).pvalue < ALPHA


def test_two_bead_piling_joint_is_flat():
    # A 1-wide, 2-deep slab: the two beads' intervals do not interact (Sigma = 0), the
    # polytope is a rectangle; the joint histogram on 5 x 5 cells must be flat.
    pr = Problem.create(slab(1, 2), 0.5)
    for direction in ("coordinate", "hitrun"):
        nets = _quiet_run(UniformSampler(pr, chains=2, thin=5, burn_in=20, direction=direction), 5000, seed=4)
        p = _flat_p(nets)
        A, b = halfspaces(pr)
        assert np.all(p @ A.T <= b + 1e-12)
        h, _, _ = np.histogram2d(p[:, 0], p[:, 1], bins=5)
        assert stats.chisquare(h.ravel()).pvalue > ALPHA, direction


@pytest.mark.parametrize("direction,compensation", [("coordinate", None), ("coordinate", 0.0), ("mixed", None)])
def test_coupled_piling_matches_rejection_sampling(direction, compensation):
    # A 2 x 3 slab (6 beads, coupled through Sigma and q): each p marginal of the chain
    # against exact rejection samples, two-sample chi-square on 8 quantile bins.
    pr = Problem.create(slab(2, 3), 0.4)
    kw = {} if compensation is None else {"compensation": compensation}
    nets = _quiet_run(UniformSampler(pr, chains=4, thin=60, burn_in=600, direction=direction, **kw), 4000, seed=5)
    p = _flat_p(nets)
    ref = rejection_samples(pr, 4000, seed=6)
    for k in range(p.shape[1]):
        edges = np.quantile(ref[:, k], np.linspace(0, 1, 9))
        edges[0], edges[-1] = -np.inf, np.inf
        table = np.stack([np.histogram(p[:, k], edges)[0], np.histogram(ref[:, k], edges)[0]])
        assert stats.chi2_contingency(table)[1] > ALPHA, k


def test_the_comparison_detects_another_measure():
    # The same comparison rejects the sequential builder (p uniform in each bead's
    # interval, not flat on the polytope): the test above can fail.
    pr = Problem.create(slab(2, 3), 0.4)
    p = _flat_p(SequentialBuilder(pr).run(1500, seed=7))
    ref = rejection_samples(pr, 4000, seed=6)
    pvals = []
    for k in range(p.shape[1]):
        edges = np.quantile(ref[:, k], np.linspace(0, 1, 9))
        edges[0], edges[-1] = -np.inf, np.inf
        table = np.stack([np.histogram(p[:, k], edges)[0], np.histogram(ref[:, k], edges)[0]])
        pvals.append(stats.chi2_contingency(table)[1])
    assert min(pvals) < ALPHA


@pytest.mark.parametrize("engine", ["cone", "table"])
def test_rhat_converged_and_short_runs(engine):
    # converged: a 3 x 4 slab, long chains (10 sweeps between networks)
    pr = Problem.create(slab(3, 4), 0.4)
    s = UniformSampler(pr, chains=4, thin=120, burn_in=2400, engine=engine)
    with warnings.catch_warnings():
        warnings.simplefilter("error", ConvergenceWarning)
        s.run(800, seed=8)
    d = s.diagnostics
    assert d["max_rhat"] < 1.02 and d["min_ess_bulk"] > 200
    # deliberately short: a 15 x 30 slab, no burn-in, 40 steps between networks, from
    # four different sequential-builder networks
    short = UniformSampler(Problem.create(slab(15, 30), 0.4), chains=4, thin=40, burn_in=0, engine=engine)
    with pytest.warns(ConvergenceWarning):
        nets = short.run(80, seed=9)
    assert short.diagnostics["max_rhat"] > 1.2
    assert nets.info["diagnostics"]["max_rhat"] == short.diagnostics["max_rhat"]


def test_reproducible_and_seeded_per_chain():
    pr = Problem.create(slab(4, 5), 0.3)
    s = UniformSampler(pr, chains=3, thin=20, burn_in=50)
    a = _quiet_run(s, 12, seed=10)
    b = _quiet_run(s, 12, seed=10)
    np.testing.assert_array_equal(a.s1, b.s1)
    assert not np.array_equal(a.s1, _quiet_run(s, 12, seed=11).s1)
    assert list(a.effort["chain"]) == [0] * 4 + [1] * 4 + [2] * 4
    # chains are distinct
    assert not np.allclose(a.s1[0], a.s1[4])
    c = _quiet_run(s, 10, seed=10)  # 4 per chain, the last chain truncated
    assert len(c) == 10
    np.testing.assert_array_equal(c.s1[:8], a.s1[:8])


def test_every_network_verified(monkeypatch):
    pr = Problem.create(slab(3, 3), 0.3)
    s = UniformSampler(pr, chains=2, thin=5, burn_in=5)
    good = s.forces

    def broken(p):
        q1, q2, s1, s2 = good(p)
        return q1, q2, s1 + 0.05, s2  # horizontal balance violated
    monkeypatch.setattr(s, "forces", broken)
    with pytest.raises(NetworkViolationError):
        s.run(8, seed=0)


def test_networks_are_exact_and_heap_and_centre_start():
    from granlp import heap

    pr = Problem.create(heap(10), 0.5)
    s = UniformSampler(pr, chains=2, thin=30, burn_in=100, start="centre", direction="mixed")
    nets = _quiet_run(s, 10, seed=12)
    rep = check(nets)
    assert rep.ok and max(v for k, v in rep.max_residual.items() if "balance" in k) < 1e-12
    np.testing.assert_allclose((nets.charge * pr.geometry.mask).sum(axis=-1)[0], pr.geometry.layer_load())


def test_cli(tmp_path):
    out = tmp_path / "u.npz"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        rc = main(["sample", "--sampler", "uniform", "--mu", "0.4", "--width", "4", "--depth", "5",
                   "--count", "16", "--seed", "1", "--chains", "2", "--thin", "20", "--burn-in", "200",
                   "--direction", "coordinate", "--out", str(out), "--no-progress"])
    assert rc == 0
    nets = load(out)
    assert nets.sampler == "uniform" and len(nets) == 16
    assert nets.info["chains"] == 2 and nets.info["thin"] == 20
    assert "max_rhat" in nets.info["diagnostics"]
    assert check(out).ok


def test_lp_start_and_refusal_of_a_flat_polytope():
    pr = Problem.create(slab(4, 4), 0.4)
    s = UniformSampler(pr, chains=2, thin=20, burn_in=100, start="lp")
    p = s.lp_centre()
    A, b = halfspaces(pr)
    assert np.all(A @ p.ravel() < b)
    nets = _quiet_run(s, 8, seed=1)
    assert s.diagnostics["starts"] == ["lp", "lp"] and check(nets).ok
    assert len(_quiet_run(UniformSampler(pr, chains=2, thin=5, burn_in=0), 8, seed=0)) == 8
    # a point load without gravity: contact laws at the cone's edges are equalities
    flat = Problem.create(slab(15, 3, lid=0.0, overload=(7, 10.0), weight=0.0), 0.4)
    with pytest.raises(InvalidParameterError, match="no interior"):
        _quiet_run(UniformSampler(flat, chains=1, thin=5, burn_in=0), 4, seed=0)


def test_same_marginals_as_hopsy():
    # hopsy (optional: pip install hopsy) samples the same polytope A p <= b with its own
    # coordinate hit-and-run; means of every p agree within 4.5 combined Monte Carlo
    # errors (12 comparisons; the errors from the ESS of each run).
    hopsy = pytest.importorskip("hopsy")
    from granlp.diagnostics import ess

    pr = Problem.create(slab(3, 4), 0.4)
    A, b = halfspaces(pr)
    mask = pr.geometry.mask
    s = UniformSampler(pr, chains=4, thin=24, burn_in=2400)
    mine = free_parameters(_quiet_run(s, 4000, seed=13))[:, mask].reshape(4, 1000, -1)
    theirs = []
    for c in range(4):
        start = s.start_point(np.random.default_rng(c))[0][mask]
        mc = hopsy.MarkovChain(hopsy.Problem(A, b), proposal=hopsy.UniformCoordinateHitAndRunProposal,
                               starting_point=start)
        rng = hopsy.RandomNumberGenerator(100 + c)
        hopsy.sample(mc, rng, n_samples=1, thinning=2400)
        theirs.append(hopsy.sample(mc, rng, n_samples=1000, thinning=24)[1][0])
    theirs = np.stack(theirs)
    for k in range(mine.shape[2]):
        a, h = mine[:, :, k], theirs[:, :, k]
        err = np.hypot(a.std() / np.sqrt(ess(a, "mean")), h.std() / np.sqrt(ess(h, "mean")))
        assert abs(a.mean() - h.mean()) < 4.5 * err, k
