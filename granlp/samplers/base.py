"""Common machinery of the samplers: seeding, verification, the two kinds of sampler.

A sampler turns a :class:`~granlp.Problem` into force networks.  There are two kinds
(as in emcee's split between independent draws and an ensemble of walkers):

:class:`IndependentSampler` (sequential, exact, lp-vertex, qmodel)
    Each network is drawn from its own random stream,
    ``SeedSequence(seed).spawn(count)[k]``, so that network ``k`` depends only on
    ``(seed, k)``: the same seed gives the same networks in any order and on any
    number of workers.  :meth:`~IndependentSampler.draw` gives one network,
    :meth:`~IndependentSampler.sample` is a generator, :meth:`~Sampler.run`
    collects it.
:class:`ChainSampler` (uniform)
    ``chains`` Markov chains, chain ``c`` from child ``c`` of ``SeedSequence(seed)``.
    Successive networks of a chain are correlated; a chain is *continued*, never
    rerun: :meth:`~ChainSampler.run_chains` returns a :class:`ChainResult` (the
    stored states per chain, the networks with ``discard``/``thin``, the
    convergence diagnostics) whose :meth:`~ChainResult.extend` runs the same chains
    further.  The ensemble runner gives each worker whole chains, segment by
    segment (:mod:`granlp.ensemble.runner`).

Every network is verified by the shared checker (:func:`granlp.check.verify`)
before it leaves a sampler; a violation raises
:class:`~granlp.NetworkViolationError`, it is never dropped.
"""

import math

import numpy as np

from .._docstrings import fill_doc
from ..check import verify as _verify
from ..diagnostics import ConvergenceWarning, convergence_verdict
from ..network import Networks
from ..options import validated_init
from ..problem import Problem
from ..validation import check_int, check_seed

__all__ = ["Sampler", "IndependentSampler", "ChainSampler", "ChainResult", "progress_bar", "seed_sequence",
           "seed_record"]

#: Seconds of running time before a progress bar appears (tqdm's ``delay``).
PROGRESS_DELAY = 2.0


def seed_sequence(seed):
    """Normalise ``seed`` to a :class:`numpy.random.SeedSequence`.

    Parameters
    ----------
    seed : None, int, sequence of int, SeedSequence or Generator
        A Generator gives the SeedSequence it was created from.

    Returns
    -------
    numpy.random.SeedSequence
    """
    if isinstance(seed, np.random.SeedSequence):
        return seed
    if isinstance(seed, np.random.Generator):
        return seed.bit_generator.seed_seq
    return np.random.SeedSequence(check_seed("seed", seed))


def seed_record(ss):
    """What a network file stores as its ``seed``: the entropy (and spawn key, if any).

    Parameters
    ----------
    ss : numpy.random.SeedSequence

    Returns
    -------
    int, list of int, or dict
        ``{"entropy": ..., "spawn_key": [...]}`` when ``ss`` is a spawned child.
    """
    ent = ss.entropy
    ent = int(ent) if np.ndim(ent) == 0 else [int(e) for e in ent]
    if ss.spawn_key:
        return {"entropy": ent, "spawn_key": [int(k) for k in ss.spawn_key]}
    return ent


def progress_bar(progress, **kwargs):
    """A tqdm bar that appears only after :data:`PROGRESS_DELAY` seconds, or None.

    Parameters
    ----------
    progress : bool or None
        False or None: no bar.
    **kwargs
        Passed to ``tqdm.auto.tqdm`` (``total``, ``desc``, ``unit``, ...).

    Returns
    -------
    tqdm.tqdm or None
    """
    if not progress:
        return None
    from tqdm.auto import tqdm

    kwargs.setdefault("delay", PROGRESS_DELAY)
    return tqdm(**kwargs)


def _fresh(root):
    """A copy of ``root`` that has spawned no children yet (so that spawning is reproducible)."""
    return np.random.SeedSequence(root.entropy, spawn_key=root.spawn_key)


