"""Cross-checks of the whole-network LP against the rest of granlp.

Prints one table row per check and exits 1 if any fails:

(a) every network of the sequential builder is a feasible point of the LP's matrices;
(b) LP vertices (HiGHS, Clarabel, cvxpy) pass the shared checker;
(c) HiGHS, Clarabel and cvxpy agree on feasibility and on optimal values;
(d) a dead end of the sequential builder (forward draws, no backtracking) is confirmed
    infeasible by the LP with a verified certificate, and fixing fewer layers is
    feasible;
(e) mu = 0 gives a single point (min = max for every variable of every bead);
(f) the heap(101), b = +1.275 finding: no network for mu >= 0.4 (certificate).

Usage: ``python scripts/crosscheck.py [--seed S] [--quick]``.
"""

import argparse
import sys
import time

import numpy as np

import granlp as gl
from granlp.equations import p_interval, vertex_charges, vertex_split
from granlp.lp import LinearProgram
from granlp.lp.formulation import Formulation
from granlp.samplers.vertex import VertexSampler

BACKENDS = ("highs", "clarabel", "cvxpy")
#: Tolerance of (c): optimal values agree within this fraction of sum|c_j| <C(z_j)>.
AGREE_RTOL = 1e-6

rows = []


def report(tag, ok, what, detail):
    rows.append((tag, ok, what, detail))
    print(f"({tag}) {'PASS' if ok else 'FAIL'}  {what}: {detail}", flush=True)


def check_a(seed):
    worst = 0.0
    n = 0
    for pr in (gl.Problem.create(gl.slab(15, 60), 0.4), gl.Problem.create(gl.slab(15, 60), 0.2, 0.5),
               gl.Problem.create(gl.heap(31), 0.3)):
        F = Formulation(pr)
        nets = gl.SequentialBuilder(pr).run(5, seed=seed)
        for k in range(len(nets)):
            x = F.to_vector(nets.q1[k], nets.q2[k], nets.s1[k], nets.s2[k])
            eq, cone, bound = F.residuals(x)
            scale = np.repeat(F.layer_mean[F.bead_z], 3)
            worst = max(worst, float(np.max(eq / scale)), float(np.max(cone / np.repeat(F.layer_mean[F.bead_z], 4))),
                        float(np.max(bound)))
            n += 1
    report("a", worst < 1e-12, "builder networks are feasible points of the LP matrices",
           f"{n} networks (slab 15x60 mu .4, slab 15x60 mu .2 b .5, heap(31) mu .3), worst relative residual {worst:.1e} (< 1e-12)")


def check_b(seed):
    pr = gl.Problem.create(gl.slab(15, 60), 0.4)
    details = []
    ok = True
    for be in BACKENDS:
        s = VertexSampler(pr, backend=be)
        nets = s.run(3, seed=seed)
        rep = gl.check(nets)
        act = nets.effort["n_active"]
        ok &= rep.ok and bool(np.all(act >= pr.n_beads))
        details.append(f"{be}: {rep.n_networks} pass, active {act.min()}..{act.max()} >= N={pr.n_beads}, "
                       f"vertex={int(nets.effort['vertex'].min())}")
    report("b", ok, "LP optima pass the shared checker", "; ".join(details))


