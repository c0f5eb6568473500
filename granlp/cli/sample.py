"""``granlp sample`` (write verified networks), ``granlp check`` (verify a file) and
``granlp show`` (grey map of ``f``, paper Fig. 3)."""

import warnings

from .._atomic import check_target
from ..diagnostics import ConvergenceWarning, convergence_verdict
from ..errors import BuilderStalledError, GranlpError, InvalidParameterError
from ..options import Option
from .. import validation as V
from ._common import Parser, add_options, add_problem_arguments, option_values, problem_from_args
from ._samplers import add_sampler_arguments, sampler_from_args, stalled_message

__all__ = ["register", "cmd_sample", "cmd_check", "cmd_show", "SAMPLE", "CHECK", "SHOW"]

#: Options of ``granlp sample`` besides the piling and the sampler's.
SAMPLE = (
    Option("count", int, 1, "number of networks", unit="networks", low=1),
    Option("seed", int, None, "root seed of the SeedSequence (network k from child k)", low=0,
           none="fresh entropy, recorded in the file"),
)
#: Options of ``granlp check``.
CHECK = (
    Option("rtol", float, 1e-9, "relative tolerance of the equilibrium and contact-law checks", low=0.0, high=1.0,
           low_open=True, high_open=True),
)
#: Options of ``granlp show``.
SHOW = (
    Option("index", int, 0, "which network of the file (0 is the first)", low=0),
    Option("dpi", int, 150, "resolution of the image", unit="dots per inch", low=10, high=1200),
    Option("panels", int, None, "cut the layers into this many side-by-side panels", low=1,
           none="from the aspect ratio"),
    Option("vmax", float, None, "f at the dark end of the colour scale", low=0.0, low_open=True,
           none="the 99.5th percentile"),
)
#: Largest image ``granlp show`` writes, in pixels.
MAX_PIXELS = 2 * 10**8


def register(sub):
    """Add ``sample``, ``check`` and ``show`` to the sub-parsers ``sub``."""
    s = sub.add_parser("sample", help="write verified force networks to a .npz file",
                       description="Draw force networks of one piling with one sampler, verify each with the shared "
                                   "checker and write them to a .npz file.")
    add_sampler_arguments(s)
    add_problem_arguments(s, sampler=True)
    g = s.add_argument_group("networks")
    add_options(g, SAMPLE)
    g.add_argument("--out", required=True, help="output .npz file")
    g.add_argument("--progress", dest="progress", action="store_true", default=None,
                   help="progress bar once the run has taken 2 s (default)")
    g.add_argument("--no-progress", dest="progress", action="store_false", help="no progress bar")
    s.set_defaults(func=cmd_sample)

    c = sub.add_parser("check", help="verify every network of a file; exit 1 on any violation",
                       description="Verify every network of a file with the shared checker (equilibrium of every "
                                   "bead, contact law); exit 0 if all pass, 1 on any violation or unreadable file.")
    c.add_argument("file", help="network file (.npz) written by granlp sample, feasible or the Python API")
    add_options(c, CHECK)
    c.set_defaults(func=cmd_check)

    v = sub.add_parser("show", help="grey map of f = C/<C(z)> for one network (paper Fig. 3)",
                       description="Draw the grey map of f = C/<C(z)> of one network of a file (paper Fig. 3).")
    v.add_argument("file", help="network file (.npz)")
    v.add_argument("--out", required=True, help="image file (.png, .pdf, .svg)")
    add_options(v, SHOW)
    v.add_argument("--rows", metavar="Z0:Z1", default=None,
                   help="draw layers Z0 <= z < Z1 only (default all; '900:' = from layer 900 down)")
    v.add_argument("--cmap", default="Greys", help="matplotlib colour map (default Greys: white f = 0, black vmax)")
    v.set_defaults(func=cmd_show)


