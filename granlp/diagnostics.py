"""Convergence diagnostics of Markov chains: split R-hat and effective sample size.

A small, tested implementation of the estimators of Vehtari, Gelman, Simpson,
Carpenter and Buerkner, "Rank-normalization, folding, and localization: an improved
R-hat for assessing convergence of MCMC", Bayesian Analysis 16 (2021) 667 (the ones
Stan and ArviZ use), so that granlp needs no extra dependency:

- :func:`rhat`: split R-hat, by default rank-normalised and folded (the maximum of
  the bulk and tail values, ``method="rank"``), or the classic split R-hat
  (``method="split"``);
- :func:`ess`: effective sample size from the multi-chain autocorrelation with
  Geyer's initial monotone sequence, on split chains, optionally of the
  rank-normalised draws (``method="bulk"``, the default) or of the raw draws
  (``method="mean"``, the ESS relevant to the Monte Carlo error of a mean);
- :func:`mcse_mean`: Monte Carlo standard error of the mean, ``sd / sqrt(ESS)``;
- :func:`summarize`: all of these for several named quantities (with the tail ESS,
  ``method="tail"``: the smaller ESS of the indicators of the 5 % and 95 % quantiles);
- :func:`chain_verdict` and :func:`convergence_verdict`: whether a run's chains
  converged, as a dict and as one readable line (what the command line and the
  comparison report print); :class:`ConvergenceWarning` carries that line;
- :func:`rhat_noise_floor`: the effective sample size below which even independent
  draws fail the R-hat test by chance (the test's own noise);
- :func:`same_law_pvalue`: a two-sample test of two runs of chains (do they sample
  the same law?) whose p-value allows for the draws' autocorrelation, where a
  Kolmogorov-Smirnov test of the pooled draws would treat them as independent.

Every function takes draws of one scalar quantity as an array of shape
``(n_chains, n_draws)``.
"""

import math

import numpy as np
from scipy import special

from ._docstrings import fill_doc

__all__ = ["rhat", "ess", "mcse_mean", "autocorrelation", "split_chains", "rank_normalize", "summarize",
           "chain_verdict", "convergence_verdict", "rhat_noise_floor", "rhat_noise_limits", "same_law_pvalue",
           "ConvergenceWarning", "RHAT_MAX", "LAW_PROBS"]

#: Largest R-hat of a converged run (Vehtari et al. 2021 recommend 1.01).
RHAT_MAX = 1.01
#: Pooled quantiles at which :func:`same_law_pvalue` compares two runs.
LAW_PROBS = (0.1, 0.25, 0.5, 0.75, 0.9)


class ConvergenceWarning(UserWarning):
    """Markov chains whose diagnostics do not pass the R-hat threshold.

    The message is the one-line verdict of :func:`convergence_verdict`.
    """


def _as_chains(x):
    x = np.asarray(x, dtype=float)
    if x.ndim == 1:
        x = x[None]
    if x.ndim != 2:
        raise ValueError(f"draws must have shape (n_chains, n_draws), got {x.shape}")
    if x.shape[1] < 4:
        raise ValueError(f"need at least 4 draws per chain, got {x.shape[1]}")
    return x


@fill_doc
def split_chains(x):
    """Split each chain in two halves: ``(m, n) -> (2m, n // 2)`` (the middle draw of an odd ``n`` is dropped).

    %(draws)s

    Returns
    -------
    numpy.ndarray, shape (2 n_chains, n_draws // 2)
    """
    x = _as_chains(x)
    h = x.shape[1] // 2
    return np.concatenate([x[:, :h], x[:, x.shape[1] - h:]], axis=0)


def rank_normalize(x):
    """Rank-normalised draws: ``Phi^-1((r - 3/8) / (S + 1/4))`` with pooled ranks ``r`` (average ties).

    Parameters
    ----------
    x : array_like
        Draws of any shape; ``S`` is their number.

    Returns
    -------
    numpy.ndarray, same shape
    """
    from scipy.stats import rankdata

    x = np.asarray(x, dtype=float)
    r = rankdata(x, method="average").reshape(x.shape)
    return special.ndtri((r - 0.375) / (x.size + 0.25))