def check_c(seed):
    rng = np.random.default_rng(seed)
    slab = gl.Problem.create(gl.slab(10, 30), 0.4)
    cmax = LinearProgram(slab, backend="highs").bead_range(29, 0, "charge")[1]
    cases = [("slab 10x30 mu .4", slab, None, True),
             ("heap(40) mu .5 b 1.275", gl.Problem.create(gl.heap(40), 0.5, 1.275), None, False),
             (f"slab 10x30 mu .4, C(29,0) >= 1.001 max = {1.001 * cmax:.2f}", slab, (29, 0, 1.001 * cmax), False),
             (f"slab 10x30 mu .4, C(29,0) >= 0.999 max = {0.999 * cmax:.2f}", slab, (29, 0, 0.999 * cmax), True)]
    ok = True
    feas_detail = []
    for name, pr, req, expect in cases:
        got = []
        for be in BACKENDS:
            lp = LinearProgram(pr, backend=be)
            if req:
                lp.require_charge(req[0], req[1], at_least=req[2])
            r = lp.feasible()
            got.append(r.status == "optimal")
            if r.status == "infeasible":
                ok &= r.certificate.check.ok
        ok &= all(g == expect for g in got)
        feas_detail.append(f"{name}: {'feasible' if expect else 'infeasible'} x{sum(g == expect for g in got)}")
    pr = gl.Problem.create(gl.slab(10, 30), 0.4)
    lps = {be: LinearProgram(pr, backend=be) for be in BACKENDS}
    F = lps["highs"].formulation
    worst = 0.0
    for _ in range(5):
        c = rng.standard_normal(F.n_vars) / np.repeat(F.layer_mean[F.bead_z], 4)
        vals = {}
        for be, lp in lps.items():
            lp.set_objective(c)
            vals[be] = lp.solve().objective
        scale = float(np.sum(np.abs(c) * np.repeat(F.layer_mean[F.bead_z], 4)))
        worst = max(worst, max(abs(vals[b] - vals["highs"]) / scale for b in BACKENDS))
    ok &= worst < AGREE_RTOL
    report("c", ok, "HiGHS, Clarabel and cvxpy agree",
           "; ".join(feas_detail) + f"; 5 random objectives on slab 10x30: max |obj - obj_highs| / sum|c||<C>| "
           f"= {worst:.1e} (tolerance {AGREE_RTOL:g})")


def forward_dead_end(pr, rng, max_tries=200):
    """Forward draws (uniform p in its interval, no backtracking) until an interval is empty.

    Returns ``(z_fail, i_fail, (q1, q2, s1, s2))`` with layers ``< z_fail`` drawn.
    """
    g = pr.geometry
    a1, b1, a2, b2 = pr.slopes
    D, W = pr.shape
    for _ in range(max_tries):
        arrs = [np.zeros((D, W)) for _ in range(4)]
        q1, q2, s1, s2 = arrs
        for z in range(D):
            for i in range(W):
                if z == 0:
                    Q1 = Q2 = 0.5 * g.lid[i]
                    S = 0.0
                else:
                    a, b = g.upper_left[z, i], g.upper_right[z, i]
                    Q1, Q2 = q1[z - 1, a], q2[z - 1, b]
                    S = s1[z - 1, a] + s2[z - 1, b]
                n1, n2 = vertex_charges.py_func(Q1, Q2, S, g.weight)
                lo, hi = p_interval.py_func(n1, n2, S, a1, b1, a2, b2)
                if lo > hi:
                    if z >= 2:
                        return z, i, tuple(arrs)
                    break
                p = rng.uniform(lo, hi)
                q1[z, i], q2[z, i] = n1, n2
                s1[z, i], s2[z, i] = vertex_split.py_func(S, p)
            else:
                continue
            break
    raise RuntimeError("no dead end found")


