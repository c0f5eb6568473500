"""Observables on synthetic inputs with known answers, and exact identities on
builder networks.  Seeds are fixed; every tolerance is stated next to its check."""

import math

import numpy as np
import pytest
from scipy import integrate, stats

from granlp import Networks, Problem, heap, slab
from granlp.equations import TAN
from granlp.errors import InvalidParameterError
from granlp.observables import (
    ChargeDistribution,
    ChargeFluctuations,
    CollectionProfile,
    HeapBaseCharge,
    OverloadResponse,
    RedistributionDistribution,
    StressField,
    beta_eq11,
    jackknife,
    mean_field_cdf,
    mean_field_pdf,
)
from granlp.samplers import SequentialBuilder


# -- synthetic inputs -----------------------------------------------------------
def qmodel_networks(n, width, depth, seed):
    """Scalar q-model networks (Liu et al.) packed as Networks (s1 = s2 = 0).

    No gravity; each bead splits its charge C as q1 = u C, q2 = (1 - u) C with u
    uniform on [0, 1].  The lid is one draw of the invariant product measure
    4 f exp(-2 f) (the mean field is exact for this model), so every layer has
    P(f) = 4 f exp(-2 f) and Pi(q~) = 1.  These are not mechanical networks (no
    horizontal forces): they exercise the observables only.
    """
    rng = np.random.default_rng(seed)
    lid = rng.gamma(2.0, 0.5, size=width)
    q1 = np.empty((n, depth, width))
    q2 = np.empty((n, depth, width))
    C = np.broadcast_to(lid, (n, width)).copy()
    for z in range(depth):
        u = rng.random((n, width))
        q1[:, z] = u * C
        q2[:, z] = C - q1[:, z]
        # bead (z+1, i) receives q1 of (z, i) and q2 of (z, i+1) (docs/file-format.md)
        C = q1[:, z] + np.roll(q2[:, z], -1, axis=1)
    problem = Problem.create(slab(width, depth, lid=lid, weight=0.0), 0.0)
    zero = np.zeros_like(q1)
    return Networks(problem, q1, q2, zero, zero, sampler="synthetic-qmodel")


@pytest.fixture(scope="module")
def qnets():
    return qmodel_networks(40, 256, 40, seed=2024)


@pytest.fixture(scope="module")
def builder_nets():
    p = Problem.create(slab(15, 60), 0.3)
    return SequentialBuilder(p).run(30, seed=7)


def stretched_samples(alpha, c, size, rng):
    """Samples of the density proportional to exp(-c f^alpha) on f > 0.

    If Y ~ Gamma(1/alpha, 1), f = (Y/c)^(1/alpha) has exactly that density.
    """
    return (rng.gamma(1.0 / alpha, 1.0, size=size) / c) ** (1.0 / alpha)


# -- P(f) ----------------------------------------------------------------------
def test_mean_field_is_normalised_as_the_paper():
    a, _ = integrate.quad(mean_field_pdf, 0, np.inf)
    b, _ = integrate.quad(lambda f: f * mean_field_pdf(f), 0, np.inf)
    assert a == pytest.approx(1, abs=1e-10) and b == pytest.approx(1, abs=1e-10)
    for x in (0.3, 1.0, 2.5, 6.0):
        assert mean_field_cdf(x) == pytest.approx(integrate.quad(mean_field_pdf, 0, x)[0], abs=1e-12)


def test_iid_mean_field_samples_pass_the_binned_ks_test():
    rng = np.random.default_rng(11)
    obs = ChargeDistribution()
    obs.accumulate_values(rng.gamma(2.0, 0.5, size=(40, 500)))
    n = 40 * 500
    # binned distance <= unbinned; 1.63/sqrt(n) is the 1% critical value
    assert obs.ks_distance(mean_field_cdf) < 1.63 / math.sqrt(n)
    # and the test can fail: a pure exponential is rejected
    bad = ChargeDistribution().accumulate_values(rng.exponential(1.0, size=(40, 500)))
    assert bad.ks_distance(mean_field_cdf) > 10 / math.sqrt(n)