def _rhat_basic(x):
    m, n = x.shape
    means = x.mean(axis=1)
    W = x.var(axis=1, ddof=1).mean()
    B = n * means.var(ddof=1)
    if W == 0.0:
        return 1.0 if B == 0.0 else math.inf
    var_plus = (n - 1) / n * W + B / n
    return float(math.sqrt(var_plus / W))


def rhat(x, method="rank"):
    """Potential scale reduction factor of draws ``x``, shape ``(n_chains, n_draws)``.

    Parameters
    ----------
    x : array_like
    method : {"rank", "split"}
        ``"rank"`` (default): the rank-normalised split R-hat and its folded
        version (``|x - median|``), the larger of the two (Vehtari et al. 2021);
        ``"split"``: the classic split R-hat of Gelman et al.

    Returns
    -------
    float
        Close to 1 (below about 1.01) for chains that have mixed; clearly above 1
        when the chains (or their halves) sample different regions.  ``nan`` when
        every draw is identical.
    """
    x = _as_chains(x)
    if np.all(x == x.flat[0]):
        return math.nan
    if method == "split":
        return _rhat_basic(split_chains(x))
    if method != "rank":
        raise ValueError(f"method must be 'rank' or 'split', got {method!r}")
    s = split_chains(x)
    bulk = _rhat_basic(rank_normalize(s))
    tail = _rhat_basic(rank_normalize(np.abs(s - np.median(s))))
    return max(bulk, tail)


@fill_doc
def autocorrelation(x):
    """Autocorrelation of each chain at every lag (FFT).

    %(draws)s

    Returns
    -------
    numpy.ndarray, shape (n_chains, n_draws)
        Lag 0 first (1 by construction).
    """
    x = _as_chains(x)
    m, n = x.shape
    y = x - x.mean(axis=1, keepdims=True)
    nfft = 1 << (2 * n - 1).bit_length()
    f = np.fft.rfft(y, n=nfft, axis=1)
    acov = np.fft.irfft(f * np.conj(f), n=nfft, axis=1)[:, :n] / n
    with np.errstate(invalid="ignore", divide="ignore"):
        return acov / acov[:, :1]


def _ess_basic(x):
    m, n = x.shape
    y = x - x.mean(axis=1, keepdims=True)
    nfft = 1 << (2 * n - 1).bit_length()
    f = np.fft.rfft(y, n=nfft, axis=1)
    acov = np.fft.irfft(f * np.conj(f), n=nfft, axis=1)[:, :n] / n  # biased autocovariance
    chain_var = acov[:, 0] * n / (n - 1)
    mean_var = chain_var.mean()
    var_plus = mean_var * (n - 1) / n
    if m > 1:
        var_plus += x.mean(axis=1).var(ddof=1)
    if var_plus <= 0.0:
        return math.nan
    rho = 1.0 - (mean_var - acov.mean(axis=0)) / var_plus
    rho[0] = 1.0
    # Geyer's initial positive sequence on pairs, then made monotone
    npairs = n // 2
    P = rho[0: 2 * npairs: 2] + rho[1: 2 * npairs: 2]
    k_end = npairs
    for k in range(1, npairs):
        if P[k] < 0.0:
            k_end = k
            break
    P = P[:k_end]
    P = np.minimum.accumulate(P)
    tau = -1.0 + 2.0 * P.sum()
    tau = max(tau, 1.0 / math.log10(m * n))  # Stan's cap on antithetic chains
    return float(m * n / tau)


