#!/usr/bin/env python
"""Faithful builder against the exact sequential sampler, side by side.

For each friction coefficient, the same geometry (default a 15 x 200 cyclic slab,
free surface, unit weight) is sampled by

- ``sequential``: the paper's builder with backtracking (cone schedule, defaults);
- ``exact``: every ``p`` uniform on its whole-network conditional interval (the
  exact sequential measure: one-layer window proposals, lazy rejection at the
  window's dead ends; :class:`granlp.samplers.exact.ExactSampler` defaults,
  ``--fallback`` to use another);

and the same statistics are taken over the bottom half of the layers:

- ``P(f)`` of the rescaled charge ``f = C/<C(z)>`` (its spread ``sigma_f``, tail
  weights ``P(f > 2)``, ``P(f > 3)``, weight near zero ``P(f < 0.2)``) and the
  two-sample Kolmogorov-Smirnov distance between the samplers' ``f``;
- mean and spread of the redistribution fraction ``q~1 = q1/C``;
- ``<beta>`` in bins of ``f`` (beads with ``|Q1 - Q2|/(Q1 + Q2) > 0.1``);
- the cost per network (seconds in this run, one process; draws per bead; dead ends).

Errors are standard errors over networks (each network is independent).  A
difference larger than about three combined errors is a difference of the measures:
backtracking reweights the networks (a history that leads to failures is redrawn),
while the exact sampler draws each ``p`` uniformly on its conditional interval.

    python scripts/compare_builders.py [--networks 200] [--depth 200] [--mu 0.2 0.4 0.6] [--out DIR]

``--files A.npz B.npz`` takes two ensembles already on disk instead (for example the
same sampler before and after a change of its algorithm, written by ``granlp sample``)
and prints the same table for them, with no sampling: the piling is read from the
files (both must have the same one).

    python scripts/compare_builders.py --files old.npz new.npz [--labels old new]
"""

import argparse
import os
import time

import numpy as np

import granlp as gl
from granlp.network import _same_problem
from granlp.samplers.exact import ExactSampler

BETA_F = (0.5, 1.0, 2.0, 3.0)


def stats_of(nets, z0):
    """Per-network statistics over layers z0.. (bottom part)."""
    f = nets.f[:, z0:, :]
    qt1 = nets.redistribution()[0][:, z0:, :]
    beta = nets.beta[:, z0:, :]
    Q1, Q2, _, _ = nets.incoming()
    Q1, Q2 = Q1[:, z0:, :], Q2[:, z0:, :]
    with np.errstate(invalid="ignore", divide="ignore"):
        sel = np.abs(Q1 - Q2) / (Q1 + Q2) > 0.1
    n = len(nets)
    out = {
        "sigma_f": f.reshape(n, -1).std(axis=1),
        "P(f>2)": (f > 2).reshape(n, -1).mean(axis=1),
        "P(f>3)": (f > 3).reshape(n, -1).mean(axis=1),
        "P(f<0.2)": (f < 0.2).reshape(n, -1).mean(axis=1),
        "<q~1>": np.nanmean(qt1.reshape(n, -1), axis=1),
        "sd q~1": np.nanstd(qt1.reshape(n, -1), axis=1),
    }
    for fc in BETA_F:
        m = sel & (np.abs(f - fc) <= 0.1) & np.isfinite(beta)
        num = np.where(m, beta, 0.0).reshape(n, -1).sum(axis=1)
        den = m.reshape(n, -1).sum(axis=1)
        out[f"<beta>(f={fc:g})"] = (num, den)
    return out, f.ravel(), (f, beta, sel)


def summary(st):
    row = {}
    for k, v in st.items():
        if isinstance(v, tuple):
            num, den = v
            tot = den.sum()
            mean = num.sum() / max(tot, 1)
            # ratio estimator error over networks
            r = np.where(den > 0, num / np.maximum(den, 1), mean)
            w = den / max(tot, 1)
            # (needs a few networks with such beads; otherwise no error is quoted)
            err = np.sqrt(np.sum(w ** 2 * (r - mean) ** 2)) if np.sum(den > 0) >= 5 else np.nan
            row[k] = (mean, err)
        else:
            row[k] = (float(np.mean(v)), float(np.std(v, ddof=1) / np.sqrt(len(v))))
    return row


def ks(a, b):
    a = np.sort(a)
    b = np.sort(b)
    x = np.concatenate([a, b])
    return float(np.max(np.abs(np.searchsorted(a, x, side="right") / a.size
                               - np.searchsorted(b, x, side="right") / b.size)))


def run(sampler, n, seed):
    t0 = time.perf_counter()
    nets = sampler.run(n, seed=seed)
    return nets, (time.perf_counter() - t0) / n


def print_table(res, names, keys):
    """Print the statistics of two ensembles side by side, their difference in combined errors, KS, cost."""
    a_name, b_name = names
    print(f"{'quantity':>16} {a_name:>22} {b_name:>22} {'diff/err':>9}")
    for k in keys:
        (a, ea), (b, eb) = res[a_name]["row"][k], res[b_name]["row"][k]
        z = (b - a) / np.hypot(ea, eb) if np.hypot(ea, eb) > 0 else np.nan
        print(f"{k:>16} {a:13.5f} +- {ea:7.5f} {b:13.5f} +- {eb:7.5f} {z:9.1f}")
    d = ks(res[a_name]["f"], res[b_name]["f"])
    print(f"{'KS distance f':>16} {d:22.4f}   (beads pooled; not independent within a network)")
    if all(res[n].get("t") for n in names):
        print(f"{'s / network':>16} {res[a_name]['t']:22.5f} {res[b_name]['t']:22.5f} "
              f"{res[b_name]['t'] / res[a_name]['t']:9.2f}x")
    print(f"{'draws / bead':>16} {res[a_name]['draws']:22.3f} {res[b_name]['draws']:22.3f}")
    print(f"{'fails|dead ends':>16} {res[a_name]['dead']:22.2f} {res[b_name]['dead']:22.2f}   (per network)")


