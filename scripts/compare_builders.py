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
"""

import argparse
import os
import time

import numpy as np

import granlp as gl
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


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--width", type=int, default=15)
    ap.add_argument("--depth", type=int, default=200)
    ap.add_argument("--mu", type=float, nargs="+", default=[0.2, 0.4, 0.6])
    ap.add_argument("--networks", type=int, default=200)
    ap.add_argument("--seed", type=int, default=2026)
    ap.add_argument("--fallback", default="exact", help="exact sampler's fallback (exact, the exact measure; or lp, certify, redraw)")
    ap.add_argument("--out", default="compare_builders_out", help="directory of the figures")
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    warm = gl.Problem.create(gl.slab(5, 5), 0.3)
    gl.SequentialBuilder(warm).build(np.random.default_rng(0))
    ExactSampler(warm).build(np.random.default_rng(0))
    keys = ["sigma_f", "P(f>2)", "P(f>3)", "P(f<0.2)", "<q~1>", "sd q~1"] + [f"<beta>(f={fc:g})" for fc in BETA_F]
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
            st, fl, raw = stats_of(nets, z0)
            eff = nets.effort
            res[name] = {"row": summary(st), "f": fl, "t": tnet, "draws": float(np.mean(eff["draws"])) / pb.n_beads,
                         "dead": float(np.mean(eff["dead_ends"])) if "dead_ends" in eff else float(np.mean(eff["failures"])),
                         "raw": raw}
        print(f"\nmu = {mu}")
        print(f"{'quantity':>16} {'faithful':>22} {'exact':>22} {'diff/err':>9}")
        for k in keys:
            (a, ea), (b, eb) = res["faithful"]["row"][k], res["exact"]["row"][k]
            z = (b - a) / np.hypot(ea, eb) if np.hypot(ea, eb) > 0 else np.nan
            print(f"{k:>16} {a:13.5f} +- {ea:7.5f} {b:13.5f} +- {eb:7.5f} {z:9.1f}")
        d = ks(res["faithful"]["f"], res["exact"]["f"])
        print(f"{'KS distance f':>16} {d:22.4f}   (beads pooled; not independent within a network)")
        print(f"{'s / network':>16} {res['faithful']['t']:22.5f} {res['exact']['t']:22.5f} "
              f"{res['exact']['t'] / res['faithful']['t']:9.2f}x")
        print(f"{'draws / bead':>16} {res['faithful']['draws']:22.3f} {res['exact']['draws']:22.3f}")
        print(f"{'fails|dead ends':>16} {res['faithful']['dead']:22.2f} {res['exact']['dead']:22.2f}   (per network)")
        curves[mu] = res
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return
    fig, axes = plt.subplots(2, len(args.mu), figsize=(4.2 * len(args.mu), 7), squeeze=False)
    edges = np.linspace(0, 6, 61)
    bedges = np.arange(0.1, 5.0, 0.2)
    for c, mu in enumerate(args.mu):
        for name, style in (("faithful", "-"), ("exact", "--")):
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
    path = os.path.join(args.out, "compare_builders.png")
    fig.savefig(path, dpi=110)
    print(f"\nfigure: {path}")


if __name__ == "__main__":
    main()
