"""The tabulated engine of the uniform sampler's coordinate moves (``engine="table"``).

- the far-field certificate only skips rows that cannot shorten the chord: with it
  and with every row bounded law by law, the chains are equal bit for bit;
- the tabulated response is the layer recursion's (the cone engine's) response;
- the chains are exactly uniform: tiny pilings against exact rejection samples of the
  polytope, and 15 x 50 and 25 x 100 slabs against the cone engine (two-sample KS,
  fixed seeds; slow);
- segments of a chain continue it bit for bit; unsupported pilings fall back to the
  cone engine (``auto``) or are refused (``table``) with one clear line.
"""

import pathlib
import sys
import warnings

import numpy as np
import pytest
from scipy import stats

from granlp import Problem, check, heap, slab
from granlp.errors import InvalidParameterError, NetworkViolationError
from granlp.samplers import _hitrun as H
from granlp.diagnostics import same_law_pvalue
from granlp.samplers.uniform import ConvergenceWarning, UniformSampler, free_parameters

sys.path.insert(0, str(pathlib.Path(__file__).parent))
from polytope_reference import rejection_samples  # noqa: E402

ALPHA = 1e-3


def _quiet_run(sampler, count, seed):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        return sampler.run(count, seed=seed)


def _chain(pr, tail=None, sweeps=6, seed=2, coordinates="auto", row_moves="auto", near=None):
    s = UniformSampler(pr, chains=1, engine="table", coordinates=coordinates, row_moves=row_moves)
    st = s.start_chain(np.random.SeedSequence(1))
    s.advance(st, 0, 0)  # builds the tables
    (G, t, gb, (R, rtail), ft), blocks = s._tables
    if near is not None:
        blocks = blocks[:4] + (near,)
    if tail is not None:
        t, rtail = np.full_like(t, tail), np.full_like(rtail, tail)
    mask, ul, ur, cyclic, lid, w, coef = s._static
    u = st["u"].copy()
    out = np.zeros((sweeps,) + mask.shape)
    H.table_chain((mask, ul, ur, True, lid, w), coef, (G, t, gb, (R, rtail), ft), blocks,
                  (s.shear(), 0.0), np.random.default_rng(seed), u, (0, sweeps, 1), out)
    return out, s


@pytest.mark.parametrize("shape,sweeps,coordinates,row_moves,near", [
    ((15, 60), 6, "fitted", "on", 0), ((15, 60), 6, "fitted", "off", 0), ((15, 60), 6, "charge", "off", 0),
    ((25, 100), 200, "fitted", "on", None)], ids=["fitted-rows", "fitted", "charge", "25x100-default"])
def test_certificate_skips_only_rows_that_cannot_bound_the_chord(shape, sweeps, coordinates, row_moves, near):
    # an infinite tail bound makes the certificate fail everywhere (the far-field bound and
    # the envelope stop test with it): every row of every cone is bounded law by law, and
    # the chain is the same bit for bit, over several sweeps (the stop rows of a sweep's
    # first rows use the suffix minima that the previous sweep's last rows changed) and,
    # with the default moves and near field on 25 x 100, over 200 sweeps from the start
    pr = Problem.create(slab(*shape), 0.4)
    fast, s = _chain(pr, sweeps=sweeps, coordinates=coordinates, row_moves=row_moves, near=near)
    assert s.coordinates_used == coordinates and s.row_moves_used() == (row_moves == "on")
    assert near is not None or s._tables[1][4] > 0
    slow, _ = _chain(pr, tail=np.inf, sweeps=sweeps, coordinates=coordinates, row_moves=row_moves, near=near)
    assert np.array_equal(fast, slow)
    assert not np.array_equal(fast[0], fast[-1])


@pytest.mark.parametrize("near", [1, 5, 32, 100])
def test_near_field_and_row_sync_are_the_logged_moves(near):
    # a move's change added at once to its near rows, and the block's moves added to the row
    # `near` below each finished row mode by mode, instead of summed from the log: the same
    # chain to rounding over the first sweep (about 1e-9 here; later sweeps amplify the last
    # bits through chord ends set by laws of small response).  Which rows the certificate
    # passes over changes no value the chain reads: with it off (every row of every cone
    # bounded law by law) the chain is the same bit for bit, at every near field
    pr = Problem.create(slab(15, 120), 0.4)
    logged, s = _chain(pr, tail=np.inf, near=0, coordinates="fitted", sweeps=1)
    assert s._tables[1][4] > 0  # the fitted coordinates' default near field
    fast, _ = _chain(pr, near=near, coordinates="fitted", sweeps=3)
    slow, _ = _chain(pr, tail=np.inf, near=near, coordinates="fitted", sweeps=3)
    assert np.array_equal(fast, slow)
    np.testing.assert_allclose(fast[0], logged[0], rtol=0, atol=1e-7)
    assert not np.array_equal(fast[0], fast[-1])


