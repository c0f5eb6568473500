"""Checks of parameter values, shared by the Python API and the command line.

Every function takes the name under which the value was given (a keyword such as
``max_draws`` from Python, a flag such as ``--max-draws`` from the command line)
and returns the value normalised (an ``int``, a ``float``, ...), or raises
:class:`~granlp.InvalidParameterError` with one line that names the parameter,
says what was given and what is allowed.  A value of the wrong type (``None``
where a number is needed, a string, ``True`` for a number) raises
:class:`~granlp.ParameterTypeError`, which is both an
:class:`~granlp.InvalidParameterError` and a :class:`TypeError`.

Sizes are bounded before anything is allocated: a piling's index grid holds at
most :data:`MAX_GRID_SITES` sites, and no more than the machine's memory can hold
(:func:`check_grid`).
"""

import math
import numbers
import os

import numpy as np

from .errors import InvalidParameterError, ParameterTypeError

__all__ = [
    "MAX_GRID_SITES",
    "BYTES_PER_SITE",
    "check_int",
    "check_real",
    "check_bool",
    "check_choice",
    "check_index",
    "check_seed",
    "check_grid",
    "range_text",
    "physical_memory",
]

#: Largest index grid (``depth x width`` sites, masked or not) a piling may have.
MAX_GRID_SITES = 10**8

#: Bytes a piling needs per grid site, about: the geometry's masks, neighbours and
#: angles, the problem's per-bead cones and coefficients (36 float64 arrays), and
#: one network's forces.  Used to compare a grid with the machine's memory.
BYTES_PER_SITE = 400


def _fmt(x):
    """A number as the messages print it (integers without a decimal point)."""
    if isinstance(x, numbers.Integral) and abs(x) < 10**6:
        return str(int(x))
    x = float(x)
    if x.is_integer() and abs(x) < 1e6:
        return str(int(x))
    return f"{x:g}"


def range_text(low=None, high=None, low_open=False, high_open=False, integer=False):
    """How a range reads in a message: ``">= 1"``, ``"in (0, 1)"``, ``"in [0, 29]"``.

    Parameters
    ----------
    low, high : float or None
        Bounds; None: unbounded on that side.
    low_open, high_open : bool
        Whether the bound itself is excluded.
    integer : bool
        Prefix ``"an integer"`` instead of ``"a number"``.

    Returns
    -------
    str
    """
    what = "an integer" if integer else "a finite number"
    if low is not None and high is not None:
        return f"{what} in {'(' if low_open else '['}{_fmt(low)}, {_fmt(high)}{')' if high_open else ']'}"
    if low is not None:
        return f"{what} {'>' if low_open else '>='} {_fmt(low)}"
    if high is not None:
        return f"{what} {'<' if high_open else '<='} {_fmt(high)}"
    return what


def _in_range(x, low, high, low_open, high_open):
    if low is not None and (x < low or (low_open and x == low)):
        return False
    if high is not None and (x > high or (high_open and x == high)):
        return False
    return True


def check_int(name, value, low=None, high=None, allow_none=False):
    """An integer in ``[low, high]``.

    Parameters
    ----------
    name : str
        Name of the parameter in the message.
    value : object
        An integer (Python or numpy) or a float with an integer value (``3.0``);
        ``True``/``False``, ``2.7``, strings and NaN are refused.
    low, high : int or None
        Inclusive bounds; None: unbounded.
    allow_none : bool
        Accept None (returned as is).

    Returns
    -------
    int or None

    Raises
    ------
    InvalidParameterError
        Outside the range, or not an integer value.
    ParameterTypeError
        Not a number at all.
    """
    if value is None and allow_none:
        return None
    want = range_text(low, high, integer=True)
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (numbers.Integral, numbers.Real)):
        raise ParameterTypeError(f"{name} must be {want}, got {value!r}")
    if not isinstance(value, numbers.Integral):
        x = float(value)
        if not (math.isfinite(x) and x.is_integer()):
            raise InvalidParameterError(f"{name} must be {want}, got {value!r}")
        value = int(x)
    value = int(value)
    if not _in_range(value, low, high, False, False):
        raise InvalidParameterError(f"{name} must be {want}, got {value}")
    return value


def check_real(name, value, low=None, high=None, low_open=False, high_open=False, allow_none=False):
    """A finite real number in the given range.

    Parameters
    ----------
    name : str
        Name of the parameter in the message.
    value : object
        A real number (Python or numpy; integers accepted); ``True``/``False``,
        complex numbers, strings, NaN and infinities are refused.
    low, high : float or None
        Bounds; None: unbounded (still finite).
    low_open, high_open : bool
        Exclude the bound itself.
    allow_none : bool
        Accept None (returned as is).

    Returns
    -------
    float or None

    Raises
    ------
    InvalidParameterError
        NaN, infinite or outside the range.
    ParameterTypeError
        Not a real number.
    """
    if value is None and allow_none:
        return None
    want = range_text(low, high, low_open, high_open)
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise ParameterTypeError(f"{name} must be {want}, got {value!r}")
    x = float(value)
    if not math.isfinite(x):
        raise InvalidParameterError(f"{name} must be {want}, got {x}")
    if not _in_range(x, low, high, low_open, high_open):
        raise InvalidParameterError(f"{name} must be {want}, got {_fmt(x)}")
    return x


