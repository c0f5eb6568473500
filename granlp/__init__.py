"""granlp: static force networks of a 2D granular piling with Coulomb friction.

Reproduces and extends Eloy and Clement, J. Phys. I France 7 (1997) 1541.  See
README.md and docs/file-format.md for conventions.
"""

from ._version import __version__
from .check import CheckReport, check, verify
from .diagnostics import ConvergenceWarning
from .contact import MU_MAX, ContactLaw
from . import errors as _errors
from .errors import (BuilderStalledError, GranlpError, InvalidParameterError, NetworkFileError,  # noqa: F401
                     NetworkViolationError, ParameterTypeError, SolverError)  # (exported by errors.__all__)
from .geometry import Geometry, heap, slab
from .network import Networks, load
from .problem import Problem
from .ensemble import run_ensemble
from .lp import LinearProgram, LPResult
from .samplers import SequentialBuilder, get_sampler
from .samplers.exact import ExactSampler
from .samplers.qmodel import QModelSampler
from .samplers.uniform import UniformSampler
from .samplers.vertex import VertexSampler

__all__ = [
    "__version__",
    "ContactLaw",
    "MU_MAX",
    "Geometry",
    "slab",
    "heap",
    "Problem",
    "Networks",
    "load",
    "check",
    "verify",
    "CheckReport",
    "SequentialBuilder",
    "ExactSampler",
    "VertexSampler",
    "UniformSampler",
    "QModelSampler",
    "get_sampler",
    "LinearProgram",
    "LPResult",
    "run_ensemble",
    "ConvergenceWarning",
] + _errors.__all__
