"""Docstring entries shared by several functions, written once.

A docstring line that holds only ``%(name)s`` is replaced by the entry ``name`` of
:data:`ENTRIES`, indented like that line.  The entries are numpydoc text (parameter
or return descriptions) that several public functions and methods share word for
word; each is kept here so that a change of meaning is made in one place.
"""

import textwrap

__all__ = ["ENTRIES", "fill_doc"]

#: Shared numpydoc entries, by name.
ENTRIES = {
    "ax_kwargs": """\
ax : matplotlib.axes.Axes, optional
    Axes to draw on (default: a new figure).
**kwargs
    Passed to the matplotlib plotting call (``label``, ``color``, ...).""",
    "axes_return": """\
Returns
-------
matplotlib.axes.Axes""",
    "discard_thin": """\
discard : int
    Stored states dropped at the start of each chain.
thin : int
    Keep every ``thin``-th stored state.""",
    "schedule_parameters": """\
Parameters
----------
step : int
    Steps the chain has done.
n_keep : int
    States to store.
pieces : int
    Wanted number of segments.""",
    "bead_quantity": """\
z, i : int
    The bead (layer, column).
quantity : {"p", "charge", "q1", "q2", "s1", "s2"}
    The bead's quantity.
**kw
    Passed to :meth:`solve` (``time_limit``, ...).""",
    "rescaled_f": """\
Parameters
----------
f : array_like
    Rescaled charges ``f = C / <C(z)>``.""",
    "rng_parameters": """\
Parameters
----------
rng : numpy.random.Generator
    The network's random stream.""",
}


def _fill(doc):
    lines = []
    for line in doc.split("\n"):
        key = line.strip()
        if key.startswith("%(") and key.endswith(")s"):
            indent = line[: len(line) - len(line.lstrip())]
            lines.append(textwrap.indent(ENTRIES[key[2:-2]], indent))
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