def _children(root, start, count):
    """Children ``start .. start + count - 1`` of :func:`_fresh` ``(root)``.

    The same sequences as ``_fresh(root).spawn(start + count)[start:]`` (a child is
    its parent's entropy with the parent's spawn key and its own index appended),
    without making the ``start`` children before them: an ensemble that asks for
    its chunks one after the other costs ``O(count)`` a chunk, not ``O(start)``.
    """
    key = tuple(root.spawn_key)
    return [np.random.SeedSequence(root.entropy, spawn_key=key + (start + k,)) for k in range(count)]


@fill_doc
class Sampler:
    """Base of both kinds of sampler (:class:`IndependentSampler`, :class:`ChainSampler`).

    Parameters
    ----------
    problem : Problem
    """

    #: Name written in the ``sampler`` field of network files.
    name = "base"
    #: The physics of the networks it draws (:data:`granlp.network.MODELS`),
    #: which the shared checker verifies.
    model = "vector"
    #: ``"independent"`` or ``"chain"``.
    kind = None

    #: The sampler's options (:class:`granlp.options.Option`): the constructor's
    #: keywords they name are checked against them, and ``granlp sample`` derives
    #: its flags and help from them.
    OPTIONS = ()

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        fill_doc(cls)
        if cls.OPTIONS and "__init__" in cls.__dict__:
            cls.__init__ = validated_init(cls.__dict__["__init__"], cls.OPTIONS)

    def __init__(self, problem):
        if not isinstance(problem, Problem):
            raise TypeError("problem must be a granlp.Problem")
        self.problem = problem

    def options(self):
        """The sampler's options, as stored in a network file's ``info``.

        Returns
        -------
        dict
            Option name -> value (JSON-serialisable), one entry per declared option
            (:attr:`OPTIONS`), read from the attribute of that name.
        """
        return {o.name: getattr(self, o.name) for o in self.OPTIONS}


    def _verified(self, forces, effort, ss):
        """One network of ``forces = (q1, q2, s1, s2)``, verified by the shared checker."""
        nets = Networks(self.problem, *forces, sampler=self.name, seed=seed_record(ss), effort=effort, info=self.options(),
                        model=self.model)
        _verify(nets)
        return nets

    def run(self, count, seed=None, progress=False):
        """``count`` verified networks as one :class:`Networks` (implemented by each kind).

        %(run_parameters)s

        Returns
        -------
        Networks
            ``count`` networks, ``seed`` recorded.
        """
        raise NotImplementedError


class IndependentSampler(Sampler):
    """Independent draws: subclasses implement :meth:`_draw` for one network.

    Parameters
    ----------
    problem : Problem
    """

    kind = "independent"

    def _draw(self, rng):
        """Draw one network.

        Returns
        -------
        (q1, q2, s1, s2), effort : tuple of four (depth, width) arrays and a dict of
        scalars describing the cost.
        """
        raise NotImplementedError

    def draw(self, seed=None):
        """Draw and verify a single network.

        %(seed_parameters)s

        Returns
        -------
        Networks
            One network (``len == 1``).
        """
        ss = seed_sequence(seed)
        rng = np.random.default_rng(ss)
        forces, effort = self._draw(rng)
        return self._verified(forces, effort, ss)

    def sample(self, count, seed=None, start=0, progress=False):
        """Generate ``count`` verified networks, one at a time.

        Network ``k`` is drawn from child ``start + k`` of ``SeedSequence(seed)``, so
        that ``sample(10, s)`` yields the first ten networks of ``sample(20, s)``.

        Parameters
        ----------
        count : int
        %(seed)s
        start : int
            Index of the first network in the stream.
        progress : bool
            Progress bar in networks, shown after :data:`PROGRESS_DELAY` seconds.

        Yields
        ------
        Networks
            One network each (``len == 1``).
        """
        count = check_int("count", count, 0)
        start = check_int("start", start, 0)
        children = _children(seed_sequence(seed), start, count)
        bar = progress_bar(progress, total=count, desc=self.name, unit="net")
        try:
            for child in children:
                yield self.draw(child)
                if bar is not None:
                    bar.update()
        finally:
            if bar is not None:
                bar.close()

    def run(self, count, seed=None, progress=False):
        """All of :meth:`sample` collected into one :class:`Networks`; ``seed`` recorded.

        %(run_parameters)s

        Returns
        -------
        Networks
            ``count`` networks.
        """
        check_int("count", count, 1)
        root = seed_sequence(seed)
        nets = Networks.concatenate(self.sample(count, root, progress=progress))
        nets.seed = seed_record(root)
        return nets


