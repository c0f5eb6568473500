"""``granlp ensemble``: run an ensemble, stream the observables, checkpoint, resume.

Example (the paper's Fig. 4/7 set-up at a small size)::

    granlp ensemble --mu 0.2 --width 15 --depth 200 --count 1000 --seed 1 \\
        --workers 2 --out runs/mu0.2.npz

Interrupt it (Ctrl-C, SIGTERM, or a kill) and run the same command with
``--resume``: it continues from the last checkpoint to the same final result.
``granlp ensemble --summary FILE`` prints the summary of a saved result.

The sampler's own options (``--sampler NAME`` then, e.g., ``--schedule``) are added
in a second phase, as for ``granlp sample``.
"""

import argparse
import json
import os
import signal
import sys

from ..errors import GranlpError

__all__ = ["register", "add_arguments", "run_from_args", "main", "DEFAULT_OBSERVABLES"]

#: Observables computed when ``--observables`` is not given, by set-up.
DEFAULT_OBSERVABLES = {
    "slab": ("f", "sigma", "pi", "beta", "stress", "contacts"),
    "overload": ("response",),
    "heap": ("heap", "stress"),
}


def add_arguments(parser, sampler=None):
    """Add the ensemble options (and the options of ``sampler``, if given)."""
    from . import add_problem_arguments

    parser.add_argument("--sampler", default="sequential", help="sequential, lp-vertex, exact, uniform, qmodel")
    add_problem_arguments(parser)
    e = parser.add_argument_group("ensemble")
    e.add_argument("--count", type=int, default=None, help="number of networks (required unless --summary)")
    e.add_argument("--seed", type=int, default=None, help="root seed (default: fresh entropy, recorded)")
    e.add_argument("--workers", type=int, default=None, help="local worker processes (default: all cores; does not change the result)")
    e.add_argument("--scheduler", default=None, help="address of a dask.distributed scheduler to run on instead")
    e.add_argument("--chunk-size", type=int, default=None, help="networks per chunk (default: from --count only)")
    e.add_argument("--observables", default=None,
                   help="comma-separated: f, sigma, pi, beta, response, heap, stress, contacts (default: by geometry)")
    e.add_argument("--groups", type=int, default=20, help="jackknife groups (default 20)")
    e.add_argument("--depth-range", nargs="+", default=["bottom-half"], metavar="Z",
                   help="layers for f, pi, beta: 'bottom-half' (default), 'all', one layer, or Z_MIN Z_MAX")
    e.add_argument("--beta-cut", type=float, default=0.1, help="|Q1-Q2|/(Q1+Q2) cut for beta (default 0.1)")
    e.add_argument("--tail-window", nargs=2, default=["1.5", "auto"], metavar=("F_LO", "F_HI"),
                   help="f window of the tail fit (default 1.5 auto: up to the last bin with 25 counts)")
    e.add_argument("--out", default=None, help="result file (a .npz archive, docs/file-format.md; also the checkpoint while running)")
    e.add_argument("--checkpoint-every", type=float, default=30.0, help="seconds between checkpoints (default 30; 0: every chunk)")
    e.add_argument("--resume", action="store_true", help="continue the run saved in --out")
    e.add_argument("--summary", default=None, metavar="FILE", help="print the summary of a saved result and exit")
    e.add_argument("--json", default=None, metavar="FILE", help="also write the summary as JSON")
    e.add_argument("--progress", dest="progress", action="store_true", default=None, help="progress bar (default: on a terminal)")
    e.add_argument("--no-progress", dest="progress", action="store_false")
    if sampler is not None:
        from ..samplers import get_sampler

        get_sampler(sampler).add_arguments(parser)
    parser.set_defaults(func=run_from_args)
    return parser


def register(subparsers, sampler=None):
    """Add the ``ensemble`` sub-command to ``granlp``'s sub-parsers.

    The sampler's own options need its name before parsing: :func:`granlp.cli.main`
    finds it on the command line and passes it as ``sampler``.
    """
    p = subparsers.add_parser("ensemble", help="run an ensemble and accumulate the paper's observables (checkpoint, --resume)",
                              description=__doc__.split("\n\n")[0])
    try:
        add_arguments(p, sampler)
    except ValueError:
        add_arguments(p, None)  # unknown sampler: reported when the command runs
    return p


def _depth_spec(tokens):
    if len(tokens) == 1:
        t = tokens[0]
        return t if t in ("bottom-half", "all") else int(t)
    if len(tokens) == 2:
        return (int(tokens[0]), int(tokens[1]))
    raise GranlpError("--depth-range takes 'bottom-half', 'all', one layer or two layers")


