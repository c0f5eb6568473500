"""The ``granlp`` command line.

Sub-commands: ``sample`` (write verified networks), ``check`` (verify a file),
``show`` (grey map of ``f``, paper Fig. 3), and those registered by other parts of
granlp (:data:`EXTRA_COMMANDS`, each a module with ``register(subparsers)``).
Every error granlp raises on purpose is printed as one line, exit code 2 (bad
input) or 1 (a check or feasibility question answered "no").
"""

import argparse
import importlib
import sys

from .._version import __version__
from ..errors import GranlpError

__all__ = ["main", "build_parser", "add_problem_arguments", "problem_from_args", "EXTRA_COMMANDS"]

#: Modules that add sub-commands: each defines ``register(subparsers)`` and sets
#: ``func`` (taking the parsed args, returning an exit code) on its parsers.
EXTRA_COMMANDS = ("granlp.cli.lp", "granlp.cli.ensemble")


def add_problem_arguments(parser, mu_default=None):
    """Options that define a :class:`~granlp.Problem` (geometry and contact law).

    ``--mu`` is required unless ``mu_default`` is given."""
    g = parser.add_argument_group("piling")
    g.add_argument("--geometry", choices=("slab", "heap"), default="slab", help="cyclic slab or 30 degree heap")
    g.add_argument("--width", type=int, default=15, help="slab width in beads (default 15)")
    g.add_argument("--depth", type=int, default=100, help="slab depth in layers (default 100)")
    g.add_argument("--base", type=int, default=101, help="heap base width in beads (default 101)")
    g.add_argument("--lid", type=float, default=0.0, help="lid charge C0 per top bead (default 0: free surface)")
    g.add_argument("--overload", nargs=2, metavar=("I", "DC0"), default=None,
                   help="add DC0 to the lid charge of top bead I (slab only)")
    g.add_argument("--weight", type=float, default=1.0, help="bead weight w (default 1; 0 for the overload study)")
    g.add_argument("--disorder", type=float, default=0.0, metavar="D",
                   help="geometric disorder: contact angles uniform in [60-D, 60+D] degrees (default 0)")
    g.add_argument("--disorder-seed", type=int, default=0,
                   help="seed of the contact angles, drawn once per piling (default 0)")
    c = parser.add_argument_group("contact law")
    c.add_argument("--mu", type=float, required=mu_default is None, default=mu_default,
                   help="friction coefficient, 0 <= mu < tan 60 = 1.732")
    c.add_argument("--bias", type=float, default=0.0, help="friction bias b of eq. (12), -2 < b < 2")


def problem_from_args(args):
    """Build the :class:`~granlp.Problem` described by :func:`add_problem_arguments`."""
    from ..geometry import heap, slab
    from ..problem import Problem

    if args.geometry == "slab":
        overload = None
        if args.overload is not None:
            try:
                overload = (int(args.overload[0]), float(args.overload[1]))
            except ValueError:
                raise GranlpError(f"--overload takes an integer bead index and a charge, got {' '.join(args.overload)}") from None
        geometry = slab(args.width, args.depth, lid=args.lid, overload=overload, weight=args.weight,
                        disorder=args.disorder, disorder_seed=args.disorder_seed)
    else:
        if args.overload is not None:
            raise GranlpError("--overload is only defined for the slab geometry")
        geometry = heap(args.base, weight=args.weight, lid=args.lid, disorder=args.disorder,
                        disorder_seed=args.disorder_seed)
    return Problem.create(geometry, args.mu, args.bias)


