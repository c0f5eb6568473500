"""``granlp feasible`` and ``granlp envelope``: questions answered by the whole-network LP."""

import dataclasses
import math

import numpy as np

from ..errors import GranlpError, InvalidParameterError
from ..options import Option
from .. import validation as V
from ._common import add_options, add_problem_arguments, option_values, problem_from_args

__all__ = ["register", "cmd_feasible", "cmd_envelope", "LP", "FEASIBLE", "ENVELOPE"]

#: Options of the LP solve (``feasible``: default backend highs; ``envelope``: clarabel).
LP = (
    Option("backend", str, "highs", "LP backend", choices=("highs", "clarabel", "cvxpy")),
    Option("method", str, None, "HiGHS method: ipm (+ crossover), simplex (dual), primal (warm after objective "
           "changes)", choices=("ipm", "simplex", "primal"), none="ipm"),
    Option("time_limit", float, None, "time limit per LP solve", unit="s", low=0.0, low_open=True, none="no limit"),
)
#: Options of ``granlp feasible`` besides the piling and the LP.
FEASIBLE = (
    Option("index", int, 0, "network of --fix-from (0 is the first)", low=0),
    Option("fix_layers", int, 0, "fix the top K layers to those of --fix-from", unit="layers", low=0,
           placeholder="K"),
)
#: Options of ``granlp envelope`` besides the piling and the LP.
ENVELOPE = (
    Option("row", int, None, "layer z of the envelope (0 is the top)", low=0, none="the bottom row",
           placeholder="Z"),
)


def _lp_options(backend):
    return tuple(dataclasses.replace(o, default=backend) if o.name == "backend" else o for o in LP)


def register(sub):
    """Add ``feasible`` and ``envelope`` to the sub-parsers ``sub``."""
    f = sub.add_parser(
        "feasible",
        help="is there an exact network (with fixed layers / required charges)? exit 0 yes, 1 no (with a verified "
             "certificate)",
        description="Decide by LP whether an exact network exists (optionally with fixed top layers and required "
                    "charges): exit 0 with a network, 1 with a verified certificate that none exists.")
    add_problem_arguments(f)
    add_options(f.add_argument_group("LP"), _lp_options("highs"))
    g = f.add_argument_group("constraints")
    g.add_argument("--fix-from", metavar="FILE", default=None, help="network file whose top layers are fixed")
    add_options(g, FEASIBLE)
    g.add_argument("--require-charge", nargs=3, action="append", metavar=("Z", "I", "CMIN"), default=[],
                   help="require C(z, i) >= CMIN at the bead of layer Z, column I (repeatable; bead weights)")
    g.add_argument("--max-charge", nargs=3, action="append", metavar=("Z", "I", "CMAX"), default=[],
                   help="require C(z, i) <= CMAX (repeatable; bead weights)")
    g.add_argument("--out", default=None, help="write the network found (feasible) to this .npz file")
    g.add_argument("--certificate-out", default=None, help="write the certificate (infeasible) to this .npz file")
    f.set_defaults(func=cmd_feasible, lp_options=_lp_options("highs"))

    e = sub.add_parser("envelope", help="exact min and max of each bead's charge along a row (two LPs per bead)",
                       description="Exact minimum and maximum of each bead's charge C along one row, two LPs per "
                                   "bead; optionally drawn with an ensemble inside it.")
    add_problem_arguments(e)
    add_options(e.add_argument_group("LP"), _lp_options("clarabel"))
    g = e.add_argument_group("envelope")
    add_options(g, ENVELOPE)
    g.add_argument("--out", required=True, help="output .npz file (z, columns, x, cmin, cmax, ...)")
    g.add_argument("--plot", default=None, help="also draw the envelope to this image file")
    g.add_argument("--ensemble", default=None, help="network file of the same problem drawn inside the envelope")
    g.add_argument("--progress", action="store_true", help="a progress bar over the beads")
    e.set_defaults(func=cmd_envelope, lp_options=_lp_options("clarabel"))


def _charge_bounds(items, flag, problem):
    """``(z, i, value)`` triples of ``--require-charge`` / ``--max-charge``, checked."""
    depth, width = problem.shape
    mask = problem.geometry.mask
    out = []
    for z, i, c in items:
        try:
            z, i, c = int(z), int(i), float(c)
        except ValueError:
            raise InvalidParameterError(f"{flag} takes Z I VALUE (two integers, then a number), got {z} {i} {c}") from None
        z = V.check_index(f"{flag} Z", z, depth, "layer")
        i = V.check_index(f"{flag} I", i, width, "column")
        if not math.isfinite(c):
            raise InvalidParameterError(f"{flag} {z} {i} VALUE: VALUE must be a finite charge, got {c}")
        if not mask[z, i]:
            cols = np.flatnonzero(mask[z])
            raise InvalidParameterError(f"{flag} {z} {i}: no bead at layer {z}, column {i}; layer {z} holds columns "
                                        f"{cols.min()}..{cols.max()}")
        out.append((z, i, c))
    return out


