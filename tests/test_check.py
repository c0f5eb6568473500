"""The shared checker: the compiled core against the NumPy reference, and its verdicts.

Both implementations must give the same report, bit for bit (verdict, counts, which
bead, which condition, the residuals), on valid networks from every sampler and
geometry, and on tampered ones.  The checker's physics comes from the network's
``model``, not from the name of the sampler.
"""

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import granlp as gl
from granlp.check import check

#: name -> (geometry factory, mu, bias, sampler name, options, count)
CASES = {
    "slab": (lambda: gl.slab(15, 60), 0.4, 0.0, "sequential", {}, 3),
    "slab-mu0": (lambda: gl.slab(15, 40), 0.0, 0.0, "sequential", {}, 2),
    "heap-bias": (lambda: gl.heap(31), 0.2, 1.275, "sequential", {}, 2),
    "lid": (lambda: gl.slab(15, 20, lid=3.0), 0.3, 0.0, "sequential", {}, 2),
    "overload": (lambda: gl.slab(20, 15, lid=1.0, overload=(10, 10.0), weight=0.0), 0.4, 0.0, "sequential", {}, 2),
    "disorder": (lambda: gl.slab(15, 40, disorder=3.0, disorder_seed=1), 0.3, 0.0, "sequential", {}, 2),
    "disorder-heap": (lambda: gl.heap(21, disorder=4.0, disorder_seed=2), 0.3, 0.0, "sequential", {}, 2),
    "exact": (lambda: gl.slab(10, 20), 0.3, 0.0, "exact", {}, 2),
    "uniform": (lambda: gl.slab(6, 10), 0.4, 0.0, "uniform", {"chains": 2, "thin": 5, "burn_in": 20}, 4),
    "qmodel-slab": (lambda: gl.slab(15, 60), 0.4, 0.0, "qmodel", {}, 3),
    "qmodel-heap": (lambda: gl.heap(21), 0.4, 0.0, "qmodel", {}, 2),
}


@pytest.fixture(scope="module")
def networks():
    out = {}
    for name, (geometry, mu, bias, sampler, options, count) in CASES.items():
        problem = gl.Problem.create(geometry(), mu, bias)
        out[name] = gl.get_sampler(sampler)(problem, **options).run(count, seed=7)
    return out


def _same(a, b):
    """Equal, NaN equal to NaN (floats compared exactly)."""
    if isinstance(a, float) and isinstance(b, float):
        return a == b or (math.isnan(a) and math.isnan(b))
    if isinstance(a, tuple):
        return isinstance(b, tuple) and len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    return a == b


def both(nets, **kw):
    """Reports of the compiled and the reference checker, asserted identical."""
    fast = check(nets, jit=True, **kw)
    ref = check(nets, jit=False, **kw)
    assert fast.ok == ref.ok
    assert (fast.n_networks, fast.n_bad_networks, fast.n_violations) == (ref.n_networks, ref.n_bad_networks, ref.n_violations)
    assert np.array_equal(fast.bad_networks, ref.bad_networks)
    assert list(fast.max_residual) == list(ref.max_residual)
    for k in ref.max_residual:
        assert _same(fast.max_residual[k], ref.max_residual[k]), (k, fast.max_residual[k], ref.max_residual[k])
    assert _same(fast.worst, ref.worst), (fast.worst, ref.worst)
    assert str(fast) == str(ref)
    return fast


def tampered(nets, field, k, z, i, value):
    """A copy of ``nets`` with ``field[k, z, i] = value``."""
    arrays = {f: getattr(nets, f).copy() for f in gl.network.FORCE_KEYS}
    arrays[field][k, z, i] = value
    return gl.Networks(nets.problem, *(arrays[f] for f in gl.network.FORCE_KEYS), sampler=nets.sampler, model=nets.model)


