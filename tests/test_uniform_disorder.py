"""The uniform sampler on pilings with per-contact angles (geometric disorder).

- d = 0 gives bit for bit the chains of the code before disorder was supported
  (digests of runs stored before the change), with the regular lattice's compiled
  constants *and* with the general per-bead kernels;
- every network of a disordered piling passes the shared checker and lies in the
  LP's bounding box of every bead's ``p``;
- at mu = 0 a disordered piling has one network: the chains stay at the sequential
  builder's network;
- on a 3 x 3 piling with 10 degree disorder, the marginals of every ``p`` and of the
  bottom charges match exact rejection samples of the polytope, built independently
  of the sampler's kernels (the LP formulation's matrices and bounding box).
"""

import hashlib
import warnings

import numpy as np
import pytest
import scipy.sparse as sp
from scipy import stats
from scipy.sparse.linalg import splu

from granlp import Problem, SequentialBuilder, check, heap, load, slab
from granlp.cli import main
from granlp.lp import LinearProgram
from granlp.samplers import _hitrun as H
from granlp.samplers.uniform import ConvergenceWarning, UniformSampler, free_parameters, frictionless_p

#: Significance of each chi-square test (fixed seeds: the outcome is reproducible).
ALPHA = 1e-3


def _quiet_run(sampler, count, seed):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        return sampler.run(count, seed=seed)


def _digest(nets):
    h = hashlib.sha256()
    for a in (nets.q1, nets.q2, nets.s1, nets.s2):
        h.update(np.ascontiguousarray(a, dtype=np.float64).tobytes())
    return h.hexdigest()


# Runs made with granlp at commit dee44a6 (before the uniform sampler took per-contact
# angles): sha256 of the bytes of q1, q2, s1, s2 of the returned networks, the last
# s1 value and the chains' starts.  (problem, sampler options, count, seed)
REFERENCE = {
    "slab4x5_default": (lambda: Problem.create(slab(4, 5), 0.3), dict(chains=3, thin=20, burn_in=50), 12, 10,
                        "b3d4074dfd00eab1af72c03a1633267db5e4c7e7fd44f73284f6358f9aa64b98", 0.8375728600775689),
    "slab3x4_mixed_plain": (lambda: Problem.create(slab(3, 4), 0.4),
                            dict(chains=2, thin=15, burn_in=30, direction="mixed", compensation=0.0), 8, 3,
                            "37197be7d9701f808c749d00a51e11fd4d238fbb504c65e64b5a8078abcf06a6", 0.5480856836785903),
    "heap10_centre_mixed": (lambda: Problem.create(heap(10), 0.5),
                            dict(chains=2, thin=30, burn_in=100, start="centre", direction="mixed"), 10, 12,
                            "adecac7500752e1ad545dec448f6da2473714d7810f121e86aad5410f709b23e", 0.3675900821914507),
    "slab3x3_hitrun": (lambda: Problem.create(slab(3, 3), 0.2), dict(chains=2, thin=7, burn_in=20, direction="hitrun"),
                       8, 5, "5466f9014ffa2c509b3c6b59f14a159057361cd96dd90a105aba9035e17db457", 0.8301995911468687),
    "slab5x4_lid_w0": (lambda: Problem.create(slab(5, 4, lid=1.0, weight=0.0), 0.4),
                       dict(chains=2, thin=10, burn_in=40), 6, 7,
                       "39da9b068015985dd649e11e9afe8f03505c658cae7fddb12bda40437812d02b", 0.2934262004603553),
    "slab6x8_bias_refresh": (lambda: Problem.create(slab(6, 8), 0.35, bias=0.5),
                             dict(chains=2, thin=25, burn_in=100, refresh=37), 6, 21,
                             "555dfac358752095b8fee82e52a46d58165f2338eeb2e9538cbccb1956685512", 2.477299126518007),
    # d = 0 given explicitly is the regular lattice: the first run again
    "slab4x5_disorder0": (lambda: Problem.create(slab(4, 5, disorder=0.0, disorder_seed=3), 0.3),
                          dict(chains=3, thin=20, burn_in=50), 12, 10,
                          "b3d4074dfd00eab1af72c03a1633267db5e4c7e7fd44f73284f6358f9aa64b98", 0.8375728600775689),
}


@pytest.mark.parametrize("general", [False, True], ids=["compiled-60-degrees", "per-bead-kernels"])
@pytest.mark.parametrize("name", list(REFERENCE))
def test_regular_lattice_bit_for_bit_unchanged(name, general):
    # general=True runs the per-contact-angle specialisation of the same kernels on the
    # regular lattice (its 3-d coefficient array): it must reproduce the old chains too.
    make, kw, count, seed, digest, last = REFERENCE[name]
    pr = make()
    s = UniformSampler(pr, engine="cone", **kw)  # the stored runs are the cone engine's chains
    if general:
        s._static = s._static[:6] + (H.bead_coefficients(pr, compact=False),)
        assert s._static[6].ndim == 3
    else:
        assert s._static[6].ndim == 1
    nets = _quiet_run(s, count, seed)
    assert float(nets.s1[-1].ravel()[-1]) == last
    assert _digest(nets) == digest