def check_d(seed, depth, n_more=5):
    rng = np.random.default_rng(seed)
    W, mu = 15, 0.4
    full = gl.Problem.create(gl.slab(W, depth), mu)
    zf, i_f, arrs = forward_dead_end(full, rng)
    lines = [f"forward draws on slab {W}x{depth} mu {mu}: bead ({zf},{i_f}) has an empty interval"]
    ok = True
    # fixing all zf drawn layers: no completion within 1 further layer (and none at full depth)
    for be in ("highs", "clarabel"):
        for d in (zf + 1, depth):
            lp = LinearProgram(gl.Problem.create(gl.slab(W, d), mu), backend=be)
            lp.fix_layers(zf, tuple(a[:d] for a in arrs))
            r = lp.feasible()
            good = r.status == "infeasible" and r.certificate.check.ok
            ok &= good
            lines.append(f"{be}: fix {zf} layers, depth {d}: {r.status}"
                         + (f" (certificate verified, relative margin {r.certificate.check.relative:.1e}, "
                            f"support layers {r.certificate.support_layers(lp.formulation).tolist()})" if good else ""))
    # fixing fewer layers
    feasible_at = None
    for k in range(zf - 1, -1, -1):
        lp = LinearProgram(full)
        lp.fix_layers(k, arrs)
        r = lp.feasible()
        if r.status == "optimal":
            feasible_at = k
            lines.append(f"fix {k} layers ({zf - k} fewer): feasible to depth {depth} (completion passes the checker)")
            break
        # smallest number of further layers that already proves it
        m = next(m for m in range(1, depth - k + 1) if _infeasible_within(W, mu, arrs, k, m))
        lines.append(f"fix {k} layers: infeasible already within {m} further layer(s) (verified certificate)")
    ok &= feasible_at is not None and feasible_at >= zf - 2
    # more dead ends, in short: (failing layer, layers fixed when first feasible, further layers needed)
    stats = []
    for s in range(1, n_more + 1):
        zf2, _, arrs2 = forward_dead_end(full, np.random.default_rng(seed + 1000 * s))
        proved = _infeasible_within(W, mu, arrs2, zf2, 1)
        ok &= proved
        k_ok = None
        m_needed = {}
        for k in range(zf2 - 1, -1, -1):
            lp = LinearProgram(full)
            lp.fix_layers(k, arrs2)
            if lp.feasible().status == "optimal":
                k_ok = k
                break
            m_needed[k] = next(m for m in range(1, depth - k + 1) if _infeasible_within(W, mu, arrs2, k, m))
        stats.append((zf2, proved, k_ok, m_needed))
    if stats:
        lines.append(f"{n_more} more dead ends (failing layer z_f: certified within 1 layer; feasible with k layers fixed"
                     "; k' < z_f infeasible within m layers): "
                     + ", ".join(f"z_f={z} {'yes' if pr else 'NO'} k={k}" + (f" {dict(m)}" if m else "")
                                 for z, pr, k, m in stats))
    report("d", ok, "a dead end of the forward builder is an LP infeasibility", "; ".join(lines))


def _infeasible_within(W, mu, arrs, k, m):
    lp = LinearProgram(gl.Problem.create(gl.slab(W, k + m), mu))
    lp.fix_layers(k, tuple(a[: k + m] for a in arrs))
    r = lp.feasible()
    return r.status == "infeasible" and r.certificate.check.ok


def check_e():
    pr = gl.Problem.create(gl.slab(8, 10), 0.0)
    lp = LinearProgram(pr, backend="highs", method="primal")
    F = lp.formulation
    worst = 0.0
    for z in range(pr.shape[0]):
        for i in range(pr.shape[1]):
            for q in ("q1", "q2", "s1", "s2"):
                lo, hi = lp.bead_range(z, i, q)
                worst = max(worst, (hi - lo) / F.layer_mean[z])
    ok = worst < 1e-9
    lpc = LinearProgram(pr, backend="clarabel")
    wc = 0.0
    for (z, i) in ((0, 0), (5, 3), (9, 7)):
        for q in ("p", "charge"):
            lo, hi = lpc.bead_range(z, i, q)
            wc = max(wc, (hi - lo) / F.layer_mean[z])
    ok &= wc < 1e-7
    report("e", ok, "mu = 0 gives a single point",
           f"slab 8x10: max over all 320 variables of (max - min)/<C(z)> = {worst:.1e} (HiGHS, < 1e-9); "
           f"Clarabel on 6 bead quantities: {wc:.1e} (< 1e-7)")