def test_tabulated_response_is_the_layer_recursion():
    # the change of the forces after a move of u at (z0, i0) by the cone engine's
    # kernel (on a state with huge slacks, so that t is large), divided by t, is the table
    pr = Problem.create(slab(7, 20), 0.4)
    s = UniformSampler(pr, engine="cone")
    mask, ul, ur, cyclic, lid, w, coef = s._static
    G, tail, _ = H.response_tables(mask, ul, ur, coef, (s.compensation, H.NO_KERNEL))
    D, W = mask.shape
    a1, b1, a2, b2 = coef
    for z0, i0 in [(0, 0), (3, 5), (11, 2)]:
        f = [np.zeros((D, W)) for _ in range(5)]
        d = [np.zeros((D, W)) for _ in range(5)]
        f[1][:] = f[2][:] = 1e6
        f[3][:] = 0.5 * (a1 + b1) * 1e6
        f[4][:] = 0.5 * (a2 + b2) * 1e6
        before = [x.copy() for x in f]
        H.coordinate_step(mask, ul, ur, True, coef, s.compensation, 0.0, z0, i0, np.random.default_rng(z0), tuple(f), tuple(d))
        t = f[0][z0, i0]
        assert abs(t) > 1.0
        dq1, dq2, ds1, ds2 = ((f[k] - before[k]) / t for k in (1, 2, 3, 4))
        law = np.stack([ds1 - a1 * dq1, b1 * dq1 - ds1, ds2 - a2 * dq2, b2 * dq2 - ds2, dq1, dq2], axis=-1)
        for z in range(z0, D):
            row = G[z - z0].reshape(2 * W, 6)[W - i0:2 * W - i0]
            np.testing.assert_allclose(law[z], row, rtol=0, atol=1e-6)
        assert np.all(law[:z0] == 0)
    assert np.all(np.diff(tail) <= 0) and tail[0] > 0




def _block_of_moves(s, rows, seed):
    # random moves on a block of rows from row 0, as table_sweep makes them: one per bead on
    # average, t of either sign; returns the log and, after each row, the far-field state
    (G, tail, gb, rtab, ft), blocks = s._tables
    lam, CE, AV, OM, P, cls, weight, wce = ft[:8]
    W = G.shape[1] // (2 * H.N_LAW)
    rng = np.random.default_rng(seed)
    c = np.zeros((W, 4), dtype=complex)
    nrm = np.zeros(H.N_FAR_CLASS)
    lz, li, lt, states = [], [], [], []
    for r in range(rows):
        if r:
            H._far_down(lam, c, cls, weight, nrm)
        n0 = len(lt)
        for _ in range(W):
            lz.append(r)
            li.append(int(rng.integers(W)))
            lt.append(float(rng.normal(0.0, 12.0)))
        H._far_row(c, CE, OM, np.array(li), np.array(lt), n0, len(lt))
        H._far_norms(c, cls, weight, nrm)
        states.append((c.copy(), nrm.copy(), float(np.abs(lt).sum())))
    return np.array(lz), np.array(li), np.array(lt), states


def _effect(G, lz, li, lt, D, W):
    # the exact change of every law of every row by the logged moves, from the response table
    eff = np.zeros((D, W, H.N_LAW))
    for z0, i0, t in zip(lz, li, lt):
        for z in range(z0, D):
            eff[z] += t * G[z - z0].reshape(2 * W, H.N_LAW)[W - i0:2 * W - i0]
    return eff


