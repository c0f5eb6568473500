#!/usr/bin/env python
"""Benchmark of the faithful sequential builder.

Prints, for 15 x 1000 slabs at mu = 0, 0.2, 0.4, 0.6: accepted draws per second and
seconds per network of the numba engine, next to the same engine run as plain
Python (``jit=False``, identical code and results) timed in the same run, and the
cost of the shared checker per network (``scripts/bench_check.py`` compares it with
the builder and with another checkout's checker in detail).  Single process: the
figures are per core.

With ``--baseline PATH`` (a checkout of another granlp version), the builder of
this tree and that of ``PATH`` are timed in the same run instead: each in its own
worker process (``PYTHONPATH`` set to its tree, compiled before any timing), the
two called in turn on the same seeds, ``--repeats`` times.  Each network's build is
timed in CPU time of its thread (``time.thread_time``: a shared machine's other jobs
do not count) and the best of the repeats kept per network; the draws per second
of each tree and their ratio are printed (> 1: this tree is faster).

    python scripts/bench_sequential.py [--networks 20] [--python-networks 1]
    python scripts/bench_sequential.py --baseline /path/to/other/granlp [--repeats 5]
"""

import argparse
import os
import pathlib
import subprocess
import sys
import time

import numpy as np


def timed_build(builder, seeds):
    t0 = time.perf_counter()
    draws = 0
    for s in seeds:
        *_, effort = builder.build(np.random.default_rng(s))
        draws += effort["draws"]
    return time.perf_counter() - t0, draws


def _warm(gl):
    gl.SequentialBuilder(gl.Problem.create(gl.slab(5, 5), 0.3)).build(np.random.default_rng(0))


def worker():
    """Answer ``width depth mu networks`` lines with ``draws t_1 ... t_n`` (CPU seconds per network)."""
    import granlp as gl

    _warm(gl)
    print("ready " + str(pathlib.Path(gl.__file__).resolve().parent.parent), flush=True)
    builders = {}
    for line in sys.stdin:
        width, depth, mu, n = line.split()
        key = (int(width), int(depth), float(mu))
        if key not in builders:
            builders[key] = gl.SequentialBuilder(gl.Problem.create(gl.slab(key[0], key[1]), key[2]))
        times = []
        draws = 0
        for seed in np.random.SeedSequence(2024).spawn(int(n)):
            rng = np.random.default_rng(seed)
            t0 = time.thread_time()
            *_, effort = builders[key].build(rng)
            times.append(time.thread_time() - t0)
            draws += effort["draws"]
        print(draws, *map(repr, times), flush=True)


def _start(path):
    env = dict(os.environ)
    env["PYTHONPATH"] = str(path)
    proc = subprocess.Popen([sys.executable, __file__, "--worker"], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            text=True, env=env)
    ready = proc.stdout.readline().split()
    if not ready or ready[0] != "ready":
        raise SystemExit(f"worker for {path} did not start")
    return proc, ready[1]


def _ask(proc, args, mu):
    proc.stdin.write(f"{args.width} {args.depth} {mu} {args.networks}\n")
    proc.stdin.flush()
    d, *t = proc.stdout.readline().split()
    return np.array(t, dtype=float), int(d)


def compare(args):
    here = pathlib.Path(__file__).resolve().parent.parent  # the tree this script belongs to
    workers = [_start(here), _start(args.baseline)]
    print(f"sequential builder, {args.width} x {args.depth} slab, cone schedule (defaults), one core; "
          f"{args.networks} networks, CPU time per network best of {args.repeats} interleaved repeats")
    print(f"  this tree: {workers[0][1]}\n  baseline:  {workers[1][1]}")
    print(f"{'mu':>4} {'draws/bead':>10} {'draws/s':>11} {'baseline draws/s':>17} {'ratio':>6}")
    try:
        for mu in args.mu:
            tmin = [np.full(args.networks, np.inf), np.full(args.networks, np.inf)]
            draws = [None, None]
            for _ in range(args.repeats):
                for k, (proc, _) in enumerate(workers):
                    t, d = _ask(proc, args, mu)
                    tmin[k] = np.minimum(tmin[k], t)
                    draws[k] = d
            best = [draws[k] / tmin[k].sum() for k in range(2)]
            if draws[0] != draws[1]:
                print(f"  note: the two trees made different draws ({draws[0]} against {draws[1]})")
            nb = args.width * args.depth
            print(f"{mu:4.1f} {draws[0] / args.networks / nb:10.2f} {best[0]:11.4e} {best[1]:17.4e} "
                  f"{best[0] / best[1]:6.3f}")
    finally:
        for proc, _ in workers:
            proc.stdin.close()
            proc.wait()


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--width", type=int, default=15)
    ap.add_argument("--depth", type=int, default=1000)
    ap.add_argument("--networks", type=int, default=20, help="networks per mu for the numba engine")
    ap.add_argument("--python-networks", type=int, default=1, help="networks per mu for the plain-Python baseline")
    ap.add_argument("--mu", type=float, nargs="+", default=[0.0, 0.2, 0.4, 0.6])
    ap.add_argument("--baseline", metavar="PATH", help="another granlp tree to time in the same run")
    ap.add_argument("--repeats", type=int, default=5, help="with --baseline: interleaved repeats (best kept)")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        return worker()
    if args.baseline:
        return compare(args)
    import granlp as gl

    geometry = gl.slab(args.width, args.depth)
    _warm(gl)  # compile once, outside the timings
    print(f"sequential builder, {args.width} x {args.depth} slab, cone schedule (defaults), one core")
    print(f"{'mu':>4} {'draws/bead':>10} {'numba draws/s':>14} {'numba s/net':>12} "
          f"{'python draws/s':>15} {'python s/net':>13} {'speed-up':>9} {'check s/net':>12}")
    for mu in args.mu:
        pb = gl.Problem.create(geometry, mu)
        fast = gl.SequentialBuilder(pb)
        slow = gl.SequentialBuilder(pb, jit=False)
        seeds = np.random.SeedSequence(2024).spawn(args.networks)
        tf, df = timed_build(fast, seeds)
        ts, ds = timed_build(slow, seeds[: args.python_networks])
        nets = fast.run(3, seed=1)
        singles = [nets[k] for k in range(len(nets))]  # the checker's time, not the slicing's
        t0 = time.perf_counter()
        for n in singles:
            gl.verify(n)
        tc = (time.perf_counter() - t0) / len(singles)
        rf, rs = df / tf, ds / ts
        print(f"{mu:4.1f} {df / args.networks / pb.n_beads:10.2f} {rf:14.3e} {tf / args.networks:12.4f} "
              f"{rs:15.3e} {ts / args.python_networks:13.3f} {rf / rs:9.0f} {tc:12.4f}")


if __name__ == "__main__":
    main()
