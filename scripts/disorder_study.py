#!/usr/bin/env python
"""Geometric disorder study: does a slightly disordered piling change the picture?

For each disorder amplitude ``d`` (contact angles uniform in ``[60-d, 60+d]``
degrees, drawn once per piling) and friction ``mu``, the faithful sequential builder
draws one network on each of ``--pilings`` independent pilings (disorder seed = the
piling's index): the ensemble averages over the angles and over the builder.  Per
``(d, mu)`` it prints

- ``nets``: pilings where the builder found a network; ``none``: pilings proven to
  have none (at ``mu = 0`` the network is unique and the builder's failure is a
  proof: some contact would have to pull; at ``mu > 0`` a verified LP
  infeasibility certificate); ``z_t``: median first layer the builder could not
  complete on the failing pilings;
- ``sigma_f`` and the apparent tail exponent ``alpha`` (fit window quoted) of
  ``P(f)`` over the bottom half of a ``W x D`` slab under a free surface, w = 1
  (:class:`granlp.observables.ChargeDistribution`);
- ``kappa``, the loss per layer of the maximum mean charge under a localized
  overload (:class:`granlp.observables.OverloadResponse`): slab ``W x D_r`` with
  ``lid = 1``, ``overload = (W//2, 10)``, ``weight = 0``, one network per piling.

Errors are delete-one-group jackknife errors over pilings (piling ``k`` in group
``k % 20``).  ``--lp K`` adds, for ``mu > 0``, ``sigma_f`` of ``K`` LP vertices
(``lp-vertex``, Clarabel) per ``(d, mu)`` for contrast.

    python scripts/disorder_study.py [--pilings 200] [--width 15] [--depth 200]
"""

import argparse
import time

import numpy as np

import granlp as gl
from granlp.ensemble import run_ensemble
from granlp.errors import BuilderStalledError, GranlpError
from granlp.observables import ChargeDistribution, OverloadResponse

GROUPS = 20


def _piling_sum(obs):
    """Sum an observable's state over its groups (one piling's contribution)."""
    st = obs.state
    return {k: v.sum(axis=0) for k, v in st.items()}


