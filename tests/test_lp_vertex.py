"""lp-vertex sampler and the feasible / envelope commands."""

import numpy as np
import pytest

import granlp as gl
from granlp.cli import main
from granlp.samplers import get_sampler
from granlp.samplers.vertex import VertexSampler, duplicate_vertices


@pytest.mark.parametrize("backend", ["highs", "clarabel"])
def test_vertex_sampler_networks_pass_and_are_vertices(backend):
    pr = gl.Problem.create(gl.slab(8, 15), 0.4)
    s = get_sampler("lp-vertex")(pr, backend=backend)
    nets = s.run(3, seed=11)
    assert gl.check(nets).ok
    assert nets.sampler == "lp-vertex"
    # a vertex has at least as many active contact constraints as beads
    assert np.all(nets.effort["n_active"] >= pr.n_beads)
    # HiGHS by crossover, Clarabel by purification: exact vertices
    assert np.all(nets.effort["vertex"] == 1)
    assert not duplicate_vertices(nets).any()
    # the same seed gives the same networks
    again = VertexSampler(pr, backend=backend).run(3, seed=11)
    np.testing.assert_allclose(again.q1, nets.q1, atol=1e-6 * pr.geometry.layer_load()[-1])


def test_backends_give_the_same_vertex():
    pr = gl.Problem.create(gl.slab(8, 15), 0.4)
    h = VertexSampler(pr, backend="highs").run(2, seed=4)
    c = VertexSampler(pr, backend="clarabel").run(2, seed=4)
    # purified interior point = crossover vertex, to rounding
    for k in ("q1", "q2", "s1", "s2"):
        np.testing.assert_allclose(getattr(c, k), getattr(h, k), rtol=0, atol=1e-9 * pr.geometry.layer_load()[-1])
    np.testing.assert_array_equal(c.effort["n_active"], h.effort["n_active"])
    # without purification the interior point is only near the vertex
    raw = VertexSampler(pr, backend="clarabel")
    raw.lp.purify_ipm = False
    r = raw.run(1, seed=4)
    assert r.effort["vertex"][0] == 0
    assert 1e-14 < np.abs(r.q1 - h.q1[:1]).max() < 1e-4


def test_mu_zero_every_objective_gives_the_same_vertex():
    pr = gl.Problem.create(gl.slab(5, 6), 0.0)
    nets = VertexSampler(pr).run(3, seed=1)
    np.testing.assert_array_equal(duplicate_vertices(nets), [False, True, True])
    # a property of the networks, not of the sampler object that drew them
    a = VertexSampler(pr).run(1, seed=1)
    b = VertexSampler(pr).run(2, seed=2)
    np.testing.assert_array_equal(duplicate_vertices(gl.Networks.concatenate([a, b])), [False, True, True])


def test_objective_distributions_differ():
    pr = gl.Problem.create(gl.slab(8, 15), 0.4)
    rng = np.random.default_rng(0)
    s_p = VertexSampler(pr, objective="p")
    s_all = VertexSampler(pr, objective="all")
    c_p = s_p.random_objective(rng)
    assert np.all(c_p[0::4] == 0) and np.all(c_p[2::4] == -c_p[3::4])
    c_all = s_all.random_objective(rng)
    assert np.all(c_all[0::4] != 0)
    with pytest.raises(gl.InvalidParameterError):
        VertexSampler(pr, objective="uniform")


def test_cli_sample_feasible_envelope(tmp_path, capsys):
    out = tmp_path / "v.npz"
    assert main(["sample", "--sampler", "lp-vertex", "--backend", "clarabel", "--width", "6", "--depth", "8",
                 "--mu", "0.4", "--count", "2", "--seed", "3", "--out", str(out)]) == 0
    assert main(["check", str(out)]) == 0
    # heap with a strong bias: no network, exit 1 with a verified certificate
    assert main(["feasible", "--geometry", "heap", "--base", "10", "--mu", "0.4", "--bias", "1.275"]) == 1
    assert "certificate verified" in capsys.readouterr().out
    assert main(["feasible", "--geometry", "heap", "--base", "10", "--mu", "0.4", "--bias", "-1.275"]) == 0
    assert main(["feasible", "--width", "6", "--depth", "8", "--mu", "0.4", "--fix-from", str(out),
                 "--fix-layers", "3", "--require-charge", "7", "0", "1e4"]) == 1
    env = tmp_path / "e.npz"
    assert main(["envelope", "--width", "6", "--depth", "8", "--mu", "0.4", "--out", str(env),
                 "--ensemble", str(out), "--method", "primal"]) == 0
    assert "inside the envelope" in capsys.readouterr().out
    assert main(["feasible", "--width", "6", "--depth", "8", "--mu", "0.4", "--fix-layers", "2"]) == 2


@pytest.mark.slow
@pytest.mark.parametrize("backend", ["clarabel", "highs"])
def test_15x1000_vertex_is_exact(backend):
    """15 x 1000: one verified exact vertex (speed is measured in scripts/bench_lp.py, not here)."""
    pr = gl.Problem.create(gl.slab(15, 1000), 0.4)
    nets = VertexSampler(pr, backend=backend).run(1, seed=7)
    assert gl.check(nets).ok
    assert nets.effort["vertex"][0] == 1
    assert nets.effort["n_active"][0] >= pr.n_beads
