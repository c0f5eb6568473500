"""``granlp ensemble``: run an ensemble, stream the observables, checkpoint, resume.

Example (the paper's Fig. 4/7 set-up at a small size)::

    granlp ensemble --mu 0.2 --width 15 --depth 200 --count 1000 --seed 1 \\
        --workers 2 --out runs/mu0.2.npz

Interrupt it (Ctrl-C, SIGTERM, or a kill) and run the same command with
``--resume``: it continues from the last checkpoint to the same final result.
``granlp ensemble --summary FILE`` prints the summary of a saved result.
"""

import json
import math
import os
import signal
import sys
import warnings

from .._atomic import check_target
from ..diagnostics import ConvergenceWarning
from ..errors import BuilderStalledError, GranlpError, InvalidParameterError
from ..options import Option
from .. import validation as V
from ._common import add_options, add_problem_arguments, option_values, problem_from_args
from ._samplers import add_sampler_arguments, sampler_from_args, stalled_message

__all__ = ["register", "run_from_args", "main", "print_summary", "DEFAULT_OBSERVABLES", "ENSEMBLE"]

#: Observables computed when ``--observables`` is not given, by set-up.
DEFAULT_OBSERVABLES = {
    "slab": ("f", "sigma", "pi", "beta", "stress", "contacts"),
    "overload": ("response",),
    "heap": ("heap", "stress"),
}

#: Options of ``granlp ensemble`` besides the piling, the sampler's and the observables'.
ENSEMBLE = (
    Option("count", int, None, "number of networks", unit="networks", low=1, none="required unless --summary"),
    Option("seed", int, None, "root seed", low=0, none="fresh entropy, recorded"),
    Option("workers", int, None, "local worker processes (the result does not depend on them)", unit="processes",
           low=1, none="all cores"),
    Option("chunk_size", int, None, "networks per chunk", unit="networks", low=1, none="from --count only"),
    Option("checkpoint_every", float, 30.0, "seconds between checkpoints (0: after every chunk)", unit="s",
           low=0.0, high=1e9),
)
#: Options of the observables.
OBSERVABLE_OPTIONS = (
    Option("groups", int, 20, "jackknife groups", unit="groups", low=2),
    Option("beta_cut", float, 0.1, "cut |Q1-Q2|/(Q1+Q2) above which a bead enters beta", low=0.0, high=1.0,
           high_open=True),
)


def register(sub):
    """Add ``ensemble`` to the sub-parsers ``sub``."""
    p = sub.add_parser("ensemble", help="run an ensemble and accumulate the paper's observables (checkpoint, --resume)",
                       description=" ".join(__doc__.split("\n\n")[0].split()).replace("``", ""))
    add_sampler_arguments(p)
    add_problem_arguments(p, sampler=True)
    e = p.add_argument_group("ensemble")
    add_options(e, ENSEMBLE)
    e.add_argument("--scheduler", default=None, help="address of a dask.distributed scheduler to run on instead")
    e.add_argument("--out", default=None,
                   help="result file (a .npz archive, docs/file-format.md; also the checkpoint while running)")
    e.add_argument("--resume", action="store_true",
                   help="continue the run saved in --out, also to a larger --count (draws: the saved count "
                        "a multiple of the chunk size; chains: both counts multiples of --chains)")
    e.add_argument("--summary", default=None, metavar="FILE", help="print the summary of a saved result and exit")
    e.add_argument("--json", default=None, metavar="FILE", help="also write the summary as JSON")
    e.add_argument("--progress", dest="progress", action="store_true", default=None,
                   help="progress bar (default: on a terminal)")
    e.add_argument("--no-progress", dest="progress", action="store_false", help="no progress bar")
    o = p.add_argument_group("observables")
    o.add_argument("--observables", default=None,
                   help="comma-separated: f, sigma, pi, beta, response, heap, stress, contacts (default: f, sigma, "
                        "pi, beta, stress, contacts on a slab; response with --overload; heap, stress on a heap)")
    add_options(o, OBSERVABLE_OPTIONS)
    o.add_argument("--depth-range", nargs="+", default=None, metavar="Z",
                   help="layers for f, pi, beta: bottom-half (default), all, one layer Z, or Z_MIN Z_MAX "
                        "(0 is the top layer)")
    o.add_argument("--tail-window", nargs=2, default=None, metavar=("F_LO", "F_HI"),
                   help="f window of the tail fit, F_LO >= 0 and F_HI > F_LO or auto (default 1.5 auto: up to the "
                        "last bin with 25 counts)")
    p.set_defaults(func=run_from_args)
    return p


def _layer(token, depth):
    try:
        z = int(token)
    except ValueError:
        raise InvalidParameterError("--depth-range takes bottom-half, all, one layer Z or Z_MIN Z_MAX (integers), "
                                    f"got {token!r}") from None
    return V.check_index("--depth-range", z, depth, "layer")


def _depth_spec(tokens, depth):
    if tokens is None:
        return "bottom-half"
    if len(tokens) == 1:
        t = tokens[0]
        return t if t in ("bottom-half", "all") else _layer(t, depth)
    if len(tokens) == 2:
        lo, hi = _layer(tokens[0], depth), _layer(tokens[1], depth)
        if hi < lo:
            raise InvalidParameterError(f"--depth-range Z_MIN Z_MAX needs Z_MIN <= Z_MAX, got {lo} {hi}")
        return (lo, hi)
    raise InvalidParameterError("--depth-range takes bottom-half, all, one layer Z or Z_MIN Z_MAX")