def accumulate_pilings(make_problem, observable, pilings, mu, seed, budget=None):
    """One network per piling.

    Returns ``(observable, n_ok, tension, n_infeasible)``: ``tension`` lists, for the
    pilings where the builder fails, the first layer it could not complete; at
    ``mu = 0`` the network is unique (each bead's interval is a point), so that
    failure means no network exists; at ``mu > 0`` the whole-network LP decides
    (``n_infeasible``: pilings with a verified infeasibility certificate).
    """
    from granlp.lp import LinearProgram

    total = observable.empty_copy()
    ok = 0
    tension = []
    infeasible = 0
    for k in range(pilings):
        pb = make_problem(k)
        builder = gl.SequentialBuilder(pb, max_draws=budget)
        try:
            res = run_ensemble(builder, {"o": observable.empty_copy()}, 1, seed=seed * 100003 + k, workers=1, progress=False)
        except BuilderStalledError as e:
            tension.append(e.effort.get("reached_depth", -1) + 1)
            if mu == 0:
                infeasible += 1
            elif LinearProgram(pb).feasible(raise_on_error=False).status == "infeasible":
                infeasible += 1
            continue
        o = res["o"]
        total.add_group_state(k % GROUPS, _piling_sum(o), o.geometry, o.law)
        ok += 1
    return total, ok, tension, infeasible


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pilings", type=int, default=200, help="pilings (= networks) per (d, mu)")
    ap.add_argument("--width", type=int, default=15)
    ap.add_argument("--depth", type=int, default=200, help="depth of the P(f) slab")
    ap.add_argument("--response-depth", type=int, default=30, help="depth of the overload slab")
    ap.add_argument("--disorder", type=float, nargs="+", default=[0.0, 1.0, 3.0, 5.0])
    ap.add_argument("--mu", type=float, nargs="+", default=[0.0, 0.2, 0.4])
    ap.add_argument("--lp", type=int, default=0, help="LP vertices per (d, mu > 0) for contrast (default 0: none)")
    ap.add_argument("--seed", type=int, default=2026)
    args = ap.parse_args()
    W, D, Dr = args.width, args.depth, args.response_depth
    print(f"disorder study: slab {W} x {D} (P(f), bottom half, w = 1, free surface) and {W} x {Dr} "
          f"(overload dC0 = 10 on bead {W // 2}, lid 1, w = 0); {args.pilings} pilings per (d, mu), "
          "one sequential-builder network each")
    head = (f"{'d':>4} {'mu':>4} {'nets':>9} {'none':>5} {'z_t':>5} {'sigma_f':>16} {'alpha':>15} {'window f':>12} "
            f"{'nets_r':>9} {'none':>5} {'kappa':>16}")
    if args.lp:
        head += f" {'sigma_f LP':>16}"
    print(head)
    t0 = time.time()
    for d in args.disorder:
        for mu in args.mu:
            budget = 20 * W * D if mu == 0 else None  # mu = 0: the network is unique, backtracking cannot help

            def pf_problem(k, d=d, mu=mu):
                return gl.Problem.create(gl.slab(W, D, disorder=d, disorder_seed=k), mu)

            def rs_problem(k, d=d, mu=mu):
                return gl.Problem.create(gl.slab(W, Dr, lid=1.0, overload=(W // 2, 10.0), weight=0.0,
                                                 disorder=d, disorder_seed=k), mu)

            f, ok, tension, inf_f = accumulate_pilings(pf_problem, ChargeDistribution(groups=GROUPS), args.pilings, mu,
                                                args.seed, budget=budget)
            r, ok_r, _, inf_r = accumulate_pilings(rs_problem, OverloadResponse(groups=GROUPS), args.pilings, mu,
                                            args.seed + 1, budget=20 * W * Dr if mu == 0 else None)
            zt = f"{int(np.median(tension))}" if tension else "-"
            if ok:
                s = f.sigma_f()
                sig = f"{float(s.value):.4f} +- {float(s.error):.4f}"
                alpha, win = "-", "-"
                if float(s.value) > 1e-6:  # the regular frictionless piling has f = 1 exactly: no tail
                    try:
                        tf = f.tail_fit()
                        if tf.window[1] > tf.window[0] and np.isfinite(tf.alpha):
                            alpha = f"{tf.alpha:.3f} +- {tf.alpha_err:.3f}"
                            win = f"[{tf.window[0]:.2f}, {tf.window[1]:.2f}]"
                    except (GranlpError, ValueError, RuntimeError):
                        pass
            else:
                sig, alpha, win = "-", "-", "-"
            if ok_r:
                kp = r.kappa()
                kap = f"{float(kp.value):.4f} +- {float(kp.error):.4f}"
            else:
                kap = "-"
            line = (f"{d:4.0f} {mu:4.1f} {ok:>4}/{args.pilings:<4} {inf_f:>5} {zt:>5} {sig:>16} {alpha:>15} {win:>12} "
                    f"{ok_r:>4}/{args.pilings:<4} {inf_r:>5} {kap:>16}")
            if args.lp:
                if mu > 0:
                    o = ChargeDistribution(groups=min(GROUPS, args.lp))
                    for k in range(args.lp):
                        nets = gl.VertexSampler(pf_problem(k)).run(1, seed=args.seed * 100003 + 50000 + k)
                        o.accumulate(nets, group=k)
                    s = o.sigma_f()
                    line += f" {float(s.value):.4f} +- {float(s.error):.4f}"
                else:
                    line += f" {'-':>16}"
            print(line, flush=True)
    print(f"({time.time() - t0:.0f} s; d in degrees; nets: pilings with a network; z_t: median first layer "
          "the builder could not complete (where it fails); none: pilings proven to have no network (mu = 0: the unique "
          "frictionless solution needs a pulling contact; mu > 0: verified LP infeasibility certificate); alpha: apparent exponent of P(f) ~ exp(-c f^alpha) on the window; "
          "nets_r: overload pilings with a network; kappa: loss of C_max per layer, layers 2..W//2-1, "
          "units of the lid charge)")


if __name__ == "__main__":
    main()
