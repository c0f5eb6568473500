"""Samplers of exact force networks.

Each sampler consumes a :class:`~granlp.Problem` and yields verified
:class:`~granlp.Networks`.  Two kinds (:mod:`granlp.samplers.base`):
independent draws (:class:`IndependentSampler`: sequential, exact, lp-vertex,
qmodel) and Markov chains (:class:`ChainSampler`: uniform), whose
:meth:`~ChainSampler.run_chains` returns a :class:`ChainResult`.  ``SAMPLERS`` maps the command-line names to the classes
(imported lazily so that, e.g., the LP backends load only when asked for).
"""

import importlib

from ..errors import InvalidParameterError
from .base import ChainResult, ChainSampler, IndependentSampler, Sampler
from .sequential import SequentialBuilder

__all__ = ["Sampler", "IndependentSampler", "ChainSampler", "ChainResult", "SequentialBuilder", "SAMPLERS",
           "get_sampler"]

#: Command-line name -> "module:Class".
SAMPLERS = {
    "sequential": "granlp.samplers.sequential:SequentialBuilder",
    "lp-vertex": "granlp.samplers.vertex:VertexSampler",
    "exact": "granlp.samplers.exact:ExactSampler",
    "uniform": "granlp.samplers.uniform:UniformSampler",
    "qmodel": "granlp.samplers.qmodel:QModelSampler",
}


def get_sampler(name):
    """The sampler class registered under ``name``.

    Parameters
    ----------
    name : str
        A key of :data:`SAMPLERS` (the command line's ``--sampler``).

    Returns
    -------
    type
        A subclass of :class:`IndependentSampler` or :class:`ChainSampler`.

    Raises
    ------
    InvalidParameterError
        For an unknown name, or a sampler this version of granlp does not have
        (a ``ValueError``).
    """
    try:
        target = SAMPLERS[name]
    except KeyError:
        raise InvalidParameterError(f"unknown sampler {name!r}; choose one of {', '.join(SAMPLERS)}") from None
    mod, cls = target.split(":")
    try:
        module = importlib.import_module(mod)
    except ModuleNotFoundError as e:
        if e.name == mod:
            raise InvalidParameterError(f"sampler {name!r} is not available in this version of granlp") from None
        raise
    return getattr(module, cls)