def some_bead(nets, k=0, frac=0.5):
    """An existing bead of network ``k`` with a nonzero force, about ``frac`` down."""
    mask = nets.geometry.mask
    zs, is_ = np.nonzero(mask & (np.abs(nets.q1[k]) > 0.1))
    j = min(int(frac * len(zs)), len(zs) - 1)
    return int(zs[j]), int(is_[j])


@pytest.mark.parametrize("name", list(CASES))
def test_valid_networks_pass_identically(networks, name):
    nets = networks[name]
    assert nets.model == ("scalar" if name.startswith("qmodel") else "vector")
    report = both(nets)
    assert report.ok and report.n_violations == 0 and report.worst is None
    eq = [v for k, v in report.max_residual.items() if "balance" in k]
    assert 0 <= max(eq) < 1e-12


@pytest.mark.parametrize("name", list(CASES))
@pytest.mark.parametrize("how", ["perturb", "flip", "nan", "inf"])
def test_tampered_networks_fail_identically(networks, name, how):
    nets = networks[name]
    k = len(nets) - 1
    z, i = some_bead(nets, k)
    field = "s1" if how == "flip" and nets.model == "vector" else "q1"
    old = getattr(nets, field)[k, z, i]
    value = {"perturb": old + 1e-6, "flip": -old, "nan": np.nan, "inf": np.inf}[how]
    report = both(tampered(nets, field, k, z, i, value))
    assert not report.ok and list(report.bad_networks) == [k]
    wk, wz, wi, what, rel = report.worst
    assert wk == k and wz in (z, z + 1)  # the bead itself or one it presses on
    if how in ("nan", "inf"):
        assert (wz, wi, rel) == (z, i, math.inf) and report.n_violations >= (5 if nets.model == "scalar" else 9)


@pytest.mark.parametrize("name", ["slab", "heap-bias", "disorder", "exact"])
def test_coulomb_violation(networks, name):
    """Valid at its mu, the same forces break the Coulomb cone at a smaller mu (balance holds)."""
    nets = networks[name]
    strict = gl.Problem.create(nets.geometry, 0.05, nets.law.bias)
    report = both(gl.Networks(strict, nets.q1, nets.q2, nets.s1, nets.s2))
    assert not report.ok and "Coulomb" in report.worst[3]
    assert max(v for k, v in report.max_residual.items() if "balance" in k) < 1e-12


@pytest.mark.parametrize("name", ["slab", "overload", "disorder", "qmodel-slab"])
def test_pulling_contact(networks, name):
    nets = networks[name]
    z, i = some_bead(nets, 0, 0.3)
    report = both(tampered(nets, "q1", 0, z, i, -abs(nets.q1[0, z, i])))
    assert not report.ok
    assert report.max_residual["n1 >= 0" if nets.model == "vector" else "q1 >= 0"] > 0


def test_force_on_a_missing_bead(networks):
    nets = networks["heap-bias"]
    z, i = map(int, np.argwhere(~nets.geometry.mask)[3])
    report = both(tampered(nets, "s2", 1, z, i, 1e-30))
    assert not report.ok and report.n_violations == 1
    assert report.worst == (1, z, i, "force on a bead that does not exist", math.inf)


def test_negative_atol_refused_and_zero_tolerance(networks):
    nets = networks["slab"]
    for jit in (True, False):
        with pytest.raises(gl.InvalidParameterError, match="atol must be a finite number >= 0"):
            check(nets, atol=-1.0, jit=jit)
    strict = both(nets, rtol=0.0, atol=0.0)
    assert strict.n_violations == check(nets, rtol=0.0, atol=0.0, jit=False).n_violations


