"""Docstring entries shared by several functions, written once.

A docstring line that holds only ``%(name)s`` is replaced by the entry ``name`` of
:data:`ENTRIES`, indented like that line (an entry may itself hold such lines).
The entries are numpydoc text (parameter or return descriptions) that several
public functions and methods share word for word; each is kept here so that a
change of meaning is made in one place.  Samplers and observables are completed
when their class is created (``__init_subclass__`` of their base classes); other
functions and classes use the :func:`fill_doc` decorator.
"""

import textwrap

__all__ = ["ENTRIES", "fill_doc"]

def _parameters(*lines):
    """A numpydoc Parameters section made of the given lines (entries or text)."""
    return "Parameters\n----------\n" + "\n".join(lines)


#: Shared numpydoc entries, by name.
ENTRIES = {
    # -- single parameters and return values --------------------------------------
    "ax": """\
ax : matplotlib.axes.Axes, optional
    Axes to draw on (default: a new figure).""",
    "axes_returns": """\
Returns
-------
matplotlib.axes.Axes""",
    "errorbar_returns": """\
**kwargs
    Passed to :meth:`matplotlib.axes.Axes.errorbar`.

%(axes_returns)s""",
    "seed": """\
seed : int, sequence of int, SeedSequence, Generator or None
    Root of the random streams (``numpy.random.SeedSequence(seed)``; a Generator
    gives its own seed sequence); the same seed gives the same result.""",
    "groups": """\
groups : int
    Number of jackknife groups (default 20): network ``k`` of an ensemble goes to
    group ``k % groups``, and errors are delete-one-group jackknife errors.""",
    "bead_quantity": """\
z, i : int
    The bead (layer, column).
quantity : {"p", "charge", "q1", "q2", "s1", "s2"}
    The bead's quantity.""",
    "point_tol": """\
x : numpy.ndarray, shape (4N,)
    A point of the program's variables (physical units: bead weights).
tol : float
    Relative tolerance, in units of the layer's mean charge ``<C(z)>``.""",
    "figure_returns": """\
Returns
-------
fig : matplotlib.figure.Figure
data : dict""",
    # -- whole Parameters sections ------------------------------------------------
    "seed_parameters": _parameters("%(seed)s"),
    "point_tol_parameters": _parameters("%(point_tol)s"),
    "errorbar_plot": _parameters("%(ax)s", "%(errorbar_returns)s"),
    "plain_plot": _parameters("%(ax)s", """\
**kwargs
    Passed to the matplotlib plotting call (``label``, ``color``, ...).

%(axes_returns)s"""),
    "run_parameters": _parameters("count : int", "    Networks wanted (at least 1).", "%(seed)s", """\
progress : bool
    Progress bar (in networks for independent draws, in sweeps for chains), shown
    once the run has taken ``granlp.samplers.base.PROGRESS_DELAY`` seconds."""),
    "extend_parameters": _parameters("""\
n_keep : int
    More stored states per chain.
progress : bool
    Progress bar in sweeps."""),
    "discard_thin": _parameters("""\
discard : int
    Stored states dropped at the start of each chain.
thin : int
    Keep every ``thin``-th stored state."""),
    "schedule_parameters": _parameters("""\
step : int
    Chain steps done so far (burn-in included).
n_keep : int
    Stored states still wanted.
pieces : int
    About how many segments to cut."""),
    "bead_solve": _parameters("%(bead_quantity)s", """\
**kw
    Passed to :meth:`solve` (``time_limit``, ...).

Returns
-------"""),
    "rescaled_f": _parameters("f : array_like", "    Rescaled charges ``f = C / <C(z)>``."),
    "figure_parameters": _parameters("""\
size : {"quick", "paper"}
    Ensemble sizes: small (seconds) or the paper's (hours; see :func:`set_run_options`).
seed : int
    Root seed of the figure's ensembles."""),
    "draws": _parameters("x : array_like, shape (n_chains, n_draws)",
                         "    The draws of one scalar quantity, one row per chain."),
    "rng_parameters": _parameters("rng : numpy.random.Generator", "    The network's random stream."),
}


def _fill(doc):
    lines = []
    for line in doc.split("\n"):
        key = line.strip()
        if key.startswith("%(") and key.endswith(")s"):
            indent = line[: len(line) - len(line.lstrip())]
            lines.append(textwrap.indent(_fill(ENTRIES[key[2:-2]]), indent))
        else:
            lines.append(line)
    return "\n".join(lines)


def fill_doc(obj):
    """Replace each line ``%(name)s`` of a docstring by the entry ``name``.

    Parameters
    ----------
    obj : function or class
        Its docstring is completed in place; for a class, also the docstrings of
        the methods it defines (plain, class and static methods).

    Returns
    -------
    obj
        The same object (usable as a decorator).

    Raises
    ------
    KeyError
        A placeholder names no entry of :data:`ENTRIES`.
    """
    members = [obj]
    if isinstance(obj, type):
        members += [getattr(m, "__func__", m) for m in vars(obj).values()
                    if callable(m) or isinstance(m, (classmethod, staticmethod))]
    for m in members:
        doc = getattr(m, "__doc__", None)
        if doc and "%(" in doc:
            m.__doc__ = _fill(doc)
    return obj
