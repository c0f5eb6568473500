#!/usr/bin/env python
"""Benchmark of the shared checker against the sequential builder.

Prints, for 15 x 1000 slabs at mu = 0, 0.2, 0.4, 0.6, the seconds per network of the
builder and of the shared checker (``granlp.verify`` on one network, compiled), side by
side and measured in the same run, interleaved, best of ``--repeats``; next to them
the checker's NumPy reference (``jit=False``) and, with ``--baseline DIR``, the
checker of another granlp checkout (for example the commit before a change), loaded
in the same process under another name and timed on the same networks.  Single
process: the figures are per core.

    python scripts/bench_check.py [--networks 10] [--repeats 5] [--baseline /path/to/checkout]
"""

import argparse
import importlib.util
import os
import sys
import time

import numpy as np

import granlp as gl


def load_baseline(root):
    """The ``granlp`` package of checkout ``root``, imported as ``granlp_baseline``."""
    pkg = os.path.join(os.path.abspath(root), "granlp")
    spec = importlib.util.spec_from_file_location("granlp_baseline", os.path.join(pkg, "__init__.py"),
                                                  submodule_search_locations=[pkg])
    module = importlib.util.module_from_spec(spec)
    sys.modules["granlp_baseline"] = module
    spec.loader.exec_module(module)
    return module


def timed(fn, arg):
    """Wall seconds of one call ``fn(arg)``."""
    t0 = time.perf_counter()
    fn(arg)
    return time.perf_counter() - t0


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--width", type=int, default=15)
    ap.add_argument("--depth", type=int, default=1000)
    ap.add_argument("--mu", type=float, nargs="+", default=[0.0, 0.2, 0.4, 0.6])
    ap.add_argument("--networks", type=int, default=10, help="networks per mu")
    ap.add_argument("--repeats", type=int, default=5, help="interleaved repeats; the best is printed")
    ap.add_argument("--baseline", default=None, help="a granlp checkout whose checker is timed in the same run")
    args = ap.parse_args()
    base = load_baseline(args.baseline) if args.baseline else None
    geometry = gl.slab(args.width, args.depth)
    warm = gl.Problem.create(gl.slab(5, 5), 0.3)
    gl.verify(gl.SequentialBuilder(warm).run(1, seed=0))  # compile once, outside the timings
    print(f"shared checker against the sequential builder, {args.width} x {args.depth} slab, one core, "
          f"mean over {args.networks} networks of the best of {args.repeats} interleaved calls")
    head = f"{'mu':>4} {'build s/net':>12} {'check s/net':>12} {'check/build':>12} {'numpy ref s/net':>16}"
    if base:
        head += f" {'baseline s/net':>15} {'speed-up':>9}"
    print(head)
    for mu in args.mu:
        problem = gl.Problem.create(geometry, mu)
        builder = gl.SequentialBuilder(problem)
        seeds = np.random.SeedSequence(2024).spawn(args.networks)
        forces = [builder.build(np.random.default_rng(s))[:4] for s in seeds]
        if base:
            bproblem = base.Problem.create(base.slab(args.width, args.depth), mu)
            bsingles = [base.Networks(bproblem, *f, sampler="sequential") for f in forces]
            base.verify(bsingles[0])
        gl.verify(gl.Networks(problem, *forces[0]))
        # per network, the best of the repeats.  As in a sampler, network k is checked
        # right after it was built; then by the NumPy reference and the baseline.
        names = ["build", "check", "ref"] + (["base"] if base else [])
        best = {name: np.full(args.networks, np.inf) for name in names}
        for _ in range(args.repeats):
            for k in range(args.networks):
                t0 = time.perf_counter()
                built = builder.build(np.random.default_rng(seeds[k]))
                t = {"build": time.perf_counter() - t0}
                nets = gl.Networks(problem, *built[:4], sampler="sequential")
                t["check"] = timed(gl.verify, nets)
                t["ref"] = timed(lambda n: gl.verify(n, jit=False), nets)
                if base:
                    t["base"] = timed(base.verify, bsingles[k])
                for name in names:
                    best[name][k] = min(best[name][k], t[name])
        best = {name: float(np.mean(v)) for name, v in best.items()}
        line = (f"{mu:4.1f} {best['build']:12.5f} {best['check']:12.5f} {best['check'] / best['build']:12.2f} "
                f"{best['ref']:16.5f}")
        if base:
            line += f" {best['base']:15.5f} {best['base'] / best['check']:9.1f}"
        print(line, flush=True)


if __name__ == "__main__":
    main()