def test_physics_follows_the_model_not_the_sampler_name(networks):
    q = networks["qmodel-slab"]
    # the same forces declared vector: torque and horizontal balance fail
    as_vector = gl.Networks(q.problem, q.q1, q.q2, q.s1, q.s2, sampler="qmodel", model="vector")
    report = both(as_vector)
    assert not report.ok and "vertical balance" in report.max_residual and "torque balance" in report.max_residual
    # a scalar network under another sampler's name is still checked as scalar
    renamed = gl.Networks(q.problem, q.q1, q.q2, q.s1, q.s2, sampler="anything", model="scalar")
    assert both(renamed).ok
    # a vector network declared scalar fails (s != 0)
    v = networks["slab"]
    report = both(gl.Networks(v.problem, v.q1, v.q2, v.s1, v.s2, sampler="sequential", model="scalar"))
    assert not report.ok and report.worst[3].startswith("s")


def test_model_is_validated_and_kept(networks):
    q = networks["qmodel-heap"]
    with pytest.raises(gl.errors.InvalidParameterError, match="model must be one of vector, scalar"):
        gl.Networks(q.problem, q.q1, q.q2, q.s1, q.s2, model="tensor")
    assert q[0].model == "scalar" and gl.Networks.concatenate([q, q]).model == "scalar"
    with pytest.raises(ValueError, match="different models"):
        gl.Networks.concatenate([q, gl.Networks(q.problem, q.q1, q.q2, q.s1, q.s2, sampler="qmodel")])


def test_model_in_the_file(networks, tmp_path):
    q = networks["qmodel-slab"]
    back = gl.load(q.save(tmp_path / "q.npz"))
    assert back.model == "scalar" and check(back).ok
    v = networks["slab"]
    assert gl.load(v.save(tmp_path / "v.npz")).model == "vector"


def test_file_without_model_field(networks, tmp_path):
    """Older files: scalar when s = 0 everywhere and the sampler declares the scalar model."""
    for name, expected in (("qmodel-slab", "scalar"), ("slab", "vector")):
        d = networks[name].to_dict()
        del d["model"]
        np.savez(tmp_path / f"{name}.npz", **d)
        back = gl.load(tmp_path / f"{name}.npz")
        assert back.model == expected and check(back).ok
    # s = 0 alone does not make a network scalar: a vector sampler's name keeps it vector
    d = networks["qmodel-slab"].to_dict()
    del d["model"]
    d["sampler"] = np.str_("sequential")
    np.savez(tmp_path / "renamed.npz", **d)
    assert gl.load(tmp_path / "renamed.npz").model == "vector"


def test_bad_model_field_in_a_file(networks, tmp_path):
    d = networks["slab"].to_dict()
    d["model"] = np.str_("tensor")
    np.savez(tmp_path / "bad.npz", **d)
    with pytest.raises(gl.NetworkFileError, match="model must be one of vector, scalar"):
        gl.load(tmp_path / "bad.npz")


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    name=st.sampled_from(["slab", "heap-bias", "disorder", "overload", "qmodel-heap"]),
    field=st.sampled_from(["q1", "q2", "s1", "s2"]),
    where=st.floats(0.0, 1.0),
    delta=st.one_of(st.floats(-10.0, 10.0), st.sampled_from([1e-12, -1e-9, 1e-6, np.nan, -np.inf])),
)
def test_random_tampering(networks, name, field, where, delta):
    nets = networks[name]
    z, i = some_bead(nets, 0, where)
    report = both(tampered(nets, field, 0, z, i, getattr(nets, field)[0, z, i] + delta))
    if not np.isfinite(delta) or abs(delta) > 1e-6:
        assert not report.ok


def test_zero_bead_with_a_tiny_residual():
    """A bead with F_b = 0 is judged by atol F_max alone (scalar model: s is not in F_b)."""
    problem = gl.Problem.create(gl.slab(12, 10, overload=(6, 1.0), weight=0.0), 0.4)
    nets = gl.QModelSampler(problem).run(1, seed=3)
    z, i = map(int, np.argwhere(nets.charge[0] == 0)[-1])
    bad = tampered(nets, "s1", 0, z, i, 1e-20)
    assert not both(bad, atol=0.0).ok
    assert both(bad).ok  # within atol F_max