def test_qmodel_P_of_f_is_the_mean_field(qnets):
    obs = ChargeDistribution(depth="bottom-half").accumulate(qnets)
    assert obs.n_networks == 40
    # the paper's normalisation: int P = int f P = 1 (binning error < 1e-2)
    a, b = obs.normalisation()
    assert a == pytest.approx(1, abs=1e-3) and b == pytest.approx(1, abs=1e-2)
    # KS on nearly independent beads: every 8th bead of the bottom layer
    f = qnets.f[:, -1, ::8].ravel()
    assert stats.kstest(f, mean_field_cdf).pvalue > 1e-3
    # the pooled histogram is within 0.01 of the mean field's CDF everywhere
    assert obs.ks_distance(mean_field_cdf) < 0.01
    # sigma_f of 4 f exp(-2f) is 1/sqrt(2)
    s = obs.sigma_f()
    assert abs(s.value - math.sqrt(0.5)) < 4 * s.error + 5e-3


def test_qmodel_sigma_f_profile(qnets):
    obs = ChargeFluctuations().accumulate(qnets)
    s = obs.sigma_f()
    assert s.value.shape == (40,)
    assert np.all(np.abs(s.value - math.sqrt(0.5)) < 0.05)
    r = obs.sigma_range()
    assert abs(r.value - math.sqrt(0.5)) < 4 * r.error + 5e-3
    # one number, two observables: the pooled profile is the distribution's sigma_f
    assert r.value == pytest.approx(ChargeDistribution(edges=np.linspace(0, 40, 801)).accumulate(qnets).sigma_f().value, rel=1e-12)
    with pytest.warns(DeprecationWarning):
        assert np.array_equal(obs.sigma().value, s.value)


def test_qmodel_pi_is_flat(qnets):
    obs = RedistributionDistribution(edges=np.linspace(0, 1, 21)).accumulate(qnets)
    P, err = obs.pdf()
    assert np.sum(P * obs.widths) == pytest.approx(1, abs=1e-12)
    counts = obs.total_counts()
    # pooled q~1 and q~2 = 1 - q~1 are symmetric by construction
    assert np.array_equal(counts, counts[::-1])
    # chi-square against the flat Pi = 1 on the q~1 half (independent u's);
    # beads of a layer are independent here, so the test is exact
    r1, _ = qnets.redistribution()
    h, _ = np.histogram(r1[:, 20:].ravel(), bins=20, range=(0, 1))
    assert stats.chisquare(h).pvalue > 1e-3
    assert obs.range() == (0.0, 1.0)


@pytest.mark.parametrize("alpha", [0.8, 1.0, 1.5, 2.0])
def test_tail_fit_recovers_alpha_of_a_stretched_exponential(alpha):
    rng = np.random.default_rng(int(alpha * 100))
    c = 1.3
    obs = ChargeDistribution(edges=np.linspace(0, 12, 241))
    obs.accumulate_values(stretched_samples(alpha, c, (40, 5000), rng))
    fit = obs.tail_fit(window=(0.5, None), min_count=25)
    assert fit.window[0] == 0.5 and fit.window[1] > 1.5
    assert fit.n_bins >= 20
    # within 4 jackknife errors, and the error is small (< 0.05)
    assert abs(fit.alpha - alpha) < 4 * fit.alpha_err
    assert fit.alpha_err < 0.05
    assert abs(fit.c - c) < 4 * fit.c_err + 0.02
    assert 0.3 < fit.chi2_dof < 3


def test_tail_fit_can_fail_the_form():
    # a mean-field tail (f exp(-2f)) is not a pure stretched exponential on [0.2, .]:
    # the fit is poor there, chi2/dof >> 1
    rng = np.random.default_rng(5)
    obs = ChargeDistribution().accumulate_values(rng.gamma(2.0, 0.5, size=(40, 5000)))
    fit = obs.tail_fit(window=(0.2, None))
    assert fit.chi2_dof > 10


