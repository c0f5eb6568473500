"""Sequential Monte Carlo over layers for the flat measure: does it beat hit-and-run?

A particle filter (:mod:`granlp.samplers._smc`) draws the piling layer by layer, each
bead uniform in its exact one-layer conditional interval ``J_b`` (the exact sampler's
window), weighs each layer by ``prod_b |J_b|`` (0 at a dead end) and resamples.  Its
``Z-hat`` is an unbiased estimate of the polytope's volume, and the particle
independent Metropolis-Hastings chain (PIMH: a fresh filter each iteration, its drawn
particle accepted with probability ``min(1, Z-hat' / Z-hat)``) has the flat measure as
its stationary law.  What decides its cost is the variance of ``log Z-hat``.

For each size and each number of particles ``N`` (and each twist exponent, see
:func:`granlp.samplers._smc.smc_pass`) the script runs ``--passes`` filters (no
ancestry stored) and prints: the mean and variance of ``log Z-hat``, ``N var / depth``
(constant if ``var ~ depth / N``), the mean standard deviation of the log incremental
weights over the particles of a layer, the dead ends, the CPU seconds per pass and
per particle-bead, and the PIMH chain's acceptance and passes per effective sample
computed from the passes' ``log Z-hat`` (the independence sampler's exact formulas
with the empirical law of ``log Z-hat``: ``acceptance = sum_i pi_i a_i``, ``tau = 1 + 2
sum_i pi_i (1 - a_i) / a_i`` with ``pi_i ~ exp(L_i)``, ``a_i = mean_j min(1, exp(L_j -
L_i))``; from a few passes an estimate, too low where the true law has a longer upper
tail), hence the CPU seconds per effective sample.  In the same run it measures
today's default hit-and-run sampler (``UniformSampler``, table engine, 4 chains:
``scripts/bench_uniform.py``'s ``engine_run``), where it costs at most
``--hr-budget`` CPU seconds (a 2-sweep probe decides), and prints the ratio.

Usage::

    python scripts/bench_smc.py                                  # 15x50 15x200 15x1000 50x100
    python scripts/bench_smc.py --sizes 15x50 --particles 1000 4000 16000 --passes 10
    python scripts/bench_smc.py --sizes 15x50 --pimh 40          # also a real PIMH run, its ESS
"""

import argparse
import math
import pathlib
import sys
import time

import numpy as np

from granlp import Networks, Problem, slab
from granlp import _kernels as K
from granlp.check import check
from granlp.diagnostics import summarize
from granlp.samplers import _smc as S
from granlp.samplers.uniform import UniformSampler

sys.path.insert(0, str(pathlib.Path(__file__).parent))
from bench_uniform import engine_run, probe_ms_per_sweep  # noqa: E402

__all__ = ["pimh_figures", "filter_row", "decompose", "pimh_run", "main"]


def pimh_figures(log_z):
    """PIMH acceptance and passes per effective sample from the empirical law of ``log Z-hat``.

    Parameters
    ----------
    log_z : numpy.ndarray, shape (passes,)
        ``log Z-hat`` of independent filters.

    Returns
    -------
    (acceptance, tau, top) : (float, float, float)
        The stationary acceptance rate and the integrated autocorrelation time (in
        passes) of a quantity independent between passes; ``top``, the stationary
        weight of the largest pass: near 1, one pass dominates, ``tau`` is close to its
        cap ``2 passes - 1`` and only a lower bound.
    """
    L = np.asarray(log_z, dtype=float)
    L = L[np.isfinite(L)]
    if L.size < 2:
        return math.nan, math.inf, 1.0
    pi = np.exp(L - L.max())
    pi /= pi.sum()
    a = np.minimum(1.0, np.exp(L[None, :] - L[:, None])).mean(axis=1)
    return float((pi * a).sum()), float(1.0 + 2.0 * (pi * (1.0 - a) / a).sum()), float(pi.max())


