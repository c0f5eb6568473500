"""What every sub-command shares: the parser class, declared options on argparse,
the piling and contact-law options and the :class:`~granlp.Problem` they define."""

import argparse
import shlex
import sys

from ..contact import MU_MAX
from ..errors import GranlpError, InvalidParameterError
from ..geometry import MAX_CHARGE, MAX_DISORDER, heap_depth
from ..options import Option
from .. import validation as V

__all__ = ["Parser", "UsageError", "add_options", "option_values", "given", "add_problem_arguments",
           "problem_from_args", "piling_flags", "note", "PILING", "LAW"]


class UsageError(GranlpError):
    """A command line argparse could not parse (reported as one line, exit 2)."""


class Parser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors are one line (raised, printed by ``main``).

    ``sections`` adds blocks of options shown by ``--help`` after the parser's own
    (each a title, a description and a list of argparse actions that only display).
    """

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", argparse.HelpFormatter)
        super().__init__(*args, **kwargs)
        self.sections = []

    def error(self, message):
        """Raise :class:`UsageError` (argparse would print the usage and exit)."""
        raise UsageError(message)

    def format_help(self):
        """argparse's help, then the extra :attr:`sections`."""
        text = super().format_help()
        if not self.sections:
            return text
        formatter = self._get_formatter()
        for title, description, actions in self.sections:
            formatter.start_section(title)
            formatter.add_text(description)
            formatter.add_arguments(actions)
            formatter.end_section()
        return text.rstrip("\n") + "\n\n" + formatter.format_help()


def _metavar(opt):
    if opt.kind is str:
        return "{" + ",".join(opt.choices) + "}"
    return opt.metavar


def add_options(container, options, dest_prefix="", help=True, default_text=None):
    """Add declared options to an argparse parser or group.

    Values are not converted by argparse: they are stored as typed (default None:
    not given) and parsed by :func:`option_values`, so that every refusal is one
    line naming the flag.

    Parameters
    ----------
    container : argparse.ArgumentParser or argument group
    options : sequence of Option
        Options with ``cli=False`` are skipped.
    dest_prefix : str
        Prefix of the attribute names on the parsed namespace.
    help : bool
        False hides the options from ``--help`` (they are shown elsewhere).
    default_text : dict, optional
        ``{name: text}`` replacing the declared default in the help line.
    """
    for opt in options:
        if not opt.cli:
            continue
        text = opt.help_text() if help else argparse.SUPPRESS
        if help and default_text and opt.name in default_text:
            text = text.rsplit("; default", 1)[0] + "; " + default_text[opt.name]
        dest = dest_prefix + opt.name
        if opt.kind is bool:
            container.add_argument(opt.flag, dest=dest, action="store_true", default=None, help=text)
        else:
            container.add_argument(opt.flag, dest=dest, default=None, metavar=_metavar(opt), help=text)


def given(args, name):
    """Whether the option ``name`` was given on the command line."""
    return getattr(args, name, None) is not None


def option_values(args, options, defaults=None, dest_prefix=""):
    """Parsed and checked values of declared options.

    Parameters
    ----------
    args : argparse.Namespace
    options : sequence of Option
    defaults : dict, optional
        Defaults replacing the declared ones (e.g. ``compare``'s ``--mu 0.4``).
    dest_prefix : str

    Returns
    -------
    dict
        ``{name: value}`` for every option, the given ones checked by
        :meth:`Option.parse`.
    """
    out = {}
    for opt in options:
        raw = getattr(args, dest_prefix + opt.name, None) if opt.cli else None
        if raw is None:
            out[opt.name] = (defaults or {}).get(opt.name, opt.default)
        else:
            out[opt.name] = opt.parse(None if opt.kind is bool else raw)
    return out


def note(message):
    """Print ``granlp: note: message`` on stderr."""
    print(f"granlp: note: {message}", file=sys.stderr)


#: Options that define the piling (:func:`granlp.slab`, :func:`granlp.heap`).
PILING = (
    Option("geometry", str, "slab", "cyclic slab or 30 degree heap", choices=("slab", "heap")),
    Option("width", int, 15, "slab width (--geometry slab)", unit="beads", low=1),
    Option("depth", int, 100, "slab depth (--geometry slab)", unit="layers", low=1),
    Option("base", int, 101, "heap base width (--geometry heap; depth (base-1)//3 + 1)", unit="beads", low=1),
    Option("lid", float, 0.0, "lid charge C0 pressed on each top bead (0: free surface)", unit="bead weights",
           low=0.0, high=MAX_CHARGE),
    Option("weight", float, 1.0, "bead weight w (0 for the overload response study)", unit="bead weights",
           low=0.0, high=MAX_CHARGE),
    Option("disorder", float, 0.0, "geometric disorder D: contact angles uniform in [60-D, 60+D]", unit="degrees",
           low=0.0, high=MAX_DISORDER),
    Option("disorder_seed", int, 0, "seed of the contact angles, drawn once per piling", low=0),
)

