#!/usr/bin/env python
"""Benchmark and dead-end study of the exact sequential sampler.

Speed (default): CPU seconds per verified network (``sampler.sample``, the shared checker
included) of the exact sampler with its defaults (the exact measure) and of the
faithful builder, in the same process, on 15 x 1000 and 50 x 100 slabs at
mu = 0.1, 0.2, 0.4, 0.6, their ratio, and per exact network the dead ends of the
one-layer window, the window repairs and the dead ends they handed over, the
membership tests, the LP solves (and milliseconds per solve, wall time inside the
solver calls) and the whole-network LPs.
``--baseline PATH`` measures the same rows with the granlp tree at ``PATH`` in a
subprocess, interleaved row by row, and prints the speed-up.  One process: the
figures are per core; other jobs on the machine perturb them (say so when quoting).

Fallbacks (``--fallbacks``): each fallback (exact, certify, lp, redraw) and the
certified two-layer window at 15 x 1000, and the LP-exact sampler at 15 x 100.

Study (``--study``): on seeded ensembles,

- how often the window-K sampler meets a dead end, K = 1..4 by propagation and
  K = 1..3 by the exact window LP (``method="lp", lp_window=K``);
- for which K the window's intervals match the whole-network LP-exact interval on
  every bead of networks drawn by the LP-exact sampler (replayed histories).

History (``--history``): along networks drawn by the propagation sampler, how often
the exact window-(K+1) interval (LP) is tighter than the window-K one, K = 1, 2, 3.

    python scripts/bench_exact.py [--networks 40] [--repeat 3] [--mu 0.1 0.2 0.4 0.6] [--baseline /path/to/other/granlp]
    python scripts/bench_exact.py --fallbacks [--networks 20] [--mu 0.2 0.4 0.6]
    python scripts/bench_exact.py --study [--study-networks 100]
    python scripts/bench_exact.py --history [--history-networks 3]
"""

import argparse
import math
import time

import numpy as np

import granlp as gl
from granlp.errors import BuilderStalledError
from granlp.samplers.exact import ExactSampler, WindowLP


def per_net(fn, seeds):
    t0 = time.perf_counter()
    out = [fn(np.random.default_rng(s)) for s in seeds]
    return (time.perf_counter() - t0) / len(seeds), out


#: The table's rows: (geometry name, width, depth).
SIZES = (("15x1000", 15, 1000), ("50x100", 50, 100))


def _verified_seconds(samplers, count, seed):
    """CPU seconds per verified network (checker included) of each sampler, and its networks.

    Process CPU time, not wall time: every solver runs on one thread, and on a shared
    machine the wall time mostly measures the other jobs.  Network ``k`` is child ``k``
    of ``SeedSequence(seed)`` (:meth:`~granlp.samplers.base.IndependentSampler.sample`),
    so the samplers of a row get the same seeds.  Network ``k`` of each sampler is
    timed one after the other: a drift of the machine's speed during the row (other
    jobs, clock changes) weighs on all of them alike, so their ratio is steadier than
    with each sampler timed in a block of its own.  Returns one ``(times, networks)``
    per sampler.
    """
    gens = [s.sample(count, seed) for s in samplers]
    times = [[] for _ in samplers]
    nets = [[] for _ in samplers]
    for _ in range(count):
        for j, g in enumerate(gens):
            t0 = time.process_time()
            net = next(g)
            times[j].append(time.process_time() - t0)
            nets[j].append(net)
    return [(np.array(t), gl.Networks.concatenate(n)) for t, n in zip(times, nets)]


def _mean_se(t):
    """Mean of per-network seconds and its standard error (``nan`` for one network)."""
    return float(np.mean(t)), (float(np.std(t, ddof=1) / np.sqrt(t.size)) if t.size > 1 else math.nan)


