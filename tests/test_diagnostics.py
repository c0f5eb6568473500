"""Split R-hat and effective sample size (granlp.diagnostics)."""

import math

import numpy as np
import pytest

from granlp.diagnostics import (autocorrelation, chain_verdict, convergence_verdict, ess, mcse_mean, rhat, split_chains,
                                summarize, rhat_noise_limits, rhat_noise_floor, same_law_pvalue)
from scipy import stats


def _ar1(rng, phi, m, n):
    x = np.empty((m, n))
    x[:, 0] = rng.standard_normal(m) / math.sqrt(1 - phi ** 2)
    e = rng.standard_normal((m, n))
    for t in range(1, n):
        x[:, t] = phi * x[:, t - 1] + e[:, t]
    return x


def test_iid_chains():
    rng = np.random.default_rng(0)
    x = rng.standard_normal((4, 2000))
    assert rhat(x) < 1.01 and rhat(x, "split") < 1.01
    for method in ("bulk", "mean"):
        assert 0.85 * x.size < ess(x, method) < 1.15 * x.size


@pytest.mark.parametrize("phi", [0.5, 0.9])
def test_ar1_ess_matches_theory(phi):
    # ESS of an AR(1) chain: N (1 - phi) / (1 + phi)
    rng = np.random.default_rng(1)
    x = _ar1(rng, phi, 4, 20000)
    want = x.size * (1 - phi) / (1 + phi)
    assert 0.8 * want < ess(x, "mean") < 1.2 * want
    assert 0.8 * want < ess(x, "bulk") < 1.2 * want
    assert rhat(x) < 1.01


def test_rhat_detects_unmixed_chains():
    rng = np.random.default_rng(2)
    x = rng.standard_normal((4, 500))
    x[0] += 2.0  # one chain elsewhere
    assert rhat(x) > 1.1 and rhat(x, "split") > 1.1
    # a trend within each chain: split R-hat sees it although the chains agree
    y = rng.standard_normal((4, 500)) + np.linspace(0, 4, 500)
    assert rhat(y) > 1.1
    # a difference in scale only: the folded (tail) R-hat sees it, the classic one less
    z = rng.standard_normal((4, 2000))
    z[:2] *= 3.0
    assert rhat(z) > 1.05


def test_ess_small_for_stuck_chain_and_nan_for_constant():
    rng = np.random.default_rng(3)
    x = _ar1(rng, 0.999, 2, 2000)
    assert ess(x, "mean") < 100
    assert math.isnan(ess(np.ones((2, 10)))) and math.isnan(rhat(np.ones((2, 10))))


def test_helpers():
    x = np.arange(20.0).reshape(2, 10)
    s = split_chains(x)
    assert s.shape == (4, 5)
    np.testing.assert_array_equal(s[0], np.arange(5.0))
    np.testing.assert_array_equal(s[2], np.arange(5.0, 10.0))
    rng = np.random.default_rng(4)
    a = autocorrelation(_ar1(rng, 0.8, 1, 50000))[0]
    np.testing.assert_allclose(a[:4], 0.8 ** np.arange(4), atol=0.03)
    y = rng.standard_normal((4, 1000))
    assert abs(mcse_mean(y) - 1 / math.sqrt(4000)) < 0.003
    out = summarize({"y": y})
    assert set(out["y"]) == {"mean", "sd", "mcse", "ess_bulk", "ess_tail", "ess_mean", "rhat"}
    with pytest.raises(ValueError):
        rhat(np.ones((2, 2)))


def test_agrees_with_arviz_if_installed():
    az = pytest.importorskip("arviz")
    rng = np.random.default_rng(5)
    x = _ar1(rng, 0.7, 4, 3000)
    assert ess(x, "bulk") == pytest.approx(float(az.ess(x, method="bulk")), rel=0.02)
    assert ess(x, "mean") == pytest.approx(float(az.ess(x, method="mean")), rel=0.02)
    assert rhat(x) == pytest.approx(float(az.rhat(x, method="rank")), abs=1e-3)
    assert ess(x, "tail") == pytest.approx(float(az.ess(x, method="tail")), rel=0.05)


def test_rhat_noise_floor_matches_independent_draws():
    """The floor is where independent draws pass the R-hat test with the stated probability.

    120 runs of 4 chains of independent normal draws, 12 quantities each: at the
    floor's ESS (about 880) the pass rate should be near 95 %; at 400 draws, far
    below (the leading-order formula gives 29 %).  Tolerances: binomial errors of 120
    runs (about 2 % at 95 %, 4 % at 30 %) plus the formula's leading-order error.
    """
    from granlp.diagnostics import RHAT_MAX, rhat_noise_floor

    floor = rhat_noise_floor(4, 12)
    assert 800 < floor < 1000
    assert rhat_noise_floor(4, 12, confidence=0.5) < floor < rhat_noise_floor(4, 24)
    assert rhat_noise_floor(4, 12, rhat_max=1.05) < floor / 4
    rng = np.random.default_rng(7)

    def pass_rate(per_chain, runs=120):
        ok = 0
        for _ in range(runs):
            ok += all(rhat(rng.standard_normal((4, per_chain))) <= RHAT_MAX for _ in range(12))
        return ok / runs

    assert 0.85 <= pass_rate(int(round(floor / 4))) <= 1.0
    assert pass_rate(100) <= 0.45
    with pytest.raises(ValueError, match="n_chains"):
        rhat_noise_floor(0, 12)


