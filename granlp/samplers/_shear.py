"""Fitted coordinates of the uniform sampler's table engine.

The coordinate moves of :mod:`granlp.samplers.uniform` act on sheared coordinates
``u``: ``p(z, i) = u(z, i) + s(z, i)``, where the shift ``s`` depends only on the rows
above ``z``.  The map ``u -> p`` is then unit lower-triangular (in the order of the
rows), its Jacobian is 1, and the uniform law in ``u`` is exactly the uniform law in
``p``, whatever the shift.  The shift decides how well coordinate moves mix.

The charge shear ``s = lam (v1 + v2)`` (the charge the bead receives) makes the
response of the charges to one move decay like ``1/depth`` only, and the lowest
lateral modes of the charge field, and the row mean of ``p`` (the horizontal stress
of the row), relax over hundreds of sweeps.  The fitted shear is the best linear
prediction of ``p`` from what the row above passes down:

    s(z, i) = sum_{c, d} kernel[c, d] y_c(z - 1, (i + d) mod width),
    y = (q1, q2, s1, s2),

with ``kernel`` the least-squares regression of ``p`` on ``y`` over the states of a
short pilot chain of the flat measure (in the charge shear) on a slab of the same
width, contact law, lid and weight, at most :data:`FIT_DEPTH` rows deep.  A piling
deeper than that is fitted a second time, on a pilot slab of at most
:data:`FIT_DEEP_DEPTH` rows run in the coordinates of the first fit (which mix far
faster than the charge shear, so that this pilot reaches the deep rows' law): the
regression is dominated by the deep rows, whose forces are largest, and the deep rows'
conditional law is what most of such a piling has.  In these coordinates ``u`` is
the part of ``p`` that the state above does not predict (an innovation): the coordinates are nearly
uncorrelated under the target, and the response to a move decays within tens of
rows.  The regression is translation invariant (pooled over the columns), so the
response tables of the table engine still apply.

The kernel is a fixed function of the problem: the pilot has a fixed seed
(:data:`FIT_SEED`), so that the same problem always gets the same coordinates, the
chains of a seed are reproducible, and the kernel does not depend on any chain's
state (the uniform law stays exactly invariant).  Its quality only changes the
speed of mixing, never the law sampled.
"""

import numpy as np

from . import _hitrun as H

__all__ = ["fit_kernel", "decays", "circulant", "FIT_MIN_ROWS", "FIT_DEPTH", "FIT_SEED", "FIT_STATES", "FIT_BURN_SWEEPS",
           "FIT_CHECK_DEPTH", "FIT_DEEP_DEPTH", "FIT_DEEP_STATES", "FIT_DEEP_BURN_SWEEPS"]

#: Depth of the pilot slab (the problem itself when it is not deeper).
FIT_DEPTH = 48
#: Seed of the pilot chain (fixed: the coordinates are a function of the problem).
FIT_SEED = 20261217
#: States of the pilot used in the regression (one per sweep).
FIT_STATES = 100
#: Sweeps of the pilot before its first state.
FIT_BURN_SWEEPS = 100
#: Depth of the second pilot slab of a piling deeper than :data:`FIT_DEPTH` (the problem itself
#: when it is not deeper), run in the first fit's coordinates.
FIT_DEEP_DEPTH = 250
#: States of the second pilot used in the regression (one per sweep).
FIT_DEEP_STATES = 1000
#: Sweeps of the second pilot before its first state.
FIT_DEEP_BURN_SWEEPS = 500
#: Rows below a move at which the fitted response must have decayed (:func:`decays`).
FIT_CHECK_DEPTH = 100
#: Fewest rows of a slab on which ``coordinates="auto"`` fits the coordinates (shallower slabs
#: keep the charge shear: they mix in a few sweeps with either).
FIT_MIN_ROWS = 16

_CACHE = {}


def _pilot_problem(problem, depth=FIT_DEPTH):
    from ..geometry import slab
    from ..problem import Problem
    g = problem.geometry
    D, W = g.mask.shape
    if D <= depth:
        return problem
    return Problem(slab(W, depth, lid=np.asarray(g.lid), weight=g.weight), problem.law)


def _key(pilot):
    g = pilot.geometry
    return (g.mask.shape, float(pilot.law.mu), float(pilot.law.bias), np.asarray(g.lid).tobytes(), float(g.weight))


def _fit(pilot, burn, states, kernel=None):
    """The regression over ``states`` states of a pilot chain on ``pilot`` after ``burn`` sweeps.

    In the charge shear, or in the fitted coordinates of ``kernel`` when given.
    """
    from .uniform import UniformSampler
    n = pilot.n_beads
    s = UniformSampler(pilot, chains=1, thin=n, burn_in=burn * n, coordinates="charge" if kernel is None else "fitted",
                       engine="table")
    if kernel is not None:
        s._use_kernel(kernel)
    state = s.start_chain(np.random.SeedSequence(FIT_SEED))
    return _regression(s, s.advance(state, s.burn_in, states))


