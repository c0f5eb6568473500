"""Sub-commands ``granlp feasible`` and ``granlp envelope`` ."""

import numpy as np

from ..errors import GranlpError

__all__ = ["register", "cmd_feasible", "cmd_envelope"]


def _add_lp_arguments(p, backend="highs"):
    g = p.add_argument_group("LP")
    g.add_argument("--backend", choices=("highs", "clarabel", "cvxpy"), default=backend,
                   help=f"LP backend (default {backend})")
    g.add_argument("--method", choices=("ipm", "simplex", "primal"), default=None,
                   help="HiGHS method: ipm (+ crossover, default), simplex (dual), primal (warm after objective changes)")
    g.add_argument("--time-limit", type=float, default=None, help="seconds per LP solve")


def register(subparsers):
    """Add ``feasible`` and ``envelope`` to the ``granlp`` parser."""
    from . import add_problem_arguments

    f = subparsers.add_parser(
        "feasible",
        help="is there an exact network (with fixed layers / required charges)? exit 0 yes, 1 no (with a verified certificate)")
    add_problem_arguments(f)
    _add_lp_arguments(f)
    f.add_argument("--fix-from", metavar="FILE", default=None, help="network file whose top layers are fixed")
    f.add_argument("--index", type=int, default=0, help="network of --fix-from (default 0)")
    f.add_argument("--fix-layers", type=int, default=0, metavar="K", help="fix the top K layers to those of --fix-from")
    f.add_argument("--require-charge", nargs=3, action="append", metavar=("Z", "I", "CMIN"), default=[],
                   help="require C(z, i) >= CMIN (repeatable)")
    f.add_argument("--max-charge", nargs=3, action="append", metavar=("Z", "I", "CMAX"), default=[],
                   help="require C(z, i) <= CMAX (repeatable)")
    f.add_argument("--out", default=None, help="write the network found (feasible) to this .npz file")
    f.add_argument("--certificate-out", default=None, help="write the certificate (infeasible) to this .npz file")
    f.set_defaults(func=cmd_feasible)

    e = subparsers.add_parser("envelope", help="exact min and max of each bead's charge along a row (two LPs per bead)")
    add_problem_arguments(e)
    _add_lp_arguments(e, backend="clarabel")
    e.add_argument("--row", type=int, default=None, help="layer z (default: the bottom row)")
    e.add_argument("--out", required=True, help="output .npz file (z, columns, x, cmin, cmax, ...)")
    e.add_argument("--plot", default=None, help="also draw the envelope to this image file")
    e.add_argument("--ensemble", default=None, help="network file of the same problem drawn inside the envelope")
    e.add_argument("--progress", action="store_true")
    e.set_defaults(func=cmd_envelope)


def _triples(items, flag):
    out = []
    for z, i, c in items:
        try:
            out.append((int(z), int(i), float(c)))
        except ValueError:
            raise GranlpError(f"{flag} takes Z I VALUE (integers, then a number), got {z} {i} {c}") from None
    return out


def cmd_feasible(args):
    from . import problem_from_args
    from ..network import load
    from ..lp.formulation import LinearProgram

    problem = problem_from_args(args)
    lp = LinearProgram(problem, backend=args.backend, method=args.method, time_limit=args.time_limit)
    if args.fix_layers:
        if args.fix_from is None:
            raise GranlpError("--fix-layers needs --fix-from FILE")
        nets = load(args.fix_from)
        if nets.problem.shape[1] != problem.shape[1] or nets.problem.shape[0] < args.fix_layers:
            raise GranlpError(f"{args.fix_from}: networks of shape {nets.problem.shape} cannot fix {args.fix_layers} "
                              f"layers of a piling of shape {problem.shape}")
        if not 0 <= args.index < len(nets):
            raise GranlpError(f"--index must be in 0..{len(nets) - 1}")
        k = args.fix_layers
        g_file, g = nets.geometry, problem.geometry
        if not (np.array_equal(g_file.mask[:k], g.mask[:k]) and np.array_equal(g_file.lid, g.lid)
                and np.allclose(g_file.theta1[:k], g.theta1[:k], rtol=0, atol=1e-12)
                and np.allclose(g_file.theta2[:k], g.theta2[:k], rtol=0, atol=1e-12)):
            raise GranlpError(f"{args.fix_from}: its top {k} layers have another mask, lid or contact angles "
                              "than this piling (give the same --geometry, --lid and --disorder/--disorder-seed)")
        vals = []
        for name in ("q1", "q2", "s1", "s2"):
            a = np.zeros(problem.shape)
            a[:k] = getattr(nets, name)[args.index, :k]
            vals.append(a)
        lp.fix_layers(k, tuple(vals))
    for z, i, c in _triples(args.require_charge, "--require-charge"):
        lp.require_charge(z, i, at_least=c)
    for z, i, c in _triples(args.max_charge, "--max-charge"):
        lp.require_charge(z, i, at_most=c)
    res = lp.feasible()
    if res.status == "optimal":
        print(f"feasible: an exact network exists ({problem}; backend {args.backend}, raw status {res.raw_status!r}, "
              f"checked by the shared checker)")
        if args.out:
            path = res.network.save(args.out)
            print(f"wrote the network to {path}")
        return 0
    if res.status == "infeasible":
        cert = res.certificate
        layers = cert.support_layers(lp.formulation)
        span = f"layers {layers.min()}..{layers.max()}" if layers.size else "no layer"
        print(f"infeasible: no exact network ({problem}; backend {args.backend}, raw status {res.raw_status!r})")
        print(f"  {cert.check}; certificate supported on {span}")
        if args.certificate_out:
            from .._atomic import atomic_write

            out = args.certificate_out if args.certificate_out.endswith(".npz") else args.certificate_out + ".npz"
            with atomic_write(out) as fh:
                np.savez(fh, y_eq=cert.y_eq, y_extra=cert.y_extra, lower=cert.check.lower,
                         upper=cert.check.upper, support_layers=layers)
            print(f"  wrote the certificate to {out}")
        return 1
    raise GranlpError(f"LP returned {res.status} ({res.raw_status})")


def cmd_envelope(args):
    from . import problem_from_args
    from ..network import load
    from ..lp.envelope import envelope, plot_envelope

    problem = problem_from_args(args)
    env = envelope(problem, row=args.row, backend=args.backend, method=args.method, time_limit=args.time_limit,
                   progress=args.progress)
    path = env.save(args.out)
    print(f"wrote the exact charge envelope of row z={env.z} ({env.columns.size} beads, {env.times.sum():.1f} s) to {path}")
    print(f"  C/<C>: min over the row {env.cmin.min() / env.mean_charge:.4f}, max {env.cmax.max() / env.mean_charge:.4f}")
    ens = None
    if args.ensemble:
        ens = load(args.ensemble)
        if ens.problem.shape != problem.shape:
            raise GranlpError(f"{args.ensemble}: shape {ens.problem.shape} differs from the piling {problem.shape}")
        inside = env.contains(ens.charge[:, env.z, env.columns])
        print(f"  ensemble {args.ensemble} ({len(ens)} networks): {'inside' if inside else 'NOT inside'} the envelope")
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        ax = plot_envelope(env, ens, label=str(problem))
        from .._atomic import atomic_savefig

        atomic_savefig(ax.figure, args.plot, dpi=150, bbox_inches="tight")
        print(f"  wrote {args.plot}")
    return 0