def filter_row(lat, n, passes, twist, seed):
    """``passes`` filters of ``n`` particles: the figures of one row of the table (a dict)."""
    rng = np.random.default_rng(seed)
    D, W = lat.mask.shape
    S.smc_pass(lat, 4, rng, twist=twist, store=False)  # compile
    L, sds, dead, res = [], [], [], []
    c0 = time.process_time()
    for _ in range(passes):
        r = S.smc_pass(lat, n, rng, twist=twist, store=False)
        L.append(r.log_z)
        sds.append(r.log_w_sd)
        dead.append(r.dead)
        res.append(r.resamplings)
    cpu = (time.process_time() - c0) / passes
    L = np.array(L)
    acc, tau, top = pimh_figures(L)
    var = float(np.var(L[np.isfinite(L)], ddof=1)) if np.isfinite(L).sum() > 1 else math.nan
    acc_ln = math.erfc(math.sqrt(var) / 2.0) if var == var else math.nan  # 2 Phi(-sigma / sqrt 2)
    fin = L[np.isfinite(L)]
    log_mean_z = float(fin.max() + np.log(np.exp(fin - fin.max()).mean())) if fin.size else -math.inf
    return {"n": n, "twist": twist, "mean": float(np.mean(L)), "var": var, "log_mean_z": log_mean_z,
            "nvar_d": n * var / D,
            "log_w_sd": float(np.mean(sds)), "dead": float(np.mean(dead)), "cpu_pass": cpu,
            "ns_bead": 1e9 * cpu / (n * D * W), "acceptance": acc, "acc_lognormal": acc_ln, "tau": tau, "top": top, "cpu_per_ess": tau * cpu}


def decompose(lat, n, seed, every=20):
    """Spread of the log incremental weights: over the particles, and over redraws of one history.

    Runs a filter of ``n`` particles (resampling after every layer); at every
    ``every``-th layer it also redraws that layer ``n`` times from one particle's
    history.  Returns a list of ``(z, sd over particles, sd over redraws of one
    history)``: the second is what a better proposal within a layer could remove, the
    rest comes from the intermediate targets (how much the next layer's volume
    depends on the history).
    """
    rng = np.random.default_rng(seed)
    D, W = lat.mask.shape
    ch0, _ = S.first_system(lat, 1e-12)
    states = np.repeat(ch0[None], n, axis=0)
    nxt, p, lw, lpsi = np.empty_like(states), np.empty((n, W)), np.empty(n), np.empty(n)
    order = np.empty((2, n), dtype=np.int64)
    rows = []
    for z in range(D):
        order[0] = rng.integers(W, size=n)
        order[1] = 2 * rng.integers(2, size=n) - 1
        if z % every == every // 2:
            one = np.repeat(states[:1], n, axis=0)
            S.advance_layer(lat, z, 1e-12, one, np.empty_like(one), p, lw, lpsi, order, -1, rng)
            within = float(lw[np.isfinite(lw)].std())
        S.advance_layer(lat, z, 1e-12, states, nxt, p, lw, lpsi, order, -1, rng)
        ok = np.isfinite(lw)
        if z % every == every // 2:
            rows.append((z, float(lw[ok].std()), within))
        if z + 1 < D:
            states = nxt[S.systematic(np.exp(np.where(ok, lw - lw[ok].max(), -np.inf)), rng)]
    return rows


