"""Collective moves of the uniform sampler (``granlp.samplers._collective``).

- the chord along a collective direction is exact: its ends lie on the polytope's
  boundary, and a little beyond them the network breaks a contact law;
- collective moves alone, and mixed into the table engine's sweeps, are exactly
  uniform: tiny lidded pilings against exact rejection samples of the polytope
  (two-sample chi-square, 8 quantile bins, significance 1e-3, fixed seeds); the same
  statistic rejects a step that draws its point on the middle half of the chord;
- no collective moves is the default sampler's chain bit for bit; a network outside
  the polytope is an error; bad settings are refused with one line.
"""

import functools
import pathlib
import sys
import warnings

import numpy as np
import pytest

from granlp import Problem, slab
from granlp.errors import InvalidParameterError, NetworkViolationError
from granlp.samplers import _collective as CO
from granlp.samplers import _hitrun as H
from granlp.samplers.uniform import ConvergenceWarning, UniformSampler, free_parameters

sys.path.insert(0, str(pathlib.Path(__file__).parent))
from polytope_reference import agree as _agree, rejection_samples  # noqa: E402


@functools.lru_cache(maxsize=None)
def _reference(shape, mu):
    """4000 exact uniform draws of the ``p`` polytope of a lidded slab ``shape`` (rejection)."""
    return rejection_samples(Problem.create(slab(*shape, lid=1.0), mu), 4000, seed=6)


def _state(pr, seed=1):
    """A start of the sampler: ``(grid, coef, lam, u, f)`` with ``f`` the exact network of ``u``."""
    s = UniformSampler(pr, chains=1)
    mask, ul, ur, cyclic, lid, w, _ = s._static
    coef = H.bead_coefficients(pr, compact=True)
    lam = s.shear()
    p0 = s.start_point(np.random.default_rng(seed))[0]
    u = np.zeros(mask.shape)
    H.sheared_of_p(mask, ul, ur, lid, w, coef, lam, p0, u)
    f = tuple(np.zeros(mask.shape) for _ in range(5))
    H.forward_sheared(mask, ul, ur, lid, w, coef, lam, u, 0, f)
    return (mask, ul, ur, bool(cyclic), lid, w), coef, lam, u, f


def _forward(grid, coef, lam, u, z_from, f):
    mask, ul, ur, _, lid, w = grid
    H.forward_sheared(mask, ul, ur, lid, w, coef, lam, u, z_from, f)


def _min_law(coef, f):
    _, q1, q2, s1, s2 = f
    a1, b1, a2, b2 = coef
    return min(np.min(g) for g in (s1 - a1 * q1, b1 * q1 - s1, s2 - a2 * q2, b2 * q2 - s2, q1, q2))


@pytest.mark.parametrize("spec", [(0, 0, 1), (0, 3, 1), (3, 2, 1), (3, 2, 0)])
def test_chord_ends_on_the_boundary(spec):
    pr = Problem.create(slab(8, 12), 0.4)
    grid, coef, lam, u, f = _state(pr)
    D, W = u.shape
    rng = np.random.default_rng(3)
    d = tuple(np.zeros((D, W)) for _ in range(5))
    for _ in range(20):
        du = np.zeros((D, W))
        r, L, m = CO.draw_direction(spec, rng, du)
        assert np.all(du[:r] == 0) and np.all(du[r + L:] == 0)
        assert np.sqrt(np.mean(du[r:r + L] ** 2)) == pytest.approx(1.0)
        CO.line_response(grid, coef, lam, du, r, d)
        tmin, tmax = CO.line_chord(coef, f, d, r)[:2]
        assert tmin < 0 < tmax
        for t, sign in ((tmin, -1), (tmax, 1)):
            g = tuple(np.zeros((D, W)) for _ in range(5))
            _forward(grid, coef, lam, u + t * du, 0, g)
            load = g[1] + g[2]
            assert abs(_min_law(coef, g)) < 1e-9 * load.max()
            _forward(grid, coef, lam, u + (t + sign * 1e-6 * (tmax - tmin)) * du, 0, g)
            assert _min_law(coef, g) < 0
        _forward(grid, coef, lam, u + 0.5 * (tmin + tmax) * du, 0, g)
        assert _min_law(coef, g) > 0


def _middle_step(grid, coef, lam, spec, rng, u, f):
    # a wrong step: a uniform point of the middle half of the exact chord
    D, W = u.shape
    du = np.zeros((D, W))
    r = CO.draw_direction(spec, rng, du)[0]
    d = tuple(np.zeros((D, W)) for _ in range(5))
    CO.line_response(grid, coef, lam, du, r, d)
    tmin, tmax = CO.line_chord(coef, f, d, r)[:2]
    u += (0.75 * tmin + 0.25 * tmax + 0.5 * (tmax - tmin) * rng.random()) * du
    _forward(grid, coef, lam, u, 0, f)


def _collective_only(pr, spec, n, thin, seed):
    """``n`` states (their ``p``) of one chain of collective moves alone, ``thin`` moves apart, after ``20 thin``."""
    grid, coef, lam, u, f = _state(pr, seed)
    out = np.zeros((n,) + u.shape)
    stuck = CO.collective_moves(grid, coef, (lam, 0.0), spec, np.random.default_rng(seed), u, f, (20 * thin, n, thin),
                                out)
    assert stuck == 0
    return out[:, grid[0]]