def _cmd_sample(args):
    from ..samplers import get_sampler

    cls = get_sampler(args.sampler)
    problem = problem_from_args(args)
    sampler = cls.from_args(problem, args)
    if args.count < 1:
        raise GranlpError(f"--count must be >= 1, got {args.count}")
    progress = args.progress if args.progress is not None else args.count >= 20
    nets = sampler.run(args.count, seed=args.seed, progress=progress)
    path = nets.save(args.out)
    print(f"wrote {len(nets)} verified {args.sampler} network(s) of {problem} to {path}")
    diag = nets.info.get("diagnostics")
    if isinstance(diag, dict):
        shown = {k: diag[k] for k in ("max_rhat", "min_ess_bulk", "min_ess_per_second") if k in diag}
        if shown:
            print("chain diagnostics: " + ", ".join(f"{k} = {v:.4g}" if isinstance(v, float) else f"{k} = {v}" for k, v in shown.items()))
    return 0


def _cmd_check(args):
    from ..check import check
    from ..errors import NetworkFileError

    try:
        report = check(args.file, rtol=args.rtol)
    except NetworkFileError as e:
        print(f"FAIL: {e}")
        return 1
    print(f"{args.file}: {report}")
    return 0 if report.ok else 1


def _cmd_show(args):
    from ..network import load
    from ..plotting import f_map_figure

    nets = load(args.file)
    if not 0 <= args.index < len(nets):
        raise GranlpError(f"--index must be in 0..{len(nets) - 1}, got {args.index}")
    rows = None
    if args.rows is not None:
        try:
            a, b = (t.strip() for t in args.rows.split(":"))
            rows = (int(a) if a else None, int(b) if b else None)
        except ValueError:
            raise GranlpError(f"--rows takes Z0:Z1 (layers Z0 <= z < Z1, either may be empty), got {args.rows!r}") from None
    if args.vmax is not None and not args.vmax > 0:
        raise GranlpError(f"--vmax must be > 0, got {args.vmax}")
    if args.panels is not None and args.panels < 1:
        raise GranlpError(f"--panels must be >= 1, got {args.panels}")
    import matplotlib

    matplotlib.use("Agg")
    if args.cmap not in matplotlib.colormaps:
        raise GranlpError(f"unknown colour map {args.cmap!r}; for example Greys, viridis, magma, cividis")
    from .._atomic import atomic_savefig

    fig = f_map_figure(nets, index=args.index, rows=rows, panels=args.panels, vmax=args.vmax, cmap=args.cmap)
    atomic_savefig(fig, args.out, dpi=args.dpi, bbox_inches="tight")
    print(f"wrote {args.out}")
    return 0


def _cmd_compare(args):
    from ..compare import DEFAULT_COUNTS, QUICK, compare, write_report

    counts = dict(QUICK["counts"] if args.quick else DEFAULT_COUNTS)
    if args.quick:
        for k in ("width", "depth"):
            if getattr(args, k) is None:
                setattr(args, k, QUICK[k])
    else:
        args.width = 15 if args.width is None else args.width
        args.depth = 100 if args.depth is None else args.depth
    if args.samplers:
        unknown = [s for s in args.samplers if s not in DEFAULT_COUNTS]
        if unknown:
            raise GranlpError(f"unknown sampler(s) {', '.join(unknown)}; choose from {', '.join(DEFAULT_COUNTS)}")
        counts = {s: counts[s] for s in args.samplers}
    if args.scale != 1.0:
        counts = {k: max(2, int(round(v * args.scale))) for k, v in counts.items()}
    problem = problem_from_args(args)
    result = compare(problem, counts=counts, seed=args.seed, progress=args.progress, quick=args.quick)
    path = write_report(result, args.out)
    print(result.table())
    for n in result.notes:
        print(n)
    print(f"report: {path} (and report.html, pf.png, beta.png)")
    return 0