def test_jackknife_error_of_a_mean():
    rng = np.random.default_rng(3)
    x = rng.normal(2.0, 1.5, size=(400, 50))
    obs = ChargeDistribution(edges=np.linspace(-10, 10, 11)).accumulate_values(x)
    m = obs.mean()
    assert m.value == pytest.approx(x.mean(), rel=1e-12)
    # 20 groups: the error of the error is ~ 1/sqrt(38) ~ 16 %
    assert m.error == pytest.approx(1.5 / math.sqrt(x.size), rel=0.5)
    # direct jackknife of a constant is exactly zero
    st = {"a": np.ones((5, 3))}
    assert jackknife(lambda s: s["a"].sum(), st, np.ones(5)).error == 0.0


# -- merging and state ------------------------------------------------------------
def test_merge_equals_one_pass(builder_nets):
    whole = ChargeDistribution().accumulate(builder_nets, start=0)
    a = ChargeDistribution().accumulate(builder_nets[:13], start=0)
    b = ChargeDistribution().accumulate(builder_nets[13:], start=13)
    a.merge(b)
    for k in whole.state:
        assert np.allclose(whole.state[k], a.state[k], rtol=1e-13, atol=0), k
    assert np.array_equal(whole.state["counts"], a.state["counts"])
    with pytest.raises(ValueError):
        a.merge(ChargeDistribution(depth="all"))


def test_other_geometry_is_refused(builder_nets):
    obs = ChargeDistribution().accumulate(builder_nets)
    other = SequentialBuilder(Problem.create(slab(15, 60, lid=2.0), 0.3)).run(1, seed=1)
    with pytest.raises(ValueError):
        obs.accumulate(other)


# -- beta ---------------------------------------------------------------------------
@pytest.mark.parametrize("bias", [0.0, 1.0, -1.0])
def test_beta_identities_on_builder_networks(bias):
    p = Problem.create(slab(15, 40), 0.4, bias)
    nets = SequentialBuilder(p).run(5, seed=3)
    Q1, Q2, S1, S2 = nets.incoming()
    C = nets.charge
    tot = Q1 + Q2
    ok = np.abs(Q1 - Q2) > 1e-6 * tot
    assert ok.sum() > 1000
    b = nets.beta
    # eq. (11) in docs/file-format.md conventions
    assert np.allclose(b[ok], beta_eq11(nets)[ok], rtol=1e-8, atol=1e-8)
    with np.errstate(divide="ignore", invalid="ignore"):
        eq11 = -1 + 2 * TAN * (S1 + S2) / (Q1 - Q2)
    assert np.allclose(b[ok], eq11[ok], rtol=1e-8, atol=1e-8)
    # q~1 = 1/2 - beta/2 (Q2 - Q1)/C (docs/file-format.md's corrected sign) ...
    r1, _ = nets.redistribution()
    assert np.allclose(r1[ok], (0.5 - 0.5 * b * (Q2 - Q1) / C)[ok], rtol=1e-9, atol=1e-9)
    # ... and the paper's printed sign is wrong on these networks
    wrong = 0.5 + 0.5 * b * (Q2 - Q1) / C
    assert np.max(np.abs(r1[ok] - wrong[ok])) > 0.1


def test_frictionless_networks_have_beta_one():
    lid = np.random.default_rng(0).uniform(0, 30, size=15)
    nets = SequentialBuilder(Problem.create(slab(15, 30, lid=lid), 0.0)).run(3, seed=1)
    obs = CollectionProfile(depth="all").accumulate(nets)
    assert obs.kept_fraction() > 0.3
    m = obs.mean().value
    filled = obs.state["count"].sum(axis=0) > 0
    assert filled.sum() >= 3
    assert np.allclose(m[filled], 1.0, rtol=0, atol=1e-9)
    assert obs.overall().value == pytest.approx(1.0, abs=1e-9)
    assert np.nanmax(obs.std().value[filled]) < 1e-6