def cmd_feasible(args):
    """Run ``granlp feasible``; returns the exit code (0 feasible, 1 infeasible)."""
    from ..lp.formulation import LinearProgram
    from ..network import load

    problem = problem_from_args(args)
    lpv = option_values(args, args.lp_options)
    v = option_values(args, FEASIBLE)
    require = _charge_bounds(args.require_charge, "--require-charge", problem)
    cap = _charge_bounds(args.max_charge, "--max-charge", problem)
    k = v["fix_layers"]
    if k > problem.shape[0]:
        raise InvalidParameterError(f"--fix-layers must be in 0..{problem.shape[0]} (the piling's layers), got {k}")
    if k and args.fix_from is None:
        raise InvalidParameterError("--fix-layers needs --fix-from FILE")
    lp = LinearProgram(problem, backend=lpv["backend"], method=lpv["method"], time_limit=lpv["time_limit"])
    if k:
        nets = load(args.fix_from)
        if nets.problem.shape[1] != problem.shape[1] or nets.problem.shape[0] < k:
            raise InvalidParameterError(f"{args.fix_from}: networks of shape {nets.problem.shape} cannot fix {k} "
                                        f"layers of a piling of shape {problem.shape}")
        index = V.check_index("--index", v["index"], len(nets), "network of --fix-from")
        g_file, g = nets.geometry, problem.geometry
        if not (np.array_equal(g_file.mask[:k], g.mask[:k]) and np.array_equal(g_file.lid, g.lid)
                and np.allclose(g_file.theta1[:k], g.theta1[:k], rtol=0, atol=1e-12)
                and np.allclose(g_file.theta2[:k], g.theta2[:k], rtol=0, atol=1e-12)):
            raise InvalidParameterError(f"{args.fix_from}: its top {k} layers have another mask, lid or contact "
                                        "angles than this piling (give the same --geometry, --lid and "
                                        "--disorder/--disorder-seed)")
        vals = []
        for name in ("q1", "q2", "s1", "s2"):
            a = np.zeros(problem.shape)
            a[:k] = getattr(nets, name)[index, :k]
            vals.append(a)
        lp.fix_layers(k, tuple(vals))
    for z, i, c in require:
        lp.require_charge(z, i, at_least=c)
    for z, i, c in cap:
        lp.require_charge(z, i, at_most=c)
    res = lp.feasible()
    backend = lpv["backend"]
    if res.status == "optimal":
        print(f"feasible: an exact network exists ({problem}; backend {backend}, raw status {res.raw_status!r}, "
              f"checked by the shared checker)")
        if args.out:
            path = res.network.save(args.out)
            print(f"wrote the network to {path}")
        return 0
    if res.status == "infeasible":
        cert = res.certificate
        layers = cert.support_layers(lp.formulation)
        span = f"layers {layers.min()}..{layers.max()}" if layers.size else "no layer"
        print(f"infeasible: no exact network ({problem}; backend {backend}, raw status {res.raw_status!r})")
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
    """Run ``granlp envelope``; returns the exit code."""
    from ..lp.envelope import envelope, plot_envelope
    from ..network import load

    problem = problem_from_args(args)
    lpv = option_values(args, args.lp_options)
    row = option_values(args, ENVELOPE)["row"]
    if row is not None:
        row = V.check_index("--row", row, problem.shape[0], "layer")
    env = envelope(problem, row=row, backend=lpv["backend"], method=lpv["method"], time_limit=lpv["time_limit"],
                   progress=args.progress)
    path = env.save(args.out)
    print(f"wrote the exact charge envelope of row z={env.z} ({env.columns.size} beads, {env.times.sum():.1f} s) "
          f"to {path}")
    print(f"  C/<C>: min over the row {env.cmin.min() / env.mean_charge:.4f}, max {env.cmax.max() / env.mean_charge:.4f}")
    ens = None
    if args.ensemble:
        ens = load(args.ensemble)
        if ens.problem.shape != problem.shape:
            raise InvalidParameterError(f"{args.ensemble}: shape {ens.problem.shape} differs from the piling "
                                        f"{problem.shape}")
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