def table_row(width, depth, mu, n_exact, n_faithful, seed):
    """One row of the table: faithful and exact seconds per verified network, dead ends, tests."""
    import warnings

    pb = gl.Problem.create(gl.slab(width, depth), mu)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if n_exact == n_faithful:
            # (paired: network k of both samplers timed one after the other)
            (tf, _), (te, nets) = _verified_seconds([gl.SequentialBuilder(pb), ExactSampler(pb)], n_exact, seed)
        else:
            ((tf, _),) = _verified_seconds([gl.SequentialBuilder(pb)], n_faithful, seed)
            ((te, nets),) = _verified_seconds([ExactSampler(pb)], n_exact, seed)
    e = nets.effort
    (mf, sf), (me, se) = _mean_se(tf), _mean_se(te)
    ratio_se = math.nan
    if tf.size == te.size and tf.size > 1:
        # the ratio of the paired means, its standard error by the delta method (with their covariance)
        c = np.cov(te, tf) / te.size
        q = me / mf
        ratio_se = float(q * math.sqrt(max(c[0, 0] / me ** 2 + c[1, 1] / mf ** 2 - 2 * c[0, 1] / (me * mf), 0.0)))
    return {"faithful": mf, "exact": me, "faithful_se": sf, "exact_se": se, "ratio_se": ratio_se,
            "exact_median": float(np.median(te)), "exact_max_share": float(np.max(te) / np.sum(te)),
            "dead_ends": float(np.mean(e["dead_ends"])),
            "membership_tests": float(np.mean(e.get("membership_tests", [0]))),
            "lp_calls": float(np.mean(e["lp_calls"])), "lp_whole": float(np.mean(e.get("lp_whole", [0]))),
            "repairs": float(np.mean(e.get("repairs", [0]))), "handovers": float(np.mean(e.get("repair_handovers", [0]))),
            "lp_ms": 1e3 * float(np.sum(e["lp_seconds"])) / max(float(np.sum(e["lp_calls"])), 1.0)}


def _warm():
    """Compile (or load from numba's cache) every kernel a row uses, dead ends and repairs included."""
    warm = gl.Problem.create(gl.slab(5, 6), 0.3)
    gl.SequentialBuilder(warm).run(1, seed=0)
    ExactSampler(warm).run(1, seed=0)
    ExactSampler(gl.Problem.create(gl.slab(15, 30, lid=100.0), 0.2)).run(3, seed=21)  # meets repaired dead ends
    ExactSampler(gl.Problem.create(gl.slab(30, 24, lid=100.0), 0.2)).run(3, seed=7)  # wide: the local relaxation
    # wide, the compiled window called from Python (the Python repair's tests)
    wide = ExactSampler(gl.Problem.create(gl.slab(50, 100), 0.2))
    wide._repair_loop_start = lambda arrays, per: None
    wide.draw(np.random.SeedSequence(2024).spawn(1)[0])


def _baseline_rows(path, args, name, mu):
    """The same row measured by the granlp at ``path`` (a subprocess; its numba cache in /tmp)."""
    import json
    import os
    import subprocess
    import sys

    env = dict(os.environ, PYTHONPATH=path, NUMBA_CACHE_DIR=os.path.join("/tmp", "numba-cache-" + path.strip("/").replace("/", "-")))
    w, d = dict((n, (w, d)) for n, w, d in SIZES)[name]
    code = ("import json,sys; sys.argv=['x']; import importlib.util as u; "
            f"spec=u.spec_from_file_location('b', {__file__!r}); b=u.module_from_spec(spec); spec.loader.exec_module(b); "
            f"b._warm(); print(json.dumps(b.table_row({w}, {d}, {mu}, {args.networks}, {args.faithful_networks}, {args.seed})))")
    # run in the other tree: with "-c" the current directory comes first on sys.path, and
    # from the root of this checkout it would import this granlp, not the baseline's
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True, cwd=path)
    return json.loads(out.stdout.strip().splitlines()[-1])