def _regression(sampler, states):
    """Least-squares kernel (4, width) of ``p`` on the row above's ``(q1, q2, s1, s2)``."""
    mask, ul, ur, _, lid, w, coef = sampler._static
    D, W = mask.shape
    z0 = 4 if D >= 12 else 1
    cols = (np.arange(W)[:, None] + np.arange(W)[None, :]) % W  # [i, d] -> column i + d
    n_feat = 4 * W
    ata = np.zeros((n_feat, n_feat))
    atb = np.zeros(n_feat)
    f = [np.zeros((D, W)) for _ in range(4)]
    for p in states:
        p = np.ascontiguousarray(p, dtype=float)
        H.forward(mask, ul, ur, lid, w, coef, p, *f)
        y = np.stack(f)[:, z0 - 1:D - 1]  # (4, rows, W): what each row receives from above
        a = y[:, :, cols].transpose(1, 2, 0, 3).reshape(-1, n_feat)  # (rows W, 4 W), [c, d] order
        ata += a.T @ a
        atb += a.T @ p[z0:].reshape(-1)
    ridge = 1e-12 * max(np.trace(ata), 1e-300) / n_feat
    return np.linalg.solve(ata + ridge * np.eye(n_feat), atb).reshape(4, W)


def fit_kernel(problem):
    """The fitted shear kernel of a regular cyclic slab (module docstring).

    The first fit, on a pilot of at most :data:`FIT_DEPTH` rows in the charge shear;
    for a deeper piling, the second, on a pilot of at most :data:`FIT_DEEP_DEPTH` rows
    in the first fit's coordinates, kept when its response decays (:func:`decays`).

    Parameters
    ----------
    problem : Problem
        A regular cyclic slab whose every bead carries force (the table engine's).

    Returns
    -------
    kernel : float array (4, width)
        ``kernel[c, d]``: the weight of component ``c`` of ``(q1, q2, s1, s2)`` of the
        bead ``d`` columns to the right in the row above (dimensionless: ``p`` per
        unit force).  Cached per problem.
    """
    first = _pilot_problem(problem)
    deep = _pilot_problem(problem, FIT_DEEP_DEPTH) if problem.geometry.mask.shape[0] > FIT_DEPTH else None
    key_first = (_key(first), None)
    key = key_first if deep is None else (_key(first), _key(deep))
    if key not in _CACHE:
        if key_first not in _CACHE:
            _CACHE[key_first] = _fit(first, FIT_BURN_SWEEPS, FIT_STATES)
        k = _CACHE[key_first]
        # (a second pilot on the first fit's own 48-row slab, measured at 15 x 200, mixed the
        # mid-depth charge modes faster and the deepest ones slower, no better overall: only a
        # deeper piling gets the second fit, on a deeper pilot)
        if deep is not None and decays(deep, k):
            k2 = _fit(deep, FIT_DEEP_BURN_SWEEPS, FIT_DEEP_STATES, kernel=k)
            if decays(deep, k2):
                k = k2
        _CACHE[key] = k
    return _CACHE[key].copy()


def circulant(kernel):
    """The kernel as the table engine applies it: ``out[c, j, i] = kernel[c, (j - i) mod width]``.

    Parameters
    ----------
    kernel : float array (4, width)
        :func:`fit_kernel`.

    Returns
    -------
    float array (4, width, width)
    """
    W = kernel.shape[1]
    d = (np.arange(W)[:, None] - np.arange(W)[None, :]) % W  # [j, i] -> (j - i) mod W
    return np.ascontiguousarray(kernel[:, d])


def decays(problem, kernel):
    """Whether the response to one move decays with ``kernel`` (the fitted coordinates are stable).

    The largest change of any contact law :data:`FIT_CHECK_DEPTH` rows below a unit
    move (or at the bottom of a shallower piling) is at most half of that in the
    move's own row.

    Returns
    -------
    bool
    """
    g = problem.geometry
    mask, ul, ur = (np.ascontiguousarray(a) for a in (g.mask, g.upper_left, g.upper_right))
    coef = H.bead_coefficients(problem, compact=True)
    k = min(FIT_CHECK_DEPTH, mask.shape[0] - 1)
    tail = H.response_tables(mask, ul, ur, coef, (0.0, circulant(kernel)))[1]
    return bool(np.isfinite(tail[k]) and tail[k] <= 0.5 * tail[0])
