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
  missing chunks: the final result is identical to an uninterrupted run.
- **Executors.**  Default: a local :class:`concurrent.futures.ProcessPoolExecutor`
  (``workers=1``: in this process, no pool).  Any
  :class:`concurrent.futures.Executor` works, and so does a
  ``dask.distributed.Client`` (its ``get_executor(pure=False)`` is used).
"""

import math
import os
import time
from concurrent.futures import FIRST_COMPLETED, Executor, Future, ProcessPoolExecutor, wait

import numpy as np

from ..network import Networks
from ..samplers.base import Sampler, seed_sequence
from .checkpoint import CheckpointError, load_checkpoint, run_signature, save_checkpoint

__all__ = ["run_ensemble", "EnsembleResult", "default_chunk_size", "load_result", "run_chunk"]


def default_chunk_size(count, groups=20):
    """Networks per chunk: ``clip(count // (4 groups), 1, 64)`` — a function of
    ``count`` (and the groups) only, so that the result never depends on the workers."""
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


class EnsembleResult:
    """Observables of a finished (or partial) ensemble.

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
    """

    def __init__(self, observables, count, requested, seed, chunk_size, signature, effort, elapsed):
        self.observables = observables
        self.count = count
        self.requested = requested
        self.seed = seed
        self.chunk_size = chunk_size
        self.signature = signature
        self.effort = effort
        self.elapsed = elapsed

    def __getitem__(self, name):
        return self.observables[name]

    @property
    def complete(self):
        return self.count == self.requested

    def cost_per_network(self):
        """Worker seconds per network (drawing, checking and accumulating)."""
        return self.effort.get("seconds", float("nan")) / max(self.count, 1)

    def summary(self, tail_window=(1.5, None), beta_at=(1.0, 3.0)):
        """Headline numbers of the observables present (a dict of floats and strings).

        ``alpha`` (tail fit of eq. 10 on ``tail_window``), ``sigma_f`` (over the
        ``f`` observable's depth range), ``beta(f)`` at ``beta_at``, ``K`` (eq. 14:
        one-parameter fit on the bottom half for a slab, two-parameter on the
        interior for a heap), ``coulomb_fraction`` (contacts at the Coulomb limit),
        ``kappa`` (overload loss per layer), ``dip`` (heap
        centre minus shoulder).  Each with its jackknife error.
        """
        out = {"networks": self.count, "sampler": self.signature.get("sampler"),
               "mu": self.signature["problem"]["mu"], "bias": self.signature["problem"]["bias"],
               "geometry": f"{self.signature['problem']['geometry']} {tuple(self.signature['problem']['shape'])}",
               "cost_per_network_s": self.cost_per_network()}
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
        """Write the result (the checkpoint format, :mod:`granlp.ensemble.checkpoint`; no pickle)."""
        return save_checkpoint(path, _checkpoint_data(self.signature, self.observables, len(_chunks(self.count, self.chunk_size)),
                                                      {}, self.effort, self.elapsed))

    def __repr__(self):
        return f"<EnsembleResult {self.count}/{self.requested} networks, observables {list(self.observables)}>"


def _checkpoint_data(signature, observables, merged, pending, effort, elapsed):
    return {"kind": "granlp-ensemble", "signature": signature, "observables": observables,
            "merged": merged, "pending": pending, "effort": effort, "elapsed": elapsed}


def _result_from_data(data):
    sig = data["signature"]
    cs = sig["chunk_size"]
    n = min(data["merged"] * cs, sig["count"])
    return EnsembleResult(data["observables"], n, sig["count"], sig["seed"], cs, sig, data["effort"], data["elapsed"])


def load_result(path):
    """Read a result (or checkpoint) file; a checkpoint gives the merged part so far."""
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


def run_ensemble(sampler, observables, count, seed=None, *, executor=None, workers=None, chunk_size=None,
                 checkpoint=None, checkpoint_every=60.0, resume=False, progress=True, max_in_flight=None,
                 batch=16, _stop_after=None):
    """Run ``count`` networks of ``sampler`` and accumulate ``observables``.

    Parameters
    ----------
    sampler : granlp.samplers.Sampler
        Any sampler (it must be picklable to run in other processes).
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
        Size of the default pool (default ``os.cpu_count()``).  Does not change the
        result.
    chunk_size : int, optional
        Networks per chunk (default :func:`default_chunk_size`, a function of
        ``count`` only).  Part of the run's identity: a resume must use the same.
    checkpoint : path, optional
        Checkpoint file, written every ``checkpoint_every`` seconds (0: after every
        chunk), at the end and on interruption.
    resume : bool
        Continue from ``checkpoint`` (if it exists; else start afresh).
    progress : bool
        tqdm progress bar in networks.
    max_in_flight : int, optional
        Chunks submitted ahead (default ``2 x workers``).
    batch : int
        Networks held in memory at once in a worker.

    Returns
    -------
    EnsembleResult

    Raises
    ------
    CheckpointError
        When resuming from a checkpoint of another run.
    """
    if not isinstance(sampler, Sampler):
        raise TypeError("sampler must be a granlp Sampler")
    count = int(count)
    if count < 1:
        raise ValueError("count must be >= 1")
    templates = _normalise_observables(observables)
    groups = {o.groups for o in templates.values()} or {20}
    chunk_size = default_chunk_size(count, min(groups)) if chunk_size is None else int(chunk_size)
    if chunk_size < 1:
        raise ValueError("chunk_size must be >= 1")

    state = None
    if resume and checkpoint is not None and os.path.exists(checkpoint):
        state = load_checkpoint(checkpoint)
        sig_seed = state["signature"]["seed"]
        if seed is not None:
            ss = seed_sequence(seed)
            if {"entropy": int(ss.entropy), "spawn_key": list(ss.spawn_key)} != sig_seed:
                raise CheckpointError(f"{checkpoint}: the checkpoint was run with seed {sig_seed}, not {seed!r}")
        root = np.random.SeedSequence(sig_seed["entropy"], spawn_key=tuple(sig_seed["spawn_key"]))
    else:
        root = seed_sequence(seed)
    seed_rec = {"entropy": int(root.entropy), "spawn_key": [int(x) for x in root.spawn_key]}
    signature = run_signature(sampler, templates, count, seed_rec, chunk_size)

    if state is not None:
        if state["signature"] != signature:
            diff = [k for k in signature if signature[k] != state["signature"].get(k)]
            raise CheckpointError(f"{checkpoint}: belongs to a different run (differs in {', '.join(diff)})")
        acc, merged, pending = state["observables"], state["merged"], state["pending"]
        effort, elapsed0 = state["effort"], state["elapsed"]
    else:
        acc = {name: o.empty_copy() for name, o in templates.items()}
        merged, pending, effort, elapsed0 = 0, {}, {}, 0.0

    chunks = _chunks(count, chunk_size)
    todo = [c for c in chunks if c[0] >= merged and c[0] not in pending]
    t_start = time.perf_counter()

    def elapsed():
        return elapsed0 + time.perf_counter() - t_start

    def write_checkpoint():
        if checkpoint is not None:
            save_checkpoint(checkpoint, _checkpoint_data(signature, acc, merged, pending, effort, elapsed()))

    def absorb(res):
        nonlocal merged
        pending[res["chunk"]] = res
        while merged in pending:
            r = pending.pop(merged)
            for name, st in r["states"].items():
                if st is not None:
                    g, s, geom, law = st
                    acc[name].add_group_state(g, s, geom, law)
            _sum_effort(effort, r["effort"])
            merged += 1

    bar = None
    if progress:
        from tqdm.auto import tqdm

        done0 = sum(stop - start for k, start, stop in chunks if k < merged or k in pending)
        bar = tqdm(total=count, initial=done0, unit="net", desc=f"{sampler.name} ensemble", smoothing=0.05)

    own_pool = None
    ex = _as_executor(executor)
    nworkers = workers if workers is not None else (getattr(ex, "_max_workers", None) or os.cpu_count() or 1)
    if ex is None and (workers or os.cpu_count() or 1) > 1 and len(todo) > 1:
        own_pool = ex = ProcessPoolExecutor(max_workers=workers or os.cpu_count())
    limit = 1 if ex is None else (max_in_flight or max(2 * int(nworkers), 2))
    last_ck = time.monotonic()
    finished = 0
    inflight = set()
    try:
        queue = list(todo)
        run_on = _InlineExecutor() if ex is None else ex
        while queue or inflight:
            while queue and len(inflight) < limit:
                k, start, stop = queue.pop(0)
                inflight.add(run_on.submit(run_chunk, sampler, templates, root.entropy, tuple(root.spawn_key),
                                           k, start, stop, batch))
            done, inflight = wait(inflight, return_when=FIRST_COMPLETED)
            for fut in done:
                res = fut.result()
                absorb(res)
                finished += 1
                if bar is not None:
                    bar.update(res["n"])
            if checkpoint is not None and time.monotonic() - last_ck >= checkpoint_every:
                write_checkpoint()
                last_ck = time.monotonic()
            if _stop_after is not None and finished >= _stop_after:
                raise KeyboardInterrupt("stopped on request (_stop_after)")
    except BaseException:
        # keep every chunk that did finish, then save
        for fut in list(inflight):
            if fut.done() and not fut.cancelled() and fut.exception() is None:
                absorb(fut.result())
        write_checkpoint()
        if own_pool is not None:
            own_pool.shutdown(wait=False, cancel_futures=True)
            own_pool = None
        raise
    finally:
        if bar is not None:
            bar.close()
        if own_pool is not None:
            own_pool.shutdown(wait=True)
    write_checkpoint()
    return EnsembleResult(acc, count, count, seed_rec, chunk_size, signature, effort, elapsed())