def _best(rows):
    """The best of repeated rows, the counts of the last.

    Paired rows: the repeat with the least exact mean, both samplers' figures from it
    (``paired`` set).  Otherwise: the least mean seconds of each sampler (with their
    spread), perhaps from different repeats.
    """
    best = dict(rows[-1])
    if all(math.isfinite(r.get("ratio_se", math.nan)) for r in rows):
        r = min(rows, key=lambda x: x["exact"])
        best.update({k: v for k, v in r.items() if k.startswith(("faithful", "exact", "ratio"))}, paired=True)
        return best
    for key in ("faithful", "exact"):
        r = min(rows, key=lambda x: x[key])
        for k in r:
            if k.startswith(key):
                best[k] = r[k]
    return best


def _ratio(r):
    """Exact over faithful seconds per network, and its standard error.

    Paired rows (the same repeat for both means): the delta method with the pairs'
    covariance; otherwise from the two means' spreads as if independent.
    """
    q = r["exact"] / r["faithful"]
    if r.get("paired") and math.isfinite(r.get("ratio_se", math.nan)):
        return q, r["ratio_se"]
    return q, q * math.hypot(r["exact_se"] / r["exact"], r["faithful_se"] / r["faithful"])


def speed(args):
    """The table: exact vs faithful seconds per verified network, dead ends and membership tests per network."""
    _warm()
    base = f", baseline {args.baseline} in a subprocess, interleaved" if args.baseline else ""
    print(f"CPU seconds per verified network (sampler.sample, shared checker included), one process{base}; "
          f"{args.networks} exact and {args.faithful_networks} faithful networks per row (the same seeds"
          f"{'; network k of both timed one after the other' if args.networks == args.faithful_networks else ''}), "
          f"best of {args.repeat}; +- one standard error (of the mean over the row's networks; of the ratio of "
          f"the paired means by the delta method); 'max share': "
          f"the costliest exact network's share of the row's exact seconds")
    head = (f"{'size':>8} {'mu':>4} {'faithful':>9} {'exact':>9} {'+-':>7} {'ratio':>6} {'+-':>5} {'median':>9} "
            f"{'max share':>9} {'dead ends':>10} {'repairs':>8} "
            f"{'handed':>7} {'tests':>7} {'LP calls':>9} {'ms/LP':>6} {'whole LP':>9}")
    if args.baseline:
        head += f" {'baseline':>9} {'speed-up':>9}"
    print(head)
    for name, w, d in SIZES:
        for mu in args.mu:
            rows, brows = [], []
            for _ in range(args.repeat):
                rows.append(table_row(w, d, mu, args.networks, args.faithful_networks, args.seed))
                if args.baseline:
                    brows.append(_baseline_rows(args.baseline, args, name, mu))
            best = _best(rows)
            q, dq = _ratio(best)
            line = (f"{name:>8} {mu:4.1f} {best['faithful']:9.4f} {best['exact']:9.4f} {best['exact_se']:7.4f} "
                    f"{q:6.1f} {dq:5.1f} {best['exact_median']:9.4f} {best['exact_max_share']:9.2f} "
                    f"{best['dead_ends']:10.2f} {best['repairs']:8.2f} "
                    f"{best['handovers']:7.2f} {best['membership_tests']:7.2f} "
                    f"{best['lp_calls']:9.2f} {best['lp_ms']:6.2f} {best['lp_whole']:9.2f}")
            if args.baseline:
                bbest = _best(brows) if "exact_se" in brows[0] else {"exact": min(b["exact"] for b in brows)}
                line += f" {bbest['exact']:9.4f} {bbest['exact'] / best['exact']:9.2f}"
            print(line, flush=True)