def pimh_run(problem, n, iterations, chains, seed, twist=0.0):
    """A real PIMH run (``chains`` chains): CPU s, acceptance and the diagnosed quantities' ESS (a dict)."""
    lat = K.lattice(problem, compact=True)
    D, W = problem.shape
    beads = [(D - 1, i) for i in sorted({0, W // 4, W // 2, (3 * W) // 4})]
    hr = UniformSampler(problem, chains=chains, beads=beads)
    kids = np.random.SeedSequence(seed).spawn(chains)
    P, acc, c0 = [], 0, time.process_time()
    for k in kids:
        x, _, a = S.pimh(lat, n, iterations, np.random.default_rng(k), twist=twist)
        P.append(x)
        acc += a
    cpu = time.process_time() - c0
    flat = np.concatenate(P)
    forces = [np.empty(flat.shape) for _ in range(4)]
    for j, x in enumerate(flat):
        S.replay_forces(lat, x, *(f[j] for f in forces))
    nets = Networks(problem, *forces, sampler="uniform")
    q = {k: v.reshape(chains, iterations) for k, v in hr.traces(nets).items() if np.ptp(v) > 0}
    summ = summarize(q)
    ch = min(v["ess_bulk"] for k, v in summ.items() if k.startswith("C["))
    bins = min(v["ess_bulk"] for k, v in summ.items() if k.startswith("P("))
    return {"cpu": cpu, "acceptance": acc / (chains * (iterations - 1)), "ess_charges": ch, "ess_bins": bins,
            "max_rhat": max(v["rhat"] for v in summ.values()), "checker_ok": check(nets).ok}


def _hit_and_run(pr, args):
    """Today's default at this size, if it fits the budget: the dict of ``engine_run`` or None."""
    ms = probe_ms_per_sweep(pr, "table", args.seed)
    est = ms * 4 * (args.hr_burn + args.hr_sweeps) / 1e3
    if est > args.hr_budget:
        print(f"    hit-and-run (table engine) {ms:.0f} ms per sweep: not run, about {est:.0f} CPU s > --hr-budget "
              f"{args.hr_budget:g}", flush=True)
        return None
    r = engine_run(pr, "table", 4, args.hr_sweeps, args.hr_per, args.hr_burn, args.seed)
    print(f"    hit-and-run (table engine, 4 chains, {args.hr_burn} + {args.hr_sweeps} sweeps): "
          f"{r['ms_per_sweep']:.1f} ms per sweep, CPU s per ESS {r['cpu_per_ess_charges']:.3g} (charges) / "
          f"{r['cpu_per_ess_bins']:.3g} (P(f) bins), sweeps per ESS {r['sweeps_per_ess']:.3g}, R-hat "
          f"{r['max_rhat']:.3f}", flush=True)
    return r


def _fit(rows, twist, depth):
    """Print how var(log Z-hat) falls with N, from the spread and from the bias of log Z-hat."""
    tw = [r for r in rows if r["twist"] == twist and np.isfinite(r["var"]) and r["var"] > 0]
    if len(tw) < 2:
        return
    # log Z from the largest N (the mean of Z-hat, unbiased): the bias of log Z-hat gives
    # var = 2 (log Z - E log Z-hat) for a lognormal Z-hat, robust where few passes miss the upper tail
    log_z = tw[-1]["log_mean_z"]
    for r in tw:
        r["var_bias"] = 2.0 * max(log_z - r["mean"], 0.0)
    b = -np.polyfit(np.log([r["n"] for r in tw]), np.log([r["var"] for r in tw]), 1)[0]
    bias = ", ".join(f"N {r['n']}: {r['var_bias']:.3g}" for r in tw[:-1])
    print(f"    twist {twist:.2f}: var(log Z-hat) ~ N^{-b:.2f} between N {tw[0]['n']} and {tw[-1]['n']}; from the bias "
          f"of log Z-hat against log(mean Z-hat) at N {tw[-1]['n']}: {bias} (depth {depth})", flush=True)
    if b > 0.05:
        last = tw[-1]
        n1 = last["n"] * max(last["var"], 1.0) ** (1.0 / b)
        # at var(log Z-hat) = 1 (lognormal): acceptance 2 Phi(-1/sqrt 2) = 0.48, about 3 passes per ESS
        print(f"    twist {twist:.2f}: var 1 needs N of about {n1:.3g}: about "
              f"{3 * last['cpu_pass'] * n1 / last['n']:.3g} CPU s per effective sample (extrapolated)", flush=True)


def _compare(rows, hr):
    """Print the best filter row against hit-and-run, only from rows whose PIMH figure is not capped."""
    ok = [r for r in rows if r["top"] <= 0.5]
    if not ok:
        print("    no filter row has an uncapped PIMH figure (one filter dominates every row): the filter's cost "
              "per effective sample is unknown, and above the capped figures", flush=True)
        return
    best = min(ok, key=lambda r: r["cpu_per_ess"])
    print(f"    best uncapped filter row (N {best['n']}, twist {best['twist']:g}) / hit-and-run, CPU s per effective "
          f"sample: {best['cpu_per_ess'] / hr['cpu_per_ess_bins']:.3g} (against the P(f) bins), "
          f"{best['cpu_per_ess'] / hr['cpu_per_ess_charges']:.3g} (against the charges)", flush=True)


def _size(size, args):
    W, D = (int(x) for x in size.lower().split("x"))
    pr = Problem.create(slab(W, D), args.mu)
    lat = K.lattice(pr, compact=True)
    print(f"  {W} x {D} ({W * D} beads):", flush=True)
    rows = []
    for twist in args.twist:
        for n in args.particles:
            r = filter_row(lat, n, args.passes, twist, args.seed)
            rows.append(r)
            print(f"    N {n:>6d} twist {twist:4.2f}: log Z-hat {r['mean']:10.2f} var {r['var']:8.3g} "
                  f"(N var / depth {r['nvar_d']:8.3g}), sd log w per layer {r['log_w_sd']:.2f}, dead "
                  f"{r['dead']:.4f}, {r['cpu_pass']:8.3g} CPU s per pass ({r['ns_bead']:.0f} ns per particle-bead); "
                  f"PIMH acceptance {r['acceptance']:.3f} (lognormal Z-hat of this var: {r['acc_lognormal']:.2g}), passes per ESS {'>=' if r['top'] > 0.5 else ''}"
                  f"{r['tau']:.3g}, CPU s per ESS {'>=' if r['top'] > 0.5 else ''}{r['cpu_per_ess']:.3g}", flush=True)
        _fit(rows, twist, D)
    if args.decompose:
        for z, between, within in decompose(lat, args.decompose, args.seed, every=max(1, D // 5)):
            print(f"    layer {z:>4d}: sd of log w over {args.decompose} particles {between:.2f}, over redraws of "
                  f"one history {within:.2f}", flush=True)
    if args.pimh:
        best = min(args.particles)
        r = pimh_run(pr, best, args.pimh, 4, args.seed)
        print(f"    PIMH, N {best}, 4 chains x {args.pimh} iterations: acceptance {r['acceptance']:.3f}, ESS "
              f"{r['ess_charges']:.1f} (charges) / {r['ess_bins']:.1f} (P(f) bins), R-hat {r['max_rhat']:.3f}, "
              f"CPU s per ESS {r['cpu'] / r['ess_charges']:.3g} / {r['cpu'] / r['ess_bins']:.3g}, checker "
              f"{'ok' if r['checker_ok'] else 'FAILED'}", flush=True)
    hr = _hit_and_run(pr, args) if args.hr_budget > 0 else None
    if hr is not None:
        _compare(rows, hr)
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", nargs="+", default=["15x50", "15x200", "15x1000", "50x100"])
    ap.add_argument("--particles", nargs="+", type=int, default=[1000, 4000])
    ap.add_argument("--twist", nargs="+", type=float, default=[0.0, 0.5])
    ap.add_argument("--passes", type=int, default=8, help="filters per row")
    ap.add_argument("--mu", type=float, default=0.4)
    ap.add_argument("--seed", type=int, default=2026)
    ap.add_argument("--pimh", type=int, default=0, help="iterations per chain of a real PIMH run (0: none)")
    ap.add_argument("--decompose", type=int, default=2000,
                    help="particles of the between / within-history spread of the weights (0: not measured)")
    ap.add_argument("--hr-sweeps", type=int, default=200)
    ap.add_argument("--hr-per", type=int, default=100)
    ap.add_argument("--hr-burn", type=int, default=100)
    ap.add_argument("--hr-budget", type=float, default=900.0, help="CPU s above which hit-and-run is not run")
    args = ap.parse_args(argv)
    print(f"SMC over layers, mu = {args.mu}, {args.passes} passes per row, seed {args.seed}; CPU seconds, one core",
          flush=True)
    for size in args.sizes:
        _size(size, args)


if __name__ == "__main__":
    main()
