"""Ensembles: many networks of any sampler, on any executor, observables streamed.

See :func:`run_ensemble` (API) and ``granlp ensemble`` (command line,
:mod:`granlp.cli.ensemble`).
"""

from .checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from .runner import EnsembleResult, default_chunk_size, load_result, run_chunk, run_ensemble

__all__ = [
    "run_ensemble",
    "EnsembleResult",
    "load_result",
    "default_chunk_size",
    "run_chunk",
    "CheckpointError",
    "load_checkpoint",
    "save_checkpoint",
]