def fallbacks(args):
    """``--fallbacks``: each fallback and the certified window at 15 x 1000, and LP-exact at 15 x 100."""
    _warm()
    print(f"exact sampler vs faithful builder, one core, {args.networks} networks per row (seconds per network)")
    print(f"{'geometry':>10} {'mu':>4} {'method/fb':>11} {'faithful':>10} {'exact':>10} {'ratio':>7} "
          f"{'dead ends/net':>14} {'LP calls/net':>13} {'draws/bead f.':>14}")
    for mu in args.mu:
        pb = gl.Problem.create(gl.slab(15, 1000), mu)
        seeds = np.random.SeedSequence(2024).spawn(args.networks)
        tf, outf = per_net(gl.SequentialBuilder(pb).build, seeds)
        dpb = np.mean([o[-1]["draws"] for o in outf]) / pb.n_beads
        for method, fb in (("propagate", "exact"), ("propagate", "certify"), ("propagate", "lp"),
                           ("propagate", "redraw"), ("certify", "lp")):
            ex = ExactSampler(pb, method=method, fallback=fb)
            te, oute = per_net(ex.build, seeds)
            dead = np.mean([o[-1]["dead_ends"] for o in oute])
            lpc = np.mean([o[-1]["lp_calls"] for o in oute])
            print(f"{'15x1000':>10} {mu:4.1f} {method[:4] + '/' + fb[:6]:>11} {tf:10.5f} {te:10.5f} {te / tf:7.2f} {dead:14.2f} {lpc:13.1f} "
                  f"{dpb:14.2f}", flush=True)
    for mu in args.lp_mu:
        pb = gl.Problem.create(gl.slab(15, 100), mu)
        seeds = np.random.SeedSequence(7).spawn(args.lp_networks)
        tf, _ = per_net(gl.SequentialBuilder(pb).build, np.random.SeedSequence(7).spawn(20))
        te, oute = per_net(ExactSampler(pb, method="lp").build, seeds)
        lpc = np.mean([o[-1]["lp_calls"] for o in oute])
        dead = np.mean([o[-1]["dead_ends"] for o in oute])
        print(f"{'15x100':>10} {mu:4.1f} {'LP-exact':>11} {tf:10.5f} {te:10.3f} {te / tf:7.0f} {dead:14.2f} {lpc:13.1f}",
              flush=True)


def dead_end_study(args):
    W = 15
    print(f"\ndead ends of the window-K sampler (fallback='raise'), slabs {W} x depth, seeded ensembles")
    print("(a network stops at its first dead end; 'layers/dead end' = layers drawn in all networks "
          "/ dead ends, a lower bound on the mean distance between dead ends when few networks end)")
    print(f"{'mu':>4} {'method':>10} {'K':>2} {'depth':>6} {'networks':>9} {'dead-ended':>11} "
          f"{'layers/dead end':>16} {'s/net':>8}")
    for mu in args.mu:
        rows = [("propagate", 1, args.study_depth, args.study_networks)]
        rows += [("propagate", k, args.study_depth_k, args.study_networks_k) for k in (2, 3, 4)]
        rows += [("lp", k, args.study_depth_lp, args.study_networks_lp) for k in (1, 2, 3)]
        for method, k, depth, n in rows:
            pb = gl.Problem.create(gl.slab(W, depth), mu)
            s = ExactSampler(pb, method=method, window=k, lp_window=k, fallback="raise")
            dead = 0
            layers = 0
            t0 = time.perf_counter()
            for child in np.random.SeedSequence(31).spawn(n):
                try:
                    s.build(np.random.default_rng(child))
                    layers += depth
                except BuilderStalledError as e:
                    dead += 1
                    layers += int(e.effort["draws"]) // W
            dt = (time.perf_counter() - t0) / n
            per = f"{layers / dead:16.0f}" if dead else f"{'> ' + str(layers):>16}"
            print(f"{mu:4.1f} {method:>10} {k:2d} {depth:6d} {n:9d} {dead:11d} {per} {dt:8.3f}", flush=True)