def build_parser(sampler=None):
    """The argument parser; ``sampler`` adds that sampler's own options to ``sample``."""
    p = argparse.ArgumentParser(prog="granlp", description="Static force networks of a granular piling (Eloy & Clement 1997).")
    p.add_argument("--version", action="version", version=f"granlp {__version__}")
    sub = p.add_subparsers(dest="command", required=True)

    s = sub.add_parser("sample", help="write verified force networks to a .npz file")
    s.add_argument("--sampler", default="sequential", help="sequential, lp-vertex, exact, uniform, qmodel")
    add_problem_arguments(s)
    s.add_argument("--count", type=int, default=1, help="number of networks")
    s.add_argument("--seed", type=int, default=None, help="seed of the SeedSequence (default: fresh entropy, recorded in the file)")
    s.add_argument("--out", required=True, help="output .npz file")
    s.add_argument("--progress", dest="progress", action="store_true", default=None, help="progress bar (default: when count >= 20)")
    s.add_argument("--no-progress", dest="progress", action="store_false")
    if sampler is not None:
        from ..samplers import get_sampler

        get_sampler(sampler).add_arguments(s)
    s.set_defaults(func=_cmd_sample)

    c = sub.add_parser("check", help="verify every network of a file; exit 1 on any violation")
    c.add_argument("file")
    c.add_argument("--rtol", type=float, default=1e-9, help="relative tolerance (default 1e-9)")
    c.set_defaults(func=_cmd_check)

    v = sub.add_parser("show", help="grey map of f = C/<C(z)> for one network (paper Fig. 3)")
    v.add_argument("file")
    v.add_argument("--out", required=True, help="image file (.png, .pdf)")
    v.add_argument("--index", type=int, default=0, help="which network of the file (default 0)")
    v.add_argument("--dpi", type=int, default=150)
    v.add_argument("--rows", metavar="Z0:Z1", default=None,
                   help="draw layers Z0 <= z < Z1 only (default all; '900:' = from layer 900 down)")
    v.add_argument("--panels", type=int, default=None,
                   help="cut the layers into this many side-by-side panels (default: from the aspect ratio)")
    v.add_argument("--vmax", type=float, default=None,
                   help="f at the dark end of the colour scale (default: 99.5th percentile)")
    v.add_argument("--cmap", default="Greys", help="matplotlib colour map (default Greys: white f = 0, black vmax)")
    v.set_defaults(func=_cmd_show)

    m = sub.add_parser("compare", help="contrast the samplers on one piling: table, figures, Markdown/HTML report")
    m.add_argument("--quick", action="store_true", help="15 x 100 slab at mu = 0.4, small ensembles (a few minutes)")
    add_problem_arguments(m, mu_default=0.4)
    m.set_defaults(width=None, depth=None)
    m.add_argument("--samplers", nargs="+", default=None, help="subset of sequential exact lp-vertex uniform qmodel")
    m.add_argument("--scale", type=float, default=1.0, help="multiply every ensemble size (default 1)")
    m.add_argument("--seed", type=int, default=0)
    m.add_argument("--out", default="compare-report", help="output folder (default compare-report/)")
    m.add_argument("--progress", action=argparse.BooleanOptionalAction, default=True,
                   help="a progress bar per sampler that runs longer than 2 s (default; --no-progress: none)")
    m.set_defaults(func=_cmd_compare)

    for mod in EXTRA_COMMANDS:
        try:
            m = importlib.import_module(mod)
        except ModuleNotFoundError as e:
            if e.name is not None and mod.startswith(e.name):
                continue
            raise
        m.register(sub, **({"sampler": sampler} if mod == "granlp.cli.ensemble" and sampler else {}))
    return p


def _sampler_name(argv):
    for k, a in enumerate(argv):
        if a == "--sampler" and k + 1 < len(argv):
            return argv[k + 1]
        if a.startswith("--sampler="):
            return a.split("=", 1)[1]
    return "sequential" if argv and argv[0] in ("sample", "ensemble") else None


def main(argv=None):
    """Entry point of the ``granlp`` command."""
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        sampler = _sampler_name(argv) if argv and argv[0] in ("sample", "ensemble") else None
        parser = build_parser(sampler)
        args = parser.parse_args(argv)
        return args.func(args)
    except (GranlpError, ValueError) as e:
        print(f"granlp: error: {e}", file=sys.stderr)
        return 2
    except OSError as e:
        print(f"granlp: error: {e.strerror or e}: {getattr(e, 'filename', '') or ''}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("granlp: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