def check_f():
    lines = []
    ok = True
    for mu in (0.4, 0.6):
        pr = gl.Problem.create(gl.heap(101), mu, 1.275)
        for be in ("highs", "clarabel"):
            lp = LinearProgram(pr, backend=be)
            r = lp.feasible()
            good = r.status == "infeasible" and r.certificate.check.ok
            ok &= good
            lines.append(f"mu {mu} {be}: {r.status}" + (
                f", certificate verified (margin {r.certificate.check.margin:.3g}, support layers "
                f"{r.certificate.support_layers(lp.formulation).tolist() if be == 'highs' else '...'})" if good else ""))
    # smallest mu with no network, by bisection (HiGHS; each infeasible answer has a verified certificate)
    lo, hi = 0.3, 0.4
    for _ in range(12):
        mid = 0.5 * (lo + hi)
        try:
            r = LinearProgram(gl.Problem.create(gl.heap(101), mid, 1.275), backend="highs").feasible()
        except gl.SolverError as e:
            lines.append(f"bisection stopped at mu = {mid:.5f}: {e}")
            break
        if r.status == "optimal":
            lo = mid
        else:
            hi = mid
    lines.append(f"threshold: feasible at mu = {lo:.5f}, infeasible (verified) at mu = {hi:.5f}")
    r = LinearProgram(gl.Problem.create(gl.heap(4), 0.4, 1.275)).feasible()
    ok &= r.status == "infeasible"
    lines.append(f"heap(4) (the top two rows alone) mu .4: {r.status}")
    # the same threshold for heap(4), by the LP and by the builder's interval algebra alone
    t_lp = _bisect(lambda m: LinearProgram(gl.Problem.create(gl.heap(4), m, 1.275)).feasible().status == "optimal")
    t_scan = _bisect(_heap4_scan)
    ok &= abs(t_lp[0] - t_scan[0]) < 1e-5 and t_lp[0] <= hi + 1e-5 and t_lp[1] >= lo - 1e-5
    lines.append(f"heap(4) threshold: LP {t_lp[0]:.6f}..{t_lp[1]:.6f}, interval scan of the top bead's p "
                 f"{t_scan[0]:.6f}..{t_scan[1]:.6f} (the heap(101) threshold is that of its top two rows)")
    report("f", ok, "heap(101), b = +1.275: no exact network", "; ".join(lines))


def _bisect(feasible, lo=0.3, hi=0.45, steps=20):
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        if feasible(mid):
            lo = mid
        else:
            hi = mid
    return lo, hi


def _heap4_scan(mu, bias=1.275, n=20001):
    """heap(4) has a network iff some p of the top bead leaves both row-1 beads below it an interval."""
    pr = gl.Problem.create(gl.heap(4), mu, bias)
    a1, b1, a2, b2 = pr.slopes
    lo0, hi0 = p_interval.py_func(0.5, 0.5, 0.0, a1, b1, a2, b2)
    if lo0 > hi0:
        return False
    for p in np.linspace(lo0, hi0, n):
        s1, s2 = vertex_split.py_func(0.0, p)
        # bead (1, 1) gets Q2, S2 from the top bead; bead (1, 2) gets Q1, S1
        l1, h1 = p_interval.py_func(*vertex_charges.py_func(0.0, 0.5, s2, 1.0), s2, a1, b1, a2, b2)
        l2, h2 = p_interval.py_func(*vertex_charges.py_func(0.5, 0.0, s1, 1.0), s1, a1, b1, a2, b2)
        if l1 <= h1 and l2 <= h2:
            return True
    return False


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seed", type=int, default=2026)
    p.add_argument("--depth", type=int, default=40, help="slab depth of check (d)")
    p.add_argument("--dead-ends", type=int, default=5, help="further dead ends summarised in (d)")
    args = p.parse_args(argv)
    t0 = time.time()
    check_a(args.seed)
    check_b(args.seed)
    check_c(args.seed)
    check_d(args.seed, args.depth, args.dead_ends)
    check_e()
    check_f()
    print()
    print(f"{'check':6} {'result':7} what")
    for tag, ok, what, _ in rows:
        print(f"({tag})    {'PASS' if ok else 'FAIL':7} {what}")
    n_ok = sum(ok for _, ok, _, _ in rows)
    print(f"{n_ok}/{len(rows)} cross-checks pass ({time.time() - t0:.0f} s)")
    return 0 if n_ok == len(rows) else 1


if __name__ == "__main__":
    sys.exit(main())