def rows_study(args):
    D, W = 100, 15
    print(f"\nbounds propagation K = 2, 4 against the exact one-layer window along the same histories "
          f"({args.match_networks} propagation networks of {W} x {D} per mu): beads whose interval is tighter")
    print(f"{'mu':>4} {'beads':>6} {'K=2 tighter':>12} {'K=4 tighter':>12} {'max difference / <C>':>21}")
    for mu in args.mu:
        pb = gl.Problem.create(gl.slab(W, D), mu)
        s1, s2, s4 = ExactSampler(pb), ExactSampler(pb, window=2), ExactSampler(pb, window=4)
        cz = (pb.geometry.layer_load() / W)[:, None] * np.ones((1, W))
        n = t2 = t4 = 0
        mx = 0.0
        for child in np.random.SeedSequence(99).spawn(args.match_networks):
            *_, p, plo, phi, _ = s1.build(np.random.default_rng(child))
            st, di = ExactSampler.visiting_order(np.random.default_rng(child), D, W)
            l1, h1, _ = s1.replay(p, st, di)
            l2, h2, _ = s2.replay(p, st, di)
            l4, h4, _ = s4.replay(p, st, di)
            m = np.isfinite(l1) & np.isfinite(l2) & np.isfinite(l4)
            e2 = ((l2 - l1) + (h1 - h2))[m] / cz[m]
            e4 = ((l4 - l1) + (h1 - h4))[m] / cz[m]
            n += int(m.sum())
            t2 += int((e2 > 1e-9).sum())
            t4 += int((e4 > 1e-9).sum())
            mx = max(mx, float(e2.max()), float(e4.max()))
        print(f"{mu:4.1f} {n:6d} {t2:12d} {t4:12d} {mx:21.2e}", flush=True)


def match_study(args):
    D, W = args.match_depth, 15
    print(f"\nwindow intervals against the whole-network LP-exact interval, {args.match_networks} "
          f"LP-exact networks of {W} x {D} (replayed histories; match: |difference| <= 1e-6 <C>)")
    print(f"{'mu':>4} {'method':>10} {'K':>2} {'beads':>6} {'matching':>9} {'max excess / <C>':>17}")
    for mu in args.mu:
        pb = gl.Problem.create(gl.slab(W, D), mu)
        ref = ExactSampler(pb, method="lp")
        hist = []
        for child in np.random.SeedSequence(77).spawn(args.match_networks):
            out = ref.build(np.random.default_rng(child))
            st, di = ExactSampler.visiting_order(np.random.default_rng(child), D, W)
            hist.append((out, st, di))
        cz = (pb.geometry.layer_load() / W)[:, None]
        for method, k in [("propagate", 1), ("propagate", 2), ("propagate", 3), ("propagate", 4),
                          ("lp", 1), ("lp", 2), ("lp", 3)]:
            good = tot = 0
            excess = 0.0
            s = ExactSampler(pb, window=k, fallback="raise")
            for (q1, q2, s1, s2, p, plo, phi, _), st, di in hist:
                if method == "propagate":
                    lo, hi, _ = s.replay(p, st, di)
                else:
                    lo, hi = np.full((D, W), np.nan), np.full((D, W), np.nan)
                    for z in range(D):
                        lp = WindowLP(s._form, z, min(D - 1, z + k), (q1, q2, s1, s2))
                        i = st[z] - di[z]
                        for _ in range(W):
                            i = (i + di[z]) % W
                            lo[z, i], hi[z, i] = lp.p_range(z, i)
                            lp.fix(z, i, s1[z, i], s2[z, i])
                ex = np.maximum(plo - lo, 0) + np.maximum(hi - phi, 0)
                ex = np.where(np.isnan(ex), np.inf, ex) / cz
                good += int(np.sum(ex <= 1e-6))
                tot += ex.size
                excess = max(excess, float(np.max(ex)))
            print(f"{mu:4.1f} {method:>10} {k:2d} {tot:6d} {good / tot:9.4f} {excess:17.3e}", flush=True)