#: Options of the contact law (:class:`granlp.ContactLaw`).
LAW = (
    Option("mu", float, None, "friction coefficient (tan 60 = 1.73205)", low=0.0, high=MU_MAX, high_open=True,
           none="required"),
    Option("bias", float, 0.0, "friction bias b of eq. (12)", low=-2.0, high=2.0, low_open=True, high_open=True),
)


def add_problem_arguments(parser, mu_default=None, sampler=False):
    """Add the piling and contact-law options (groups "piling" and "contact law").

    Parameters
    ----------
    parser : argparse.ArgumentParser
    mu_default : float, optional
        Default of ``--mu`` (``compare``); None: ``--mu`` is required where a
        contact law is needed.
    sampler : bool
        Whether the command has ``--sampler`` (the q-model needs no ``--mu``).
    """
    g = parser.add_argument_group("piling")
    add_options(g, PILING[:4])
    g.add_argument("--overload", nargs=2, metavar=("I", "DC0"), default=None,
                   help=f"add DC0 (bead weights, 0..{MAX_CHARGE:.0e}) to the lid charge of top bead I "
                        "(--geometry slab only)")
    add_options(g, PILING[4:])
    c = parser.add_argument_group("contact law")
    if mu_default is not None:
        mu_text = f"default {mu_default}"
    else:
        mu_text = "required" + (", except with --sampler qmodel" if sampler else "")
    add_options(c, LAW, default_text={"mu": mu_text})
    parser.set_defaults(mu_default=mu_default)


def _overload(args, width):
    if args.overload is None:
        return None
    i, dc = args.overload
    try:
        i = int(i)
    except ValueError:
        raise InvalidParameterError(f"--overload I DC0: I must be an integer bead index, got {i!r}") from None
    i = V.check_index("--overload I", i, width, "top bead")
    try:
        dc = float(dc)
    except ValueError:
        raise InvalidParameterError(f"--overload I DC0: DC0 must be a number, got {dc!r}") from None
    dc = V.check_real("--overload DC0", dc, 0.0, MAX_CHARGE)
    return (i, dc)


def problem_from_args(args, law=True, defaults=None):
    """The :class:`~granlp.Problem` of the piling and contact-law options.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed by a parser with :func:`add_problem_arguments`.
    law : bool
        Whether the command needs a contact law (False for the q-model: ``--mu``
        is then not required, mu = 0 unless given).
    defaults : dict, optional
        Defaults replacing the declared ones (``compare --quick``'s size).

    Returns
    -------
    Problem
        The piling the options describe, with their contact law.

    Raises
    ------
    InvalidParameterError
        An option out of range, an option of the other geometry, or no ``--mu``.
    """
    from ..geometry import heap, slab
    from ..problem import Problem

    v = option_values(args, PILING + LAW, defaults={"mu": getattr(args, "mu_default", None), **(defaults or {})})
    if v["geometry"] == "slab":
        if given(args, "base"):
            raise InvalidParameterError("--base is the size of a heap; a slab's size is --width and --depth "
                                        "(or give --geometry heap)")
        V.check_grid(v["depth"], v["width"], "--depth x --width")
        geometry = slab(v["width"], v["depth"], lid=v["lid"], overload=_overload(args, v["width"]), weight=v["weight"],
                        disorder=v["disorder"], disorder_seed=v["disorder_seed"])
    else:
        wrong = [f for f, n in (("--width", "width"), ("--depth", "depth")) if given(args, n)]
        if wrong:
            raise InvalidParameterError(f"{' and '.join(wrong)} {'does' if len(wrong) == 1 else 'do'} not apply to "
                                        "--geometry heap: "
                                        "a heap's size is --base")
        if args.overload is not None:
            raise InvalidParameterError("--overload is only defined for --geometry slab")
        V.check_grid(heap_depth(v["base"]), v["base"], "--base")
        geometry = heap(v["base"], weight=v["weight"], lid=v["lid"], disorder=v["disorder"],
                        disorder_seed=v["disorder_seed"])
    mu = v["mu"]
    if mu is None:
        if law:
            raise InvalidParameterError(f"--mu is required: the friction coefficient, 0 <= mu < tan 60 = {MU_MAX:.4f}")
        mu = 0.0
    return Problem.create(geometry, mu, v["bias"])


def piling_flags(args):
    """The piling and contact-law options as given, as a command-line string.

    Parameters
    ----------
    args : argparse.Namespace

    Returns
    -------
    str
        E.g. ``"--geometry heap --base 101 --mu 0.4 --bias 1.275"``.
    """
    words = []
    for opt in PILING + LAW:
        raw = getattr(args, opt.name, None)
        if opt.name == "mu" and raw is None and getattr(args, "mu_default", None) is not None:
            raw = str(args.mu_default)
        if raw is not None:
            words += [opt.flag, str(raw)]
        if opt.name == "base" and args.overload is not None:
            words += ["--overload", *map(str, args.overload)]
    return " ".join(shlex.quote(w) for w in words)
