#!/usr/bin/env python
"""Speed of the exact sampler's window kernels, this tree against another checkout.

Times ``ExactSampler(problem, fallback=...).build`` (the window kernels and the
fallbacks) and ``.run(n)`` (the same and the shared checker) on 15 x 200 and 15 x 1000 slabs, mu = 0.2, 0.4, 0.6, with
``fallback="redraw"`` and ``"certify"`` (both draw with the one-layer window kernel;
``certify`` redraws the layer above a dead end with the two-layer certificates).
Each round runs one child process per tree, in turn (interleaved), and the best
round of each is kept; the ratio is this tree over the other one.  Times are the
process's CPU seconds (``time.process_time``), which the machine's other jobs
perturb less than wall time.

    python scripts/bench_windows.py --other /path/to/checkout [--rounds 5]

Without ``--other`` it prints this tree's times only.  The machine's other jobs
perturb the figures: compare the ratio, not the seconds.
"""

import argparse
import json
import os
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CASES = [(depth, mu, fb) for depth in (200, 1000) for mu in (0.2, 0.4, 0.6) for fb in ("redraw", "certify")]


def count(depth, mu, fb):
    """Networks per timing: fewer where the LP dominates (certify at low mu)."""
    if fb == "certify" and mu < 0.5:
        return 2 if depth == 1000 else 4
    return 10 if depth == 1000 else 20


def child():
    import numpy as np

    import granlp as gl
    from granlp.samplers.exact import ExactSampler

    out = {}
    warm = gl.Problem.create(gl.slab(15, 20), 0.3)
    for kw in ({"fallback": "redraw"}, {"fallback": "certify"}, {"method": "certify"}):
        ExactSampler(warm, **kw).run(2, seed=0)
    for depth, mu, fb in CASES:
        pb = gl.Problem.create(gl.slab(15, depth), mu)
        ex = ExactSampler(pb, fallback=fb)
        n = count(depth, mu, fb)
        seeds = np.random.SeedSequence(2024).spawn(n)
        t0 = time.process_time()
        for ss in seeds:
            ex.build(np.random.default_rng(ss))
        t1 = time.process_time()
        ex.run(n, seed=np.random.SeedSequence(2024))
        out[f"{depth} {mu} {fb}"] = ((t1 - t0) / n, (time.process_time() - t1) / n)
    print(json.dumps(out))


def run_tree(tree):
    env = dict(os.environ, PYTHONPATH=tree)
    res = subprocess.run([sys.executable, os.path.abspath(__file__), "--child"], env=env, cwd=tree,
                         capture_output=True, text=True, check=True)
    return json.loads(res.stdout.strip().splitlines()[-1])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--other", help="checkout to compare against (its granlp is imported from there)")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        child()
        return
    trees = [("this", HERE)] + ([("other", os.path.abspath(args.other))] if args.other else [])
    best = {name: {} for name, _ in trees}
    for r in range(args.rounds):
        for name, tree in (trees if r % 2 == 0 else trees[::-1]):
            for k, v in run_tree(tree).items():
                old = best[name].get(k, (float("inf"), float("inf")))
                best[name][k] = (min(v[0], old[0]), min(v[1], old[1]))
        print(f"round {r + 1}/{args.rounds} done", file=sys.stderr, flush=True)
    print(f"CPU seconds per network, best of {args.rounds} interleaved rounds: ExactSampler.build "
          "(kernels and fallbacks) and ExactSampler.run (build and the shared checker)")
    head = f"{'slab':>8} {'mu':>4} {'fallback':>8} {'build':>9}"
    head += f" {'other':>9} {'ratio':>6} {'run':>9} {'other':>9} {'ratio':>6}" if args.other else f" {'run':>9}"
    print(head)
    for depth, mu, fb in CASES:
        k = f"{depth} {mu} {fb}"
        line = f"{'15x' + str(depth):>8} {mu:4.1f} {fb:>8}"
        for j in range(2):
            line += f" {best['this'][k][j]:9.4f}"
            if args.other:
                line += f" {best['other'][k][j]:9.4f} {best['this'][k][j] / best['other'][k][j]:6.2f}"
        print(line)


if __name__ == "__main__":
    main()