def test_beta_cut_and_bins(builder_nets):
    obs = CollectionProfile(cut=0.1).accumulate(builder_nets)
    Q1, Q2, _, _ = builder_nets.incoming()
    rows = slice(30, 60)
    tot = (Q1 + Q2)[:, rows]
    expect = np.sum(np.abs(Q1 - Q2)[:, rows] > 0.1 * tot)
    assert obs.state["kept"].sum() <= expect
    assert obs.state["kept"].sum() >= 0.99 * expect  # only beads with f outside the bins are lost
    assert obs.at(1.0).value == pytest.approx(obs.mean().value[5])
    loose = CollectionProfile(cut=0.0).accumulate(builder_nets)
    assert loose.state["kept"].sum() > obs.state["kept"].sum()


# -- overload response ----------------------------------------------------------
def test_frictionless_overload_propagates_on_two_rays_without_loss():
    C0, dC0, W, D, i0 = 1.0, 5.0, 40, 18, 20
    g = slab(W, D, lid=C0, overload=(i0, dC0), weight=0.0)
    nets = SequentialBuilder(Problem.create(g, 0.0)).run(4, seed=2)
    obs = OverloadResponse().accumulate(nets)
    assert obs.overload() == (i0, C0, dC0)
    rays, err = obs.ray_charges()
    # each ray carries exactly dC0/2 (beads z >= 1, before the rays come round)
    assert np.allclose(rays[1:], C0 + dC0 / 2, rtol=0, atol=1e-12)
    assert np.all(err[1:] < 1e-12)
    mean = obs.mean_charge().value
    off = np.ones_like(mean, dtype=bool)
    z = np.arange(D)
    off[z, i0] = False
    off[z, (i0 - z) % W] = False
    assert np.allclose(mean[off], C0, atol=1e-12)
    assert np.allclose(obs.c_max().value[1:], C0 + dC0 / 2, atol=1e-12)
    assert abs(obs.kappa().value) < 1e-12
    ex = obs.excess().value
    assert np.allclose(ex.sum(axis=1), dC0, atol=1e-10)
    # relative positions of the rays: x = +- z/2
    x = obs.relative_x()
    assert np.allclose(x[z, i0], z / 2) and np.allclose(x[z, (i0 - z) % W], -z / 2)


def test_overload_with_friction_is_measured():
    g = slab(30, 16, lid=1.0, overload=(15, 5.0), weight=0.0)
    nets = SequentialBuilder(Problem.create(g, 0.4)).run(20, seed=4)
    obs = OverloadResponse().accumulate(nets)
    k = obs.kappa()
    assert np.isfinite(k.value) and np.isfinite(k.error) and k.error > 0
    assert obs.default_window() == (2, 14)
    # the top beads receive no horizontal force and split evenly: exactly C0 + dC0/2
    # on each ray bead of layer 1, whatever the friction
    assert np.allclose(obs.ray_charges().value[1], 1.0 + 2.5, rtol=0, atol=1e-12)
    # the charge is conserved layer by layer
    assert np.allclose(obs.mean_charge().value.sum(axis=1), 30 + 5.0, atol=1e-9)


