"""The ensemble runner: worker-count independence, resume after interruption (also
after a real kill of a running process), dask, and the command line."""

import os
import pickle
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from granlp import Problem, SequentialBuilder, slab
from granlp.ensemble import CheckpointError, load_result, run_chunk, run_ensemble
from granlp.samplers.base import _children, _fresh, seed_sequence
from granlp.cli.ensemble import main as ensemble_main
from granlp.observables import (
    ChargeDistribution,
    ChargeFluctuations,
    CollectionProfile,
    RedistributionDistribution,
    StressField,
)


def make_obs():
    return {"f": ChargeDistribution(), "sigma": ChargeFluctuations(), "pi": RedistributionDistribution(),
            "beta": CollectionProfile(), "stress": StressField()}


@pytest.fixture(scope="module")
def sampler():
    return SequentialBuilder(Problem.create(slab(12, 30), 0.3))


def assert_same(r1, r2):
    assert set(r1.observables) == set(r2.observables)
    for name in r1.observables:
        a, b = r1[name].state, r2[name].state
        assert set(a) == set(b)
        for k in a:
            assert np.array_equal(a[k], b[k]), (name, k)


@pytest.fixture(scope="module")
def reference(sampler):
    return run_ensemble(sampler, make_obs(), 60, seed=11, workers=1, chunk_size=4, progress=False)


def test_reference_run(reference):
    assert reference.complete and reference.count == 60
    assert reference["f"].n_networks == 60
    # chunk k went to group k % 20: 15 chunks -> 15 non-empty groups
    assert (reference["f"].counts > 0).sum() == 15
    s = reference.summary()
    assert s["networks"] == 60 and np.isfinite(s["sigma_f"]) and np.isfinite(s["K"])
    assert reference.effort["draws"] >= 60 * 12 * 30
    assert reference.cost_per_network() > 0


def test_result_does_not_depend_on_the_number_of_workers(sampler, reference):
    two = run_ensemble(sampler, make_obs(), 60, seed=11, workers=2, chunk_size=4, progress=False)
    assert_same(reference, two)


