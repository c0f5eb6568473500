"""The one result type of every LP backend."""

from dataclasses import dataclass, field

import numpy as np

__all__ = ["LPResult", "STATUSES"]

#: Possible values of :attr:`LPResult.status`.
STATUSES = ("optimal", "infeasible", "unbounded", "error")


@dataclass
class LPResult:
    """Answer of :meth:`granlp.lp.LinearProgram.solve`, whatever the backend.

    Attributes
    ----------
    status : {"optimal", "infeasible", "unbounded", "error"}
    raw_status : str
        The backend's own status string (kept verbatim).
    backend : str
        ``"highs"``, ``"clarabel"`` (direct API) or ``"cvxpy"`` (cvxpy + Clarabel).
    x : numpy.ndarray or None
        Optimal point in physical units, ``(q1, q2, s1, s2)`` per bead
        (:class:`~granlp.lp.formulation.Formulation` ordering).
    objective : float or None
        ``c . x`` in the sense given to ``set_objective`` (physical units).
    network : granlp.Networks or None
        The optimum as a network (one), already passed through the shared checker.
    certificate : granlp.lp.certificate.Certificate or None
        For ``status == "infeasible"``: a Farkas certificate, verified by granlp
        (``certificate.check``).
    vertex : bool
        True when ``x`` is a basic solution (HiGHS simplex, or interior point plus
        crossover); False for an interior-point optimum (Clarabel), which lies within
        the solver tolerance of the optimal face, not exactly at a vertex.
    n_active : int
        Contact constraints active at ``x`` (Coulomb edges at their limit, counting an
        open contact ``q = 0`` as its two edges), with relative tolerance
        ``active_tol`` of the layer's mean charge.  A vertex has at least ``N``.
    n_open : int
        Contacts with ``q = 0`` (within the same tolerance).
    iterations : int
        Backend iterations (simplex + IPM + crossover).
    time : float
        Wall-clock seconds in the backend's solve call.
    info : dict
        Anything else (timings of phases, solver options).
    """

    status: str
    raw_status: str
    backend: str
    x: np.ndarray = None
    objective: float = None
    network: object = None
    certificate: object = None
    vertex: bool = False
    n_active: int = 0
    n_open: int = 0
    iterations: int = 0
    time: float = 0.0
    info: dict = field(default_factory=dict)

    def __post_init__(self):
        if self.status not in STATUSES:
            raise ValueError(f"unknown status {self.status!r}")

    @property
    def optimal(self):
        """True when ``status == "optimal"`` (bool)."""
        return self.status == "optimal"

    @property
    def infeasible(self):
        """True when ``status == "infeasible"`` (bool)."""
        return self.status == "infeasible"

    def __repr__(self):
        extra = f", objective={self.objective:.6g}" if self.objective is not None else ""
        return f"LPResult({self.status}, backend={self.backend}, raw={self.raw_status!r}{extra}, vertex={self.vertex})"
