"""Common machinery of the samplers: seeding, verification, the sampling generator.

A sampler turns a :class:`~granlp.Problem` into force networks.  Each network is
drawn from its own random stream, ``SeedSequence(seed).spawn(count)[k]``, so that
network ``k`` depends only on ``(seed, k)``: the same seed gives the same networks
in any order and on any number of workers.  Every network is verified by the
shared checker (:func:`granlp.check.verify`) before it is yielded; a violation
raises :class:`~granlp.NetworkViolationError`, it is never dropped.
"""

import numpy as np

from ..check import verify
from ..network import Networks
from ..options import validated_init
from ..problem import Problem
from ..validation import check_int, check_seed

__all__ = ["Sampler", "seed_sequence", "seed_record"]


def seed_sequence(seed):
    """Normalise ``seed`` (None, int, sequence of int, SeedSequence or Generator)."""
    if isinstance(seed, np.random.SeedSequence):
        return seed
    if isinstance(seed, np.random.Generator):
        return seed.bit_generator.seed_seq
    return np.random.SeedSequence(check_seed("seed", seed))


def seed_record(ss):
    """What a network file stores as its ``seed``: the entropy (and spawn key, if any)."""
    ent = ss.entropy
    ent = int(ent) if np.ndim(ent) == 0 else [int(e) for e in ent]
    if ss.spawn_key:
        return {"entropy": ent, "spawn_key": [int(k) for k in ss.spawn_key]}
    return ent


class Sampler:
    """Base class: subclasses implement :meth:`_draw` for one network.

    Parameters
    ----------
    problem : Problem
    """

    #: Name written in the ``sampler`` field of network files.
    name = "base"
    #: The physics of the networks it draws (:data:`granlp.network.MODELS`),
    #: which the shared checker verifies.
    model = "vector"

    #: The sampler's options (:class:`granlp.options.Option`): the constructor's
    #: keywords they name are checked against them, and ``granlp sample`` derives
    #: its flags and help from them.
    OPTIONS = ()

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        if cls.OPTIONS and "__init__" in cls.__dict__:
            cls.__init__ = validated_init(cls.__dict__["__init__"], cls.OPTIONS)

    def __init__(self, problem):
        if not isinstance(problem, Problem):
            raise TypeError("problem must be a granlp.Problem")
        self.problem = problem

    # -- to implement -------------------------------------------------------
    def _draw(self, rng):
        """Draw one network.

        Returns
        -------
        (q1, q2, s1, s2), effort : tuple of four (depth, width) arrays and a dict of
        scalars describing the cost.
        """
        raise NotImplementedError

    def options(self):
        """The sampler's options (JSON-serialisable), stored in the file's ``info``."""
        return {}

    # -- provided -------------------------------------------------------------
    def draw(self, seed=None):
        """Draw and verify a single network from ``seed``; returns :class:`Networks`."""
        ss = seed_sequence(seed)
        rng = np.random.default_rng(ss)
        forces, effort = self._draw(rng)
        return self._verified(forces, effort, ss)

    def _verified(self, forces, effort, ss):
        """One network of ``forces = (q1, q2, s1, s2)``, verified by the shared checker."""
        nets = Networks(self.problem, *forces, sampler=self.name, seed=seed_record(ss), effort=effort, info=self.options(),
                        model=self.model)
        verify(nets)
        return nets

    def sample(self, count, seed=None, start=0, progress=False):
        """Generate ``count`` verified networks, one at a time.

        Network ``k`` is drawn from child ``start + k`` of ``SeedSequence(seed)``, so
        that ``sample(10, s)`` yields the first ten networks of ``sample(20, s)``.

        Yields
        ------
        Networks
            One network each (``len == 1``).
        """
        count = check_int("count", count, 0)
        start = check_int("start", start, 0)
        root = seed_sequence(seed)
        children = np.random.SeedSequence(root.entropy, spawn_key=root.spawn_key).spawn(start + count)[start:]
        it = children
        if progress:
            from tqdm.auto import tqdm

            it = tqdm(children, desc=f"{self.name}", unit="net", disable=progress is None)
        for child in it:
            yield self.draw(child)

    def run(self, count, seed=None, progress=False):
        """All of :meth:`sample` collected into one :class:`Networks`; ``seed`` recorded."""
        check_int("count", count, 1)
        root = seed_sequence(seed)
        nets = Networks.concatenate(self.sample(count, root, progress=progress))
        nets.seed = seed_record(root)
        return nets
