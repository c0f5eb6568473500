"""Whole-row moves of the uniform sampler's table engine (``row_moves``).

- the row tables are the layer recursion (a finite difference of ``forward_sheared``
  for a unit move of a whole row: every bead of a row below changes alike);
- a batch of row moves keeps the law values exact (they equal those of the network
  recomputed from the moved ``u``) and moves each row's ``u`` by one common step;
- the chains sample the flat measure: tiny lidded slabs against exact rejection
  samples (every ``p`` and the bottom charges), with both coordinates; tables that
  make the chord too long are caught;
- ``auto`` moves rows with the fitted coordinates only; bad settings are refused.
"""

import pathlib
import sys

import numpy as np
import pytest

from granlp import Problem, check, slab
from granlp.errors import InvalidParameterError, NetworkViolationError
from granlp.samplers import _hitrun as H
from granlp.samplers.uniform import UniformSampler, free_parameters

sys.path.insert(0, str(pathlib.Path(__file__).parent))
from polytope_reference import agree, rejection_samples, run_quiet  # noqa: E402


def _state(pr, s, seed):
    """The lattice arrays of ``pr``, the shear of ``s``, a start state ``u`` of ``s`` and its network."""
    g = pr.geometry
    grid = (np.ascontiguousarray(g.mask), np.ascontiguousarray(g.upper_left), np.ascontiguousarray(g.upper_right),
            np.ascontiguousarray(g.lid, dtype=float), float(g.weight), H.bead_coefficients(pr, compact=True))
    mask, ul, ur, lid, w, coef = grid
    shear = s.shear()
    u = np.zeros(mask.shape)
    H.sheared_of_p(mask, ul, ur, lid, w, coef, shear, s.start_point(np.random.default_rng(seed))[0], u)
    f = tuple(np.zeros(mask.shape) for _ in range(5))
    H.forward_sheared(mask, ul, ur, lid, w, coef, shear, u, 0, f)
    return grid, shear, u, f


def _laws(coef, f):
    S = np.zeros((f[0].shape[0], H.N_LAW * f[0].shape[1]))
    mb, mr = np.zeros(f[0].shape), np.zeros(f[0].shape[0])
    H.law_slacks(coef, f, 0, S, mb, mr)
    return S, mb, mr


@pytest.mark.parametrize("coordinates", ["fitted", "charge"])
def test_row_tables_are_the_recursion(coordinates):
    pr = Problem.create(slab(9, 30), 0.4)
    s = UniformSampler(pr, coordinates=coordinates, row_moves="on")
    (mask, ul, ur, lid, w, coef), shear, u, f = _state(pr, s, 3)
    R, tail = H.row_tables(mask, ul, ur, coef, shear)
    S0 = _laws(coef, f)[0].reshape(30, 9, H.N_LAW)
    for r in (0, 7, 22):
        v = u.copy()
        v[r] += 0.5
        g = tuple(np.zeros(mask.shape) for _ in range(5))
        H.forward_sheared(mask, ul, ur, lid, w, coef, shear, v, 0, g)
        dS = (_laws(coef, g)[0].reshape(30, 9, H.N_LAW) - S0) / 0.5
        assert np.allclose(dS[:r], 0, atol=1e-9)
        for z in range(r, 30):
            assert np.allclose(dS[z], R[z - r], rtol=0, atol=1e-8 * max(1.0, np.abs(R[z - r]).max())), (r, z)
    # in its own row the move only splits the tangential forces, +-t/2: no normal force changes
    assert np.allclose(R[0], [0.5, -0.5, -0.5, 0.5, 0.0, 0.0], rtol=0, atol=1e-12)
    assert np.all(np.abs(R).max(axis=1) <= tail * (1 + 1e-12))
    assert np.all(np.diff(tail) <= 0)
    assert H.row_tables(mask, ul, ur, coef, shear, enabled=False)[0].shape == (0, H.N_LAW)