def history_study(args):
    D, W = args.history_depth, 15
    print(f"\nexact window-K LP intervals along histories of the propagation sampler (K = 1, LP fallback), "
          f"{args.history_networks} networks of {W} x {D}: beads whose window-(K+1) interval is tighter than "
          f"the window-K one (by > 1e-7 <C>)")
    print(f"{'mu':>4} {'beads':>6} {'K=1 vs 2':>9} {'K=2 vs 3':>9} {'K=3 vs 4':>9} {'median shrink (K=1 vs 2)':>25}")
    for mu in args.mu:
        pb = gl.Problem.create(gl.slab(W, D), mu)
        s = ExactSampler(pb)
        cz = pb.geometry.layer_load() / W
        n = 0
        tighter = [0, 0, 0]
        shrink = []
        for child in np.random.SeedSequence(55).spawn(args.history_networks):
            q1, q2, s1, s2, *_ = s.build(np.random.default_rng(child))
            st, di = ExactSampler.visiting_order(np.random.default_rng(child), D, W)
            for z in range(D - 4):
                lps = [WindowLP(s._form, z, z + k, (q1, q2, s1, s2)) for k in (1, 2, 3, 4)]
                i = st[z] - di[z]
                for _ in range(W):
                    i = (i + di[z]) % W
                    r = [lp.p_range(z, i) for lp in lps]
                    n += 1
                    if any(x is None for x in r):
                        break
                    for k in range(3):
                        ex = (max(r[k + 1][0] - r[k][0], 0) + max(r[k][1] - r[k + 1][1], 0)) / cz[z]
                        if ex > 1e-7:
                            tighter[k] += 1
                            if k == 0:
                                shrink.append(ex * cz[z] / (r[0][1] - r[0][0]))
                    for lp in lps:
                        lp.fix(z, i, s1[z, i], s2[z, i])
        med = float(np.median(shrink)) if shrink else 0.0
        print(f"{mu:4.1f} {n:6d} {tighter[0]:9d} {tighter[1]:9d} {tighter[2]:9d} {med:25.3f}", flush=True)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mu", type=float, nargs="+", default=[0.1, 0.2, 0.4, 0.6])
    ap.add_argument("--networks", type=int, default=40, help="exact networks per row (speed)")
    ap.add_argument("--faithful-networks", type=int, default=40, help="faithful networks per row (speed)")
    ap.add_argument("--seed", type=int, default=2024, help="seed of every row (speed)")
    ap.add_argument("--repeat", type=int, default=3, help="repeats per row, best kept (speed)")
    ap.add_argument("--baseline", default=None, help="path of another granlp tree measured in the same run (speed)")
    ap.add_argument("--fallbacks", action="store_true", help="time each fallback at 15 x 1000 instead")
    ap.add_argument("--lp-networks", type=int, default=1, help="15 x 100 LP-exact networks per mu (speed)")
    ap.add_argument("--lp-mu", type=float, nargs="*", default=[0.4], help="mu of the LP-exact timing (slow)")
    ap.add_argument("--study", action="store_true", help="run the dead-end and match studies instead")
    ap.add_argument("--study-networks", type=int, default=1000)
    ap.add_argument("--study-depth", type=int, default=200)
    ap.add_argument("--study-networks-k", type=int, default=20)
    ap.add_argument("--study-depth-k", type=int, default=200)
    ap.add_argument("--study-networks-lp", type=int, default=4)
    ap.add_argument("--study-depth-lp", type=int, default=100)
    ap.add_argument("--match-networks", type=int, default=3)
    ap.add_argument("--match-depth", type=int, default=30)
    ap.add_argument("--history", action="store_true", help="run the window-LP study along propagation histories")
    ap.add_argument("--history-networks", type=int, default=3)
    ap.add_argument("--history-depth", type=int, default=100)
    args = ap.parse_args()
    if args.history:
        history_study(args)
    elif args.study:
        dead_end_study(args)
        rows_study(args)
        match_study(args)
    elif args.fallbacks:
        fallbacks(args)
    else:
        speed(args)


if __name__ == "__main__":
    main()