def test_verdict_says_when_the_ess_is_below_the_noise_floor():
    rng = np.random.default_rng(3)
    stuck = np.cumsum(rng.normal(size=(4, 200)), axis=1) + 10 * np.arange(4)[:, None]
    bad = dict(chain_verdict(summarize({"y": stuck})), chains=4, per_chain=200)
    assert bad["n_quantities"] == 1
    line = convergence_verdict(bad)
    assert line.startswith("chains: NOT converged") and "even independent draws fail" in line
    # a run with plenty of effective draws that still fails gets no such excuse
    far = dict(bad, min_ess_bulk=5000.0)
    assert "even independent draws" not in convergence_verdict(far)


def test_rhat_noise_limits_hold_stationary_chains():
    # the R-hat noise of a pilot run: 11 quantities, 4 chains of 160 states of an AR(1)
    # process with tau = 13: stationary chains exceed some limit in at most a few % of
    # pilots (the alarm is 1 %, the chi-square law of the split-chain means an approximation)
    rng = np.random.default_rng(11)
    rho = 12 / 14  # tau = (1 + rho) / (1 - rho) = 13
    reps, fails = 150, 0
    for _ in range(reps):
        d = {f"q{k}": _ar1(rng, rho, 4, 160) for k in range(11)}
        lim = rhat_noise_limits(d, alarm=0.01)
        fails += any(rhat(v) > lim[k] for k, v in d.items())
    assert fails <= 0.05 * reps
    # independent draws: the law of rhat_noise_floor (its number of draws passes 1.01
    # with probability 95 %, so the 95 % limit at that number is about 1.01)
    n = int(rhat_noise_floor(4, 11, 1.01, 0.95) / 8)
    iid = {f"q{k}": rng.standard_normal((4, 2 * n)) for k in range(11)}
    lim = np.array(list(rhat_noise_limits(iid, alarm=0.05).values()))
    assert np.all(np.abs(lim - 1.01) < 0.003)
    # more draws, a tighter limit
    long = rhat_noise_limits({"a": _ar1(rng, rho, 4, 160), "b": _ar1(rng, rho, 4, 1600)})
    assert long["a"] > long["b"] > 1
    with pytest.raises(ValueError, match="alarm"):
        rhat_noise_limits(iid, alarm=1.5)


def test_same_law_pvalue_allows_for_autocorrelation():
    # two runs of the same AR(1) law (4 chains of 200 draws): with phi = 0.9 (tau = 19)
    # the pooled KS test rejects most pairs at 1 % (measured 0.55), same_law_pvalue at
    # most about 1 % (measured none of these 200 pairs: Bonferroni over correlated
    # thresholds is conservative; 12 % below 0.2). Errors from the draws' count instead
    # of their ESS reject 0.67 of them
    rng = np.random.default_rng(5)
    reps = 200
    ours, ks = [], []
    for _ in range(reps):
        a, b = _ar1(rng, 0.9, 4, 200), _ar1(rng, 0.9, 4, 200)
        ours.append(same_law_pvalue(a, b))
        ks.append(stats.ks_2samp(a.ravel(), b.ravel()).pvalue)
    ours, ks = np.array(ours), np.array(ks)
    assert np.mean(ours < 0.01) <= 0.04 and np.mean(ours < 0.2) > 0.05  # calibrated, not blind
    assert np.mean(ks < 0.01) > 0.3
    # independent draws: as often as KS below 5 %
    iid = [same_law_pvalue(rng.standard_normal((4, 100)), rng.standard_normal((4, 100))) for _ in range(reps)]
    assert 0.01 <= np.mean(np.array(iid) < 0.05) <= 0.1


def test_same_law_pvalue_sees_a_difference():
    rng = np.random.default_rng(6)
    a = _ar1(rng, 0.5, 4, 500) * math.sqrt(0.75)  # unit variance
    assert same_law_pvalue(a, rng.standard_normal((3, 700))) > 1e-3
    assert same_law_pvalue(a, rng.standard_normal((3, 700)) + 0.3) < 1e-6  # shifted
    assert same_law_pvalue(a, 2 * rng.standard_normal((3, 700))) < 1e-6  # wider, same mean and median
    # k values per draw: a draw's 20 values are one law, shared by both runs
    x = rng.standard_normal((4, 50, 20))
    assert same_law_pvalue(x, rng.standard_normal((4, 50, 20))) > 1e-3
    assert same_law_pvalue(x, rng.exponential(size=(4, 50, 20)) - 1) < 1e-6  # same mean and variance, skewed
    # identical constant runs are the same law; different constants are not
    assert same_law_pvalue(np.ones((2, 8)), np.ones((3, 9))) == 1.0
    assert same_law_pvalue(np.ones((2, 8)), np.zeros((3, 9))) == 0.0


@pytest.mark.parametrize("bad,match", [
    (dict(x=np.zeros((2, 3))), "at least 4 draws"), (dict(x=np.full((2, 8), np.nan)), "not finite"),
    (dict(probs=(0.5, 1.0)), "quantile levels"), (dict(probs=()), "quantile levels")])
def test_same_law_pvalue_refuses_bad_input(bad, match):
    args = dict(x=np.zeros((2, 8)), y=np.zeros((2, 8)), probs=(0.5,))
    args.update(bad)
    with pytest.raises(ValueError, match=match):
        same_law_pvalue(args["x"], args["y"], probs=args["probs"])
