"""The samplers' own options on the command line, derived from their ``OPTIONS``.

Every sampler's options are registered on the parser at once (a flag shared by two
samplers, such as ``--method``, once); ``--help`` lists them grouped by sampler, and
:func:`sampler_from_args` parses those of the chosen ``--sampler`` and refuses the
options of another sampler.
"""

import argparse
import re

from ..errors import BuilderStalledError, InvalidParameterError
from ..samplers import SAMPLERS, get_sampler
from ._common import add_options, note, piling_flags

__all__ = ["add_sampler_arguments", "sampler_classes", "sampler_from_args", "stalled_message"]

_PREFIX = "sampler_option:"


def sampler_classes():
    """``{name: class}`` of the samplers available in this installation."""
    out = {}
    for name in SAMPLERS:
        try:
            out[name] = get_sampler(name)
        except ValueError:  # an optional part not installed
            continue
    return out


def _summary(cls):
    doc = " ".join((cls.__doc__ or "").strip().split("\n\n")[0].split())
    return re.sub(r"\s*[(;,]?\s*see the module docstring\)?", "", doc).replace("``", "")


def add_sampler_arguments(parser):
    """Add ``--sampler`` and every sampler's options to ``parser`` (a :class:`Parser`).

    Parameters
    ----------
    parser : granlp.cli._common.Parser
    """
    classes = sampler_classes()
    parser.add_argument("--sampler", default=None, metavar="{" + ",".join(classes) + "}",
                        help="which sampler draws the networks (default sequential); each sampler's own options are "
                             "listed below under its name and apply only with it")
    flags = {}
    for name, cls in classes.items():
        for opt in cls.OPTIONS:
            if not opt.cli:
                continue
            if opt.flag in flags:
                if (flags[opt.flag].kind is bool) != (opt.kind is bool):
                    raise TypeError(f"{opt.flag} is a flag for one sampler and takes a value for another")
                continue
            flags[opt.flag] = opt
    for flag, opt in flags.items():
        if opt.kind is bool:
            parser.add_argument(flag, dest=_PREFIX + flag, action="store_true", default=None, help=argparse.SUPPRESS)
        else:
            parser.add_argument(flag, dest=_PREFIX + flag, default=None, help=argparse.SUPPRESS)
    for name, cls in classes.items():
        shown = argparse.ArgumentParser(add_help=False, prog=parser.prog)
        add_options(shown, cls.OPTIONS)
        title = f"--sampler {name}" + (" (default)" if name == "sequential" else "")
        parser.sections.append((title, _summary(cls), shown._actions))
    parser.set_defaults(sampler_flags=tuple(flags))


def sampler_from_args(args, problem_from_args):
    """The sampler of ``--sampler`` with its options, on the problem of the options.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed by a parser with :func:`add_sampler_arguments`.
    problem_from_args : callable
        ``problem_from_args(args, law=bool) -> Problem``.

    Returns
    -------
    sampler : granlp.samplers.Sampler
    problem : granlp.Problem

    Raises
    ------
    InvalidParameterError
        An unknown sampler, an option of another sampler or a value out of range.
    """
    name = args.sampler or "sequential"
    try:
        cls = get_sampler(name)
    except ValueError as e:
        raise InvalidParameterError(f"--sampler: {e}") from None
    declared = {o.flag: o for o in cls.OPTIONS if o.cli}
    classes = None
    kwargs = {}
    for flag in args.sampler_flags:
        raw = getattr(args, _PREFIX + flag, None)
        if raw is None:
            continue
        opt = declared.get(flag)
        if opt is None:
            classes = classes or sampler_classes()
            owners = [n for n, c in classes.items() if any(o.cli and o.flag == flag for o in c.OPTIONS)]
            raise InvalidParameterError(f"{flag} is an option of --sampler {' and '.join(owners)}, "
                                        f"not of --sampler {name}")
        kwargs[opt.name] = opt.parse(None if opt.kind is bool else raw)
    frictional = getattr(cls, "model", "vector") != "scalar"  # a scalar model has no contact law
    problem = problem_from_args(args, law=frictional)
    if not frictional and (args.mu is not None or args.bias is not None):
        note(f"--mu and --bias do not enter --sampler {name} (no friction); they are only recorded in the file")
    return cls(problem, **kwargs), problem


_ADVICE = {
    "sequential": "raise --max-draws or try another --schedule",
    "exact": "raise --max-fallbacks or try another --fallback",
}


def stalled_message(err, args, command):
    """One line for a :class:`~granlp.BuilderStalledError` on the command line.

    It names the flags that raise the budget and the exact ``granlp feasible``
    command that tells whether any network exists.

    Parameters
    ----------
    err : BuilderStalledError
    args : argparse.Namespace
    command : str
        The sub-command (``"sample"``, ``"ensemble"``).

    Returns
    -------
    str
    """
    assert isinstance(err, BuilderStalledError)
    name = args.sampler or "sequential"
    text = str(err).split("; raise ")[0]
    advice = _ADVICE.get(name, "try another sampler")
    return (f"{text}; no network may exist for this piling: `granlp feasible {piling_flags(args)}` answers "
            f"(exit 1 with a certificate if none exists); else {advice}")
