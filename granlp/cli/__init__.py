"""The ``granlp`` command line.

Sub-commands: ``sample`` (write verified networks), ``check`` (verify a file),
``show`` (grey map of ``f``, paper Fig. 3), ``compare`` (contrast the samplers),
``feasible`` and ``envelope`` (whole-network LP), ``ensemble`` (observables of many
networks, checkpointed).  Each sampler's options come from its declaration
(``OPTIONS``, :class:`granlp.options.Option`); values are checked by
:mod:`granlp.validation`, as in the Python API.

Every refusal is one line ``granlp: error: ...`` on stderr with exit code 2 (bad
input); ``check`` and ``feasible`` exit 1 when the answer is "no".  No domain
module imports this package.
"""

import sys

from .._version import __version__
from ..errors import GranlpError
from ._common import Parser, UsageError

__all__ = ["main", "build_parser"]


def build_parser():
    """The ``granlp`` argument parser (every sub-command and every sampler's options).

    Returns
    -------
    argparse.ArgumentParser
    """
    from . import compare, ensemble, lp, sample

    p = Parser(prog="granlp", description="Static force networks of a granular piling (Eloy & Clement 1997).")
    p.add_argument("--version", action="version", version=f"granlp {__version__}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND", parser_class=Parser)
    sample.register(sub)
    compare.register(sub)
    lp.register(sub)
    ensemble.register(sub)
    return p


def main(argv=None):
    """Entry point of the ``granlp`` command.

    Parameters
    ----------
    argv : list of str, optional
        The arguments (default ``sys.argv[1:]``).

    Returns
    -------
    int
        Exit code: 0 success, 1 a check or feasibility question answered "no",
        2 bad input (one line on stderr), 130 interrupted.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        args = build_parser().parse_args(argv)
        return args.func(args)
    except UsageError as e:
        print(f"granlp: error: {e} (see granlp {argv[0] + ' ' if argv and not argv[0].startswith('-') else ''}"
              "--help)", file=sys.stderr)
        return 2
    except (GranlpError, ValueError) as e:
        print(f"granlp: error: {_one_line(e)}", file=sys.stderr)
        return 2
    except OSError as e:
        print(f"granlp: error: {e.strerror or e}: {getattr(e, 'filename', '') or ''}", file=sys.stderr)
        return 2
    except MemoryError:
        print("granlp: error: out of memory (choose a smaller piling, --count or --dpi)", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("granlp: interrupted", file=sys.stderr)
        return 130


def _one_line(err):
    return " ".join(str(err).split())