def _observables(args, problem):
    from ..observables import OBSERVABLES

    g = problem.geometry
    overloaded = "overload" in g.params
    if args.observables is not None:
        names = [s.strip() for s in args.observables.split(",") if s.strip()]
        if not names:
            raise InvalidParameterError(f"--observables names no observable (got {args.observables!r}); "
                                        f"choose from {', '.join(OBSERVABLES)}")
    else:
        key = "heap" if g.kind == "heap" else ("overload" if overloaded else "slab")
        names = list(DEFAULT_OBSERVABLES[key])
    v = option_values(args, OBSERVABLE_OPTIONS)
    depth = _depth_spec(args.depth_range, problem.shape[0])
    obs = {}
    for n in names:
        if n not in OBSERVABLES:
            raise InvalidParameterError(f"--observables: unknown observable {n!r}; choose from {', '.join(OBSERVABLES)}")
        kw = {"groups": v["groups"]}
        if n in ("f", "pi", "beta"):
            kw["depth"] = depth
        if n == "beta":
            kw["cut"] = v["beta_cut"]
        if n == "heap" and g.kind != "heap":
            raise InvalidParameterError("--observables heap needs --geometry heap")
        if n == "response" and not overloaded:
            raise InvalidParameterError("--observables response measures the response to a localized overload: "
                                        "give --overload I DC0 (the paper's set-up also has --weight 0)")
        obs[n] = OBSERVABLES[n](**kw)
    return obs


def _tail_window(args):
    if args.tail_window is None:
        return (1.5, None)
    lo, hi = args.tail_window
    try:
        lo = float(lo)
    except ValueError:
        raise InvalidParameterError(f"--tail-window F_LO F_HI: F_LO must be a number, got {lo!r}") from None
    lo = V.check_real("--tail-window F_LO", lo, 0.0)
    if hi in ("auto", "none", "None"):
        return (lo, None)
    try:
        hi = float(hi)
    except ValueError:
        raise InvalidParameterError(f"--tail-window F_LO F_HI: F_HI must be a number or auto, got {hi!r}") from None
    if not math.isfinite(hi) or hi <= lo:
        raise InvalidParameterError(f"--tail-window F_LO F_HI needs a finite F_HI > F_LO, got {lo:g} {hi:g}")
    return (lo, hi)


def print_summary(summary, file=None):
    """Print a summary dict as aligned ``key = value`` lines.

    Parameters
    ----------
    summary : dict
        ``{name: value}``, errors as ``{name}_err``.
    file : file-like, optional
        Default ``sys.stdout``.
    """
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


def run_from_args(args):
    """Run the ``ensemble`` command; returns the exit code."""
    from ..ensemble.runner import load_result, run_ensemble

    tail = _tail_window(args)
    if args.summary:
        res = load_result(args.summary)
        s = res.summary(tail_window=tail)
        print(f"{args.summary}: {res.count}/{res.requested} networks")
        print_summary(s)
        if args.json:
            _write_json(args.json, s)
        return 0
    v = option_values(args, ENSEMBLE)
    if v["count"] is None:
        raise InvalidParameterError("--count N (>= 1) is required")
    if args.out is None:
        raise InvalidParameterError("--out FILE is required (it holds the result and the checkpoint)")
    check_target(args.out)  # before the work: a wrong --out costs one line, not the first checkpoint
    if args.resume and not os.path.exists(args.out):
        print(f"granlp: note: {args.out} does not exist yet; starting afresh", file=sys.stderr)
    if not args.resume and os.path.exists(args.out):
        raise GranlpError(f"{args.out} exists: pass --resume to continue that run, or choose another --out")
    sampler, problem = sampler_from_args(args, problem_from_args)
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
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConvergenceWarning)  # printed below as one line (res.verdict())
            res = run_ensemble(sampler, obs, v["count"], seed=v["seed"], executor=executor, workers=v["workers"],
                               chunk_size=v["chunk_size"], checkpoint=args.out,
                               checkpoint_every=v["checkpoint_every"], resume=args.resume, progress=progress)
    except BuilderStalledError as e:
        raise GranlpError(stalled_message(e, args, "ensemble")) from None
    except KeyboardInterrupt:
        part = load_result(args.out) if os.path.exists(args.out) else None
        n = part.count if part is not None else 0
        pilot = f" (and {part.pilot_sweeps} sweeps per chain of the pilot)" if getattr(part, "pilot_sweeps", None) else ""
        print(f"granlp: interrupted: {n}/{v['count']} networks{pilot} saved in {args.out}; "
              "run the same command with --resume to continue", file=sys.stderr)
        return 130
    finally:
        signal.signal(signal.SIGTERM, old)
        if client is not None:
            client.close()
    s = res.summary(tail_window=tail)
    print(f"wrote {args.out}: {res.count} {sampler.name} networks of {problem}")
    if res.verdict() is not None:
        print(res.verdict())
    print_summary(s)
    if args.json:
        _write_json(args.json, s)
    return 0


def main(argv=None):
    """``granlp.cli.ensemble.main(ARGS)``: the same as ``granlp ensemble ARGS``.

    Parameters
    ----------
    argv : list of str, optional
        Default ``sys.argv[1:]``.

    Returns
    -------
    int
        The exit code.
    """
    from . import main as granlp_main

    return granlp_main(["ensemble"] + list(sys.argv[1:] if argv is None else argv))
