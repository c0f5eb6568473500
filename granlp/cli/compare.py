"""``granlp compare``: contrast the samplers on one piling (table, figures, report)."""

import argparse

from ..errors import InvalidParameterError
from ..options import Option
from ._common import add_options, add_problem_arguments, option_values, problem_from_args

__all__ = ["register", "cmd_compare", "COMPARE"]

#: Options of ``granlp compare`` besides the piling.
COMPARE = (
    Option("scale", float, 1.0, "multiply every sampler's ensemble size", low=0.0, high=1000.0, low_open=True),
    Option("seed", int, 0, "root seed of every sampler's networks (recorded in the report)", low=0),
    Option("workers", int, None, "processes per sampler (the networks and results do not depend on it)",
           unit="processes", low=1, none="all cores"),
)


def register(sub):
    """Add ``compare`` to the sub-parsers ``sub``."""
    m = sub.add_parser("compare", help="contrast the samplers on one piling: table, figures, Markdown/HTML report",
                       description="Draw an ensemble with each sampler on one piling, accumulate the same "
                                   "observables and write a table, figures and a Markdown/HTML report.")
    m.add_argument("--size", choices=("quick", "default", "paper"), default=None,
                   help="preset piling and ensemble sizes: quick (15 x 100 at mu = 0.4, small ensembles), "
                        "default (the piling given, 15 x 100 unless said), paper (15 x 1000 at mu = 0.4)")
    m.add_argument("--quick", dest="size", action="store_const", const="quick", help="the same as --size quick")
    add_problem_arguments(m, mu_default=0.4)
    g = m.add_argument_group("comparison")
    g.add_argument("--samplers", nargs="+", default=None, metavar="NAME",
                   help="subset of sequential exact lp-vertex uniform qmodel (default: all)")
    add_options(g, COMPARE)
    g.add_argument("--out", default="compare-report", help="output folder (default compare-report/)")
    g.add_argument("--resume", action="store_true",
                   help="keep one checkpoint per sampler in OUT/checkpoints/ and continue from them: an "
                        "interrupted comparison goes on where it stopped, a finished sampler is not drawn again")
    g.add_argument("--progress", action=argparse.BooleanOptionalAction, default=True,
                   help="a progress bar per sampler that runs longer than 2 s (default; --no-progress: none)")
    m.set_defaults(func=cmd_compare)


def cmd_compare(args):
    """Run ``granlp compare``; returns the exit code."""
    import os

    from ..compare import DEFAULT_COUNTS, SIZES, compare, write_report

    v = option_values(args, COMPARE)
    size = args.size or "default"
    preset = SIZES[size]
    counts = dict(preset["counts"])
    defaults = {k: preset[k] for k in ("width", "depth") if k in preset}
    if args.samplers:
        unknown = [s for s in args.samplers if s not in DEFAULT_COUNTS]
        if unknown:
            raise InvalidParameterError(f"--samplers: unknown sampler(s) {', '.join(unknown)}; "
                                        f"choose from {', '.join(DEFAULT_COUNTS)}")
        counts = {s: counts[s] for s in args.samplers}
    if v["scale"] != 1.0:
        counts = {k: max(2, int(round(n * v["scale"]))) for k, n in counts.items()}
    problem = problem_from_args(args, defaults=defaults)
    ckpt = os.path.join(args.out, "checkpoints") if args.resume else None
    result = compare(problem, counts=counts, seed=v["seed"], progress=args.progress,
                     workers=v["workers"], checkpoint_dir=ckpt)
    path = write_report(result, args.out)
    print(result.table())
    for n in result.notes:
        print(n)
    print(f"report: {path} (and report.html, pf.png, beta.png)")
    return 0