def _wrong_chain(pr, spec, n, thin, seed):
    grid, coef, lam, u, f = _state(pr, seed)
    rng = np.random.default_rng(seed)
    out = []
    for k in range((n + 20) * thin):
        _middle_step(grid, coef, lam, spec, rng, u, f)
        if k >= 20 * thin and (k + 1) % thin == 0:
            out.append(f[0][grid[0]].copy())
    return np.array(out)


@pytest.mark.parametrize("shape,mu,spec", [((3, 3), 0.4, (1, 1, 1)), ((3, 3), 0.3, (0, 1, 0)),
                                           ((4, 3), 0.5, (1, 2, 1))])
def test_collective_moves_alone_are_uniform(shape, mu, spec):
    # rows and blocks of rows, modes 0 .. max along the width with a random phase:
    # together they span every u, so the moves alone make an irreducible chain
    pr = Problem.create(slab(*shape, lid=1.0), mu)
    ref = _reference(shape, mu)
    p = np.concatenate([_collective_only(pr, spec, 1000, 30, seed) for seed in range(4)])
    assert all(_agree(p[:, k], ref[:, k]) for k in range(p.shape[1]))


def test_the_statistic_rejects_a_step_on_the_middle_of_the_chord():
    pr = Problem.create(slab(3, 3, lid=1.0), 0.4)
    ref = _reference((3, 3), 0.4)
    p = np.concatenate([_wrong_chain(pr, (1, 1, 1), 250, 10, seed) for seed in range(4)])
    assert not all(_agree(p[:, k], ref[:, k]) for k in range(p.shape[1]))


@pytest.mark.parametrize("shape,mu,coll", [((3, 3), 0.4, (20, 1, 1, 1)), ((4, 3), 0.5, (30, 1, 2, 0))])
def test_mixed_into_the_sweeps_matches_rejection_sampling(shape, mu, coll):
    pr = Problem.create(slab(*shape, lid=1.0), mu)
    s = CO.CollectiveSampler(pr, collective=coll, chains=4, thin=5 * pr.n_beads, burn_in=50 * pr.n_beads)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        nets = s.run(4000, seed=5)  # every network through the shared checker
    assert len(s.move_stats) == 4 * (50 + 1000 * 5) * coll[0] and np.all(s.move_stats[:, 3] > 0)
    p = free_parameters(nets)[:, pr.geometry.mask]
    ref = _reference(shape, mu)
    charge_ref = np.stack([sum(s.forces(x.reshape(pr.geometry.mask.shape))[:2])[-1] for x in ref[:1000]])
    samples = [(p[:, k], ref[:, k]) for k in range(p.shape[1])]
    samples += [(nets.charge[:, -1, i], charge_ref[:, i]) for i in range(shape[0])]
    assert all(_agree(a, b) for a, b in samples)


def test_no_collective_moves_is_the_default_chain():
    pr = Problem.create(slab(6, 10), 0.4)
    a = UniformSampler(pr, chains=2, thin=60, burn_in=120).run_chains(5, seed=4).x
    b = CO.CollectiveSampler(pr, chains=2, thin=60, burn_in=120).run_chains(5, seed=4).x
    assert np.array_equal(a, b)
    c = CO.CollectiveSampler(pr, collective=(10, 1, 2, 1), chains=2, thin=60, burn_in=120).run_chains(5, seed=4).x
    assert not np.array_equal(a, c)


def test_a_network_outside_the_polytope_is_an_error(monkeypatch):
    pr = Problem.create(slab(4, 5), 0.4)
    real = CO.collective_chain

    def outside(*args):
        stuck, p = real(*args)
        args[9][:, 2, 1] += 50.0  # the stored p pushed out of the polytope
        return stuck, p
    monkeypatch.setattr(CO, "collective_chain", outside)
    s = CO.CollectiveSampler(pr, collective=(5, 1, 1, 1), chains=2, thin=20, burn_in=20)
    with pytest.raises(NetworkViolationError):
        s.run(4, seed=0)


def test_bad_settings_are_refused():
    pr = Problem.create(slab(4, 5), 0.4)
    with pytest.raises(InvalidParameterError, match="collective must be"):
        CO.CollectiveSampler(pr, collective=(5, 1, 1, 2))
    with pytest.raises(InvalidParameterError, match="need the table engine"):
        CO.CollectiveSampler(pr, collective=(5, 1, 1, 1), engine="cone")


@pytest.mark.parametrize("coordinates", ["fitted", "charge"])
def test_certificate_after_collective_moves(coordinates):
    # with an infinite tail bound every row is bounded law by law; the chain is the same
    # bit for bit, so the suffix minima kept after the collective moves are valid stops
    pr = Problem.create(slab(15, 60), 0.4)
    s = CO.CollectiveSampler(pr, collective=(3, 5, 1, 1), chains=1, coordinates=coordinates)
    st = s.start_chain(np.random.SeedSequence(1))
    UniformSampler._advance_table(s, st, 0, 0)  # the tables and the state's u
    (G, tail, gb, (R, rtail), ft), blocks = s._tables
    mask, ul, ur, cyclic, lid, w, coef = s._static
    out = []
    for t in (tail, np.full_like(tail, np.inf)):
        tables = (G, t, gb, (R, rtail if t is tail else np.full_like(rtail, np.inf)), ft)
        p = np.zeros((10,) + mask.shape)
        CO.collective_chain((mask, ul, ur, True, lid, w), coef, tables, blocks, (s.shear(), 0.0), s.collective,
                            np.random.default_rng(3), st["u"].copy(), (0, 10, 1), p, np.zeros((100, CO.N_STAT)))
        out.append(p)
    assert np.array_equal(out[0], out[1])
    assert not np.array_equal(out[0][0], out[0][-1])