def test_bead_coefficients_forms():
    pr = Problem.create(slab(3, 4), 0.3)
    np.testing.assert_array_equal(H.bead_coefficients(pr), pr.slopes)
    full = H.bead_coefficients(pr, compact=False)
    assert full.shape == (4, 3, H.N_COEF) and full.flags.c_contiguous
    np.testing.assert_array_equal(full[..., 6:], np.broadcast_to(pr.slopes, (4, 3, 4)))
    dis = Problem.create(slab(3, 4, disorder=4, disorder_seed=0), 0.3)
    assert H.bead_coefficients(dis).ndim == 3
    with pytest.raises(ValueError):
        H.bead_coefficients(dis, compact=True)


def _lp_box(problem):
    lp = LinearProgram(problem)
    F = lp.formulation
    return np.array([lp.bead_range(z, i, "p") for z, i in zip(F.bead_z, F.bead_i)])


@pytest.mark.parametrize("direction", ["coordinate", "hitrun", "mixed"])
def test_disordered_networks_pass_the_checker(direction):
    pr = Problem.create(slab(6, 8, disorder=5, disorder_seed=4), 0.3)
    s = UniformSampler(pr, chains=2, thin=50, burn_in=200, direction=direction)
    nets = _quiet_run(s, 16, seed=1)
    rep = check(nets)
    assert rep.ok
    assert max(v for k, v in rep.max_residual.items() if "balance" in k) < 1e-12
    assert s.diagnostics["stuck_steps"] == 0
    # every p inside the exact (LP) range of its bead
    box = _lp_box(pr)
    p = free_parameters(nets)[:, pr.geometry.mask]
    tol = 1e-9 * (1 + np.abs(box).max())
    assert np.all(p >= box[:, 0] - tol) and np.all(p <= box[:, 1] + tol)
    # the chains move: p at the top bead varies
    assert np.ptp(p[:, 0]) > 0


def test_disordered_heap_and_starts():
    pr = Problem.create(heap(9, disorder=4, disorder_seed=2), 0.4)
    for start in ("builder", "centre", "lp"):
        s = UniformSampler(pr, chains=2, thin=40, burn_in=100, start=start, direction="mixed")
        nets = _quiet_run(s, 6, seed=3)
        assert check(nets).ok and s.diagnostics["starts"] == [start, start]
    np.testing.assert_allclose((nets.charge * pr.geometry.mask).sum(axis=-1)[0], pr.geometry.layer_load())


def test_builder_start_when_the_frictionless_point_is_outside():
    # d = 5: the piling's frictionless network needs a pulling contact deep down
    # (docs/disorder.md), so it is no network; the chains then start from the
    # builder's own networks.
    pr = Problem.create(slab(15, 120, disorder=5, disorder_seed=0), 0.3)
    s = UniformSampler(pr, chains=1, thin=10, burn_in=0)
    q = s.forces(frictionless_p(pr.geometry))
    assert min(q[0].min(), q[1].min()) < 0
    p, how = s.start_point(np.random.default_rng(0))
    assert how == "builder" and s._interior(p)


def test_frictionless_disordered_piling_chain_stays_at_the_unique_network():
    # mu = 0: the polytope is one point (tests/test_disorder.py proves it with the LP);
    # the sampler starts there and every chord is (up to rounding) empty.
    g = slab(5, 6, disorder=5, disorder_seed=1)
    pr = Problem.create(g, 0.0)
    ref = SequentialBuilder(pr).run(1, seed=3)
    p_ref = free_parameters(ref)[0]
    # frictionless_p of a disordered geometry is that network
    np.testing.assert_allclose(frictionless_p(g), p_ref, rtol=0, atol=1e-12 * g.depth)
    assert not np.allclose(frictionless_p(g), frictionless_p(slab(5, 6)))
    for direction in ("coordinate", "mixed"):
        s = UniformSampler(pr, chains=2, thin=30, burn_in=300, direction=direction)
        nets = _quiet_run(s, 10, seed=4)
        assert check(nets).ok
        scale = g.layer_load()[:, None]
        for k in ("q1", "q2", "s1", "s2"):
            dev = np.abs(getattr(nets, k) - getattr(ref, k)[0]) / scale
            assert dev.max() < 1e-12, (direction, k, dev.max())