def ess(x, method="bulk"):
    """Effective sample size of draws ``x``, shape ``(n_chains, n_draws)``.

    Parameters
    ----------
    x : array_like
    method : {"bulk", "tail", "mean"}
        ``"bulk"`` (default): of the rank-normalised split chains (robust, what
        ArviZ calls bulk ESS); ``"tail"``: the smaller ESS of the indicators
        ``x <= q05`` and ``x >= q95`` (the 5 % and 95 % quantiles, Vehtari et al.
        2021), which sees the mixing of the tails; ``"mean"``: of the raw split
        chains, the one that sets the Monte Carlo error of the mean.

    Returns
    -------
    float
        Between about 0 (chains stuck) and somewhat above ``n_chains * n_draws``
        (antithetic chains); ``nan`` when every draw is identical.
    """
    x = _as_chains(x)
    if np.all(x == x.flat[0]):
        return math.nan
    s = split_chains(x)
    if method == "tail":
        lo, hi = np.quantile(x, [0.05, 0.95])
        out = []
        for ind in (s <= lo, s >= hi):
            ind = ind.astype(float)
            out.append(math.nan if np.all(ind == ind.flat[0]) else _ess_basic(ind))
        out = [e for e in out if e == e]
        return min(out) if out else math.nan
    if method == "bulk":
        s = rank_normalize(s)
    elif method != "mean":
        raise ValueError(f"method must be 'bulk', 'tail' or 'mean', got {method!r}")
    return _ess_basic(s)


@fill_doc
def mcse_mean(x):
    """Monte Carlo standard error of the mean of ``x``: ``sd / sqrt(ess(x, "mean"))``.

    %(draws)s

    Returns
    -------
    float
        In the units of ``x``.
    """
    x = _as_chains(x)
    return float(x.std(ddof=1) / math.sqrt(ess(x, method="mean")))


def summarize(draws):
    """Diagnostics of several quantities.

    Parameters
    ----------
    draws : dict of str -> array_like (n_chains, n_draws)

    Returns
    -------
    dict of str -> dict
        For each quantity: ``mean``, ``sd``, ``mcse`` (of the mean), ``ess_bulk``,
        ``ess_tail``, ``ess_mean``, ``rhat`` (rank-normalised split R-hat).
    """
    out = {}
    for name, x in draws.items():
        x = _as_chains(x)
        e = ess(x, "mean")
        out[name] = {
            "mean": float(x.mean()),
            "sd": float(x.std(ddof=1)),
            "mcse": float(x.std(ddof=1) / math.sqrt(e)) if e == e and e > 0 else math.nan,
            "ess_bulk": ess(x, "bulk"),
            "ess_tail": ess(x, "tail"),
            "ess_mean": e,
            "rhat": rhat(x),
        }
    return out


def rhat_noise_floor(n_chains, n_quantities, rhat_max=RHAT_MAX, confidence=0.95):
    """Effective draws needed for independent draws to pass the R-hat test, by chance alone.

    R-hat is itself an estimate: even for independent draws it exceeds 1 by a random
    amount that shrinks like ``1 / ESS``.  For ``M = 2 n_chains`` split chains of
    ``n`` independent normal draws each, the between-chain variance of the split
    means is ``sigma^2 chi2_{M-1} / ((M - 1) n)``, so ``R-hat^2 = 1 + (chi2_{M-1} /
    (M - 1) - 1) / n`` to leading order.  The rank-normalised R-hat of
    :func:`rhat` is the larger of two such statistics (bulk and folded), so a run
    diagnosing ``n_quantities`` quantities passes when ``2 n_quantities`` nearly
    independent chi-square variables stay below ``(M - 1) (1 + n (rhat_max^2 - 1))``.
    This returns the total ``M n`` for which that happens with probability
    ``confidence``: below it, a "not converged" verdict may be the test's noise.

    Parameters
    ----------
    n_chains : int
        Chains (before splitting), at least 1.
    n_quantities : int
        Diagnosed quantities, at least 1.
    rhat_max : float
        The test's threshold (default :data:`RHAT_MAX`), above 1.
    confidence : float
        Probability, in (0, 1), that independent draws pass.

    Returns
    -------
    float
        Effective draws over all chains (e.g. about 880 for 4 chains, 12 quantities,
        1.01 and 95 %: with 400 independent draws such a run fails in about 3 runs
        out of 4).
    """
    m = 2 * int(n_chains)
    q = int(n_quantities)
    if m < 2 or q < 1 or not rhat_max > 1 or not 0 < confidence < 1:
        raise ValueError("rhat_noise_floor needs n_chains >= 1, n_quantities >= 1, rhat_max > 1, 0 < confidence < 1")
    x = special.chdtri(m - 1, 1.0 - confidence ** (1.0 / (2 * q)))
    n = (x / (m - 1) - 1.0) / (rhat_max ** 2 - 1.0)
    return float(m * n)


