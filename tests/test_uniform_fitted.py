"""Fitted coordinates of the uniform sampler (``coordinates="fitted"``, the table engine's default).

- the map ``u -> p`` with the fitted kernel is inverted by ``sheared_of_p`` and its
  response tables are the layer recursion (a finite difference of ``forward_sheared``);
- the chains sample the flat measure: tiny lidded slabs against exact rejection
  samples (every ``p`` and the bottom charges), and the same statistic rejects a chain
  whose chord is computed with the response of other coordinates;
- the kernel is a function of the problem (the same for two samplers, any seed),
  the response to a move decays, faster than with the charge shear on a deep slab at
  mu = 0.4, ``auto`` picks the fitted coordinates there and not on a shallow slab, chains of a seed are reproducible, and
  bad settings are refused.
"""

import pathlib
import sys

import numpy as np
import pytest

from granlp import Problem, check, slab
from granlp.errors import InvalidParameterError, NetworkViolationError
from granlp.samplers import _hitrun as H
from granlp.samplers import _shear
from granlp.samplers.uniform import UniformSampler, free_parameters

sys.path.insert(0, str(pathlib.Path(__file__).parent))
from polytope_reference import agree as _agree, rejection_samples, run_quiet as _run  # noqa: E402


def _lattice(pr):
    g = pr.geometry
    return (np.ascontiguousarray(g.mask), np.ascontiguousarray(g.upper_left), np.ascontiguousarray(g.upper_right),
            np.ascontiguousarray(g.lid, dtype=float), float(g.weight), H.bead_coefficients(pr, compact=True))


def test_fitted_map_is_inverted_and_its_table_is_the_recursion():
    pr = Problem.create(slab(9, 30), 0.4)
    s = UniformSampler(pr, coordinates="fitted")
    shear = s.shear()
    assert s.coordinates_used == "fitted" and shear[1].shape == (4, 9, 9) and np.abs(shear[1]).max() > 0.1
    mask, ul, ur, lid, w, coef = _lattice(pr)
    p0 = s.start_point(np.random.default_rng(3))[0]
    u = np.zeros(mask.shape)
    H.sheared_of_p(mask, ul, ur, lid, w, coef, shear, p0, u)
    f = tuple(np.zeros(mask.shape) for _ in range(5))
    H.forward_sheared(mask, ul, ur, lid, w, coef, shear, u, 0, f)
    assert np.allclose(f[0], p0, rtol=0, atol=1e-10 * np.abs(p0).max())
    G, tail, _ = H.response_tables(mask, ul, ur, coef, shear)
    D, W = mask.shape
    a1, b1, a2, b2 = coef
    for z0, i0 in [(0, 0), (4, 5), (17, 8)]:
        g = tuple(np.zeros(mask.shape) for _ in range(5))
        v = u.copy()
        v[z0, i0] += 0.25
        H.forward_sheared(mask, ul, ur, lid, w, coef, shear, v, 0, g)
        d1, d2, e1, e2 = ((g[k] - f[k]) / 0.25 for k in range(1, 5))
        law = np.stack([e1 - a1 * d1, b1 * d1 - e1, e2 - a2 * d2, b2 * d2 - e2, d1, d2], axis=-1)
        assert np.allclose(law[:z0], 0, atol=1e-9)
        for z in range(z0, D):
            row = G[z - z0].reshape(2 * W, 6)[W - i0:2 * W - i0]
            assert np.allclose(law[z], row, rtol=0, atol=1e-7 * max(1.0, np.abs(row).max())), (z0, i0, z)
        assert np.all(np.abs(law[z0:]).max(axis=(1, 2)) <= tail[:D - z0] * (1 + 1e-9) + 1e-12)


@pytest.mark.parametrize("shape,mu", [((3, 3), 0.4), ((4, 3), 0.5)])
def test_fitted_chains_match_rejection_sampling(shape, mu):
    pr = Problem.create(slab(*shape, lid=1.0), mu)
    s = UniformSampler(pr, chains=4, thin=3 * pr.n_beads, burn_in=50 * pr.n_beads, coordinates="fitted")
    nets = _run(s, 4000, seed=5)  # every network through the shared checker
    assert s.coordinates_used == "fitted" and s.diagnostics["coordinates"] == "fitted" and check(nets).ok
    p = free_parameters(nets)[:, pr.geometry.mask]
    ref = rejection_samples(pr, 4000, seed=6)
    charge_ref = np.stack([sum(s.forces(x.reshape(pr.geometry.mask.shape))[:2])[-1] for x in ref[:1000]])
    samples = [(p[:, k], ref[:, k]) for k in range(p.shape[1])]
    samples += [(nets.charge[:, -1, i], charge_ref[:, i]) for i in range(shape[0])]
    assert all(_agree(a, b) for a, b in samples)