def test_a_batch_of_row_moves_keeps_the_law_values_exact():
    pr = Problem.create(slab(7, 40), 0.4)
    s = UniformSampler(pr, coordinates="fitted", row_moves="on")
    (mask, ul, ur, lid, w, coef), shear, u, f = _state(pr, s, 4)
    R, tail = H.row_tables(mask, ul, ur, coef, shear)
    S, mb, mr = _laws(coef, f)
    smin = np.zeros(40)
    H.suffix_min(mr, 0, smin)
    u0 = u.copy()
    rt = np.zeros(40)
    stuck = H.row_moves((R, tail), 10, 26, S, (mb, mr, smin), u, 0.0, np.random.default_rng(8),
                        (rt, np.empty((40, H.N_LAW)), np.zeros(H.N_LAW)))
    assert stuck == 0 and np.all(rt[:16] != 0)
    du = u - u0
    assert np.allclose(du[10:26], rt[:16, None], rtol=0, atol=1e-14) and np.all(du[:10] == 0) and np.all(du[26:] == 0)
    g = tuple(np.zeros(mask.shape) for _ in range(5))
    H.forward_sheared(mask, ul, ur, lid, w, coef, shear, u, 0, g)
    S1, mb1, mr1 = _laws(coef, g)
    scale = np.abs(S1).max()
    assert np.allclose(S, S1, rtol=0, atol=1e-12 * scale) and np.allclose(mb, mb1, rtol=0, atol=1e-12 * scale)
    assert S1.min() >= -1e-12 * scale  # the moved state is in the polytope
    assert np.allclose(smin[10:], np.minimum.accumulate(mr1[::-1])[::-1][10:], rtol=0, atol=1e-12 * scale)


@pytest.mark.parametrize("coordinates", ["fitted", "charge"])
@pytest.mark.parametrize("shape,mu", [((3, 3), 0.4), ((4, 3), 0.5)])
def test_chains_with_row_moves_match_rejection_sampling(shape, mu, coordinates):
    pr = Problem.create(slab(*shape, lid=1.0), mu)
    s = UniformSampler(pr, chains=4, thin=3 * pr.n_beads, burn_in=50 * pr.n_beads, coordinates=coordinates,
                       row_moves="on")
    nets = run_quiet(s, 4000, seed=5)  # every network through the shared checker
    assert s.row_moves_used() and s.diagnostics["row_moves"] and check(nets).ok
    p = free_parameters(nets)[:, pr.geometry.mask]
    ref = rejection_samples(pr, 4000, seed=6)
    charge_ref = np.stack([sum(s.forces(x.reshape(pr.geometry.mask.shape))[:2])[-1] for x in ref[:1000]])
    samples = [(p[:, k], ref[:, k]) for k in range(p.shape[1])]
    samples += [(nets.charge[:, -1, i], charge_ref[:, i]) for i in range(shape[0])]
    assert all(agree(a, b) for a, b in samples)


def test_row_tables_that_lengthen_the_chord_are_caught(monkeypatch):
    # half the true response: every row move may step up to twice past the boundary
    pr = Problem.create(slab(3, 3, lid=1.0), 0.4)
    s = UniformSampler(pr, chains=4, thin=3 * pr.n_beads, burn_in=50 * pr.n_beads, row_moves="on")
    real = H.row_tables
    monkeypatch.setattr(H, "row_tables", lambda *a, **k: tuple(0.5 * x for x in real(*a, **k)))
    with pytest.raises(NetworkViolationError):
        run_quiet(s, 4000, seed=5)


def test_auto_moves_rows_with_the_fitted_coordinates_and_bad_settings_are_refused():
    deep = UniformSampler(Problem.create(slab(15, 120), 0.4))
    assert deep.row_moves_used() and deep.coordinates_used == "fitted" and deep.options()["row_moves"] == "auto"
    shallow = UniformSampler(Problem.create(slab(6, 10), 0.4))
    assert not shallow.row_moves_used() and shallow.coordinates_used == "charge"
    assert UniformSampler(Problem.create(slab(6, 10), 0.4), row_moves="on").row_moves_used()
    assert not UniformSampler(Problem.create(slab(15, 120), 0.4), row_moves="off").row_moves_used()
    with pytest.raises(InvalidParameterError, match="row_moves must be one of"):
        UniformSampler(Problem.create(slab(6, 10), 0.4), row_moves=True)
    with pytest.raises(InvalidParameterError, match="needs the table engine"):
        UniformSampler(Problem.create(slab(6, 10), 0.4), engine="cone", row_moves="on")


def test_the_bottom_half_stress_ratio_is_diagnosed():
    pr = Problem.create(slab(6, 20), 0.4)
    s = UniformSampler(pr, chains=2, thin=120, burn_in=1200)
    res = s.run_chains(6, seed=3)
    tr = res.traces()
    nets = res.networks()
    sxx, szz, _ = nets.stress("eq15")
    want = sxx[:, 10:].sum(axis=(1, 2)) / szz[:, 10:].sum(axis=(1, 2))
    assert np.allclose(np.asarray(tr["K(bottom half)"]).reshape(-1), want, rtol=1e-12)
    assert 0.2 < want.mean() < 0.6  # horizontal stress below the vertical one, as in every measure
    assert "K(bottom half)" in s.diagnostics["quantities"]