def rhat_noise_limits(draws, alarm=0.01):
    """The R-hat of each quantity that stationary chains of the same autocorrelation exceed only by chance.

    The counterpart of :func:`rhat_noise_floor` for short, autocorrelated chains (a
    pilot run): for ``M = 2 n_chains`` split chains of ``n`` draws, ``R-hat^2 = 1 -
    1/n + B / (n W)``, and for stationary chains the variance of a split chain's mean
    is ``W tau / n`` times ``X = chi2_{M-1} / (M - 1)``, ``tau`` the integrated
    autocorrelation time in draws.  With ``tau = M n / ESS`` (the bulk ESS,
    :func:`ess`), ``R-hat^2 - 1 = M X / ESS - 1 / n``, ``X`` taken at its ``1 - alarm
    / (2 q)`` quantile (``q`` quantities, each with a bulk and a folded R-hat;
    Bonferroni).  For independent draws this is the law :func:`rhat_noise_floor`
    uses.  A chain displaced from the others lowers the ESS and so raises the limit:
    what catches it is a length test in the same ESS (at least so many ``tau``), as
    in the uniform sampler's pilot.

    Parameters
    ----------
    draws : dict of str -> array_like, shape (n_chains, n_draws)
        As :func:`summarize`.
    alarm : float
        Probability, in (0, 1), that stationary chains exceed some quantity's limit.

    Returns
    -------
    dict of str -> float
        The limit of each quantity (``inf`` when its ESS is not positive).
    """
    if not 0 < alarm < 1:
        raise ValueError(f"alarm must be in (0, 1), got {alarm!r}")
    q = max(len(draws), 1)
    out = {}
    for name, x in draws.items():
        m, n = split_chains(x).shape
        e = ess(x, "bulk")
        if m < 2 or not e > 0:
            out[name] = math.inf
            continue
        x_q = special.chdtri(m - 1, alarm / (2 * q)) / (m - 1)
        out[name] = math.sqrt(max(1.0 + m * x_q / e - 1.0 / n, 1.0))
    return out