def result_of(nets, z0, seconds=None):
    """The statistics, pooled ``f``, raw arrays and cost of one ensemble (bottom part from layer ``z0``)."""
    st, fl, raw = stats_of(nets, z0)
    eff = nets.effort
    n_beads = nets.problem.n_beads
    dead = eff.get("dead_ends", eff.get("failures"))
    return {"row": summary(st), "f": fl, "t": seconds, "raw": raw,
            "draws": float(np.mean(eff["draws"])) / n_beads if "draws" in eff else float("nan"),
            "dead": float(np.mean(dead)) if dead is not None else float("nan")}


def compare_files(paths, labels, keys):
    """Compare two ensembles read from network files; returns ``{mu: results}`` for the figure."""
    a, b = (gl.Networks.load(p) for p in paths)
    if not _same_problem(a.problem, b.problem):
        raise SystemExit(f"--files: the two ensembles are not on the same piling and contact law "
                         f"({a.problem!r} vs {b.problem!r})")
    depth = a.f.shape[1]
    z0 = depth // 2
    print(f"{labels[0]} ({paths[0]}, {len(a)} networks) vs {labels[1]} ({paths[1]}, {len(b)} networks): "
          f"statistics over layers z >= {z0}; value +- standard error over networks; "
          f"'diff/err' = ({labels[1]} - {labels[0]}) / combined error")
    res = {labels[0]: result_of(a, z0), labels[1]: result_of(b, z0)}
    print(f"\nmu = {a.law.mu}")
    print_table(res, labels, keys)
    return {a.law.mu: res}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--width", type=int, default=15)
    ap.add_argument("--depth", type=int, default=200)
    ap.add_argument("--mu", type=float, nargs="+", default=[0.2, 0.4, 0.6])
    ap.add_argument("--networks", type=int, default=200)
    ap.add_argument("--seed", type=int, default=2026)
    ap.add_argument("--fallback", default="exact", help="exact sampler's fallback (exact, the exact measure; or lp, certify, redraw)")
    ap.add_argument("--out", default="compare_builders_out", help="directory of the figures")
    ap.add_argument("--files", nargs=2, metavar="NPZ", help="compare two network files instead of sampling")
    ap.add_argument("--labels", nargs=2, default=None, help="names of the two files in the table (default A, B)")
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    keys = ["sigma_f", "P(f>2)", "P(f>3)", "P(f<0.2)", "<q~1>", "sd q~1"] + [f"<beta>(f={fc:g})" for fc in BETA_F]
    if args.files:
        names = tuple(args.labels or ("A", "B"))
        curves = compare_files(args.files, names, keys)
        plot(curves, names, args.out)
        return
    names = ("faithful", "exact")
    warm = gl.Problem.create(gl.slab(5, 5), 0.3)
    gl.SequentialBuilder(warm).build(np.random.default_rng(0))
    ExactSampler(warm).build(np.random.default_rng(0))
    curves = {}
    print(f"faithful builder vs exact sampler: {args.width} x {args.depth} slab, {args.networks} networks each, "
          f"statistics over layers z >= {args.depth // 2}; value +- standard error over networks; "
          f"'diff/err' = (exact - faithful) / combined error")
    for mu in args.mu:
        pb = gl.Problem.create(gl.slab(args.width, args.depth), mu)
        z0 = args.depth // 2
        res = {}
        for name, s in (("faithful", gl.SequentialBuilder(pb)), ("exact", ExactSampler(pb, fallback=args.fallback))):
            nets, tnet = run(s, args.networks, args.seed)
            res[name] = result_of(nets, z0, tnet)
        print(f"\nmu = {mu}")
        print_table(res, names, keys)
        curves[mu] = res
    plot(curves, names, args.out)


def plot(curves, names, out):
    """P(f) and <beta>(f) of the two ensembles, one column per mu, into ``out/compare_builders.png``."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return
    mus = list(curves)
    fig, axes = plt.subplots(2, len(mus), figsize=(4.2 * len(mus), 7), squeeze=False)
    edges = np.linspace(0, 6, 61)
    bedges = np.arange(0.1, 5.0, 0.2)
    for c, mu in enumerate(mus):
        for name, style in zip(names, ("-", "--")):
            r = curves[mu][name]
            h, _ = np.histogram(r["f"], bins=edges, density=True)
            cen = 0.5 * (edges[1:] + edges[:-1])
            axes[0, c].semilogy(cen[h > 0], h[h > 0], style, label=name)
            f, beta, sel = r["raw"]
            m = sel & np.isfinite(beta)
            idx = np.digitize(f[m], bedges)
            bc, bm = [], []
            for k in range(1, bedges.size):
                v = beta[m][idx == k]
                if v.size > 50:
                    bc.append(0.5 * (bedges[k - 1] + bedges[k]))
                    bm.append(v.mean())
            axes[1, c].plot(bc, bm, style + "o", ms=3, label=name)
        axes[0, c].set_title(f"P(f), mu = {mu}")
        axes[0, c].set_xlabel("f")
        axes[1, c].set_title(f"<beta>(f), mu = {mu}")
        axes[1, c].set_xlabel("f")
        axes[0, c].legend()
        axes[1, c].legend()
    fig.tight_layout()
    path = os.path.join(out, "compare_builders.png")
    fig.savefig(path, dpi=110)
    print(f"\nfigure: {path}")


if __name__ == "__main__":
    main()