def test_same_networks_as_the_sampler(sampler, reference):
    # the runner's networks are the sampler's own stream: (seed, k) -> network k
    obs = ChargeDistribution()
    for k, net in enumerate(sampler.sample(60, seed=11)):
        obs.accumulate(net, group=k // 4)
    assert np.array_equal(obs.state["counts"], reference["f"].state["counts"])


def test_chunk_sends_back_one_group_only(sampler):
    res = run_chunk(sampler, make_obs(), 11, (), 3, 12, 16)
    assert res["n"] == 4
    g, st, geom, law = res["states"]["f"]
    assert g == 3 and st["_n"] == 4 and st["counts"].ndim == 1
    # what travels is small: no network inside
    assert len(pickle.dumps(res)) < 200_000


def test_interrupted_run_resumes_to_the_same_result(sampler, reference, tmp_path):
    ck = tmp_path / "run.pkl"
    with pytest.raises(KeyboardInterrupt):
        run_ensemble(sampler, make_obs(), 60, seed=11, workers=1, chunk_size=4, progress=False,
                     checkpoint=ck, checkpoint_every=3600, _stop_after=5)
    part = load_result(ck)
    assert part.count == 20 and not part.complete
    res = run_ensemble(sampler, make_obs(), 60, workers=2, chunk_size=4, progress=False,
                       checkpoint=ck, resume=True)
    assert_same(reference, res)
    assert load_result(ck).complete
    # resuming a finished run computes nothing more and gives the same again
    again = run_ensemble(sampler, make_obs(), 60, workers=1, chunk_size=4, progress=False, checkpoint=ck, resume=True)
    assert_same(reference, again)


def test_interrupt_in_a_pool_keeps_the_finished_chunks(sampler, reference, tmp_path):
    # the checkpoint is written only by the interruption (checkpoint_every is huge):
    # every chunk that finished, in order or not, is in it
    ck = tmp_path / "pool.pkl"
    with pytest.raises(KeyboardInterrupt):
        run_ensemble(sampler, make_obs(), 60, seed=11, workers=2, chunk_size=4, progress=False,
                     checkpoint=ck, checkpoint_every=1e9, _stop_after=3)
    from granlp.ensemble import load_checkpoint

    data = load_checkpoint(ck)
    assert data["merged"] * 4 + 4 * len(data["pending"]) >= 12
    res = run_ensemble(sampler, make_obs(), 60, workers=1, chunk_size=4, progress=False, checkpoint=ck, resume=True)
    assert_same(reference, res)


def test_resume_refuses_another_run(sampler, tmp_path):
    ck = tmp_path / "run.pkl"
    run_ensemble(sampler, make_obs(), 8, seed=1, workers=1, chunk_size=4, progress=False, checkpoint=ck)
    with pytest.raises(CheckpointError, match="larger count only"):
        run_ensemble(sampler, make_obs(), 6, workers=1, chunk_size=4, progress=False, checkpoint=ck, resume=True)
    with pytest.raises(CheckpointError, match="seed"):
        run_ensemble(sampler, make_obs(), 8, seed=2, workers=1, chunk_size=4, progress=False, checkpoint=ck, resume=True)
    other = SequentialBuilder(Problem.create(slab(12, 30), 0.4))
    with pytest.raises(CheckpointError, match="problem"):
        run_ensemble(other, make_obs(), 8, workers=1, chunk_size=4, progress=False, checkpoint=ck, resume=True)


def test_resume_with_a_larger_count_adds_chunks(sampler, reference, tmp_path, monkeypatch):
    # 20 networks in chunks of 4, then resumed to 60: bit for bit the 60-network run
    # with that chunk size, only the new chunks drawn; a saved count that ends inside
    # a chunk cannot grow (its last chunk is short)
    ck = tmp_path / "run.pkl"
    run_ensemble(sampler, make_obs(), 20, seed=11, workers=1, chunk_size=4, progress=False, checkpoint=ck)
    drawn = []
    real = SequentialBuilder._draw

    def counted(self, rng):
        drawn.append(1)
        return real(self, rng)

    monkeypatch.setattr(SequentialBuilder, "_draw", counted)
    grown = run_ensemble(sampler, make_obs(), 60, workers=1, progress=False, checkpoint=ck, resume=True)
    monkeypatch.undo()
    assert_same(reference, grown)
    assert grown.count == 60 and load_result(ck).complete and len(drawn) == 40
    short = tmp_path / "short.pkl"
    run_ensemble(sampler, make_obs(), 10, seed=11, workers=1, chunk_size=4, progress=False, checkpoint=short)
    with pytest.raises(CheckpointError, match="multiple of its chunk size 4"):
        run_ensemble(sampler, make_obs(), 60, workers=1, progress=False, checkpoint=short, resume=True)


def test_unpicklable_sampler_is_refused_for_worker_processes():
    # a sampler that cannot be pickled (here: a class defined in a function) cannot go
    # to a process pool: one clear error before anything runs; in this process it runs
    from granlp.errors import InvalidParameterError

    class Local(SequentialBuilder):
        pass

    s = Local(Problem.create(slab(6, 8), 0.3))
    with pytest.raises(InvalidParameterError, match="cannot be sent to worker processes.*workers=1"):
        run_ensemble(s, make_obs(), 8, seed=1, workers=2, progress=False)
    assert run_ensemble(s, make_obs(), 8, seed=1, workers=1, progress=False).count == 8


def _cli_args(out, count, extra=()):
    return ["--mu", "0.3", "--width", "12", "--depth", "30", "--count", str(count), "--seed", "5",
            "--chunk-size", "5", "--workers", "1", "--checkpoint-every", "0", "--no-progress",
            "--out", str(out), *extra]


def test_killed_process_resumes_to_the_same_result(tmp_path):
    count = 800
    ref_out = tmp_path / "ref.pkl"
    out = tmp_path / "killed.pkl"
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen([sys.executable, "-m", "granlp.cli", "ensemble", *_cli_args(out, count)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env)
    try:
        deadline = time.monotonic() + 120
        n = 0
        while time.monotonic() < deadline and proc.poll() is None:
            if out.exists():
                try:
                    n = load_result(out).count
                except CheckpointError:
                    n = 0
                if n >= 20:
                    break
            time.sleep(0.05)
        assert proc.poll() is None, "the run finished before it could be killed: make it longer"
        proc.send_signal(signal.SIGKILL)
        proc.wait(30)
    finally:
        if proc.poll() is None:
            proc.kill()
    part = load_result(out)
    assert 20 <= part.count < count
    assert ensemble_main(_cli_args(out, count, ["--resume"])) == 0
    assert ensemble_main(_cli_args(ref_out, count)) == 0
    assert_same(load_result(ref_out), load_result(out))


def test_cli_refuses_to_overwrite_and_prints_summary(tmp_path, capsys):
    out = tmp_path / "r.pkl"
    assert ensemble_main(_cli_args(out, 10, ["--json", str(tmp_path / "s.json")])) == 0
    assert "sigma_f" in capsys.readouterr().out
    assert (tmp_path / "s.json").exists()
    assert ensemble_main(_cli_args(out, 10)) == 2
    assert ensemble_main(["--mu", "0.3", "--summary", str(out)]) == 0
    assert "10/10 networks" in capsys.readouterr().out
    assert ensemble_main(_cli_args(out, 10, ["--resume", "--observables", "f"])) == 2  # another run


def test_cli_resume_to_a_larger_count(tmp_path, capsys):
    # --resume with a larger --count continues the saved run: the result of a fresh
    # run of that count; a smaller count is refused with one line (exit 2)
    out, fresh = tmp_path / "grown.npz", tmp_path / "fresh.npz"
    assert ensemble_main(_cli_args(out, 10)) == 0
    assert ensemble_main(_cli_args(out, 20, ["--resume"])) == 0
    assert ensemble_main(_cli_args(fresh, 20)) == 0
    assert load_result(out).count == 20
    assert_same(load_result(fresh), load_result(out))
    capsys.readouterr()
    assert ensemble_main(_cli_args(out, 15, ["--resume"])) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "larger count only" in err[0]


def test_registered_in_granlp_cli(tmp_path):
    from granlp.cli import main

    out = tmp_path / "g.pkl"
    args = ["ensemble", *_cli_args(out, 6), "--observables", "f,beta"]
    assert main(args) == 0
    assert set(load_result(out).observables) == {"f", "beta"}


def test_dask_local_cluster_gives_the_same_result(sampler, reference):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        res = run_ensemble(sampler, make_obs(), 60, seed=11, executor=client, chunk_size=4, progress=False)
    assert_same(reference, res)


@pytest.mark.parametrize("root", [0, 12345, np.random.SeedSequence(7, spawn_key=(3, 1)), "spawned"])
def test_chunk_seeds_are_the_children_of_the_root(root):
    # a chunk's networks are seeded by children start .. start + count - 1 of the root,
    # made directly: the same sequences as spawning all children up to them
    if isinstance(root, str):
        root = np.random.SeedSequence(99)
        root.spawn(5)  # (a root that has spawned children already: they do not count)
    ss = seed_sequence(root)
    for start, count in ((0, 3), (7, 4), (250, 2)):
        got = _children(ss, start, count)
        want = _fresh(ss).spawn(start + count)[start:]
        assert [c.spawn_key for c in got] == [c.spawn_key for c in want]
        for a, b in zip(got, want):
            assert a.entropy == b.entropy
            np.testing.assert_array_equal(a.generate_state(8), b.generate_state(8))
    s = SequentialBuilder(Problem.create(slab(6, 8), 0.3))
    nets = list(s.sample(3, root, start=4))
    whole = list(s.sample(7, root))[4:]
    for a, b in zip(nets, whole):
        np.testing.assert_array_equal(np.asarray(a.s1), np.asarray(b.s1))
