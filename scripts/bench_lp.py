"""Speed of the whole-network LP.

Prints, in one run: assembly time, and seconds per verified vertex sample (random
objective, Gaussian on p / <C(z)>; time of ``LinearProgram.solve`` including the
purification / crossover, the exact rebuild and the shared checker) for each size and
backend; then the growth exponent of time with the number of beads (least-squares
slope of log t against log N over the sizes measured) and the cvxpy / direct ratio.

Backends: HiGHS simplex warm (dual simplex, one model, objective changed between
solves), simplex cold (a new model per solve), interior point + crossover;
Clarabel direct API; Clarabel through cvxpy.  Each solve has a time limit
(``--limit``, default 60 s): a backend that hits it is reported as ``> limit`` and
not run on larger sizes.

Timings on a shared 2-core machine may be perturbed by other jobs; medians of
``--repeat`` solves are reported.  Usage::

    timeout 3000 python scripts/bench_lp.py [--repeat 3] [--limit 60] [--sizes 15x100,15x1000,50x100]
"""

import argparse
import time

import numpy as np

import granlp as gl
from granlp.lp import LinearProgram
from granlp.samplers.vertex import VertexSampler

CONFIGS = (
    ("highs simplex warm", "highs", "simplex", False),
    ("highs simplex cold", "highs", "simplex", True),
    ("highs ipm+crossover", "highs", "ipm", False),
    ("clarabel direct", "clarabel", None, False),
    ("clarabel cvxpy", "cvxpy", None, False),
)


def bench_one(problem, backend, method, cold, repeat, limit, seed):
    rng = np.random.default_rng(seed)
    sampler = VertexSampler(problem, backend=backend, method=method)
    times, cpu, vertex = [], [], []
    lp = None
    for k in range(repeat + 1):  # the first solve (set-up, compilation) is reported apart
        if lp is None or cold:
            lp = LinearProgram(problem, backend=backend, method=method, time_limit=limit)
            sampler._lp = lp
        lp.set_objective(sampler.random_objective(rng))
        t0 = time.perf_counter()
        c0 = time.process_time()
        r = lp.solve()
        dt = time.perf_counter() - t0
        dc = time.process_time() - c0
        if not r.optimal:
            raise gl.SolverError(f"{r.status}", r.raw_status)
        if k == 0:
            first = dt
            continue
        times.append(dt)
        cpu.append(dc)
        vertex.append(r.vertex)
    return first, float(np.median(times)), float(np.median(cpu)), all(vertex)


def objective_effect(W, D, mu, count, seed):
    """How the objective's distribution shapes the vertex ensemble."""
    pr = gl.Problem.create(gl.slab(W, D), mu)
    print(f"effect of the objective distribution: slab {W}x{D}, mu = {mu}, {count} vertices each (clarabel, purified)")
    print(f"{'objective':>10} {'active/N':>9} {'open/contacts':>13} {'dup':>4} {'var f (bottom)':>14} "
          f"{'var f (z=D/4)':>13} {'max f':>6} {'P(f<0.1)':>8}")
    for obj in ("p", "all", "p-raw"):
        nets = VertexSampler(pr, backend="clarabel", objective=obj).run(count, seed=seed)
        f = nets.f
        e = nets.effort
        print(f"{obj:>10} {np.mean(e['n_active']) / pr.n_beads:9.3f} {np.mean(e['n_open']) / (2 * pr.n_beads):13.3f} "
              f"{int(np.sum(e['duplicate'])):4d} {np.var(f[:, -1]):14.3f} {np.var(f[:, D // 4]):13.3f} "
              f"{np.nanmax(f):6.2f} {np.mean(f[:, -1] < 0.1):8.3f}", flush=True)
    seq = gl.SequentialBuilder(pr).run(count, seed=seed)
    f = seq.f
    print(f"{'(builder)':>10} {'':>9} {'':>13} {'':>4} {np.var(f[:, -1]):14.3f} {np.var(f[:, D // 4]):13.3f} "
          f"{np.nanmax(f):6.2f} {np.mean(f[:, -1] < 0.1):8.3f}   <- sequential builder, for contrast", flush=True)