@pytest.mark.parametrize("shape,coordinates", [((15, 150), "fitted"), ((9, 80), "fitted"), ((15, 80), "charge")])
def test_far_field_bound_covers_the_block_of_moves(shape, coordinates):
    # the bound in eigen-coordinates of what a block's moves changed in the rows d or more
    # below its last row is at least the true change (from the response table), for every
    # d, and several times tighter than sum |t| tail[d] once the block has a few rows; the
    # envelope of the stop test bounds both it and tail from every depth on
    s = UniformSampler(Problem.create(slab(*shape), 0.4), chains=1, engine="table", coordinates=coordinates)
    s.advance(s.start_chain(np.random.SeedSequence(1)), 0, 0)
    (G, tail, gb, rtab, ft), blocks = s._tables
    P, (rho, floor), kap = ft[4], ft[8], ft[9]
    D, W = shape[1], shape[0]
    assert np.all(np.isfinite(P)) and np.all(np.isfinite(kap))
    rows = 12
    lz, li, lt, states = _block_of_moves(s, rows, seed=3)
    ratios = []
    for r in (0, 3, rows - 1):
        upto = lz <= r
        eff = np.abs(_effect(G, lz[upto], li[upto], lt[upto], D, W)).max(axis=(1, 2))
        c, nrm, tsum = states[r]
        for d in range(D - r):
            true = eff[r + d:].max()
            far = P[d] @ nrm
            assert true <= far * (1 + 1e-9) + 1e-12, (r, d, true, far)
            assert np.all(tail[d:] <= kap[d] * rho ** np.arange(d, D) * (1 + 1e-12) + floor)
            assert far - P[d, 0] * nrm[0] <= (nrm[1:].sum() / W) * rho ** d * (1 + 1e-12)
            if r == rows - 1 and 0 < d < 60:
                ratios.append(far / (tsum * tail[d]))
    assert np.median(ratios) < 0.5, np.median(ratios)
    assert states[-1][1][0] < 1e-9  # the conserved components: rounding only


def test_row_sync_adds_the_block_of_moves():
    # the change added to the row `near` below a finished row, mode by mode, is the change the
    # logged moves made there (summed from the response table), to rounding
    shape = (15, 120)
    s = UniformSampler(Problem.create(slab(*shape), 0.4), chains=1, engine="table", coordinates="fitted")
    s.advance(s.start_chain(np.random.SeedSequence(1)), 0, 0)
    (G, tail, gb, rtab, ft), blocks = s._tables
    lam, CE, AV, OM = ft[:4]
    W, D = shape
    lz, li, lt, states = _block_of_moves(s, 10, seed=4)
    for near in (1, 7, 32):
        AVn = H._far_sync_map(lam, AV, near)
        for r in (0, 9):
            S = np.zeros((D, H.N_LAW * W))
            H._far_sync(AVn, states[r][0], OM, r + near, S, np.zeros((D, W)), np.zeros(D),
                        np.zeros((W, H.N_LAW), dtype=complex))
            upto = lz <= r
            want = _effect(G, lz[upto], li[upto], lt[upto], D, W)[r + near].reshape(-1)
            np.testing.assert_allclose(S[r + near], want, rtol=0, atol=1e-9 * np.abs(lt).sum())
            assert np.abs(want).max() > 1e-6


def test_too_small_far_field_bound_is_caught_by_the_checker(monkeypatch):
    # the far-field bound scaled down 1000 times lets walks stop above laws that bound the
    # chord: the chords are too long, the chains leave the polytope and the shared checker
    # refuses the networks (the unscaled run is clean)
    real = H.far_tables

    def scaled(*args):
        t = list(real(*args))
        t[4] = t[4] * 1e-3
        t[9] = t[9] * 1e-3
        return tuple(t)

    def run():
        s = UniformSampler(Problem.create(slab(15, 150), 0.4), chains=2, thin=15 * 150, burn_in=20 * 15 * 150)
        return _quiet_run(s, 20, 1)

    assert len(run()) == 20
    monkeypatch.setattr(H, "far_tables", scaled)
    with pytest.raises(NetworkViolationError):
        run()


@pytest.mark.parametrize("shape,mu", [((2, 3), 0.4), ((3, 3), 0.3), ((3, 4), 0.5)])
def test_tiny_pilings_match_rejection_sampling(shape, mu):
    # every p marginal and the bottom layer's charges against exact rejection samples
    # of the polytope (two-sample chi-square on 8 quantile bins)
    pr = Problem.create(slab(*shape), mu)
    s = UniformSampler(pr, chains=4, thin=10 * pr.n_beads, burn_in=100 * pr.n_beads, engine="table")
    nets = _quiet_run(s, 4000, seed=5)
    assert s.diagnostics["engine"] == "table"
    p = free_parameters(nets)[:, pr.geometry.mask]
    ref = rejection_samples(pr, 4000, seed=6)
    # the bottom layer's charges of the first 1000 reference draws, through p -> forces
    charge_ref = np.stack([sum(s.forces(x.reshape(pr.geometry.mask.shape))[:2])[-1] for x in ref[:1000]])
    samples = [(p[:, k], ref[:, k]) for k in range(p.shape[1])]
    samples += [(nets.charge[:, -1, i], charge_ref[:, i]) for i in range(shape[0])]
    for a, b in samples:
        edges = np.quantile(b, np.linspace(0, 1, 9))
        edges[0], edges[-1] = -np.inf, np.inf
        table = np.stack([np.histogram(a, edges)[0], np.histogram(b, edges)[0]])
        assert stats.chi2_contingency(table)[1] > ALPHA


