"""Chain samplers: continued chains, the chain result, the ensemble's chains, the verdict."""

import warnings

import numpy as np
import pytest

import granlp as gl
from granlp.diagnostics import ConvergenceWarning, chain_verdict, convergence_verdict, ess, summarize
from granlp.ensemble import load_result, run_ensemble
from granlp.observables import ChargeDistribution, StressField
from granlp.samplers import ChainSampler, IndependentSampler
from granlp.samplers.uniform import PILOT_TAUS


def _sampler(**kw):
    opts = dict(chains=2, thin=5, burn_in=20, refresh=10, engine="cone")
    opts.update(kw)
    return gl.UniformSampler(gl.Problem.create(gl.slab(6, 10), 0.4), **opts)


def _quiet(fn, *a, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        return fn(*a, **kw)


def _obs():
    return {"f": ChargeDistribution(), "stress": StressField()}


def _untimed(diagnostics):
    """Diagnostics without their timings (which differ between equal runs)."""
    timing = {"seconds", "cpu_seconds", "steps_per_second", "min_ess_per_second"}
    return {k: v for k, v in diagnostics.items() if k not in timing}


def test_two_kinds():
    assert isinstance(_sampler(), ChainSampler) and not isinstance(_sampler(), IndependentSampler)
    for cls in (gl.SequentialBuilder, gl.ExactSampler, gl.VertexSampler, gl.QModelSampler):
        assert issubclass(cls, IndependentSampler)
    assert "ConvergenceWarning" in gl.__all__ and gl.ConvergenceWarning is ConvergenceWarning


@pytest.mark.parametrize("direction", ["coordinate", "mixed", "hitrun"])
def test_segments_continue_the_chain_bit_for_bit(direction):
    # refresh = 10 steps: the schedule cuts the chain at refresh steps, and the
    # segments run one after the other give the one long run exactly
    s = _sampler(direction=direction)
    plan = s.schedule(0, 9, pieces=5)
    assert len(plan) > 1 and sum(nb for nb, _ in plan) == 20 and sum(nk for _, nk in plan) == 9
    whole = s.start_chain(np.random.SeedSequence(5))
    one = s.advance(whole, 20, 9)
    st = s.start_chain(np.random.SeedSequence(5))
    parts = [s.advance(st, nb, nk) for nb, nk in plan]
    assert np.array_equal(np.concatenate(parts), one)
    assert st["step"] == whole["step"] == 20 + 9 * 5


def test_run_is_run_chains_and_sample_and_progress():
    s = _sampler()
    nets = _quiet(s.run, 17, seed=3)
    res = _quiet(s.run_chains, 9, seed=3, progress=True)  # progress cuts the chains into segments
    assert len(res) == 9 and res.x.shape == (2, 9, 10, 6)
    all_nets = res.networks()
    assert np.array_equal(all_nets.q1[:17], nets.q1) and np.array_equal(all_nets.s2[:17], nets.s2)
    gen = gl.Networks.concatenate(list(_quiet(lambda: list(s.sample(17, seed=3)))))
    assert np.array_equal(gen.q1, nets.q1) and np.array_equal(gen.effort["step"], nets.effort["step"])
    # discard / thin act per chain on the stored states
    part = res.networks(discard=3, thin=2)
    assert len(part) == 2 * 3 and np.array_equal(part.q1[:3], all_nets.q1[3:9:2])
    assert np.array_equal(part.effort["step"][:3], all_nets.effort["step"][3:9:2])
    tr = res.traces(discard=3, thin=2)
    assert all(v.shape == (2, 3) for v in tr.values())


def test_extend_continues_instead_of_rerunning():
    s = _sampler(refresh=5)  # every storing step is a refresh step: extension is exact
    res = _quiet(s.run_chains, 6, seed=4)
    steps = res.cost["steps"]
    _quiet(res.extend, 6)
    assert res.cost["steps"] == steps + 2 * 6 * 5  # no second burn-in
    longer = _quiet(s.run_chains, 12, seed=4)
    assert np.array_equal(res.x, longer.x)
    assert res.diagnostics["per_chain"] == 12


def test_ensemble_of_chains_equals_run_on_any_number_of_workers(tmp_path):
    s = _sampler()
    nets = _quiet(s.run, 17, seed=3)
    ref = _obs()
    for o in ref.values():
        o.accumulate(nets)
    one = _quiet(run_ensemble, s, _obs(), 17, seed=3, workers=1, chunk_size=3, progress=False)
    two = _quiet(run_ensemble, s, _obs(), 17, seed=3, workers=2, chunk_size=3, progress=False)
    for r in (one, two):
        assert r.count == 17
        # the same networks (the ensemble puts them in jackknife groups by chunk)
        assert np.array_equal(r["f"].state["counts"].sum(axis=0), ref["f"].state["counts"].sum(axis=0))
        assert r.diagnostics["max_rhat"] == s.diagnostics["max_rhat"]
    for k, v in one["stress"].state.items():
        assert np.array_equal(v, two["stress"].state[k], equal_nan=True), k
    assert np.array_equal(one["f"].state["counts"], two["f"].state["counts"])
    # interrupted after two chunks, then resumed: the same result and verdict
    ck = tmp_path / "ck.pkl"
    with pytest.raises(KeyboardInterrupt):
        _quiet(run_ensemble, s, _obs(), 17, seed=3, workers=1, chunk_size=3, checkpoint=ck, checkpoint_every=0,
               progress=False, _stop_after=2)
    back = _quiet(run_ensemble, s, _obs(), 17, seed=3, workers=1, chunk_size=3, checkpoint=ck, resume=True,
                  progress=False)
    assert np.array_equal(back["f"].state["counts"], one["f"].state["counts"])
    assert back.diagnostics["max_rhat"] == one.diagnostics["max_rhat"]
    assert load_result(ck).verdict() == one.verdict()


def test_ensemble_gives_one_verdict(recwarn):
    s = _sampler(thin=1, burn_in=0)  # far too short: not converged
    warnings.simplefilter("always", ConvergenceWarning)
    res = run_ensemble(s, _obs(), 40, seed=1, workers=1, chunk_size=4, progress=False)
    got = [w for w in recwarn if issubclass(w.category, ConvergenceWarning)]
    assert len(got) == 1 and str(got[0].message) == res.verdict()
    assert res.verdict().startswith("uniform chains: NOT converged (max R-hat")


def test_verdict_line():
    rng = np.random.default_rng(0)
    good = summarize({"x": rng.normal(size=(4, 500))})
    d = dict(chain_verdict(good), chains=4, per_chain=500)
    assert d["converged"] and d["min_ess_tail"] > 100
    line = convergence_verdict(d, label="uniform chains")
    assert line.startswith("uniform chains: converged (max R-hat 1.0") and "of 2000" in line
    stuck = np.cumsum(rng.normal(size=(4, 200)), axis=1) + 10 * np.arange(4)[:, None]
    bad = dict(chain_verdict(summarize({"y": stuck})), chains=4, per_chain=200)
    assert not bad["converged"] and bad["worst"] == "y"
    assert convergence_verdict(bad).startswith("chains: NOT converged") and "for y" in convergence_verdict(bad)
    assert "no convergence verdict" in convergence_verdict({"note": "fewer than 4 networks per chain"})


def test_tail_ess_sees_a_sticky_tail():
    rng = np.random.default_rng(1)
    x = rng.normal(size=(4, 1000))
    assert ess(x, "tail") > 1000
    # the upper tail visited in long blocks only: the bulk mixes, the tail does not
    y = x.copy()
    y[:, 400:520] = 3.0 + 0.01 * rng.normal(size=(4, 120))
    assert ess(y, "tail") < 0.2 * ess(x, "tail")


def test_cli_prints_one_verdict_line(tmp_path, capsys):
    from granlp.cli import main

    with warnings.catch_warnings():
        warnings.simplefilter("error", ConvergenceWarning)  # the command line prints it, it does not warn
        assert main(["sample", "--sampler", "uniform", "--width", "6", "--depth", "10", "--mu", "0.4", "--count", "8",
                     "--thin", "5", "--burn-in", "20", "--seed", "1", "--out", str(tmp_path / "u.npz"),
                     "--no-progress"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[-1].startswith("uniform chains: ") and "R-hat" in out[-1]


def test_adaptive_burn_in_and_thin_from_the_measured_autocorrelation():
    s = _sampler(thin=None, burn_in=None, refresh=None)  # the default: measured
    N = s.problem.n_beads
    n = 200  # enough networks for the ESS to be measured to about 20 %
    nets = _quiet(s.run, n, seed=2)
    t = s.diagnostics["tuned"]
    assert t["passed"] and t["pilot_rhat"] < 1.5
    assert t["thin"] == s.thin and t["thin"] % N == 0 and t["thin"] >= N * t["tau_sweeps"]
    assert t["burn_in"] == s.burn_in == t["pilot_sweeps"] * N
    assert t["pilot_sweeps"] // 2 >= PILOT_TAUS * t["tau_sweeps"]
    assert nets.info["thin"] is None and s.options()["burn_in"] is None
    assert nets.effort["step"][0] == t["burn_in"] + t["thin"]
    # thinning by the autocorrelation time: the stored networks are nearly independent
    assert s.diagnostics["min_ess_bulk"] > 0.4 * n
    # the ensemble runs the same pilot and then the same chains
    ref = ChargeDistribution()
    ref.accumulate(nets)
    fresh = _sampler(thin=None, burn_in=None, refresh=None)
    res = _quiet(run_ensemble, fresh, {"f": ChargeDistribution()}, n, seed=2, workers=1, chunk_size=25, progress=False)
    assert np.array_equal(res["f"].state["counts"].sum(axis=0), ref.state["counts"].sum(axis=0))
    assert res.diagnostics["tuned"] == t
    # and on two worker processes, the pilot's chains included
    two = _sampler(thin=None, burn_in=None, refresh=None)
    res2 = _quiet(run_ensemble, two, {"f": ChargeDistribution()}, n, seed=2, workers=2, chunk_size=25, progress=False)
    assert np.array_equal(res2["f"].state["counts"].sum(axis=0), ref.state["counts"].sum(axis=0))
    assert res2.diagnostics["tuned"] == t


def test_resumed_ensemble_does_not_rerun_the_pilot(tmp_path, monkeypatch):
    # the pilot's progress is in the checkpoint: a run interrupted in its pilot continues
    # it after the last round it saved, a run interrupted later does not run it again,
    # and both end with the networks, estimates and verdict of the uninterrupted run
    import granlp.samplers.uniform as U

    kw = dict(thin=None, burn_in=None, refresh=None)
    real, calls, stop = U.pilot_round, [], [0]

    def counted(*a):
        calls.append(1)
        if len(calls) == stop[0]:
            raise KeyboardInterrupt("stopped in the pilot")
        return real(*a)

    monkeypatch.setattr(U, "pilot_round", counted)
    run = dict(seed=4, workers=1, chunk_size=5, progress=False)
    ref = _quiet(run_ensemble, _sampler(**kw), _obs(), 40, **run)
    total = len(calls)
    assert total >= 3 * 2  # chains 2, rounds >= 3
    ck = tmp_path / "ck.pkl"

    def same(res):
        for name in ref.observables:
            for k, v in ref[name].state.items():
                assert np.array_equal(res[name].state[k], v, equal_nan=True), (name, k)
        assert _untimed(res.diagnostics) == _untimed(ref.diagnostics)
        assert res.diagnostics["tuned"] == ref.diagnostics["tuned"] and res.diagnostics["max_rhat"] > 0

    # stopped in the third round: two rounds are saved and are not run again
    calls.clear()
    stop[0] = 2 * 2 + 1
    with pytest.raises(KeyboardInterrupt):
        _quiet(run_ensemble, _sampler(**kw), _obs(), 40, checkpoint=ck, checkpoint_every=0, **run)
    part = load_result(ck)
    assert part.count == 0 and not part.complete
    assert part.pilot_sweeps > 0 and part.summary()["pilot_sweeps_so_far"] == part.pilot_sweeps
    other = tmp_path / "copy.pkl"
    other.write_bytes(ck.read_bytes())
    calls.clear()
    stop[0] = 0
    same(_quiet(run_ensemble, _sampler(**kw), _obs(), 40, checkpoint=ck, resume=True, **run))
    assert len(calls) == total - 2 * 2
    # stopped after two segments: no pilot round at all on resume, nor on resuming the finished run
    ck.unlink()
    with pytest.raises(KeyboardInterrupt):
        _quiet(run_ensemble, _sampler(**kw), _obs(), 40, checkpoint=ck, checkpoint_every=3600, _stop_after=2, **run)
    calls.clear()
    same(_quiet(run_ensemble, _sampler(**kw), _obs(), 40, checkpoint=ck, resume=True, **run))
    same(_quiet(run_ensemble, _sampler(**kw), _obs(), 40, checkpoint=ck, resume=True, **run))
    assert calls == []
    # the pilot continued in worker processes (they run the module's own pilot_round)
    monkeypatch.undo()
    same(_quiet(run_ensemble, _sampler(**kw), _obs(), 40, checkpoint=other, resume=True, **dict(run, workers=2)))


def test_cli_interrupted_in_the_pilot_says_so(tmp_path, monkeypatch, capsys):
    import granlp.samplers.uniform as U
    from granlp.cli.ensemble import main

    real, calls = U.pilot_round, []

    def stop(*a):
        calls.append(1)
        if len(calls) == 9:
            raise KeyboardInterrupt("stopped in the pilot")
        return real(*a)

    monkeypatch.setattr(U, "pilot_round", stop)
    out = tmp_path / "u.npz"
    args = ["--sampler", "uniform", "--width", "6", "--depth", "10", "--mu", "0.4", "--count", "40", "--seed", "1",
            "--workers", "1", "--checkpoint-every", "0", "--no-progress", "--out", str(out)]
    assert main(args) == 130
    err = capsys.readouterr().err
    sweeps = load_result(out).pilot_sweeps
    assert sweeps > 0 and f"0/40 networks (and {sweeps} sweeps per chain of the pilot) saved" in err
    monkeypatch.undo()
    assert main(args + ["--resume"]) == 0 and load_result(out).complete


def test_resume_with_a_larger_count_continues_the_chains(tmp_path, monkeypatch):
    # a run of 4 networks resumed with count 8 (finished, or interrupted after one
    # segment): only the new stored states are run, and the networks and the verdict
    # are those of a fresh run of 8 with the same chunk size; counts that are not
    # multiples of the chains, smaller counts and another chunk size are refused (the
    # segments of the first 4 are not those a run of 8 would cut: the run keeps its counts)
    from granlp.ensemble.checkpoint import CheckpointError

    s = _sampler()  # 2 chains
    run = dict(seed=5, workers=1, progress=False)
    fresh = _quiet(run_ensemble, s, _obs(), 8, chunk_size=1, **run)
    stored, real = [], ChainSampler.segment

    def counted(self, state, n_burn, n_keep, chain=0):
        stored.append(n_keep)
        return real(self, state, n_burn, n_keep, chain=chain)

    for stop in (None, 1):
        ck = tmp_path / f"ck{stop}.pkl"
        if stop is None:
            _quiet(run_ensemble, s, _obs(), 4, chunk_size=1, checkpoint=ck, **run)
        else:
            with pytest.raises(KeyboardInterrupt):
                _quiet(run_ensemble, s, _obs(), 4, chunk_size=1, checkpoint=ck, checkpoint_every=0, _stop_after=stop,
                       **run)
        done = load_result(ck).count
        monkeypatch.setattr(ChainSampler, "segment", counted)
        stored.clear()
        grown = _quiet(run_ensemble, s, _obs(), 8, checkpoint=ck, resume=True, **run)
        monkeypatch.undo()
        assert grown.count == 8 and load_result(ck).complete and load_result(ck).requested == 8
        assert sum(stored) == 8 - done
        assert np.array_equal(grown["f"].state["counts"].sum(axis=0), fresh["f"].state["counts"].sum(axis=0))
        assert _untimed(grown.diagnostics) == _untimed(fresh.diagnostics)
    for count, kw, why in ((9, {}, "multiples of its 2 chains"), (6, {}, "larger count only"),
                           (12, {"chunk_size": 2}, "differs in chunk_size")):
        with pytest.raises(CheckpointError, match=why):
            _quiet(run_ensemble, s, _obs(), count, checkpoint=ck, resume=True, **kw, **run)
    # the default measured schedule: the pilot is not run again either
    import granlp.samplers.uniform as U

    kw = dict(thin=None, burn_in=None, refresh=None)
    ck = tmp_path / "adaptive.pkl"
    _quiet(run_ensemble, _sampler(**kw), _obs(), 20, chunk_size=5, checkpoint=ck, **run)
    monkeypatch.setattr(U, "pilot_round", None)  # calling it would fail
    grown = _quiet(run_ensemble, _sampler(**kw), _obs(), 40, checkpoint=ck, resume=True, **run)
    monkeypatch.undo()
    fresh = _quiet(run_ensemble, _sampler(**kw), _obs(), 40, chunk_size=5, **run)
    assert np.array_equal(grown["f"].state["counts"].sum(axis=0), fresh["f"].state["counts"].sum(axis=0))
    assert grown.diagnostics["tuned"] == fresh.diagnostics["tuned"]
    assert grown.diagnostics["max_rhat"] == fresh.diagnostics["max_rhat"]


def test_adaptive_pilot_is_at_least_the_given_burn_in():
    s = _sampler(thin=None, burn_in=6000, refresh=None)
    _quiet(s.run, 8, seed=2)
    assert s.tuned["burn_in"] == s.burn_in >= 6000 and s.options()["burn_in"] == 6000
    _quiet(s.run, 8, seed=2)  # a second run tunes afresh from the same floor
    assert s.burn_in == s.tuned["burn_in"] and s.tuned["pilot_sweeps"] * s.problem.n_beads <= max(6000, s.burn_in)


def test_default_segments_per_chain():
    from granlp.ensemble import default_chunk_size

    s = _sampler()  # 2 chains
    assert default_chunk_size(200, 20, s) == 13  # ceil(100 / 8) stored networks per segment
    assert default_chunk_size(200, 20) == 2  # independent draws: unchanged



def _ar1(rng, shape, rho):
    # stationary AR(1) draws, unit variance, along the last axis
    x = np.empty(shape)
    x[..., 0] = rng.standard_normal(shape[:-1])
    e = rng.standard_normal(shape) * np.sqrt(1 - rho ** 2)
    for k in range(1, shape[-1]):
        x[..., k] = rho * x[..., k - 1] + e[..., k]
    return x


def test_pilot_test_passes_stationary_chains_and_stops_a_displaced_one():
    # a pilot's second half: 11 quantities, 4 chains of 160 states of an AR(1) process
    # with tau = 13 sweeps.  Stationary chains are calm (R-hat within its noise) in at
    # least 95 % of pilots; one chain displaced by 3 standard deviations (stuck
    # elsewhere, or its start not forgotten) lowers the ESS, so the measured tau grows
    # and the half is too short for PILOT_TAUS of them, or R-hat is above its limit
    from granlp.samplers.uniform import pilot_test

    rng = np.random.default_rng(5)
    rho = 12 / 14
    reps, calm, passed = 100, 0, 0
    for _ in range(reps):
        x = {f"q{k}": _ar1(rng, (4, 160), rho) for k in range(11)}
        tau, rh, ok = pilot_test(x)
        calm += ok
        assert 5 < tau < 60  # the largest of 11 noisy estimates of 13
        for v in x.values():
            v[0] += 3.0
        tau, rh, ok = pilot_test(x)
        passed += ok and 160 >= PILOT_TAUS * tau
    assert calm >= 0.95 * reps
    assert passed <= 0.05 * reps