def scaling_effect(sizes, mu, seed, limit):
    """Per-layer scaling by <C(z)> against none: iterations, CPU time, exact vertex."""
    print(f"effect of the per-layer scaling (mu = {mu}, objective p/<C(z)>, one solve each, limit {limit:g} s)")
    print(f"{'size':>8} {'backend':10} {'scaling':>7} {'status':>10} {'iters':>6} {'cpu s':>7} {'vertex':>6} {'checker max rel':>15}")
    for W, D in sizes:
        pr = gl.Problem.create(gl.slab(W, D), mu)
        c = VertexSampler(pr).random_objective(np.random.default_rng(seed))
        for backend in ("clarabel", "highs"):
            for scaling in (True, False):
                lp = LinearProgram(pr, backend=backend, scaling=scaling, time_limit=limit)
                lp.set_objective(c)
                c0 = time.process_time()
                r = lp.solve(raise_on_error=False)
                dc = time.process_time() - c0
                why = r.info.get("error", "")[:60]
                print(f"{W}x{D:<5} {backend:10} {str(scaling):>7} {r.status:>10} {r.iterations:6d} {dc:7.2f} "
                      f"{str(r.vertex):>6} {r.info.get('check_max_residual', float('nan')):15.1e} {why}", flush=True)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sizes", default="15x30,15x100,15x300,15x1000,50x100")
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--limit", type=float, default=60.0)
    p.add_argument("--mu", type=float, default=0.4)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--only", default=None, help="comma-separated subset of the configurations")
    p.add_argument("--objective-effect", action="store_true",
                   help="only compare the objective distributions (slab 15x60, 20 vertices each)")
    p.add_argument("--scaling-effect", action="store_true",
                   help="only compare scaled and unscaled programs on --sizes")
    args = p.parse_args(argv)
    if args.scaling_effect:
        scaling_effect([tuple(int(v) for v in s.split("x")) for s in args.sizes.split(",")], args.mu, args.seed,
                       args.limit)
        return 0
    if args.objective_effect:
        objective_effect(15, 60, args.mu, 20, args.seed)
        return 0
    sizes = [tuple(int(v) for v in s.split("x")) for s in args.sizes.split(",")]
    configs = [c for c in CONFIGS if args.only is None or c[0] in args.only.split(",")]
    print(f"whole-network LP, slab W x D, mu = {args.mu}, objective p/<C(z)>, median of {args.repeat} solves "
          f"after one warm-up; limit {args.limit:g} s per solve")
    print(f"{'size':>8} {'beads':>6} {'assembly s':>10}")
    for W, D in sizes:
        t0 = time.perf_counter()
        pr = gl.Problem.create(gl.slab(W, D), args.mu)
        lp = LinearProgram(pr)
        lp.standard_form()
        print(f"{W}x{D:<5} {pr.n_beads:6d} {time.perf_counter() - t0:10.3f}")
    print()
    print("wall = elapsed seconds, cpu = process CPU seconds (all threads; on this shared machine the wall time")
    print("is inflated by other jobs, the CPU time much less); 'first' is the first solve (set-up, compilation)")
    print(f"{'size':>8} {'configuration':22} {'first s':>8} {'wall s/vtx':>10} {'cpu s/vtx':>9} {'exact vertex':>12}")
    results = {}
    wall = {}
    dead = {}
    for W, D in sizes:
        pr = gl.Problem.create(gl.slab(W, D), args.mu)
        for name, backend, method, cold in configs:
            if name in dead and W * D >= dead[name]:
                print(f"{W}x{D:<5} {name:22} skipped (hit the limit at {dead[name]} beads)", flush=True)
                continue
            try:
                first, med, medc, vtx = bench_one(pr, backend, method, cold, args.repeat, args.limit, args.seed)
            except gl.SolverError as e:
                print(f"{W}x{D:<5} {name:22} {'> ' + format(args.limit, 'g'):>8} ({e})", flush=True)
                dead[name] = min(dead.get(name, W * D), W * D)
                continue
            results[(name, W, D)] = medc
            wall[(name, W, D)] = med
            print(f"{W}x{D:<5} {name:22} {first:8.3f} {med:10.3f} {medc:9.3f} {str(vtx):>12}", flush=True)
    print()
    print("growth exponent of CPU s/vertex with the number of beads N (width 15, least squares over the sizes measured):")
    for name, *_ in configs:
        pts = [(W * D, results[(name, W, D)]) for (W, D) in sizes if W == 15 and (name, W, D) in results]
        if len(pts) >= 2:
            x = np.log([n for n, _ in pts])
            y = np.log([t for _, t in pts])
            slope = np.polyfit(x, y, 1)[0]
            print(f"  {name:22} N^{slope:.2f}  ({len(pts)} sizes: {', '.join(f'{n}: {t:.3g}s' for n, t in pts)})")
    print()
    print("cvxpy / direct Clarabel (CPU s/vertex):")
    for W, D in sizes:
        a, b = results.get(("clarabel cvxpy", W, D)), results.get(("clarabel direct", W, D))
        if a and b:
            print(f"  {W}x{D}: {a / b:.2f}")
    at = {n: v for (n, W, D), v in results.items() if (W, D) == (15, 1000)}
    if at:
        best = min(at, key=at.get)
        print(f"\n15x1000 verified vertex, best configuration {best}: {at[best]:.2f} s CPU, "
              f"{wall[(best, 15, 1000)]:.2f} s wall (target < 2 s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