def cmd_sample(args):
    """Run ``granlp sample``; returns the exit code."""
    sampler, problem = sampler_from_args(args, problem_from_args)
    v = option_values(args, SAMPLE)
    check_target(args.out if str(args.out).endswith(".npz") else f"{args.out}.npz")  # before the work, not after
    count = v["count"]
    mem = V.physical_memory()
    need = count * problem.shape[0] * problem.shape[1] * 8 * 8  # four force arrays, twice while collecting
    if mem is not None and need > mem:
        raise InvalidParameterError(f"--count {count}: {count} networks of {problem.shape[0]} x {problem.shape[1]} "
                                    f"need about {need / 2**30:.1f} GiB; this machine has {mem / 2**30:.1f} GiB "
                                    "(write several files, or use granlp ensemble, which streams)")
    progress = args.progress if args.progress is not None else True  # shown only after 2 s of running
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConvergenceWarning)  # printed below as one line
            nets = sampler.run(count, seed=v["seed"], progress=progress)
    except BuilderStalledError as e:
        raise GranlpError(stalled_message(e, args, "sample")) from None
    path = nets.save(args.out)
    print(f"wrote {len(nets)} verified {sampler.name} network(s) of {problem} to {path}")
    diag = nets.info.get("diagnostics")
    if isinstance(diag, dict):
        print(convergence_verdict(diag, label=f"{sampler.name} chains"))
    return 0


def cmd_check(args):
    """Run ``granlp check``; returns the exit code (0 all pass, 1 a violation)."""
    from ..check import check
    from ..errors import NetworkFileError

    rtol = option_values(args, CHECK)["rtol"]
    try:
        report = check(args.file, rtol=rtol)
    except NetworkFileError as e:
        print(f"FAIL: {e}")
        return 1
    print(f"{args.file}: {report}")
    return 0 if report.ok else 1


def _rows(text, depth):
    """``Z0:Z1`` of ``--rows`` as ``(z0, z1)``, either None, checked against the depth."""
    if text is None:
        return None
    try:
        a, b = (t.strip() for t in text.split(":"))
        z0, z1 = (int(a) if a else None, int(b) if b else None)
    except ValueError:
        raise InvalidParameterError(f"--rows takes Z0:Z1 (layers Z0 <= z < Z1, either may be empty), got {text!r}") from None
    lo = 0 if z0 is None else V.check_int("--rows Z0", z0, 0, depth - 1)
    hi = depth if z1 is None else V.check_int("--rows Z1", z1, 1, depth)
    if hi <= lo:
        raise InvalidParameterError(f"--rows Z0:Z1 needs Z0 < Z1, got {text!r}")
    return (z0, z1)


def cmd_show(args):
    """Run ``granlp show``; returns the exit code."""
    from .._atomic import atomic_savefig
    from ..network import load
    from ..plotting import f_map_figure

    v = option_values(args, SHOW)
    nets = load(args.file)
    index = V.check_index("--index", v["index"], len(nets), "network of the file")
    rows = _rows(args.rows, nets.problem.shape[0])
    import matplotlib

    matplotlib.use("Agg")
    if args.cmap not in matplotlib.colormaps:
        raise InvalidParameterError(f"--cmap: unknown colour map {args.cmap!r}; for example Greys, viridis, magma, "
                                    "cividis")
    title = None
    if getattr(nets, "model", "vector") == "scalar":  # the contact law plays no role
        title = f"f = C/<C(z)> of one {nets.sampler} network: {nets.geometry.describe()} (scalar model, no friction)"
    fig = f_map_figure(nets, index=index, rows=rows, panels=v["panels"], vmax=v["vmax"], cmap=args.cmap,
                       title=title)
    w, h = fig.get_size_inches() * v["dpi"]
    if w * h > MAX_PIXELS:
        raise InvalidParameterError(f"--dpi {v['dpi']} gives an image of {w:.0f} x {h:.0f} pixels; at most "
                                    f"{MAX_PIXELS:.0e} pixels are written: lower --dpi")
    atomic_savefig(fig, args.out, dpi=v["dpi"], bbox_inches="tight")
    print(f"wrote {args.out}")
    return 0
