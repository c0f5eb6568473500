"""The whole force network of a piling as one sparse LP (docs/file-format.md, "The whole network as a polytope").

Laid out like scipy's ``linprog``:

- :mod:`granlp.lp.formulation`: the plain data, the sparse matrices
  (:class:`Formulation`) from :mod:`granlp.equations`' tables;
- :mod:`granlp.lp.program`: :class:`LinearProgram`, the state (fixed beads and
  layers, extra rows, objectives, ``bead_range``) and its scaled standard form;
- :mod:`granlp.lp.backends`: HiGHS (highspy), Clarabel direct and Clarabel
  through cvxpy, behind one protocol returning one
  :class:`~granlp.lp.backends.RawSolution`; HiGHS also offers a persistent window
  model (:class:`~granlp.lp.backends.highs.HighsWindow`);
- :mod:`granlp.lp.verify`: the one verification step every answer goes through
  (network rebuilt and checked, Farkas certificates verified);
- :mod:`granlp.lp.purify`, :mod:`granlp.lp.rebuild`: interior point to vertex,
  and the exact forward rebuild from ``p``;
- :mod:`granlp.lp.result`: :class:`LPResult`, the one result type;
- :mod:`granlp.lp.certificate`: Farkas certificates, verified by granlp;
- :mod:`granlp.lp.envelope`: exact min/max of each bead's charge over a row.
"""

from .backends import BACKENDS, RawSolution
from .certificate import Certificate, CertificateCheck, verify_certificate
from .formulation import Formulation, assemble
from .program import InfeasibleProblemError, LinearProgram
from .result import LPResult

__all__ = [
    "Formulation",
    "assemble",
    "LinearProgram",
    "InfeasibleProblemError",
    "BACKENDS",
    "RawSolution",
    "LPResult",
    "Certificate",
    "CertificateCheck",
    "verify_certificate",
]