# -- heap -----------------------------------------------------------------------------
def test_heap_base_charge():
    g = heap(31)
    nets = SequentialBuilder(Problem.create(g, 0.2)).run(10, seed=5)
    obs = HeapBaseCharge().accumulate(nets)
    assert obs.total().value == pytest.approx(g.n_beads, rel=1e-12)
    d = obs.dip()
    assert np.isfinite(d.value) and d.error > 0
    # frictionless: every network is the same, the profile is symmetric, no error
    nets0 = SequentialBuilder(Problem.create(g, 0.0)).run(3, seed=5)
    o0 = HeapBaseCharge().accumulate(nets0)
    p, e = o0.profile()
    assert np.allclose(p, p[::-1], atol=1e-12)
    assert np.all(e < 1e-12)
    x = o0.x()
    assert np.allclose(x, -x[::-1])
    # its floor charge is flat across the plateau (alternating between two values
    # from bead to bead): the parity-balanced dip is exactly zero
    assert abs(o0.dip().value) < 1e-12
    g2 = heap(61)
    o2 = HeapBaseCharge().accumulate(SequentialBuilder(Problem.create(g2, 0.0)).run(1, seed=0))
    assert abs(o2.dip().value) < 1e-12


# -- stress -----------------------------------------------------------------------------
def test_stress_frictionless_slab_has_K_one_third():
    # mu = 0, uniform lid: N1 = N2, T = 0 at every bead below the top, so
    # sxx/szz = 1/3 exactly (eq. 15) and sxz = 0
    nets = SequentialBuilder(Problem.create(slab(15, 20, lid=1.0), 0.0)).run(2, seed=0)
    obs = StressField().accumulate(nets)
    fit = obs.constitutive_fit("interior", terms=("K",))
    assert fit["K"].value == pytest.approx(1 / 3, abs=1e-12)
    assert np.allclose(obs.layer_ratio().value[1:], 1 / 3, atol=1e-12)
    assert np.allclose(obs.mean()[2].value, 0, atol=1e-12)


def test_contact_stress_against_eq15():
    """The contact (Love-Weber) stress of the received forces and eq. (15).

    Without friction they coincide; with friction eq. (15) in docs/file-format.md's tangential
    convention is the contact stress with T -> -T, and its sxz lacks (T1 + T2)/4.
    """
    from granlp.equations import contact_stress, stress

    for mu in (0.0, 0.3):
        nets = SequentialBuilder(Problem.create(slab(9, 12), mu)).run(3, seed=4)
        a = nets.stress()
        c = nets.stress("contact")
        N1, T1, N2, T2 = nets.incoming_contacts()
        f = stress(N1, -T1, N2, -T2)
        scale = np.max(np.abs(c[1]))
        assert np.allclose(f[0], c[0], atol=1e-12 * scale) and np.allclose(f[1], c[1], atol=1e-12 * scale)
        assert np.allclose(f[2] + (T1 + T2) / 4, c[2], atol=1e-12 * scale)
        if mu == 0.0:
            for x, y in zip(a, c):
                assert np.allclose(x, y, atol=1e-12 * scale)
        else:
            assert np.max(np.abs(a[0] - c[0])) > 0.1  # the tangential terms differ
        # vertical balance: a layer's szz sums to sin 60 times the load it receives
        Q1, Q2, _, _ = nets.incoming()
        assert np.allclose(c[1].sum(axis=-1), np.sin(np.pi / 3) * (Q1 + Q2).sum(axis=-1), rtol=1e-12)
    # per-contact angles: the same formula with each contact's own angle
    g = slab(6, 8, disorder=4.0, disorder_seed=3)
    nets = SequentialBuilder(Problem.create(g, 0.2)).run(1, seed=2)
    Q1, Q2, S1, S2 = nets.incoming()
    t1, t2 = g.contact_angles()[:2]
    sxx, szz, sxz = contact_stress(Q1, Q2, S1, S2, t1, t2)
    r1 = np.stack([-np.cos(t1), -np.sin(t1)])[:, None]  # centre -> upper-left contact, z downward
    r2 = np.stack([np.cos(t2), -np.sin(t2)])[:, None]
    F1, F2 = np.stack([S1, Q1]), np.stack([S2, Q2])
    s = -(r1[:, None] * F1[None] + r2[:, None] * F2[None])
    assert np.allclose(sxx, s[0, 0]) and np.allclose(szz, s[1, 1]) and np.allclose(sxz, 0.5 * (s[0, 1] + s[1, 0]))
    assert np.allclose(nets.stress("contact")[1], szz)
    with pytest.raises(InvalidParameterError, match="definition"):
        nets.stress("cauchy")
    with pytest.raises(InvalidParameterError, match="definition"):
        StressField(definition="x")