def _polytope_in_p(problem):
    """The polytope as ``h + G p >= 0`` and its bounding box, from the LP's own matrices.

    Independent of the sampler's kernels: ``x = (q1, q2, s1, s2)`` of all beads solves
    the LP's equilibrium rows (:mod:`granlp.lp.formulation`, built from
    ``equations.equilibrium_tables``) together with ``s1 - s2 = p`` (sparse LU); the
    cone rows and ``q >= 0`` are then affine in ``p``.  The box is the exact range of
    every bead's ``p`` (``LinearProgram.bead_range``, HiGHS).
    """
    lp = LinearProgram(problem)
    F = lp.formulation
    N = F.n_beads
    rows = np.repeat(np.arange(N), 2)
    cols = np.ravel(np.stack([4 * np.arange(N) + 2, 4 * np.arange(N) + 3], axis=1))
    P = sp.csr_matrix((np.tile([1.0, -1.0], N), (rows, cols)), shape=(N, F.n_vars))
    lu = splu(sp.vstack([F.A[:F.n_eq], P]).tocsc())
    x0 = lu.solve(np.concatenate([F.row_lo[:F.n_eq], np.zeros(N)]))
    X = lu.solve(np.vstack([np.zeros((F.n_eq, N)), np.eye(N)]))
    G = np.vstack([F.A[F.n_eq:] @ X, X[F.is_q]])
    h = np.concatenate([F.A[F.n_eq:] @ x0, x0[F.is_q]])
    box = np.array([lp.bead_range(z, i, "p") for z, i in zip(F.bead_z, F.bead_i)])
    return G, h, box, x0, X


def _rejection(problem, n, seed):
    """Exact uniform draws of ``p`` (all beads) and the matching charges ``C = q1 + q2``."""
    G, h, box, x0, X = _polytope_in_p(problem)
    rng = np.random.default_rng(seed)
    out = []
    while sum(len(o) for o in out) < n:
        x = box[:, 0] + (box[:, 1] - box[:, 0]) * rng.random((50000, len(box)))
        out.append(x[np.all(x @ G.T + h >= 0, axis=1)])
    p = np.concatenate(out)[:n]
    x = x0 + p @ X.T
    return p, x[:, 0::4] + x[:, 1::4]


def _two_sample_pvalues(a, ref, bins=8):
    pv = []
    for k in range(ref.shape[1]):
        edges = np.quantile(ref[:, k], np.linspace(0, 1, bins + 1))
        edges[0], edges[-1] = -np.inf, np.inf
        table = np.stack([np.histogram(a[:, k], edges)[0], np.histogram(ref[:, k], edges)[0]])
        pv.append(stats.chi2_contingency(table)[1])
    return np.array(pv)


#: The tiny disordered piling of the statistical tests: 9 beads, angles in [50, 70] degrees.
def _tiny():
    return Problem.create(slab(3, 3, disorder=10, disorder_seed=2), 0.4)


@pytest.fixture(scope="module")
def tiny_reference():
    pr = _tiny()
    assert np.abs(pr.vertex_coefficients[..., 1]).max() > 0.05  # q really depends on p here
    return _rejection(pr, 4000, seed=6)


@pytest.mark.parametrize("direction,compensation", [("coordinate", None), ("coordinate", 0.0), ("mixed", None)])
def test_disordered_marginals_match_rejection_sampling(tiny_reference, direction, compensation):
    # 4 chains x 1000 networks, 10 sweeps (90 steps) apart after 100 sweeps: each p
    # marginal (9) and the charge of each bottom bead (3) against 4000 exact rejection
    # samples, two-sample chi-square on 8 quantile bins of the reference, each at
    # significance 1e-3.
    pr = _tiny()
    kw = {} if compensation is None else {"compensation": compensation}
    s = UniformSampler(pr, chains=4, thin=90, burn_in=900, direction=direction, **kw)
    nets = _quiet_run(s, 4000, seed=5)
    assert check(nets).ok
    mask = pr.geometry.mask
    p = free_parameters(nets)[:, mask]
    C = nets.charge[:, mask]
    ref_p, ref_C = tiny_reference
    # the reference is right: its charges are those of its own p (the LP's map), and
    # the sampler's networks reproduce that map
    assert np.all(_two_sample_pvalues(p, ref_p) > ALPHA)
    assert np.all(_two_sample_pvalues(C[:, -3:], ref_C[:, -3:]) > ALPHA)
    # the exact means of the charges (translation symmetry holds only on average over
    # the angles, so compare with the reference, within 5 standard errors)
    err = np.hypot(C.std(axis=0) / np.sqrt(s.diagnostics["min_ess_bulk"]), ref_C.std(axis=0) / np.sqrt(len(ref_C)))
    assert np.all(np.abs(C.mean(axis=0) - ref_C.mean(axis=0)) <= 5 * err + 1e-12)  # top layer: C = 1 exactly


def test_the_disordered_comparison_detects_another_measure(tiny_reference):
    # the sequential builder (p uniform in each bead's interval) is not flat on the
    # polytope: the same comparison rejects it, so the test above can fail
    p = free_parameters(SequentialBuilder(_tiny()).run(1500, seed=7))[:, _tiny().geometry.mask]
    assert _two_sample_pvalues(p, tiny_reference[0]).min() < ALPHA


def test_cli_disorder(tmp_path):
    out = tmp_path / "u.npz"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        rc = main(["sample", "--sampler", "uniform", "--mu", "0.4", "--width", "4", "--depth", "5",
                   "--disorder", "3", "--disorder-seed", "2", "--count", "8", "--seed", "1", "--chains", "2",
                   "--thin", "20", "--burn-in", "100", "--out", str(out), "--no-progress"])
    assert rc == 0
    nets = load(out)
    assert not nets.geometry.regular and len(nets) == 8
    assert check(out).ok