def _cdf_chains(x, name):
    x = np.asarray(x, dtype=float)
    if x.ndim == 2:
        x = x[..., None]
    if x.ndim != 3 or x.shape[1] < 4 or x.shape[2] < 1:
        raise ValueError(f"{name} must have shape (n_chains, n_draws) or (n_chains, n_draws, k) with at least "
                         f"4 draws per chain, got {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError(f"{name} has values that are not finite")
    return x


def same_law_pvalue(x, y, probs=LAW_PROBS):
    """p-value of the hypothesis that two runs of chains sample the same law, autocorrelation allowed for.

    At each threshold ``t`` (the pooled quantiles ``probs`` of all values of both
    runs) the two runs' empirical distribution functions ``F(t)`` are compared: each
    draw gives the fraction of its ``k`` values at most ``t`` (a scalar chain
    quantity), ``F(t)`` is its mean and its error :func:`mcse_mean`, from the ESS of
    that indicator, so that correlated draws count for what they are worth.  The
    difference over its error is a standard normal under the hypothesis (for ESS of
    some tens and more); the p-value is the smallest two-sided one over the
    thresholds times their number (Bonferroni).

    Parameters
    ----------
    x, y : array_like, shape (n_chains, n_draws) or (n_chains, n_draws, k)
        The draws of the two runs (their chains and draws may differ in number); a
        last axis holds ``k`` values per draw of one law (e.g. ``f`` at every bead
        of a layer).  At least 4 draws per chain, finite.
    probs : sequence of float
        Pooled quantiles, in (0, 1), at which to compare.

    Returns
    -------
    float
        In [0, 1].  Small when the runs differ, or when a run has not converged.
    """
    x, y = _cdf_chains(x, "x"), _cdf_chains(y, "y")
    probs = np.asarray(probs, dtype=float).ravel()
    if probs.size == 0 or not np.all((probs > 0) & (probs < 1)):
        raise ValueError(f"probs must be quantile levels in (0, 1), got {probs.tolist()}")
    ts = np.quantile(np.concatenate([x.ravel(), y.ravel()]), probs)
    p = []
    for t in ts:
        fx, fy = (np.mean(v <= t, axis=2) for v in (x, y))
        d = fx.mean() - fy.mean()
        var = sum(mcse_mean(f) ** 2 for f in (fx, fy) if np.ptp(f) > 0)
        if var > 0:
            p.append(math.erfc(abs(d) / math.sqrt(2 * var)))
        else:
            p.append(1.0 if d == 0 else 0.0)
    return float(min(1.0, len(p) * min(p)))


def chain_verdict(quantities, rhat_max=RHAT_MAX):
    """Whether chains converged, from :func:`summarize` of their diagnosed quantities.

    Parameters
    ----------
    quantities : dict of str -> dict
        :func:`summarize` output (``rhat``, ``ess_bulk``, ``ess_tail`` per quantity).
    rhat_max : float
        Largest R-hat of a converged run (default :data:`RHAT_MAX`).

    Returns
    -------
    dict
        ``max_rhat`` and the quantity it belongs to (``worst``), ``min_ess_bulk``,
        ``min_ess_tail`` (nan where undefined), ``rhat_max`` and ``converged``
        (``max_rhat <= rhat_max``; False when no R-hat could be computed), and
        ``n_quantities``.
    """
    def best(key, pick):
        vals = [(v[key], k) for k, v in quantities.items() if v.get(key, math.nan) == v.get(key, math.nan)]
        return pick(vals) if vals else (math.nan, None)

    rh, worst = best("rhat", max)
    return {"max_rhat": rh, "worst": worst, "min_ess_bulk": best("ess_bulk", min)[0],
            "min_ess_tail": best("ess_tail", min)[0], "rhat_max": float(rhat_max),
            "n_quantities": len(quantities), "converged": bool(rh == rh and rh <= rhat_max)}


def convergence_verdict(diagnostics, label="chains"):
    """The convergence of a chain run in one readable line.

    Parameters
    ----------
    diagnostics : dict or None
        A chain sampler's diagnostics (:func:`chain_verdict` keys, plus ``chains``
        and ``per_chain`` if known, or a ``note`` when no verdict is possible).
    label : str
        What the line is about (e.g. ``"uniform chains"``).

    Returns
    -------
    str
        E.g. ``"uniform chains: converged (max R-hat 1.004, min bulk ESS 704 of 2000)"``
        or ``"uniform chains: NOT converged (max R-hat 1.43 > 1.01 for C[49,7], min
        bulk ESS 8 of 400): run longer chains (more networks, or a larger --thin and
        --burn-in; granlp ensemble --resume with a larger --count continues these
        chains)"``.
    """
    d = diagnostics or {}
    if "max_rhat" not in d:
        return f"{label}: no convergence verdict ({d.get('note', 'no diagnostics')})"
    n = d.get("chains", 0) * d.get("per_chain", 0)
    of = f" of {n}" if n else ""
    ess = d.get("min_ess_bulk", math.nan)
    tail = d.get("min_ess_tail", math.nan)
    ess_txt = f"min bulk ESS {ess:.0f}{of}" + (f", tail ESS {tail:.0f}" if tail == tail else "")
    if d.get("converged"):
        return f"{label}: converged (max R-hat {d['max_rhat']:.3f}, {ess_txt})"
    worst = f" for {d['worst']}" if d.get("worst") else ""
    noise = ""
    if d.get("chains") and d.get("n_quantities") and ess == ess:
        floor = rhat_noise_floor(d["chains"], d["n_quantities"], d.get("rhat_max", RHAT_MAX))
        if ess < floor:
            noise = (f"; with fewer than about {floor:.0f} effective draws over {d['n_quantities']} quantities "
                     f"even independent draws fail this test in 1 run out of 20 or more")
    return (f"{label}: NOT converged (max R-hat {d['max_rhat']:.3f} > {d.get('rhat_max', RHAT_MAX):g}{worst}, "
            f"{ess_txt}{noise}): run longer chains (more networks, or a larger --thin and --burn-in; "
            f"granlp ensemble --resume with a larger --count continues these chains)")