def test_stress_fit_recovers_a_known_relation():
    # a synthetic mean field obeying sxx/szz = K + lambda (sxz/szz)^2 exactly
    nets = SequentialBuilder(Problem.create(heap(31), 0.2)).run(4, seed=1)
    obs = StressField().accumulate(nets)
    rng = np.random.default_rng(0)
    K, lam = 0.4, 1.7
    for k in ("sxx", "szz", "sxz"):
        obs.state[k][:] = 0
    n = obs.state["_n"][:, None, None]
    szz = rng.uniform(1, 5, size=obs.state["szz"].shape[1:])
    sxz = rng.uniform(-1, 1, size=szz.shape) * szz * 0.5
    obs.state["szz"][:] = szz * n
    obs.state["sxz"][:] = sxz * n
    obs.state["sxx"][:] = (K * szz + lam * sxz ** 2 / szz) * n
    fit = obs.constitutive_fit()
    assert fit["K"].value == pytest.approx(K, abs=1e-10)
    assert fit["lambda"].value == pytest.approx(lam, abs=1e-10)
    with pytest.raises(ValueError):
        obs.constitutive_fit(terms=("nope",))


# -- plots -----------------------------------------------------------------------------
def test_plots_return_axes(builder_nets, qnets):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    for obs, meth in ((ChargeDistribution(), "plot"), (ChargeFluctuations(), "plot"),
                      (RedistributionDistribution(), "plot"), (CollectionProfile(), "plot"),
                      (StressField(), "plot")):
        obs.accumulate(builder_nets)
        ax = getattr(obs, meth)()
        assert ax.get_xlabel()
        plt.close(ax.figure)
    g = slab(20, 8, lid=1.0, overload=(10, 3.0), weight=0.0)
    r = OverloadResponse().accumulate(SequentialBuilder(Problem.create(g, 0.3)).run(3, seed=0))
    for ax in (r.plot_profile(5), r.plot_c_max(window=(1, 7))):
        assert ax.get_ylabel()
        plt.close(ax.figure)
    h = HeapBaseCharge().accumulate(SequentialBuilder(Problem.create(heap(16), 0.2)).run(3, seed=0))
    plt.close(h.plot().figure)


# -- contact status -------------------------------------------------------------
def test_contact_status_counts_coulomb_edges():
    from granlp import verify
    from granlp.observables import ContactStatus

    # one bead under a lid: q1 = q2; p = 2 b1 q1 puts contact 1 on its upper edge and
    # then contact 2 on its lower edge (symmetry); s1 = (a1 + b1) q / 2 is strictly inside
    p = Problem.create(slab(1, 1, lid=2.0), 0.3)
    a1, b1, a2, b2 = p.slopes
    q = 1.0 + 0.5
    edge = Networks(p, [[[q]]], [[[q]]], [[[b1 * q]]], [[[-b1 * q]]])
    mid = 0.5 * (a1 + b1) * q
    inside = Networks(p, [[[q]]], [[[q]]], [[[mid]]], [[[-mid]]])
    verify(edge)
    verify(inside)
    obs = ContactStatus().accumulate(edge)
    assert obs.fraction_at_limit().value == 1.0 and obs.state["at_hi"].sum() == 1 and obs.state["at_lo"].sum() == 1
    assert ContactStatus().accumulate(inside).fraction_at_limit().value == 0.0
    # frictionless: the cone is a ray, every closed contact is on it
    nets0 = SequentialBuilder(Problem.create(slab(8, 10), 0.0)).run(2, seed=0)
    assert ContactStatus().accumulate(nets0).fraction_at_limit().value == 1.0