@pytest.mark.slow
@pytest.mark.parametrize("shape,thin,burn,count,seed,beads", [
    ((15, 50), 30, 600, 200, 21, ((-1, 0), (-1, 7))),
    ((25, 100), 60, 500, 160, 23, ((-1, 0), (-1, 12), (50, 12)))], ids=["15x50", "25x100"])
def test_same_marginals_as_the_cone_engine(shape, thin, burn, count, seed, beads):
    # the default moves (table engine: fitted coordinates, row moves, reflection)
    # against the cone engine in the charge shear: charges (the bottom layer; at
    # 25 x 100 also mid depth) and the bottom half's f, thinned to about one draw per
    # autocorrelation time of the cone engine (30 sweeps at 15 x 50, some 60 at
    # 25 x 100), compared by same_law_pvalue, whose errors come from each run's ESS
    # (the draws are not independent, so a pooled KS test would reject too often);
    # 25 x 100 takes about 10 CPU minutes
    W, D = shape
    pr = Problem.create(slab(W, D), 0.4)
    N = pr.n_beads
    runs = {}
    for engine in ("table", "cone"):
        s = UniformSampler(pr, chains=4, thin=thin * N, burn_in=burn * N, engine=engine)
        nets = _quiet_run(s, count, seed=seed)
        assert check(nets).ok
        assert s.coordinates_used == ("fitted" if engine == "table" else "charge")
        runs[engine] = nets
    for z, i in beads:
        a, b = (runs[e].charge[:, z, i].reshape(4, -1) for e in ("table", "cone"))
        assert same_law_pvalue(a, b) > ALPHA, (z, i)
    a, b = (runs[e].f[:, D // 2:].reshape(4, count // 4, -1) for e in ("table", "cone"))  # every bead: a draw's fraction
    assert same_law_pvalue(a, b) > ALPHA


def test_segments_continue_the_chain_bit_for_bit():
    pr = Problem.create(slab(6, 10), 0.4)
    s = UniformSampler(pr, chains=2, thin=60, burn_in=120, engine="table")
    assert s.refresh == pr.n_beads
    plan = s.schedule(0, 9, pieces=5)
    assert len(plan) > 1 and sum(nb for nb, _ in plan) == 120 and sum(nk for _, nk in plan) == 9
    whole = s.start_chain(np.random.SeedSequence(5))
    one = s.advance(whole, 120, 9)
    st = s.start_chain(np.random.SeedSequence(5))
    parts = [s.advance(st, nb, nk) for nb, nk in plan]
    assert np.array_equal(np.concatenate(parts), one)
    assert st["step"] == whole["step"] == 120 + 9 * 60


def test_engine_choice_and_refusal():
    regular = Problem.create(slab(6, 10), 0.4)
    assert UniformSampler(regular).engine_used == "table"
    assert UniformSampler(regular, direction="mixed").engine_used == "cone"
    s = UniformSampler(regular, thin=7, burn_in=13, engine="table")  # whole sweeps
    assert (s.thin, s.burn_in) == (60, 60)
    for pr in (Problem.create(heap(9), 0.4), Problem.create(slab(6, 10, disorder=3.0, disorder_seed=1), 0.4)):
        assert UniformSampler(pr).engine_used == "cone"
        with pytest.raises(InvalidParameterError, match="engine='table' needs"):
            UniformSampler(pr, engine="table")
    with pytest.raises(InvalidParameterError, match="engine must be one of"):
        UniformSampler(regular, engine="fast")


def test_adaptive_schedule_with_the_table_engine():
    pr = Problem.create(slab(6, 10), 0.4)
    s = UniformSampler(pr, chains=2)
    nets = _quiet_run(s, 40, seed=3)
    tuned = s.diagnostics["tuned"]
    assert tuned["thin"] % pr.n_beads == 0 and tuned["burn_in"] % pr.n_beads == 0 and tuned["thin"] > 0
    assert check(nets).ok and s.diagnostics["engine"] == "table"
