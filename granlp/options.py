"""Declared options: each parameter of a sampler described once.

A sampler lists its options as a tuple of :class:`Option` (its ``OPTIONS``): the
keyword of the Python API, the type, the default, the unit, the allowed range or
choices and one line of help.  From that one declaration

- the Python API checks the values given to the sampler's constructor
  (:func:`check_options`, called by :class:`~granlp.samplers.base.Sampler` for
  every subclass that declares ``OPTIONS``);
- the command line derives each option's flag (``max_draws`` -> ``--max-draws``),
  its ``--help`` line (with default, unit and range) and the parsing and checking
  of what the user typed (:meth:`Option.parse`), with messages that name the flag.

The checks themselves are those of :mod:`granlp.validation`.
"""

from dataclasses import dataclass
import functools
import inspect
import re

from . import validation as V
from .errors import InvalidParameterError

__all__ = ["Option", "check_options", "validated_init"]

_KINDS = (int, float, str, bool)


@dataclass(frozen=True)
class Option:
    """One parameter of a sampler (or of a command).

    Parameters
    ----------
    name : str
        Keyword of the Python API (``"max_draws"``).
    kind : {int, float, str, bool}
        Type of the value.  ``str`` options take one of ``choices``.
    default : object
        The API's default (None: see ``none``).
    help : str
        One line saying what the option does (no default, unit or range: those are
        added from the other fields).
    unit : str, optional
        Unit of the value (``"layers"``, ``"s"``, ``"draws per network"``).
    low, high : float, optional
        Allowed range (None: unbounded on that side); numbers must be finite.
    low_open, high_open : bool, optional
        Whether ``low`` / ``high`` themselves are excluded.
    choices : tuple of str, optional
        Allowed values of a ``str`` option.
    none : str, optional
        If given, None is allowed and means this (``"2000 per bead"``).
    flag : str, optional
        The command-line flag; default ``"--" + name`` with ``-`` for ``_``.  For a
        ``bool`` option the flag sets the value opposite to the default (e.g.
        ``local_reset=True`` with flag ``--global-counter``).
    cli : bool, optional
        False for options of the Python API only.
    placeholder : str, optional
        The value's name in ``--help`` (default: ``name`` in capitals).
    """

    name: str
    kind: type = float
    default: object = None
    help: str = ""
    unit: str = ""
    low: float = None
    high: float = None
    low_open: bool = False
    high_open: bool = False
    choices: tuple = None
    none: str = None
    flag: str = None
    cli: bool = True
    placeholder: str = None

    def __post_init__(self):
        if self.kind not in _KINDS:
            raise TypeError(f"Option {self.name}: kind must be one of int, float, str, bool")
        if self.kind is str and not self.choices:
            raise TypeError(f"Option {self.name}: a str option needs choices")
        if self.flag is None:
            object.__setattr__(self, "flag", "--" + self.name.replace("_", "-"))

    # -- checking ---------------------------------------------------------------
    def check(self, value, name=None):
        """The value, checked against the declaration and normalised.

        Parameters
        ----------
        value : object
            What the API was given.
        name : str, optional
            Name in the message (default: the API keyword :attr:`name`).

        Returns
        -------
        object
            ``int``, ``float``, ``str``, ``bool`` or None.

        Raises
        ------
        InvalidParameterError
            The value is outside the declaration (one line naming the option).
        """
        name = name or self.name
        allow_none = self.none is not None
        if self.kind is int:
            return V.check_int(name, value, self.low, self.high, allow_none=allow_none)
        if self.kind is float:
            return V.check_real(name, value, self.low, self.high, self.low_open, self.high_open,
                                allow_none=allow_none)
        if self.kind is str:
            return V.check_choice(name, value, self.choices, allow_none=allow_none)
        return V.check_bool(name, value)

    def parse(self, text):
        """The value of this option as typed on the command line, checked.

        Parameters
        ----------
        text : str
            The word after the flag (``bool`` options take none: pass None).

        Returns
        -------
        object
            As :meth:`check`; messages name the flag.

        Raises
        ------
        InvalidParameterError
        """
        if self.kind is bool:
            return not self.default
        if self.kind is str:
            return self.check(text, self.flag)
        try:
            value = int(text) if self.kind is int else float(text)
        except (TypeError, ValueError):
            raise InvalidParameterError(f"{self.flag} must be {self.range_text()}, got {text!r}") from None
        return self.check(value, self.flag)

    # -- describing -------------------------------------------------------------
    def range_text(self):
        """The allowed values in words (``"an integer >= 1"``, ``"one of a, b"``)."""
        if self.kind is str:
            return "one of " + ", ".join(self.choices)
        if self.kind is bool:
            return "a flag"
        return V.range_text(self.low, self.high, self.low_open, self.high_open, integer=self.kind is int)

    @property
    def metavar(self):
        """The placeholder of the value in ``--help`` (None for flags and choices)."""
        if self.kind in (bool, str):
            return None
        return self.placeholder or self.name.upper()

    def help_text(self):
        """The ``--help`` line: what it does, unit, allowed values and default."""
        head = self.help.rstrip(".")
        if self.kind is bool:
            return head
        said = self.unit and re.search(rf"\b{re.escape(self.unit)}\b", head)
        parts = [head + (f", in {self.unit}" if self.unit and not said else "")]
        if self.kind in (int, float):
            allowed = self.range_text().replace("a finite number ", "").replace("an integer ", "integer ")
            parts.append("any finite number" if allowed == "a finite number" else allowed)
        if self.default is None:
            parts.append(f"default: {self.none}" if self.none else "default: none")
        else:
            parts.append(f"default {self.default}" if self.kind is str else f"default {V._fmt(self.default)}")
        return "; ".join(parts)


def check_options(options, values, names=None):
    """Check a mapping of option values against declarations.

    Parameters
    ----------
    options : sequence of Option
    values : dict
        ``{name: value}``; keys that no option declares are returned unchanged.
    names : dict, optional
        ``{name: name in messages}`` (the command line passes the flags).

    Returns
    -------
    dict
        The values, normalised.
    """
    by_name = {o.name: o for o in options}
    out = dict(values)
    for k, v in values.items():
        o = by_name.get(k)
        if o is not None:
            out[k] = o.check(v, (names or {}).get(k))
    return out


def validated_init(init, options):
    """Wrap a constructor so that the declared keywords are checked first.

    Parameters
    ----------
    init : callable
        The class's ``__init__``.
    options : sequence of Option
        The declarations; keywords of ``init`` that they name are checked with
        :meth:`Option.check` (and normalised) before ``init`` runs.

    Returns
    -------
    callable
    """
    sig = inspect.signature(init)
    declared = {o.name for o in options}

    @functools.wraps(init)
    def wrapper(self, *args, **kwargs):
        try:
            bound = sig.bind(self, *args, **kwargs)
        except TypeError:
            return init(self, *args, **kwargs)  # let Python report the bad call
        checked = check_options(options, {k: v for k, v in bound.arguments.items() if k in declared})
        bound.arguments.update(checked)
        return init(*bound.args, **bound.kwargs)

    wrapper.__granlp_validated__ = True
    return wrapper
