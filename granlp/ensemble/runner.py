"""The ensemble runner: N networks of any sampler on any executor, observables streamed.

Design
------
- **Streams.**  Network ``k`` is drawn from child ``k`` of
  ``SeedSequence(seed).spawn`` (:meth:`granlp.samplers.Sampler.sample` with
  ``start``), so it depends only on ``(seed, k)``.
- **Chunks.**  The ``count`` networks are cut into chunks of ``chunk_size``
  consecutive indices; ``chunk_size`` depends only on ``count`` (never on the
  number of workers).  A worker draws its chunk, accumulates the observables
  network by network (a sub-batch of at most ``batch`` networks is in memory at a
  time) into group ``chunk % groups``, and sends back that one group's state — the
  networks never travel.
- **Order.**  Chunk states are merged in chunk order (later chunks that finish
  early wait, small, in memory), so the floating-point sums, and hence every
  estimate, are bit for bit the same on 1, 2 or 100 workers and after any number
  of interruptions.
- **Checkpoints.**  Every ``checkpoint_every`` seconds, at the end, and on any
  exception (``KeyboardInterrupt``, a worker's error), the merged state and the
  out-of-order results are written atomically (:mod:`granlp.ensemble.checkpoint`).
  ``resume=True`` reloads it, checks that it is the same run, and computes only the
  missing chunks: the final result is identical to an uninterrupted run.  A chain
  sampler's tuning (the uniform sampler's pilot) is kept too: the checkpoint is
  written during it (its chains and traces after a round, at most every
  ``checkpoint_every`` seconds) and always when it ends, so a resume continues the
  pilot after its last saved round, or does not run it again if it had finished.
- **More networks.**  A resume may also raise ``count`` (the checkpoint's chunk size
  is kept unless one is given): independent draws add chunks after the saved ones
  (the saved count a multiple of the chunk size), and the result is bit for bit a
  fresh run of the larger count with that chunk size; chains are continued (below).
- **Chains.**  A chain sampler (:class:`granlp.samplers.ChainSampler`, e.g. the
  uniform sampler) runs the same ``chains`` chains as its own ``run(count, seed)``:
  chain ``c`` from child ``c`` of the root, ``ceil(count / chains)`` stored
  networks each, the first ``count`` in chain order.  A tuning run of all chains
  together (the uniform sampler's adaptive pilot,
  :meth:`~granlp.samplers.uniform.UniformSampler.prepare`) comes first, each of its
  rounds one task per chain on the executor.  Each chain is then cut into
  segments (about ``chunk_size`` stored networks; the burn-in is cut too) at the
  steps where its kernel recomputes the forces anyway
  (:meth:`~granlp.samplers.uniform.UniformSampler.schedule`); a chunk is one
  segment of one chain, started from the state the previous segment returned, so a
  chain is continued, never rerun, and the cost of N networks is linear in N.
  A resume may raise ``count`` (both counts multiples of ``chains``): the chains
  are continued, the checkpoint's chunk size kept, and the segments of the new
  networks follow those of the run so far (the checkpoint keeps its counts), so
  the networks and the verdict are those of a fresh run of the larger count (its
  estimates equal to rounding: the jackknife groups are the chunks').
  Chunk ``k = j * chains + c`` is segment ``j`` of chain ``c``; results are merged
  in chunk order.  Hence the networks, every estimate and the one convergence
  verdict at the end (``EnsembleResult.diagnostics``, from the diagnosed
  quantities of all chains together) are bit for bit those of ``sampler.run(count,
  seed)`` and the same on any number of workers and after any interruption.  What
  the workers do change: only the wall time, and at most ``chains`` workers are
  busy at once (raise the sampler's ``chains`` to use more).
- **Executors.**  Default: a local :class:`concurrent.futures.ProcessPoolExecutor`
  (``workers=1``: in this process, no pool).  Any
  :class:`concurrent.futures.Executor` works, and so does a
  ``dask.distributed.Client`` (its ``get_executor(pure=False)`` is used).
"""

import copy
import math
import os
import pickle
import time
import warnings
from dataclasses import dataclass
from typing import Optional
from concurrent.futures import FIRST_COMPLETED, Executor, Future, ProcessPoolExecutor, wait

import numpy as np

from ..network import Networks
from ..diagnostics import ConvergenceWarning, convergence_verdict
from ..errors import InvalidParameterError
from ..samplers.base import Sampler, progress_bar, seed_sequence
from ..validation import check_int, check_real
from .checkpoint import CheckpointError, load_checkpoint, run_signature, save_checkpoint

__all__ = ["run_ensemble", "EnsembleResult", "default_chunk_size", "load_result", "run_chunk", "run_chain_chunk"]