class ChainSampler(Sampler):
    """Markov chains whose stationary law is the sampled measure.

    A subclass sets ``self.chains``, ``self.burn_in``, ``self.thin`` and implements
    the chain primitives :meth:`start_chain`, :meth:`schedule`, :meth:`advance`,
    :meth:`forces`, :meth:`traces` and :meth:`diagnose`; this class runs, continues
    and packages the chains.  A chain's state is a dict with at least ``"x"`` (its
    coordinates, an array), ``"rng"`` (a :class:`numpy.random.Generator`), ``"step"``
    (steps done) and ``"start"`` (how its starting point was found); it pickles,
    so a chain can be continued in another process.

    Parameters
    ----------
    problem : Problem
    """

    kind = "chain"
    chains = 1
    burn_in = 0
    thin = 1
    #: Diagnostics of the last run (:meth:`ChainSampler.diagnose`).
    diagnostics = None

    # -- to implement ---------------------------------------------------------
    def start_chain(self, ss):
        """The state of a fresh chain.

        Parameters
        ----------
        ss : numpy.random.SeedSequence
            The chain's stream.

        Returns
        -------
        dict
            See the class docstring.
        """
        raise NotImplementedError

    def schedule(self, step, n_keep, pieces=1):
        """Cut the way from chain step ``step`` to ``n_keep`` more stored states into segments.

        %(schedule_parameters)s

        Returns
        -------
        list of (int, int)
            ``(burn-in steps, stored states)`` per segment; their sums are the
            burn-in left and ``n_keep``.
        """
        raise NotImplementedError

    def advance(self, state, n_burn, n_keep):
        """Run ``n_burn`` discarded steps, then store ``n_keep`` states every ``thin`` steps.

        Parameters
        ----------
        state : dict
            The chain's state, updated in place.
        n_burn, n_keep : int

        Returns
        -------
        numpy.ndarray, shape (n_keep,) + x.shape
            The stored coordinates.
        """
        raise NotImplementedError

    def forces(self, x):
        """Forces of the network at chain coordinates ``x``.

        Parameters
        ----------
        x : numpy.ndarray
            One state's coordinates.

        Returns
        -------
        tuple of numpy.ndarray, each (depth, width)
            ``(q1, q2, s1, s2)``, in units of the bead weight.
        """
        raise NotImplementedError

    def traces(self, nets):
        """Diagnosed scalar quantities of each network.

        Parameters
        ----------
        nets : Networks
            Networks of this sampler's problem.

        Returns
        -------
        traces : dict of str -> numpy.ndarray
            One value per network (shape ``(len(nets),)``) for each diagnosed quantity.
        """
        raise NotImplementedError

    def diagnose(self, traces, cost, starts=None):
        """Convergence diagnostics of stored states.

        Parameters
        ----------
        traces : dict of str -> numpy.ndarray, shape (chains, n)
        cost : dict
            The chains' summed cost records.
        starts : list of str, optional
            How each chain started.

        Returns
        -------
        dict
            At least the keys of :func:`granlp.diagnostics.chain_verdict` (or a ``note``).
        """
        raise NotImplementedError

    # -- provided -------------------------------------------------------------
    def chain_seeds(self, seed=None):
        """The SeedSequence of each chain: child ``c`` of ``SeedSequence(seed)``.

        %(seed_parameters)s

        Returns
        -------
        root : numpy.random.SeedSequence
        kids : list of numpy.random.SeedSequence, length ``chains``
        """
        root = seed_sequence(seed)
        return root, _fresh(root).spawn(self.chains)

    def segment(self, state, n_burn, n_keep, chain=0):
        """Run one segment of a chain and package its stored states as verified networks.

        Parameters
        ----------
        state : dict
            The chain's state (updated in place).
        n_burn, n_keep : int
            Discarded steps, then stored states.
        chain : int
            Chain index recorded in the networks' ``effort["chain"]``.

        Returns
        -------
        x : numpy.ndarray, shape (n_keep,) + coordinates' shape
        nets : Networks or None
            The ``n_keep`` networks (None when ``n_keep == 0``).
        """
        step0 = state["step"] + n_burn
        x = self.advance(state, n_burn, n_keep)
        if n_keep == 0:
            return x, None
        steps = step0 + self.thin * (1 + np.arange(n_keep))
        return x, self.networks(x, np.full(n_keep, chain), steps)

    def prepare(self, states, progress=False, executor=None, saved=None, save=None):
        """Tune the chains before they store anything (e.g. an adaptive burn-in); default: nothing.

        Parameters
        ----------
        states : list of dict
            The fresh chains, advanced in place.
        progress : bool
        executor : concurrent.futures.Executor, optional
            Where the chains may run, one task per chain (the result does not depend on it).
        saved : dict, optional
            A record that ``save`` received from an earlier call on the same fresh
            chains: the tuning continues from it (or is not run again if it had
            finished), with the result of an uninterrupted call.
        save : callable, optional
            Called with a picklable record of the tuning so far, whenever there
            is progress worth keeping.

        Returns
        -------
        dict or None
            What was tuned.
        """
        return None

    def networks(self, x, chain, step, seed=None, verify=True):
        """Networks of chain coordinates, verified by the shared checker.

        Parameters
        ----------
        x : numpy.ndarray, shape (n,) + coordinates' shape
        chain, step : int arrays, shape (n,)
            The networks' effort records (chain index, chain step).
        seed : optional
            The seed record stored with the networks.
        verify : bool
            False only for states that never leave the sampler (a pilot run).

        Returns
        -------
        Networks
            ``n`` networks.
        """
        forces = [np.zeros(x.shape) for _ in range(4)]
        for k in range(len(x)):
            for a, b in zip(forces, self.forces(x[k])):
                a[k] = b
        nets = Networks(self.problem, *forces, sampler=self.name, seed=seed, model=self.model,
                        effort={"chain": np.asarray(chain), "step": np.asarray(step)}, info=self.options())
        if verify:
            _verify(nets)
        return nets

    def run_chains(self, n_per_chain, seed=None, progress=False):
        """Run ``chains`` fresh chains and store ``n_per_chain`` states each.

        Parameters
        ----------
        n_per_chain : int
            Stored states per chain (after ``burn_in`` steps, one every ``thin`` steps).
        %(seed)s
        progress : bool
            Progress bar in sweeps of the chains (burn-in and sampling), shown after
            :data:`PROGRESS_DELAY` seconds.

        Returns
        -------
        ChainResult
        """
        root, kids = self.chain_seeds(seed)
        res = ChainResult(self, seed_record(root), [self.start_chain(ss) for ss in kids])
        self.prepare(res.states, progress=progress)
        return res.extend(n_per_chain, progress=progress)

    def run(self, count, seed=None, progress=False):
        """Run the chains and return the first ``count`` networks in chain order.

        Each chain stores ``ceil(count / chains)`` networks; the diagnostics of all of
        them are in ``self.diagnostics`` and the networks' ``info["diagnostics"]``.

        %(run_parameters)s

        Returns
        -------
        Networks
            ``count`` networks, chain by chain.

        Warns
        -----
        ConvergenceWarning
            When the diagnostics say the chains have not converged (one readable line,
            :func:`granlp.diagnostics.convergence_verdict`).
        """
        count = check_int("count", count, 1)
        res = self.run_chains(-(-count // self.chains), seed=seed, progress=progress)
        nets = res.networks()
        nets = nets[:count] if count < len(nets) else nets
        nets.info = dict(self.options(), diagnostics=res.diagnostics)
        res.warn(stacklevel=3)
        return nets

    def sample(self, count, seed=None, progress=False):
        """Yield the networks of :meth:`run` in small batches (chain by chain, as they are stored).

        Chains are continued, never rerun: the chains run once, and the networks
        are yielded as each segment of a chain is stored.  ``self.diagnostics`` is
        set (and a :class:`ConvergenceWarning` issued) when the generator is
        exhausted.

        %(run_parameters)s

        Yields
        ------
        Networks
            Consecutive networks of one chain (the same networks as :meth:`run`).
        """
        count = int(count)
        if count < 1:
            raise ValueError("count must be >= 1")
        per = -(-count // self.chains)
        root, kids = self.chain_seeds(seed)
        res = ChainResult(self, seed_record(root), [self.start_chain(ss) for ss in kids], keep=False)
        self.prepare(res.states, progress=progress)
        left = count
        for nets in res.iter_extend(per, progress=progress):
            info = dict(self.options())
            if left > 0 and nets is not None:
                nets = nets[:left] if left < len(nets) else nets
                left -= len(nets)
                nets.info = info
                nets.seed = res.seed
                yield nets
        res.warn(stacklevel=3)


@fill_doc
class ChainResult:
    """The stored states of a chain sampler's chains, and their diagnostics.

    Returned by :meth:`ChainSampler.run_chains`; :meth:`extend` continues the same
    chains (from their last state and random stream, no new burn-in).

    Parameters
    ----------
    sampler : ChainSampler
    seed : int, list or dict
        Record of the root seed.
    states : list of dict
        The chains' states (:meth:`ChainSampler.start_chain`).
    keep : bool
        Keep the stored coordinates (False: only the diagnosed traces, as
        :meth:`ChainSampler.sample` does).

    Attributes
    ----------
    sampler : ChainSampler
    seed : int, list or dict
        Record of the root seed.
    x : numpy.ndarray, shape (chains, n, ...)
        The stored chain coordinates (for the uniform sampler: ``p``, ``(depth, width)``).
    steps : numpy.ndarray, shape (n,)
        Step of each stored state (the same in every chain).
    states : list of dict
        Each chain's live state (continued by :meth:`extend`).
    diagnostics : dict or None
        :meth:`ChainSampler.diagnose` of all stored states.
    """

    def __init__(self, sampler, seed, states, keep=True):
        self.sampler = sampler
        self.seed = seed
        self.states = states
        self.keep = keep
        self.x = None
        self.steps = np.zeros(0, dtype=np.int64)
        self._traces = [dict() for _ in states]
        self.diagnostics = None

    @property
    def cost(self):
        """The chains' cost records summed (each state's ``"cost"`` dict: steps, seconds, ...)."""
        total = {}
        for st in self.states:
            for k, v in st.get("cost", {}).items():
                total[k] = total.get(k, 0) + v
        return total

    @property
    def n_chains(self):
        """Number of chains."""
        return len(self.states)

    def __len__(self):
        """Stored states per chain."""
        return len(self.steps)

    def iter_extend(self, n_keep, progress=False):
        """Continue every chain by ``n_keep`` stored states, yielding the networks of each segment.

        %(extend_parameters)s

        Yields
        ------
        Networks or None
            The networks stored by one segment of one chain (chain by chain), None
            for a burn-in segment.
        """
        s = self.sampler
        n_keep = int(n_keep)
        plans = [s.schedule(st["step"], n_keep, pieces=8 if progress else 1) for st in self.states]
        total = sum(nb + nk * s.thin for plan in plans for nb, nk in plan)
        sweep = max(s.problem.n_beads, 1)
        bar = progress_bar(progress, total=total / sweep, desc=f"{s.name} chains", unit="sweep",
                           bar_format="{l_bar}{bar}| {n:.0f}/{total:.0f} sweeps [{elapsed}<{remaining}]")
        xs, steps = [], None
        try:
            for c, (st, plan) in enumerate(zip(self.states, plans)):
                parts, part_steps = [], []
                for nb, nk in plan:
                    step0 = st["step"] + nb
                    x, nets = s.segment(st, nb, nk, chain=c)
                    if nk:
                        parts.append(x)
                        part_steps.append(step0 + s.thin * (1 + np.arange(nk)))
                        for name, v in s.traces(nets).items():
                            self._traces[c].setdefault(name, []).append(v)
                    if bar is not None:
                        bar.update((nb + nk * s.thin) / sweep)
                    yield nets
                if self.keep:
                    xs.append(np.concatenate(parts) if parts else np.zeros((0,) + st["x"].shape))
                steps = np.concatenate(part_steps) if part_steps else np.zeros(0, dtype=np.int64)
        finally:
            if bar is not None:
                bar.close()
        if self.keep:
            new = np.stack(xs)
            self.x = new if self.x is None else np.concatenate([self.x, new], axis=1)
        self.steps = np.concatenate([self.steps, steps])
        self.diagnostics = s.diagnose(self.traces(), self.cost, starts=[st.get("start") for st in self.states])
        s.diagnostics = self.diagnostics

    def extend(self, n_keep, progress=False):
        """Continue every chain by ``n_keep`` stored states; returns ``self``.

        %(extend_parameters)s

        Returns
        -------
        ChainResult
        """
        for _ in self.iter_extend(n_keep, progress=progress):
            pass
        return self

    def traces(self, discard=0, thin=1):
        """Diagnosed quantities of the stored states.

        %(discard_thin)s

        Returns
        -------
        dict of str -> numpy.ndarray, shape (chains, n)
        """
        out = {}
        for name in self._traces[0]:
            out[name] = np.stack([np.concatenate(t[name]) for t in self._traces])[:, discard::thin]
        return out

    def networks(self, discard=0, thin=1):
        """The stored states as verified networks, chain by chain.

        %(discard_thin)s

        Returns
        -------
        Networks
            ``chains * n`` networks in chain order (chain 0's, then chain 1's, ...),
            with ``effort["chain"]`` and ``effort["step"]``; ``info["diagnostics"]``
            holds :attr:`diagnostics` (of all stored states).
        """
        if self.x is None:
            raise ValueError("the states were not kept (keep=False)")
        x = self.x[:, discard::thin]
        m, n = x.shape[:2]
        nets = self.sampler.networks(x.reshape((m * n,) + x.shape[2:]), np.repeat(np.arange(m), n),
                                     np.tile(self.steps[discard::thin], m), seed=self.seed)
        nets.info = dict(self.sampler.options(), diagnostics=self.diagnostics)
        return nets

    def verdict(self):
        """The convergence verdict in one readable line.

        Returns
        -------
        str
            :func:`granlp.diagnostics.convergence_verdict` of :attr:`diagnostics`.
        """
        return convergence_verdict(self.diagnostics, label=f"{self.sampler.name} chains")

    def warn(self, stacklevel=2):
        """Issue a :class:`ConvergenceWarning` (its message: :meth:`verdict`) unless converged.

        Parameters
        ----------
        stacklevel : int
            As for :func:`warnings.warn`, counted from the caller.
        """
        import warnings

        d = self.diagnostics or {}
        if d.get("converged") is False:
            warnings.warn(self.verdict(), ConvergenceWarning, stacklevel=stacklevel + 1)
