"""Exact envelopes: the range of each bead's charge over all exact networks.

For one row ``z`` of a piling (the bottom of a slab, the base of a heap), the
minimum and maximum of every bead's charge ``C = q1 + q2`` (units of the bead
weight) over the whole network polytope: two LPs per bead that differ only in the
objective, solved on one :class:`~granlp.lp.LinearProgram` (HiGHS keeps its model
and basis from one solve to the next).  Any ensemble of exact networks, whatever the
sampler, must lie inside; :func:`plot_envelope` draws an ensemble's spread inside.
"""

from dataclasses import dataclass, field
import os
import time

import numpy as np

from ..errors import InvalidParameterError
from .formulation import InfeasibleProblemError, LinearProgram

__all__ = ["Envelope", "envelope", "plot_envelope", "load_envelope"]


@dataclass
class Envelope:
    """Exact charge envelope of one row.

    Attributes
    ----------
    z : int
        The row (layer index from the top).
    columns : numpy.ndarray of int
        Column ``i`` of each bead of the row.
    x : numpy.ndarray
        Horizontal positions ``i + z/2`` (bead diameters).
    cmin, cmax : numpy.ndarray
        Minimum and maximum of ``C`` at each bead over all exact networks.
    mean_charge : float
        Exact mean charge of the row, ``layer_load(z) / n_beads(z)``.
    times : numpy.ndarray
        Seconds per bead (both solves).
    info : dict
    """

    z: int
    columns: np.ndarray
    x: np.ndarray
    cmin: np.ndarray
    cmax: np.ndarray
    mean_charge: float
    times: np.ndarray
    info: dict = field(default_factory=dict)

    def save(self, path):
        """Write the envelope to a ``.npz`` file."""
        from .._atomic import atomic_write

        path = os.fspath(path)
        if not path.endswith(".npz"):
            path += ".npz"
        with atomic_write(path) as fh:
            np.savez(fh, z=self.z, columns=self.columns, x=self.x, cmin=self.cmin, cmax=self.cmax,
                     mean_charge=self.mean_charge, times=self.times, info=np.str_(repr(self.info)))
        return path

    def contains(self, charges, rtol=1e-9):
        """Whether the row's charges (array (..., n_row)) lie inside the envelope."""
        c = np.asarray(charges)
        tol = rtol * np.maximum(np.abs(self.cmax), 1.0)
        return bool(np.all((c >= self.cmin - tol) & (c <= self.cmax + tol)))


def load_envelope(path):
    """Read an envelope written by :meth:`Envelope.save`."""
    with np.load(path) as d:
        return Envelope(int(d["z"]), d["columns"], d["x"], d["cmin"], d["cmax"], float(d["mean_charge"]), d["times"],
                        {"file": os.fspath(path)})


def envelope(problem, row=None, backend="clarabel", method=None, columns=None, time_limit=None, progress=False):
    """Exact minimum and maximum of each bead's charge along one row.

    Parameters
    ----------
    problem : Problem
    row : int, optional
        Layer ``z`` (default: the bottom row).
    backend, method, time_limit
        See :class:`~granlp.lp.LinearProgram`.  Default ``"clarabel"``: at 15 x 60,
        30 LPs took 1.8 s CPU against 13-16 s with HiGHS (interior point or warm
        primal simplex), with the same values to 4e-9.
    columns : sequence of int, optional
        Only these beads of the row (default: every bead of the row).
    progress : bool

    Returns
    -------
    Envelope

    Raises
    ------
    InfeasibleProblemError
        If the piling has no exact network at all (the certificate is attached).
    """
    g = problem.geometry
    z = g.depth - 1 if row is None else int(row)
    if not 0 <= z < g.depth:
        raise InvalidParameterError(f"row must be in 0..{g.depth - 1}, got {row}")
    cols = np.flatnonzero(g.mask[z]) if columns is None else np.asarray(columns, dtype=int)
    if cols.size == 0 or not g.mask[z, cols].all():
        raise InvalidParameterError(f"row {z} has no bead at some of the columns {list(cols)}")
    lp = LinearProgram(problem, backend=backend, method=method, time_limit=time_limit)
    feas = lp.feasible()
    if feas.status == "infeasible":
        raise InfeasibleProblemError("the piling has no exact network", feas)
    cmin = np.empty(cols.size)
    cmax = np.empty(cols.size)
    times = np.empty(cols.size)
    iters = 0
    it = range(cols.size)
    if progress:
        from tqdm.auto import tqdm

        it = tqdm(it, desc="envelope", unit="bead")
    for k in it:
        t0 = time.perf_counter()
        lo, hi = lp.bead_extrema(z, int(cols[k]), "charge")
        for r in (lo, hi):
            if not r.optimal:
                raise InfeasibleProblemError(f"bead ({z}, {cols[k]}): {r.status}", r)
        cmin[k], cmax[k] = lo.objective, hi.objective
        iters += lo.iterations + hi.iterations
        times[k] = time.perf_counter() - t0
    mean = float(g.layer_load()[z] / g.mask[z].sum())
    return Envelope(z, cols, cols + 0.5 * z, cmin, cmax, mean, times,
                    {"backend": backend, "method": method or "default", "iterations": iters})


def plot_envelope(env, ensemble=None, ax=None, label=None):
    """Plot the envelope (shaded) and, optionally, an ensemble's spread inside.

    Parameters
    ----------
    env : Envelope
    ensemble : Networks, optional
        Networks of the same problem: their row charges are drawn as the 5-95 %
        band, the median and three individual networks.
    ax : matplotlib.axes.Axes, optional
        Axes to draw on (default: a new 8 x 4 inch figure).
    label : str, optional
        Title of the Axes.

    Returns
    -------
    matplotlib.axes.Axes
        Every line and band drawn has a legend entry.
    """
    import matplotlib.pyplot as plt

    if ax is None:
        _, ax = plt.subplots(figsize=(8, 4))
    ax.fill_between(env.x, env.cmin / env.mean_charge, env.cmax / env.mean_charge, facecolor="0.88",
                    edgecolor="0.4", linewidth=0.8, step="mid",
                    label="exact min to max of C over all networks (LP)")
    if ensemble is not None:
        C = ensemble.charge[:, env.z, env.columns] / env.mean_charge
        lo, med, hi = np.percentile(C, [5, 50, 95], axis=0)
        ax.fill_between(env.x, lo, hi, color="C0", alpha=0.4, step="mid",
                        label=f"{ensemble.sampler} ensemble 5-95 % (n={len(ensemble)})")
        ax.plot(env.x, med, color="C0", lw=1, drawstyle="steps-mid", label="ensemble median")
        shown = min(3, len(ensemble))
        for k in range(shown):
            ax.plot(env.x, C[k], color="C1", lw=0.5, alpha=0.7, drawstyle="steps-mid",
                    label=f"{shown} single network{'s' if shown > 1 else ''}" if k == 0 else None)
    ax.set_xlabel("x (bead diameters)")
    ax.set_ylabel(f"C / <C>  (row z = {env.z})")
    ax.legend(loc="best", fontsize=8)
    if label:
        ax.set_title(label)
    return ax