def default_chunk_size(count, groups=20, sampler=None):
    """Networks per chunk, a function of ``count`` (and the groups) only, so that the
    result never depends on the workers.

    Parameters
    ----------
    count : int
        Networks of the run.
    groups : int
        Jackknife groups of the observables.
    sampler : Sampler, optional
        For a chain sampler: about 8 segments per chain, ``ceil(ceil(count / chains) / 8)``
        stored networks each.

    Returns
    -------
    int
        ``clip(count // (4 groups), 1, 64)`` for independent draws.
    """
    if getattr(sampler, "kind", None) == "chain":
        return max(1, -(-(-(-int(count) // sampler.chains)) // 8))
    return int(max(1, min(64, int(count) // (4 * int(groups)))))


def _chunks(count, chunk_size):
    n = math.ceil(count / chunk_size) if count else 0
    return [(k, k * chunk_size, min((k + 1) * chunk_size, count)) for k in range(n)]


def _sum_effort(total, effort):
    """Add per-chunk cost records: sums, except ``deepest_*``/``max_*`` (maxima)."""
    for key, v in effort.items():
        if key.startswith(("deepest", "max")):
            total[key] = max(total.get(key, v), v)
        else:
            total[key] = total.get(key, 0) + v
    return total


def run_chunk(sampler, templates, root_entropy, spawn_key, k, start, stop, batch=16):
    """Draw networks ``start .. stop-1`` and accumulate them (runs in a worker).

    Returns
    -------
    dict
        ``chunk``, ``n``, ``states`` (``{name: (group, state, geometry, law)}``),
        ``effort`` (summed per-network cost records plus ``seconds``).

    Parameters
    ----------
    sampler : Sampler
        The sampler.
    templates : dict of str -> Observable
        Empty observables.
    root_entropy, spawn_key
        The run's root ``SeedSequence``.
    k : int
        Chunk number.
    start, stop : int
        Networks ``start .. stop-1``.
    batch : int
        Networks accumulated at a time.
    """
    t0 = time.perf_counter()
    root = np.random.SeedSequence(root_entropy, spawn_key=tuple(spawn_key))
    obs = {name: o.empty_copy() for name, o in templates.items()}
    effort = {}
    buf = []
    n = 0

    def flush():
        if not buf:
            return
        nets = buf[0] if len(buf) == 1 else Networks.concatenate(buf)
        for o in obs.values():
            o.accumulate(nets, group=k)
        for key, v in nets.effort.items():
            v = np.asarray(v)
            if v.dtype.kind in "iufb" and v.ndim == 1 and len(v):
                _sum_effort(effort, {key: (v.max() if key.startswith(("deepest", "max")) else v.sum()).item()})
        buf.clear()

    for net in sampler.sample(stop - start, root, start=start):
        buf.append(net)
        n += 1
        if len(buf) >= batch:
            flush()
    flush()
    effort["seconds"] = time.perf_counter() - t0
    states = {}
    for name, o in obs.items():
        g = k % o.groups
        states[name] = (g, o.group_state(g), o.geometry, o.law) if o.state is not None else None
    return {"chunk": k, "n": n, "states": states, "effort": effort}


@dataclass(eq=False, repr=False)
class EnsembleResult:
    """Observables of a finished (or partial) ensemble.

    Parameters
    ----------
    observables, count, requested, seed, chunk_size, signature, effort, elapsed, diagnostics
        The attributes below.

    Attributes
    ----------
    observables : dict of str -> Observable
    count : int
        Networks accumulated.
    requested : int
        Networks asked for (``count < requested`` for a partial result).
    seed : dict
        ``{"entropy": ..., "spawn_key": [...]}`` of the root ``SeedSequence``.
    chunk_size : int
    signature : dict
        The run's description (see :func:`granlp.ensemble.checkpoint.run_signature`).
    effort : dict
        Per-network cost records of the sampler summed over the networks (maxima for
        ``deepest_*``/``max_*`` keys), and ``seconds`` of worker time.
    elapsed : float
        Wall-clock seconds of the run (summed over resumed sessions).
    diagnostics : dict or None
        For a chain sampler: the convergence diagnostics of the run's chains
        (:meth:`granlp.samplers.ChainSampler.diagnose`); None otherwise.
    pilot_sweeps : int or None
        For a checkpoint written during a chain sampler's pilot: the sweeps per
        chain it has run so far; None otherwise.
    """

    observables: dict
    count: int
    requested: int
    seed: dict
    chunk_size: int
    signature: dict
    effort: dict
    elapsed: float
    diagnostics: Optional[dict] = None
    pilot_sweeps: Optional[int] = None

    def __getitem__(self, name):
        return self.observables[name]

    @property
    def complete(self):
        """True when every requested network has been accumulated (bool)."""
        return self.count == self.requested

    def verdict(self):
        """The chains' convergence in one readable line, or None for independent draws.

        Returns
        -------
        str or None
            :func:`granlp.diagnostics.convergence_verdict` of :attr:`diagnostics`.
        """
        if self.diagnostics is None:
            return None
        return convergence_verdict(self.diagnostics, label=f"{self.signature.get('sampler')} chains")

    def warn(self):
        """Issue one :class:`~granlp.ConvergenceWarning` (message: :meth:`verdict`) unless converged."""
        if self.diagnostics is not None and self.diagnostics.get("converged") is False:
            warnings.warn(self.verdict(), ConvergenceWarning, stacklevel=3)

    def cost_per_network(self):
        """Worker seconds per network (drawing, checking and accumulating).

        Returns
        -------
        float
            Wall-clock seconds per network.
        """
        return self.effort.get("seconds", float("nan")) / max(self.count, 1)

    def summary(self, tail_window=(1.5, None), beta_at=(1.0, 3.0)):
        """Headline numbers of the observables present (a dict of floats and strings).

        ``alpha`` (tail fit of eq. 10 on ``tail_window``), ``sigma_f`` (over the
        ``f`` observable's depth range), ``beta(f)`` at ``beta_at``, ``K`` (eq. 14:
        one-parameter fit on the bottom half for a slab, two-parameter on the
        interior for a heap), ``coulomb_fraction`` (contacts at the Coulomb limit),
        ``kappa`` (overload loss per layer), ``dip`` (heap
        centre minus shoulder).  Each with its jackknife error.

        Parameters
        ----------
        tail_window : (float, float or None)
            Window of the tail fit of ``P(f)``.
        beta_at : sequence of float
            Values of ``f`` at which ``<beta>`` is reported.

        Returns
        -------
        dict
            Name -> float or str (each estimate with its ``_err``).
        """
        out = {"networks": self.count, "sampler": self.signature.get("sampler"),
               "mu": self.signature["problem"]["mu"], "bias": self.signature["problem"]["bias"],
               "geometry": f"{self.signature['problem']['geometry']} {tuple(self.signature['problem']['shape'])}",
               "cost_per_network_s": self.cost_per_network()}
        if self.pilot_sweeps is not None:
            out["pilot_sweeps_so_far"] = self.pilot_sweeps
        o = self.observables
        for name, obs in o.items():
            if obs.n_networks == 0:
                continue
            kind = type(obs).__name__
            if kind == "ChargeDistribution":
                fit = obs.tail_fit(window=tail_window)
                out.update(alpha=fit.alpha, alpha_err=fit.alpha_err, alpha_window=list(fit.window),
                           alpha_chi2_dof=fit.chi2_dof, c=fit.c)
                s = obs.sigma_f()
                out.update(sigma_f=s.value, sigma_f_err=s.error)
            elif kind == "CollectionProfile":
                for f in beta_at:
                    b = obs.at(f)
                    out[f"beta({f:g})"] = float(b.value)
                    out[f"beta({f:g})_err"] = float(b.error)
                    out[f"beta({f:g})_beads"] = int(obs.state["count"].sum(axis=0)[np.searchsorted(obs.edges, f, side="right") - 1])
            elif kind == "StressField":
                if obs.geometry.kind == "slab":
                    fit = obs.constitutive_fit("bottom-half", terms=("K",))
                else:
                    fit = obs.constitutive_fit("interior", terms=("K", "lambda"))
                for t, e in fit.coef.items():
                    out[t] = float(e.value)
                    out[f"{t}_err"] = float(e.error)
            elif kind == "OverloadResponse":
                k = obs.kappa()
                out.update(kappa=k.value, kappa_err=k.error, kappa_window=list(obs.default_window()))
            elif kind == "HeapBaseCharge":
                d = obs.dip()
                out.update(dip=d.value, dip_err=d.error)
            elif kind == "ContactStatus":
                fr = obs.fraction_at_limit()
                out.update(coulomb_fraction=fr.value, coulomb_fraction_err=fr.error)
            elif kind == "ChargeFluctuations" and "sigma_f" not in out:
                s = obs.sigma_range()
                out.update(sigma_f=s.value, sigma_f_err=s.error)
        return out

    def save(self, path):
        """Write the result (the checkpoint format, :mod:`granlp.ensemble.checkpoint`; no pickle).

        Parameters
        ----------
        path : str or path
            The result file (``.npz``, written atomically).

        Returns
        -------
        str
            The path written.
        """
        data = _checkpoint_data(self.signature, self.observables, len(_chunks(self.count, self.chunk_size)), {},
                                self.effort, self.elapsed, self.count, diagnostics=self.diagnostics)
        return save_checkpoint(path, data)

    def __repr__(self):
        return f"<EnsembleResult {self.count}/{self.requested} networks, observables {list(self.observables)}>"


def _checkpoint_data(signature, observables, merged, pending, effort, elapsed, networks=None, chains=None,
                     diagnostics=None):
    data = {"kind": "granlp-ensemble", "signature": signature, "observables": observables,
            "merged": merged, "pending": pending, "effort": effort, "elapsed": elapsed}
    if networks is not None:
        data["networks"] = networks
    if chains is not None:
        data["chains"] = chains
    if diagnostics is not None:
        data["diagnostics"] = diagnostics
    return data


def _result_from_data(data):
    sig = data["signature"]
    cs = sig["chunk_size"]
    n = data.get("networks", min(data["merged"] * cs, sig["count"]))
    tuning = (data.get("chains") or {}).get("tuning")
    pilot = tuning["sweeps"] if tuning is not None and tuning.get("tuned") is None and n == 0 else None
    return EnsembleResult(data["observables"], n, sig["count"], sig["seed"], cs, sig, data["effort"], data["elapsed"],
                          diagnostics=data.get("diagnostics"), pilot_sweeps=pilot)


def load_result(path):
    """Read a result (or checkpoint) file; a checkpoint gives the merged part so far.

    Parameters
    ----------
    path : str or path
        A result or checkpoint written by :meth:`EnsembleResult.save` or :func:`run_ensemble`.

    Returns
    -------
    EnsembleResult
    """
    return _result_from_data(load_checkpoint(path))


def _normalise_observables(observables):
    if isinstance(observables, dict):
        obs = dict(observables)
    else:
        obs = {}
        for o in observables:
            if o.name in obs:
                raise ValueError(f"two observables named {o.name!r}: pass a dict to name them")
            obs[o.name] = o
    for name, o in obs.items():
        if o.n_networks:
            raise ValueError(f"observable {name!r} is not empty: the runner fills fresh observables")
    return obs


class _InlineExecutor(Executor):
    """Runs each submitted call at once in this process (``workers=1``): the runner's
    loop is then the same as with a pool."""

    def submit(self, fn, /, *args, **kwargs):
        fut = Future()
        try:
            fut.set_result(fn(*args, **kwargs))
        except BaseException as e:  # re-raised by fut.result() in the runner's loop
            fut.set_exception(e)
        return fut


def _as_executor(executor):
    if executor is None or isinstance(executor, Executor):
        return executor
    if hasattr(executor, "get_executor"):  # dask.distributed.Client
        return executor.get_executor(pure=False)
    raise TypeError("executor must be a concurrent.futures.Executor or a dask.distributed.Client")


def _run_options(workers, max_in_flight, batch, checkpoint_every):
    """The pool and checkpoint options of :func:`run_ensemble`, checked."""
    return (check_int("workers", workers, 1, allow_none=True),
            check_int("max_in_flight", max_in_flight, 1, allow_none=True),
            check_int("batch", batch, 1), check_real("checkpoint_every", checkpoint_every, 0.0))


def _chunking(sampler, count, templates, chunk_size):
    """``count`` and ``chunk_size`` checked; the chunk size by default from the observables' groups."""
    if not isinstance(sampler, Sampler):
        raise TypeError("sampler must be a granlp Sampler")
    count = check_int("count", count, 1)
    groups = {o.groups for o in templates.values()} or {20}
    chunk_size = check_int("chunk_size", chunk_size, 1, allow_none=True)
    if chunk_size is None:
        chunk_size = default_chunk_size(count, min(groups), sampler)
    return count, chunk_size


def _start(plan, executor, workers, make_book):
    """Executor, tuning and book of a run: ``(own pool or None, executor or None, workers, book)``.

    A local pool is made when none is given, more than one worker is allowed and more
    than one task can run at once: for the plan's tuning (a chain sampler's pilot, one
    task per chain) before it, otherwise for the chunks left once the book is open
    (none when a resumed run has one chunk left).  The pool is shut if this fails.
    """
    ex = _as_executor(executor)
    nworkers = workers if workers is not None else (getattr(ex, "_max_workers", None) or os.cpu_count() or 1)
    local = workers or os.cpu_count() or 1  # processes of a local pool
    many = ex is None and local > 1
    if many or isinstance(ex, ProcessPoolExecutor):
        _check_picklable(plan.sampler)
    own_pool = ProcessPoolExecutor(max_workers=local) if many and plan.tuning_width() > 1 else None
    try:
        plan.prepare(own_pool or ex)
        book = make_book()
        if many and own_pool is None and plan.parallel(book) > 1:
            own_pool = ProcessPoolExecutor(max_workers=local)
    except BaseException:
        if own_pool is not None:
            own_pool.shutdown(wait=False, cancel_futures=True)
        raise
    return own_pool, own_pool or ex, nworkers, book


def _check_picklable(sampler):
    """Refuse, in one line, a sampler that cannot be sent to worker processes."""
    try:
        pickle.dumps(sampler)
    except Exception as e:  # pickle raises several kinds (PicklingError, AttributeError, TypeError)
        raise InvalidParameterError(f"the sampler cannot be sent to worker processes ({type(e).__name__}: {e}); "
                                    "run it with workers=1 (--workers 1), or make it picklable") from None


def run_ensemble(sampler, observables, count, seed=None, *, executor=None, workers=None, chunk_size=None,
                 checkpoint=None, checkpoint_every=60.0, resume=False, progress=True, max_in_flight=None,
                 batch=16, _stop_after=None):
    """Run ``count`` networks of ``sampler`` and accumulate ``observables``.

    Parameters
    ----------
    sampler : granlp.samplers.Sampler
        Any sampler, independent-draw or chain (it must be picklable to run in
        other processes).
    observables : dict of str -> Observable, or list of Observable
        Fresh (empty) observables; they are used as templates and not modified.
    count : int
        Number of networks.
    seed : int, sequence of int, SeedSequence or None
        Root of the streams (None: fresh entropy, recorded in the result).  With
        ``resume=True`` the checkpoint's seed is used and ``seed`` must be None or
        equal to it.
    executor : concurrent.futures.Executor or dask.distributed.Client, optional
        Where chunks run.  Default: a local process pool of ``workers`` processes
        (``workers=1``: in this process).  A given executor is not shut down.
    workers : int, optional
        Size of the default pool, at least 1 (default ``os.cpu_count()``).  Does not change the
        result (module docstring, "Chains", for what it changes for chains).
    chunk_size : int, optional
        Networks per chunk (default :func:`default_chunk_size`, a function of
        ``count`` only; for a chain sampler: stored networks per segment of a
        chain, approximately).  Part of the run's identity: a resume must use the same.
    checkpoint : path, optional
        Checkpoint file, written every ``checkpoint_every`` seconds (0: after every
        chunk), at the end and on interruption.
    checkpoint_every : float
        Seconds between checkpoints.
    resume : bool
        Continue from ``checkpoint`` (if it exists; else start afresh).  ``count``
        may be larger than the checkpoint's (module docstring, "More networks"):
        the run is continued to it.
    progress : bool
        tqdm progress bar (networks; sweeps for chains), shown after 2 s.
    max_in_flight : int, optional
        Chunks submitted ahead (default ``2 x workers``), at least 1.
    batch : int
        Networks held in memory at once in a worker, at least 1.
    _stop_after : int, optional
        Testing aid: interrupt (``KeyboardInterrupt``) after this many chunks.

    Returns
    -------
    EnsembleResult
        For a chain sampler, ``diagnostics`` holds the one convergence verdict of
        the run's chains.

    Raises
    ------
    CheckpointError
        When resuming from a checkpoint of another run.
    InvalidParameterError
        ``count``, ``chunk_size``, ``workers``, ``max_in_flight``, ``batch`` or
        ``checkpoint_every`` out of range (one line naming it).

    Warns
    -----
    ConvergenceWarning
        Once, at the end, when a chain sampler's chains have not converged.
    """
    workers, max_in_flight, batch, checkpoint_every = _run_options(workers, max_in_flight, batch, checkpoint_every)
    templates = _normalise_observables(observables)
    count, chunk = _chunking(sampler, count, templates, chunk_size)
    state, root = _open(checkpoint, resume, seed)
    seed_rec = {"entropy": int(root.entropy), "spawn_key": [int(x) for x in root.spawn_key]}
    signature = _identity(sampler, templates, count, seed_rec, chunk, chunk_size, state, checkpoint)
    plan = (_ChainPlan if sampler.kind == "chain" else _DrawPlan)(sampler, templates, count, signature["chunk_size"],
                                                                  root, batch, progress)
    t_start = time.perf_counter()
    _tuning_checkpoints(plan, state, checkpoint, checkpoint_every, signature, templates, t_start)
    own_pool, ex, nworkers, book = _start(plan, executor, workers,
                                          lambda: _Book(signature, templates, plan, state, checkpoint, t_start))
    bar = progress_bar(progress, total=plan.total, initial=book.done_amount(), unit=plan.unit,
                       desc=f"{sampler.name} ensemble", smoothing=0.05)
    limit = 1 if ex is None else (max_in_flight or max(2 * int(nworkers), 2))
    run_on = _InlineExecutor() if ex is None else ex
    last_ck, finished, inflight = time.monotonic(), 0, {}
    try:
        while True:
            for k in plan.ready(book, inflight.values())[:max(limit - len(inflight), 0)]:
                inflight[plan.submit(run_on, k, book)] = k
            if not inflight:
                break
            done, _ = wait(set(inflight), return_when=FIRST_COMPLETED)
            for fut in done:
                del inflight[fut]
                res = fut.result()
                book.absorb(res)
                finished += 1
                if bar is not None:
                    bar.update(plan.amount(res))
            if checkpoint is not None and time.monotonic() - last_ck >= checkpoint_every:
                book.save()
                last_ck = time.monotonic()
            if _stop_after is not None and finished >= _stop_after:
                raise KeyboardInterrupt("stopped on request (_stop_after)")
    except BaseException:
        # keep every chunk that did finish, then save
        for fut in list(inflight):
            if fut.done() and not fut.cancelled() and fut.exception() is None:
                book.absorb(fut.result())
        book.save()
        if own_pool is not None:
            own_pool.shutdown(wait=False, cancel_futures=True)
            own_pool = None
        raise
    finally:
        if bar is not None:
            bar.close()
        if own_pool is not None:
            own_pool.shutdown(wait=True)
    book.save()
    res = book.result()
    res.warn()
    return res


def _identity(sampler, templates, count, seed_rec, chunk_size, given_chunk, state, checkpoint):
    """The run's signature, checked against the checkpoint ``state`` (if any).

    A run may be resumed with a larger ``count``, the checkpoint's chunk size kept
    unless one is given: a chain sampler's chains are continued (both counts
    multiples of its chains); independent draws add chunks (the saved count a
    multiple of the chunk size).  Anything else that differs is refused
    (:class:`CheckpointError`).
    """
    sig = run_signature(sampler, templates, count, seed_rec, chunk_size)
    old = None if state is None else state["signature"]
    if old is None or old.get("count") == count:
        _check_signature(state, sig, checkpoint)
        return sig
    if given_chunk is None:
        sig = run_signature(sampler, templates, count, seed_rec, old.get("chunk_size", chunk_size))
    _check_signature(state, dict(sig, count=old["count"]), checkpoint)
    n, cs = old["count"], sig["chunk_size"]
    if sampler.kind == "chain":
        m = sampler.chains
        ok, need = count % m == 0 and n % m == 0, f"both counts multiples of its {m} chains"
    else:
        ok, need = n % cs == 0, f"the saved count a multiple of its chunk size {cs}"
    if count < n or not ok:
        raise CheckpointError(f"{checkpoint}: holds a run of {n} networks; a resume continues it to a larger count "
                              f"only, {need} (not {count})")
    return sig


def _check_signature(state, signature, checkpoint):
    """Refuse a checkpoint of another run (:class:`CheckpointError` naming the fields that differ)."""
    if state is not None and state["signature"] != signature:
        diff = [k for k in signature if signature[k] != state["signature"].get(k)]
        raise CheckpointError(f"{checkpoint}: belongs to a different run (differs in {', '.join(diff)}); "
                              "resume with the arguments of that run, or remove the file to start afresh")


def _tuning_checkpoints(plan, state, path, every, signature, templates, t_start):
    """Give the plan the tuning saved in ``state`` and, with a checkpoint, a writer of its progress.

    The plan calls the writer (``plan.on_tuning``) as its tuning (a chain sampler's
    pilot) advances: a checkpoint that holds no network yet, no more often than
    ``every`` seconds, and always at the end of the tuning.  A checkpoint that already
    holds segments is never overwritten by one of the tuning.
    """
    if state is not None:
        plan.restore_tuning(state.get("chains"), state["signature"]["count"])
    if path is None or (state is not None and (state["merged"] or state["pending"])):
        return
    elapsed0 = (state or {}).get("elapsed", 0.0)
    last = [time.monotonic()]

    def save(finished):
        if finished or time.monotonic() - last[0] >= every:
            acc = {name: o.empty_copy() for name, o in templates.items()}
            save_checkpoint(path, _checkpoint_data(signature, acc, 0, {}, {}, elapsed0 + time.perf_counter() - t_start,
                                                   0, plan.record()))
            last[0] = time.monotonic()
    plan.on_tuning = save


def _open(checkpoint, resume, seed):
    """The checkpoint to resume from (or None) and the run's root SeedSequence."""
    if not (resume and checkpoint is not None and os.path.exists(checkpoint)):
        return None, seed_sequence(seed)
    state = load_checkpoint(checkpoint)
    sig_seed = state["signature"]["seed"]
    if seed is not None:
        ss = seed_sequence(seed)
        if {"entropy": int(ss.entropy), "spawn_key": list(ss.spawn_key)} != sig_seed:
            raise CheckpointError(f"{checkpoint}: the checkpoint was run with seed {sig_seed}, not {seed!r}")
    return state, np.random.SeedSequence(sig_seed["entropy"], spawn_key=tuple(sig_seed["spawn_key"]))


class _Book:
    """The state of a run: merged observables (chunk order), out-of-order results, checkpoints."""

    def __init__(self, signature, templates, plan, state, checkpoint, t_start):
        self.signature, self.plan, self.path = signature, plan, checkpoint
        self.t_start = t_start
        if state is not None:  # checked by run_ensemble (:func:`_identity`)
            self.acc, self.merged, self.pending = state["observables"], state["merged"], state["pending"]
            self.effort, self.elapsed0 = state["effort"], state["elapsed"]
            self.networks = state.get("networks", min(self.merged * signature["chunk_size"], signature["count"]))
            plan.restore(state.get("chains"))
        else:
            self.acc = {name: o.empty_copy() for name, o in templates.items()}
            self.merged, self.pending, self.effort, self.elapsed0, self.networks = 0, {}, {}, 0.0, 0
        for res in self.pending.values():
            plan.note(res)

    def elapsed(self):
        return self.elapsed0 + time.perf_counter() - self.t_start

    def done_amount(self):
        """Progress already made (merged and pending chunks), in the plan's unit."""
        return sum(self.plan.amount_of(k) for k in range(self.merged)) + sum(map(self.plan.amount, self.pending.values()))

    def absorb(self, res):
        """Keep a finished chunk's result; merge every result that is next in chunk order."""
        self.plan.note(res)
        self.pending[res["chunk"]] = res
        while self.merged in self.pending:
            r = self.pending.pop(self.merged)
            for name, st in r["states"].items():
                if st is not None:
                    g, s, geom, law = st
                    self.acc[name].add_group_state(g, s, geom, law)
            _sum_effort(self.effort, r["effort"])
            self.networks += r["n"]
            self.merged += 1

    def save(self):
        if self.path is not None:
            diag = self.plan.verdict() if self.merged == self.plan.n_chunks else None
            save_checkpoint(self.path, _checkpoint_data(self.signature, self.acc, self.merged, self.pending, self.effort,
                                                        self.elapsed(), self.networks, self.plan.record(), diag))

    def result(self):
        count = self.signature["count"]
        return EnsembleResult(self.acc, count, count, self.signature["seed"], self.signature["chunk_size"],
                              self.signature, self.effort, self.elapsed(), diagnostics=self.plan.verdict())


class _DrawPlan:
    """Independent draws: chunk ``k`` is networks ``k * chunk_size ..``, all chunks independent."""

    unit = "net"
    on_tuning = None

    def restore_tuning(self, record, count_before):
        """Nothing to restore: independent draws need no tuning."""

    def __init__(self, sampler, templates, count, chunk_size, root, batch, progress=False):
        self.sampler, self.templates, self.root, self.batch = sampler, templates, root, batch
        self.chunks = _chunks(count, chunk_size)
        self.total = count
        self.n_chunks = len(self.chunks)

    def tuning_width(self):
        """Tasks the tuning runs at once: none for independent draws."""
        return 0

    def prepare(self, executor=None):
        """Nothing to tune for independent draws."""

    def parallel(self, book):
        return len([c for c in self.chunks if c[0] >= book.merged and c[0] not in book.pending])

    def ready(self, book, running):
        running = set(running)
        return [c[0] for c in self.chunks if c[0] >= book.merged and c[0] not in book.pending and c[0] not in running]

    def submit(self, ex, k, book):
        _, start, stop = self.chunks[k]
        return ex.submit(run_chunk, self.sampler, self.templates, self.root.entropy, tuple(self.root.spawn_key),
                         k, start, stop, self.batch)

    def amount(self, res):
        return res["n"]

    def amount_of(self, k):
        return self.chunks[k][2] - self.chunks[k][1]

    def note(self, res):
        pass

    def restore(self, record):
        pass

    def record(self):
        return None

    def verdict(self):
        return None


class _ChainPlan:
    """Chains (module docstring, "Chains"): chunk ``k = j * chains + c`` is segment ``j`` of chain ``c``.

    Segment ``j`` of a chain starts from the state that segment ``j - 1`` returned,
    so a chain's segments run one after the other (on any worker) and different
    chains in parallel.
    """

    unit = "sweep"

    def __init__(self, sampler, templates, count, chunk_size, root, batch, progress=False):
        self.sampler, self.templates, self.batch = sampler, templates, batch
        m = sampler.chains
        self.per = -(-count // m)
        self.count = count
        _, self.kids = sampler.chain_seeds(root)
        self.progress = progress
        self.chunk_size = chunk_size
        self.plan = None
        self.tuning = None  # the sampler's record of its tuning (prepare's ``save``)
        self.counts = [count]  # the counts of the run, one more each time a resume grew it
        self.on_tuning = None  # called with True when the tuning has finished, False after other progress
        self.chains, self.traces = {}, {}

    def tuning_width(self):
        """Tasks the tuning runs at once: one per chain for an adaptive pilot, else none."""
        return self.sampler.chains if getattr(self.sampler, "adaptive", False) else 0

    def prepare(self, executor=None):
        """Run the sampler's tuning (the adaptive pilot, all chains together, before the segments) and plan them."""
        sampler, m, kids = self.sampler, self.sampler.chains, self.kids
        step = 0
        if getattr(sampler, "adaptive", False):
            kids = [sampler.start_chain(ss) for ss in kids]

            def keep(rec):
                self.tuning = rec
                if self.on_tuning is not None:
                    self.on_tuning(rec.get("tuned") is not None)
            sampler.prepare(kids, progress=self.progress, executor=executor, saved=self.tuning, save=keep)
            step = kids[0]["step"]
        # the segments of each count the run had, one after the other (module docstring, "Chains")
        self.plan, before = [], 0
        for count in self.counts:
            per = -(-count // m) - before
            seg = sampler.schedule(step, per, pieces=-(-per // self.chunk_size))
            self.plan += seg
            step += sum(nb + nk * sampler.thin for nb, nk in seg)
            before += per
        self.sweep = max(sampler.problem.n_beads, 1)
        self.total = m * sum(nb + nk * sampler.thin for nb, nk in self.plan) / self.sweep
        self.n_chunks = m * len(self.plan)
        self.chains = {c: (0, kids[c]) for c in range(m)}  # chain -> (segments done, state or SeedSequence)
        self.traces = {}  # (chain, segment) -> traces of its stored networks

    def parallel(self, book):
        return sum(1 for done, _ in self.chains.values() if done < len(self.plan))

    def ready(self, book, running):
        running = set(running)
        m = len(self.chains)
        ks = [done * m + c for c, (done, _) in self.chains.items() if done < len(self.plan)]
        return sorted(k for k in ks if k not in running)

    def submit(self, ex, k, book):
        m = len(self.chains)
        j, c = divmod(k, m)
        nb, nk = self.plan[j]
        offset = sum(n for _, n in self.plan[:j])
        take = min(nk, max(self.count - c * self.per - offset, 0))
        return ex.submit(run_chain_chunk, self.sampler, self.templates, self.chains[c][1], k, c, nb, nk, take,
                         self.batch)

    def amount(self, res):
        return res["steps"] / self.sweep

    def amount_of(self, k):
        nb, nk = self.plan[k // len(self.chains)]
        return (nb + nk * self.sampler.thin) / self.sweep

    def note(self, res):
        j, c = divmod(res["chunk"], len(self.chains))
        if j + 1 > self.chains[c][0]:
            self.chains[c] = (j + 1, res["state"])
        self.traces[(c, j)] = res["traces"]

    def restore_tuning(self, record, count_before):
        """Take the tuning and the counts from a checkpoint's chain record (before :meth:`prepare`).

        ``count_before`` is the checkpoint's count; a larger ``count`` of this plan
        continues its chains.
        """
        if record is not None and record.get("tuning") is not None:
            self.tuning = record["tuning"]
        self.counts = list((record or {}).get("counts") or [count_before])
        if self.counts[-1] != self.count:
            self.counts.append(self.count)

    def restore(self, record):
        if record is not None and record["chains"]:  # empty: saved during the tuning
            self.chains, self.traces = dict(record["chains"]), dict(record["traces"])

    def record(self):
        return {"chains": self.chains, "traces": self.traces, "tuning": self.tuning, "counts": self.counts}

    def verdict(self):
        """The run's one convergence verdict: the sampler's diagnostics of all chains' stored networks."""
        m = len(self.chains)
        segs = [j for j, (_, nk) in enumerate(self.plan) if nk]
        names = self.traces[(0, segs[0])].keys() if segs else ()
        traces = {n: np.stack([np.concatenate([self.traces[(c, j)][n] for j in segs]) for c in range(m)]) for n in names}
        cost = {}
        for _, st in self.chains.values():
            _sum_effort(cost, st["cost"])
        if not traces:
            return {"note": "no stored networks"}
        return self.sampler.diagnose(traces, cost, starts=[st["start"] for _, st in self.chains.values()])


def run_chain_chunk(sampler, templates, chain, k, c, n_burn, n_keep, take, batch=16):
    """Run one segment of chain ``c`` and accumulate its first ``take`` networks (runs in a worker).

    Parameters
    ----------
    sampler : granlp.samplers.ChainSampler
    templates : dict of str -> Observable
    chain : dict or numpy.random.SeedSequence
        The chain's state after its previous segment, or its SeedSequence for the first.
    k : int
        Chunk index (observables' group ``k % groups``).
    c : int
        Chain index.
    n_burn, n_keep : int
        Discarded steps, then stored networks.
    take : int
        Networks of the segment that belong to the run (the rest only enter the diagnostics).
    batch : int
        Networks accumulated at once.

    Returns
    -------
    dict
        ``chunk``, ``n`` (networks accumulated), ``states`` (observables, as
        :func:`run_chunk`), ``effort`` (``seconds``), ``steps``, ``state`` (the
        chain's state after the segment) and ``traces`` (the sampler's diagnosed
        quantities of the ``n_keep`` stored networks).
    """
    t0 = time.perf_counter()
    state = sampler.start_chain(chain) if isinstance(chain, np.random.SeedSequence) else copy.deepcopy(chain)
    _, nets = sampler.segment(state, n_burn, n_keep, chain=c)
    obs = {name: o.empty_copy() for name, o in templates.items()}
    traces = sampler.traces(nets) if nets is not None else {}
    for a in range(0, take, batch):
        part = nets[a:min(a + batch, take)]
        for o in obs.values():
            o.accumulate(part, group=k)
    states = {}
    for name, o in obs.items():
        g = k % o.groups
        states[name] = (g, o.group_state(g), o.geometry, o.law) if o.state is not None else None
    return {"chunk": k, "n": take, "states": states, "effort": {"seconds": time.perf_counter() - t0},
            "steps": n_burn + n_keep * sampler.thin, "state": state, "traces": traces}