def _observables(args, problem):
    from ..observables import OBSERVABLES

    g = problem.geometry
    if args.observables:
        names = [s.strip() for s in args.observables.split(",") if s.strip()]
    else:
        key = "heap" if g.kind == "heap" else ("overload" if "overload" in g.params else "slab")
        names = list(DEFAULT_OBSERVABLES[key])
    depth = _depth_spec(args.depth_range)
    obs = {}
    for n in names:
        if n not in OBSERVABLES:
            raise GranlpError(f"unknown observable {n!r}; choose from {', '.join(OBSERVABLES)}")
        kw = {"groups": args.groups}
        if n in ("f", "pi", "beta"):
            kw["depth"] = depth
        if n == "beta":
            kw["cut"] = args.beta_cut
        if n == "heap" and g.kind != "heap":
            raise GranlpError("the heap observable needs --geometry heap")
        obs[n] = OBSERVABLES[n](**kw)
    return obs


def _tail_window(args):
    lo, hi = args.tail_window
    return (float(lo), None if hi in ("auto", "none", "None") else float(hi))


def print_summary(summary, file=None):
    """Print a summary dict as aligned ``key = value`` lines."""
    file = file or sys.stdout
    keys = [k for k in summary if not k.endswith("_err")]
    for k in keys:
        v = summary[k]
        e = summary.get(f"{k}_err")
        if isinstance(v, float) and e is not None:
            print(f"  {k:>22} = {v:.4g} +- {e:.2g}", file=file)
        elif isinstance(v, float):
            print(f"  {k:>22} = {v:.4g}", file=file)
        else:
            print(f"  {k:>22} = {v}", file=file)


def _write_json(path, summary):
    from .._atomic import atomic_write

    with atomic_write(path, "w") as fh:
        json.dump(summary, fh, indent=2, default=float)
        fh.write("\n")


def _fill_sampler_defaults(cls, args):
    """Give the sampler's own options their defaults when they were not parsed (the
    sub-command was built without knowing the sampler, e.g. ``granlp.cli.main(argv)``
    called from Python)."""
    p = argparse.ArgumentParser(add_help=False)
    cls.add_arguments(p)
    for k, v in vars(p.parse_args([])).items():
        if not hasattr(args, k):
            setattr(args, k, v)


def run_from_args(args):
    """Run the ``ensemble`` command; returns the exit code."""
    from . import problem_from_args
    from ..samplers import get_sampler
    from ..ensemble.runner import load_result, run_ensemble

    if args.summary:
        res = load_result(args.summary)
        s = res.summary(tail_window=_tail_window(args))
        print(f"{args.summary}: {res.count}/{res.requested} networks")
        print_summary(s)
        if args.json:
            _write_json(args.json, s)
        return 0
    if args.count is None or args.count < 1:
        raise GranlpError("--count N (>= 1) is required")
    if args.out is None:
        raise GranlpError("--out FILE is required (it holds the result and the checkpoint)")
    if args.resume and not os.path.exists(args.out):
        print(f"granlp: note: {args.out} does not exist yet; starting afresh", file=sys.stderr)
    if not args.resume and os.path.exists(args.out):
        raise GranlpError(f"{args.out} exists: pass --resume to continue that run, or choose another --out")
    problem = problem_from_args(args)
    cls = get_sampler(args.sampler)
    _fill_sampler_defaults(cls, args)
    sampler = cls.from_args(problem, args)
    obs = _observables(args, problem)
    progress = args.progress if args.progress is not None else sys.stderr.isatty()
    executor = None
    client = None
    if args.scheduler:
        try:
            from dask.distributed import Client
        except ImportError:
            raise GranlpError('--scheduler needs dask: pip install "dask[distributed]"') from None
        client = executor = Client(args.scheduler)

    def on_term(signum, frame):
        raise KeyboardInterrupt(f"signal {signum}")

    old = signal.signal(signal.SIGTERM, on_term)
    try:
        res = run_ensemble(sampler, obs, args.count, seed=args.seed, executor=executor, workers=args.workers,
                           chunk_size=args.chunk_size, checkpoint=args.out, checkpoint_every=args.checkpoint_every,
                           resume=args.resume, progress=progress)
    except KeyboardInterrupt:
        part = load_result(args.out) if os.path.exists(args.out) else None
        n = part.count if part is not None else 0
        print(f"granlp: interrupted: {n}/{args.count} networks saved in {args.out}; "
              "run the same command with --resume to continue", file=sys.stderr)
        return 130
    finally:
        signal.signal(signal.SIGTERM, old)
        if client is not None:
            client.close()
    s = res.summary(tail_window=_tail_window(args))
    print(f"wrote {args.out}: {res.count} {args.sampler} networks of {problem}")
    print_summary(s)
    if args.json:
        _write_json(args.json, s)
    return 0


def main(argv=None):
    """``granlp.cli.ensemble.main(ARGS)``: the same as ``granlp ensemble ARGS``."""
    from . import main as granlp_main

    return granlp_main(["ensemble"] + list(sys.argv[1:] if argv is None else argv))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
