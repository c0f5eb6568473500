"""LP backends behind one small protocol, each returning one typed raw solution.

A backend is built for one :class:`~granlp.lp.LinearProgram` and solves its scaled
edge form (:meth:`~granlp.lp.LinearProgram.standard_form`), re-reading only what
changed since its last solve (``program.version``).  It answers with a
:class:`RawSolution`: the solver's own claim, in the standard form's units.  Nothing
in it is trusted: :func:`granlp.lp.verify.check_result` turns it into an
:class:`~granlp.lp.LPResult` (a network through the shared checker, or a verified
Farkas certificate) whatever backend produced it.

- :mod:`~granlp.lp.backends.highs`: HiGHS through highspy (interior point plus
  crossover, dual or primal simplex) and :class:`~granlp.lp.backends.highs.HighsWindow`,
  the persistent warm-started model of a band of layers that the exact sampler's
  membership tests use;
- :mod:`~granlp.lp.backends.clarabel`: Clarabel's own Python API;
- :mod:`~granlp.lp.backends.cvxpy`: the same Clarabel through cvxpy.
"""

from dataclasses import dataclass, field
from typing import Optional, Protocol

import numpy as np

from ..result import STATUSES

__all__ = ["RawSolution", "Backend", "BACKENDS", "RAW_STATUSES", "make_backend", "stale"]

#: Backend names accepted by :class:`~granlp.lp.LinearProgram`.
BACKENDS = ("highs", "clarabel", "cvxpy")

#: Values of :attr:`RawSolution.status`: those of an :class:`~granlp.lp.LPResult`.
RAW_STATUSES = STATUSES


@dataclass
class RawSolution:
    """What a backend claims about the standard form, before granlp checks it.

    Attributes
    ----------
    status : {"optimal", "infeasible", "unbounded", "error"}
        The backend's verdict, mapped onto granlp's statuses.
    raw_status : str
        The solver's own status string, verbatim.
    iterations : int
        Solver iterations (simplex + interior point + crossover).
    x : numpy.ndarray or None, shape (n_cols,)
        ``status == "optimal"``: the point, in the standard form's (scaled edge-weight)
        variables, clipped to the column lower bounds.
    vertex : bool
        True when ``x`` is a basic solution (simplex or crossover).
    zero_set : numpy.ndarray of bool or None, shape (n_cols,)
        Nonbasic columns of a basic solution (HiGHS).
    reduced_costs : numpy.ndarray or None, shape (n_cols,)
        Interior-point duals of ``x >= 0`` (inf on fixed columns; Clarabel).
    row_duals : numpy.ndarray or None, shape (n_rows,)
        Duals of the rows at an optimum, where the solver gives them.
    ray : numpy.ndarray or None, shape (n_rows,)
        ``status == "infeasible"``: row multipliers (scaled rows) offered as a Farkas
        certificate; verified by :func:`granlp.lp.certificate.verify_certificate`.
    info : dict
        Solver-specific figures (phase iterations, solve time, form).
    """

    status: str
    raw_status: str
    iterations: int = 0
    x: Optional[np.ndarray] = None
    vertex: bool = False
    zero_set: Optional[np.ndarray] = None
    reduced_costs: Optional[np.ndarray] = None
    row_duals: Optional[np.ndarray] = None
    ray: Optional[np.ndarray] = None
    info: dict = field(default_factory=dict)

    def __post_init__(self):
        if self.status not in RAW_STATUSES:
            raise ValueError(f"unknown raw status {self.status!r}")


class Backend(Protocol):
    """The protocol every backend follows.

    Attributes
    ----------
    name : str
        One of :data:`BACKENDS`.
    """

    name: str

    def solve(self, time_limit: Optional[float] = None) -> RawSolution:
        """Solve the program's current standard form within ``time_limit`` seconds.

        Raises
        ------
        granlp.SolverError
            Time or iteration limit, or a solver that refuses the model.
        """


def stale(seen, version, keys=("rows", "bounds")):
    """Whether any of ``keys`` of ``program.version`` changed since ``seen`` (None: nothing solved yet).

    Parameters
    ----------
    seen : dict or None
        The version a backend last solved.
    version : dict
        ``program.version`` now.
    keys : tuple of str

    Returns
    -------
    bool
    """
    return seen is None or any(version[k] != seen[k] for k in keys)


def make_backend(program, name, method=None, **options):
    """The backend ``name`` for ``program``.

    Parameters
    ----------
    program : granlp.lp.LinearProgram
    name : {"highs", "clarabel", "cvxpy"}
    method : str, optional
        HiGHS method (:data:`granlp.lp.backends.highs.METHODS`), default ``"ipm"``.
    **options
        Passed to the backend's constructor.

    Returns
    -------
    Backend
    """
    if name == "highs":
        from .highs import HighsBackend

        return HighsBackend(program, method=method or "ipm", **options)
    if name == "clarabel":
        from .clarabel import ClarabelBackend

        return ClarabelBackend(program, **options)
    from .cvxpy import CvxpyBackend

    return CvxpyBackend(program, **options)