def test_the_statistic_rejects_chords_of_other_coordinates(monkeypatch):
    # the forces follow the fitted coordinates while the chord is bounded with the
    # charge shear's response: the moves are no longer Gibbs steps of the polytope
    pr = Problem.create(slab(3, 3, lid=1.0), 0.4)
    s = UniformSampler(pr, chains=4, thin=3 * pr.n_beads, burn_in=50 * pr.n_beads, coordinates="fitted")
    real = H.response_tables
    monkeypatch.setattr(H, "response_tables",
                        lambda mask, ul, ur, coef, shear: real(mask, ul, ur, coef, (0.0, H.NO_KERNEL)))
    try:
        nets = _run(s, 4000, seed=5)
    except NetworkViolationError:
        return  # a stored network left the polytope: caught by the checker
    p = free_parameters(nets)[:, pr.geometry.mask]
    ref = rejection_samples(pr, 4000, seed=6)
    assert not all(_agree(p[:, k], ref[:, k]) for k in range(p.shape[1]))


def test_kernel_is_a_function_of_the_problem_and_decays_faster():
    pr = Problem.create(slab(15, 120), 0.4)
    _shear._CACHE.clear()
    a = _shear.fit_kernel(pr)
    _shear._CACHE.clear()
    b = _shear.fit_kernel(Problem.create(slab(15, 120), 0.4))
    assert np.array_equal(a, b)
    assert _shear.decays(pr, a)
    mask, ul, ur, lid, w, coef = _lattice(pr)
    fitted = H.response_tables(mask, ul, ur, coef, (0.0, _shear.circulant(a)))[1]
    charge = H.response_tables(mask, ul, ur, coef, (0.5 / np.tan(np.pi / 3), H.NO_KERNEL))[1]
    # tens of rows below a move the fitted response is far smaller
    assert fitted[60] < 0.2 * charge[60]
    s = UniformSampler(pr)
    s.shear()
    assert s.coordinates_used == "fitted" and s.options()["coordinates"] == "auto"
    # a slab shallower than FIT_MIN_ROWS keeps the charge shear unless asked
    shallow = UniformSampler(Problem.create(slab(6, _shear.FIT_MIN_ROWS - 1), 0.4))
    shallow.shear()
    assert shallow.coordinates_used == "charge"


def test_a_deeper_piling_is_fitted_again_on_a_deeper_pilot():
    # the second fit (a pilot of min(depth, FIT_DEEP_DEPTH) rows in the first fit's
    # coordinates): a different kernel whose response decays faster (measured on
    # 15 x 120: 0.0002 of its first row's size 60 rows below, against 0.0022)
    pr = Problem.create(slab(15, 120), 0.4)
    _shear._CACHE.clear()
    second = _shear.fit_kernel(pr)
    first = _shear._fit(_shear._pilot_problem(pr), _shear.FIT_BURN_SWEEPS, _shear.FIT_STATES)
    assert not np.allclose(first, second, atol=1e-3)
    mask, ul, ur, lid, w, coef = _lattice(pr)
    tails = [H.response_tables(mask, ul, ur, coef, (0.0, _shear.circulant(k)))[1] for k in (first, second)]
    assert tails[1][60] < 0.5 * tails[0][60] and _shear.decays(pr, second)
    # a piling no deeper than FIT_DEPTH has the first fit alone, shared by the deeper ones
    shallow = Problem.create(slab(15, _shear.FIT_DEPTH), 0.4)
    assert np.array_equal(_shear.fit_kernel(shallow), first)
    # and the second fit's pilot is the problem itself up to FIT_DEEP_DEPTH rows
    assert _shear._pilot_problem(pr, _shear.FIT_DEEP_DEPTH) is pr


def test_same_seed_same_chains_and_charge_is_the_earlier_engine():
    pr = Problem.create(slab(8, 30), 0.4)
    x = [UniformSampler(pr, chains=2, thin=240, burn_in=2400).run_chains(4, seed=9).x for _ in range(2)]
    assert np.array_equal(x[0], x[1])
    c = UniformSampler(pr, chains=2, thin=240, burn_in=2400, coordinates="charge")
    y = c.run_chains(4, seed=9).x
    assert c.coordinates_used == "charge" and not np.array_equal(x[0], y)


def test_bad_settings_are_refused():
    pr = Problem.create(slab(4, 5), 0.4)
    with pytest.raises(InvalidParameterError, match="coordinates must be one of"):
        UniformSampler(pr, coordinates="plain")
    with pytest.raises(InvalidParameterError, match="needs the table engine"):
        UniformSampler(pr, coordinates="fitted", engine="cone")
    assert UniformSampler(pr, engine="cone").coordinates_used == "charge"