def check_bool(name, value):
    """``True`` or ``False`` (numpy booleans accepted).

    Parameters
    ----------
    name : str
    value : object

    Returns
    -------
    bool

    Raises
    ------
    ParameterTypeError
        Anything else (``0``, ``"yes"``, None).
    """
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    raise ParameterTypeError(f"{name} must be True or False, got {value!r}")


def check_choice(name, value, choices, allow_none=False):
    """One of ``choices``.

    Parameters
    ----------
    name : str
    value : object
    choices : sequence of str
    allow_none : bool

    Returns
    -------
    str or None

    Raises
    ------
    InvalidParameterError
    """
    if value is None and allow_none:
        return None
    if isinstance(value, str) and value in choices:
        return value
    raise InvalidParameterError(f"{name} must be one of {', '.join(choices)}; got {value!r}")


def check_index(name, value, size, what="index"):
    """An index into a sequence of ``size`` items: ``0 <= value < size``.

    Negative values are refused, not wrapped around.

    Parameters
    ----------
    name : str
    value : object
        An integer.
    size : int
        Length of the sequence (``>= 0``).
    what : str
        What the index counts, for the message (``"layer"``, ``"network"``).

    Returns
    -------
    int

    Raises
    ------
    InvalidParameterError
        Outside ``0 .. size-1`` (or ``size == 0``).
    """
    if size <= 0:
        raise InvalidParameterError(f"{name}: there is no {what} to choose from")
    try:
        return check_int(name, value, 0, size - 1)
    except InvalidParameterError:
        raise InvalidParameterError(
            f"{name} must be a {what} in 0..{size - 1} (no negative indices), got {value!r}") from None


def check_seed(name, value, allow_none=True):
    """A seed as :class:`numpy.random.SeedSequence` takes it: a non-negative integer.

    Parameters
    ----------
    name : str
    value : object
        None (fresh entropy), a non-negative integer, a sequence of them, a
        :class:`numpy.random.SeedSequence` or a :class:`numpy.random.Generator`
        (returned unchanged).
    allow_none : bool

    Returns
    -------
    object
        The seed, integers normalised to ``int``.

    Raises
    ------
    InvalidParameterError
    """
    if value is None and allow_none:
        return None
    if isinstance(value, (np.random.SeedSequence, np.random.Generator)):
        return value
    if isinstance(value, (list, tuple, np.ndarray)) and not isinstance(value, (str, bytes)):
        return [check_int(f"{name}[{k}]", v, 0) for k, v in enumerate(np.asarray(value, dtype=object).ravel())]
    return check_int(name, value, 0)


def physical_memory():
    """Bytes of physical memory of this machine, or None where the system does not say."""
    try:
        return int(os.sysconf("SC_PAGE_SIZE")) * int(os.sysconf("SC_PHYS_PAGES"))
    except (AttributeError, ValueError, OSError):
        return None


def check_grid(depth, width, name="depth x width"):
    """Refuse an index grid too large to allocate, before allocating it.

    Parameters
    ----------
    depth, width : int
        Layers and columns of the grid (already checked to be >= 1).
    name : str
        What produced the grid, for the message (e.g. ``"--width x --depth"``).

    Returns
    -------
    int
        The number of grid sites, ``depth * width``.

    Raises
    ------
    InvalidParameterError
        More than :data:`MAX_GRID_SITES` sites, or more than the machine's physical
        memory holds at :data:`BYTES_PER_SITE` bytes per site.
    """
    sites = int(depth) * int(width)
    if sites > MAX_GRID_SITES:
        raise InvalidParameterError(
            f"{name} gives a grid of {depth} x {width} = {sites:.3g} sites; granlp allows at most "
            f"{MAX_GRID_SITES:.0e} (about {MAX_GRID_SITES * BYTES_PER_SITE / 2**30:.0f} GiB of arrays)")
    mem = physical_memory()
    if mem is not None and sites * BYTES_PER_SITE > mem:
        raise InvalidParameterError(
            f"{name} gives a grid of {depth} x {width} = {sites:.3g} sites, about "
            f"{sites * BYTES_PER_SITE / 2**30:.1f} GiB of arrays; this machine has {mem / 2**30:.1f} GiB")
    return sites
